"""The paper's claims about ``magd-step-size`` (tab:simuMAGD, fig:MAGDaccuracy), decided on
the per-run rows of the run (see :mod:`trustloc.experiments._claims`)."""

from __future__ import annotations

import numpy as np

from .. import paper
from ._claims import *  # the claims vocabulary (_claims.__all__)

EXP = "magd-step-size"
SENTENCE = ("For the best fixed step sizes, α = (1.5, 2.5, 2.8) yielded average localization "
            "errors of (1.63 m, 1.67 m, 1.66 m) across all instances of n_a. In comparison, "
            "MAGD achieved an average error of 1.47 m, outperforming fixed α0 approaches.")
PAIRED_RULE = ("holds when the paired difference (best fixed − MAGD, averaged over n_a) "
               "exceeds 2 SE in the paper's direction; does not hold when it exceeds 2 SE "
               "the other way; partly otherwise. The best fixed α0 is picked on the same "
               "runs, which favours the fixed step.")


def _by_n(ev, driver, method, alpha):
    return ev.runs("error_m", by="n_anchors", driver=driver, method=method, alpha=alpha)


def _best_vs_magd(ev, driver, best):
    fixed = _by_n(ev, driver, "gd_fixed", float(best["alpha"]))
    magd = _by_n(ev, driver, "magd", -1.0)
    return fixed, magd


@claim(EXP, "magd-beats-best-fixed-step", "tab:simuMAGD",
       "MAGD is more accurate than the best fixed step", statistic="paired_difference",
       unit="m", rule=PAIRED_RULE, quote=SENTENCE)
def _mg_best(ev):
    best = ev.get("best_fixed_step")
    fixed, magd = _best_vs_magd(ev, "synthetic", best)
    v = stratified_verdict(fixed, magd, f"best fixed α0 = {best['alpha']:g} "
                                        f"({best['error_m']:.2f} m) − MAGD "
                                        f"({ev.get('magd_error_m'):.2f} m)")
    return v


@claim(EXP, "magd-better-at-every-n-anchors", "fig:MAGDaccuracy",
       "MAGD beats the best fixed step at every number of anchors n_a",
       statistic="paired_difference", unit="m",
       rule=f"per n_a: {paired_rule('best fixed − MAGD')}; the claim {combine_rule('every n_a')}",
       quote="MAGD achieved an average error of 1.47 m, outperforming fixed α0 approaches.")
def _mg_each_n(ev):
    best = ev.get("best_fixed_step")
    fixed, magd = _best_vs_magd(ev, "synthetic", best)
    return paired_rows(((f"n_a = {n}", fixed[n], magd[n], "best fixed − MAGD")
                        for n in sorted(magd) if n in fixed), "values of n_a")


@claim(EXP, "small-fixed-step-far-worse", "tab:simuMAGD",
       "a small fixed step (α0 = 0.1) is far worse than the best fixed step",
       statistic="ratio", rule=ratio_rule("α0 = 0.1 / best fixed", 2),
       quote="tab:simuMAGD: 16.44 m at α0 = 0.1 against 1.63 m at the best α0 = 1.5")
def _mg_small(ev):
    best = ev.get("best_fixed_step")
    a = ev.runs("error_m", by="alpha", driver="synthetic", method="gd_fixed")
    p = paper.SIMUMAGD_FIXED_STEP_ERROR_M["0.1"] / paper.value(
        "tab:simuMAGD.best_fixed_error_m").value
    return ratio_verdict(a[0.1], a[float(best["alpha"])], 2, lambda est, lo, hi: (
        f"α0 = 0.1 gives {est:.1f}× the best fixed error, 95 % interval [{lo:.1f}, {hi:.1f}] "
        f"(paper {p:.1f}×; far: > 2×)"))


@claim(EXP, "fixed-steps-flat-1.4-3", "tab:simuMAGD",
       "fixed step sizes are reliable (flat) over α0 ∈ [1.4, 3]", statistic="ratio",
       rule="spread (max − min) of the mean errors over α0 ∈ [1.4, 2.9] over the best, with "
            "a 95 % bootstrap interval over runs: holds when the interval lies below 10 %, "
            "does not hold when it lies above 10 %, partly otherwise",
       quote="Step sizes within the range of 1.4 to 3.0 demonstrated reliable performance.")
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


@claim(EXP, "magd-error-level-matches-paper", "tab:simuMAGD",
       "MAGD's absolute error matches the paper's 1.47 m", statistic="ratio", unit="m",
       rule=LEVEL_RULE, quote="MAGD achieved an average error of 1.47 m")
def _mg_level(ev):
    p = paper.value("tab:simuMAGD.magd_error_m").value
    magd = _by_n(ev, "synthetic", "magd", -1.0)
    means = [np.mean(list(v.values())) for v in magd.values()]
    ses = [np.std(list(v.values()), ddof=1) / np.sqrt(len(v)) for v in magd.values()]
    m = float(np.mean(means))
    se = float(np.sqrt(np.sum(np.square(ses))) / len(ses))
    return level_verdict(m, se, p, sum(len(v) for v in magd.values()))


@claim(EXP, "magd-beats-best-fixed-step-real-flight", "tab:simuMAGD (real flight)",
       "MAGD beats the best fixed step on a recorded flight too (beyond the paper)",
       statistic="paired_difference", unit="m", rule=PAIRED_RULE,
       quote="beyond the paper: its claim (" + SENTENCE.split(". ")[-1].rstrip(".")
             + ") tested on the recorded UZH-FPV flight")
def _mg_real(ev):
    r = ev.get("real_trajectory")
    best = r["best_fixed_step"]
    fixed, magd = _best_vs_magd(ev, "real", best)
    return stratified_verdict(fixed, magd, f"real flight: best fixed α0 = {best['alpha']:g} "
                                           f"({best['error_m']:.2f} m) − MAGD "
                                           f"({r['magd_error_m']:.2f} m)")


@comparison_table(EXP)
def _mg_table(s):
    from ._claims import get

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
