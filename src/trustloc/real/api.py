"""The Python API of the real-data commands: :func:`localize` and :func:`evaluate`.

They do what ``trustloc localize`` and ``trustloc evaluate`` do, with the same defaults
(the commands call them):

* ``localize(path, format=...)`` reads the input, applies the format's defaults
  (:data:`~trustloc.real.pipeline.HANYANG_DEFAULTS` for ``hanyang-uwb``), refuses
  contradicting options, reads and checks the truth **before** the solve, localizes, runs the
  fair baselines (:mod:`trustloc.real.baselines`) and scores every track on the same epochs;
* ``evaluate(track, truth)`` scores any track with a protocol, an optional alignment and
  APE/RPE.

Both return results with ``.to_dataframe()`` (pandas, the ``real`` extra) and ``.save(dir)``.

Truth-to-track matching (``plain``): every track row with a fix inside the truth's time span
is paired with the truth linearly interpolated at the row's time; (``hanyang``): the dataset
authors' rule (:mod:`trustloc.real.evaluate`).
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._validate import require_memory
from ..config import from_dict
from ..errors import ConfigError, InputError
from ..types import Status
from .evaluate import Track, ape_rpe, read_track, read_truth, score_track, write_track
from .pipeline import HANYANG_DEFAULTS, HEIGHT_METHODS, LocalizeConfig, localize_log

__all__ = ["localize", "evaluate", "LocalizeRun", "Evaluation", "NoFixWarning",
           "make_config"]


class NoFixWarning(UserWarning):
    """A run in which no epoch got a fix."""


def _pandas():
    from ..io._deps import require

    return require("pandas", "DataFrames")


def make_config(format: str = "log", config: dict | None = None, **options) -> LocalizeConfig:
    """The :class:`LocalizeConfig` of a run: the format's defaults, then ``config`` (a
    mapping, e.g. a TOML's ``[localize]``), then ``options``; contradictions refused."""

    data = dict(HANYANG_DEFAULTS) if format == "hanyang-uwb" else {}
    given = {**(config or {}), **options}
    data.update(given)
    method = data.get("method", "ekf")
    if given.get("height_m") is not None and method not in HEIGHT_METHODS:
        raise ConfigError(f"--height (height_m) is used by the -h methods "
                          f"({', '.join(HEIGHT_METHODS)}), not by --method {method}: use "
                          f"--method {method}-h or drop --height"
                          if f"{method}-h" in HEIGHT_METHODS else
                          f"--height (height_m) is used by the -h methods "
                          f"({', '.join(HEIGHT_METHODS)}), not by --method {method}")
    return from_dict(LocalizeConfig, data)


def _detector(detector):
    if detector is None or not isinstance(detector, str):
        return detector
    from ..detectors.factory import detector_names, make_detector

    if detector not in detector_names():
        raise ConfigError(f"--detector {detector!r} is not known; the detectors are "
                          f"{', '.join(detector_names())}")
    return make_detector(detector)


