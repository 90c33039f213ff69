"""The paper's claims about ``crlb-coverage`` (fig:CRLB3d, theorem:crlb)."""

from __future__ import annotations

from .. import paper
from ._claims import *  # the claims vocabulary (_claims.__all__)

EXP = "crlb-coverage"


@claim(EXP, "crlb-bounded-below-by-6-sigma2-over-n")
def _cc_bound(ev):
    factor = paper.value("theorem:crlb.factor").value
    m = ev.get("min_ratio_crlb_to_tight") * 9.0 / factor
    return Verdict(HOLDS if m >= 1.0 else NOT_HOLD,
                   f"smallest CRLB / (6σ²/N) over every geometry = {m:.3f} (must be ≥ 1)", m)


@claim(EXP, "6-sigma2-over-n-approximates-mean-crlb")
def _cc_tight(ev):
    r = ev.get("ratio_mean_crlb_to_paper_n40")
    rt = ev.get("ratio_mean_crlb_to_tight_n40")
    status = ladder(holds=abs(r - 1) <= 0.2, partly=r <= 2)
    return Verdict(status, f"mean CRLB / (6σ²/N) = {r:.2f} at N = 40 (tolerance 1 ± 0.2); "
                           f"mean CRLB / (9σ²/N) = {rt:.2f}", r)


@claim(EXP, "crlb-falls-with-anchors")
def _cc_falls(ev):
    return steps_verdict(ev.get("crlb_mean_at_50m_m2"), False,
                         "falls at {k} of {n} steps of N (coverage 50 m), "
                         "{first:.2f} → {last:.3f} m²")


@comparison_table(EXP)
def _cc_table(s):
    factor = paper.value("theorem:crlb.factor").value
    return [
        Comparison("N·CRLB/σ² at N = 40 (closed-form factor)", "theorem:crlb", factor,
                   factor * get(s, "ratio_mean_crlb_to_paper_n40")),
        Comparison("N·CRLB/σ² at N = 20", "theorem:crlb", factor,
                   factor * get(s, "ratio_mean_crlb_to_paper_n20")),
        Comparison("smallest CRLB / (9σ²/N)", "appendix (E cos²θ)", 1.0,
                   get(s, "min_ratio_crlb_to_tight")),
    ]


