"""Soak: a long ``Localizer`` run keeps flat memory and a flat cost per time step.

A swarm of ``n_uav`` UAVs flies random waypoints (``tab:setup2``'s speeds, the density of
the swarm benchmark); at every time step every UAV localizes itself from the UAVs within
50 m through one :class:`~trustloc.localizer.Localizer` (MAGD with the TAD detector,
``B = n_uav`` targets, global anchor ids = UAV ids). The neighbourhoods change from step
to step (UAVs come and go), which is what a week-long run does to caches, id tables and
padded arrays.

The run is cut into ``windows`` equal windows; each reports the median time per step, the
resident set size (``/proc/self/statm``, the current value, not a high-water mark), the
bytes held in the localizer's tracker and detector state, and the number of objects the
garbage collector tracks. Flat means: the last window equals the first (after a warm-up
that compiles and fills the caches), within noise.
"""

from __future__ import annotations

import gc
import math
import os
import statistics
import time

import numpy as np

from ._timing import BenchConfig, _row


def _rss_mb() -> float:
    """Current resident set size (MB), or NaN where /proc is not available."""
    try:
        with open("/proc/self/statm", encoding="ascii") as fh:
            pages = int(fh.read().split()[1])
        return pages * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        return math.nan


def _nbytes(tree) -> int:
    """Bytes of every ndarray reachable through dicts, lists, tuples and dataclasses."""
    if isinstance(tree, np.ndarray):
        return int(tree.nbytes)
    if isinstance(tree, dict):
        return sum(_nbytes(v) for v in tree.values())
    if isinstance(tree, (list, tuple)):
        return sum(_nbytes(v) for v in tree)
    if hasattr(tree, "__dataclass_fields__"):
        return sum(_nbytes(getattr(tree, f)) for f in tree.__dataclass_fields__)
    return 0


