"""The lowest-index maximum-weight matching of UAVs to regions without a k x k matrix.

For the emergency centre's weights ``w_ij = E_i - h_ij * Psi`` (eq:searchsecondary)
with ``Psi > 0``, every perfect matching has the same ``sum_i E_i``: a matching
maximises the total weight exactly when it minimises the total hops, an integer
problem. :func:`canonical_matching` solves that one exactly on candidate lists:

1. candidates: each UAV's nearest regions (a KD-tree in the Manhattan metric),
   and the pairs of a rough perfect matching (UAVs and regions paired in the
   order of a Z-curve), so that the candidates always hold a perfect matching;
2. a minimum-hop perfect matching on them, by auction with epsilon-scaling in
   integers (:func:`auction`, warm-started from the former round's prices;
   SciPy's ``min_weight_full_bipartite_matching`` took 0.4-1.2 s at 2,000 UAVs
   on these tie-rich instances);
3. integer column potentials ``D``, shortest paths in the exchange graph (no
   negative cycle: the matching is optimal on the candidates), so that the
   reduced cost ``r_ij = a_i + h_ij - D_j`` with ``a_i = D_mate(i) - h_i,mate(i)``
   is ``>= 0`` on every candidate and ``0`` on the matching;
4. the proof for every pair left out: ``r_ij >= 1``, neither better nor tied.
   The regions are put in buckets of about 16; a bucket is cleared for a UAV
   at once when ``a_i + (hops to the bucket's box) - max D over the bucket >= 1``,
   the others are checked pair by pair (:func:`left_out_pairs`, no storage). A pair
   with ``r_ij <= 0`` becomes a candidate, and 2-4 run again.

Then ``(-a, D)`` is an optimal dual of the whole problem, the optimal matchings
are exactly the perfect matchings of the tight candidates (``r = 0``), and the
lowest-index one among them is found as the dense solver finds it, on the
sparse graph (:func:`lex_smallest_sparse`). Integer arithmetic throughout: no
tolerance decides what is tied.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np
from scipy.spatial import cKDTree

jit = numba.njit(cache=True, nogil=True)


class Candidates(NamedTuple):
    """The candidate pairs, rows (UAVs) in CSR: row ``i``'s columns (regions) are ``cols[indptr[i]:indptr[i+1]]``,
    the pairs' hops ``hop``. (A NamedTuple: the kernels take it whole, a few calls per allocation.)"""

    indptr: np.ndarray
    cols: np.ndarray
    hop: np.ndarray


class Buckets(NamedTuple):
    """The regions' cells ``(k, 2)`` and their buckets: bucket ``b`` holds ``cols[ptr[b]:ptr[b+1]]`` inside the
    bounding box ``box[b] = (x_lo, x_hi, y_lo, y_hi)``."""

    cells: np.ndarray
    ptr: np.ndarray
    cols: np.ndarray
    box: np.ndarray

#: Candidates per UAV at first: its 32 nearest regions (fewer made the first matching so far from the optimum
#: that its proof added hundreds of pairs per UAV; more made every auction slower).
FIRST_CANDIDATES = 32
LOWEST = -(2**62)  # below every bid value


