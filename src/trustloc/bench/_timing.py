"""Shared parts of the benchmarks: sizes, timing, report rows, the static test problem."""

from __future__ import annotations

import importlib.util
import math
import os
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class BenchConfig:
    """Sizes and repeat counts (the ``--quick`` variant is :meth:`quick`).

    Attributes
    ----------
    n_trials, n_anchors : int
        Static problems: 20,000 trials x 20 anchors (the issue's size).
    n_scipy : int
        Trials solved by the looped ``scipy.optimize.least_squares`` baseline.
    repeats : int
        Timings per figure; the median is reported.
    anchor_radius_m : float
        Anchors uniform in a ball of this radius around the target (d_max = 50 m, Sec. IV-C).
    sigma_range_m : (float, float)
        Per-link range-noise std σ_n ~ U(lo, hi) m (Gaussian noise, known to the solver).
    gn_fused_iters : int
        Fixed Gauss–Newton iterations of the fused yardstick, from the LS start. Five give
        the converged ML accuracy here (the MSE changes by < 0.01 % from 3 iterations on;
        the library's damped Newton stops on a step tolerance after about 4).
    swarm_sizes : tuple of int
        Swarm sizes (UAVs); the GN step runs at every size, on all cores and on one.
    swarm_magd_max : int
        Largest size at which the MAGD step is timed too (its K = 30 iterations per UAV
        make a 10^6-UAV row a minute of benchmark for no new information on scaling).
    swarm_neighbors : float
        Mean neighbours within 50 m that sets the swarm density. The paper states "about 15
        anchor UAVs within 50 m" (Sec. VII); the ``tab:setup2`` map (100 UAVs in
        300 x 300 x 10 m) gives only about 8.6, so the map is shrunk in x and y until the
        uniform-placement mean is 15 (height 10 m kept). The measured mean is reported.
    swarm_repeats : int
        Timed steps per swarm size.
    swarm_fresh_process : bool
        One fresh interpreter per swarm size (True: its ru_maxrss is that size's peak) or
        all sizes in this process, ascending (False, quicker: the high-water mark so far).
    min_sample_s : float
        Shortest duration of one timing sample: fast calls are repeated back to back until a
        sample lasts this long (see :func:`_time_pair`).
    seed : int
        Seed of every random draw.
    threads : int or None
        Threads of the all-cores rows (library ``threads=`` and the fused prange kernel);
        None: every core this process may use.
    soak_steps, soak_uav, soak_windows : int
        Soak benchmark: measured time steps, swarm size and number of windows the run is
        cut into (``--steps`` sets ``soak_steps``; quick: 2,000 steps of 300 UAVs).
    soak_reacquire : str or None
        The soak Localizer's lost-track policy (``Localizer(reacquire=)``); None: the
        paper's loop.
    localize_ranges : int
        Size of the simulated asynchronous log of the ``localize`` benchmark (ranges).
    localize_baseline_ranges : int
        The first ranges of that log that its baseline (the pipeline's Python loops) runs.
    """

    n_trials: int = 20_000
    n_anchors: int = 20
    n_scipy: int = 200
    repeats: int = 7
    anchor_radius_m: float = 50.0
    sigma_range_m: tuple = (0.5, 2.0)
    gn_fused_iters: int = 5
    swarm_sizes: tuple = (1_000, 10_000, 100_000, 1_000_000)
    swarm_magd_max: int = 100_000
    swarm_neighbors: float = 15.0
    swarm_repeats: int = 5
    swarm_fresh_process: bool = True
    min_sample_s: float = 0.05
    seed: int = 2026
    threads: int | None = None
    soak_steps: int = 100_000
    soak_uav: int = 1_000
    soak_windows: int = 20
    soak_reacquire: str | None = None
    localize_ranges: int = 200_000
    localize_baseline_ranges: int = 10_000

    @classmethod
    def quick(cls) -> BenchConfig:
        """Small sizes for a smoke test (seconds)."""
        return cls(n_trials=2_000, n_scipy=10, repeats=3, swarm_sizes=(300, 1_000, 3_000),
                   soak_steps=2_000, soak_uav=300, soak_windows=10,
                   swarm_repeats=2, swarm_fresh_process=False, min_sample_s=0.01,
                   localize_ranges=5_000, localize_baseline_ranges=1_000)


