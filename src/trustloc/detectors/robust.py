"""Robust-statistics baselines beyond the paper: RAIM-style FDE, M-estimation, RANSAC.

The paper compares its time-evolving anomaly detection (TAD) with degree-of-consistency and
recursive baselines only (Sec. VII). Navigation receivers and robust statistics have older,
well-understood answers to "some of my ranges lie"; this module implements three of them as
:class:`~trustloc.detectors.base.Detector` objects so they can be run in the same security
scenarios (issue item 5):

* :class:`RAIMDetector` — receiver-autonomous integrity monitoring with fault detection and
  exclusion (FDE) as GNSS receivers do it: a weighted Gauss-Newton fit, a chi-square test of
  the weighted residual sum of squares with ``N - 3`` degrees of freedom at a stated
  false-alarm probability, exclusion of the link with the largest normalised (studentised)
  residual, repeated while the test fails and at least ``min_links`` links remain.
* :class:`HuberDetector` — an M-estimator (Huber, or Cauchy) solved by iteratively
  re-weighted least squares; its final IRLS weights are the detector's weights.
* :class:`RANSACDetector` — hypotheses from minimal subsets of 4 anchors, scored by MSAC
  (truncated quadratic) or least trimmed squares, inlier threshold in units of σ^f, followed
  by a refit on the consensus set; weights are the inlier indicator.

All three are *memoryless*: they look only at the links of the current step (plus the
previous estimate as a warm start), unlike TAD, whose reputation evolves over time.

Common model
------------
Every detector here (and the DOC and recursive baselines, which reuse the helpers below) uses
the package-wide residual of link ``n`` at a position ``p``::

    r_n(p) = ‖p − p°_n‖ − d°_n + μ_n^f,          z_n = r_n / σ_n^f

with ``μ^f, σ^f`` the fitted per-link error mean and spread from
``ctx.mu_f_m, ctx.sigma_f_m``. Under no attack ``z_n`` is approximately standard normal.
The fits are weighted least squares in ``r`` with weights ``1/σ^f²`` (the maximum-likelihood
estimator of that Gaussian model), solved by a batched, damped Gauss-Newton iteration with
backtracking, started from the weighted linear (lifted) least-squares solution, or from the
previous estimate where one is available. Everything is vectorised over targets: the only
Python loops run over iterations, exclusion rounds or blocks of subsets.

Protocol
--------
These detectors decide everything in :meth:`weights` (before the tracker estimates), store
the flags of that decision in the returned state under ``"flags"``, and :meth:`update`
returns them. If :meth:`update` is called without a preceding :meth:`weights` for links of
the same shape it falls back to a residual test at the given position (``|z| > flag_z``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numba import njit

from .. import _numba_cache, plugins  # noqa: F401  (_numba_cache: kernels cached by content)
from .._validate import check_type
from ..config import Config, param
from ..errors import InputError, bad_param
from ..estimators._kernels import NO_PRIOR, gn_core
from ..estimators.fit import DIST_EPS_M as _DIST_EPS_M
from ..estimators.fit import LINE_SEARCH, gauss_newton_fit, ls_start
from ..types import Links
from .base import DetectionContext, Detector

__all__ = [
    "HuberDetector",
    "RAIMDetector",
    "RANSACDetector",
    "link_residuals",
]

#: smallest spread used in a normalised residual (m); keeps 1/σ finite
_SIGMA_EPS_M = 1e-6


# ---------------------------------------------------------------------------------------------
# shared batched helpers (also used by detectors.doc and detectors.recursive)
# ---------------------------------------------------------------------------------------------
def sigma_floor_param():
    """The ``sigma_floor_m`` field of the residual-test detectors (RAIM, Huber, RANSAC,
    recursive, WDOC/TWDOC): a floor on σ^f (m), 0 by default; :func:`prepare_links` applies
    it."""
    return param(0.0, ge=0.0, unit="m", doc="floor on σ^f")


def prepare_links(links: Links, ctx: DetectionContext, func: str, sigma_floor_m: float = 0.0):
    """Check the context against the links and return clean arrays.

    Returns
    -------
    anchor_pos_m : (B, N, 3)
    rho_m : (B, N) corrected range ``d° − μ^f`` (0 in empty slots)
    sigma_m : (B, N) per-link spread ``max(σ^f, sigma_floor_m)`` (1 in empty slots)
    mask : (B, N) bool
    """
    check_type(links, Links, func, "links", "a trustloc.types.Links")
    mask = np.asarray(links.mask, dtype=bool)
    shape = mask.shape
    arrs = []
    for name in ("mu_f_m", "sigma_f_m"):
        v = getattr(ctx, name, None)
        if v is None:
            raise bad_param(func, f"ctx.{name}", f"an array of shape {shape}", None)
        v = np.asarray(v, dtype=np.float64)
        if v.shape != shape:
            raise InputError(f"The 'ctx.{name}' parameter of {func} must have shape {shape}"
                             f" (the links' mask). Got shape {v.shape} instead.")
        if not np.all(np.isfinite(v[mask])):
            raise InputError(f"The 'ctx.{name}' parameter of {func} must be finite on used "
                             f"links. Got NaN/inf values instead.")
        arrs.append(v)
    mu, sig = arrs
    if np.any(sig[mask] < 0):
        raise InputError(f"The 'ctx.sigma_f_m' parameter of {func} must be non-negative. "
                         f"Got minimum {float(np.min(sig[mask]))!r} instead.")
    rho = np.where(mask, links.range_m - np.where(mask, mu, 0.0), 0.0)
    sigma = np.where(mask, np.maximum(np.maximum(sig, sigma_floor_m), _SIGMA_EPS_M), 1.0)
    return np.asarray(links.anchor_pos_m, dtype=np.float64), rho, sigma, mask


def link_residuals(position_m, anchor_pos_m, rho_m):
    """Residuals ``r_n = ‖p − p°_n‖ − ρ_n`` (with ``ρ = d° − μ^f``).

    Parameters
    ----------
    position_m : (..., 3)
    anchor_pos_m : (..., N, 3)
    rho_m : (..., N)

    Returns
    -------
    r_m : (..., N)
    """
    diff = position_m[..., None, :] - anchor_pos_m
    return np.sqrt(np.einsum("...i,...i->...", diff, diff)) - rho_m


def _initial_position(anchor_pos_m, rho_m, weight, ctx: DetectionContext | None):
    """Warm start: the previous estimate where finite, else the weighted LS solution
    (:func:`trustloc.estimators.fit.ls_start`)."""
    x_ls, _ = ls_start(anchor_pos_m, rho_m, weight)
    prev = None if ctx is None else getattr(ctx, "prev_position_m", None)
    if prev is not None:
        prev = np.asarray(prev, dtype=np.float64)
        if prev.shape == x_ls.shape:
            good = np.all(np.isfinite(prev), -1)
            x_ls = np.where(good[..., None], prev, x_ls)
    return x_ls


def normalised_residuals(position_m, anchor_pos_m, rho_m, sigma_m, mask):
    """``z_n = r_n / σ_n`` with 0 in empty slots and where the position is NaN, shape (B, N)."""
    z = link_residuals(np.nan_to_num(position_m), anchor_pos_m, rho_m) / sigma_m
    ok = np.all(np.isfinite(position_m), -1)[..., None]
    return np.where(mask & ok, z, 0.0)


def studentised_residuals(position_m, anchor_pos_m, rho_m, sigma_m, active):
    """Residuals divided by their standard deviation under the linearised WLS fit.

    ``t_n = r_n / (σ_n sqrt(1 − h_nn))`` with ``h_nn = w_n J_n (JᵀWJ)⁻¹ J_nᵀ`` the leverage of
    link ``n`` (``w = 1/σ²``); this is the normalised residual of GNSS FDE. Shape (B, N), 0
    outside ``active``.
    """
    w = np.where(active, 1.0 / sigma_m ** 2, 0.0)
    p = np.nan_to_num(position_m)
    diff = p[..., None, :] - anchor_pos_m
    dist = np.maximum(np.linalg.norm(diff, axis=-1), _DIST_EPS_M)
    jac = diff / dist[..., None]
    hess = np.einsum("...n,...ni,...nj->...ij", w, jac, jac)
    damp = 1e-9 * np.trace(hess, axis1=-2, axis2=-1) + 1e-12
    cov = np.linalg.inv(hess + damp[..., None, None] * np.eye(3))
    lev = w * np.einsum("...ni,...ij,...nj->...n", jac, cov, jac)
    r = dist - rho_m
    t = r / (sigma_m * np.sqrt(np.clip(1.0 - lev, 1e-6, None)))
    return np.where(active, t, 0.0)


class _MemorylessDetector(Detector):
    """Shared protocol glue: weights() decides and stores flags, update() returns them."""

    flag_z: float = 3.0
    sigma_floor_m: float = 0.0

    def init_state(self, batch: int, n_ids: int) -> dict:
        return {}

    def update(self, state: dict, links: Links, position_m: np.ndarray,
               ctx: DetectionContext):
        flags = state.get("flags")
        if flags is not None and np.shape(flags) == links.mask.shape:
            new = dict(state)
            new.pop("flags")
            return np.asarray(flags, dtype=bool) & links.mask, new
        a, rho, sig, mask = prepare_links(links, ctx, f"{type(self).__name__}.update",
                                          self.sigma_floor_m)
        pos = np.asarray(position_m, dtype=np.float64)
        z = normalised_residuals(pos, a, rho, sig, mask)
        return mask & (np.abs(z) > self.flag_z), dict(state)


# ---------------------------------------------------------------------------------------------
# RAIM fault detection and exclusion
# ---------------------------------------------------------------------------------------------
@plugins.builtin("detector", doc="RAIM fault detection and exclusion (beyond the paper)",
                 paper=False)
@dataclass(frozen=True)
class RAIMDetector(_MemorylessDetector, Config):
    """RAIM-style fault detection and exclusion (FDE) of lying anchors, as in GNSS receivers.

    Per target and step: fit ``p̂`` by weighted Gauss-Newton (weights ``1/σ^f²``); the test
    statistic ``T = Σ_n z_n²`` over the links in use follows ``χ²(N_used − 3)`` when all links
    are honest and Gaussian; if ``T`` exceeds the ``1 − p_fa`` quantile and at least
    ``min_links`` links are in use, exclude the link with the largest studentised residual
    ``|r_n| / (σ_n sqrt(1 − h_nn))``, refit and test again. Excluded links get weight 0, kept
    links weight 1, and the excluded links are the flags.

    Parameters
    ----------
    p_fa : float
        False-alarm probability of one chi-square test (per target and step), in (0, 1).
        With honest Gaussian residuals the first test fails with this probability (checked
        in the tests), so about ``p_fa`` honest links per target and step are excluded.
    min_links : int
        Exclusion needs at least this many links in use (>= 5: after excluding one, 4 remain
        and the fit still has a degree of freedom to test).
    max_exclusions : int or None
        Cap on exclusions per step (None: until the test passes or ``min_links`` is reached).
    n_iter : int
        Gauss-Newton iterations per fit.
    sigma_floor_m : float
        Floor on σ^f (m) in the test (0: use the fitted spread as given).

    Notes
    -----
    ``state["integrity_alarm"]`` (B,) holds whether the final test still fails (detection
    without successful exclusion), the GNSS "RAIM alarm".
    """

    p_fa: float = param(0.01, gt=0.0, lt=1.0,
                        doc="false-alarm probability of one chi-square test")
    min_links: int = param(5, ge=5, doc="exclusion needs at least this many links in use")
    max_exclusions: int | None = param(None, ge=0, doc="cap on exclusions per step")
    n_iter: int = param(10, ge=1, doc="Gauss-Newton iterations per fit")
    sigma_floor_m: float = sigma_floor_param()

    name: ClassVar[str] = "raim"
    flag_z: ClassVar[float] = 3.0

    def threshold(self, dof):
        """Chi-square threshold ``χ²_{1−p_fa}(dof)``; +inf where ``dof < 1``."""
        from scipy import special  # here: 0.3 s to import

        dof = np.asarray(dof)
        thr = special.chdtri(np.maximum(dof, 1), self.p_fa)   # χ² isf (scipy.stats: 1 s import)
        return np.where(dof >= 1, thr, np.inf)

    def fde(self, links: Links, ctx: DetectionContext):
        """Run detection and exclusion.

        Returns ``(active (B, N) bool, position (B, 3), alarm (B,))``.
        """
        a, rho, sig, mask = prepare_links(links, ctx, "RAIMDetector.weights", self.sigma_floor_m)
        w_all = np.where(mask, 1.0 / sig ** 2, 0.0)
        x0 = _initial_position(a, rho, w_all, ctx)
        pos, _ = gauss_newton_fit(a, rho, w_all, x0, n_iter=self.n_iter)
        active = mask.copy()
        n_max = mask.shape[1] if self.max_exclusions is None else self.max_exclusions
        fail = np.zeros(mask.shape[0], dtype=bool)
        for k in range(n_max + 1):
            z = normalised_residuals(pos, a, rho, sig, active)
            stat = np.sum(z * z, -1)
            n_act = active.sum(-1)
            finite = np.all(np.isfinite(pos), -1)
            # chi-square test of the weighted residual sum of squares, N - 3 dof
            fail = finite & (stat > self.threshold(n_act - 3))
            excl = fail & (n_act >= self.min_links)
            if k == n_max or not np.any(excl):
                break
            rows = np.flatnonzero(excl)
            t = studentised_residuals(pos[rows], a[rows], rho[rows], sig[rows], active[rows])
            worst = np.argmax(np.where(active[rows], np.abs(t), -np.inf), axis=-1)
            active[rows, worst] = False
            w = np.where(active[rows], 1.0 / sig[rows] ** 2, 0.0)
            pos[rows], _ = gauss_newton_fit(a[rows], rho[rows], w, pos[rows],
                                            n_iter=self.n_iter)
        return active, pos, fail

    def weights(self, state: dict, links: Links, ctx: DetectionContext):
        active, _, alarm = self.fde(links, ctx)
        new = dict(state)
        new["flags"] = links.mask & ~active
        new["integrity_alarm"] = alarm
        return np.where(active, 1.0, 0.0), new


# ---------------------------------------------------------------------------------------------
# M-estimation by IRLS
# ---------------------------------------------------------------------------------------------
def m_weights(z, loss: str, c: float):
    """IRLS weights ``ψ(z)/z`` of the Huber or Cauchy loss, in (0, 1].

    Huber: ``min(1, c/|z|)``; Cauchy: ``1/(1 + (z/c)²)``.
    """
    az = np.abs(z)
    if loss == "huber":
        return np.minimum(1.0, c / np.maximum(az, 1e-300))
    return 1.0 / (1.0 + (az / c) ** 2)


@plugins.builtin("detector", doc="Huber IRLS (beyond the paper)", paper=False)
@dataclass(frozen=True)
class HuberDetector(_MemorylessDetector, Config):
    """M-estimator (Huber or Cauchy loss) by iteratively re-weighted least squares.

    Minimises ``Σ_n ρ(z_n)`` with ``z_n = r_n/σ^f_n`` by IRLS: start from the previous estimate
    (or the weighted LS/GN fit of all links), then repeat ``n_irls`` times: weights
    ``u_n = ψ(z_n)/z_n``, a few Gauss-Newton steps on ``Σ u_n r_n²/σ_n²``. The final ``u_n``
    (in (0, 1]) are the detector's weights; links with ``|z_n| > flag_z`` at the final
    estimate are flagged.

    Parameters
    ----------
    loss : {"huber", "cauchy"}
    c : float or None
        Tuning constant in units of σ (None: 1.345 for Huber, 2.385 for Cauchy — 95 %
        efficiency at the Gaussian).
    n_irls : int
        Re-weighting rounds.
    n_gn : int
        Gauss-Newton iterations per round.
    flag_z : float
        Flag threshold on ``|z|`` (3: about 0.27 % of honest Gaussian links flagged).
    sigma_floor_m : float
        Floor on σ^f (m).
    """

    loss: str = param("huber", choices=("huber", "cauchy"), doc="M-estimator loss")
    c: float | None = param(None, gt=0.0, doc="tuning constant in σ units (none: 95 % "
                            "efficiency)")
    n_irls: int = param(8, ge=1, doc="re-weighting rounds")
    n_gn: int = param(3, ge=1, doc="Gauss-Newton iterations per round")
    flag_z: float = param(3.0, gt=0.0, doc="flag threshold on |z|")
    sigma_floor_m: float = sigma_floor_param()

    name: ClassVar[str] = "huber"

    @property
    def tuning(self) -> float:
        """The tuning constant in use (σ units)."""
        if self.c is not None:
            return float(self.c)
        return 1.345 if self.loss == "huber" else 2.385

    def fit(self, links: Links, ctx: DetectionContext):
        """Return ``(u (B, N) weights, position (B, 3), z (B, N))``."""
        a, rho, sig, mask = prepare_links(links, ctx, "HuberDetector.weights",
                                          self.sigma_floor_m)
        w0 = np.where(mask, 1.0 / sig ** 2, 0.0)
        x0 = _initial_position(a, rho, w0, ctx)
        pos, _ = gauss_newton_fit(a, rho, w0, x0, n_iter=self.n_gn)
        u = np.where(mask, 1.0, 0.0)
        for _ in range(self.n_irls):
            z = normalised_residuals(pos, a, rho, sig, mask)
            u = np.where(mask, m_weights(z, self.loss, self.tuning), 0.0)
            pos, _ = gauss_newton_fit(a, rho, u * w0, pos, n_iter=self.n_gn)
        z = normalised_residuals(pos, a, rho, sig, mask)
        u = np.where(mask, m_weights(z, self.loss, self.tuning), 0.0)
        ok = np.all(np.isfinite(pos), -1)[:, None]
        u = np.where(ok, u, np.where(mask, 1.0, 0.0))
        return u, pos, z

    def weights(self, state: dict, links: Links, ctx: DetectionContext):
        u, _, z = self.fit(links, ctx)
        new = dict(state)
        new["flags"] = links.mask & (np.abs(z) > self.flag_z)
        return u, new


# ---------------------------------------------------------------------------------------------
# RANSAC / least trimmed squares over minimal subsets
# ---------------------------------------------------------------------------------------------
def minimal_subsets(mask, n_subsets: int, rng: np.random.Generator, size: int = 4):
    """Random ``size``-subsets of the used slots of every target.

    One table of random keys of shape (n_subsets, N) is drawn from ``rng`` and shared by all
    targets; for target ``b`` the keys of empty slots are set to +inf and the ``size``
    smallest are taken, so each subset is a uniform draw among the used slots and the
    subsets of target ``b`` do not depend on the other targets of the batch.

    Returns
    -------
    idx : (B, n_subsets, size) int slot indices
    ok : (B,) bool, False where fewer than ``size`` slots are used
    """
    B, N = mask.shape
    keys = rng.random((n_subsets, N))
    k = np.where(mask[:, None, :], keys[None], np.inf)
    if N > size:
        idx = np.argpartition(k, size - 1, axis=-1)[..., :size]
    else:
        idx = np.broadcast_to(np.arange(N), (B, n_subsets, N))[..., :size]
    return np.sort(idx, axis=-1), mask.sum(-1) >= size



_PIVOT_RTOL = 1e-9


@njit(cache=True)
def _hypotheses_nb(a, rho, sig, mask, idx, inlier_z, n_hyp_iter, mode, damping, prior):
    """The RANSAC hypotheses: for every target ``b`` and subset ``k``, solve the 4 lifted
    range equations of ``idx[b, k]`` exactly (Gaussian elimination with partial pivoting on
    anchors centred on their mean; degenerate if a pivot is below ``1e-9`` times the largest
    entry), refine by ``n_hyp_iter`` weighted Gauss–Newton steps on the 4 links (the core
    :func:`trustloc.estimators._kernels.gn_core` with ``damping``, the line search, and no
    ``prior``), and score the hypothesis on every used link: ``mode=0`` MSAC
    ``Σ min(z², t²)``, ``mode=1`` LTS (sum of the ``⌈(N_used+4)/2⌉`` smallest ``z²``).

    ``a`` (B, N, 3), ``rho``, ``sig`` (B, N), ``mask`` (B, N) bool, ``idx`` (B, K, 4) slot
    indices. Returns ``best_x (B, 3)`` (NaN where no hypothesis was valid) and
    ``best_score (B,)`` (+inf there). Its NumPy oracle is in ``tests/_oracles.py``.
    """
    B, N = mask.shape
    K = idx.shape[1]
    best_x = np.full((B, 3), np.nan)
    best_s = np.full(B, np.inf)
    hm = np.zeros((4, 5))
    ac = np.zeros((4, 3))
    rs = np.zeros(4)
    ws = np.zeros(4)
    z2 = np.zeros(N)
    x = np.zeros(3)
    sa = np.zeros((1, 4, 3))
    sd = np.zeros((1, 4))
    sw = np.zeros((1, 4))
    sm = np.ones((1, 4), dtype=np.bool_)
    for b in range(B):
        n_used = 0
        for n in range(N):
            if mask[b, n]:
                n_used += 1
        hh = int(np.ceil((n_used + 4) / 2))
        hh = max(1, min(hh, max(n_used, 1)))
        for k in range(K):
            c0 = 0.0
            c1 = 0.0
            c2 = 0.0
            for j in range(4):
                n = idx[b, k, j]
                c0 += a[b, n, 0]
                c1 += a[b, n, 1]
                c2 += a[b, n, 2]
            c0 /= 4.0
            c1 /= 4.0
            c2 /= 4.0
            amax = 0.0
            for j in range(4):
                n = idx[b, k, j]
                ac[j, 0] = a[b, n, 0] - c0
                ac[j, 1] = a[b, n, 1] - c1
                ac[j, 2] = a[b, n, 2] - c2
                rs[j] = rho[b, n]
                ws[j] = 1.0 / (sig[b, n] * sig[b, n])
                hm[j, 0] = -2.0 * ac[j, 0]
                hm[j, 1] = -2.0 * ac[j, 1]
                hm[j, 2] = -2.0 * ac[j, 2]
                hm[j, 3] = 1.0
                hm[j, 4] = rs[j] * rs[j] - (ac[j, 0] ** 2 + ac[j, 1] ** 2 + ac[j, 2] ** 2)
                for q in range(4):
                    amax = max(amax, abs(hm[j, q]))
            tol = _PIVOT_RTOL * amax
            good = True
            for col in range(4):
                piv = col
                best = abs(hm[col, col])
                for r in range(col + 1, 4):
                    if abs(hm[r, col]) > best:
                        best = abs(hm[r, col])
                        piv = r
                if piv != col:
                    for q in range(5):
                        tmp = hm[col, q]
                        hm[col, q] = hm[piv, q]
                        hm[piv, q] = tmp
                pv = hm[col, col]
                if not abs(pv) > tol:
                    good = False
                    break
                for r in range(col + 1, 4):
                    fac = hm[r, col] / pv
                    for q in range(5):
                        hm[r, q] -= fac * hm[col, q]
            if not good:
                continue
            sol = np.zeros(4)
            for r in range(3, -1, -1):
                acc = hm[r, 4]
                for j in range(r + 1, 4):
                    acc -= hm[r, j] * sol[j]
                sol[r] = acc / hm[r, r]
            x[0] = sol[0] + c0
            x[1] = sol[1] + c1
            x[2] = sol[2] + c2
            # n_hyp_iter steps of the package's Gauss–Newton core on the 4 links (line search,
            # no step tolerance)
            for j in range(4):
                n = idx[b, k, j]
                sa[0, j, 0] = a[b, n, 0]
                sa[0, j, 1] = a[b, n, 1]
                sa[0, j, 2] = a[b, n, 2]
                sd[0, j] = rs[j]
                sw[0, j] = ws[j]
            x[0], x[1], x[2], _, _, _ = gn_core(sa, sd, sm, sw, True, 0, x[0], x[1], x[2],
                                               n_hyp_iter, -1.0, 0.0, damping, prior)
            if not (np.isfinite(x[0]) and np.isfinite(x[1]) and np.isfinite(x[2])):
                continue
            m = 0
            for n in range(N):
                if mask[b, n]:
                    e0 = x[0] - a[b, n, 0]
                    e1 = x[1] - a[b, n, 1]
                    e2 = x[2] - a[b, n, 2]
                    z = (np.sqrt(e0 * e0 + e1 * e1 + e2 * e2) - rho[b, n]) / sig[b, n]
                    z2[m] = z * z
                    m += 1
            sc = 0.0
            if mode == 0:
                t2 = inlier_z * inlier_z
                for q in range(m):
                    sc += min(z2[q], t2)
            else:
                srt = np.sort(z2[:m])
                for q in range(hh):
                    sc += srt[q]
            if sc < best_s[b]:
                best_s[b] = sc
                best_x[b, 0] = x[0]
                best_x[b, 1] = x[1]
                best_x[b, 2] = x[2]
    return best_x, best_s



@plugins.builtin("detector", doc="RANSAC (beyond the paper)", paper=False)
@dataclass(frozen=True)
class RANSACDetector(_MemorylessDetector, Config):
    """RANSAC (MSAC) or least-trimmed-squares consensus over minimal 4-anchor subsets.

    Per target and step: ``n_subsets`` random 4-subsets of the used links each give a
    hypothesis (lifted LS solution of the 4 equations refined by ``n_hyp_iter`` Gauss-Newton
    steps); every hypothesis is scored on all links (``score="msac"``: ``Σ min(z², t²)``;
    ``"lts"``: sum of the ``h`` smallest ``z²`` with ``h = ⌈(N_used + 4)/2⌉``); the best is
    refitted on its inliers ``|z| < inlier_z`` and the inliers recomputed ``n_refit`` times.
    Weights are 1 for inliers and 0 otherwise; the outliers are the flags. Targets with
    fewer than 5 links or fewer than 4 inliers fall back to weight 1 and no flags.

    Parameters
    ----------
    n_subsets : int
        Hypotheses per target and step. With a fraction ``ε`` of lying links, the chance that
        no subset is clean is ``(1 − (1−ε)⁴)^n_subsets``: 1e-15 for ε = 0.3 and 128 subsets.
    inlier_z : float
        Inlier threshold in units of σ^f (3: 0.27 % of honest Gaussian links rejected).
    score : {"msac", "lts"}
    n_hyp_iter : int
        Gauss-Newton steps on each minimal subset.
    n_refit : int
        Refit-and-reclassify rounds on the consensus set.
    seed : int
        Seed of the subset draws. The subsets of step ``t`` come from
        ``default_rng([seed, t])`` with ``t`` counted in the state, so runs are reproducible
        and independent of the batch composition.
    sigma_floor_m : float
        Floor on σ^f (m).
    """

    n_subsets: int = param(128, ge=1, doc="hypotheses per target and step")
    inlier_z: float = param(3.0, gt=0.0, doc="inlier threshold in units of σ^f")
    score: str = param("msac", choices=("msac", "lts"), doc="consensus score")
    n_hyp_iter: int = param(2, ge=0, doc="Gauss-Newton steps on each minimal subset")
    n_refit: int = param(2, ge=1, doc="refit-and-reclassify rounds on the consensus set")
    seed: int = param(0, ge=0, doc="seed of the subset draws")
    sigma_floor_m: float = sigma_floor_param()

    name: ClassVar[str] = "ransac"

    @property
    def flag_z(self) -> float:  # type: ignore[override]
        return self.inlier_z

    def init_state(self, batch: int, n_ids: int) -> dict:
        return {"step": 0}

    def consensus(self, links: Links, ctx: DetectionContext, step: int = 0):
        """Return ``(inlier (B, N) bool, position (B, 3), ok (B,))``."""
        a, rho, sig, mask = prepare_links(links, ctx, "RANSACDetector.weights",
                                          self.sigma_floor_m)
        rng = np.random.default_rng([self.seed, int(step)])
        idx, ok = minimal_subsets(mask, self.n_subsets, rng)
        ok &= mask.sum(-1) >= 5
        mode = 0 if self.score == "msac" else 1
        best_x, best_score = _hypotheses_nb(a, rho, sig, mask, idx.astype(np.int64),
                                            float(self.inlier_z), int(self.n_hyp_iter), mode,
                                            LINE_SEARCH, NO_PRIOR)
        ok &= np.isfinite(best_score)
        pos = best_x
        inl = mask & ok[:, None]
        for _ in range(self.n_refit):
            z = normalised_residuals(pos, a, rho, sig, mask)
            inl = mask & (np.abs(z) < self.inlier_z) & ok[:, None]
            enough = inl.sum(-1) >= 4
            ok &= enough
            w = np.where(inl & ok[:, None], 1.0 / sig ** 2, 0.0)
            rows = np.flatnonzero(ok)
            if rows.size:
                pos[rows], _ = gauss_newton_fit(a[rows], rho[rows], w[rows], pos[rows])
        z = normalised_residuals(pos, a, rho, sig, mask)
        inl = mask & ((np.abs(z) < self.inlier_z) | ~ok[:, None])
        return inl, pos, ok

    def weights(self, state: dict, links: Links, ctx: DetectionContext):
        step = int(state.get("step", 0))
        inl, _, ok = self.consensus(links, ctx, step)
        new = dict(state)
        new["step"] = step + 1
        new["flags"] = links.mask & ~inl & ok[:, None]
        return np.where(inl, 1.0, 0.0), new


def _two_sided_z(confidence: float) -> float:
    """Normal quantile ``z`` with ``P(|Z| ≤ z) = confidence``."""
    from scipy import special  # here: 0.3 s to import

    return float(np.sqrt(2.0) * special.erfinv(confidence))
