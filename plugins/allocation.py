"""Sensing allocation: which sensing UAV serves which sensing region (eq:searchsecondary).

Each takes ``weight[i, j] = E_i - hops_i(regions[j]) * Psi_flight`` and returns
a region for each UAV.
"""

from __future__ import annotations

import networkx as nx
import numpy as np

from uavsim import Strategy, hookimpl


def bipartite(sit, uavs, regions, weight) -> list[int]:
    """Maximum-weight perfect matching on the complete bipartite graph (networkx), the paper's simulation.

    It maximises the total residual energy after the flights.
    """
    k = len(uavs)
    g = nx.Graph()
    g.add_nodes_from(("u", i) for i in range(k))
    g.add_nodes_from(("r", j) for j in range(k))
    # networkx maximises the weight among maximum-cardinality matchings; the
    # shift keeps every weight positive without changing the argmax.
    shift = 1.0 - float(np.min(weight)) if k else 0.0
    for i in range(k):
        for j in range(k):
            g.add_edge(("u", i), ("r", j), weight=float(weight[i, j]) + shift)
    match = nx.max_weight_matching(g, maxcardinality=True)
    out = [None] * k
    for a, b in match:
        (ua, ia), (_, jb) = (a, b) if a[0] == "u" else (b, a)
        out[ia] = int(regions[jb])
    return out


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
