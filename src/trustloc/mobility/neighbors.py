"""Who hears whom: fixed-radius neighbour search for swarms of any size.

3GPP Rel-17 lets a UAV broadcast its position within at least 50 m (Sec. I of the paper), so
a target localizes itself from the anchors within ``radius_m = 50``. The default search is
a compiled cell grid (:mod:`trustloc.mobility._grid`, O(n) for n UAVs at a fixed density,
on every core); for very sparse maps, a k-d tree (:class:`scipy.spatial.cKDTree`, O(n log n))
whose pairs are packed into padded ``(Q, K)`` arrays without a Python loop over queries
(one integer sort on a combined (query, distance) key, rank within a query by ``cumsum``).
Both give the same pairs, order and distances.

Leading batch axes (independent runs) are handled by one tree: run ``b`` is translated by
``b`` times a shift larger than every run's extent plus the radius, so runs can never see
each other, and the flat indices are mapped back.
"""

from __future__ import annotations

import math

import numpy as np

from .._validate import as_float_array, check_choice, check_positive
from ..errors import InputError, bad_param
from . import _grid

__all__ = ["neighbors", "neighbor_lists", "neighbors_bruteforce", "take_neighbors", "density_box",
           "mean_neighbors_uniform", "REFERENCE_DENSITY"]

#: search methods of :func:`neighbors`
NEIGHBOR_METHODS = ("auto", "grid", "kdtree")

#: tab:setup2: 100 UAVs in a [300, 300, 10] m map.
REFERENCE_DENSITY = (100, (300.0, 300.0, 10.0))


def _pack(rows: np.ndarray, cols: np.ndarray, dist: np.ndarray, n_rows: int,
          max_neighbors: int | None):
    """Pack (row, col, dist) triplets into padded arrays, nearest first, ties by index.

    One sort: ``argsort`` of a single 63-bit integer key, the row in the high bits and the
    bit pattern of the distance (order-preserving for non-negative floats) in the low bits,
    shortened by the bits the row needs. The key orders by (row, distance) up to the dropped
    low mantissa bits (relative 2^-35 at 10^5 rows); pairs with equal keys, in practice only
    exact distance ties, are put in (distance, index) order by a ``lexsort`` of those pairs
    alone. The rank within a row then comes from ``cumsum`` of the counts and the pairs are
    scattered into ``(n_rows, K)`` slots. Replaces a stable sort by row followed by a
    per-row ``lexsort`` by (distance, index); same output, faster (see
    ``docs/performance.md``).
    """
    if rows.size:
        nb = max(int(n_rows - 1).bit_length(), 1)          # bits of the row index
        # +0.0 turns -0.0 into +0.0, so the sign bit is 0 and the bits sort like the values
        dbits = (np.asarray(dist, dtype=np.float64) + 0.0).view(np.uint64)
        key = (rows.astype(np.uint64) << np.uint64(63 - nb)) | (dbits >> np.uint64(nb))
        o = np.argsort(key)
        ks = key[o]
        eq = ks[1:] == ks[:-1]
        if eq.any():
            # equal keys (same row, distances equal up to the dropped bits): exact order
            tied = np.zeros(o.size, dtype=bool)
            tied[1:] = eq
            tied[:-1] |= eq
            pos = np.flatnonzero(tied)
            grp = np.concatenate(([0], np.cumsum(~eq)))[pos]   # run of equal keys
            ot = o[pos]
            o[pos] = ot[np.lexsort((cols[ot], dist[ot], grp))]
        cols, dist = cols[o], dist[o]
    counts = np.bincount(rows, minlength=n_rows)
    k = int(counts.max()) if rows.size else 0
    idx = np.full((n_rows, k), -1, dtype=np.int64)
    dm = np.full((n_rows, k), np.inf)
    if rows.size:
        # sorted pair j of row r (rank j - start_r) goes to flat slot r K + j - start_r
        starts = np.cumsum(counts) - counts
        flat = np.arange(rows.size) + np.repeat(np.arange(n_rows) * k - starts, counts)
        idx.reshape(-1)[flat] = cols
        dm.reshape(-1)[flat] = dist
    if max_neighbors is not None and k > max_neighbors:
        idx = np.ascontiguousarray(idx[:, :max_neighbors])
        dm = np.ascontiguousarray(dm[:, :max_neighbors])
        k = max_neighbors
    return idx, idx >= 0, dm


