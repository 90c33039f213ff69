"""The per-range tracker for asynchronous ranging: window start, restart, online anchor biases.

Real two-way-ranging radios measure one anchor at a time (round robin or at random, a few
ranges per second in total), so an epoch with four fresh ranges may never happen. The
tracker of ``method="ekf"``/``"ekf-h"`` therefore

1. keeps the latest accepted range of every anchor and **starts** from a multilateration
   over a sliding window (:func:`window_fix`) as soon as ``need`` distinct anchors (4, or
   3 with a known height) have been heard within ``window_s``;
2. runs a **constant-velocity EKF** (:class:`BiasRangeEKF`) updated by every range at its
   own time stamp, with an innovation (NIS) gate against outliers (NLOS ranges are long);
3. estimates a **range bias per anchor** online (one state per anchor, prior mean from a
   calibration or ``range_bias_m``, prior std ``bias_sigma_m``, slow random walk), or
   keeps the prior fixed;
4. **restarts** when its innovations say it is lost: when the median normalised
   innovation squared of the last ``restart_n`` ranges exceeds ``restart_nis`` (a healthy
   filter's median is about 0.45, the median of χ²₁; outliers move a median little), a new
   window fix replaces the state (the old filter keeps reporting until the new start
   succeeds, so every epoch after the first start has a fix). An innovation that passes
   the gate is clipped at ``clip_sigma`` standard deviations (Huber's ψ), so one long NLOS
   range cannot kick the velocity.

:func:`auto_settings` derives the window and the restart length from the log's own rate, so
no option is needed (docs/real-data.md: the asynchronous study).
"""

from __future__ import annotations

import math
import statistics
from collections import deque

import numpy as np

from .. import _numba_cache  # noqa: F401  (first: kernels cached by content)
from .solvers import _RangeFilter, gn_height, ls_height

__all__ = ["BiasRangeEKF", "auto_settings", "window_fix", "AsyncTracker"]

try:  # numba is a dependency; keep the module importable without a working JIT
    from numba import njit
except ImportError:  # pragma: no cover
    njit = None


def _predict_py(x, P, dt, q, qb, nb):
    """In place: x <- F x, P <- F P Fᵀ + Q (constant velocity; bias random walk)."""
    n = x.shape[0]
    for i in range(3):
        x[i] += dt * x[3 + i]
    for i in range(3):
        for j in range(n):
            P[i, j] += dt * P[3 + i, j]
    for i in range(n):
        for j in range(3):
            P[i, j] += dt * P[i, 3 + j]
    for i in range(3):
        P[i, i] += q * dt ** 3 / 3
        P[i, i + 3] += q * dt ** 2 / 2
        P[i + 3, i] += q * dt ** 2 / 2
        P[i + 3, i + 3] += q * dt
    for i in range(6, 6 + nb):
        P[i, i] += qb * dt


def _innov_py(x, P, ax, ay, az, r, k, b_fixed, nb, R):
    """(ν, S, h0, h1, h2) of one range: H = [unit line of sight, 0, 0, 0, 1 on bias k]."""
    dx, dy, dz = x[0] - ax, x[1] - ay, x[2] - az
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    dm = max(d, 1e-9)
    h0, h1, h2 = dx / dm, dy / dm, dz / dm
    S = R
    for i in range(3):
        hi = (h0, h1, h2)[i]
        S += hi * (h0 * P[i, 0] + h1 * P[i, 1] + h2 * P[i, 2])
    if nb:
        j = 6 + k
        S += 2.0 * (h0 * P[j, 0] + h1 * P[j, 1] + h2 * P[j, 2]) + P[j, j]
        b = x[j]
    else:
        b = b_fixed
    return r - b - d, S, h0, h1, h2


def _scalar_update_py(x, P, PH, S, nu):
    n = x.shape[0]
    for i in range(n):
        x[i] += PH[i] / S * nu
    for i in range(n):
        ki = PH[i] / S
        for j in range(n):
            P[i, j] -= ki * PH[j]
    for i in range(n):
        for j in range(i + 1, n):
            v = 0.5 * (P[i, j] + P[j, i])
            P[i, j] = v
            P[j, i] = v


