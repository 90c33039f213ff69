"""Solvers for real logs: the known-height prior and a per-range tracking filter.

Real deployments often have few anchors in a small cluster (the Hanyang dataset: four
anchors within about 2 x 1.7 x 1.5 m, the tag up to 50 m away). Vertical position is then
barely observable from ranges, and excluding one anchor of four (what a detector does)
leaves three, too few for a 3-D fix. A target whose height is known (a tag carried at a
fixed height, a ground robot) can use it as a prior:

* :func:`ls_height` — closed-form linear least squares in (x, y) with z fixed at the known
  height (the "2-D mode"; needs three anchors whose horizontal positions are not collinear);
* :func:`gn_height` — Levenberg-Marquardt on the ranges plus a soft height prior
  ``(z - h)² / σ_h²``, warm-started (the package's one Gauss–Newton core); three anchors
  suffice, and a warm start picks the right side when the horizontal anchor positions are
  collinear (mirror ambiguity);
* :class:`RangeEKF` — an extended Kalman filter with a constant-velocity model that takes
  ranges one at a time as they arrive (no epoch association), with an innovation gate and
  an optional height pseudo-measurement.

:class:`ConstantErrorTable` is a range-error table ``lookup(range, sigma_p) -> (μ, σ)`` for
time-of-flight ranging, whose error does not grow with distance as RSSI's does.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import bad_param
from ..estimators.fit import gauss_newton_fit

__all__ = ["ConstantErrorTable", "ls_height", "gn_height", "RangeEKF"]


class ConstantErrorTable:
    """Range-error table with the same mean and spread at every distance (UWB ToF).

    Parameters
    ----------
    mu_m : float
        Mean range error μ^f (m; measured minus true).
    sigma_m : float
        Spread σ^f (m).
    """

    def __init__(self, mu_m: float = 0.0, sigma_m: float = 0.1):
        if not (math.isfinite(sigma_m) and sigma_m > 0):
            raise bad_param("ConstantErrorTable", "sigma_m", "a positive number", sigma_m)
        if not math.isfinite(mu_m):
            raise bad_param("ConstantErrorTable", "mu_m", "a finite number", mu_m)
        self.mu_m = float(mu_m)
        self.sigma_m = float(sigma_m)

    def lookup(self, range_m, sigma_p_m):
        """(μ^f, σ^f) of the shape of ``range_m``; σ^f combines σ and the claimed σ_p."""
        r = np.asarray(range_m, dtype=float)
        s = np.broadcast_to(np.asarray(sigma_p_m, dtype=float), r.shape)
        return np.full(r.shape, self.mu_m), np.sqrt(self.sigma_m ** 2 + s ** 2)

    def __repr__(self) -> str:
        return f"ConstantErrorTable(mu_m={self.mu_m}, sigma_m={self.sigma_m})"


def ls_height(anchors, ranges, height_m: float, weights=None):
    """Linear least squares for (x, y) with z fixed at ``height_m``.

    Unknowns (x, y, x² + y²) are linear in ``-2 a_x x - 2 a_y y + (x² + y²) = r² - |a|² +
    2 a_z h - h²``; the third is dropped after the solve.

    Parameters
    ----------
    anchors : (N, 3) ; ranges : (N,) ; height_m : float ; weights : (N,) >= 0, optional

    Returns
    -------
    ndarray (3,) or None
        None when fewer than 3 weighted anchors or their horizontal positions are collinear.
    """
    a = np.asarray(anchors, dtype=float)
    r = np.asarray(ranges, dtype=float)
    w = np.ones(r.shape) if weights is None else np.asarray(weights, dtype=float)
    use = w > 0
    if use.sum() < 3:
        return None
    a, r, w = a[use], r[use], w[use]
    A = np.column_stack([-2 * a[:, 0], -2 * a[:, 1], np.ones(a.shape[0])])
    b = r ** 2 - (a ** 2).sum(axis=1) + 2 * a[:, 2] * height_m - height_m ** 2
    sw = np.sqrt(w)[:, None]
    Aw = A * sw
    s = np.linalg.svd(Aw, compute_uv=False)
    if s[-1] <= 1e-9 * s[0]:
        return None
    sol = np.linalg.lstsq(Aw, b * sw[:, 0], rcond=None)[0]
    return np.array([sol[0], sol[1], height_m])


def gn_height(anchors, ranges, x0, *, sigma_m, height_m: float | None,
              height_sigma_m: float = 0.05, weights=None, bias_m: float = 0.0,
              max_iter: int = 20, tol_m: float = 1e-6):
    """Levenberg–Marquardt on ranges with an optional soft height prior.

    Minimises ``Σ w_n (‖p − a_n‖ − (r_n − μ))² / σ_n² + (z − h)² / σ_h²`` from ``x0``: the
    package's one Gauss–Newton core (:func:`trustloc.estimators.fit.gauss_newton_fit` with
    ``damping="lm"`` and a height prior).

    Parameters
    ----------
    anchors : (N, 3) ; ranges : (N,)
    x0 : (3,) starting point (finite)
    sigma_m : float or (N,)  range-error std per link (m)
    height_m : float or None  known height h (None: no prior; needs 4 anchors)
    height_sigma_m : float  prior std σ_h (m)
    weights : (N,) in [0, 1], optional  reputations (0 drops a link)
    bias_m : float  mean range error μ removed from the ranges
    max_iter : int  iterations, each of up to 10 damping tries (at most ``10 max_iter``
        linear solves)
    tol_m : float  step length (m) that stops the iteration

    Returns
    -------
    position : ndarray (3,) or None (too few links for the unknowns)
    iterations : int  linear solves (steps taken or rejected)
    cost : float
    """
    a = np.asarray(anchors, dtype=float)
    r = np.asarray(ranges, dtype=float) - bias_m
    w = np.ones(r.shape) if weights is None else np.asarray(weights, dtype=float)
    sig = np.broadcast_to(np.asarray(sigma_m, dtype=float), r.shape)
    use = w > 0
    need = 3 if height_m is not None else 4
    if use.sum() < need:
        return None, 0, math.nan
    prior = {} if height_m is None else {
        "prior_m": (0.0, 0.0, float(height_m)),
        "prior_sigma_m": (math.inf, math.inf, float(height_sigma_m))}
    # max_iter iterations of up to 10 damping tries each: the same budget of linear solves
    p, cost, it, _ = gauss_newton_fit(a, r, np.where(use, w / sig ** 2, 0.0),
                                      np.asarray(x0, dtype=float), n_iter=10 * int(max_iter),
                                      tol_m=float(tol_m), damping="lm", info=True, **prior)
    return p, int(it), float(cost)


class _RangeFilter:
    """What the constant-velocity range filters (:class:`RangeEKF`,
    :class:`~trustloc.real.tracker.BiasRangeEKF`) share: the state ``x`` (position, velocity,
    then any extra states) of prior variances ``variances``, its covariance ``P``, the noise
    settings, the height pseudo-measurement and the innovation gate's bookkeeping."""

    def __init__(self, x0, t0: float, variances: list, *, accel_sigma: float, sigma_m: float,
                 gate_chi2: float, gate_max_reject: int, height_m, height_sigma_m: float):
        self.x = np.zeros(len(variances))
        self.x[:3] = np.asarray(x0, dtype=float)
        self.P = np.diag(variances)
        self.t = float(t0)
        self.q = float(accel_sigma) ** 2
        self.sigma_m = float(sigma_m)
        self.gate = float(gate_chi2)
        self.gate_max = int(gate_max_reject)
        self.h = height_m
        self.hs2 = float(height_sigma_m) ** 2
        self.rejects: dict = {}
        self.n_gated = 0
        self.n_forced = 0

    @property
    def position_m(self) -> np.ndarray:
        return self.x[:3].copy()

    def _gated(self, key, over: bool) -> bool:
        """The gate for a range of anchor ``key`` whose NIS is ``over`` the threshold: True
        (rejected) unless the anchor was rejected ``gate_max`` times in a row (then it is
        taken and counted as forced); a taken range resets the anchor's count."""
        if over:
            n = self.rejects.get(key, 0) + 1
            if n <= self.gate_max:
                self.rejects[key] = n
                self.n_gated += 1
                return True
            self.n_forced += 1
        self.rejects[key] = 0
        return False


