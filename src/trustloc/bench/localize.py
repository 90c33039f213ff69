"""``trustloc bench --only localize``: real-log throughput of ``localize`` (issue 19, item 8).

A simulated asynchronous TWR log (:func:`trustloc.real.asynclog.simulate_async_log`: 8
anchors round robin at 20 ranges/s, 10 % drops, 10 % NLOS, biases 0.1–0.3 m) along a
circling flight long enough for ``localize_ranges`` ranges is localized by the epoch methods
(``ls``, ``gd``, ``gn``, ``gn-h`` with a height prior, ``magd``) and by the per-range tracker
(``ekf``), without a detector, and by ``ls``, ``magd`` and ``ekf-h`` with TAD; the figure is
ranges per second of solve time (the median of ``repeats`` runs), with the log's size in the
row. Targets: 1,000,000
ranges/s for the epoch methods (with or without TAD), 200,000 ranges/s for the per-range
filter.

Baseline, measured in the same run: the pipeline's Python loops
(``trustloc.real.pipeline.COMPILED = False``: a ``Localizer`` call per epoch, an
``AsyncTracker`` call per range, the jump gate per range) on the log's first
``localize_baseline_ranges`` ranges; ``ratio`` is the compiled rate over that one.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from ._timing import BenchConfig, _row

__all__ = ["bench_localize"]

#: (method, with TAD, target ranges/s)
CASES = (("ls", False, 1e6), ("ls", True, 1e6), ("gd", False, 1e6), ("gn", False, 1e6),
         ("gn-h", False, 1e6), ("magd", False, 1e6), ("magd", True, 1e6), ("ekf", False, 2e5),
         ("ekf-h", True, 2e5))


#: the bench flight's mean height (m): the height prior of the ``-h`` methods
MEAN_HEIGHT_M = 1.5


def _flight(seconds: float):
    from ..mobility.trajectories import Trajectory

    t = np.arange(0.0, seconds, 0.1)
    pos = np.c_[4 * np.cos(t / 6), 4 * np.sin(t / 6), MEAN_HEIGHT_M + 0.5 * np.sin(t / 9)]
    return Trajectory(t, pos, name="circle", source="bench")


def _rate(log, c, tad: bool, repeats: int):
    """Median ranges/s of solve time over ``repeats`` runs, and the last result."""
    from ..detectors.tad import TADDetector
    from ..real.pipeline import localize_log

    rates, walls = [], []
    res = None
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        res = localize_log(log, c, detector=TADDetector() if tad else None)
        walls.append(time.perf_counter() - t0)
        used = res.report["with_range"] - res.report["jump_gated"]
        rates.append(used / max(res.report["solve_s"], 1e-12))
    return statistics.median(rates), statistics.median(walls), res


def bench_localize(cfg: BenchConfig) -> dict:
    from ..real import pipeline
    from ..real.asynclog import AsyncSchedule, simulate_async_log
    from ..real.pipeline import LocalizeConfig

    n = int(cfg.localize_ranges)
    sch = AsyncSchedule("bench", 8, 20.0, "round-robin", 0.1, 0.1)
    log, _, info = simulate_async_log(_flight(n / (20.0 * 0.9) + 1.0), sch,
                                      np.random.default_rng(cfg.seed))
    nb = int(min(len(log), cfg.localize_baseline_ranges))
    base_log = log.subset(np.arange(nb))
    rows = []
    for method, tad, target in CASES:
        c = LocalizeConfig(method=method, height_m=MEAN_HEIGHT_M if method.endswith("-h") else None)
        warm = log.subset(np.arange(min(len(log), 500)))
        _rate(warm, c, tad, 1)                                         # warm-up (JIT)
        rate, wall, res = _rate(log, c, tad, cfg.repeats)
        saved = pipeline.COMPILED
        pipeline.COMPILED = False
        try:
            _rate(warm, c, tad, 1)                         # the Python loops' kernels too
            base, _, _ = _rate(base_log, c, tad, 1)
        finally:
            pipeline.COMPILED = saved
        name = (f"localize {method}{' + TAD' if tad else ''}: ranges/s, "
                f"{len(log):,}-range log")
        rows.append(_row(name, rate, "ranges/s",
                         baseline=f"Python loops on its first {nb:,} ranges",
                         baseline_value=base, ratio=rate / base,
                         target=f">= {target:,.0f} ranges/s", meets=bool(rate >= target),
                         log_ranges=int(len(log)), baseline_ranges=nb,
                         epochs=int(res.t_s.size), wall_s=wall))
    return {"name": "localize", "title": "localize throughput on an asynchronous log",
            "available": True, "rows": rows,
            "notes": [f"log: {info['ranges']} ranges, 8 anchors, 20 ranges/s, "
                      f"{log.duration_s:.0f} s; solve time only (reading excluded), median "
                      f"of {cfg.repeats} runs; baseline: the pipeline's Python loops "
                      f"(pipeline.COMPILED = False) on the first {nb} ranges, one run"]}
