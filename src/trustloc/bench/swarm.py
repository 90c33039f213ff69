"""Swarm scale: one self-localisation step of a whole swarm at growing sizes."""

from __future__ import annotations

import json
import math
import statistics
import subprocess
import sys

import numpy as np

from ..sim.swarm import localize_swarm as swarm_step
from ._common import BenchConfig, _row, _unavailable


# ------------------------------------------------------------------------------------------
# (c) swarm scale
# ------------------------------------------------------------------------------------------
def _swarm_box(n: int, mean_neighbors: float) -> tuple:
    """Map (m) for ``n`` UAVs whose uniform-placement mean neighbour count is the target."""
    from ..mobility.neighbors import density_box, mean_neighbors_uniform

    k_ref = mean_neighbors_uniform(100, (300.0, 300.0, 10.0), 50.0)
    f = math.sqrt(k_ref / mean_neighbors)
    return density_box(n, reference=(100, (300.0 * f, 300.0 * f, 10.0)))


def _swarm_child(n: int, repeats: int, seed: int, mean_neighbors: float) -> dict:
    """Run in a fresh interpreter: time swarm steps of ``n`` UAVs, measure peak memory."""
    import resource
    import tracemalloc

    rng = np.random.default_rng(seed)
    box = np.array(_swarm_box(n, mean_neighbors))
    pos = rng.uniform(0.0, 1.0, (n, 3)) * box
    # warm-up (numba compilation from cache, first-touch allocations) on a small swarm
    small = rng.uniform(0.0, 1.0, (200, 3)) * np.array(_swarm_box(200, mean_neighbors))
    swarm_step(small, rng, solver="gn")
    _, st_small, _ = swarm_step(small, rng, solver="magd")
    swarm_step(small, rng, solver="magd", state=st_small)
    res = {"n_uav": n, "box_m": box.tolist(), "gn": [], "magd": []}
    # MAGD tracker state after one committed step (t = 1), as in a running simulation
    _, st, _ = swarm_step(pos, rng, solver="magd")
    n_links = 0
    for _ in range(repeats):
        tg: dict = {}
        est, _, n_links = swarm_step(pos, rng, solver="gn", timings=tg)
        res["gn"].append(tg)
        tm: dict = {}
        swarm_step(pos, rng, solver="magd", state=st, timings=tm)
        res["magd"].append(tm)
    res["mean_neighbors"] = n_links / n
    res["usable_fraction_gn"] = float(np.mean(est.usable))
    err = np.linalg.norm(est.position_m - pos, axis=1)
    res["median_error_gn_m"] = float(np.nanmedian(err[est.usable]))
    rss_after_timing = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    tracemalloc.start()
    swarm_step(pos, rng, solver="gn")
    _, peak_gn = tracemalloc.get_traced_memory()
    tracemalloc.reset_peak()
    swarm_step(pos, rng, solver="magd", state=st)
    _, peak_magd = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    res["peak_rss_mb"] = rss_after_timing
    res["traced_peak_mb_gn"] = peak_gn / 2**20
    res["traced_peak_mb_magd"] = peak_magd / 2**20
    return res


def _run_swarm_child(sizes: list, cfg: BenchConfig) -> list:
    """Run :func:`_swarm_child` for ``sizes`` (ascending) in one fresh interpreter."""
    code = ("import json, sys; from trustloc.bench.swarm import _swarm_child; "
            f"print(json.dumps([_swarm_child(n, {cfg.swarm_repeats}, {cfg.seed}, "
            f"{cfg.swarm_neighbors}) for n in {list(sizes)!r}]))")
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
    """(c) one localisation step of a whole swarm at 1k, 10k, 100k UAVs."""
    title = ("Swarm scale: every UAV localises itself from its neighbours within 50 m in one "
             "time step")
    missing = []
    for mod, attr in (("trustloc.estimators", "estimate"),
                      ("trustloc.mobility.neighbors", "neighbors"),
                      ("trustloc.models.ranging", "measure_range"),
                      ("trustloc.models.position", "DEFAULT_POSITION"),
                      ("trustloc.estimators.magd", "magd_step")):
        try:
            m = __import__(mod, fromlist=[attr])
            getattr(m, attr)
        except Exception as exc:
            missing.append(f"{mod}.{attr} ({type(exc).__name__})")
    if missing:
        return _unavailable("swarm", title, "not available: " + ", ".join(missing))
    sizes = sorted(cfg.swarm_sizes)
    if cfg.swarm_fresh_process:
        per = [_run_swarm_child([n], cfg)[0] for n in sizes]
    else:   # --quick: in this process (no interpreter start-up), sizes ascending
        per = [_swarm_child(n, cfg.swarm_repeats, cfg.seed, cfg.swarm_neighbors)
               for n in sizes]
    rows, notes = [], []
    totals = {"gn": [], "magd": []}
    mins = {"gn": [], "magd": []}
    for r in per:
        n = r["n_uav"]
        for solver in ("gn", "magd"):
            steps = r[solver]
            med = {k: statistics.median(s[k] for s in steps) for k in steps[0]}
            total = statistics.median(sum(s.values()) for s in steps)
            totals[solver].append(total)
            mins[solver].append(min(sum(s.values()) for s in steps))
            r[f"median_{solver}_s"] = med
            r[f"total_{solver}_s"] = total
            r[f"min_total_{solver}_s"] = mins[solver][-1]
            rows.append(_row(f"{n} UAVs, {solver}: time per step", total, "s",
                             extra_per_uav_us=total / n * 1e6,
                             neighbors_s=med["neighbors"], links_s=med["links"],
                             solve_s=med["solve"], mean_neighbors=r["mean_neighbors"],
                             peak_rss_mb=r["peak_rss_mb"],
                             traced_peak_mb=r[f"traced_peak_mb_{solver}"]))
    for solver in ("gn", "magd"):
        s = _slope(sizes, totals[solver])
        parts = {k: _slope(sizes, [r[f"median_{solver}_s"][k] for r in per])
                 for k in ("neighbors", "links", "solve")}
        seg = [_slope(sizes[i:i + 2], totals[solver][i:i + 2]) for i in range(len(sizes) - 1)]
        rows.append(_row(f"growth exponent ({solver}, log-log slope of time vs n)", s, "",
                         target="<= 1.15", meets=bool(s <= 1.15),
                         per_phase_slope=parts, segment_slopes=seg,
                         slope_of_min_times=_slope(sizes, mins[solver])))
        seg_s = ", ".join(f"{x:.2f}" for x in seg)
        part_s = ", ".join(f"{k} {v:.2f}" for k, v in parts.items())
        notes.append(f"{solver}: slope between consecutive sizes {seg_s}; per phase "
                     f"{part_s}; from the fastest of the repeats instead of the median "
                     f"{_slope(sizes, mins[solver]):.2f}")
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


