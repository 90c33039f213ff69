"""Whole-swarm self-localization: every UAV localizes itself from its neighbours.

One time step of a swarm in which every UAV is both a target and an anchor (Sec. I: a UAV
hears the position broadcasts of the UAVs within 50 m, 3GPP Rel-17): find each UAV's
neighbours, draw the broadcast positions p° (``eq:PosErr2``) and the RSSI ranges d°
(``eq:pathloss``) on the real links, then solve every UAV at once with
``estimate(method="gn")`` or advance a MAGD tracker by one step (Sec. IV).

This is the library function behind ``trustloc bench --only swarm`` and the soak run.
"""

from __future__ import annotations

import time
from dataclasses import fields
from typing import NamedTuple

import numpy as np

from .._threads import resolve_threads
from .._validate import as_float_array, check_positive
from ..errors import bad_param
from ..estimators import estimate
from ..estimators.magd import magd_init, magd_step
from ..mobility import _grid
from ..mobility.neighbors import neighbor_lists
from ..models.position import DEFAULT_POSITION, PositionErrorModel
from ..models.ranging import DEFAULT_RANGING, RangingModel, measure_range
from ..types import Estimate, Links

__all__ = ["SwarmFix", "localize_swarm"]

SOLVERS = ("gn", "magd")

#: UAVs per solve of :func:`localize_swarm` (bounds the padded link arrays: at K = 40
#: neighbour slots about 90 MB per chunk)
CHUNK = 65_536


class SwarmFix(NamedTuple):
    """Result of :func:`localize_swarm` (unpacks as ``estimate, state, n_links``).

    Attributes
    ----------
    estimate : Estimate
        One position estimate per UAV, with statuses (a UAV with fewer than four
        neighbours or a degenerate neighbourhood gets a status, not a position).
    state : MAGDState or None
        The tracker state after the step (``solver="magd"``), else None.
    n_links : int
        Number of directed neighbour links (sum of the neighbour counts).
    """

    estimate: object
    state: object
    n_links: int


