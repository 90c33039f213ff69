"""Swarm scale: one self-localization step of a whole swarm at growing sizes."""

from __future__ import annotations

import json
import math
import statistics
import subprocess
import sys
import time

import numpy as np

from ..sim.swarm import localize_swarm as swarm_step
from ._timing import BenchConfig, _row


# ------------------------------------------------------------------------------------------
# (c) swarm scale
# ------------------------------------------------------------------------------------------
def _swarm_box(n: int, mean_neighbors: float) -> tuple:
    """Map (m) for ``n`` UAVs whose uniform-placement mean neighbour count is the target."""
    from ..mobility.neighbors import density_box, mean_neighbors_uniform

    k_ref = mean_neighbors_uniform(100, (300.0, 300.0, 10.0), 50.0)
    f = math.sqrt(k_ref / mean_neighbors)
    return density_box(n, reference=(100, (300.0 * f, 300.0 * f, 10.0)))


def _swarm_child(n: int, repeats: int, seed: int, mean_neighbors: float, threads=None,
                 magd: bool = True, one_thread: bool = True) -> dict:
    """Run in a fresh interpreter: time swarm steps of ``n`` UAVs, measure peak memory.

    Series: ``gn`` (on ``threads`` threads, default every core), ``gn_1t`` (one thread,
    when ``one_thread``) and ``magd`` (every core, when ``magd``), taking turns repeat by
    repeat.
    """
    import resource
    import tracemalloc

    from .._threads import resolve_threads

    n_thr = resolve_threads(threads, "bench swarm")
    rng = np.random.default_rng(seed)
    box = np.array(_swarm_box(n, mean_neighbors))
    pos = rng.uniform(0.0, 1.0, (n, 3)) * box
    # warm-up (numba compilation from cache, first-touch allocations) on a small swarm
    small = rng.uniform(0.0, 1.0, (200, 3)) * np.array(_swarm_box(200, mean_neighbors))
    swarm_step(small, rng, solver="gn")
    _, st_small, _ = swarm_step(small, rng, solver="magd")
    swarm_step(small, rng, solver="magd", state=st_small)
    series = {"gn": ("gn", n_thr)}
    if one_thread and n_thr > 1:
        series["gn_1t"] = ("gn", 1)
    if magd:
        series["magd"] = ("magd", n_thr)
    res = {"n_uav": n, "box_m": box.tolist(), "threads": n_thr,
           "series": {k: {"solver": v[0], "threads": v[1]} for k, v in series.items()}}
    for k in series:
        res[k] = []
    # MAGD tracker state after one committed step (t = 1), as in a running simulation
    st = swarm_step(pos, rng, solver="magd", threads=n_thr)[1] if magd else None
    n_links = 0
    for _ in range(repeats):
        for k, (solver, thr) in series.items():
            tk: dict = {}
            c0 = time.process_time()
            est, _, n_links = swarm_step(pos, rng, solver=solver, threads=thr,
                                         state=st if solver == "magd" else None, timings=tk)
            res.setdefault(f"cpu_{k}", []).append(time.process_time() - c0)
            res[k].append(tk)
            if k == "gn":
                est_gn = est
    res["mean_neighbors"] = n_links / n
    res["usable_fraction_gn"] = float(np.mean(est_gn.usable))
    err = np.linalg.norm(est_gn.position_m - pos, axis=1)
    res["median_error_gn_m"] = float(np.nanmedian(err[est_gn.usable]))
    res["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    tracemalloc.start()
    for k, (solver, thr) in series.items():
        tracemalloc.reset_peak()
        swarm_step(pos, rng, solver=solver, threads=thr,
                   state=st if solver == "magd" else None)
        res[f"traced_peak_mb_{k}"] = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    return res


def _child_args(n: int, cfg: BenchConfig) -> tuple:
    return (n, cfg.swarm_repeats if n < 1_000_000 else max(1, min(cfg.swarm_repeats, 3)),
            cfg.seed, cfg.swarm_neighbors, cfg.threads, n <= cfg.swarm_magd_max, True)


def _run_swarm_child(sizes: list, cfg: BenchConfig) -> list:
    """Run :func:`_swarm_child` for ``sizes`` (ascending) in one fresh interpreter."""
    args = [_child_args(n, cfg) for n in sizes]
    code = ("import json, sys; from trustloc.bench.scale import _swarm_child; "
            f"print(json.dumps([_swarm_child(*a) for a in {args!r}]))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=3600, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"swarm benchmark child for n={sizes} failed: "
                           f"{proc.stderr.strip()[-1500:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _slope(x, y) -> float:
    lx, ly = np.log(np.asarray(x, float)), np.log(np.asarray(y, float))
    return float(np.polyfit(lx, ly, 1)[0])


def bench_swarm(cfg: BenchConfig) -> dict:
    """(c) one localization step of a whole swarm at 1k ... 1M UAVs."""
    title = ("Swarm scale: every UAV localizes itself from its neighbours within 50 m in one "
             "time step")
    sizes = sorted(cfg.swarm_sizes)
    if cfg.swarm_fresh_process:
        per = [_run_swarm_child([n], cfg)[0] for n in sizes]
    else:   # --quick: in this process (no interpreter start-up), sizes ascending
        per = [_swarm_child(*_child_args(n, cfg)) for n in sizes]
    rows, notes = [], []
    keys = [k for k in ("gn", "gn_1t", "magd") if any(k in r for r in per)]
    totals = {k: [] for k in keys}
    mins = {k: [] for k in keys}
    ns = {k: [] for k in keys}
    meds = {k: [] for k in keys}
    for r in per:
        n = r["n_uav"]
        for k in keys:
            if k not in r:
                continue
            steps = r[k]
            med = {p: statistics.median(s[p] for s in steps) for p in steps[0]}
            total = statistics.median(sum(s.values()) for s in steps)
            totals[k].append(total)
            mins[k].append(min(sum(s.values()) for s in steps))
            ns[k].append(n)
            meds[k].append(med)
            r[f"median_{k}_s"] = med
            r[f"total_{k}_s"] = total
            r[f"min_total_{k}_s"] = mins[k][-1]
            sv = r["series"][k]
            thr = f"{sv['threads']} thread{'s' if sv['threads'] > 1 else ''}"
            extra = {}
            if n >= 1_000_000 and k != "gn_1t":
                extra = {"target": "<= 5 s", "meets": bool(total <= 5.0)}
            rows.append(_row(f"{n} UAVs, {sv['solver']} on {thr}: time per step", total, "s",
                             extra_per_uav_us=total / n * 1e6, threads=sv["threads"],
                             neighbors_s=med["neighbors"], links_s=med["links"],
                             solve_s=med["solve"], mean_neighbors=r["mean_neighbors"],
                             peak_rss_mb=r["peak_rss_mb"],
                             traced_peak_mb=r[f"traced_peak_mb_{k}"],
                             cpu_s=statistics.median(r[f"cpu_{k}"]), **extra))
    for k in keys:
        if len(ns[k]) < 2:
            continue
        s = _slope(ns[k], totals[k])
        parts = {p: _slope(ns[k], [m[p] for m in meds[k]])
                 for p in ("neighbors", "links", "solve")}
        seg = [_slope(ns[k][i:i + 2], totals[k][i:i + 2]) for i in range(len(ns[k]) - 1)]
        label = {"gn": "gn, all threads", "gn_1t": "gn, 1 thread", "magd": "magd"}[k]
        rows.append(_row(f"growth exponent ({label}, log-log slope of time vs n, "
                         f"{ns[k][0]}..{ns[k][-1]})", s, "",
                         target="<= 1.1", meets=bool(s <= 1.1),
                         per_phase_slope=parts, segment_slopes=seg,
                         slope_of_min_times=_slope(ns[k], mins[k])))
        seg_s = ", ".join(f"{x:.2f}" for x in seg)
        part_s = ", ".join(f"{p} {v:.2f}" for p, v in parts.items())
        notes.append(f"{label}: slope between consecutive sizes {seg_s}; per phase "
                     f"{part_s}; from the fastest of the repeats instead of the median "
                     f"{_slope(ns[k], mins[k]):.2f}")
    if "gn_1t" in keys:
        sp = ", ".join(f"{a / b:.2f}" for a, b in zip(totals["gn_1t"], totals["gn"]))
        notes.append(f"gn: all threads vs one thread, speed-up per size {sp}")
    nbr = ", ".join(f"{r['mean_neighbors']:.1f}" for r in per)
    usable = ", ".join(f"{r['usable_fraction_gn']:.3f}" for r in per)
    errs = ", ".join(f"{r['median_error_gn_m']:.2f}" for r in per)
    notes.append(f"density: mean neighbours within 50 m measured {nbr} for n = {sizes} "
                 f"(reading swarm_neighbors={cfg.swarm_neighbors})")
    notes.append(f"gn: usable fraction {usable} (UAVs with < 4 neighbours or degenerate "
                 f"geometry get a status, not a position); median error {errs} m")
    notes.append("peak memory: ru_maxrss of the measuring interpreter ("
                 + ("a fresh one per size" if cfg.swarm_fresh_process else
                    "this process, all sizes: high-water mark so far")
                 + "; includes Python, NumPy, SciPy and numba, about 190 MB at n = 0) and "
                 "the tracemalloc peak of one step (NumPy buffers only)")
    return {"name": "swarm", "title": title, "available": True, "rows": rows, "notes": notes,
            "per_size": per}


