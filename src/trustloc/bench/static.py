"""Static batched solves: ``estimate()`` against the fused yardsticks and looped scipy."""

from __future__ import annotations

import contextlib
import statistics
import time
from dataclasses import asdict, replace

import numpy as np

from ..estimators import ADMMParams, estimate
from ..plugins import registry
from ._timing import BenchConfig, _mse, _problems, _row, _time_pair, yardsticks


# ------------------------------------------------------------------------------------------
# (a) static batched ML solve
# ------------------------------------------------------------------------------------------
def _time_inside(module, attr: str, call) -> tuple[float, float] | None:
    """Run ``call()`` with ``module.attr`` wrapped by a timer: (total s, s inside attr).

    Used to split the library's time into its compiled kernel and the rest without knowing
    the kernel's (private, changing) signature. None if ``module`` has no ``attr``.
    """
    inner = getattr(module, attr, None)
    if inner is None:
        return None
    spent = [0.0]

    def timed(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return inner(*args, **kwargs)
        finally:
            spent[0] += time.perf_counter() - t0

    setattr(module, attr, timed)
    try:
        t0 = time.perf_counter()
        call()
        total = time.perf_counter() - t0
    finally:
        setattr(module, attr, inner)
    return total, spent[0]


def _scipy_gn(anchors, ranges, sigma, x0, tuned: bool):
    """``scipy.optimize.least_squares`` trial by trial on the weighted range residuals.

    ``tuned=False``: the call a user writes first, ``least_squares(fun, x0)`` (trust-region
    reflective, 2-point finite-difference Jacobian, default tolerances); ``tuned=True``:
    MINPACK Levenberg–Marquardt with the analytic Jacobian, the fastest scipy offers here.
    """
    from scipy.optimize import least_squares

    out = np.empty((len(ranges), 3))
    for i in range(len(ranges)):
        a, d, s = anchors[i], ranges[i], sigma[i]

        def fun(p, a=a, d=d, s=s):
            return (np.linalg.norm(p - a, axis=1) - d) / s

        def jac(p, a=a, s=s):
            diff = p - a
            return diff / (np.linalg.norm(diff, axis=1) * s)[:, None]

        if tuned:
            out[i] = least_squares(fun, x0[i], jac=jac, method="lm").x
        else:
            out[i] = least_squares(fun, x0[i]).x
    return out


def _bench_threads(cfg: BenchConfig) -> int:
    """Threads of the all-cores rows: ``cfg.threads`` or every available core."""
    from .._threads import available_cores

    return int(cfg.threads) if cfg.threads else available_cores()


@contextlib.contextmanager
def _numba_threads(n: int):
    """numba's thread count set to ``n`` (the prange yardstick), restored afterwards."""
    import numba

    old = numba.get_num_threads()
    numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))
    try:
        yield
    finally:
        numba.set_num_threads(old)


def _threading_layer() -> str:
    import numba

    try:
        return str(numba.threading_layer())
    except ValueError:   # no parallel kernel has run yet
        return str(numba.config.THREADING_LAYER)


