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

from ..config import to_toml
from ..errors import ConfigError, InputError, bad_param
from ..models.ranging import LOG_BASES, RangingModel, path_loss_db

__all__ = ["PathLossFit", "fit_path_loss", "Calibration", "calibrate"]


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


@dataclass(frozen=True)
class Calibration:
    """What ``trustloc calibrate`` computes (:func:`calibrate`): the fit, the samples it was
    fitted to, the ranging model it gives and the ``fit.json`` record."""

    input: str
    fit: PathLossFit
    static: object               # trustloc.io.readers.StaticSet
    model: object                # trustloc.models.ranging.RangingModel
    record: dict
    rssi_column: str

    def ranging_toml(self) -> str:
        """``ranging.toml``: the model under ``[scenario.ranging]`` with a header saying where
        it came from (``simulate --config`` and ``localize --ranging`` read it)."""

        f = self.fit
        head = (f"# RangingModel fitted by 'trustloc calibrate' to {f.n_samples} RSSI samples "
                f"of {self.input}\n# (OLS, log base {f.log_base}; sigma_r fixed at the "
                "residual std: min = max).\n# Under [scenario.ranging] so that 'trustloc "
                "simulate --config SCENARIO.toml --config ranging.toml'\n# uses it; 'trustloc "
                "localize --ranging ranging.toml' reads it too.\n\n[scenario.ranging]\n")
        return head + to_toml(self.model)

    def summary(self, out) -> str:
        """The command's summary line (and the reader's drops, where there were any)."""
        from ..io.log import drops_summary

        f, rep = self.fit, self.static.report
        c = int(round(100 * f.confidence))
        line = (f"P_r(d0) = {f.p0_dbm:.2f} dBm [{f.p0_ci[0]:.2f}, {f.p0_ci[1]:.2f}], "
                f"n_p = {f.n_p:.3f} [{f.n_p_ci[0]:.3f}, {f.n_p_ci[1]:.3f}], "
                f"σ_r = {f.sigma_db:.2f} dB [{f.sigma_ci[0]:.2f}, {f.sigma_ci[1]:.2f}] "
                f"({c} % intervals, log{f.log_base}, {f.n_samples} samples, "
                f"{f.n_skipped} skipped) -> {out}")
        if drops_summary(rep):
            line += (f"\n  reader: {rep['rows']} rows in {len(rep['files'])} files; "
                     f"{drops_summary(rep)}")
        return line


def calibrate(path, *, rssi_column: str = "RSSI(dBm)", range_column: str | None = None,
              log_base: str = "10", confidence: float = 0.95) -> Calibration:
    """Read a folder of ``<d>m.csv`` static files and fit the path-loss model to its RSSI
    (what ``trustloc calibrate`` does before it writes anything).

    The ranging model is built and checked here, so a fit that gives no valid model (for
    example ``p0_dbm`` of 1.86e305) is an :class:`~trustloc.errors.InputError` before any
    output exists. ``range_column`` (optional): measured ranges summarised beside the fit
    (``range_error_m``: mean, std and count of measured − true distance).
    """
    from ..io.readers import read_hanyang_static

    cols = [rssi_column] + ([range_column] if range_column else [])
    s = read_hanyang_static(path, columns=tuple(cols))
    fit = fit_path_loss(s.distance_m, s.values[rssi_column], log_base=log_base,
                        confidence=confidence)
    try:
        model = fit.ranging_model()
    except ConfigError as exc:
        raise InputError(f"{path}: the fit gives no valid path-loss model ({exc})") from None
    record = {**fit.to_dict(), "input": str(path), "reader": dict(s.report)}
    if range_column:
        rng = s.values[range_column]
        ok = np.isfinite(rng)
        err = rng[ok] - s.distance_m[ok]
        record["range_error_m"] = {"mean": float(err.mean()) if err.size else None,
                                   "std": float(err.std(ddof=1)) if err.size > 1 else None,
                                   "n": int(ok.sum())}
    return Calibration(str(path), fit, s, model, record, rssi_column)