# ------------------------------------------------------------------------------------------
# timing helpers
# ------------------------------------------------------------------------------------------
def _time_pair(fns: dict, repeats: int, min_sample_s: float = 0.05) -> dict:
    """Median time per call of each callable, measured alternately in the same loop.

    One untimed warm-up call each (compilation, caches); then each sample times ``number``
    back-to-back calls, ``number`` chosen so that a sample lasts at least ``min_sample_s``
    (as ``timeit`` does: a 10 ms call is not at the mercy of one scheduler tick), and the
    callables take turns sample by sample, so a burst of load from other processes hits all
    of them alike. Returns per callable the median, min and max seconds per call.
    """
    number = {}
    for k, fn in fns.items():
        t0 = time.perf_counter()
        fn()
        dt = time.perf_counter() - t0
        number[k] = max(1, math.ceil(min_sample_s / max(dt, 1e-9)))
    times = {k: [] for k in fns}
    for _ in range(repeats):
        for k, fn in fns.items():
            n = number[k]
            t0 = time.perf_counter()
            for _ in range(n):
                fn()
            times[k].append((time.perf_counter() - t0) / n)
    return {k: {"median_s": statistics.median(v), "min_s": min(v), "max_s": max(v),
                "repeats": len(v), "calls_per_sample": number[k]} for k, v in times.items()}


def _row(figure: str, value: float, unit: str, baseline: str | None = None,
         baseline_value: float | None = None, ratio: float | None = None,
         target: str | None = None, meets: bool | None = None, **extra) -> dict:
    r = {"figure": figure, "value": value, "unit": unit, "baseline": baseline,
         "baseline_value": baseline_value, "ratio": ratio, "target": target,
         "meets_target": meets}
    r.update(extra)
    return r


def _unavailable(name: str, title: str, why: str) -> dict:
    return {"name": name, "title": title, "available": False, "reason": why, "rows": [],
            "notes": []}


def _problems(cfg: BenchConfig, n: int, rng: np.random.Generator):
    """``n`` static problems: targets, anchors in a ball around them, noisy ranges.

    Returns ``truth (n, 3)``, ``anchors (n, N, 3)``, ``ranges (n, N)``, ``sigma (n, N)``.
    """
    N = cfg.n_anchors
    truth = rng.uniform(-100.0, 100.0, (n, 3))
    u = rng.standard_normal((n, N, 3))
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    r = cfg.anchor_radius_m * rng.uniform(0.0, 1.0, (n, N, 1)) ** (1.0 / 3.0)
    r = np.maximum(r, 1.0)                       # no anchor on top of the target
    anchors = truth[:, None, :] + r * u
    sigma = rng.uniform(*cfg.sigma_range_m, (n, N))
    true_d = np.linalg.norm(anchors - truth[:, None, :], axis=-1)
    ranges = np.abs(true_d + sigma * rng.standard_normal((n, N)))
    return truth, np.ascontiguousarray(anchors), ranges, sigma


def _mse(pos, truth) -> float:
    return float(np.mean(np.sum((pos - truth) ** 2, axis=-1)))




#: the environment variable naming the folder that holds ``yardsticks.py``
YARDSTICKS_ENV = "TRUSTLOC_BENCHMARKS"


def yardsticks_path() -> Path:
    """Where the fused yardsticks are looked for: ``$TRUSTLOC_BENCHMARKS/yardsticks.py``,
    else ``benchmarks/yardsticks.py`` of the checkout this package runs from (src layout)."""
    folder = os.environ.get(YARDSTICKS_ENV)
    if folder:
        return Path(folder) / "yardsticks.py"
    return Path(__file__).resolve().parents[3] / "benchmarks" / "yardsticks.py"


def yardsticks():
    """The hand-fused yardstick kernels (``benchmarks/yardsticks.py``), loaded once.

    They are not part of the library (they import nothing from it and live with the
    benchmarks); an installed package without a checkout has none, and the benchmarks that
    need them report themselves unavailable (the ImportError raised here).
    """
    mod = sys.modules.get("trustloc_yardsticks")
    if mod is not None:
        return mod
    path = yardsticks_path()
    if not path.is_file():
        raise ImportError(f"the fused yardsticks are not installed with the package: "
                          f"{path} not found (run from a checkout, or set {YARDSTICKS_ENV} "
                          f"to the folder holding yardsticks.py)")
    from .._numba_cache import register_root

    register_root(path)     # it imports nothing of the library: its own content is its key
    spec = importlib.util.spec_from_file_location("trustloc_yardsticks", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["trustloc_yardsticks"] = mod
    try:
        spec.loader.exec_module(mod)
    except BaseException:
        del sys.modules["trustloc_yardsticks"]
        raise
    return mod