@dataclass
class LocalizeRun:
    """What :func:`localize` produced.

    Attributes
    ----------
    result : LocalizeResult  the track ; log : MeasurementLog ; config : LocalizeConfig
    truth : Truth or None ; metrics : dict or None  (trustloc's, on its own epochs)
    baselines : dict name -> LocalizeResult ; same_epochs : dict name -> metrics on the
        epochs where trustloc and every baseline have a fix
    meta : dict  what ``meta.json`` holds
    """

    result: object
    log: object
    config: LocalizeConfig
    truth: object = None
    metrics: dict | None = None
    baselines: dict = field(default_factory=dict)
    same_epochs: dict = field(default_factory=dict)
    meta: dict = field(default_factory=dict)

    @property
    def n_fix(self) -> int:
        return int(self.result.usable.sum())

    def track(self) -> Track:
        return Track(self.result.t_s, "s", self.result.position_m, self.result.usable)

    def to_dataframe(self):
        """The track as a pandas DataFrame (``t_s, x_m, y_m, z_m, status, fix``)."""

        pd = _pandas()
        r = self.result
        names = {int(s): s.name for s in Status}
        return pd.DataFrame({"t_s": r.t_s, "x_m": r.position_m[:, 0],
                             "y_m": r.position_m[:, 1], "z_m": r.position_m[:, 2],
                             "status": [names[int(s)] for s in r.status], "fix": r.usable})

    def save(self, out_dir, *, plot: bool = True) -> Path:
        """Write ``track.csv``, ``track.tum``, ``meta.json``, ``metrics.json`` (with truth),
        ``reputations.csv`` (with a detector) and the figures into ``out_dir``."""
        from ..io.outputs import output_folder
        from .outputs import plot_track_figures, write_json, write_reputations

        r = self.result
        # all or nothing: a temporary folder beside out_dir, moved into place on success
        with output_folder(out_dir) as o:
            out = o.dir
            write_track(out / "track.csv", out / "track.tum", r.t_s, r.position_m, r.status)
            if r.rep_rows:
                write_reputations(out / "reputations.csv", r.rep_rows, r.anchor_ids)
            if self.metrics is not None:
                write_json(out / "metrics.json", {**self.metrics,
                                                  "same_epochs": self.same_epochs})
            write_json(out / "meta.json", self.meta)
            if plot and self.metrics is not None and self.n_fix:
                m, t, e3, _ = score_track(self.track(), self.truth)
                anchors = np.unique(self.log.anchor_pos_m[:, :2], axis=0)
                plot_track_figures(out, r.position_m[r.usable], self.truth.pos_m, t * 1e-9
                                   if self.truth.protocol == "hanyang" else t, np.sqrt(e3),
                                   anchors_xy=anchors, label=self.config.method)
        return Path(out_dir)


def _check_size(log, cfg) -> None:
    """Refuse up front a log and configuration whose epochs would not fit in memory (one
    line with the estimate), instead of a ``MemoryError`` in the solve."""

    n_epochs = log.duration_s / cfg.epoch_s + 1
    # per epoch: time, position, status, usable flag, covariance and detector rows (~ 200 B)
    require_memory(n_epochs * 200.0, f"localize: {n_epochs:.3g} epochs of epoch_s = "
                   f"{cfg.epoch_s:g} s over the log's {log.duration_s:.6g} s")


