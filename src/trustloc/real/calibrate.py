"""Fit the path-loss model of ``eq:pathloss`` to RSSI samples at known distances.

    P_r(d) = P_r(d0) − 10 n_p log_b(d / d0) + N(0, σ_r²),   d0 = 1 m

is linear in (P_r(d0), n_p): ordinary least squares of the RSSI on ``x = −10 log_b(d/d0)``.
Intervals (level ``confidence``, default 95 %): Student-t for P_r(d0) and n_p from the OLS
covariance σ̂² (XᵀX)⁻¹ with K − 2 degrees of freedom; for σ_r the chi-square interval
``sqrt((K−2) σ̂² / χ²)``. σ_r is the residual standard deviation (K − 2 denominator).
The samples of one distance are not independent in time, so the intervals are optimistic;
the per-distance means are written beside the fit to show the model's misfit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError, bad_param
from ..models.ranging import LOG_BASES, path_loss_db

__all__ = ["PathLossFit", "fit_path_loss"]


@dataclass(frozen=True)
class PathLossFit:
    """Result of :func:`fit_path_loss` (all dB quantities in dB/dBm)."""

    p0_dbm: float
    n_p: float
    sigma_db: float
    p0_ci: tuple
    n_p_ci: tuple
    sigma_ci: tuple
    d0_m: float
    log_base: str
    n_samples: int
    n_skipped: int
    confidence: float
    per_distance: list
    r_squared: float

    def to_dict(self) -> dict:
        """The fields of ``fit.json``."""
        return {"p0_dbm": self.p0_dbm, "n_p": self.n_p, "sigma_db": self.sigma_db,
                "p0_dbm_ci": list(self.p0_ci), "n_p_ci": list(self.n_p_ci),
                "sigma_db_ci": list(self.sigma_ci), "confidence": self.confidence,
                "d0_m": self.d0_m, "log_base": self.log_base, "n_samples": self.n_samples,
                "n_skipped": self.n_skipped, "r_squared": self.r_squared,
                "per_distance": self.per_distance}

    def ranging_model(self):
        """The fit as a :class:`~trustloc.models.ranging.RangingModel` (σ_r fixed: min = max)."""
        from ..models.ranging import RangingModel

        return RangingModel(n_p=self.n_p, d0_m=self.d0_m, p0_dbm=self.p0_dbm,
                            sigma_r_min_db=self.sigma_db, sigma_r_max_db=self.sigma_db,
                            log_base=self.log_base)


def fit_path_loss(distance_m, rssi_dbm, *, log_base: str = "10", d0_m: float = 1.0,
                  confidence: float = 0.95) -> PathLossFit:
    """OLS fit of ``eq:pathloss`` to samples; NaN RSSI samples are skipped and counted.

    Parameters
    ----------
    distance_m : (K,) true distances (> 0) ; rssi_dbm : (K,) RSSI (NaN = missing)
    log_base : {"10", "e"} ; d0_m : float ; confidence : float in (0, 1)
    """
    from scipy import stats

    func = "fit_path_loss"
    if log_base not in LOG_BASES:
        raise bad_param(func, "log_base", f"one of {list(LOG_BASES)}", log_base)
    if not 0 < confidence < 1:
        raise bad_param(func, "confidence", "a number in (0, 1)", confidence)
    d = np.asarray(distance_m, dtype=float)
    y = np.asarray(rssi_dbm, dtype=float)
    if d.shape != y.shape or d.ndim != 1:
        raise bad_param(func, "rssi_dbm", f"a 1-D array of shape {d.shape}", y.shape)
    if not np.all(np.isfinite(d)) or np.any(d <= 0):
        raise bad_param(func, "distance_m", "finite positive distances", "non-positive")
    ok = np.isfinite(y)
    skipped = int((~ok).sum())
    d, y = d[ok], y[ok]
    if np.unique(d).size < 2 or d.size < 3:
        raise InputError(f"The {func} fit needs samples at 2 or more distances (3+ samples); "
                         f"got {d.size} at {np.unique(d).size}")
    if np.ptp(y) == 0:    # no spread: no slope, no residual variance (was a ZeroDivisionError)
        raise InputError(f"The 'rssi_dbm' parameter of {func} must vary between samples. Got "
                         f"{float(y[0])!r} dBm in all {y.size} samples instead.")
    x = -path_loss_db(d, n_p=1.0, d0_m=d0_m, log_base=log_base)   # the regressor of n_p
    X = np.column_stack([np.ones_like(x), x])
    beta, *_ = np.linalg.lstsq(X, y, rcond=None)
    res = y - X @ beta
    dof = y.size - 2
    s2 = float(res @ res) / dof
    cov = s2 * np.linalg.inv(X.T @ X)
    tq = stats.t.ppf(0.5 + confidence / 2, dof)
    se = np.sqrt(np.diag(cov))
    alpha = 1 - confidence
    lo = math.sqrt(dof * s2 / stats.chi2.ppf(1 - alpha / 2, dof))
    hi = math.sqrt(dof * s2 / stats.chi2.ppf(alpha / 2, dof))
    per = []
    for dm in np.unique(d):
        m = d == dm
        per.append({"distance_m": float(dm), "n": int(m.sum()),
                    "mean_rssi_dbm": float(y[m].mean()), "std_rssi_dbm": float(y[m].std()),
                    "model_rssi_dbm": float(beta[0] - path_loss_db(
                        dm, n_p=beta[1], d0_m=d0_m, log_base=log_base))})
    ss_tot = float(((y - y.mean()) ** 2).sum())
    return PathLossFit(float(beta[0]), float(beta[1]), math.sqrt(s2),
                       (float(beta[0] - tq * se[0]), float(beta[0] + tq * se[0])),
                       (float(beta[1] - tq * se[1]), float(beta[1] + tq * se[1])),
                       (lo, hi), float(d0_m), log_base, int(y.size), skipped,
                       float(confidence), per, 1.0 - float(res @ res) / ss_tot)