def bench_gn(cfg: BenchConfig) -> dict:
    """(a) ``estimate(method="gn")`` vs the fused GN kernel and vs looped scipy."""
    title = (f"Static batched ML solve, {cfg.n_trials} trials x {cfg.n_anchors} anchors: "
             f"estimate(method='gn')")
    _fused = yardsticks()   # ImportError (reported as unavailable) outside a checkout

    rng = np.random.default_rng(cfg.seed)
    truth, a, d, sig = _problems(cfg, cfg.n_trials, rng)
    B = cfg.n_trials
    pos_f = np.empty((B, 3))
    w = np.ascontiguousarray(sig ** -2.0)
    k_fused = int(cfg.gn_fused_iters)

    n_thr = _bench_threads(cfg)
    pos_fp = np.empty((B, 3))

    def lib():
        return estimate(a, d, method="gn", sigma_m=sig, threads=1)

    def fused():
        _fused.gn_fused(a, d, w, k_fused, pos_f)

    def lib_all():
        return estimate(a, d, method="gn", sigma_m=sig, threads=n_thr)

    def fused_all():
        _fused.gn_fused_parallel(a, d, w, k_fused, pos_fp)

    with _numba_threads(n_thr):
        t = _time_pair({"library": lib, "fused": fused, "library_all": lib_all,
                        "fused_all": fused_all}, cfg.repeats, cfg.min_sample_s)
    est = lib()
    est_all = lib_all()
    fused()
    with _numba_threads(n_thr):
        fused_all()
    same_all = all(np.array_equal(getattr(est_all, f), getattr(est, f))
                   for f in ("position_m", "status", "iterations", "cost"))
    mse_lib = _mse(est.position_m, truth)
    mse_fused = _mse(pos_f, truth)

    # scipy on a subset, from the same LS start the fused kernel uses
    ns = min(cfg.n_scipy, B)
    x0 = np.empty((ns, 3))
    _fused.ls_fused(a[:ns], d[:ns], np.ones((ns, cfg.n_anchors)), x0)
    sc = {}
    for variant, tuned in (("default", False), ("tuned", True)):
        ts, p_sc = [], None
        for _ in range(max(1, min(3, cfg.repeats))):
            t0 = time.perf_counter()
            p_sc = _scipy_gn(a[:ns], d[:ns], sig[:ns], x0, tuned)
            ts.append(time.perf_counter() - t0)
        sc[variant] = {"times_s": ts, "per_trial_s": statistics.median(ts) / ns,
                       "mse": _mse(p_sc, truth[:ns]), "pos": p_sc}
    mse_lib_sub = _mse(est.position_m[:ns], truth[:ns])

    per_lib = t["library"]["median_s"] / B
    per_fused = t["fused"]["median_s"] / B
    r_fused = per_lib / per_fused
    per_lib_all = t["library_all"]["median_s"] / B
    per_fused_all = t["fused_all"]["median_s"] / B
    r_fused_all = per_lib_all / per_fused_all
    rel_mse = abs(mse_lib - mse_fused) / mse_fused
    rows = [
        _row("estimate(method='gn') per trial, 1 thread", per_lib * 1e6, "us",
             baseline=f"fused numba GN ({k_fused} fixed iterations), 1 thread",
             baseline_value=per_fused * 1e6, ratio=r_fused, target="ratio <= 1.5",
             meets=bool(r_fused <= 1.5)),
        _row(f"estimate(method='gn') per trial, {n_thr} threads", per_lib_all * 1e6, "us",
             baseline=f"fused numba GN, prange on {n_thr} threads",
             baseline_value=per_fused_all * 1e6, ratio=r_fused_all, target="ratio <= 1.5",
             meets=bool(r_fused_all <= 1.5), threads=n_thr,
             speedup_over_1_thread=per_lib / per_lib_all,
             fused_speedup_over_1_thread=per_fused / per_fused_all,
             identical_to_1_thread=same_all)]
    labels = {"default": "scipy least_squares(fun, x0) defaults (trf, 2-point jac)",
              "tuned": "scipy least_squares(method='lm', analytic jac)"}
    for variant in ("default", "tuned"):
        for per, thr in ((per_lib, 1), (per_lib_all, n_thr)):
            r_sc = sc[variant]["per_trial_s"] / per
            rows.append(_row(f"speed-up over {labels[variant]}, library on {thr} "
                             f"thread{'s' if thr > 1 else ''}", r_sc, "x",
                             baseline=f"scipy per trial (looped over {ns} trials, 1 process)",
                             baseline_value=sc[variant]["per_trial_s"] * 1e6, ratio=r_sc,
                             target=">= 300x", meets=bool(r_sc >= 300.0)))
    rows.append(_row("MSE estimate(gn) vs fused GN", mse_lib, "m^2", baseline="fused GN MSE",
                     baseline_value=mse_fused, ratio=mse_lib / mse_fused, target="within 1 %",
                     meets=bool(rel_mse <= 0.01)))
    for variant in ("default", "tuned"):
        m_sc = sc[variant]["mse"]
        short = "scipy default (trf)" if variant == "default" else "scipy tuned (lm)"
        rows.append(_row(f"MSE estimate(gn) vs {short} on {ns} trials",
                         mse_lib_sub, "m^2", baseline="scipy MSE", baseline_value=m_sc,
                         ratio=mse_lib_sub / m_sc, target="within 1 %",
                         meets=bool(abs(mse_lib_sub - m_sc) / m_sc <= 0.01)))
    pos_sc = sc["tuned"]["pos"]
    notes = [(f"{n_thr} threads: the library {per_lib / per_lib_all:.2f}x faster than on one "
              f"thread, results {'bit-identical' if same_all else 'DIFFERENT'}; the fused "
              f"kernel {per_fused / per_fused_all:.2f}x (numba prange, threading layer "
              f"{_threading_layer()})"),
             (f"library iterations: mean {float(np.mean(est.iterations)):.2f}, "
              f"max {int(np.max(est.iterations))}; status OK for "
              f"{100.0 * float(np.mean(est.converged)):.2f} % of trials"),
             (f"max |p_library - p_fused| = "
              f"{float(np.max(np.abs(est.position_m - pos_f))):.3g} m, "
              f"max |p_library - p_scipy| = "
              f"{float(np.max(np.abs(est.position_m[:ns] - pos_sc))):.3g} m")]
    profile = None
    try:
        from ..estimators import _kernels
    except Exception:
        _kernels = None
    splits = [_time_inside(_kernels, "gn_kernel", lib) for _ in range(cfg.repeats)] \
        if _kernels is not None else []
    if splits and all(sp is not None for sp in splits):
        tot = statistics.median(sp[0] for sp in splits)
        k_s = statistics.median(sp[1] for sp in splits)
        profile = {"kernel_s": k_s, "wrapper_s": max(tot - k_s, 0.0), "total_s": tot,
                   "kernel_vs_fused": k_s / t["fused"]["median_s"]}
        notes.append(f"where the library time goes: compiled kernel gn_kernel "
                     f"{k_s * 1e3:.2f} ms ({100 * k_s / tot:.0f} %), input checks, copies and "
                     f"result assembly {max(tot - k_s, 0) * 1e3:.2f} ms; the kernel alone "
                     f"takes {profile['kernel_vs_fused']:.2f}x the fused kernel")
    return {"name": "gn", "title": title, "available": True, "rows": rows, "notes": notes,
            "timings": t, "scipy_timings_s": {k: v["times_s"] for k, v in sc.items()},
            "profile": profile}


