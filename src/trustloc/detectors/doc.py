"""Degree-of-consistency baselines WDOC and TWDOC (Sec. VII, after Won & Bertino 2019).

The paper compares TAD with "two DOC-based approaches adapted from [Won & Bertino, *Robust
sensor localization against known sensor position attacks*, IEEE TMC 2019]: WDOC and TWDOC
[which] differ in that TWDOC filters detected anomalies using a predefined threshold before
applying them in localization" (paper text L800), and notes that [Won & Bertino] "implements
an iterative exclusion process for anomalies" (L140). Nothing else is given, so this module
builds the following, documented reading (each choice is a parameter):

Degree of consistency
    For each link ``n`` of a target, localize from all *other* links (leave-one-out weighted
    Gauss-Newton fit ``p̂_(−n)``, weights ``1/σ^f²``, warm-started at the all-links fit) and
    measure how consistent anchor ``n``'s report is with what the others say: the predicted
    residual ``e_n = (‖p̂_(−n) − p°_n‖ − d°_n + μ^f_n) / s_n`` with
    ``s_n² = σ^f_n² + J_n Cov(p̂_(−n)) J_nᵀ`` (the residual's own standard deviation: link
    noise plus the uncertainty of the leave-one-out estimate projected on the line of sight).
    ``DOC_n = exp(−e_n²/2)`` (``kernel="gaussian"``, the likelihood of the report relative to
    a perfectly consistent one) or ``DOC_n = 2(1 − Φ(|e_n|))`` (``kernel="pvalue"``, the
    probability that an honest link is at least this inconsistent). Both are in [0, 1].
WDOC
    Weights ``w_n = DOC_n``; flags ``DOC_n < doc_threshold``. With ``n_passes > 1`` the DOC
    is recomputed with the other links of each leave-one-out fit weighted by their DOC of
    the previous pass (and the all-links fit DOC-weighted), so one gross liar no longer
    makes every honest link look inconsistent; the predicted-residual variance then uses
    the sandwich covariance of the weighted fit.
TWDOC
    Links with ``DOC_n < doc_threshold`` are excluded (weight 0) and the others keep the
    weight ``DOC_n``; with ``max_rounds > 1`` the DOC of the remaining links is recomputed
    without the excluded ones and the exclusion repeated (the "iterative exclusion" of the
    original), at most ``max_rounds`` times or until nothing more is excluded.

The consistency is measured against the leave-one-out estimate, which still contains the
other malicious anchors: with 30 % colluding liars (the coordinated bias attack) their common
pull moves ``p̂_(−n)`` towards the lie, which is why the paper finds DOC weak against bias
attacks. Targets with fewer than 5 links (no leave-one-out fit is determined) get DOC = 1.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .. import plugins
from ..config import Config, param
from ..estimators.fit import gauss_newton_fit
from ..types import Links
from .base import DetectionContext
from .robust import (
    _initial_position,
    _MemorylessDetector,
    prepare_links,
    sigma_floor_param,
)

__all__ = ["TWDOCDetector", "WDOCDetector", "degree_of_consistency"]


def degree_of_consistency(anchor_pos_m, rho_m, sigma_m, active, x0_m, *,
                          kernel: str = "gaussian", n_iter: int = 5, prior=None):
    """Leave-one-out degree of consistency of every active link.

    Parameters
    ----------
    anchor_pos_m : (B, N, 3)
    rho_m : (B, N) corrected ranges ``d° − μ^f`` (m)
    sigma_m : (B, N) per-link spread σ^f (m)
    active : (B, N) bool, links taking part
    x0_m : (B, 3) starting point of the leave-one-out fits (the all-links fit)
    kernel : {"gaussian", "pvalue"}
    n_iter : int, Gauss-Newton iterations of each leave-one-out fit
    prior : (B, N) or None
        Weights of the *other* links in the leave-one-out fits (a previous pass's DOC);
        None: all 1.

    Returns
    -------
    doc : (B, N) in [0, 1]; 1 for inactive links and for targets with < 5 active links
    e : (B, N) standardised predicted residuals (0 where ``doc`` is set to 1)
    """
    B, N = active.shape
    w = np.where(active, 1.0 / sigma_m ** 2, 0.0)
    if prior is not None:
        w = w * prior
    off = ~np.eye(N, dtype=bool)
    w_loo = w[:, None, :] * off[None]                               # (B, N_left_out, N)
    a_loo = np.broadcast_to(anchor_pos_m[:, None], (B, N, N, 3))
    r_loo = np.broadcast_to(rho_m[:, None], (B, N, N))
    x0 = np.broadcast_to(x0_m[:, None, :], (B, N, 3))
    enough = (active.sum(-1) >= 5)[:, None] & active
    x0 = np.where(enough[..., None], x0, np.nan)
    x_loo, _ = gauss_newton_fit(a_loo, r_loo, w_loo, x0, n_iter=n_iter)
    xs = np.nan_to_num(x_loo)
    # Jacobian of all links at each leave-one-out estimate -> covariance of p̂_(−n)
    diff = xs[:, :, None, :] - a_loo                                # (B, N, N, 3)
    dist = np.maximum(np.linalg.norm(diff, axis=-1), 1e-9)
    jac = diff / dist[..., None]
    jt = np.swapaxes(jac, -1, -2)                                   # (B, N, 3, N)
    hess = (jt * w_loo[:, :, None, :]) @ jac
    damp = 1e-9 * np.trace(hess, axis1=-2, axis2=-1) + 1e-12
    h_inv = np.linalg.inv(hess + damp[..., None, None] * np.eye(3))
    # sandwich covariance of the weighted fit: H⁻¹ (Jᵀ V Σ V J) H⁻¹ (= H⁻¹ when V = Σ⁻¹)
    meat = (jt * (w_loo ** 2 * sigma_m[:, None, :] ** 2)[:, :, None, :]) @ jac
    cov = h_inv @ meat @ h_inv
    ar = np.arange(N)
    j_self = jac[:, ar, ar]                                         # (B, N, 3)
    # j·cov·j ≥ 0 in exact arithmetic; an ill-conditioned leave-one-out Hessian (a fit that
    # ran off, all lines of sight nearly parallel) can make the rounded quadratic form
    # negative or non-finite, so clamp it and treat such links as not testable.
    quad = np.sum((cov @ j_self[..., None])[..., 0] * j_self, -1)
    var_pred = sigma_m ** 2 + np.maximum(quad, 0.0)
    resid = dist[:, ar, ar] - rho_m
    with np.errstate(invalid="ignore", divide="ignore"):
        e = resid / np.sqrt(var_pred)
    ok = enough & np.all(np.isfinite(x_loo), -1) & np.isfinite(e)
    e = np.where(ok, e, 0.0)
    if kernel == "gaussian":
        doc = np.exp(-0.5 * e * e)
    else:
        from scipy import special  # here: 0.3 s to import

        doc = special.erfc(np.abs(e) / np.sqrt(2.0))
    return np.where(ok, doc, 1.0), e


@plugins.builtin("detector", doc="WDOC (degree of consistency weighting)", paper=True)
@dataclass(frozen=True)
class WDOCDetector(_MemorylessDetector, Config):
    """Weighting by degree of consistency (WDOC; Sec. VII, after Won & Bertino 2019).

    Parameters
    ----------
    kernel : {"gaussian", "pvalue"}
        Map from the standardised leave-one-out residual ``e`` to DOC (module docstring).
    doc_threshold : float
        Links with DOC below it are flagged (WDOC keeps them with their small weight).
        0.05 corresponds to ``|e| > 2.45`` (gaussian) or ``|e| > 1.96`` (pvalue).
    n_passes : int
        DOC passes (1: plain leave-one-out; more: DOC-weighted re-passes, see the module).
    n_iter : int
        Gauss-Newton iterations of the all-links fit and of each leave-one-out fit.
    sigma_floor_m : float
        Floor on σ^f (m).
    """

    kernel: str = param("gaussian", choices=("gaussian", "pvalue"),
                        doc="map from the standardised leave-one-out residual to DOC")
    doc_threshold: float = param(0.05, ge=0.0, lt=1.0, doc="links with DOC below it are flagged")
    n_passes: int = param(3, ge=1, doc="DOC passes (more: DOC-weighted re-passes)")
    n_iter: int = param(4, ge=1, doc="Gauss-Newton iterations of each fit")
    sigma_floor_m: float = sigma_floor_param()

    name: ClassVar[str] = "wdoc"
    flag_z: ClassVar[float] = 3.0

    def doc(self, links: Links, ctx: DetectionContext, active=None):
        """DOC of every link, shape (B, N) (1 in empty slots)."""
        a, rho, sig, mask = prepare_links(links, ctx, f"{type(self).__name__}.weights",
                                          self.sigma_floor_m)
        act = mask if active is None else (mask & active)
        w = np.where(act, 1.0 / sig ** 2, 0.0)
        x = gauss_newton_fit(a, rho, w, _initial_position(a, rho, w, ctx),
                             n_iter=self.n_iter)[0]
        doc = np.ones(mask.shape)
        for k in range(self.n_passes):
            if k:
                x = gauss_newton_fit(a, rho, w * doc, x, n_iter=self.n_iter)[0]
            doc, _ = degree_of_consistency(a, rho, sig, act, x, kernel=self.kernel,
                                           n_iter=self.n_iter, prior=doc)
        return doc

    def weights(self, state: dict, links: Links, ctx: DetectionContext):
        doc = self.doc(links, ctx)
        new = dict(state)
        new["flags"] = links.mask & (doc < self.doc_threshold)
        return np.where(links.mask, doc, 0.0), new


@plugins.builtin("detector", doc="TWDOC (thresholded WDOC)", paper=True)
@dataclass(frozen=True)
class TWDOCDetector(WDOCDetector):
    """Thresholded WDOC (TWDOC): exclude links with DOC below a threshold, weight the rest.

    Parameters
    ----------
    exclusion : {"worst", "all"}
        Per round, exclude only the least consistent link when its DOC is below the
        threshold and recompute the DOC without it (``"worst"``: the iterative exclusion of
        Won & Bertino), or exclude every link below the threshold at once (``"all"``).
    max_rounds : int or None
        Exclusion rounds (None: until every remaining DOC passes or only 5 links remain).
    kernel, doc_threshold, n_iter, sigma_floor_m
        As :class:`WDOCDetector`.
    """

    exclusion: str = param("worst", choices=("worst", "all"),
                           doc="per round exclude the least consistent link, or all below")
    max_rounds: int | None = param(None, ge=1, doc="exclusion rounds (none: until all pass)")

    name: ClassVar[str] = "twdoc"

    def weights(self, state: dict, links: Links, ctx: DetectionContext):
        a, rho, sig, mask = prepare_links(links, ctx, "TWDOCDetector.weights",
                                          self.sigma_floor_m)
        active = mask.copy()
        w = np.where(active, 1.0 / sig ** 2, 0.0)
        x = gauss_newton_fit(a, rho, w, _initial_position(a, rho, w, ctx),
                             n_iter=self.n_iter)[0]
        doc = np.ones(mask.shape)
        rows = np.arange(mask.shape[0])
        n_rounds = mask.shape[1] if self.max_rounds is None else self.max_rounds
        for _ in range(n_rounds):
            if rows.size == 0:
                break
            d, _ = degree_of_consistency(a[rows], rho[rows], sig[rows], active[rows], x[rows],
                                         kernel=self.kernel, n_iter=self.n_iter)
            doc[rows] = d
            bad = active[rows] & (d < self.doc_threshold) & \
                (active[rows].sum(-1) > 5)[:, None]
            if self.exclusion == "worst":
                worst = np.argmin(np.where(bad, d, np.inf), axis=-1)
                sel = np.zeros_like(bad)
                sel[np.arange(rows.size), worst] = True
                bad &= sel
            go = bad.any(-1)
            rows, bad = rows[go], bad[go]
            if rows.size == 0:
                break
            act = active[rows] & ~bad
            active[rows] = act
            wr = np.where(act, 1.0 / sig[rows] ** 2, 0.0)
            x[rows], _ = gauss_newton_fit(a[rows], rho[rows], wr, x[rows], n_iter=self.n_iter)
        # exclusion stops when a round finds nothing below the threshold (or 5 links remain);
        # the final DOC of the kept links is the one of the last round that saw them
        new = dict(state)
        new["flags"] = mask & ~active
        return np.where(active, doc, 0.0), new
