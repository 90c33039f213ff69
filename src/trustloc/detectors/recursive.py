"""The recursive baseline (Sec. VII, after Han & Schotten, WCNC 2024).

The paper describes it in one sentence (L832): "The recursive approach relies on the first
localization for anomaly detection … it requires running the localization algorithm twice".
The reading implemented here:

1. *First localization*: run the tracker's own step with all links at full weight, from the
   current tracker state, without committing it (``ctx.estimate_with(mask)``). Where the
   context has no ``estimate_with`` (a static batch), an internal weighted Gauss-Newton fit
   from the previous estimate / lifted LS solution stands in.
2. *Detection with that estimate*: the normalised residual ``z_n = (‖p̂₁ − p°_n‖ − d°_n +
   μ^f_n)/σ^f_n`` of every link is tested two-sided at ``confidence`` (0.95 — the paper's
   ε^t — gives ``|z| > 1.96``); failing links are flagged.
3. *Second localization*: the weights returned to the tracker are ``flagged_weight``
   (0: localize *without* them; in (0, 1): down-weighted) for flagged links and 1 otherwise,
   so the tracker's committed step is the second localization. ``n_rounds > 1`` repeats
   steps 1–2 with the current weights before the final localization.

As the paper notes, the first estimate is itself pulled by the attackers, so a strong,
persistent attack can "penetrate step by step": once the tracker has drifted, honest links
look inconsistent and liars consistent.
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
    _two_sided_z,
    normalised_residuals,
    prepare_links,
    sigma_floor_param,
)

__all__ = ["RecursiveDetector"]


@plugins.builtin("detector", doc="the recursive approach (Han & Schotten)", paper=True)
@dataclass(frozen=True)
class RecursiveDetector(_MemorylessDetector, Config):
    """Localize, detect anomalies with the first estimate, localize again (Han & Schotten).

    Parameters
    ----------
    confidence : float
        Two-sided confidence of the residual test, in (0, 1): a link is flagged when
        ``P(|Z| ≤ |z_n|) > confidence`` (0.95: ``|z| > 1.96``, 5 % of honest Gaussian links).
    flagged_weight : float
        Weight of flagged links in the second localization, in [0, 1) (0 excludes them).
    n_rounds : int
        Detection rounds before the final localization.
    n_iter : int
        Gauss-Newton iterations of the internal stand-in fit (no ``ctx.estimate_with``).
    sigma_floor_m : float
        Floor on σ^f (m) in the test.
    """

    confidence: float = param(0.95, gt=0.0, lt=1.0,
                              doc="two-sided confidence of the residual test")
    flagged_weight: float = param(0.0, ge=0.0, lt=1.0,
                                  doc="weight of flagged links in the second localization")
    n_rounds: int = param(1, ge=1, doc="detection rounds before the final localization")
    n_iter: int = param(10, ge=1, doc="Gauss-Newton iterations of the internal fit")
    sigma_floor_m: float = sigma_floor_param()

    name: ClassVar[str] = "recursive"

    @property
    def flag_z(self) -> float:  # type: ignore[override]
        """Threshold on ``|z|`` equivalent to ``confidence``."""
        return _two_sided_z(self.confidence)

    def _first_estimate(self, w, links, ctx, a, rho, sig):
        if ctx is not None and getattr(ctx, "estimate_with", None) is not None:
            est = ctx.estimate_with(w)
            pos = np.asarray(getattr(est, "position_m", est), dtype=np.float64)
            return pos.reshape(links.mask.shape[0], 3)
        ww = w / sig ** 2
        x0 = _initial_position(a, rho, ww, ctx)
        pos, _ = gauss_newton_fit(a, rho, ww, x0, n_iter=self.n_iter)
        return pos

    def weights(self, state: dict, links: Links, ctx: DetectionContext):
        a, rho, sig, mask = prepare_links(links, ctx, "RecursiveDetector.weights",
                                          self.sigma_floor_m)
        w = np.where(mask, 1.0, 0.0)
        flags = np.zeros(mask.shape, dtype=bool)
        thr = self.flag_z
        for _ in range(self.n_rounds):
            p1 = self._first_estimate(w, links, ctx, a, rho, sig)
            z = normalised_residuals(p1, a, rho, sig, mask)
            flags = mask & (np.abs(z) > thr)
            # keep at least 4 links at full weight where the test would leave fewer
            keep = (mask & ~flags).sum(-1) >= 4
            flags &= keep[:, None]
            w = np.where(mask, np.where(flags, self.flagged_weight, 1.0), 0.0)
        new = dict(state)
        new["flags"] = flags
        return w, new