def localize_swarm(pos_m, rng: np.random.Generator, *, solver: str = "gn", state=None,
                   radius_m: float = 50.0, position_model: PositionErrorModel = DEFAULT_POSITION,
                   ranging_model: RangingModel = DEFAULT_RANGING, threads: int | None = None,
                   chunk: int = CHUNK, timings: dict | None = None) -> SwarmFix:
    """One swarm time step: every UAV localizes itself from its neighbours.

    Parameters
    ----------
    pos_m : array_like, shape (n, 3)
        True positions of the n UAVs (m).
    rng : numpy.random.Generator
        Source of the broadcast-position errors and the RSSI noise.
    solver : {"gn", "magd"}
        ``estimate(method="gn")`` on each UAV's neighbour links, or one ``magd_step`` from
        ``state``.
    state : MAGDState, optional
        Tracker state for ``solver="magd"`` (a fresh one, ``magd_init(n)``, when omitted).
    radius_m : float
        Communication range (m); default 50 m (Sec. I).
    position_model : PositionErrorModel
        Draws each UAV's σ_p and its broadcast position p° (``eq:PosErr2``).
    ranging_model : RangingModel
        RSSI ranging model of the links (``eq:pathloss``).
    threads : int, optional
        Threads of the neighbour search, the link assembly and the solve (default
        ``TRUSTLOC_THREADS`` or every core). The result does not depend on it.
    chunk : int
        UAVs per solve (consecutive in cell order): the links are padded to the largest
        neighbourhood of a chunk, not of the whole swarm, which bounds the memory. The
        result does not depend on it.
    timings : dict, optional
        Filled with the seconds spent in ``neighbors`` (search), ``links`` (broadcast
        positions, ranges, padded link arrays) and ``solve``.

    Returns
    -------
    SwarmFix
        ``(estimate, state, n_links)``.

    Notes
    -----
    The random draws are, in order: σ_p of every UAV, its broadcast error (both in the
    swarm's own order), then the RSSI noise of every link, UAV by UAV in grid-cell order
    (:func:`~trustloc.mobility._grid.cell_order`: cells of side ``radius_m``, ties by
    index) and nearest neighbour first — the same sequence whatever ``threads`` and
    ``chunk`` are, so a seeded step is reproducible bit for bit. The swarm is solved in that
    cell order (neighbours near in space are then near in memory: the search and the link
    assembly read at cache speed) and the results are returned in the swarm's own order.
    Neighbours come from :func:`~trustloc.mobility.neighbors.neighbor_lists` (a compiled
    cell grid; a k-d tree for very sparse maps).
    """
    func = "localize_swarm"
    if solver not in SOLVERS:
        raise bad_param(func, "solver", f"one of {SOLVERS}", solver)
    pos = as_float_array(pos_m, func, "pos_m", ndim_min=2, last=3)
    if pos.ndim != 2:
        raise bad_param(func, "pos_m", "an array of shape (n, 3)", f"shape {pos.shape}")
    check_positive(radius_m, func, "radius_m")
    check_positive(chunk, func, "chunk", integer=True)
    resolve_threads(threads, func)
    t = timings if timings is not None else {}
    n = pos.shape[0]
    t0 = time.perf_counter()
    # the swarm renumbered by grid cell: neighbours near in space are near in memory
    perm = _grid.cell_order(pos, radius_m)
    pos_c = np.take(pos, perm, axis=0)
    offsets, cols, dist = neighbor_lists(pos_c, pos_c, radius_m, exclude_self=True,
                                         threads=threads)
    t1 = time.perf_counter()
    sigma_p = position_model.sample_sigma((n,), rng)
    broadcast = position_model.perturb(pos, sigma_p, rng)       # each UAV's own p°
    # RSSI ranges on the real links only, in CSR order (cell-ordered UAVs, nearest first)
    ranges = measure_range(dist, rng, ranging_model, threads=threads)
    del dist
    if solver == "magd":
        feats = np.empty((n, 4))                          # p° and σ_p, in cell order
        np.take(broadcast, perm, axis=0, out=feats[:, :3])
        np.take(sigma_p, perm, out=feats[:, 3])
        if state is None:
            state = magd_init(n)
        new_state = _empty_like(state, n)
    else:
        feats = np.take(broadcast, perm, axis=0)
    t_links = time.perf_counter() - t1
    t_solve = 0.0
    pos_out = np.empty((n, 3))
    status = np.empty(n, np.int8)
    iters = np.empty(n, np.int64)
    cost = np.empty(n)
    # one set of slot buffers for every chunk (fresh ones would fault in new pages each time)
    slots = min(int(chunk), n) * (int(np.max(np.diff(offsets))) if n else 0)
    bufs = (np.empty(slots, np.int64), np.empty(slots), np.empty(slots * feats.shape[1]))
    for lo in range(0, n, int(chunk)):
        hi = min(lo + int(chunk), n)
        rows = perm[lo:hi]                  # the UAVs of cell-order rows lo..hi-1
        ta = time.perf_counter()
        idx, rng_c, pts = _grid.gather_links(offsets, cols, ranges, feats, np.arange(lo, hi),
                                             threads, func, bufs)
        mask = idx >= 0
        tb = time.perf_counter()
        if solver == "gn":
            est = estimate(pts, rng_c, method="gn", mask=mask, threads=threads)
        else:
            ids = np.where(mask, perm[np.maximum(idx, 0)], -1)     # the UAVs' own numbers
            links = Links.create(pts[..., :3], rng_c, pts[..., 3], mask, ids)
            est, new = magd_step(_take(state, rows), links, threads=threads)
            _put(new_state, rows, new)
        tc = time.perf_counter()
        t_links += tb - ta
        t_solve += tc - tb
        pos_out[rows] = est.position_m
        status[rows] = est.status
        iters[rows] = est.iterations
        cost[rows] = est.cost
    if solver != "magd":
        new_state = None
    t["neighbors"] = t1 - t0
    t["links"] = t_links
    t["solve"] = t_solve
    out = Estimate(position_m=pos_out, status=status, iterations=iters, cost=cost,
                   method="gn" if solver == "gn" else "magd")
    return SwarmFix(out, new_state, int(offsets[-1]))


def _take(state, rows):
    """The rows ``rows`` of a batched state (copies)."""
    return type(state)(**{f.name: getattr(state, f.name)[rows] for f in fields(state)})


def _empty_like(state, n: int):
    """A batched state of ``n`` rows shaped like ``state``'s, contents unset."""
    return type(state)(**{f.name: np.empty((n,) + getattr(state, f.name).shape[1:],
                                           getattr(state, f.name).dtype)
                          for f in fields(state)})


def _put(state, rows, part) -> None:
    """Write ``part``'s rows into rows ``rows`` of ``state`` (in place)."""
    for f in fields(state):
        getattr(state, f.name)[rows] = getattr(part, f.name)
