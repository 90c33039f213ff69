"""The paper's claims about ``magd-step-size`` (tab:simuMAGD, fig:MAGDaccuracy), decided on
the per-run rows of the run (see :mod:`trustloc.experiments._claims`)."""

from __future__ import annotations

import numpy as np

from .. import paper
from ._claims import *  # the claims vocabulary (_claims.__all__)
from ._claims import get

EXP = "magd-step-size"


def _by_n(ev, driver, method, alpha):
    return ev.runs("error_m", by="n_anchors", driver=driver, method=method, alpha=alpha)


def _best_vs_magd(ev, driver, best):
    fixed = _by_n(ev, driver, "gd_fixed", float(best["alpha"]))
    magd = _by_n(ev, driver, "magd", -1.0)
    return fixed, magd


@claim(EXP, "magd-beats-best-fixed-step")
def _mg_best(ev):
    best = ev.get("best_fixed_step")
    fixed, magd = _best_vs_magd(ev, "synthetic", best)
    v = stratified_verdict(fixed, magd, f"best fixed α0 = {best['alpha']:g} "
                                        f"({best['error_m']:.2f} m) − MAGD "
                                        f"({ev.get('magd_error_m'):.2f} m)")
    return v


@claim(EXP, "magd-better-at-every-n-anchors")
def _mg_each_n(ev):
    best = ev.get("best_fixed_step")
    fixed, magd = _best_vs_magd(ev, "synthetic", best)
    return paired_rows(((f"n_a = {n}", fixed[n], magd[n], "best fixed − MAGD")
                        for n in sorted(magd) if n in fixed), "values of n_a")


@claim(EXP, "small-fixed-step-far-worse")
def _mg_small(ev):
    best = ev.get("best_fixed_step")
    a = ev.runs("error_m", by="alpha", driver="synthetic", method="gd_fixed")
    p = paper.SIMUMAGD_FIXED_STEP_ERROR_M["0.1"] / paper.value(
        "tab:simuMAGD.best_fixed_error_m").value
    return ratio_verdict(a[0.1], a[float(best["alpha"])], 2, lambda est, lo, hi: (
        f"α0 = 0.1 gives {est:.1f}× the best fixed error, 95 % interval [{lo:.1f}, {hi:.1f}] "
        f"(paper {p:.1f}×; far: > 2×)"))


@claim(EXP, "fixed-steps-flat-1.4-3")
def _mg_flat(ev):
    a = ev.runs("error_m", by="alpha", driver="synthetic", method="gd_fixed")
    keys, m = run_matrix({k: v for k, v in a.items() if 1.4 - 1e-9 <= k <= 3.0})
    best = ev.get("best_fixed_step")["error_m"]

    def spread(x):
        mu = x.mean(axis=0)
        return (mu.max() - mu.min()) / best

    est, lo, hi = bootstrap(m, spread)
    st = interval_below(lo, hi, 0.10)
    pts = [v for k, v in paper.SIMUMAGD_FIXED_STEP_ERROR_M.items() if 1.4 <= float(k) <= 2.9]
    ps = (max(pts) - min(pts)) / min(pts)
    return Verdict(st, f"spread {100 * est:.1f} % of the best, 95 % interval "
                       f"[{100 * lo:.1f}, {100 * hi:.1f}] % (paper {100 * ps:.1f} %; flat: "
                       f"< 10 %)", est, None, (lo, hi), m.shape[0])


@claim(EXP, "magd-error-level-matches-paper")
def _mg_level(ev):
    p = paper.value("tab:simuMAGD.magd_error_m").value
    magd = _by_n(ev, "synthetic", "magd", -1.0)
    means = [np.mean(list(v.values())) for v in magd.values()]
    ses = [np.std(list(v.values()), ddof=1) / np.sqrt(len(v)) for v in magd.values()]
    m = float(np.mean(means))
    se = float(np.sqrt(np.sum(np.square(ses))) / len(ses))
    return level_verdict(m, se, p, sum(len(v) for v in magd.values()))


@claim(EXP, "magd-beats-best-fixed-step-real-flight")
def _mg_real(ev):
    r = ev.get("real_trajectory")
    best = r["best_fixed_step"]
    fixed, magd = _best_vs_magd(ev, "real", best)
    return stratified_verdict(fixed, magd, f"real flight: best fixed α0 = {best['alpha']:g} "
                                           f"({best['error_m']:.2f} m) − MAGD "
                                           f"({r['magd_error_m']:.2f} m)")


@comparison_table(EXP)
def _mg_table(s):

    b = get(s, "best_fixed_step")
    rows = [
        Comparison("MAGD mean error", "tab:simuMAGD",
                   paper.value("tab:simuMAGD.magd_error_m").value, get(s, "magd_error_m"), "m"),
        Comparison("best fixed step, mean error", "tab:simuMAGD",
                   paper.value("tab:simuMAGD.best_fixed_error_m").value, b["error_m"], "m"),
        Comparison("best fixed step α0", "tab:simuMAGD",
                   paper.value("tab:simuMAGD.best_fixed_alpha").value, b["alpha"], ""),
    ]
    ours = get(s, "fixed_step_error_m")
    for k in ("0.1", "0.5", "1.0", "1.5", "2.0", "2.5"):
        if k in ours:
            rows.append(Comparison(f"fixed α0 = {k}", "tab:simuMAGD",
                                   paper.SIMUMAGD_FIXED_STEP_ERROR_M[k], ours[k], "m"))
    r = s.get("real_trajectory") or {}
    if "magd_error_m" in r:
        rows.append(Comparison("MAGD, real flight (UZH-FPV)", "beyond the paper",
                               "not in the paper", r["magd_error_m"], "m"))
    return rows
