"""``trustloc bench``: speed and scale, each figure against a baseline measured in the same run.

Benchmarks (names for ``--only``)
---------------------------------
``gn``
    Static batched maximum-likelihood solve, 20,000 trials x 20 anchors:
    ``estimate(method="gn")`` time per trial against the hand-fused numba Gauss–Newton
    kernel of ``benchmarks/yardsticks.py`` (target: at most 1.5x the fused time), once on
    one thread against the serial kernel and once on every core (``threads=``) against the
    kernel's numba ``prange`` twin, and against ``scipy.optimize.least_squares`` looped
    over a subset of trials in one process (target: at least 300x faster per trial), at
    equal accuracy (both MSEs reported; target: within 1 %). The library's time is split
    into its compiled kernel and the rest (input checks, copies).
``estimators``
    ``ls``, ``wls``, ``l1``, ``gd`` and one MAGD time step (K = 30), each against a fused
    kernel doing the same arithmetic (target: within 2x); the agreement of the positions
    and of the iteration counts is reported, so "same arithmetic" is checked, not assumed.
``swarm``
    Every UAV of a swarm localizes itself from its neighbours within 50 m in one time step
    (:func:`trustloc.sim.swarm.localize_swarm`: cell-grid neighbour search, broadcast
    positions and RSSI ranges, then a GN or MAGD solve) for 1k, 10k, 100k and 1M UAVs,
    each size in a fresh subprocess: time per step on every core and on one (GN), cost
    per UAV, the log-log growth exponent (target: at most 1.1), the 1M-UAV step (target:
    at most 5 s) and the peak memory. MAGD up to ``swarm_magd_max`` UAVs.
``soak`` (only when named: ``--only soak [--steps N]``)
    A :class:`~trustloc.localizer.Localizer` (MAGD + TAD) run of 100,000 time steps with
    a 1,000-UAV swarm, every UAV a target: time per step, resident memory, state bytes
    and garbage-collected objects, first window against the last (:mod:`.soak`).
``localize``
    ``localize`` on a simulated asynchronous TWR log (:mod:`.localize`): ranges/s of the
    epoch methods (``ls``, ``gn``; target 1,000,000) and of the per-range tracker
    (``ekf``; target 200,000), with the log's size in each row.
``reproduce``
    Not timed here: ``benchmarks/time_reproduce.sh`` runs ``trustloc reproduce`` under
    ``/usr/bin/time -v``; this entry only says so.

Method: every figure and its baseline are timed in the same process, alternating, after one
untimed warm-up call (numba compilation, caches); the figure is the median of ``repeats``
timings, and ratios are ratios of medians. One-thread rows compare one thread with one
thread; all-cores rows give the library and the yardstick the same thread count
(``--threads``, default every core). Nothing here asserts a timing: the tests only check
the structure.
"""

from __future__ import annotations

import json
import os
import platform
import time
from dataclasses import asdict, replace

import numpy as np

from .._threads import available_cores
from .._version import __version__
from ..errors import ConfigError
from ._timing import BenchConfig, _unavailable
from ._timing import _problems as _problems  # noqa: F401  (benchmarks/profile_gn.py)
from ._timing import _time_pair as _time_pair  # noqa: F401
from .localize import bench_localize
from .scale import _slope as _slope  # noqa: F401  (tests)
from .scale import _swarm_box as _swarm_box  # noqa: F401
from .scale import bench_swarm, swarm_step
from .soak import bench_soak
from .static import _time_inside as _time_inside  # noqa: F401
from .static import bench_estimators, bench_gn

__all__ = ["NAMES", "BENCHES", "BenchConfig", "run", "main", "format_table", "machine_info",
           "bench_gn", "bench_estimators", "bench_swarm", "bench_reproduce", "bench_soak",
           "bench_localize",
           "swarm_step"]

NAMES = ("gn", "estimators", "swarm", "localize", "reproduce")

# ------------------------------------------------------------------------------------------
# (d) reproduction time (measured by the shell script)
# ------------------------------------------------------------------------------------------
def bench_reproduce(cfg: BenchConfig) -> dict:
    title = "Reproduction time of the whole paper (trustloc reproduce)"
    return {"name": "reproduce", "title": title, "available": False,
            "reason": "measured by running the CLI: benchmarks/time_reproduce.sh (runs "
                      "'trustloc reproduce --quick' and the full run under /usr/bin/time -v "
                      "and extracts wall time and max RSS)", "rows": [], "notes": []}


BENCHES = {"gn": bench_gn, "estimators": bench_estimators, "swarm": bench_swarm,
           "reproduce": bench_reproduce, "soak": bench_soak, "localize": bench_localize}


