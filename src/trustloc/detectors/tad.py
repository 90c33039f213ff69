"""TAD: time-based anomaly detection with reputation (``alg:TDAD``, Sec. VI-B).

Per time step and link, with p̂_t the estimate of this step and (μ^f_n, σ^f_n) the link's
fitted error mean and spread from the error-model table::

    d̂_n  = ‖p̂_t − p°_n‖
    Ê_n  = |d̂_n − d°_n + μ^f_n|                (distance error; the bias μ^f removed once)
    σ^f_n ← max(σ^f_n, σ_p,min)                (defeats manipulation's tiny claimed σ)
    ξ_n  = CDF of Ê_n under N(0, σ^f_n²)       (``cdf_reading``, below)
    r̂_n  = λ_p if ξ_n > ε^t else λ_r          (penalty for an improbable error)
    r_t  = clip(γ (r_{t−1} − 1) + 1 + r̂_n, 0, 1)

Readings of the printed algorithm (``alg:TDAD``; evidence in docs/repro/security.md):

* ``update_reading="forget_to_trust"`` (default): r_t = γ(r_{t−1} − 1) + 1 + r̂, forgetting
  pulls towards full trust. With ``tab:setup2`` (λ_r, λ_p, γ) = (0.2, −0.8, 0.5) the sequence
  reward, reward, penalty, penalty, reward, reward gives 1, 1, 0.2, 0, 0.7, 1 — it "recovers
  when attacks become less frequent". ``"printed"``: r_t = γ(r_{t−1} + 1) − 1 + r̂ as printed,
  which takes an always-rewarded anchor 1 → 0.2 → 0.
* ``branch_reading="penalise_large"`` (default): the penalty goes with ξ > ε^t, the only
  reading under which "a lower ε^t is more sensitive, with more false alarms".
  ``"printed"``: the reward goes with ξ > ε^t as printed.
* ``cdf_reading="two_sided"`` (default): ξ = 2Φ(Ê/σ^f) − 1 = P(|X| ≤ Ê), the CDF of the
  folded normal — the distribution of Ê itself, which ``alg:TDAD`` defines as an absolute
  value and whose CDF it evaluates (ξ_n ← P_Ê[Ê_n | μ^f_n, (σ^f_n)²]); an honest anchor
  whose residual is N(0, σ^f²) is penalised with probability 1 − ε^t (5 % at ε^t = 0.95).
  ``"one_sided"``: ξ = Φ(Ê/σ^f), the normal CDF evaluated at the absolute error,
  penalising 2(1 − ε^t) (10 %). The two are the same detector on different threshold
  scales (ε₁ = (1 + ε₂)/2). The text decides: under the package's current defaults the
  threshold sweep of ``fig:ERRinopt_ep`` is flat within about 0.1 m above ε^t = 0.9 and
  separates the readings only weakly (both optima at 0.96–0.99 in the readings study,
  docs/repro/readings.md).

Order within a step (the algorithm's "get current position estimate", ``order``): by default
(``order="before"``) TAD runs when the step's messages arrive, with the estimate the target
holds then (p̂_{t−1}, its prediction for a slowly moving target), and the reputation it
produces weights MAGD at this very step; the first step (no estimate yet) is not evaluated.
``order="after"`` detects with the estimate of step t (already moved by the falsified data)
and the updated reputation weights step t+1. Anchors not in range keep their reputation (no
evidence either way).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import plugins
from ..config import Config, param
from ..errors import InputError
from ..types import Links
from .base import DetectionContext, Detector

CDF_READINGS = ("two_sided", "one_sided")
UPDATE_READINGS = ("forget_to_trust", "printed")
BRANCH_READINGS = ("penalise_large", "printed")
ORDERS = ("after", "before")

#: σ_p,min of ``tab:setup2`` under the variance reading σ²_p ~ U(0.1, 3.0): √0.1 m.
SIGMA_P_MIN_M = math.sqrt(0.1)


@dataclass(frozen=True)
class TADParams(Config):
    """TAD parameters (``tab:setup2``)."""

    reward: float = param(0.2, ge=-1.0, le=1.0, doc="reward λ_r (tab:setup2)")
    penalty: float = param(-0.8, ge=-1.0, le=1.0, doc="penalty λ_p (tab:setup2)")
    forget: float = param(0.5, ge=0.0, le=1.0, doc="forget factor γ (tab:setup2)")
    threshold: float = param(0.95, ge=0.0, le=1.0, doc="confidence threshold ε^t (tab:setup2)")
    sigma_floor_m: float = param(SIGMA_P_MIN_M, ge=0.0, unit="m",
                                 doc="floor σ_p,min on σ^f; the default √0.1 is the variance "
                                     "reading of σ²_p ~ U(0.1, 3)")
    cdf_reading: str = param("two_sided", choices=CDF_READINGS, reading=True,
                             doc="ξ from the one- or two-sided CDF of Ê/σ^f (alg:TDAD)")
    update_reading: str = param("forget_to_trust", choices=UPDATE_READINGS, reading=True,
                                doc="reputation update: forget towards trust, or as printed")
    branch_reading: str = param("penalise_large", choices=BRANCH_READINGS, reading=True,
                                doc="penalise ξ > ε^t, or the printed branch (reward)")
    initial_reputation: float = param(1.0, ge=0.0, le=1.0, doc="reputation r at t = 1 (alg:TDAD)")
    order: str = param(
        "before", choices=ORDERS, reading=True,
        doc="which estimate is alg:TDAD's \"current position estimate\": 'before' p̂_{t−1}, "
            "not yet moved by this step's (possibly falsified) data, and the new reputation "
            "weights this very step; 'after' this step's, weighting the next step (evidence: "
            "docs/repro/security.md)")
    exclude_flagged: bool = param(
        False, reading=True,
        doc="a link flagged at its latest evaluation gets weight 0 at the step it weights "
            "(detection as exclusion, the model of eq:atkeffectivesness2) with the reputation "
            "update unchanged; false: alg:TDAD as printed, a first penalty leaves r = 0.2, "
            "still used by MAGD")


def residual_cdf(position_m, links: Links, mu_f_m, sigma_f_m, params: TADParams) -> np.ndarray:
    """ξ_n of ``alg:TDAD`` for every link, shape (B, N) (NaN on empty slots).

    Parameters
    ----------
    position_m : (B, 3) current estimate p̂_t (m)
    links : Links (B, N)
    mu_f_m, sigma_f_m : (B, N) fitted error mean and spread (m)
    params : TADParams
    """
    p = np.asarray(position_m, dtype=float)
    d_hat = np.linalg.norm(p[:, None, :] - links.anchor_pos_m, axis=-1)
    # alg:TDAD lines 9-10: distance error with the bias removed once
    err = np.abs(d_hat - links.range_m + np.asarray(mu_f_m, dtype=float))
    # alg:TDAD line 12: floor the spread at the minimum position error
    sig = np.maximum(np.asarray(sigma_f_m, dtype=float), params.sigma_floor_m)
    # a zero spread (sigma_floor_m = 0): any nonzero error is infinitely improbable (ξ = 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(sig > 0, err / np.where(sig > 0, sig, 1.0),
                     np.where(err > 0, np.inf, err * 0.0))     # NaN stays NaN
    from scipy.special import ndtr  # here: scipy.special costs 0.3 s to import

    xi = 2.0 * ndtr(z) - 1.0 if params.cdf_reading == "two_sided" else ndtr(z)
    return np.where(links.mask, xi, np.nan)


def reputation_step(rep_prev, penalised, params: TADParams) -> np.ndarray:
    """One reputation update r_{t−1} → r_t (``alg:TDAD`` lines 16-19), elementwise."""
    r_hat = np.where(penalised, params.penalty, params.reward)
    if params.update_reading == "forget_to_trust":
        r = params.forget * (rep_prev - 1.0) + 1.0 + r_hat
    else:
        r = params.forget * (rep_prev + 1.0) - 1.0 + r_hat
    return np.clip(r, 0.0, 1.0)


def gather(table, anchor_id, mask, fill: float = 0.0) -> np.ndarray:
    """``table[b, anchor_id[b, n]]`` where ``mask``, else ``fill``; shape (B, N)."""
    ids = np.where(mask, anchor_id, 0)
    out = np.take_along_axis(table, ids, axis=1)
    return np.where(mask, out, fill)


def _check_ids(links: Links, n_ids: int, func: str) -> None:
    ids = links.anchor_id[links.mask]
    if ids.size and (ids.min() < 0 or ids.max() >= n_ids):
        raise InputError(f"The 'links.anchor_id' parameter of {func} must be in "
                         f"[0, {n_ids}) on used slots. Got range [{ids.min()}, {ids.max()}] "
                         f"instead.")


@plugins.builtin("detector", doc="TAD (alg:TDAD, tab:setup2)", paper=True)
class TADDetector(Detector):
    """Time-based anomaly detection with per-(target, anchor) reputation (``alg:TDAD``).

    State: ``{"reputation": (B, n_ids) float in [0, 1], "seen": (B, n_ids) int}`` (``seen``
    counts the steps each anchor was evaluated; reputation propagation uploads only those).
    """

    name = "tad"
    params_class = TADParams

    def __init__(self, params: TADParams | None = None):
        self.params = params if params is not None else TADParams()

    @classmethod
    def from_params(cls, params: TADParams | None = None):
        return cls(params)

    def init_state(self, batch: int, n_ids: int) -> dict:
        return {"reputation": np.full((batch, n_ids), self.params.initial_reputation),
                "seen": np.zeros((batch, n_ids), dtype=np.int64),
                "flagged": np.zeros((batch, n_ids), dtype=bool)}

    def weights(self, state: dict, links: Links, ctx: DetectionContext):
        _check_ids(links, state["reputation"].shape[1], f"{type(self).__name__}.weights")
        if self.params.order == "before":
            prev = ctx.prev_position_m
            if prev is None:
                prev = np.full((links.batch_size, 3), np.nan)
            flags, state = self._evaluate(state, links, prev, ctx)
            state["pending_flags"] = flags
        return self._exclude(state, links,
                             gather(state["reputation"], links.anchor_id, links.mask)), state

    def _exclude(self, state: dict, links: Links, w: np.ndarray) -> np.ndarray:
        """Weight 0 for links flagged at their latest evaluation (``exclude_flagged``)."""
        if not self.params.exclude_flagged or "flagged" not in state:
            return w
        return np.where(gather(state["flagged"], links.anchor_id, links.mask, fill=0) > 0,
                        0.0, w)

    def flags(self, links: Links, position_m, ctx: DetectionContext) -> np.ndarray:
        """Links judged anomalous at this step (ξ_n > ε^t under ``penalise_large``)."""
        xi = residual_cdf(position_m, links, ctx.mu_f_m, ctx.sigma_f_m, self.params)
        ok = links.mask & np.all(np.isfinite(np.asarray(position_m)), axis=-1)[:, None]
        return ok & (xi > self.params.threshold)

    def update(self, state: dict, links: Links, position_m, ctx: DetectionContext):
        _check_ids(links, state["reputation"].shape[1], f"{type(self).__name__}.update")
        if self.params.order == "before":
            new = dict(state)
            flags = new.pop("pending_flags", None)
            if flags is None or flags.shape != links.mask.shape:
                flags = np.zeros(links.mask.shape, dtype=bool)
            return flags, new
        return self._evaluate(state, links, position_m, ctx)

    def _evaluate(self, state: dict, links: Links, position_m, ctx: DetectionContext):
        """Detect with ``position_m`` and update the reputation (``alg:TDAD``)."""
        p = np.asarray(position_m, dtype=float)
        evaluated = links.mask & np.all(np.isfinite(p), axis=-1)[:, None]
        flags = self.flags(links, p, ctx)
        penalised = flags if self.params.branch_reading == "penalise_large" \
            else (evaluated & ~flags)
        rep = state["reputation"].copy()
        seen = state["seen"].copy()
        b_idx, n_idx = np.nonzero(evaluated)
        ids = links.anchor_id[b_idx, n_idx]
        rep[b_idx, ids] = reputation_step(rep[b_idx, ids], penalised[b_idx, n_idx],
                                          self.params)
        seen[b_idx, ids] += 1
        new = dict(state)
        new["reputation"] = rep
        new["seen"] = seen
        if "flagged" in state:
            flagged = state["flagged"].copy()
            flagged[b_idx, ids] = penalised[b_idx, n_idx]
            new["flagged"] = flagged
        # the flags are the penalised links (under the printed branch, the "normal" ones)
        return penalised, new