@jit
def auction(C, price, mate, owner, eps, budget):
    """A perfect matching of least total ``C.hop`` on the candidates ``C`` (one must exist), in ``mate`` (row -> column)
    and ``owner`` (column -> row); returns False if it needed more than ``budget`` bids (then stop: ``price``,
    ``mate`` and ``owner`` hold a half-way state).

    Forward auction with epsilon-scaling (Bertsekas) in integers: the benefits are
    ``-hop * (k + 1)``, so that at ``eps = 1`` a matching within ``k * eps`` of the optimum
    is optimal. A warm start keeps the prices and the rows of ``mate`` that are still
    within ``eps`` of their best column; each later phase (``eps`` / 5, down to 1) starts
    with every row free.
    """
    indptr, cols, hop = C.indptr, C.cols, C.hop
    k = len(mate)
    scale = k + 1
    spread = 1
    for e in range(len(hop)):
        spread = max(spread, hop[e] * scale)
    big = 4 * spread * (k + 1)  # the second best of a row with one candidate
    queue = np.empty(k, dtype=np.int64)
    bids = 0
    first = True
    while True:
        count = 0
        for i in range(k):
            if first and mate[i] >= 0:
                best, mine = LOWEST, LOWEST
                for e in range(indptr[i], indptr[i + 1]):
                    v = -hop[e] * scale - price[cols[e]]
                    best = max(best, v)
                    if cols[e] == mate[i]:
                        mine = v
                if mine >= best - eps:
                    continue  # still eps-happy: keeps its column
                owner[mate[i]] = -1
            elif not first and mate[i] >= 0:
                owner[mate[i]] = -1
            mate[i] = -1
            queue[count] = i
            count += 1
        first = False
        head = 0
        while count:
            bids += 1
            if bids > budget:
                return False
            i = queue[head]
            head = (head + 1) % k
            count -= 1
            best, second, bj = LOWEST, LOWEST, -1
            for e in range(indptr[i], indptr[i + 1]):
                v = -hop[e] * scale - price[cols[e]]
                if v > best:
                    second = best
                    best = v
                    bj = cols[e]
                elif v > second:
                    second = v
            if indptr[i + 1] - indptr[i] == 1:
                second = best - big
            price[bj] += best - second + eps
            old = owner[bj]
            owner[bj] = i
            mate[i] = bj
            if old >= 0:
                mate[old] = -1
                queue[(head + count) % k] = old
                count += 1
        if eps == 1:
            return True
        eps = max(1, eps // 5)


@jit
def column_potentials(C, mate, mate_hop):
    """Shortest distances ``D`` (int, ``<= 0``) from a virtual source to every column of the exchange graph.

    Column ``mate[r]`` -> column ``j`` costs ``hop[r, j] - hop[r, mate[r]]`` for every
    candidate ``(r, j)`` (rows in CSR: ``cols[indptr[r]:indptr[r+1]]``, hops ``hop``).
    Queue-based Bellman-Ford; it ends because ``mate`` is optimal (no negative cycle).
    """
    indptr, cols, hop = C.indptr, C.cols, C.hop
    k = len(mate)
    owner = np.empty(k, dtype=np.int64)
    for i in range(k):
        owner[mate[i]] = i
    d = np.zeros(k, dtype=np.int64)
    queued = np.ones(k, dtype=np.bool_)
    queue = np.arange(k)  # a ring: each column is in it at most once
    head, count = 0, k
    while count:
        c = queue[head]
        head = (head + 1) % k
        count -= 1
        queued[c] = False
        r = owner[c]
        base = d[c] - mate_hop[r]
        for e in range(indptr[r], indptr[r + 1]):
            j = cols[e]
            alt = base + hop[e]
            if alt < d[j]:
                d[j] = alt
                if not queued[j]:
                    queued[j] = True
                    queue[(head + count) % k] = j
                    count += 1
    return d


@jit
def left_out_pairs(uav_cells, R, a, d, C, out):
    """Every pair outside the candidates ``C`` whose reduced cost ``a_i + h_ij - d_j`` is ``<= 0``.

    Regions come in buckets (:class:`Buckets` ``R``): a bucket whose bound clears row ``i`` is skipped.
    Writes up to ``len(out)`` pairs into ``out`` and returns how many there are (more than
    ``len(out)``: call again with room for all).
    """
    indptr, cols = C.indptr, C.cols
    region_cells, bucket_ptr, bucket_cols, box = R.cells, R.ptr, R.cols, R.box
    k = len(d)
    nb = len(bucket_ptr) - 1
    top = np.empty(nb, dtype=np.int64)  # max d over each bucket
    for b in range(nb):
        m = -(2**62)
        for e in range(bucket_ptr[b], bucket_ptr[b + 1]):
            m = max(m, d[bucket_cols[e]])
        top[b] = m
    stamp = np.zeros(k, dtype=np.int64)
    n = 0
    for i in range(k):
        for e in range(indptr[i], indptr[i + 1]):
            stamp[cols[e]] = i + 1
        px, py, ai = uav_cells[i, 0], uav_cells[i, 1], a[i]
        for b in range(nb):
            dx = max(box[b, 0] - px, 0, px - box[b, 1])
            dy = max(box[b, 2] - py, 0, py - box[b, 3])
            if ai + dx + dy - top[b] >= 1:
                continue
            for e in range(bucket_ptr[b], bucket_ptr[b + 1]):
                j = bucket_cols[e]
                if stamp[j] != i + 1 and ai + abs(px - region_cells[j, 0]) + abs(py - region_cells[j, 1]) - d[j] <= 0:
                    if n < len(out):
                        out[n, 0] = i
                        out[n, 1] = j
                    n += 1
    return n


@jit
def lex_smallest_sparse(indptr, cols, mate):
    """The perfect matching of the graph ``(indptr, cols)`` (rows in CSR, columns sorted within a row) that
    gives row 0 the lowest column, then row 1, and so on; ``mate`` is any perfect matching of it, changed in place.

    :func:`uavsim_plugins.allocation.lex_smallest_perfect_matching` on a sparse graph:
    the same searches in the same order, over a row's edges instead of all ``k`` columns.
    """
    k = len(mate)
    owner = np.empty(k, dtype=np.int64)
    for i in range(k):
        owner[mate[i]] = i
    fixed = np.zeros(k, dtype=np.bool_)
    seen = np.zeros(k, dtype=np.int64)
    parent = np.empty(k, dtype=np.int64)
    queue = np.empty(k, dtype=np.int64)
    for i in range(k):
        c = mate[i]
        for e in range(indptr[i], indptr[i + 1]):
            j = cols[e]
            if j >= c:
                break
            if fixed[j] or seen[j] == i + 1:
                continue
            seen[j] = i + 1
            parent[j] = -1
            head, tail = 0, 1
            queue[0] = j
            found = False
            while head < tail and not found:
                col = queue[head]
                head += 1
                r = owner[col]
                for e2 in range(indptr[r], indptr[r + 1]):
                    nxt = cols[e2]
                    if not fixed[nxt] and seen[nxt] != i + 1:
                        seen[nxt] = i + 1
                        parent[nxt] = col
                        if nxt == c:
                            found = True
                            break
                        queue[tail] = nxt
                        tail += 1
            if found:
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


def _hops(uav_cells, region_cells, rows, cols) -> np.ndarray:
    p, c = uav_cells[rows], region_cells[cols]
    return np.abs(p[:, 0] - c[:, 0]) + np.abs(p[:, 1] - c[:, 1])


def _z_order(cells) -> np.ndarray:
    """Ranks along a Z-curve (bits of x and y interleaved): nearby cells get nearby ranks, mostly."""
    code = np.zeros(len(cells), dtype=np.int64)
    x, y = cells[:, 0] - cells[:, 0].min(), cells[:, 1] - cells[:, 1].min()
    for bit in range(31):
        code |= ((x >> bit) & 1) << (2 * bit) | ((y >> bit) & 1) << (2 * bit + 1)
    return np.argsort(code, kind="stable")


def _buckets(region_cells, per: int = 16):
    """Regions in square buckets of about ``per``: ``(bucket_ptr, bucket_cols, box)``."""
    lo = region_cells.min(axis=0)
    span = region_cells.max(axis=0) - lo + 1
    side = max(1, int(np.ceil(np.sqrt(span[0] * span[1] * per / len(region_cells)))))
    q = (region_cells - lo) // side
    bx, by = q[:, 0], q[:, 1]
    nby = int(span[1] // side + 1)
    b = bx * nby + by
    order = np.argsort(b, kind="stable")
    nb = int(b.max()) + 1
    ptr = np.searchsorted(b[order], np.arange(nb + 1))
    box = np.empty((nb, 4), dtype=np.int64)
    box[:, 0] = box[:, 2] = 2**40
    box[:, 1] = box[:, 3] = -(2**40)
    np.minimum.at(box[:, 0], b, region_cells[:, 0])
    np.maximum.at(box[:, 1], b, region_cells[:, 0])
    np.minimum.at(box[:, 2], b, region_cells[:, 1])
    np.maximum.at(box[:, 3], b, region_cells[:, 1])
    return ptr, order.astype(np.int64), box


def canonical_matching(uav_cells, region_cells) -> np.ndarray:
    """Among the perfect matchings of least total Manhattan hops, the one that gives UAV 0 the lowest column
    (region ``region_cells[j]`` is column ``j``), then UAV 1, and so on: ``mate[i]``, a column per UAV.

    Exact (see the module doc); memory grows with the candidate pairs (about 35-75 per UAV), time
    with them and with ``k^2 / 16`` bucket bounds for the proof.
    """
    uav_cells = np.ascontiguousarray(uav_cells, dtype=np.int64)
    region_cells = np.ascontiguousarray(region_cells, dtype=np.int64)
    k = len(uav_cells)
    _, near = cKDTree(region_cells).query(uav_cells, k=min(k, FIRST_CANDIDATES), p=1)
    near = near.reshape(k, -1)
    rough = np.empty(k, dtype=np.int64)
    rough[_z_order(uav_cells)] = _z_order(region_cells)  # a perfect matching of nearby-ish pairs
    key = np.concatenate([(np.arange(k)[:, None] * k + near).ravel(), np.arange(k) * k + rough])
    buckets = Buckets(region_cells, *_buckets(region_cells))
    price = np.zeros(k, dtype=np.int64)
    mate = np.full(k, -1, dtype=np.int64)
    owner = np.full(k, -1, dtype=np.int64)
    added = -1  # pairs added by the last proof (-1: none yet, a cold start)
    while True:
        key = np.sort(key)
        key = key[np.r_[True, key[1:] != key[:-1]]]  # CSR order, each pair once
        rows, cols = key // k, key % k
        hop = _hops(uav_cells, region_cells, rows, cols)
        indptr = np.searchsorted(rows, np.arange(k + 1))
        C = Candidates(indptr, cols, hop)
        if added < 0:
            auction(C, price, mate, owner, max(1, int(hop.max()) * (k + 1) // 4), 2**62)
        else:
            # Warm: the former prices and matching. At eps = 1 at once when few pairs came in (measured at
            # 10,000 UAVs: 223 bids for 826 new pairs), else from one hop down (27,212 new pairs: 0.74 M bids
            # against 1.09 M cold; at eps = 1 at once they took 108 M).
            saved = price.copy(), mate.copy(), owner.copy()
            if not auction(C, price, mate, owner, 1, 1000 + 4 * added):
                price[:], mate[:], owner[:] = saved
                auction(C, price, mate, owner, k + 1, 2**62)
        mate_hop = _hops(uav_cells, region_cells, np.arange(k), mate)
        d = column_potentials(C, mate, mate_hop)
        a = d[mate] - mate_hop
        out = np.empty((4 * k, 2), dtype=np.int64)
        n = left_out_pairs(uav_cells, buckets, a, d, C, out)
        if n > len(out):
            out = np.empty((n, 2), dtype=np.int64)
            n = left_out_pairs(uav_cells, buckets, a, d, C, out)
        if n == 0:
            break
        key = np.concatenate([key, out[:n, 0] * k + out[:n, 1]])
        added = n
    tight = a[rows] + hop - d[cols] == 0
    tight_ptr = np.searchsorted(rows[tight], np.arange(k + 1))
    return lex_smallest_sparse(tight_ptr, np.ascontiguousarray(cols[tight]), mate)