def soak_run(n_uav: int = 1000, steps: int = 100_000, *, windows: int = 20,
             warmup_steps: int = 50, seed: int = 2026, mean_neighbors: float = 15.0,
             threads=None, progress=None, reacquire: str | None = None) -> dict:
    """Run the soak and return its per-window figures.

    Parameters
    ----------
    n_uav : int
        Swarm size (every UAV is a target and an anchor).
    steps : int
        Measured time steps (after ``warmup_steps``), dt = 1 s.
    windows : int
        Number of equal windows the measured steps are cut into.
    warmup_steps : int
        Steps before the measurement (compilation, caches, TAD's first evaluations).
    seed : int
    mean_neighbors : float
        Mean neighbours within 50 m that sets the map size (as the swarm benchmark).
    threads : int, optional
        Threads of the neighbour search and the link assembly.
    progress : callable, optional
        Called as ``progress(window_index, window_dict)`` after each window.
    reacquire : str, optional
        The Localizer's lost-track policy (:class:`~trustloc.localizer.Localizer`); None
        (default): the paper's loop, whose lost tracks stay lost under TAD on a long run.

    Returns
    -------
    dict
        ``windows``: list of ``{"step_end", "median_step_s", "mean_step_s", "rss_mb",
        "state_bytes", "gc_objects", "mean_neighbors", "usable_fraction"}``; ``n_uav``,
        ``steps``, ``box_m``.
    """
    from ..detectors.tad import TADDetector
    from ..localizer import Localizer
    from ..mobility import _grid
    from ..mobility.motion import RandomWaypointParams, init_swarm_stationary, step_swarm
    from ..mobility.neighbors import neighbor_lists
    from ..models.position import DEFAULT_POSITION
    from ..models.ranging import measure_range
    from .scale import _swarm_box

    rng = np.random.default_rng(seed)
    box = _swarm_box(n_uav, mean_neighbors)
    params = RandomWaypointParams(box_m=box, n_uav=n_uav)
    # the stationary random-waypoint law: the density (and the cost per step) does not
    # drift as it does from a uniform start (UAVs gather in the middle of the map)
    swarm = init_swarm_stationary(1, rng, params)
    loc = Localizer("magd", detector=TADDetector(), n_ids=n_uav, reacquire=reacquire)
    per_window = max(1, steps // max(1, windows))
    out = {"n_uav": n_uav, "steps": steps, "warmup_steps": warmup_steps, "reacquire": reacquire,
           "box_m": list(box), "windows": []}
    times: list = []
    links = 0
    usable = 0
    for k in range(warmup_steps + steps):
        t0 = time.perf_counter()
        swarm = step_swarm(swarm, 1.0, rng, params)
        pos = swarm.pos_m[0]
        offsets, cols, dist = neighbor_lists(pos, pos, 50.0, exclude_self=True,
                                             threads=threads)
        sigma_p = DEFAULT_POSITION.sample_sigma((n_uav,), rng)
        broadcast = DEFAULT_POSITION.perturb(pos, sigma_p, rng)
        ranges = measure_range(dist, rng, threads=threads)
        feats = np.concatenate([broadcast, sigma_p[:, None]], axis=1)
        idx, rng_c, pts = _grid.gather_links(offsets, cols, ranges, feats, np.arange(n_uav),
                                             threads, "soak")
        mask = idx >= 0
        est = loc.update(pts[..., :3], rng_c, np.where(mask, pts[..., 3], 1.0), mask=mask,
                         anchor_id=np.where(mask, idx, 0))
        dt = time.perf_counter() - t0
        if k < warmup_steps:
            continue
        times.append(dt)
        links += int(offsets[-1])
        usable += int(np.sum(est.usable))
        if len(times) == per_window or k == warmup_steps + steps - 1:
            w = {"step_end": k + 1 - warmup_steps,
                 "median_step_s": statistics.median(times),
                 "mean_step_s": statistics.fmean(times),
                 "rss_mb": _rss_mb(),
                 "state_bytes": _nbytes(loc.state) + _nbytes(loc.detector_state),
                 "gc_objects": len(gc.get_objects()),
                 "mean_neighbors": links / (len(times) * n_uav),
                 "usable_fraction": usable / (len(times) * n_uav)}
            out["windows"].append(w)
            if progress is not None:
                progress(len(out["windows"]) - 1, w)
            times, links, usable = [], 0, 0
    return out


def bench_soak(cfg: BenchConfig) -> dict:
    """(e) a long Localizer run: memory and cost per step, first window vs last."""
    steps = int(cfg.soak_steps)
    title = (f"Soak: Localizer (MAGD + TAD) over {steps} time steps of a {cfg.soak_uav}-UAV "
             f"swarm, every UAV localizing itself each step")
    res = soak_run(cfg.soak_uav, steps, windows=cfg.soak_windows, seed=cfg.seed,
                   mean_neighbors=cfg.swarm_neighbors, threads=cfg.threads,
                   reacquire=cfg.soak_reacquire)
    w = res["windows"]
    first, last = w[0], w[-1]
    r_t = last["median_step_s"] / first["median_step_s"]
    d_rss = last["rss_mb"] - first["rss_mb"]
    rows = [
        _row("time per step, last window", last["median_step_s"] * 1e3, "ms",
             baseline="first window", baseline_value=first["median_step_s"] * 1e3, ratio=r_t,
             target="ratio <= 1.25", meets=bool(r_t <= 1.25)),
        _row("resident memory, last window", last["rss_mb"], "MB", baseline="first window",
             baseline_value=first["rss_mb"], ratio=last["rss_mb"] / first["rss_mb"],
             target="growth <= 5 %", meets=bool(d_rss <= 0.05 * first["rss_mb"]),
             growth_mb=d_rss),
        _row("localizer state (tracker + TAD), last window", float(last["state_bytes"]),
             "bytes", baseline="first window", baseline_value=float(first["state_bytes"]),
             ratio=last["state_bytes"] / max(first["state_bytes"], 1), target="equal",
             meets=bool(last["state_bytes"] == first["state_bytes"])),
        _row("objects tracked by the garbage collector, last window",
             float(last["gc_objects"]), "", baseline="first window",
             baseline_value=float(first["gc_objects"]),
             ratio=last["gc_objects"] / max(first["gc_objects"], 1),
             target="growth <= 1 %",
             meets=bool(last["gc_objects"] <= 1.01 * first["gc_objects"])),
    ]
    steps_per = [x["median_step_s"] * 1e3 for x in w]
    rss = [x["rss_mb"] for x in w]
    notes = [f"{len(w)} windows of {steps // max(1, len(w))} steps after "
             f"{res['warmup_steps']} warm-up steps; median ms per step by window: "
             + ", ".join(f"{x:.2f}" for x in steps_per),
             "resident MB by window: " + ", ".join(f"{x:.1f}" for x in rss),
             f"mean neighbours {statistics.fmean(x['mean_neighbors'] for x in w):.1f}, "
             f"usable fraction {statistics.fmean(x['usable_fraction'] for x in w):.3f}"]
    return {"name": "soak", "title": title, "available": True, "rows": rows, "notes": notes,
            "windows": w, "box_m": res["box_m"]}