# ------------------------------------------------------------------------------------------
# (b) every estimator vs a fused kernel doing the same arithmetic
# ------------------------------------------------------------------------------------------
def bench_estimators(cfg: BenchConfig) -> dict:
    """(b) ls, wls, l1, gd and one MAGD step (K = 30) vs fused kernels, one thread each."""
    title = (f"Estimators vs fused kernels doing the same arithmetic, {cfg.n_trials} trials x "
             f"{cfg.n_anchors} anchors")
    _fused = yardsticks()   # ImportError (reported as unavailable) outside a checkout

    rng = np.random.default_rng(cfg.seed + 1)
    truth, a, d, sig = _problems(cfg, cfg.n_trials, rng)
    B, N = d.shape
    rows, notes, timings = [], [], {}
    pos = np.empty((B, 3))
    iters = np.empty(B, np.int64)
    ones = np.ones((B, N))
    winv = np.ascontiguousarray(1.0 / sig)

    def static(method, lib, fused, lib_iters=True, params_note=""):
        t = _time_pair({"library": lib, "fused": fused}, cfg.repeats, cfg.min_sample_s)
        timings[method] = t
        est = lib()
        fused()
        diff = float(np.max(np.abs(est.position_m - pos)))
        same_it = float(np.mean(est.iterations == iters)) if lib_iters else None
        r = t["library"]["median_s"] / t["fused"]["median_s"]
        extra = {"max_abs_diff_m": diff}
        if same_it is not None:
            extra["same_iterations_fraction"] = same_it
            extra["mean_iterations"] = float(np.mean(est.iterations))
        rows.append(_row(f"{method} per trial", t["library"]["median_s"] / B * 1e6, "us",
                         baseline=f"fused {method}{params_note}",
                         baseline_value=t["fused"]["median_s"] / B * 1e6, ratio=r,
                         target="ratio <= 2", meets=bool(r <= 2.0), **extra))

    static("ls", lambda: estimate(a, d, method="ls", threads=1),
           lambda: _fused.ls_fused(a, d, ones, pos), lib_iters=False)
    static("wls", lambda: estimate(a, d, method="wls", sigma_m=sig, threads=1),
           lambda: _fused.ls_fused(a, d, winv, pos), lib_iters=False,
           params_note=" (W = 1/sigma)")
    l1p = _params("l1")
    l1_kw = {}
    if l1p.get("stopping", "slack_change") != "slack_change":
        # the fused ADMM kernel implements the slack-change stopping rule: time the library
        # under that rule too, so that both do the same iterations

        l1_kw["params"] = ADMMParams(stopping="slack_change")
        notes.append(f"l1: library default stopping={l1p['stopping']!r}; timed with "
                     f"stopping='slack_change', the rule the fused ADMM kernel implements")
    static("l1", lambda: estimate(a, d, method="l1", threads=1, **l1_kw),
           lambda: _fused.admm_fused(a, d, l1p["rho"], l1p["max_iter"], l1p["tol"], pos,
                                     iters),
           params_note=f" (ADMM rho={l1p['rho']}, K_max={l1p['max_iter']}, "
                       f"tol={l1p['tol']})")
    gdp = _params("gd")
    static("gd", lambda: estimate(a, d, method="gd", threads=1),
           lambda: _fused.gd_fused(a, d, gdp["alpha0"], gdp["beta"], gdp["max_iter"],
                                   gdp["tol"], pos, iters),
           params_note=f" (alpha0={gdp['alpha0']}, beta={gdp['beta']}, "
                       f"K_max={gdp['max_iter']})")
    if gdp.get("init", "centroid") != "centroid" or not gdp.get("reject_increase", True):
        notes.append("gd: the library's defaults changed (init/reject_increase); the fused "
                     "kernel implements init='centroid', reject_increase=True")
    try:
        magd_row = _bench_magd(cfg, a, d, sig, truth, rng, timings)
    except Exception as exc:  # keep the static rows if the MAGD API moved
        magd_row = f"magd: failed ({type(exc).__name__}: {exc})"
    if isinstance(magd_row, str):
        notes.append(magd_row)
    else:
        rows.append(magd_row)
    return {"name": "estimators", "title": title, "available": True, "rows": rows,
            "notes": notes, "timings": timings}