def _update_py(x, P, h0, h1, h2, k, nb, nu, R, hz, hs2, use_h):
    """In place: the Kalman update by one range (H as in :func:`_innovation_py`), then the
    height pseudo-measurement z = hz (variance hs2) when ``use_h``."""
    n = x.shape[0]
    PH = np.empty(n)
    for i in range(n):
        PH[i] = h0 * P[i, 0] + h1 * P[i, 1] + h2 * P[i, 2] + (P[i, 6 + k] if nb else 0.0)
    S = R + h0 * PH[0] + h1 * PH[1] + h2 * PH[2] + (PH[6 + k] if nb else 0.0)
    _scalar_update(x, P, PH, S, nu)
    if use_h:
        for i in range(n):
            PH[i] = P[i, 2]
        _scalar_update(x, P, PH, hs2 + PH[2], hz - x[2])


if njit is not None:
    _predict = njit(cache=True)(_predict_py)
    _innov = njit(cache=True)(_innov_py)
    _scalar_update = njit(cache=True)(_scalar_update_py)
    _update = njit(cache=True)(_update_py)
else:  # pragma: no cover
    _predict, _innov, _scalar_update, _update = (_predict_py, _innov_py, _scalar_update_py,
                                                 _update_py)


def auto_settings(t_s, anchor_idx, n_anchors: int, *, min_window_s: float = 0.3) -> dict:
    """The tracker's rate-dependent defaults from a log's time stamps.

    ``window_s``: twice the median over anchors of each anchor's median interval between
    ranges (so that a full round of the anchors fits in the window twice over), at least
    ``min_window_s``; ``restart_n``: three ranges per anchor.
    """
    t = np.asarray(t_s, float)
    a = np.asarray(anchor_idx)
    per = []
    for k in range(n_anchors):
        tk = t[a == k]
        if tk.size >= 2:
            per.append(float(np.median(np.diff(tk))))
    period = float(np.median(per)) if per else min_window_s
    return {"window_s": max(min_window_s, 2.0 * period),
            "restart_n": max(8, 3 * n_anchors), "anchor_period_s": period}


def window_fix(anchors, ranges, *, need: int, sigma_m: float, height_m=None,
               height_sigma_m: float = 0.05, bias_m=0.0, max_resid_m: float = 1.5):
    """Multilateration of one window (latest range per anchor); None when it fails.

    Linear least squares start (the package's ``ls``; with a known height
    :func:`~trustloc.real.solvers.ls_height`), then Gauss–Newton on the ranges (the
    library's fit core, :func:`trustloc.estimators.fit.gauss_newton_fit`; with a height,
    :func:`~trustloc.real.solvers.gn_height`). A solution whose RMS residual exceeds
    ``max_resid_m`` is refused, after trying to leave out the worst range while more than
    ``need`` remain (one NLOS range in the window).
    """
    from ..estimators import estimate
    from ..estimators.fit import gauss_newton_fit

    A = np.asarray(anchors, float)
    R = np.asarray(ranges, float) - np.asarray(bias_m, float)
    use = np.ones(R.size, bool)
    while use.sum() >= need:
        a, r = A[use], R[use]
        if height_m is not None:
            x0 = ls_height(a, r, height_m)
            p = None if x0 is None else gn_height(a, r, x0, sigma_m=sigma_m,
                                                  height_m=height_m,
                                                  height_sigma_m=height_sigma_m)[0]
        else:
            e = estimate(a[None], r[None], method="ls")
            p = None
            if e.usable[0]:
                p, _ = gauss_newton_fit(a, r, np.ones(r.size), e.position_m[0])
                p = np.asarray(p, float)
        if p is None or not np.all(np.isfinite(p)):
            return None
        res = np.linalg.norm(A - p, axis=1) - R
        if math.sqrt(float(np.mean(res[use] ** 2))) <= max_resid_m:
            return p
        if use.sum() == need:
            return None
        worst = np.flatnonzero(use)[np.argmax(np.abs(res[use]))]
        use[worst] = False
    return None