class RangeEKF(_RangeFilter):
    """Constant-velocity extended Kalman filter updated by one range at a time.

    State ``[x, y, z, vx, vy, vz]``; white-noise acceleration of std ``accel_sigma``
    (m/s², per axis); range noise ``sigma_m`` (plus the anchor's claimed σ_p); an
    innovation gate: a range whose normalised innovation squared exceeds ``gate_chi2`` is
    rejected, unless its anchor has been rejected ``gate_max_reject`` times in a row (then
    it is taken, so the filter cannot lock itself out). With ``height_m`` a pseudo-
    measurement z = h (std ``height_sigma_m``) follows every range update.

    Parameters
    ----------
    x0 : (3,) initial position ; t0 : float initial time (s)
    accel_sigma, sigma_m, gate_chi2 : float ; gate_max_reject : int
    height_m : float or None ; height_sigma_m : float
    init_pos_sigma_m, init_vel_sigma : float  initial standard deviations
    """

    def __init__(self, x0, t0: float, *, accel_sigma: float = 1.0, sigma_m: float = 0.1,
                 gate_chi2: float = 16.0, gate_max_reject: int = 5,
                 height_m: float | None = None, height_sigma_m: float = 0.05,
                 init_pos_sigma_m: float = 1.0, init_vel_sigma: float = 1.0,
                 bias_m: float = 0.0):
        super().__init__(x0, t0, [init_pos_sigma_m ** 2] * 3 + [init_vel_sigma ** 2] * 3,
                         accel_sigma=accel_sigma, sigma_m=sigma_m, gate_chi2=gate_chi2,
                         gate_max_reject=gate_max_reject, height_m=height_m,
                         height_sigma_m=height_sigma_m)
        self.bias = float(bias_m)

    def predict(self, t: float) -> None:
        """Propagate the state to time ``t`` (no-op for t <= current time)."""
        dt = float(t) - self.t
        if dt <= 0:
            return
        F = np.eye(6)
        F[:3, 3:] = dt * np.eye(3)
        q = self.q
        Q = np.zeros((6, 6))
        Q[:3, :3] = q * dt ** 3 / 3 * np.eye(3)
        Q[:3, 3:] = Q[3:, :3] = q * dt ** 2 / 2 * np.eye(3)
        Q[3:, 3:] = q * dt * np.eye(3)
        self.x = F @ self.x
        self.P = F @ self.P @ F.T + Q
        self.t = float(t)

    def _update(self, H, nu, R) -> None:
        PH = self.P @ H
        S = float(H @ PH + R)
        K = PH / S
        self.x = self.x + K * nu
        self.P = self.P - np.outer(K, PH)
        self.P = 0.5 * (self.P + self.P.T)

    def update_range(self, t: float, anchor_m, range_m: float, *, key=None,
                     sigma_p_m: float = 0.0, weight: float = 1.0) -> bool:
        """Predict to ``t`` and fuse one range; False when gated out or weight 0."""
        self.predict(t)
        if weight <= 0:
            return False
        a = np.asarray(anchor_m, dtype=float)
        diff = self.x[:3] - a
        d = float(np.linalg.norm(diff))
        H = np.zeros(6)
        H[:3] = diff / max(d, 1e-9)
        R = (self.sigma_m ** 2 + float(sigma_p_m) ** 2) / weight
        nu = float(range_m) - self.bias - d
        S = float(H @ self.P @ H + R)
        if self._gated(key, nu * nu / S > self.gate):
            return False
        self._update(H, nu, R)
        if self.h is not None:
            Hz = np.zeros(6)
            Hz[2] = 1.0
            self._update(Hz, self.h - self.x[2], self.hs2)
        return True
