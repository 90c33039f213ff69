"""Localize a target from a real measurement log: association, solvers, detectors.

Real radios deliver one range at a time, a few per second per anchor, while the target
moves. Two ways to use them (``LocalizeConfig``):

* **epochs** (static solvers and MAGD): the ranges are associated into epochs, then each
  epoch is solved. ``association="latest"`` (default): an epoch every ``epoch_s`` seconds of
  the log's clock (from its first message), holding each anchor's latest range if it is at
  most ``max_age_s`` old — a real-time receiver's policy (the dataset authors' LS node does
  the same at 10 Hz with 0.3 s). ``association="sweep"``: an epoch closes just before an
  anchor already in it reports again (each anchor at most once per epoch), at the time of
  its last message.
* **per range** (``method="ekf"``/``"ekf-h"``): every range updates a constant-velocity EKF
  at its own time stamp; the track is reported on the same ``epoch_s`` grid.

A range that jumps by more than ``jump_gate_m`` from its anchor's previous accepted range
is dropped, unless ``jump_gate_max`` of them came in a row (then accepted): the authors'
outlier rule; every drop is counted. Methods with the suffix ``-h`` use the known height
``height_m`` as a prior (:mod:`trustloc.real.solvers`); the others are the package's 3-D
estimators run through :class:`trustloc.Localizer` (four anchors needed per epoch).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..config import Config, param
from ..errors import ConfigError, InputError, bad_param
from ..types import Status
from .solvers import ConstantErrorTable, gn_height, ls_height

__all__ = ["LocalizeConfig", "LocalizeResult", "METHODS", "HEIGHT_METHODS", "localize_log",
           "ranges_of"]

LOCALIZER_METHODS = ("ls", "wls", "gn", "gd", "l1", "magd", "gd_fixed")
HEIGHT_METHODS = ("ls-h", "gn-h", "ekf-h")
METHODS = LOCALIZER_METHODS + HEIGHT_METHODS + ("ekf",)
ASSOCIATIONS = ("latest", "sweep")
RANGE_SOURCES = ("range", "rssi")
DETECTOR_POLICIES = ("reputation", "exclude")
#: what ``localize --format hanyang-uwb`` runs without options: the tag rides 1 m above the
#: truth frame's ground (dataset README), so its height is a known prior
HANYANG_DEFAULTS = {"method": "ekf-h", "height_m": 1.0}


@dataclass(frozen=True)
class LocalizeConfig(Config):
    """How :func:`localize_log` turns a log into a track (all times on the log's clock).

    ``method="ekf"`` (default): the per-range EKF, the best 3-D method measured on the
    Hanyang cases; with a known height, ``"ekf-h"`` is better still and is what
    ``localize --format hanyang-uwb`` runs (:data:`HANYANG_DEFAULTS`, docs/real-data.md).
    The ``-h`` methods need ``height_m``. Every field is documented by its ``param`` declaration
    (``trustloc.config``).
    """

    method: str = param("ekf", choices=METHODS, doc="solver (see trustloc.real.pipeline)")
    association: str = param("latest", choices=ASSOCIATIONS,
                             doc="epoch policy of the epoch methods")
    epoch_s: float = param(0.1, gt=0.0, unit="s", doc="epoch / output period")
    max_age_s: float = param(0.3, gt=0.0, unit="s",
                             doc="oldest range an epoch may hold (association 'latest')")
    jump_gate_m: float | None = param(0.5, gt=0.0, unit="m",
                                      doc="range-jump outlier gate (None: off)")
    jump_gate_max: int = param(5, ge=0, integer=True,
                               doc="consecutive jumps after which a range is accepted")
    jump_speed_mps: float = param(5.0, gt=0.0, unit="m/s",
                                  doc="per-range tracker: the jump gate is at least this "
                                      "speed times the time since the anchor's previous "
                                      "accepted range")
    height_m: float | None = param(None, unit="m",
                                   doc="known target height in the anchors' frame (prior)")
    height_sigma_m: float = param(0.05, gt=0.0, unit="m", doc="std of the height prior")
    range_sigma_m: float = param(0.1, gt=0.0, unit="m",
                                 doc="range-error std σ (WLS/GN weights, EKF noise, TAD σ^f)")
    range_bias_m: float = param(0.0, unit="m", doc="mean range error μ removed by the solvers")
    accel_sigma: float = param(1.0, gt=0.0, unit="m/s^2",
                               doc="EKF white-noise acceleration std")
    gate_chi2: float = param(16.0, gt=0.0, doc="EKF innovation gate (NIS)")
    gate_max_reject: int = param(5, ge=0, integer=True,
                                 doc="EKF: consecutive gated ranges of an anchor, then taken")
    init_window_s: float | None = param(
        None, gt=0.0, unit="s",
        doc="EKF start window (None: twice the log's median per-anchor interval, at least "
            "max_age_s)")
    restart_nis: float = param(9.0, gt=0.0,
                               doc="EKF restart: median normalised innovation squared of the "
                                   "last 3 ranges per anchor above which the filter is lost")
    long_gate_chi2: float | None = param(
        2.0, gt=0.0, doc="EKF gate for ranges longer than predicted (NLOS makes ranges "
                          "long, never short; None: gate_chi2)")
    clip_sigma: float | None = param(1.5, gt=0.0,
                                     doc="EKF: innovations clipped at this many std (Huber; "
                                         "None: off)")
    bias: str = param("online", choices=("online", "fixed"),
                      doc="EKF per-anchor range bias: estimated online (prior range_bias_m "
                          "or the calibration) or fixed at the prior")
    bias_sigma_m: float = param(0.3, gt=0.0, unit="m",
                                doc="prior std of each anchor's range bias (bias 'online')")
    lever_arm_m: tuple[float, ...] = param(
        (0.0, 0.0, 0.0), length=3, unit="m",
        doc="the tag's offset from the reported point, in the anchors' frame (the track is "
            "the tag's estimate minus it)")
    anchor_sigma_m: float = param(0.0, ge=0.0, unit="m",
                                  doc="σ_p of anchors when the log has no anchor_sigma_m")
    detector_policy: str = param(
        "reputation", choices=DETECTOR_POLICIES,
        doc="'reputation': links weighted by the detector's reputations (alg:TDAD, "
            "eq:MAGDref); 'exclude': links flagged at this step also get weight 0")
    ranges: str = param("range", choices=RANGE_SOURCES,
                        doc="range_m, or ranges inverted from rssi_dbm with a RangingModel")

    def __post_init__(self):
        super().__post_init__()
        if self.method in HEIGHT_METHODS and self.height_m is None:
            raise bad_param("LocalizeConfig", "height_m",
                            f"a known height (m) for method {self.method!r}", None, ConfigError)

    def replace(self, **kw) -> LocalizeConfig:
        """A copy with some fields changed."""
        return LocalizeConfig(**{**self.__dict__, **kw})


@dataclass
class LocalizeResult:
    """A track and what produced it.

    Attributes
    ----------
    t_s : (E,) epoch times on the log's clock
    position_m : (E, 3) estimates (NaN where ``status`` is not OK/MAX_ITER)
    status : (E,) int8 :class:`~trustloc.types.Status` codes
    anchor_ids : list of str, the anchors (index of the id columns below)
    rep_rows : dict of arrays ``t_s, anchor, reputation, flagged, message`` — one row per
        link a detector evaluated (``message`` the log row the link came from); empty
        without a detector
    report : dict  counts (messages, used, jump-gated, epochs, no-fix epochs, ...) and the
        solve time ``solve_s``
    """

    t_s: np.ndarray
    position_m: np.ndarray
    status: np.ndarray
    anchor_ids: list
    rep_rows: dict = field(default_factory=dict)
    report: dict = field(default_factory=dict)

    @property
    def usable(self) -> np.ndarray:
        return (self.status == Status.OK) | (self.status == Status.MAX_ITER)


class KeepFix:
    """Detector wrapper: never leave fewer than ``need`` links weighted (stated policy).

    A detector that excludes links can starve the solver (four anchors, one excluded: no
    3-D fix). With the "before" order a lost fix then freezes the estimate, every residual
    grows as the target moves and every link is excluded for good. So when the wrapped
    detector's weights leave fewer than ``need`` used links with weight > 0, the ``need``
    links of highest weight (ties: slot order) get weight 1 for this step; the number of
    such forced links is counted in ``forced``. Flags and reputations are the wrapped
    detector's own. With ``exclude_flagged`` (``detector_policy="exclude"``) links the
    detector flags at this step (its ``pending_flags``, TAD's "before" order) get weight 0
    before that rule.
    """

    def __init__(self, detector, need: int, exclude_flagged: bool = False):
        self.detector = detector
        self.need = int(need)
        self.exclude = bool(exclude_flagged)
        self.forced = 0
        self.name = getattr(detector, "name", type(detector).__name__)

    def init_state(self, batch, n_ids):
        return self.detector.init_state(batch, n_ids)

    def weights(self, state, links, ctx):
        w, state = self.detector.weights(state, links, ctx)
        w = np.where(links.mask, np.asarray(w, dtype=float), 0.0)
        flagged = state.get("pending_flags") if isinstance(state, dict) else None
        if self.exclude and flagged is not None and np.shape(flagged) == w.shape:
            w = np.where(flagged, 0.0, w)
        for b in range(w.shape[0]):
            m = links.mask[b]
            if np.count_nonzero(w[b] > 0) < self.need <= np.count_nonzero(m):
                order = np.lexsort((np.arange(m.size), -np.where(m, w[b], -1.0)))
                top = order[:self.need]
                self.forced += int(np.count_nonzero(w[b, top] <= 0))
                w[b, top] = np.where(w[b, top] > 0, w[b, top], 1.0)
        return w, state

    def update(self, state, links, position_m, ctx):
        return self.detector.update(state, links, position_m, ctx)


def ranges_of(log, config: LocalizeConfig, ranging=None) -> np.ndarray:
    """The ranges the pipeline uses: ``range_m``, or ``rssi_dbm`` inverted with ``ranging``.

    Rows without that quantity are NaN (and are not used)."""
    if config.ranges == "range":
        if not log.has_range:
            raise InputError("The log has no range_m values; use ranges='rssi' (CLI: "
                             "--ranges rssi) with a RangingModel (--ranging FILE)")
        return np.asarray(log.range_m, dtype=float)
    if ranging is None:
        raise bad_param("localize_log", "ranging", "a RangingModel for ranges='rssi'", None)
    if not log.has_rssi:
        raise InputError("The log has no rssi_dbm values for ranges='rssi'")
    from ..models.ranging import range_from_rssi

    r = np.full(len(log), np.nan)
    ok = np.isfinite(log.rssi_dbm)
    r[ok] = range_from_rssi(log.rssi_dbm[ok], ranging)
    return r


def _jump_gate(anchor_idx, r, cfg: LocalizeConfig, t=None):
    """Boolean keep-mask of the range-jump gate (per anchor, in time order).

    A range more than the gate from its anchor's previous accepted range is dropped, unless
    ``jump_gate_max`` came in a row. The gate is ``jump_gate_m`` (the authors' 0.5 m at
    their 10 Hz per anchor); with the times ``t`` (the per-range tracker's gate) it is
    ``max(jump_gate_m, jump_speed_mps * dt)``, ``dt`` the time since that accepted range:
    what a target can move between the sparse ranges of an asynchronous log. Compiled
    (:func:`trustloc.real._fast.jump_gate`)."""
    from ._fast import jump_gate

    return jump_gate(anchor_idx, r, cfg, t)


def _epochs_latest(t, aidx, n_anchors, cfg, t0, t1):
    """Epoch times and, per epoch and anchor, the index of the message held (-1 none)."""
    grid = t0 + cfg.epoch_s * np.arange(int(math.floor((t1 - t0) / cfg.epoch_s + 1e-9)) + 1)
    if COMPILED:
        from ._fast import epochs_latest

        held = epochs_latest(t, aidx, n_anchors, cfg.max_age_s, grid)
        if held is not None:
            return grid, held
    held = np.full((grid.size, n_anchors), -1, dtype=np.int64)
    for a in range(n_anchors):
        rows = np.flatnonzero(aidx == a)
        if rows.size == 0:
            continue
        j = np.searchsorted(t[rows], grid, side="right") - 1
        ok = j >= 0
        msg = np.where(ok, rows[np.maximum(j, 0)], -1)
        fresh = ok & (grid - t[np.maximum(msg, 0)] <= cfg.max_age_s + 1e-12)
        held[:, a] = np.where(fresh, msg, -1)
    return grid, held


def _epochs_sweep(t, aidx, n_anchors):
    times, rows = [], []
    cur = np.full(n_anchors, -1, dtype=np.int64)
    last_t = None
    for i in range(t.size):
        a = aidx[i]
        if cur[a] >= 0:
            times.append(last_t)
            rows.append(cur.copy())
            cur[:] = -1
        cur[a] = i
        last_t = t[i]
    if (cur >= 0).any():
        times.append(last_t)
        rows.append(cur.copy())
    return np.asarray(times, float), np.asarray(rows, dtype=np.int64).reshape(-1, n_anchors)


#: the compiled loops (:mod:`trustloc.real._fast`) run where they apply; False: the Python
#: loops everywhere (the tests' oracle of the compiled ones)
COMPILED = True

#: logs of at least this many messages show a progress bar (``progress=None``, on a terminal)
PROGRESS_MIN_MESSAGES = 100_000


def _progress(it, total: int, progress, desc: str):
    """``it`` wrapped in a tqdm bar: ``progress`` True, or None on a terminal for long logs."""
    import sys

    if progress is None:
        progress = total >= PROGRESS_MIN_MESSAGES and sys.stderr.isatty()
    if not progress:
        return it
    from tqdm.auto import tqdm

    return tqdm(it, total=total, desc=desc, unit="range" if desc == "ranges" else "epoch",
                leave=False, mininterval=0.5)


def localize_log(log, config: LocalizeConfig | None = None, *, detector=None, ranging=None,
                 target_id: str | None = None, anchor_bias=None,
                 progress: bool | None = None) -> LocalizeResult:
    """Localize one target of a :class:`~trustloc.io.log.MeasurementLog`.

    Parameters
    ----------
    log : MeasurementLog
    config : LocalizeConfig, optional
    detector : trustloc.detectors.base.Detector, optional
        E.g. ``make_detector("tad")``; its range-error table is a
        :class:`~trustloc.real.solvers.ConstantErrorTable` (``range_bias_m``,
        ``range_sigma_m``).
    ranging : RangingModel, optional
        Path-loss model for ``config.ranges == "rssi"``.
    target_id : str, optional
        Required when the log has several targets.
    anchor_bias : dict, optional
        Anchor id -> calibrated range bias (m): the per-range tracker's prior (``bias=
        "online"``) or its fixed value (``bias="fixed"``); other anchors take
        ``range_bias_m``.
    progress : bool, optional
        A tqdm progress bar; None: on a terminal for logs of :data:`PROGRESS_MIN_MESSAGES`
        messages or more.

    Returns
    -------
    LocalizeResult
    """
    cfg = config or LocalizeConfig()
    targets = log.targets()
    if target_id is None:
        if len(targets) > 1:
            raise bad_param("localize_log", "target_id", f"one of {targets} (the log has "
                            "several targets)", None)
        target_id = targets[0]
    lg = log.for_target(target_id)
    r_all = ranges_of(lg, cfg, ranging)
    anchor_ids, aidx = lg.anchor_codes()   # no Python object per row (issue 22)
    sig_p = np.where(np.isfinite(lg.anchor_sigma_m), lg.anchor_sigma_m, cfg.anchor_sigma_m)
    # one-time imports (and their JIT-compiled kernels) are not part of the timed solve;
    # only those the method and the detector use (the per-range tracker alone needs none)
    if cfg.method not in ("ekf", "ekf-h") or detector is not None:
        from .. import estimators, localizer  # noqa: F401
        from ..detectors import base  # noqa: F401

    t_start = time.perf_counter()
    # the per-range tracker's gate grows with the time gap; the epoch methods keep the
    # authors' fixed gate
    keep = _jump_gate(aidx, r_all, cfg, lg.t_s if cfg.method in ("ekf", "ekf-h") else None)
    report = {"target_id": target_id, "messages": len(lg),
              "with_range": int(np.isfinite(r_all).sum()),
              "jump_gated": int(np.isfinite(r_all).sum() - keep.sum()),
              "method": cfg.method}
    rows = np.flatnonzero(keep)
    t = lg.t_s
    if rows.size == 0:
        raise InputError(f"The log has no usable ranges for target {target_id!r}")
    bad = ~np.isfinite(lg.anchor_pos_m[rows]).all(axis=1)
    if bad.any():
        raise InputError(f"The log's anchor positions must be finite where a range is used. "
                         f"Got {int(bad.sum())} row(s) with a NaN/inf position instead "
                         f"(first: row {int(rows[np.argmax(bad)])}, anchor "
                         f"{lg.anchor_id[rows[np.argmax(bad)]]!r}).")
    t0, t1 = float(t[rows[0]]), float(t[rows[-1]])
    table = ConstantErrorTable(cfg.range_bias_m, cfg.range_sigma_m)
    if cfg.method in ("ekf", "ekf-h"):
        res = _run_ekf(lg, r_all, rows, aidx, sig_p, cfg, detector, table, t0, t1,
                       anchor_ids, anchor_bias, progress)
    else:
        tk, aidx_k = t[rows], aidx[rows]
        if cfg.association == "latest":
            grid, held = _epochs_latest(tk, aidx_k, len(anchor_ids), cfg, t0, t1)
        else:
            grid, held = _epochs_sweep(tk, aidx_k, len(anchor_ids))
        held = np.where(held >= 0, rows[np.maximum(held, 0)], -1)   # back to log rows
        res = _run_epochs(lg, r_all, held, grid, sig_p, cfg, detector, table, anchor_ids,
                          progress)
    if any(cfg.lever_arm_m):
        res.position_m = res.position_m - np.asarray(cfg.lever_arm_m, float)
    res.report = {**report, **res.report}
    res.report["epochs"] = int(res.t_s.size)
    res.report["epochs_no_fix"] = int((~res.usable).sum())
    res.report["solve_s"] = time.perf_counter() - t_start
    return res


def _rep_rows():
    return {"t_s": [], "anchor": [], "reputation": [], "flagged": [], "message": []}


def _finish_rows(rr):
    return {"t_s": np.asarray(rr["t_s"], float), "anchor": np.asarray(rr["anchor"], np.int64),
            "reputation": np.asarray(rr["reputation"], float),
            "flagged": np.asarray(rr["flagged"], bool),
            "message": np.asarray(rr["message"], np.int64)}


def _run_epochs(lg, r_all, held, grid, sig_p, cfg, detector, table, anchor_ids,
                progress=False):
    from ..detectors.base import DetectionContext
    from ..localizer import Localizer
    from ..types import Links

    fast = _epochs_fast(lg, r_all, sig_p, grid, held, cfg, detector, anchor_ids, progress,
                        table)
    if fast is not None:
        return fast
    E, N = held.shape
    pos = np.full((E, 3), np.nan)
    status = np.full(E, int(Status.TOO_FEW_ANCHORS), dtype=np.int8)
    rr = _rep_rows()
    has = held >= 0
    safe = np.maximum(held, 0)
    A = lg.anchor_pos_m[safe]                # (E, N, 3)
    R = np.where(has, r_all[safe], 0.0)
    S = np.where(has, sig_p[safe], 0.0)
    ids = np.broadcast_to(np.arange(N), (E, N))
    keep = None
    if detector is not None:
        keep = KeepFix(detector, 3 if cfg.method in HEIGHT_METHODS else 4,
                       exclude_flagged=cfg.detector_policy == "exclude")
        detector = keep
    if cfg.method in LOCALIZER_METHODS:
        loc = Localizer(cfg.method, detector=detector, error_table=table, n_ids=N)
        for k in _progress(range(E), E, progress, "epochs"):
            m = has[k]
            if m.sum() == 0:
                continue
            a = np.where(m[:, None], A[k], 0.0)
            est = loc.update(a, R[k], S[k], mask=m, anchor_id=ids[k])
            status[k] = int(est.status)
            if est.usable:
                pos[k] = est.position_m
            if detector is not None:
                _log_reps(rr, grid[k], np.flatnonzero(m), loc.reputation, loc.flags, held[k])
        return LocalizeResult(grid, pos, status, anchor_ids, _finish_rows(rr) if detector
                              is not None else {}, _forced(keep))
    # height-prior epoch solvers with the detector protocol of trustloc.detectors.base
    dstate = detector.init_state(1, N) if detector is not None else None
    prev = np.full(3, np.nan)
    for k in _progress(range(E), E, progress, "epochs"):
        m = has[k]
        if m.sum() == 0:
            continue
        links = Links(A[k][None], R[k][None], S[k][None].astype(float), m[None],
                      np.where(m, ids[k], -1)[None])
        mu, sf = table.lookup(R[k], S[k])
        w = m.astype(float)
        ctx = None
        if detector is not None:
            ctx = DetectionContext(mu_f_m=mu[None], sigma_f_m=sf[None], estimate_with=None,
                                   prev_position_m=prev[None].copy())
            wv, dstate = detector.weights(dstate, links, ctx)
            w = np.where(m, np.asarray(wv, float)[0], 0.0)
        p = _solve_height(A[k], R[k], w, sf, prev, cfg)
        if p is not None:
            pos[k], status[k] = p, int(Status.OK)
            prev = p
        if detector is not None:
            est_p = (p if p is not None else prev)[None]
            flags, dstate = detector.update(dstate, links, est_p, ctx)
            rep = np.zeros((1, N))
            rep[0, m] = w[m]
            _log_reps(rr, grid[k], np.flatnonzero(m), rep[0], np.asarray(flags)[0], held[k])
    return LocalizeResult(grid, pos, status, anchor_ids,
                          _finish_rows(rr) if detector is not None else {}, _forced(keep))


def _tad_params(detector):
    """The TADParams of a plain :class:`~trustloc.detectors.tad.TADDetector` (whose loop
    is compiled here), else None."""
    if detector is None:
        return None
    from ..detectors.tad import TADDetector

    return detector.params if type(detector) is TADDetector else None


def _epochs_fast(lg, r_all, sig_p, grid, held, cfg, detector, anchor_ids, progress=False,
                 table=None):
    """The epoch loop in one call where it has one (else None, and ``_run_epochs`` loops):

    * the static estimators without a warm start (``ls``, ``wls``, ``l1``), no detector: one
      batched :func:`~trustloc.estimators.estimate` of every epoch (each row as
      ``Localizer`` solves it);
    * ``gn`` and ``gd`` without a detector: :func:`~trustloc.estimators.gn.gn_sequential`,
      :func:`~trustloc.estimators.gd.gd_sequential` (each epoch warm-started from the last
      usable fix, as ``Localizer`` does);
    * ``ls``, ``wls``, ``l1`` and ``gn`` with a plain TAD:
      :func:`trustloc.real._fast.epoch_tad_epochs` (one loop over the estimators' kernels);
    * ``magd`` without a detector: :func:`~trustloc.estimators.magd.magd_indexed`
      (the tracker's state carried from epoch to epoch); with a plain TAD:
      :func:`trustloc.real._fast.magd_tad_epochs`;
    * ``ls-h``/``gn-h`` without a detector or with a plain TAD:
      :func:`trustloc.real._fast.height_epochs`.

    The per-epoch arrays are gathered by :func:`trustloc.real._fast.gather_epochs`; a
    progress bar (``progress``) advances once, when the call returns.
    """
    from ..plugins import registry
    from ._fast import (
        EPOCH_TAD_METHODS,
        epoch_tad_epochs,
        gather_epochs,
        height_epochs,
        magd_tad_epochs,
    )

    if not COMPILED:
        return None
    E, N = held.shape
    pos = np.full((E, 3), np.nan)
    status = np.full(E, int(Status.TOO_FEW_ANCHORS), dtype=np.int8)
    tad = _tad_params(detector)
    if detector is not None and tad is None:
        return None                              # of the detectors, a plain TAD is compiled
    if cfg.method == "magd" and table is not None and tad is None:
        with _bar(E, progress):
            pos, status = _magd_epochs(lg, r_all, sig_p, held, table)
        return LocalizeResult(grid, pos, status, anchor_ids, {}, {})
    if cfg.method in ("ls-h", "gn-h") or (tad is not None and table is not None and (
            cfg.method in EPOCH_TAD_METHODS or cfg.method == "magd")):
        A, R, S, has, _ = gather_epochs(held, lg.anchor_pos_m, r_all, sig_p,
                                        cfg.range_sigma_m)
        with _bar(E, progress):
            if cfg.method in ("ls-h", "gn-h"):
                out = height_epochs(A, R, S, has, grid, held, cfg, tad)
            else:
                _, sf_msg = table.lookup(r_all, sig_p)   # elementwise: the Localizer's σ^f
                if cfg.method == "magd":
                    out = magd_tad_epochs(A, R, has, grid, held, sf_msg, cfg, tad)
                else:
                    out = epoch_tad_epochs(cfg.method, A, R, has, grid, held, sf_msg, cfg, tad)
        if out is None:
            return None                          # invalid values: the Python loop raises
        pos, status, rows, forced = out
        return LocalizeResult(grid, pos, status, anchor_ids, rows if rows is not None else {},
                              {} if tad is None else {"forced_links": forced})
    entry = registry("estimator").entry(cfg.method)
    if detector is not None or entry is None or not entry.builtin:
        return None
    opts = entry.options
    if opts.get("takes_x0") and cfg.method not in ("gn", "gd"):
        return None
    sel = np.flatnonzero((held >= 0).any(axis=1))
    with _bar(E, progress):
        _solve_static(lg, r_all, sig_p, held, cfg, opts, sel, pos, status)
    return LocalizeResult(grid, pos, status, anchor_ids, {}, {})


class _bar:
    """A tqdm bar of ``total`` epochs completed in one step (``progress`` as in
    :func:`_progress`)."""

    def __init__(self, total, progress):
        self.total, self.bar = total, _progress(None, total, progress, "epochs")

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.bar is not None:
            if exc[0] is None:
                self.bar.update(self.total)
            self.bar.close()


def _magd_epochs(lg, r_all, sig_p, held, table):
    """MAGD over the epochs in one compiled loop
    (:func:`~trustloc.estimators.magd.magd_indexed`, which is
    :func:`~trustloc.estimators.magd.magd_sequential` of the arrays the Localizer is given
    per epoch): the epochs' links by message index, the table's μ^f, σ^f per message (the
    table's lookup is elementwise: the values the Localizer looks up per link)."""
    from ..estimators.magd import magd_indexed

    mu, sf = table.lookup(r_all, sig_p)
    est = magd_indexed(held, lg.anchor_pos_m, r_all, mu_f_m=mu, sigma_f_m=sf)
    pos = np.where(est.usable[:, None], est.position_m, np.nan)
    return pos, np.asarray(est.status, dtype=np.int8)


def _solve_static(lg, r_all, sig_p, held, cfg, opts, sel, pos, status):
    """Every epoch ``sel`` of a static method in one call (into ``pos``, ``status``)."""
    from ._fast import gather_epochs

    if sel.size:
        a, R, _, m, sig = gather_epochs(held, lg.anchor_pos_m, r_all, sig_p,
                                        cfg.range_sigma_m, sel)
        if cfg.method == "gn":
            from ..estimators.gn import gn_sequential

            est = gn_sequential(a, R, sigma_m=sig, mask=m)
        elif cfg.method == "gd":
            from ..estimators.gd import gd_sequential

            est = gd_sequential(a, R, mask=m)
        else:
            from ..estimators import estimate

            kw = {"sigma_m": sig} if opts.get("takes_sigma") else {}
            est = estimate(a, R, method=cfg.method, mask=m, **kw)
        ok = est.usable
        status[sel] = est.status
        pos[sel[ok]] = est.position_m[ok]


def _forced(keep) -> dict:
    return {} if keep is None else {"forced_links": keep.forced}


def _solve_height(A, R, w, sf, prev, cfg):
    if cfg.method == "ls-h":
        return ls_height(A, R - cfg.range_bias_m, cfg.height_m, weights=w)
    x0 = prev
    if not np.all(np.isfinite(x0)):
        x0 = ls_height(A, R - cfg.range_bias_m, cfg.height_m, weights=w)
        if x0 is None:
            return None
    p, _, _ = gn_height(A, R, x0, sigma_m=sf, height_m=cfg.height_m,
                        height_sigma_m=cfg.height_sigma_m, weights=w,
                        bias_m=cfg.range_bias_m)
    return p


def _log_reps(rr, t, slots, reputation, flags, held_row):
    rep = np.asarray(reputation).reshape(-1)
    fl = np.asarray(flags).reshape(-1)
    for n in slots:
        rr["t_s"].append(t)
        rr["anchor"].append(int(n))
        rr["reputation"].append(float(rep[n]))
        rr["flagged"].append(bool(fl[n]))
        rr["message"].append(int(held_row[n]))


def _run_ekf(lg, r_all, rows, aidx, sig_p, cfg, detector, table, t0, t1, anchor_ids,
             anchor_bias=None, progress=False):
    """Per-range tracker (:mod:`trustloc.real.tracker`); the track is its state on the epoch
    grid, from its first start on."""
    from .tracker import auto_settings

    N = len(anchor_ids)
    t = lg.t_s
    grid = t0 + cfg.epoch_s * np.arange(int(math.floor((t1 - t0) / cfg.epoch_s + 1e-9)) + 1)
    h = cfg.height_m if cfg.method == "ekf-h" else None
    need = 3 if h is not None else 4
    auto = auto_settings(t[rows], aidx[rows], N, min_window_s=cfg.max_age_s)
    window = cfg.init_window_s if cfg.init_window_s is not None else auto["window_s"]
    bias0 = np.full(N, cfg.range_bias_m)
    if anchor_bias:
        for k, a in enumerate(anchor_ids):
            if a in anchor_bias:
                bias0[k] = float(anchor_bias[a])
    tad = _tad_params(detector)
    if COMPILED and (detector is None or tad is not None):
        from ._fast import TrackRun

        run = TrackRun(t[rows], lg.anchor_pos_m[rows], r_all[rows], aidx[rows], sig_p[rows],
                       rows, grid, n_anchors=N, need=need, window_s=window,
                       restart_n=auto["restart_n"], restart_nis=cfg.restart_nis, bias0=bias0,
                       bias_sigma_m=cfg.bias_sigma_m, online=cfg.bias == "online",
                       sigma_m=cfg.range_sigma_m, height_m=h,
                       height_sigma_m=cfg.height_sigma_m, accel_sigma=cfg.accel_sigma,
                       gate_chi2=cfg.gate_chi2, gate_max_reject=cfg.gate_max_reject,
                       clip_sigma=cfg.clip_sigma, long_gate_chi2=cfg.long_gate_chi2,
                       tad=tad, policy_exclude=cfg.detector_policy == "exclude",
                       range_bias_m=cfg.range_bias_m)
        bar = _progress(None, rows.size, progress, "ranges")
        run.run(progress=bar)
        if bar is not None:
            bar.close()
        rep = run.report()
        rep["auto"] = {"window_s": window, "restart_n": auto["restart_n"],
                       "anchor_period_s": auto["anchor_period_s"]}
        if detector is not None:
            rep["forced_links"] = run.forced_links
        return LocalizeResult(grid, run.pos, run.status, anchor_ids,
                              run.rep_rows() if detector is not None else {}, rep)
    return _run_ekf_loop(lg, r_all, rows, aidx, sig_p, cfg, detector, table, grid, h, need,
                         auto, window, bias0, anchor_ids, progress)


def _run_ekf_loop(lg, r_all, rows, aidx, sig_p, cfg, detector, table, grid, h, need, auto,
                  window, bias0, anchor_ids, progress=False):
    """The per-range loop in Python, for a detector other than a plain TAD (a Python
    object called per range); the compiled :class:`~trustloc.real._fast.TrackRun` runs
    the same steps otherwise."""
    from ..detectors.base import DetectionContext
    from ..types import Links
    from .tracker import AsyncTracker

    N = len(anchor_ids)
    t = lg.t_s
    pos = np.full((grid.size, 3), np.nan)
    status = np.full(grid.size, int(Status.TOO_FEW_ANCHORS), dtype=np.int8)
    trk = AsyncTracker(N, need=need, window_s=window, restart_n=auto["restart_n"],
                       restart_nis=cfg.restart_nis, bias0=bias0,
                       bias_sigma_m=cfg.bias_sigma_m, online=cfg.bias == "online",
                       sigma_m=cfg.range_sigma_m, height_m=h,
                       height_sigma_m=cfg.height_sigma_m, accel_sigma=cfg.accel_sigma,
                       gate_chi2=cfg.gate_chi2, gate_max_reject=cfg.gate_max_reject,
                       clip_sigma=cfg.clip_sigma, long_gate_chi2=cfg.long_gate_chi2)
    dstate = detector.init_state(1, N) if detector is not None else None
    rr = _rep_rows()
    g = 0
    last_w: dict = {}       # anchor -> its last detector weight (KeepFix policy)
    n_forced = 0
    A_all = lg.anchor_pos_m
    for i in _progress(rows, rows.size, progress, "ranges"):
        ti = t[i]
        if trk.started:
            while g < grid.size and grid[g] < ti:
                trk.predict(grid[g])
                pos[g], status[g] = trk.position_m, int(Status.OK)
                g += 1
        else:
            g = int(np.searchsorted(grid, ti, side="left"))
        a = aidx[i]
        w = 1.0
        links = ctx = None
        if detector is not None and trk.started:
            trk.predict(ti)
            links = Links(A_all[i][None, None], np.array([[r_all[i]]]),
                          np.array([[sig_p[i]]]), np.ones((1, 1), bool),
                          np.array([[a]], dtype=np.int64))
            mu, sf = table.lookup(np.array([[r_all[i]]]), np.array([[sig_p[i]]]))
            ctx = DetectionContext(mu_f_m=mu, sigma_f_m=sf, estimate_with=None,
                                   prev_position_m=trk.position_m[None])
            wv, dstate = detector.weights(dstate, links, ctx)
            w = float(np.asarray(wv)[0, 0])
            pend = dstate.get("pending_flags") if isinstance(dstate, dict) else None
            if cfg.detector_policy == "exclude" and pend is not None and np.asarray(pend)[0, 0]:
                w = 0.0
            last_w[a] = w
            if w <= 0 and sum(v > 0 for v in last_w.values()) < need:
                w = 1.0                      # KeepFix's policy, per range
                n_forced += 1
        trk.add(ti, A_all[i], r_all[i], int(a), sigma_p_m=sig_p[i], weight=w)
        if links is not None:
            flags, dstate = detector.update(dstate, links, trk.position_m[None], ctx)
            rr["t_s"].append(ti)
            rr["anchor"].append(int(a))
            rr["reputation"].append(w)
            rr["flagged"].append(bool(np.asarray(flags)[0, 0]))
            rr["message"].append(int(i))
    while g < grid.size and trk.started:
        trk.predict(grid[g])
        pos[g], status[g] = trk.position_m, int(Status.OK)
        g += 1
    rep = trk.report()
    rep["auto"] = {"window_s": window, "restart_n": auto["restart_n"],
                   "anchor_period_s": auto["anchor_period_s"]}
    if detector is not None:
        rep["forced_links"] = n_forced
    return LocalizeResult(grid, pos, status, anchor_ids,
                          _finish_rows(rr) if detector is not None else {}, rep)