class BiasRangeEKF(_RangeFilter):
    """Constant-velocity EKF with one range-bias state per anchor, one range per update.

    State ``[x, y, z, vx, vy, vz, b_0 … b_{N-1}]``; white-noise acceleration ``accel_sigma``
    (m/s² per axis); bias random walk ``bias_walk`` (m/√s); range noise ``sigma_m`` (plus
    the anchor's claimed σ_p). A range of normalised innovation squared above ``gate_chi2``
    is rejected unless its anchor was rejected ``gate_max_reject`` times in a row. With
    ``height_m`` a pseudo-measurement z = h (std ``height_sigma_m``) follows every update.
    ``online=False`` freezes the biases at their prior (no bias states are estimated).
    """

    def __init__(self, x0, t0: float, n_anchors: int, *, bias0, bias_sigma_m: float,
                 online: bool = True, accel_sigma: float = 1.0, sigma_m: float = 0.1,
                 gate_chi2: float = 16.0, gate_max_reject: int = 5, height_m=None,
                 height_sigma_m: float = 0.05, init_pos_sigma_m: float = 1.0,
                 init_vel_sigma: float = 1.0, bias_walk: float = 0.005,
                 clip_sigma: float | None = 1.5, long_gate_chi2: float | None = None):
        nb = int(n_anchors) if online else 0
        self.nb = nb
        super().__init__(x0, t0, [init_pos_sigma_m ** 2] * 3 + [init_vel_sigma ** 2] * 3
                         + [bias_sigma_m ** 2] * nb, accel_sigma=accel_sigma,
                         sigma_m=sigma_m, gate_chi2=gate_chi2,
                         gate_max_reject=gate_max_reject, height_m=height_m,
                         height_sigma_m=height_sigma_m)
        self.bias_fixed = np.asarray(bias0, float).reshape(-1).copy()
        if nb:
            self.x[6:] = self.bias_fixed
        self.qb = float(bias_walk) ** 2
        self.clip = clip_sigma
        self.long_gate = self.gate if long_gate_chi2 is None else float(long_gate_chi2)

    @property
    def bias_m(self) -> np.ndarray:
        return self.x[6:].copy() if self.nb else self.bias_fixed.copy()

    def predict(self, t: float) -> None:
        """Propagate to time ``t`` (no-op for t <= the filter's time)."""
        dt = float(t) - self.t
        if dt <= 0:
            return
        _predict(self.x, self.P, dt, self.q, self.qb, self.nb)
        self.t = float(t)

    def update_range(self, t: float, anchor_m, range_m: float, k: int, *,
                     sigma_p_m: float = 0.0, weight: float = 1.0):
        """Predict to ``t`` and fuse one range of anchor ``k``.

        Returns
        -------
        (accepted, nis) : bool, float
            ``accepted`` False when gated out or weight 0; ``nis`` the normalised innovation
            squared before the update.
        """
        self.predict(t)
        R = self.sigma_m ** 2 + float(sigma_p_m) ** 2
        nu, S, h0, h1, h2 = _innov(self.x, self.P, float(anchor_m[0]), float(anchor_m[1]),
                                   float(anchor_m[2]), float(range_m), int(k),
                                   float(self.bias_fixed[k]) if not self.nb else 0.0,
                                   self.nb, R)
        nis = nu * nu / S
        if weight <= 0:
            return False, nis
        if self._gated(k, nis > (self.long_gate if nu > 0 else self.gate)):
            return False, nis
        Rw = R / weight
        if self.clip is not None:
            # Huber's ψ on the innovation: one long (NLOS) range that passes the gate moves
            # the state no more than a ``clip_sigma`` innovation would
            lim = self.clip * math.sqrt(S - R + Rw)
            nu = max(-lim, min(lim, nu))
        _update(self.x, self.P, h0, h1, h2, int(k), self.nb, nu, Rw,
                0.0 if self.h is None else float(self.h), self.hs2, self.h is not None)
        return True, nis


