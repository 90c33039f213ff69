"""``trustloc bench --only localize``: real-log throughput of ``localize`` (issue 19, item 8).

A simulated asynchronous TWR log (:func:`trustloc.real.asynclog.simulate_async_log`: 8
anchors round robin at 20 ranges/s, 10 % drops, 10 % NLOS, biases 0.1–0.3 m) along a
circling flight long enough for ``localize_ranges`` ranges is localized by an epoch method
(``ls``, ``gn``) and by the per-range tracker (``ekf``), without a detector; the figure is
ranges per second of solve time, with the log's size in the row. Targets: 1,000,000
ranges/s for the epoch methods, 200,000 ranges/s for the per-range filter.
"""

from __future__ import annotations

import time

import numpy as np

from ._timing import BenchConfig, _row

__all__ = ["bench_localize"]


def _flight(seconds: float):
    from ..mobility.trajectories import Trajectory

    t = np.arange(0.0, seconds, 0.1)
    pos = np.c_[4 * np.cos(t / 6), 4 * np.sin(t / 6), 1.5 + 0.5 * np.sin(t / 9)]
    return Trajectory(t, pos, name="circle", source="bench")


def bench_localize(cfg: BenchConfig) -> dict:
    from ..real.asynclog import AsyncSchedule, simulate_async_log
    from ..real.pipeline import LocalizeConfig, localize_log

    n = int(cfg.localize_ranges)
    sch = AsyncSchedule("bench", 8, 20.0, "round-robin", 0.1, 0.1)
    log, _, info = simulate_async_log(_flight(n / (20.0 * 0.9) + 1.0), sch,
                                      np.random.default_rng(cfg.seed))
    rows = []
    for method, target in (("ls", 1e6), ("gn", 1e6), ("ekf", 2e5)):
        c = LocalizeConfig(method=method)
        localize_log(log.subset(np.arange(min(len(log), 500))), c)      # warm-up
        t0 = time.perf_counter()
        res = localize_log(log, c)
        dt = time.perf_counter() - t0
        used = res.report["with_range"] - res.report["jump_gated"]
        rate = used / max(res.report["solve_s"], 1e-12)
        rows.append(_row(f"localize {method}: ranges/s", rate, "ranges/s",
                         target=f">= {target:,.0f} ranges/s", meets=bool(rate >= target),
                         log_ranges=int(len(log)), epochs=int(res.t_s.size),
                         wall_s=dt))
    return {"name": "localize", "title": "localize throughput on an asynchronous log",
            "available": True, "rows": rows,
            "notes": [f"log: {info['ranges']} ranges, 8 anchors, 20 ranges/s, "
                      f"{log.duration_s:.0f} s; solve time only (reading excluded)"]}
