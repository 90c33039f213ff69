"""The paper's claims about ``error-model`` (fig:errconvert: fig:FittedERRC, fig:FittedG,
fig:coverteddist)."""

from __future__ import annotations

from ._claims import *  # the claims vocabulary (_claims.__all__)

EXP = "error-model"


@claim(EXP, "sigma-m-grows-with-coverage")
def _em_grows(ev):
    return steps_verdict(ev.get("sigma_m_vs_coverage"), True,
                         "σ_M rises at {k} of {n} coverage steps, {first:.2f} → {last:.2f} m")


@claim(EXP, "combined-error-close-to-gaussian")
def _em_gauss(ev):
    gap = ev.get("max_bin_prob_gap_combined_vs_gaussian")
    kurt = ev.get("combined_error_kurtosis_at_50m_mc")
    ok_gap, ok_k = gap < 0.02, abs(kurt - 3.0) <= 0.5
    status = ladder(holds=ok_gap and ok_k, partly=ok_gap or ok_k)
    return Verdict(status, f"largest bin-probability gap {gap:.3f} (tolerance 0.02), kurtosis "
                           f"{kurt:.2f} (Gaussian 3; tolerance ±0.5)", kurt)


@comparison_table(EXP)
def _em_table(s):
    cov, sig = get(s, "coverage_m"), get(s, "sigma_m_vs_coverage")
    rows = [Comparison(f"σ_M at coverage {c:g} m", "fig:coverteddist", "curve only", v, "m")
            for c, v in zip(cov, sig) if c in (5.0, 50.0, 100.0)]
    rows.append(Comparison("kurtosis of ε^M at 50 m (Gaussian: 3)", "fig:FittedG", 3.0,
                           get(s, "combined_error_kurtosis_at_50m_mc")))
    return rows