def _params(method: str) -> dict:
    """The library's default parameters of a static method, as a dict."""

    return asdict(registry("estimator").entry(method).options["params"]())


def _bench_magd(cfg, a, d, sig, truth, rng, timings):
    _fused = yardsticks()
    try:
        from ..estimators.magd import MAGDParams, magd_init, magd_step
        from ..types import Links
    except Exception as exc:
        return f"magd: not available ({type(exc).__name__}: {exc})"

    p = MAGDParams()
    if p.loss != "mean_abs" or p.carry_inner_rate:
        return ("magd: the fused kernel implements loss='mean_abs', carry_inner_rate=False; "
                "the library defaults differ, row skipped")
    gradient_note = ""
    if getattr(p, "gradient", "l2") != "l2":
        # the fused kernel descends alg:MAGD's residual-weighted L2 gradient: time the
        # library under that reading too, so that both do the same iterations
        gradient_note = (f"; library default gradient={p.gradient!r}, timed with "
                         f"gradient='l2', the reading the fused kernel implements")
        p = replace(p, gradient="l2")
    B, N = d.shape
    alpha_max = getattr(p, "alpha_max", None)
    # the cap on α after Step 4: alpha_max, or (alpha_max=None) the Step-1 rate
    cap = float(alpha_max) if alpha_max is not None else max(p.eps_max / N, p.eps_min)
    links = Links.create(a, d, sig)
    mu = np.zeros((B, N))
    # a tracker that has run two steps already (t >= 1: Steps 3 and 4 are active)
    state = magd_init(B, x0_m=truth + rng.normal(0.0, 2.0, (B, 3)), params=p)
    for _ in range(2):
        _, state = magd_step(state, links, p, mu_f_m=mu, sigma_f_m=sig)
    sc = (p.eps_min, p.beta1, p.beta2, p.momentum, p.tol, p.max_iter, p.stable_ratio,
          p.rho_threshold, cap, p.v_floor_m, bool(p.step_per_anchor))
    out = (np.empty((B, 3)), np.empty(B), np.empty(B, np.int64), np.empty(B))
    s0 = state

    def lib():
        return magd_step(s0, links, p, mu_f_m=mu, sigma_f_m=sig, threads=1)

    def fused():
        # the fused kernel updates the running sums in place: give it fresh copies
        _fused.magd_step_fused(a, d, mu, sig, s0.position_m, s0.alpha, s0.loss_sum.copy(),
                               s0.loss_count.copy(), s0.speed_sum.copy(),
                               s0.speed_count.copy(), s0.window.copy(),
                               s0.window_count.copy(), *sc, *out)

    t = _time_pair({"library": lib, "fused": fused}, cfg.repeats, cfg.min_sample_s)
    timings["magd"] = t
    est, new = lib()
    fused()
    r = t["library"]["median_s"] / t["fused"]["median_s"]
    return _row(f"magd_step (K={p.max_iter}) per target", t["library"]["median_s"] / B * 1e6,
                "us", baseline="fused MAGD step (same rules, all links, reputation 1)"
                + gradient_note,
                baseline_value=t["fused"]["median_s"] / B * 1e6, ratio=r, target="ratio <= 2",
                meets=bool(r <= 2.0),
                max_abs_diff_m=float(np.max(np.abs(est.position_m - out[0]))),
                max_abs_diff_alpha=float(np.max(np.abs(new.alpha - out[1]))),
                same_iterations_fraction=float(np.mean(est.iterations == out[2])),
                mean_iterations=float(np.mean(est.iterations)))


