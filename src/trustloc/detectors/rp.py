"""Reputation propagation (RP, Sec. VI-B): merge local TAD reputations with uploaded ones.

Target u_k holds local reputations r_kn (its own TAD). Uploaders u_m publish their local
reputations r_mn to a cloud. The propagated reputation is the uploads averaged with u_k's
trust in each uploader as the weight, then merged with the local one::

    r̃_kn = Σ_{m∉{k,n}} r_km r_mn / Σ_{m∉{k,n}} r_km          (over uploaders that rated n)
    r_kn ← (F_p(r̃_kn) + r_kn) / 2                             (F_p convex)

A malicious uploader that also attacks u_k has a low r_km, so its falsified uploads carry
little weight: that is where RP's resistance to falsified reputations comes from.

``F_p`` is not given in the paper beyond "a convex function designed to discriminate against
already notorious u_n". We use the power family F_p(r) = r^κ, κ = 2 by default (convex,
F_p(0) = 0, F_p(1) = 1: an anchor every uploader trusts keeps full weight, a half-trusted one
is pushed down to 1/4); ``"exp"`` (e^{κr} − 1)/(e^κ − 1) is a named alternative.

The detector protocol (:mod:`trustloc.detectors.base`) has no channel for information from
outside the target (the cloud's uploads). :class:`TADRPDetector` therefore reads a
:class:`ReputationCloud` given at construction; the simulation publishes the uploaders'
reputations into it. The detector's own state stays a plain dict.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from .. import plugins
from .._validate import as_float_array
from ..config import Config, param
from ..errors import InputError
from ..types import Links
from .base import DetectionContext, build_params
from .tad import TADDetector, TADParams, gather

PROPAGATIONS = ("power", "exp", "identity")
#: what r_km is for an uploader u_m the target has never evaluated itself
UNMET_UPLOADER_READINGS = ("initial", "exclude")
#: how F_p(r̃) and r are combined; only "mean" is the paper's rule, the others are ablations
COMBINE_RULES = ("mean", "min", "product")


@dataclass(frozen=True)
class RPParams(Config):
    """Reputation-propagation parameters (Sec. VI-B; F_p is our choice, see module doc).

    Attributes
    ----------
    propagation : {"power", "exp", "identity"}
        Family of the convex propagation function F_p.
    exponent : float
        κ of the family (power: r^κ; exp: (e^{κr} − 1)/(e^κ − 1)). Default 2.
    min_seen : int
        An uploader's rating of anchor n counts only if it evaluated n at least this often.
    unmet_uploader : {"initial", "exclude"}
        r_km for an uploader u_m that the target has never evaluated (never in range). The
        paper only says the uploads are "evaluated based on the local reputation r_km".
        ``"initial"`` (default): the local reputation as TAD keeps it, i.e. TAD's initial
        reputation 1 for an unmet UAV — the same trust TAD gives any anchor it meets for
        the first time; ``"exclude"``: weight 0 until the target has evaluated u_m at
        least once (only uploaders the target could check count). With uploaders flying
        in the victim's formation (the default stalking scenario) every uploader is met
        and the two coincide; with distant honest uploaders "exclude" leaves only the
        (met) malicious uploaders, see docs/repro/security.md.
    combine : {"mean", "min", "product"}
        How the propagated and the local reputation are merged. ``"mean"`` (default) is the
        paper's printed rule (F_p(r̃) + r)/2. ``"min"`` (min(F_p(r̃), r)) and ``"product"``
        (F_p(r̃) · r) are **ablations, not the paper's rule**: they let neither source
        re-admit a link the other has zeroed (docs/repro/security.md, sensitivity study).
    tad : TADParams
        Parameters of the local TAD.
    """

    propagation: str = param("power", choices=PROPAGATIONS, reading=True,
                             doc="family of the convex propagation function F_p (not given)")
    exponent: float = param(2.0, gt=0.0, doc="κ of the F_p family (power: r^κ)")
    min_seen: int = param(1, gt=0, doc="evaluations of an anchor before an uploader's rating "
                          "of it counts")
    unmet_uploader: str = param("initial", choices=UNMET_UPLOADER_READINGS, reading=True,
                                doc="r_km of an uploader the target never evaluated")
    combine: str = param("mean", choices=COMBINE_RULES,
                         doc="merge of propagated and local reputation (mean: the paper's)")
    tad: TADParams = param(default_factory=TADParams, doc="parameters of the local TAD")


def propagation_function(r, params: RPParams) -> np.ndarray:
    """F_p(r), elementwise, r in [0, 1] -> [0, 1], convex."""
    r = np.asarray(r, dtype=float)
    if params.propagation == "power":
        return r ** params.exponent
    if params.propagation == "exp":
        k = params.exponent
        return np.expm1(k * r) / math.expm1(k)
    return r


def propagate(local_rep, uploads, uploader_id, valid, params: RPParams | None = None,
              target_id=None, met=None):
    """Merged reputation of every anchor id (the RP equation of Sec. VI-B).

    Parameters
    ----------
    local_rep : (B, n_ids) local reputations r_kn of the targets
    uploads : (B, M, n_ids) uploaded reputations r_mn
    uploader_id : (B, M) int, the anchor id of each uploader (its r_km is
        ``local_rep[b, uploader_id]``); −1 marks an unused uploader slot
    valid : (B, M, n_ids) bool, True where uploader m rated anchor n
    params : RPParams
    target_id : (B,) int, optional, the target's own id (excluded as m and as n)
    met : (B, n_ids) bool, optional
        Anchors the target has evaluated itself (TAD's ``seen > 0``); with
        ``params.unmet_uploader == "exclude"`` an uploader not in it gets r_km = 0. None:
        every uploader counts as met.

    Returns
    -------
    merged : (B, n_ids) (F_p(r̃) + r)/2 (``params.combine``) where some trusted uploader
        rated n, else r
    propagated : (B, n_ids) r̃ (NaN where no uploader rated n)
    """
    f = "propagate"
    params = params if params is not None else RPParams()
    r = as_float_array(local_rep, f, "local_rep", ndim_min=2)
    up = as_float_array(uploads, f, "uploads", ndim_min=3)
    uid = np.asarray(uploader_id, dtype=np.int64)
    v = np.asarray(valid, dtype=bool)
    B, n_ids = r.shape
    M = up.shape[1]
    if up.shape != (B, M, n_ids) or uid.shape != (B, M) or v.shape != up.shape:
        raise InputError(f"The 'uploads', 'uploader_id' and 'valid' parameters of {f} must "
                         f"have shapes {(B, M, n_ids)}, {(B, M)}, {(B, M, n_ids)}. Got "
                         f"{up.shape}, {uid.shape}, {v.shape} instead.")
    if uid.size and uid.max() >= n_ids:
        raise InputError(f"The 'uploader_id' parameter of {f} must be < {n_ids}. "
                         f"Got {uid.max()} instead.")
    used = uid >= 0
    if target_id is not None:
        tid = np.asarray(target_id)
        if tid.shape not in ((), (B,)) or not np.issubdtype(tid.dtype, np.integer):
            raise InputError(f"The 'target_id' parameter of {f} must be an integer or an "
                             f"integer array of shape {(B,)}. Got an array of shape "
                             f"{tid.shape} and dtype {tid.dtype} instead.")
        target_id = np.broadcast_to(tid.astype(np.int64), (B,))
        used &= uid != target_id.reshape(B, 1)
    r_km = np.where(used, np.take_along_axis(r, np.where(used, uid, 0), axis=1), 0.0)
    if met is not None and params.unmet_uploader == "exclude":
        mt = np.asarray(met, dtype=bool)
        if mt.shape != (B, n_ids):
            raise InputError(f"The 'met' parameter of {f} must have shape {(B, n_ids)}. "
                             f"Got {mt.shape} instead.")
        r_km = np.where(np.take_along_axis(mt, np.where(used, uid, 0), axis=1), r_km, 0.0)
    ids = np.arange(n_ids)
    v = v & used[:, :, None] & (uid[:, :, None] != ids)          # m ∉ {k, n}
    if target_id is not None:
        v &= (np.asarray(target_id).reshape(B, 1, 1) != ids)
    w = r_km[:, :, None] * v                                      # (B, M, n_ids)
    den = w.sum(axis=1)
    num = (w * up).sum(axis=1)
    has = den > 0
    r_tilde = np.where(has, num / np.where(has, den, 1.0), np.nan)
    fp = propagation_function(np.nan_to_num(r_tilde), params)
    if params.combine == "mean":            # the paper's rule
        comb = 0.5 * (fp + r)
    elif params.combine == "min":           # ablation, not the paper's rule
        comb = np.minimum(fp, r)
    else:                                   # "product": ablation, not the paper's rule
        comb = fp * r
    merged = np.where(has, comb, r)
    return merged, r_tilde


class ReputationCloud:
    """The cloud store of uploaded reputations (one entry per target run).

    The simulation calls :meth:`publish` with the uploaders' TAD state; a
    :class:`TADRPDetector` reads :meth:`snapshot`. An empty cloud makes TAD+RP act as TAD.
    """

    def __init__(self):
        self.uploads = None
        self.uploader_id = None
        self.valid = None
        self.target_id = None

    def publish(self, uploads, uploader_id, valid, target_id=None) -> None:
        """Store uploads (B, M, n_ids), uploader ids (B, M), validity (B, M, n_ids)."""
        self.uploads = np.array(uploads, dtype=float)
        self.uploader_id = np.array(uploader_id, dtype=np.int64)
        self.valid = np.array(valid, dtype=bool)
        self.target_id = None if target_id is None else np.array(target_id, dtype=np.int64)

    def clear(self) -> None:
        self.__init__()

    @property
    def empty(self) -> bool:
        return self.uploads is None


@plugins.builtin("detector", doc="TAD + reputation propagation", paper=True)
class TADRPDetector(TADDetector):
    """TAD whose weights are merged with the cloud's uploads by :func:`propagate`.

    Detection and the local reputation update are TAD's; only the weights used by the
    estimator change. The state is TAD's.
    """

    name = "tad_rp"
    params_class = RPParams

    def __init__(self, params: RPParams | None = None, cloud: ReputationCloud | None = None):
        self.rp_params = params if params is not None else RPParams()
        super().__init__(self.rp_params.tad)
        self.cloud = cloud if cloud is not None else ReputationCloud()

    @classmethod
    def from_params(cls, params: RPParams | None = None, cloud: ReputationCloud | None = None):
        return cls(params, cloud=cloud)

    @classmethod
    def from_kwargs(cls, *, cloud: ReputationCloud | None = None, **params):
        """RPParams fields, TADParams fields (applied to its ``tad``) and ``cloud``."""
        tad_fields = {f.name for f in dataclasses.fields(TADParams)}
        tad_kw = {k: params.pop(k) for k in list(params) if k in tad_fields}
        rp = build_params(RPParams, dict(params, tad=build_params(TADParams, tad_kw,
                                                                  cls.name)), cls.name)
        return cls(rp, cloud=cloud)



    def merged_reputation(self, state: dict) -> np.ndarray:
        """(B, n_ids) reputation after propagation (the local one if the cloud is empty)."""
        local = state["reputation"]
        c = self.cloud
        if c.empty:
            return local
        if c.uploads.shape[0] != local.shape[0]:
            raise InputError(f"The cloud of TADRPDetector holds uploads for "
                             f"{c.uploads.shape[0]} targets. Got a state for "
                             f"{local.shape[0]} targets instead.")
        merged, _ = propagate(local, c.uploads, c.uploader_id, c.valid, self.rp_params,
                              c.target_id, met=state["seen"] > 0)
        return merged

    def weights(self, state: dict, links: Links, ctx: DetectionContext):
        _, state = super().weights(state, links, ctx)   # id checks
        w = gather(self.merged_reputation(state), links.anchor_id, links.mask)
        return self._exclude(state, links, w), state


def uploads_from_states(reputation, seen, min_seen: int = 1):
    """Turn uploaders' TAD state arrays (..., n_ids) into (uploads, valid)."""
    rep = np.asarray(reputation, dtype=float)
    return rep, np.asarray(seen) >= min_seen


def __getattr__(name):
    if name == "TadRpDetector":   # the name before 0.3 (acronyms in capitals: TADDetector)
        import warnings

        warnings.warn("TadRpDetector is renamed TADRPDetector", DeprecationWarning,
                      stacklevel=2)
        return TADRPDetector
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
