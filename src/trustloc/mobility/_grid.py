"""Compiled cell-grid (uniform grid hashing) fixed-radius neighbour search.

Space is cut into cubic cells of side ``radius``; the anchors are counting-sorted by cell,
and each query looks at the anchors of the 27 cells around its own: every anchor within
``radius`` lies in one of them. One pass over the queries, in cell order (neighbouring
queries read the same cells), writes each slice's rows into its own growing buffer; the
rows are then copied into compressed rows in query order (CSR: ``offsets (Q + 1,)``,
``cols``, ``dist``), each row sorted by (distance, anchor index). Cost O(n) at a fixed
density, against O(n log n) for the k-d tree, and no Python-level pair arrays: at
1,000,000 UAVs this replaces a 7.8 s ``cKDTree.sparse_distance_matrix`` pass
(``docs/performance.md``).

A pair is a neighbour when ``dx² + dy² + dz² <= radius²`` (summed in that order) and its
distance is the square root of that sum — the test and the arithmetic of
:class:`scipy.spatial.cKDTree` (Minkowski p = 2), so both searches return the same pairs
and the same distances (``tests/test_grid_neighbors.py`` checks it bit for bit).

Independent runs (leading batch axes of :func:`~trustloc.mobility.neighbors.neighbors`)
share one grid: run ``b``'s cells are shifted along x by ``b (gx + 1)`` cells, so the cells
of two runs are never adjacent and runs never see each other.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .. import _numba_cache  # noqa: F401  (first: kernels cached by content)
from .._threads import _executor, resolve_threads, run_rows, split

#: the grid is used while it has at most this many cells per point (else the k-d tree)
MAX_CELLS_PER_POINT = 8


@njit(cache=True, nogil=True)
def _cells(p, run, lo, inv_r, gx, gy, gz, out):
    """Linear cell id of every point: ((run (gx + 1) + ix) gy + iy) gz + iz."""
    for i in range(p.shape[0]):
        b = run[i]
        ix = int((p[i, 0] - lo[b, 0]) * inv_r)
        iy = int((p[i, 1] - lo[b, 1]) * inv_r)
        iz = int((p[i, 2] - lo[b, 2]) * inv_r)
        ix = min(max(ix, 0), gx - 1)
        iy = min(max(iy, 0), gy - 1)
        iz = min(max(iz, 0), gz - 1)
        out[i] = ((b * (gx + 1) + ix) * gy + iy) * gz + iz


@njit(cache=True, nogil=True)
def _bucket(cell, n_cells):
    """Counting sort of points by cell: ``start (n_cells + 1,)`` and the sorted order."""
    start = np.zeros(n_cells + 1, np.int64)
    for i in range(cell.shape[0]):
        start[cell[i] + 1] += 1
    for c in range(n_cells):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(cell.shape[0], np.int64)
    for i in range(cell.shape[0]):
        c = cell[i]
        order[fill[c]] = i
        fill[c] += 1
    return start, order


@njit(cache=True, nogil=True, inline="always")
def _visit(i, q, qcell, a_sorted, order, start, gx1, gy, gz, r2, exclude_self, write,
           cols, dist, at):
    """Count (``write`` False) or write the neighbours of query ``i``; returns the count."""
    c = qcell[i]
    iz = c % gz
    iy = (c // gz) % gy
    ix = c // (gz * gy)            # includes the run offset b (gx + 1)
    qx = q[i, 0]
    qy = q[i, 1]
    qz = q[i, 2]
    k = 0
    for jx in range(ix - 1, ix + 2):
        if jx < 0 or jx >= gx1:
            continue
        for jy in range(max(iy - 1, 0), min(iy + 2, gy)):
            base = (jx * gy + jy) * gz
            for jz in range(max(iz - 1, 0), min(iz + 2, gz)):
                cc = base + jz
                for s in range(start[cc], start[cc + 1]):
                    dx = qx - a_sorted[s, 0]
                    dy = qy - a_sorted[s, 1]
                    dz = qz - a_sorted[s, 2]
                    d2 = dx * dx + dy * dy + dz * dz
                    if write:
                        if d2 <= r2:
                            j = order[s]
                            if exclude_self and j == i:
                                continue
                            cols[at + k] = j
                            dist[at + k] = math.sqrt(d2)
                            k += 1
                    else:   # branch-free count (about a third of the candidates pass)
                        k += (d2 <= r2) & ((not exclude_self) | (order[s] != i))
    return k


@njit(cache=True, nogil=True)
def _fill_buffer(lo_i, hi_i, qorder, q, qcell, a_sorted, order, start, gx1, gy, gz, r2,
                 exclude_self, bound, counts, rowpos):
    """One pass for the queries ``qorder[lo_i:hi_i]``: their sorted rows, back to back.

    Rows go into a buffer of this slice (grown by doubling; ``bound`` is an upper bound of
    one row's length); ``counts[i]`` and ``rowpos[i]`` (start of row ``i`` in the buffer)
    are written for each query. Returns the used part of the buffer (cols, dist).
    """
    cap = max(16, 2 * bound + 16 * (hi_i - lo_i))
    cols = np.empty(cap, np.int64)
    dist = np.empty(cap)
    used = 0
    for t in range(lo_i, hi_i):
        i = qorder[t]
        if used + bound > cols.shape[0]:
            new_cap = max(2 * cols.shape[0], used + bound)
            c2 = np.empty(new_cap, np.int64)
            d2 = np.empty(new_cap)
            c2[:used] = cols[:used]
            d2[:used] = dist[:used]
            cols = c2
            dist = d2
        k = _visit(i, q, qcell, a_sorted, order, start, gx1, gy, gz, r2, exclude_self,
                   True, cols, dist, used)
        for u in range(used + 1, used + k):
            dv = dist[u]
            cv = cols[u]
            v = u - 1
            while v >= used and (dist[v] > dv or (dist[v] == dv and cols[v] > cv)):
                dist[v + 1] = dist[v]
                cols[v + 1] = cols[v]
                v -= 1
            dist[v + 1] = dv
            cols[v + 1] = cv
        counts[i] = k
        rowpos[i] = used
        used += k
    return cols[:used], dist[:used]


@njit(cache=True, nogil=True)
def _scatter_rows(lo_i, hi_i, offsets, rowpos, buf_cols, buf_dist, cols, dist):
    """Rows ``lo_i..hi_i-1`` from the joined slice buffers into query-order CSR."""
    for i in range(lo_i, hi_i):
        o = offsets[i]
        p = rowpos[i]
        for j in range(offsets[i + 1] - o):
            cols[o + j] = buf_cols[p + j]
            dist[o + j] = buf_dist[p + j]


def grid_shape(q, a, qrun, arun, n_runs, radius):
    """Per-run lower corners and the cell counts ``(lo, gx, gy, gz, n_cells)``."""
    lo = np.full((n_runs, 3), np.inf)
    hi = np.full((n_runs, 3), -np.inf)
    for p, run in ((q, qrun), (a, arun)) if a is not q else ((q, qrun),):
        if not p.shape[0]:
            continue
        if n_runs > 1:
            np.minimum.at(lo, run, p)
            np.maximum.at(hi, run, p)
        else:
            for k in range(3):      # a column at a time: ~7x faster than min(axis=0) on (n, 3)
                lo[0, k] = min(lo[0, k], p[:, k].min())
                hi[0, k] = max(hi[0, k], p[:, k].max())
    lo = np.where(np.isfinite(lo), lo, 0.0)
    hi = np.where(np.isfinite(hi), hi, 0.0)
    ext = np.max(hi - lo, axis=0)
    g = np.floor(ext / radius).astype(np.int64) + 1
    gx, gy, gz = int(g[0]), int(g[1]), int(g[2])
    return lo, gx, gy, gz, n_runs * (gx + 1) * gy * gz


def cell_order(p, radius: float):
    """Points sorted by grid cell (side ``radius``; ties by index): a permutation.

    Points numbered in this order are numbered by place: the neighbours of consecutive
    points are close in memory too, which the neighbour search and every pass over the
    links read at cache speed (a swarm numbered at random reads them at random).
    """
    p = np.ascontiguousarray(p, dtype=np.float64)
    z = np.zeros(p.shape[0], np.int64)
    lo, gx, gy, gz, n_cells = grid_shape(p, p, z, z, 1, float(radius))
    if not grid_fits(p.shape[0], n_cells):
        return np.arange(p.shape[0])
    cell = np.empty(p.shape[0], np.int64)
    _cells(p, z, lo, 1.0 / float(radius), gx, gy, gz, cell)
    return _bucket(cell, n_cells)[1]


def grid_fits(n_points: int, n_cells: int) -> bool:
    """Whether a dense grid of ``n_cells`` is worth it for ``n_points`` points."""
    return n_cells <= MAX_CELLS_PER_POINT * max(n_points, 1024)


def grid_pairs(q, a, radius: float, *, exclude_self: bool, qrun=None, arun=None,
               n_runs: int = 1, shape=None, threads=None, func: str = "neighbors"):
    """Neighbour lists by the cell grid, as CSR ``(offsets, cols, dist)``.

    Parameters
    ----------
    q : ndarray, shape (Q, 3)
    a : ndarray, shape (M, 3)
    radius : float
    exclude_self : bool
        Drop anchor ``i`` from query ``i`` (flat indices).
    qrun, arun : ndarray of int64, optional
        Run of each query / anchor (default all 0).
    n_runs : int
    shape : tuple, optional
        :func:`grid_shape`'s result, when the caller computed it already.
    threads : int, optional
        Threads of the two passes over the queries (rows are independent: identical
        output for any number).

    Returns
    -------
    offsets : ndarray of int64, shape (Q + 1,)
    cols : ndarray of int64, shape (nnz,)
        Flat anchor indices, each row sorted by (distance, index).
    dist : ndarray, shape (nnz,)
    """
    same = q is a
    q = np.ascontiguousarray(q, dtype=np.float64)
    a = q if same else np.ascontiguousarray(a, dtype=np.float64)
    Q, M = q.shape[0], a.shape[0]
    qrun = np.zeros(Q, np.int64) if qrun is None else np.ascontiguousarray(qrun, np.int64)
    arun = np.zeros(M, np.int64) if arun is None else np.ascontiguousarray(arun, np.int64)
    r = float(radius)
    lo, gx, gy, gz, n_cells = shape if shape is not None else grid_shape(q, a, qrun, arun,
                                                                          n_runs, r)
    inv_r = 1.0 / r
    acell = np.empty(M, np.int64)
    qcell = np.empty(Q, np.int64)
    _cells(a, arun, lo, inv_r, gx, gy, gz, acell)
    _cells(q, qrun, lo, inv_r, gx, gy, gz, qcell)
    start, order = _bucket(acell, n_cells)
    a_sorted = a[order]
    # queries in cell order: consecutive queries read the same cells (cache locality);
    # the output rows stay in query order
    qorder = order if q is a else _bucket(qcell, n_cells)[1]
    gx1 = n_runs * (gx + 1)
    r2 = r * r
    counts = np.empty(Q, np.int64)
    rowpos = np.empty(Q, np.int64)
    work = max(1, int(round(27 * M / max(n_cells, 1))))   # candidates per query, about
    cell_max = int(np.max(start[1:] - start[:-1])) if n_cells else 0
    bound = cell_max * 3 * min(3, gy) * min(3, gz)         # no row is longer than this
    common = (qorder, q, qcell, a_sorted, order, start, gx1, gy, gz, r2, bool(exclude_self),
              bound, counts, rowpos)
    parts = split(Q, resolve_threads(threads, func), work) if Q else [(0, 0)]
    bufs = [None] * len(parts)

    def one(s):
        bufs[s] = _fill_buffer(*parts[s], *common)

    if len(parts) == 1:
        one(0)
    else:
        pool = _executor(len(parts) - 1)
        futures = [pool.submit(one, s) for s in range(1, len(parts))]
        one(0)
        for f in futures:
            f.result()
    # one buffer: shift each slice's row starts by the slice's base
    base = 0
    for s, (lo_s, hi_s) in enumerate(parts):
        if s:
            rowpos[qorder[lo_s:hi_s]] += base
        base += bufs[s][0].shape[0]
    buf_cols = bufs[0][0] if len(parts) == 1 else np.concatenate([b[0] for b in bufs])
    buf_dist = bufs[0][1] if len(parts) == 1 else np.concatenate([b[1] for b in bufs])
    offsets = np.zeros(Q + 1, np.int64)
    np.cumsum(counts, out=offsets[1:])
    if np.array_equal(rowpos, offsets[:-1]):
        # queries numbered in cell order (cell_order): the buffer already is the CSR
        return offsets, buf_cols, buf_dist
    nnz = int(offsets[-1])
    cols = np.empty(nnz, np.int64)
    dist = np.empty(nnz)
    run_rows(_scatter_rows, (offsets, rowpos, buf_cols, buf_dist, cols, dist), Q, threads,
             func, work_per_row=16)
    return offsets, cols, dist


@njit(cache=True, nogil=True)
def _pad(lo_i, hi_i, offsets, cols, dist, idx, dm):
    K = idx.shape[1]
    for i in range(lo_i, hi_i):
        o = offsets[i]
        k = min(offsets[i + 1] - o, K)
        for j in range(k):
            idx[i, j] = cols[o + j]
            dm[i, j] = dist[o + j]
        for j in range(k, K):
            idx[i, j] = -1
            dm[i, j] = np.inf


def pad_rows(offsets, cols, dist, max_neighbors=None, threads=None, func="neighbors"):
    """CSR rows to padded ``(idx, mask, dist)`` of width max(count) (capped)."""
    Q = offsets.shape[0] - 1
    counts = np.diff(offsets)
    K = int(counts.max()) if Q and counts.size else 0
    if max_neighbors is not None:
        K = min(K, int(max_neighbors))
    idx = np.empty((Q, K), np.int64)
    dm = np.empty((Q, K))
    run_rows(_pad, (offsets, cols, dist, idx, dm), Q, threads, func, work_per_row=K + 1)
    return idx, idx >= 0, dm


@njit(cache=True, nogil=True)
def _gather(lo_i, hi_i, rows, offsets, cols, link_vals, point_vals, idx, vals, pts):
    """CSR rows ``rows[lo_i:hi_i]`` of the links into slots ``lo_i..hi_i-1`` (padded)."""
    K = idx.shape[1]
    F = pts.shape[2]
    for r in range(lo_i, hi_i):
        o = offsets[rows[r]]
        k = offsets[rows[r] + 1] - o
        for j in range(k):
            c = cols[o + j]
            idx[r, j] = c
            vals[r, j] = link_vals[o + j]
            for f in range(F):
                pts[r, j, f] = point_vals[c, f]
        for j in range(k, K):
            idx[r, j] = -1
            vals[r, j] = 0.0
            for f in range(F):
                pts[r, j, f] = 0.0


def gather_links(offsets, cols, link_vals, point_vals, rows, threads=None,
                 func: str = "localize_swarm", buffers=None):
    """Padded links of the CSR rows ``rows``: ``idx (R, K)``, ``vals (R, K)``, ``pts (R, K, F)``.

    Slot row ``r`` holds CSR row ``rows[r]``. ``K`` is the largest row length among those
    rows (rows of similar length waste fewer slots); ``vals`` takes ``link_vals`` (one per
    CSR pair, 0 in unused slots), ``pts`` the rows of ``point_vals (M, F)`` of each pair's
    anchor (0 in unused slots), ``idx`` the anchor (-1 in unused slots).

    ``buffers``: optional flat ``(int64, float64, float64)`` arrays of at least ``R K``,
    ``R K`` and ``R K F`` elements that the outputs are views of (a caller gathering chunk
    after chunk reuses them instead of faulting in fresh pages for every chunk).
    """
    rows = np.ascontiguousarray(rows, np.int64)
    R = rows.shape[0]
    K = int(np.max(offsets[rows + 1] - offsets[rows])) if R > 0 else 0
    pv = np.ascontiguousarray(point_vals, dtype=np.float64)
    pv = pv.reshape(pv.shape[0], -1)
    F = pv.shape[1]
    if buffers is None:
        idx = np.empty((R, K), np.int64)
        vals = np.empty((R, K))
        pts = np.empty((R, K, F))
    else:
        idx = buffers[0][:R * K].reshape(R, K)
        vals = buffers[1][:R * K].reshape(R, K)
        pts = buffers[2][:R * K * F].reshape(R, K, F)
    run_rows(_gather, (rows, offsets, cols, np.ascontiguousarray(link_vals, np.float64), pv,
                       idx, vals, pts), R, threads, func, work_per_row=K + 1)
    return idx, vals, pts
