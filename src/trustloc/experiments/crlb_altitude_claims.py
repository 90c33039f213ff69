"""The paper's claims about ``crlb-altitude`` (fig:CRLB2subfigures: fig:crlbnoscale,
fig:crlbscale)."""

from __future__ import annotations

from ._claims import *  # the claims vocabulary (_claims.__all__)

EXP = "crlb-altitude"


@claim(EXP, "unscaled-crlb-grows-as-r-z-shrinks")
def _ca_unscaled(ev):
    lo, hi = ev.get("unscaled_over_benchmark_rz3_n30"), ev.get("unscaled_over_benchmark_rz29_n30")
    return Verdict(HOLDS if lo > 1.5 * hi else NOT_HOLD,
                   f"unscaled / benchmark = {lo:.1f} at R_z = 3 m, {hi:.2f} at 29 m (N = 30)",
                   lo / hi)


@claim(EXP, "scaled-crlb-matches-benchmark")
def _ca_scaled(ev):
    lo, hi = ev.get("scaled_over_benchmark_rz3_n30"), ev.get("scaled_over_benchmark_rz29_n30")
    ok = [0.8 <= v <= 1.25 for v in (lo, hi)]
    return share_verdict(sum(ok), 2, f"scaled / benchmark = {lo:.2f} at R_z = 3 m, {hi:.2f} at "
                                     f"29 m (tolerance 0.8–1.25)", estimate=lo)


@comparison_table(EXP)
def _ca_table(s):
    return [
        Comparison("unscaled CRLB / benchmark, R_z = 3 m, N = 30", "fig:crlbnoscale",
                   "> 1 (grows)", get(s, "unscaled_over_benchmark_rz3_n30")),
        Comparison("scaled CRLB / benchmark, R_z = 3 m, N = 30", "fig:crlbscale", 1.0,
                   get(s, "scaled_over_benchmark_rz3_n30")),
        Comparison("scaled CRLB / benchmark, R_z = 29 m, N = 30", "fig:crlbscale", 1.0,
                   get(s, "scaled_over_benchmark_rz29_n30")),
    ]