def neighbors(query_pos_m, anchor_pos_m, radius_m: float = 50.0, *,
              max_neighbors: int | None = None, exclude_self: bool = False,
              method: str = "auto", threads: int | None = None):
    """Anchors within ``radius_m`` of each query point, as padded arrays.

    Parameters
    ----------
    query_pos_m : array_like, shape (..., Q, 3)
        Query positions (m), e.g. targets. Leading axes are independent runs.
    anchor_pos_m : array_like, shape (..., M, 3)
        Anchor positions (m), same leading axes as ``query_pos_m``.
    radius_m : float
        Communication range (m); anchors at distance ``<= radius_m`` are neighbours.
        Default 50 m (3GPP Rel-17, Sec. I).
    max_neighbors : int, optional
        Keep only the ``max_neighbors`` nearest ones.
    exclude_self : bool
        The queries are the anchors themselves (``Q == M``, query ``i`` is anchor ``i``):
        drop anchor ``i`` from query ``i``'s list ("every UAV localizes itself from the
        others"). Other anchors at distance 0 are kept.
    method : {"auto", "grid", "kdtree"}
        ``"grid"``: the compiled cell grid of :mod:`trustloc.mobility._grid` (O(n), on
        ``threads`` threads); ``"kdtree"``: :class:`scipy.spatial.cKDTree`; ``"auto"``
        (default): the grid unless it would need more than
        ``MAX_CELLS_PER_POINT`` cells per point (points spread over a map much larger
        than ``radius_m``), then the k-d tree. Both return the same pairs, order and
        distances (tested).
    threads : int, optional
        Threads of the grid search (default ``TRUSTLOC_THREADS`` or every core); the
        output does not depend on it.

    Returns
    -------
    idx : ndarray of int64, shape (..., Q, K)
        Anchor indices (into the ``M`` axis of the same run), nearest first (ties by index),
        ``-1`` in unused slots. ``K`` is the largest neighbour count (capped by
        ``max_neighbors``); ``K`` may be 0.
    mask : ndarray of bool, shape (..., Q, K)
        True in used slots.
    dist_m : ndarray, shape (..., Q, K)
        Distances (m); ``inf`` in unused slots.

    Notes
    -----
    Cost of the grid: one counting sort of the anchors by cell and two passes over the
    queries, each looking at the 27 cells around it: O(Q + M) at fixed density. Cost of the
    k-d tree: two k-d tree builds O((Q + M) log(Q + M)), one dual-tree
    ``sparse_distance_matrix`` pass for all pairs within the radius and one integer sort of
    the pairs on a combined (query, distance) key: O(n log n) at fixed density. Measured
    timings (1k / 10k / 100k UAVs) are in ``docs/repro/mobility.md``.

    Examples
    --------
    >>> import numpy as np
    >>> p = np.array([[0.0, 0, 0], [10, 0, 0], [100, 0, 0]])
    >>> idx, mask, d = neighbors(p, p, 50.0, exclude_self=True)
    >>> idx.tolist(), float(d[0, 0])
    ([[1], [0], [-1]], 10.0)
    """
    func = "neighbors"
    check_choice(method, NEIGHBOR_METHODS, func, "method")
    q = as_float_array(query_pos_m, func, "query_pos_m", ndim_min=2, last=3)
    a = as_float_array(anchor_pos_m, func, "anchor_pos_m", ndim_min=2, last=3)
    check_positive(radius_m, func, "radius_m")
    if max_neighbors is not None:
        check_positive(max_neighbors, func, "max_neighbors", integer=True)
    if q.shape[:-2] != a.shape[:-2]:
        raise bad_param(func, "anchor_pos_m", f"an array with the leading (batch) axes "
                        f"{q.shape[:-2]} of query_pos_m", f"an array of shape {a.shape}")
    if exclude_self and q.shape[-2] != a.shape[-2]:
        raise InputError(f"The 'exclude_self' parameter of {func} needs as many queries as "
                         f"anchors (the queries are the anchors). Got Q={q.shape[-2]} and "
                         f"M={a.shape[-2]} instead.")
    batch = q.shape[:-2]
    n_b = math.prod(batch)
    Q, M = q.shape[-2], a.shape[-2]
    if method != "kdtree" and Q and M:
        found = _grid_neighbors(q.reshape(-1, 3), a.reshape(-1, 3), n_b, Q, M,
                                float(radius_m), exclude_self, max_neighbors, method, threads,
                                func)
        if found is not None:
            idx, mask, dm = found
            k = idx.shape[1]
            return (idx.reshape(batch + (Q, k)), mask.reshape(batch + (Q, k)),
                    dm.reshape(batch + (Q, k)))
    qf = q.reshape(n_b, Q, 3)
    af = a.reshape(n_b, M, 3)
    if n_b > 1:
        # place run b at b * shift along x: runs further apart than the radius never mix
        both_min = np.minimum(qf.min(axis=1, initial=np.inf), af.min(axis=1, initial=np.inf))
        both_max = np.maximum(qf.max(axis=1, initial=-np.inf), af.max(axis=1, initial=-np.inf))
        span = float(np.max(both_max[:, 0] - both_min[:, 0])) if Q and M else 0.0
        shift = np.zeros((n_b, 1, 3))
        shift[:, 0, 0] = (np.arange(n_b) * (span + 2.0 * radius_m + 1.0)
                          - np.nan_to_num(both_min[:, 0], posinf=0.0, neginf=0.0))
        qf = qf + shift
        af = af + shift
    qf = qf.reshape(-1, 3)
    af = af.reshape(-1, 3)
    n_q = qf.shape[0]
    if n_q == 0 or af.shape[0] == 0:
        k = 0
        return (np.full(batch + (Q, k), -1, np.int64), np.zeros(batch + (Q, k), bool),
                np.full(batch + (Q, k), np.inf))
    from scipy.spatial import cKDTree  # lazy: keeps `trustloc trajectory info` light

    # all pairs within the radius in one call: (i, j, distance) arrays, no per-query lists
    pairs = cKDTree(qf).sparse_distance_matrix(cKDTree(af), float(radius_m),
                                                output_type="ndarray")
    rows = pairs["i"].astype(np.int64, copy=False)
    cols = pairs["j"].astype(np.int64, copy=False)
    dist = pairs["v"].astype(np.float64, copy=False)
    # back to per-run indices
    run = rows // Q
    cols = cols - run * M
    if exclude_self:
        keep = cols != rows - run * Q
        rows, cols, dist, run = rows[keep], cols[keep], dist[keep], run[keep]
    if n_b > 1 and rows.size:
        # the shifted copies change distances by rounding only; recompute from the original
        # coordinates so that a run's result does not depend on its position in the batch
        dist = np.linalg.norm(q.reshape(-1, 3)[rows] - a.reshape(-1, 3)[cols + run * M], axis=1)
    idx, mask, dm = _pack(rows, cols, dist, n_q, max_neighbors)
    k = idx.shape[1]
    return idx.reshape(batch + (Q, k)), mask.reshape(batch + (Q, k)), dm.reshape(batch + (Q, k))