# ------------------------------------------------------------------------------------------
# report
# ------------------------------------------------------------------------------------------
def machine_info() -> dict:
    """Versions, threads and load: what a timing needs to be read."""
    import numba
    import scipy

    cpu = platform.processor() or ""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        load = list(os.getloadavg())
    except OSError:
        load = None

    return {"trustloc": __version__, "python": platform.python_version(),
            "numpy": np.__version__, "scipy": scipy.__version__, "numba": numba.__version__,
            "numba_threads": int(numba.get_num_threads()),
            "numba_threading_layer": str(numba.config.THREADING_LAYER),
            "kernels": "one thread and all cores (library: nogil slices on threads; "
                       "fused: numba prange)",
            "available_cores": available_cores(),
            "trustloc_threads_env": os.environ.get("TRUSTLOC_THREADS"),
            "cpu": cpu, "cpu_count": os.cpu_count(), "platform": platform.platform(),
            "openblas_coretype": os.environ.get("OPENBLAS_CORETYPE"),
            "load_average_at_start": load,
            "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}


def _fmt(v, unit=""):
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if v == 0 or 1e-3 <= abs(v) < 1e5:
            s = f"{v:.3g}" if abs(v) < 100 else f"{v:.0f}"
        else:
            s = f"{v:.3g}"
    else:
        s = str(v)
    return f"{s} {unit}".strip()


def format_table(report: dict) -> str:
    """The human-readable table of a report."""
    m = report["meta"]
    load = m["load_average_at_start"]
    load_s = "n/a" if load is None else "/".join(f"{x:.2f}" for x in load)
    lines = [(f"trustloc bench ({'quick' if report['quick'] else 'full'}), "
              f"median of {report['config']['repeats']} repeats; numba {m['numba']}, numpy "
              f"{m['numpy']}, scipy {m['scipy']}, Python {m['python']}; {m['cpu_count']} "
              f"cores ({m['cpu']}), kernels {m['kernels']}; load average at start {load_s}")]
    for b in report["benchmarks"].values():
        lines.append("")
        lines.append(f"== {b['name']}: {b['title']}")
        if not b["available"]:
            lines.append(f"   not available: {b['reason']}")
            continue
        head = ("figure", "value", "baseline", "baseline value", "ratio", "target", "ok")
        rows = []
        for r in b["rows"]:
            val = _fmt(r["value"], r["unit"])
            if "extra_per_uav_us" in r:
                val += (f" ({r['extra_per_uav_us']:.2f} us/UAV; nbr {r['neighbors_s']:.3g} + "
                        f"links {r['links_s']:.3g} + solve {r['solve_s']:.3g} s; "
                        f"cpu {r.get('cpu_s', float('nan')):.3g} s; "
                        f"{r['peak_rss_mb']:.0f} MB rss, {r['traced_peak_mb']:.0f} MB traced)")
            bunit = r["unit"] if r["unit"] not in ("x", "") else ""
            if r["figure"].startswith("speed-up"):
                bunit = "us"
            rows.append((r["figure"], val, r["baseline"] or "-",
                         _fmt(r["baseline_value"], bunit), _fmt(r["ratio"]),
                         r["target"] or "-",
                         "-" if r["meets_target"] is None else _fmt(r["meets_target"])))
        widths = [max(len(str(x[i])) for x in rows + [head]) for i in range(len(head))]
        widths = [min(w, 60) for w in widths]
        for x in [head] + rows:
            lines.append("   " + "  ".join(str(c).ljust(w) for c, w in zip(x, widths)))
        for note in b["notes"]:
            lines.append(f"   note: {note}")
    return "\n".join(lines)


def run(*, quick: bool = False, only=None, config: BenchConfig | None = None,
        steps: int | None = None, threads: int | None = None) -> dict:
    """Run the selected benchmarks and return the report (a JSON-serialisable dict).

    ``only`` defaults to :data:`NAMES` (the soak runs only when named); ``steps`` sets
    the soak's time steps and ``threads`` the all-cores rows' thread count.
    """
    names = list(NAMES) if not only else list(only)
    bad = [n for n in names if n not in BENCHES]
    if bad:
        raise ConfigError(f"The '--only' option must name benchmarks among {list(BENCHES)}. "
                          f"Got {bad} instead.")
    if steps is not None and (isinstance(steps, bool) or not isinstance(steps, int)
                              or steps < 1):
        raise ConfigError(f"The '--steps' option must be a positive integer. Got {steps!r} "
                          f"instead.")
    if threads is not None and (isinstance(threads, bool) or not isinstance(threads, int)
                                or threads < 1):
        raise ConfigError(f"The '--threads' option must be a positive integer. Got "
                          f"{threads!r} instead.")
    cfg = config or (BenchConfig.quick() if quick else BenchConfig())
    if steps is not None:
        cfg = replace(cfg, soak_steps=int(steps))
    if threads is not None:
        cfg = replace(cfg, threads=int(threads))
    report = {"quick": bool(quick), "config": asdict(cfg), "meta": machine_info(),
              "benchmarks": {}}
    for name in names:
        t0 = time.perf_counter()
        try:
            res = BENCHES[name](cfg)
        except ImportError as exc:
            res = _unavailable(name, name, f"{type(exc).__name__}: {exc}")
        except Exception as exc:  # report it and go on with the other benchmarks
            import traceback

            res = _unavailable(name, name, f"failed: {type(exc).__name__}: {exc}")
            res["traceback"] = traceback.format_exc()[-4000:]
        res["wall_s"] = time.perf_counter() - t0
        report["benchmarks"][name] = res
    return report


def main(as_json: bool = False, quick: bool = False, only=None, steps: int | None = None,
         threads: int | None = None) -> int:
    """Entry point of ``trustloc bench [--json] [--quick] [--only NAME ...] [--steps N]``.

    Prints a table (or the JSON report) and returns 0; targets that are missed are reported
    in the output (``meets_target``), never turned into a failing exit status.
    """
    report = run(quick=quick, only=only, steps=steps, threads=threads)
    if as_json:
        print(json.dumps(report, indent=2, default=_json_default))
    else:
        print(format_table(report))
    return 0


def _json_default(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o).__name__)

