"""Sensing allocation: which sensing UAV serves which sensing region (eq:searchsecondary).

Each takes ``weight[i, j] = E_i - hops_i(regions[j]) * Psi_flight`` and returns
a region for each UAV.
"""

from __future__ import annotations

from collections import deque

import numba
import numpy as np
from scipy.optimize import linear_sum_assignment

from uavsim import AllocationWeights, Strategy, hookimpl
from uavsim_plugins.matching import canonical_matching


jit = numba.njit(cache=True, nogil=True)


@jit
def dual_potentials(w, mate, eps):
    """Column potentials ``d`` that make the optimal matching ``mate`` (row -> column) tight.

    ``u_i = w[i, mate_i] + d[mate_i]`` and ``v_j = -d[j]`` are an optimal dual of
    the assignment LP: ``d`` are shortest-path distances in the exchange graph
    (column ``mate_i`` -> column ``j`` costs ``w[i, mate_i] - w[i, j]``), which
    has no negative cycle because ``mate`` is optimal. Bellman-Ford from a
    virtual source, relaxing only by more than ``eps`` so that rounding cannot
    keep it going; it stops after the first pass without change.
    """
    k = w.shape[0]
    d = np.zeros(k)
    for _ in range(k + 1):
        changed = False
        for i in range(k):
            c = mate[i]
            base = d[c] + w[i, c]
            for j in range(k):
                alt = base - w[i, j]
                if alt < d[j] - eps:
                    d[j] = alt
                    changed = True
        if not changed:
            break
    return d


@jit
def lex_smallest_perfect_matching(tight, mate):
    """The perfect matching of the graph ``tight`` (rows x columns) that gives row 0 the lowest column,
    then row 1, and so on; ``mate`` (row -> column) is any perfect matching of it and is changed in place.

    Row ``i`` can move from its column ``c`` to a lower column ``j`` exactly when
    an alternating cycle runs ``i -> j -> mate(j) -> ... -> c`` through rows
    and columns not fixed yet. One breadth-first search per candidate finds
    it; columns it failed from are remembered for the rest of that row.
    """
    k = tight.shape[0]
    owner = np.empty(k, dtype=np.int64)  # column -> row
    for i in range(k):
        owner[mate[i]] = i
    fixed = np.zeros(k, dtype=np.bool_)  # columns fixed to earlier rows
    seen = np.zeros(k, dtype=np.int64)  # column -> last row whose search reached it (+1)
    parent = np.empty(k, dtype=np.int64)  # column -> column before it on the search path
    queue = np.empty(k, dtype=np.int64)
    for i in range(k):
        c = mate[i]
        for j in range(c):
            if fixed[j] or not tight[i, j] or seen[j] == i + 1:
                continue
            # Search from j for an alternating path back to c.
            seen[j] = i + 1
            parent[j] = -1
            head, tail = 0, 1
            queue[0] = j
            found = False
            while head < tail and not found:
                col = queue[head]
                head += 1
                r = owner[col]
                for nxt in range(k):
                    if tight[r, nxt] and not fixed[nxt] and seen[nxt] != i + 1:
                        seen[nxt] = i + 1
                        parent[nxt] = col
                        if nxt == c:
                            found = True
                            break
                        queue[tail] = nxt
                        tail += 1
            if found:
                # Rotate the cycle: each row on the path takes the next column, row i takes j.
                col = c
                while parent[col] != -1:
                    prev = parent[col]
                    r = owner[prev]
                    mate[r] = col
                    owner[col] = r
                    col = prev
                mate[i] = j
                owner[j] = i
                break
        fixed[mate[i]] = True
    return mate


#: ``bipartite`` works on candidate lists from this many UAVs on (below it the dense solve is as fast).
SPARSE_FROM = 256


def _tolerance(k: int, max_abs_weight: float) -> float:
    """Reduced costs within this of 0 count as tight (equal totals within float rounding)."""
    return 1e-9 * max(1.0, max_abs_weight * k)


