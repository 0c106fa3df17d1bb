"""Sensing allocation: which sensing UAV serves which sensing region (eq:searchsecondary).

Each takes ``weight[i, j] = E_i - hops_i(regions[j]) * Psi_flight`` and returns
a region for each UAV.
"""

from __future__ import annotations

import networkx as nx
import numpy as np
from scipy.optimize import linear_sum_assignment

from uavsim import Strategy, hookimpl


def _optimum(weight: np.ndarray) -> float:
    """Largest total weight of a perfect matching of the square matrix ``weight``."""
    if weight.size == 0:
        return 0.0
    rows, cols = linear_sum_assignment(weight, maximize=True)
    return float(weight[rows, cols].sum())


def bipartite(sit, uavs, regions, weight) -> list[int]:
    """Maximum-weight perfect matching on the complete bipartite graph, the paper's simulation.

    It maximises the total residual energy after the flights. networkx's
    ``minimum_weight_full_matching`` on the negated weights finds the optimum
    (it solves it with SciPy's assignment solver: microseconds, where the
    general blossom ``max_weight_matching`` takes most of a second at 50 UAVs).
    Integer node labels keep networkx's order, and so the result, independent
    of Python's string hashing.

    Ties (equal totals are common: hops are integers) break by lower index
    (SPEC 4): among optimal matchings the one that gives UAV ``uavs[0]`` the
    lowest region id, then ``uavs[1]``, and so on.
    """
    k = len(uavs)
    if k == 0:  # a lone relay: nothing to match
        return []
    w = np.asarray(weight, dtype=float)
    g = nx.Graph()
    g.add_nodes_from(range(k), bipartite=0)
    g.add_nodes_from(range(k, 2 * k), bipartite=1)
    g.add_weighted_edges_from((i, k + j, -float(w[i, j])) for i in range(k) for j in range(k))
    match = nx.bipartite.minimum_weight_full_matching(g, top_nodes=range(k), weight="weight")
    best = float(sum(w[i, match[i] - k] for i in range(k)))
    tol = 1e-9 * max(1.0, float(np.abs(w).max()) * k) if k else 0.0
    # Canonical optimum: fix UAV after UAV to the lowest region id that still allows the optimum.
    rows, cols = list(range(k)), list(range(k))
    out = [None] * k
    for i in range(k):
        for j in sorted(cols, key=lambda c: int(regions[c])):
            rest_rows = [r for r in rows if r != i]
            rest_cols = [c for c in cols if c != j]
            if w[i, j] + _optimum(w[np.ix_(rest_rows, rest_cols)]) >= best - tol:
                out[i] = int(regions[j])
                rows.remove(i)
                cols.remove(j)
                best -= w[i, j]
                break
    return out


def preference(sit, uavs, regions, weight) -> list[int]:
    """The paper's preference lists: UAV-proposing deferred acceptance (Gale-Shapley).

    Each UAV ranks the regions by its weight, descending (ties to the lower
    region id); a region wanted by several UAVs keeps the one with the
    higher weight, ties to the higher energy, then to the lower UAV index.
    The result is a stable matching.
    """
    k = len(uavs)
    energy = np.asarray(sit.energy)[np.asarray(uavs)]
    ids = np.asarray(regions)
    prefs = [sorted(range(k), key=lambda j: (-weight[i, j], int(ids[j]))) for i in range(k)]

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