def _grid_neighbors(q, a, n_b, Q, M, radius, exclude_self, max_neighbors, method, threads,
                    func):
    """The grid search of :func:`neighbors` on flat arrays; None if the map is too sparse."""
    qrun = np.repeat(np.arange(n_b, dtype=np.int64), Q)
    arun = np.repeat(np.arange(n_b, dtype=np.int64), M)
    shape = _grid.grid_shape(q, a, qrun, arun, n_b, radius)
    if method == "auto" and not _grid.grid_fits(q.shape[0] + a.shape[0], shape[-1]):
        return None
    offsets, cols, dist = _grid.grid_pairs(q, a, radius, exclude_self=exclude_self, qrun=qrun,
                                           arun=arun, n_runs=n_b, shape=shape,
                                           threads=threads, func=func)
    if n_b > 1:   # flat anchor index -> index within the run
        cols -= np.repeat(qrun, np.diff(offsets)) * M
    return _grid.pad_rows(offsets, cols, dist, max_neighbors, threads, func)


def neighbor_lists(query_pos_m, anchor_pos_m, radius_m: float = 50.0, *,
                   exclude_self: bool = False, method: str = "auto",
                   threads: int | None = None):
    """Anchors within ``radius_m`` of each query as compressed rows (no padding).

    The same pairs, order and distances as :func:`neighbors` (single run), without the
    ``(Q, K)`` padding: what a whole swarm needs at 10^6 UAVs, where the padded arrays of
    the largest neighbourhood would cost more than the pairs themselves.

    Parameters
    ----------
    query_pos_m : array_like, shape (Q, 3)
    anchor_pos_m : array_like, shape (M, 3)
    radius_m, exclude_self, method, threads
        As :func:`neighbors`.

    Returns
    -------
    offsets : ndarray of int64, shape (Q + 1,)
        Row ``i`` is ``cols[offsets[i]:offsets[i + 1]]``.
    cols : ndarray of int64, shape (nnz,)
        Anchor indices, nearest first (ties by index).
    dist_m : ndarray, shape (nnz,)
        Distances (m).
    """
    func = "neighbor_lists"
    check_choice(method, NEIGHBOR_METHODS, func, "method")
    q = as_float_array(query_pos_m, func, "query_pos_m", ndim_min=2, last=3)
    a = as_float_array(anchor_pos_m, func, "anchor_pos_m", ndim_min=2, last=3)
    for name, x in (("query_pos_m", q), ("anchor_pos_m", a)):
        if x.ndim != 2:
            raise bad_param(func, name, "an array of shape (n, 3)", f"shape {x.shape}")
    check_positive(radius_m, func, "radius_m")
    if exclude_self and q.shape[0] != a.shape[0]:
        raise InputError(f"The 'exclude_self' parameter of {func} needs as many queries as "
                         f"anchors (the queries are the anchors). Got Q={q.shape[0]} and "
                         f"M={a.shape[0]} instead.")
    r = float(radius_m)
    if method != "kdtree" and q.shape[0] and a.shape[0]:
        z_q = np.zeros(q.shape[0], np.int64)
        z_a = np.zeros(a.shape[0], np.int64)
        shape = _grid.grid_shape(q, a, z_q, z_a, 1, r)
        if method == "grid" or _grid.grid_fits(q.shape[0] + a.shape[0], shape[-1]):
            return _grid.grid_pairs(q, a if a is not q else q, r, exclude_self=exclude_self,
                                    shape=shape, threads=threads, func=func)
    idx, mask, dm = neighbors(q, a, r, exclude_self=exclude_self, method="kdtree")
    offsets = np.zeros(q.shape[0] + 1, np.int64)
    np.cumsum(mask.sum(axis=1), out=offsets[1:])
    return offsets, idx[mask], dm[mask]