def _hops_decide(weight: AllocationWeights) -> bool:
    """Whether the tight edges are exactly the pairs of integer reduced cost 0 (then :func:`canonical_matching`
    gives what the dense solve gives): ``Psi`` is far above the tolerance that decides ties, so no two hop
    totals can be taken for tied. ``max|w|`` is bounded from the bounding box of all cells (cheap, and larger)."""
    psi = weight.flight_cost
    cells = np.concatenate([weight.uav_cells, weight.region_cells])
    longest = float((cells.max(axis=0) - cells.min(axis=0)).sum())
    bound = float(np.abs(weight.energy).max()) + psi * longest
    return psi > 0 and psi >= 4 * _tolerance(len(weight), bound)


def bipartite(sit, uavs, regions, weight) -> list[int]:
    """Maximum-weight perfect matching on the complete bipartite graph, the paper's simulation.

    It maximises the total residual energy after the flights. Ties (equal
    totals are common: hops are integers) break by lower index (docs/model.md#sensing-allocation):
    among optimal matchings the one that gives UAV ``uavs[0]`` the lowest
    region id, then ``uavs[1]``, and so on.

    The optimal matchings are exactly the perfect matchings on the edges that
    an optimal dual makes tight (complementary slackness). From
    :data:`SPARSE_FROM` UAVs on, with the emergency centre's weights, that is
    :func:`uavsim_plugins.matching.canonical_matching`: candidate lists, never
    ``k x k``. Otherwise one dense assignment solve (SciPy), one dual
    (:func:`dual_potentials`) and one pass over the tight edges
    (:func:`lex_smallest_perfect_matching`). An edge counts as tight when its
    reduced cost is within ``1e-9 * max(1, k * max|w|)`` of 0: two matchings
    whose float totals differ by less are the same optimum. Both give the same
    matching wherever both apply.
    """
    k = len(uavs)
    if k == 0:  # a lone relay: nothing to match
        return []
    ids = np.asarray(regions, dtype=np.int64)
    order = np.argsort(ids, kind="stable")  # columns by region id: the lowest column is the lowest id
    if isinstance(weight, AllocationWeights) and k >= SPARSE_FROM and _hops_decide(weight):
        mate = canonical_matching(weight.uav_cells, weight.region_cells[order])
    else:
        mate = dense_canonical(np.asarray(weight, dtype=float)[:, order])
    return [int(r) for r in ids[order[mate]]]


def dense_canonical(w) -> np.ndarray:
    """The lowest-index maximum-weight perfect matching of the square matrix ``w``: a column per row."""
    k = w.shape[0]
    w = np.ascontiguousarray(w)
    tol = _tolerance(k, float(np.abs(w).max()))
    rows, cols = linear_sum_assignment(w, maximize=True)
    mate = np.empty(k, dtype=np.int64)
    mate[rows] = cols
    d = dual_potentials(w, mate, tol / (4 * k))
    reduced = (w[np.arange(k), mate] + d[mate])[:, None] - d[None, :] - w
    return lex_smallest_perfect_matching(reduced <= tol, mate)


#: Regions of a UAV's preference list worked out at first, doubled at each refill. Deferred acceptance
#: rarely goes far down a list, so the lists are built a prefix at a time (``partition``, O(k) a row)
#: instead of sorted whole (k x k floats: 800 MB and a k^2 log k sort at 10,000 UAVs).
PREFERENCE_CHUNK = 32
_BLOCK_ROWS = 256  # rows of the first prefixes computed together (256 x 10,000 floats: 20 MB)


