"""Sensing allocation: which sensing UAV serves which sensing region (eq:searchsecondary).

Each takes ``weight[i, j] = E_i - hops_i(regions[j]) * Psi_flight`` and returns
a region for each UAV.
"""

from __future__ import annotations

import networkx as nx
import numpy as np

from uavsim import Strategy, hookimpl


def bipartite(sit, uavs, regions, weight) -> list[int]:
    """Maximum-weight perfect matching on the complete bipartite graph, the paper's simulation.

    It maximises the total residual energy after the flights. networkx's
    ``minimum_weight_full_matching`` on the negated weights (solved by SciPy's
    assignment solver) takes microseconds where the general blossom algorithm
    of ``max_weight_matching`` takes most of a second at 50 UAVs.
    """
    k = len(uavs)
    g = nx.Graph()
    top = [("u", i) for i in range(k)]
    g.add_nodes_from(top, bipartite=0)
    g.add_nodes_from((("r", j) for j in range(k)), bipartite=1)
    g.add_weighted_edges_from((("u", i), ("r", j), -float(weight[i, j])) for i in range(k) for j in range(k))
    match = nx.bipartite.minimum_weight_full_matching(g, top_nodes=top, weight="weight")
    return [int(regions[match[("u", i)][1]]) for i in range(k)]


def preference(sit, uavs, regions, weight) -> list[int]:
    """The paper's preference lists: UAV-proposing deferred acceptance (Gale-Shapley).

    Each UAV ranks the regions by its weight, descending (ties to the lower
    region index); a region wanted by several UAVs keeps the one with the
    higher weight, ties to the higher energy, then to the lower UAV index.
    The result is a stable matching.
    """
    k = len(uavs)
    energy = np.asarray(sit.energy)[np.asarray(uavs)]
    prefs = [list(np.argsort(-weight[i], kind="stable")) for i in range(k)]

    def better(i, j, r):  # does region r prefer UAV i to UAV j?
        return (weight[i, r], energy[i], -i) > (weight[j, r], energy[j], -j)

    holder = [None] * k
    nxt = [0] * k
    free = list(range(k))
    while free:
        i = free.pop(0)
        r = prefs[i][nxt[i]]
        nxt[i] += 1
        j = holder[r]
        if j is None:
            holder[r] = i
        elif better(i, j, r):
            holder[r] = i
            free.append(j)
        else:
            free.append(i)
    out = [None] * k
    for r, i in enumerate(holder):
        out[i] = int(regions[r])
    return out


def random_assignment(sit, uavs, regions, weight) -> list[int]:
    """A uniformly random assignment, from the run's allocation stream."""
    return [int(r) for r in sit.rng.permutation(np.asarray(regions))]


@hookimpl
def uavsim_strategies():
    return [
        Strategy("sensing_allocation", "bipartite", lambda p: bipartite,
                 "maximum-weight bipartite matching of UAVs to regions (networkx)"),
        Strategy("sensing_allocation", "preference", lambda p: preference,
                 "paper's preference lists: deferred acceptance, energy tie-break"),
        Strategy("sensing_allocation", "random", lambda p: random_assignment, "uniformly random assignment"),
    ]