def neighbors_bruteforce(query_pos_m, anchor_pos_m, radius_m: float = 50.0, *,
                         max_neighbors: int | None = None, exclude_self: bool = False):
    """O(Q M) reference of :func:`neighbors` for a single run (used in tests).

    Parameters and returns as :func:`neighbors` (2-D inputs only).
    """
    q = np.asarray(query_pos_m, dtype=np.float64)
    a = np.asarray(anchor_pos_m, dtype=np.float64)
    d = np.linalg.norm(q[:, None, :] - a[None, :, :], axis=-1)
    ok = d <= radius_m
    if exclude_self:
        ok &= ~np.eye(q.shape[0], a.shape[0], dtype=bool)
    rows, cols = np.nonzero(ok)
    return _pack(rows.astype(np.int64), cols.astype(np.int64), d[rows, cols], q.shape[0],
                 max_neighbors)


def take_neighbors(values, idx, fill=0.0) -> np.ndarray:
    """Gather per-anchor values into neighbour slots, ``fill`` where ``idx == -1``.

    Parameters
    ----------
    values : array_like, shape (..., M, *F)
        One value (or feature vector) per anchor, leading axes as ``idx``'s.
    idx : ndarray of int, shape (..., Q, K)
        From :func:`neighbors`.
    fill : scalar
        Value of the unused slots (avoids the silent wrap-around of index -1).

    Returns
    -------
    ndarray, shape (..., Q, K, *F)
    """
    v = np.asarray(values)
    idx = np.asarray(idx)
    lead = idx.ndim - 2
    if v.shape[:lead] != idx.shape[:lead]:
        raise bad_param("take_neighbors", "values", f"leading axes {idx.shape[:lead]}",
                        f"an array of shape {v.shape}")
    safe = np.where(idx >= 0, idx, 0)
    feat = v.shape[lead + 1:]
    flat_idx = safe.reshape(idx.shape[:lead] + (-1,))
    ex = flat_idx.reshape(flat_idx.shape + (1,) * len(feat))
    out = np.take_along_axis(v, ex, axis=lead).reshape(idx.shape + feat)
    m = (idx >= 0).reshape(idx.shape + (1,) * len(feat))
    return np.where(m, out, fill)