def localize(source, format: str = "log", *, truth="auto", protocol: str | None = None,
             trajectory_type: str | None = None, height_offset_m: float | None = None,
             truth_options: dict | None = None, detector=None, ranging=None,
             anchor_bias=None, target_id: str | None = None, reader_options: dict | None = None,
             config: dict | None = None, baselines: bool = True,
             progress: bool | None = None, **options) -> LocalizeRun:
    """Localize a real log with the commands' defaults (``trustloc localize``).

    Parameters
    ----------
    source : str, Path or MeasurementLog
        A file/folder/bag read with ``format`` (:func:`trustloc.io.readers.read_measurements`
        with ``reader_options``), or a log already read.
    format : str
        ``log``, ``hanyang-uwb``, ``csv``, ``rosbag``.
    truth : "auto", path or None
        ``"auto"``: a Hanyang case's ``trajectory.csv``; None: no scoring.
    protocol : {"plain", "hanyang"}, optional
        Default ``hanyang`` for ``hanyang-uwb``, else ``plain``.
    detector : str or Detector, optional ; ranging : RangingModel, optional
    anchor_bias : dict, optional  anchor id -> calibrated range bias (m)
    config : dict, optional  LocalizeConfig fields (a TOML's table)
    baselines : bool  also run the authors' LS node and the windowed LM (same epochs)
    progress : bool, optional  a progress bar (None: on a terminal, for long logs)
    **options : LocalizeConfig fields (``method="gn"``, ``height_m=1.0``...)

    Returns
    -------
    LocalizeRun
        Warns :class:`NoFixWarning` when no epoch got a fix.
    """
    from ..io.readers import default_truth, read_measurements

    cfg = make_config(format, config, **options)
    if cfg.ranges == "rssi" and ranging is None:
        raise ConfigError("--ranges rssi needs --ranging FILE (a RangingModel TOML, e.g. "
                          "the ranging.toml of 'trustloc calibrate')")
    det = _detector(detector)
    t_read = time.perf_counter()
    if isinstance(source, (str, Path)):
        p = Path(source)
        if p.is_dir() and format in ("log", "csv"):
            raise ConfigError(f"'{p}' is a folder: give --format hanyang-uwb (a case folder) "
                              "or --format rosbag (a ROS 2 bag folder)")
        log = read_measurements(p, format, **(reader_options or {}))
    else:
        log = source
    t_read = time.perf_counter() - t_read
    tpath = truth
    if isinstance(truth, str) and truth == "auto":
        tpath = default_truth(source) if format == "hanyang-uwb" and isinstance(
            source, (str, Path)) else None
    proto = protocol or ("hanyang" if format == "hanyang-uwb" else "plain")
    topt = dict(truth_options or {})
    if format == "hanyang-uwb" and proto == "plain" and "time_unit" not in topt:
        topt["time_unit"] = "ns"           # the dataset's truth stamps, as its log's
    tr = None
    if tpath is not None:                   # read and checked before the solve
        tr = read_truth(tpath, protocol=proto, trajectory_type=trajectory_type,
                        height_offset_m=height_offset_m, truth_options=topt)
        from ..io.timeunits import check_same_clock

        check_same_clock(log.t_s, tr.t_s, track_option="--time-unit")
    _check_size(log, cfg)
    res = localize_log(log, cfg, detector=det, ranging=ranging, target_id=target_id,
                       anchor_bias=anchor_bias, progress=progress)
    n_used = res.report["with_range"] - res.report["jump_gated"]
    meta = {"input": str(source) if isinstance(source, (str, Path)) else log.source,
            "format": format, "config": cfg.__dict__,
            "detector": detector if isinstance(detector, str) or detector is None
            else type(detector).__name__,
            "log": log.report, "log_origin": log.origin, "pipeline": res.report,
            "log_duration_s": log.duration_s, "read_s": t_read,
            "ranges_per_s": n_used / max(res.report["solve_s"], 1e-12),
            "realtime_ranges_per_s": n_used / max(log.duration_s, 1e-12)}
    run = LocalizeRun(res, log, cfg, tr, meta=meta)
    if not run.n_fix:
        warnings.warn(f"no epoch of {res.t_s.size} got a fix ({len(res.anchor_ids)} anchors; "
                      f"{cfg.method} needs {3 if cfg.method in HEIGHT_METHODS else 4})",
                      NoFixWarning, stacklevel=2)
        return run
    if tr is not None:
        m, *_ = score_track(run.track(), tr)
        m["method"] = cfg.method
        run.metrics = m
        meta["metrics"] = m
        if baselines and cfg.ranges == "range":
            from .baselines import authors_ls, windowed_lm

            base_cfg = cfg.replace(method="gn")
            run.baselines = {"authors-ls": authors_ls(log, base_cfg, target_id=target_id),
                             "windowed-lm": windowed_lm(log, base_cfg, target_id=target_id)}
            common = res.usable.copy()
            for b in run.baselines.values():
                if b.t_s.shape == res.t_s.shape:
                    common &= b.usable
            tracks = {"trustloc": res, **run.baselines}
            for name, b in tracks.items():
                try:
                    sm, *_ = score_track(Track(b.t_s, "s", b.position_m, b.usable), tr,
                                         mask=common)
                except InputError:
                    sm = None
                run.same_epochs[name] = sm
            meta["same_epochs"] = run.same_epochs
    return run


@dataclass
class Evaluation:
    """What :func:`evaluate` produced: ``metrics`` (the protocol's, and ``ape_rmse_m``,
    ``rpe_rmse_m``, ``alignment``...), the scored times, errors and pairs."""

    metrics: dict
    t: np.ndarray
    err3_m: np.ndarray
    est_m: np.ndarray
    ref_m: np.ndarray
    truth: object = None
    track: object = None

    def to_dataframe(self):
        """One row per scored track row: ``t, x_m, y_m, z_m, truth_x_m..., err_3d_m``."""
        pd = _pandas()
        return pd.DataFrame({"t": self.t, "x_m": self.est_m[:, 0], "y_m": self.est_m[:, 1],
                             "z_m": self.est_m[:, 2], "truth_x_m": self.ref_m[:, 0],
                             "truth_y_m": self.ref_m[:, 1], "truth_z_m": self.ref_m[:, 2],
                             "err_3d_m": self.err3_m})

    def save(self, out_dir, *, plot: bool = True) -> Path:
        """``metrics.json`` and, with ``plot``, the error figures and the track over the
        truth (plan view, height over time)."""
        from ..io.outputs import output_folder
        from .outputs import plot_evaluation, write_json

        with output_folder(out_dir) as o:     # all or nothing
            write_json(o.dir / "metrics.json", self.metrics)
            if plot:
                ts = self.t * 1e-9 if self.metrics.get("protocol") == "hanyang" else self.t
                plot_evaluation(o.dir, ts, self.err3_m, self.est_m, self.ref_m)
        return Path(out_dir)


