"""The paper's claims about ``crlb-attacks`` (fig:CRLB4mode: fig:crlb_eva, fig:bias_eva,
fig:mani_eva, fig:jam_eva)."""

from __future__ import annotations

from ._claims import *  # the claims vocabulary (_claims.__all__)

EXP = "crlb-attacks"


@claim(EXP, "bias-crlb2-linear-in-p-a", "fig:crlb_eva", "the bias CRLB-2 is linear in p_a",
       statistic="qualitative",
       rule="not evaluated: Sec. VI-C defines the bias CRLB-2 as CRLB-1 plus a linearly varied "
            "bias, so a straight line is true by construction and no evidence",
       quote="The bias mode attack performance shows a linear relationship with the malicious "
             "information rate")
def _cra_lin(ev):
    r2 = ev.get("claims.bias_crlb2_linear_r2")
    return Verdict(NOT_EVALUATED, f"true by construction of Sec. VI-C's linear reading "
                                  f"(CRLB-2 = CRLB-1 + p_a-linear bias; R² = {r2:.3f}); "
                                  f"not counted as reproduced", r2)


@claim(EXP, "manipulation-crlb2-steep-beyond-55-percent", "fig:crlb_eva",
       "the manipulation CRLB-2 rises steeply beyond 55 %", statistic="optimum",
       rule="the knee of the curve (the p_a farthest below the chord between its ends, on the "
            "CRLB in m²): holds within 0.05 of 0.55, partly within 0.1, does not hold beyond",
       quote="Contrastingly, manipulation attacks exhibit an exponential relation, with a "
             "steep increase when the rate exceeds 55%.")
def _cra_knee(ev):
    r = ev.get("claims|manipulation_slope_ratio_above_below_0.55")
    k = ev.get("claims.manipulation_knee_p_a")
    d = abs(k - 0.55)
    return Verdict(ladder(holds=d <= 0.05 + 1e-9, partly=d <= 0.1 + 1e-9),
                   f"knee (farthest below the chord) at p_a = {k:.2f}; slope above 0.55 is "
                   f"{r:.1f}× the slope below", k)


@claim(EXP, "coordinated-more-effective-than-random", "fig:bias_eva",
       "a coordinated strategy is more effective than random", statistic="share",
       rule="the mean over modes of the share of rates at which coordinated > random: holds "
            "from 0.75, partly from 0.5, does not hold below",
       quote="In general, a coordinated strategy is more efficient than a random strategy.")
def _cra_coord(ev):
    sh = ev.get("claims.coordinated_more_effective_share")
    mean = sum(sh.values()) / len(sh)
    status = ladder(holds=mean >= 0.75, partly=mean >= 0.5)
    return Verdict(status, "share of rates where coordinated > random: "
                   + ", ".join(f"{k} {v:.2f}" for k, v in sh.items()), mean)


@claim(EXP, "simulated-attacks-align-with-crlb2", "fig:mani_eva",
       "simulated bias and manipulation align with CRLB-2", statistic="share",
       rule="the share of rates at which simulated RMSE / √CRLB-2 lies within [0.8, 1.25]: "
            "holds at all, does not hold at none, partly otherwise",
       quote="Meanwhile, the simulated attack performances of bias and manipulation attacks "
             "align with CRLB-2.")
def _cra_align(ev):
    k = n = 0
    parts = []
    for mode in ("bias", "manipulation"):
        v = ev.get(f"claims.{mode}_sim_over_crlb2")
        ok = sum(0.8 <= x <= 1.25 for x in v)
        k, n = k + ok, n + len(v)
        parts.append(f"{mode} {min(v):.2f}–{max(v):.2f}")
    return share_verdict(k, n, f"RMSE / √CRLB-2 within 0.8–1.25 at {k} of {n} rates ("
                         + ", ".join(parts) + ")")


@claim(EXP, "jamming-below-crlb2", "fig:jam_eva", "simulated jamming stays below CRLB-2",
       statistic="qualitative",
       rule="holds when the simulated jamming RMSE is below √CRLB-2 at every rate, does not "
            "hold otherwise",
       quote="The simulated attack performance of the jamming mode does not align with CRLB-2, "
             "due to the weighted approach we used, which significantly mitigated jamming "
             "attacks and stabilized localization.")
def _cra_jam(ev):
    below = ev.get("claims.jamming_sim_below_crlb2")
    v = ev.get("claims.jamming_sim_over_crlb2")
    return Verdict(HOLDS if below else NOT_HOLD,
                   f"jamming RMSE / √CRLB-2 = {min(v):.2f}–{max(v):.2f}", max(v))


@comparison_table(EXP)
def _cra_table(s):
    return [
        Comparison("R² of the bias CRLB-2 against p_a", "fig:crlb_eva", "linear",
                   get(s, "claims.bias_crlb2_linear_r2")),
        Comparison("manipulation slope ratio above / below p_a = 0.55", "fig:crlb_eva",
                   "steep beyond 0.55",
                   get(s, "claims|manipulation_slope_ratio_above_below_0.55")),
        Comparison("√CRLB-1", "fig:crlb_eva", "curve only",
                   get(s, "bounds_rmse_m.bias.crlb1")[0], "m"),
    ]