def density_box(n_uav: int, reference=REFERENCE_DENSITY) -> tuple[float, float, float]:
    """Map size that keeps the ``tab:setup2`` density for ``n_uav`` UAVs.

    The height stays that of the reference map (10 m: a flat swarm); x and y scale with
    ``sqrt(n_uav / n_ref)``, so the density ``n / (Lx Ly Lz)`` is constant.

    Parameters
    ----------
    n_uav : int
        Number of UAVs, >= 1.
    reference : (int, (float, float, float))
        Reference count and map size (m); default ``(100, (300, 300, 10))`` (tab:setup2).

    Returns
    -------
    (float, float, float)
        Map size (m).

    Examples
    --------
    >>> density_box(400)
    (600.0, 600.0, 10.0)
    """
    check_positive(n_uav, "density_box", "n_uav", integer=True)
    n_ref, box = reference
    check_positive(n_ref, "density_box", "reference[0]", integer=True)
    b = as_float_array(box, "density_box", "reference[1]", last=3, nonneg=True).reshape(3)
    s = math.sqrt(n_uav / n_ref)
    return (float(b[0] * s), float(b[1] * s), float(b[2]))


def mean_neighbors_uniform(n_uav: int, box_m=(300.0, 300.0, 10.0),
                           radius_m: float = 50.0) -> float:
    """Mean number of other UAVs within ``radius_m`` of a UAV, uniform placement, no edges.

    For a slab of height ``h <= radius_m`` and a UAV at a uniform height in it, the mean
    volume of the ball inside the slab is ``pi (r^2 h - h^3 / 6)``; times the density of
    the ``n_uav - 1`` other UAVs. Horizontal map edges (which lower the count) are ignored,
    so this is an upper bound for a uniformly placed swarm.

    Parameters
    ----------
    n_uav : int
    box_m : (float, float, float)
        Map size (m), height ``box_m[2] <= radius_m``.
    radius_m : float

    Returns
    -------
    float

    Examples
    --------
    >>> round(mean_neighbors_uniform(100), 2)   # tab:setup2 map; the paper says "about 15"
    8.58
    """
    check_positive(n_uav, "mean_neighbors_uniform", "n_uav", integer=True)
    check_positive(radius_m, "mean_neighbors_uniform", "radius_m")
    b = as_float_array(box_m, "mean_neighbors_uniform", "box_m", last=3).reshape(3)
    h, r = float(b[2]), float(radius_m)
    if h > r:
        raise bad_param("mean_neighbors_uniform", "box_m", f"a height <= radius_m ({r})", h)
    vol = math.pi * (r * r * h - h ** 3 / 6.0)
    return (n_uav - 1) / float(np.prod(b)) * vol