def _same_epochs(track: Track, others: dict, tr, tol_s: float) -> dict:
    """``track`` and every other track scored on the same epochs: the rows of ``track``
    with a fix at which every other track has a row with a fix within ``tol_s``; each other
    track contributes its nearest such row."""
    t = track.t_s
    keep = track.fix.copy()
    near = {}
    for name, o in others.items():
        ot = o.t_s[o.fix]
        if ot.size == 0:
            keep[:] = False
            continue
        order = np.argsort(ot, kind="stable")
        ot_s = ot[order]
        j = np.clip(np.searchsorted(ot_s, t), 1, max(ot_s.size - 1, 1))
        lo = np.clip(j - 1, 0, ot_s.size - 1)
        hi = np.clip(j, 0, ot_s.size - 1)
        pick = np.where(np.abs(ot_s[lo] - t) <= np.abs(ot_s[hi] - t), lo, hi)
        keep &= np.abs(ot_s[pick] - t) <= tol_s
        near[name] = np.flatnonzero(o.fix)[order][pick]
    out = {}
    for name, tk in (("track", track), *others.items()):
        if name == "track":
            pos = track.position_m
        else:
            pos = tk.position_m[near[name]]
        try:
            out[name] = score_track(Track(track.t_raw, track.unit, pos, keep), tr)[0]
        except InputError:
            out[name] = None
    return out


def evaluate(track, truth, *, protocol: str = "plain", align: str = "none",
             time_unit: str | None = None, trajectory_type: str | None = None,
             height_offset_m: float | None = None, truth_options: dict | None = None,
             rpe_delta_s: float = 1.0, rpe_delta_m: float = 1.0, baselines=None,
             same_epoch_tol_s: float = 0.05) -> Evaluation:
    """Score a track (a file, a :class:`Track` or a :class:`LocalizeRun`) against a truth
    file (``trustloc evaluate``): the protocol's metrics, then APE/RPE after ``align``
    (``none``, ``position``, ``se3``; :func:`trustloc.real.evaluate.ape_rpe`).

    ``baselines`` (paths, or name -> path): other tracks (e.g. the authors' ``LS.csv``)
    scored with the track on the same epochs — the track's rows with a fix at which every
    baseline has a row within ``same_epoch_tol_s`` — in ``metrics["same_epochs"]``."""
    from ..io.timeunits import check_same_clock

    if isinstance(track, LocalizeRun):
        track = track.track()
    elif not isinstance(track, Track):
        track = read_track(track, time_unit=time_unit)
    tr = read_truth(truth, protocol=protocol, trajectory_type=trajectory_type,
                    height_offset_m=height_offset_m, truth_options=truth_options)
    check_same_clock(track.t_s[track.fix], tr.t_s)
    m, t, e3, _, (est, ref) = score_track(track, tr, with_pairs=True)
    order = np.argsort(t, kind="stable")
    m.update(ape_rpe(t[order] * (1e-9 if protocol == "hanyang" else 1.0), est[order],
                     ref[order], align=align, delta_s=rpe_delta_s, delta_m=rpe_delta_m))
    m["matching"] = ("each track row with a fix inside the truth's span, against the truth "
                     "interpolated linearly at its time" if protocol == "plain" else
                     "the Hanyang authors' rule (window, |z| < 0.5 m, linear interpolation)")
    m["track_report"] = track.report
    m["track"] = track.source
    m["truth"] = str(truth)
    if baselines:
        named = baselines if isinstance(baselines, dict) else \
            {Path(b).name: b for b in baselines}
        others = {k: read_track(v) for k, v in named.items()}
        m["same_epochs"] = _same_epochs(track, others, tr, same_epoch_tol_s)
        m["same_epoch_rule"] = (f"the track's rows with a fix at which every baseline has a "
                                f"row with a fix within {same_epoch_tol_s:g} s (its nearest)")
    return Evaluation(m, t, np.sqrt(e3), est, ref, tr, track)