def preference(sit, uavs, regions, weight) -> list[int]:
    """The paper's preference lists: UAV-proposing deferred acceptance (Gale-Shapley).

    Each UAV ranks the regions by its weight, descending (ties to the lower
    region id); a region wanted by several UAVs keeps the one with the
    higher weight, ties to the higher energy, then to the lower UAV index.
    The result is a stable matching. Each UAV's list is built
    :data:`PREFERENCE_CHUNK` regions (and any ties) at a time from its row of
    ``weight``; from :class:`AllocationWeights` the rows come one block at a
    time, so the ``k x k`` matrix is never held.
    """
    k = len(uavs)
    energy = np.asarray(sit.energy)[np.asarray(uavs)].tolist()
    ids = np.asarray(regions)
    lazy = isinstance(weight, AllocationWeights)
    dense = None if lazy else np.asarray(weight, dtype=float)
    cols = np.arange(k)

    def rows(block):
        return weight.pairs(block[:, None], cols[None, :]) if lazy else dense[block]

    ahead: list[list] = [[] for _ in range(k)]  # per UAV, its next (region, weight), the next one last
    below = [None] * k  # per UAV, the weight its list has reached: what is left lies strictly below it
    taken = [0] * k
    want = [PREFERENCE_CHUNK] * k  # the next prefix's length (a UAV that used up one goes twice as far)

    def extend(i, row):
        left = row if below[i] is None else np.where(row < below[i], row, -np.inf)
        c = min(want[i], k - taken[i])
        want[i] *= 2
        floor = -np.partition(-left, c - 1)[c - 1]
        sel = np.flatnonzero((left >= floor) & ((row < below[i]) if below[i] is not None else True))
        if not len(sel):  # nan or -inf among what is left: the rest of the list in one sort, as a full sort has it
            order = np.lexsort((ids, -row))[taken[i]:]
            below[i] = -np.inf
        else:
            order = sel[np.lexsort((ids[sel], -row[sel]))]
            below[i] = floor
        ahead[i] = list(zip(order[::-1].tolist(), row[order[::-1]].tolist()))

    for lo in range(0, k, _BLOCK_ROWS):
        block = np.arange(lo, min(lo + _BLOCK_ROWS, k))
        for i, row in zip(block.tolist(), rows(block)):
            extend(i, row)

    holder = [None] * k
    held = [0.0] * k  # weight[holder[r], r]
    free = deque(range(k))
    while free:
        i = free.popleft()
        if not ahead[i]:
            extend(i, rows(np.array([i]))[0])
        r, wir = ahead[i].pop()
        taken[i] += 1
        j = holder[r]
        if j is None:
            holder[r], held[r] = i, wir
        elif (wir, energy[i], -i) > (held[r], energy[j], -j):  # region r prefers UAV i to UAV j
            holder[r], held[r] = i, wir
            free.append(j)
        else:
            free.append(i)
    out = [None] * k
    for r, i in enumerate(holder):
        out[i] = int(regions[r])
    return out


def serial_dictatorship(sit, uavs, regions, weight) -> list[int]:
    """The authors' code (``basestation.search_secondary_uav``): the UAVs in index order, each to the free
    region of largest weight (the nearest, for equal energies); among equal weights the later region in
    ``regions`` (their ``rankdata(method="ordinal")`` ranks the later one higher)."""
    w = np.asarray(weight, dtype=float)
    order = np.argsort(np.asarray(uavs), kind="stable")
    free = np.ones(len(regions), dtype=bool)
    out = [None] * len(uavs)
    for i in order:
        cand = np.flatnonzero(free)
        j = cand[np.flatnonzero(w[i, cand] == w[i, cand].max())[-1]]
        free[j] = False
        out[i] = int(regions[j])
    return out


def random_assignment(sit, uavs, regions, weight) -> list[int]:
    """A uniformly random assignment, from the run's allocation stream."""
    return [int(r) for r in sit.rng.permutation(np.asarray(regions))]


@hookimpl
def uavsim_strategies():
    return [
        Strategy("sensing_allocation", "bipartite", lambda p: bipartite,
                 "maximum-weight bipartite matching of UAVs to regions (exact; candidate lists from 256 UAVs on; "
                 "lowest-index tie-break)"),
        Strategy("sensing_allocation", "preference", lambda p: preference,
                 "paper's preference lists: deferred acceptance, energy tie-break"),
        Strategy("sensing_allocation", "random", lambda p: random_assignment, "uniformly random assignment"),
        Strategy("sensing_allocation", "serial-dictatorship", lambda p: serial_dictatorship,
                 "the authors' code: UAVs in index order, each to its best free region (ties to the later)"),
    ]