class AsyncTracker:
    """Window start + :class:`BiasRangeEKF` + restart, fed one range at a time.

    Parameters
    ----------
    anchors_n : int  number of anchors (ranges carry their index ``k``)
    need : int  distinct anchors for a window fix (4; 3 with ``height_m``)
    window_s : float  the start window
    restart_n : int ; restart_nis : float  the lost test (median NIS of the last ranges)
    bias0 : (N,) prior (or fixed) per-anchor range bias ; bias_sigma_m : float ; online : bool
    ekf : dict  the remaining :class:`BiasRangeEKF` keyword arguments
    """

    def __init__(self, anchors_n: int, *, need: int, window_s: float, restart_n: int,
                 restart_nis: float, bias0, bias_sigma_m: float, online: bool,
                 sigma_m: float, height_m=None, height_sigma_m: float = 0.05,
                 init_vel_sigma: float = 2.0, **ekf):
        self.N = int(anchors_n)
        self.need = int(need)
        self.window_s = float(window_s)
        self.restart_n = int(restart_n)
        self.restart_nis = float(restart_nis)
        self.bias0 = np.asarray(bias0, float)
        self.bias_sigma_m = float(bias_sigma_m)
        self.online = bool(online)
        self.sigma_m = float(sigma_m)
        self.h = height_m
        self.hs = float(height_sigma_m)
        self.init_vel_sigma = float(init_vel_sigma)
        self.ekf_kw = ekf
        self.latest_t = np.full(self.N, -np.inf)
        self.latest_a = np.zeros((self.N, 3))
        self.latest_r = np.zeros(self.N)
        self.ekf: BiasRangeEKF | None = None
        self.lost = False
        self.recent: deque = deque(maxlen=self.restart_n)
        self.n_starts = 0
        self.n_restarts = 0
        self.n_wait = 0
        self.n_gated = 0
        self.n_forced = 0

    @property
    def started(self) -> bool:
        return self.ekf is not None

    def _try_start(self, t: float) -> bool:
        fresh = np.flatnonzero(t - self.latest_t <= self.window_s)
        if fresh.size < self.need:
            return False
        bias = self.bias0[fresh] if not self.ekf or not self.online else \
            self.ekf.bias_m[fresh]
        p = window_fix(self.latest_a[fresh], self.latest_r[fresh], need=self.need,
                       sigma_m=self.sigma_m, height_m=self.h, height_sigma_m=self.hs,
                       bias_m=bias)
        if p is None:
            return False
        old = self.ekf
        if old is not None:
            self.n_gated += old.n_gated
            self.n_forced += old.n_forced
        b0 = self.bias0 if old is None else old.bias_m
        # the window spans motion: start uncertain by what a target moves in it
        pos_sigma = max(0.5, 1.0 * self.window_s)
        self.ekf = BiasRangeEKF(p, t, self.N, bias0=b0, bias_sigma_m=self.bias_sigma_m,
                                online=self.online, sigma_m=self.sigma_m, height_m=self.h,
                                height_sigma_m=self.hs, init_pos_sigma_m=pos_sigma,
                                init_vel_sigma=self.init_vel_sigma, **self.ekf_kw)
        if old is not None:
            self.n_restarts += 1
        self.n_starts += 1
        self.lost = False
        self.recent.clear()
        return True

    def predict(self, t: float) -> None:
        if self.ekf is not None:
            self.ekf.predict(t)

    @property
    def position_m(self) -> np.ndarray:
        return self.ekf.position_m

    def add(self, t: float, anchor_m, range_m: float, k: int, *, sigma_p_m: float = 0.0,
            weight: float = 1.0) -> bool:
        """Feed one range (after the caller's detector weight); True when it was fused."""
        accepted = False
        if self.ekf is not None:
            accepted, nis = self.ekf.update_range(t, anchor_m, range_m, k,
                                                  sigma_p_m=sigma_p_m, weight=weight)
            if weight > 0:
                self.recent.append(nis)
                if (len(self.recent) == self.restart_n
                        and statistics.median(self.recent) > self.restart_nis):
                    self.lost = True
        if weight > 0:
            self.latest_t[k] = t
            self.latest_a[k] = anchor_m
            self.latest_r[k] = range_m
        if self.ekf is None or self.lost:
            if not self._try_start(t):
                if self.ekf is None:
                    self.n_wait += 1
        return accepted

    def report(self) -> dict:
        g = self.n_gated + (self.ekf.n_gated if self.ekf else 0)
        f = self.n_forced + (self.ekf.n_forced if self.ekf else 0)
        out = {"init_wait_ranges": self.n_wait, "ekf_gated": g, "ekf_forced": f,
               "starts": self.n_starts, "restarts": self.n_restarts,
               "window_s": self.window_s}
        if self.ekf is not None:
            out["anchor_bias_m"] = self.ekf.bias_m.tolist()
        return out
