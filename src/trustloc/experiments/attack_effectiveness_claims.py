"""The paper's claims about ``attack-effectiveness`` (fig:attkeffi: fig:biaspara,
fig:mani_para), decided on the per-run rows (see :mod:`trustloc.experiments._claims`)."""

from __future__ import annotations

from ._claims import *  # the claims vocabulary (_claims.__all__)

EXP = "attack-effectiveness"
MODES = ("bias", "manipulation")


def _e(ev, mode, detector, a_t):
    """``{run: E}``: the per-run effectiveness (error increase over A_t = 0, same localizer)."""
    return ev.series("diff_sum", mode=mode, detector=detector, a_t=float(a_t))


def _grid(ev, mode):
    return [float(a) for a in get(ev.summary, f"{mode}.a_t")]


def _per_mode(ev, verdict) -> Verdict:
    """``verdict(mode, A_t grid)`` of each mode, combined over the modes."""
    return combine([(mode, verdict(mode, _grid(ev, mode))) for mode in MODES], "modes")


@claim(EXP, "tad-lowers-attack-effectiveness")
def _ae_lower(ev):
    return _per_mode(ev, lambda mode, g: difference_verdict(
        _e(ev, mode, "none", g[-1]), _e(ev, mode, "tad", g[-1]), f"E − E_d at A_t = {g[-1]:g}"))


@claim(EXP, "e-grows-without-detection")
def _ae_grows(ev):
    return _per_mode(ev, lambda mode, g: difference_verdict(
        _e(ev, mode, "none", g[-1]), _e(ev, mode, "none", g[1]),
        f"E(A_t = {g[-1]:g}) − E(A_t = {g[1]:g})"))


def _converges(ev, mode, g):
    """E_d's growth over the last step of the grid against 10 % of E_d at the step before."""
    last, prev = _e(ev, mode, "tad", g[-1]), _e(ev, mode, "tad", g[-2])
    est, se, n = paired(last, prev)
    tol = 0.1 * abs(sum(prev.values()) / len(prev))
    return Verdict(decide(holds=est + 2 * se < tol, fails=est - 2 * se > tol),
                   f"E_d grows by {est:+.3f} ± {se:.3f} m from A_t = {g[-2]:g} to {g[-1]:g} "
                   f"(converging: < {tol:.3f} m, 10 % of E_d)", est, se, None, n)


@claim(EXP, "e-d-converges-under-tad")
def _ae_conv(ev):
    return _per_mode(ev, lambda mode, g: _converges(ev, mode, g))


@claim(EXP, "model-e-d-equals-e-times-miss-rate")
def _ae_model(ev):
    k = n = 0
    parts = []
    for m in MODES:
        sim = get(ev.summary, f"{m}.e_d_tad_m")[1:]
        mod = get(ev.summary, f"{m}.e_d_model_m")[1:]
        ok = [(a, b) for a, b in zip(sim, mod) if is_num(a) and is_num(b) and a > 0]
        n += len(ok)
        k += sum(0.5 <= b / a <= 2.0 for a, b in ok)
        parts.append(f"{m}: model/simulated " + ", ".join(f"{b / a:.2f}" for a, b in ok))
    return share_verdict(k, n, "; ".join(parts) + f" ({k} of {n} within 2×)",
                         partly_from=0.5)


def _r2(x, y):
    import numpy as np

    x, y = np.asarray(x, float), np.asarray(y, float)
    c = np.polyfit(x, y, 1)
    res = y - np.polyval(c, x)
    tot = y - y.mean()
    return float(1 - (res @ res) / (tot @ tot)) if tot @ tot > 0 else float("nan")


@claim(EXP, "bias-response-more-linear-than-manipulation")
def _ae_linear(ev):
    import math

    a = {m: get(ev.summary, f"{m}.a_t")[1:] for m in MODES}
    e = {m: get(ev.summary, f"{m}.e_d_tad_m")[1:] for m in MODES}
    r2 = {m: _r2([math.log(x) for x in a[m]], e[m]) for m in MODES}
    lin = {m: _r2(a[m], e[m]) for m in MODES}
    st = HOLDS if r2["bias"] > r2["manipulation"] else NOT_HOLD
    return Verdict(st, f"R² of a line through E_d against log A_t: bias {r2['bias']:.2f}, "
                       f"manipulation {r2['manipulation']:.2f} (against A_t: "
                       f"{lin['bias']:.2f}, {lin['manipulation']:.2f})",
                   r2["bias"] - r2["manipulation"])


@comparison_table(EXP)
def _ae_table(s):
    rows = []
    for m in MODES:
        rows.append(Comparison(f"E_d under TAD, {m}, largest A_t", "fig:attkeffi",
                               "converges", get(s, f"{m}.e_d_tad_m")[-1], "m"))
        rows.append(Comparison(f"E without detection, {m}, largest A_t", "fig:attkeffi",
                               "grows", get(s, f"{m}.e_no_detection_m")[-1], "m"))
    return rows
