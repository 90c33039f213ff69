"""The paper's claims about ``crlb-attacks`` (fig:CRLB4mode: fig:crlb_eva, fig:bias_eva,
fig:mani_eva, fig:jam_eva)."""

from __future__ import annotations

from ._claims import *  # the claims vocabulary (_claims.__all__)

EXP = "crlb-attacks"


@claim(EXP, "bias-crlb2-linear-in-p-a")
def _cra_lin(ev):
    r2 = ev.get("claims.bias_crlb2_linear_r2")
    return Verdict(NOT_EVALUATED, f"true by construction of Sec. VI-C's linear reading "
                                  f"(CRLB-2 = CRLB-1 + p_a-linear bias; R² = {r2:.3f}); "
                                  f"not counted as reproduced", r2)


@claim(EXP, "manipulation-crlb2-steep-beyond-55-percent")
def _cra_knee(ev):
    r = ev.get("claims|manipulation_slope_ratio_above_below_0.55")
    k = ev.get("claims.manipulation_knee_p_a")
    d = abs(k - 0.55)
    return Verdict(ladder(holds=d <= 0.05 + 1e-9, partly=d <= 0.1 + 1e-9),
                   f"knee (farthest below the chord) at p_a = {k:.2f}; slope above 0.55 is "
                   f"{r:.1f}× the slope below", k)


@claim(EXP, "coordinated-more-effective-than-random")
def _cra_coord(ev):
    sh = ev.get("claims.coordinated_more_effective_share")
    mean = sum(sh.values()) / len(sh)
    status = ladder(holds=mean >= 0.75, partly=mean >= 0.5)
    return Verdict(status, "share of rates where coordinated > random: "
                   + ", ".join(f"{k} {v:.2f}" for k, v in sh.items()), mean)


@claim(EXP, "simulated-attacks-align-with-crlb2")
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


@claim(EXP, "jamming-below-crlb2")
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
