"""Score a track against ground truth: the plain protocol and the Hanyang authors' protocol.

``plain`` (default): every track row with a position inside the truth's time span is
compared with the truth linearly interpolated at its time (rows outside the span and rows
without a fix are counted, not scored); an optional ``height_offset_m`` is added to the
truth's z (a tag mounted above the truth's reference point).

``hanyang``: the evaluation of the dataset's ``localization_error_analysis.py``, step by
step:

1. the scored window is cut from the truth by trajectory type — type A: it opens at the
   first truth row with x > 49.3 and y > -5 and closes at the first later row with x <= 12
   and y > 3.4; type B: it opens at the first row with x < 8.6 and y < -7 and closes at the
   first later row with x > 8.6 and y < -7 (both ends inclusive, on the truth's time
   stamps). The type comes from the case folder's name (``Trajectory_A``/``_B``) unless
   given;
2. truth rows inside the window are kept only where |z| < 0.5 m;
3. every track row inside the window is scored (duplicates included) against the kept
   truth interpolated linearly at its time (the last row at or before it and the first
   after it; the nearest one beyond either end);
4. the 3-D error adds 1 m (the tag's height above the truth's frame) to the truth's z; the
   2-D error ignores z. RMSE = sqrt(mean of squared errors).

Times are compared as floating-point nanoseconds, as the authors' script does, so that
their ``LS.csv`` and ``ESKF.csv`` give their ``RMSD_results.txt`` to the last digit.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._validate import check_choice
from ..errors import (
    ConfigError,
    InputError,
    MeasurementFormatError,
    TrajectoryFormatError,
    bad_param,
)
from ..io.log import _col, _parse_float, _parse_number, count_drop, read_table
from ..io.timeunits import TIME_UNITS, guess_time_unit
from ..types import Status

__all__ = ["Truth", "read_truth", "score_track", "ape_rpe", "umeyama", "ALIGNMENTS",
           "Track", "read_track", "read_hanyang_truth", "trajectory_type_of",
           "hanyang_errors", "plain_errors", "metrics_from_errors", "evaluate_track",
           "PROTOCOLS", "write_track"]

PROTOCOLS = ("plain", "hanyang")


@dataclass
class Track:
    """Estimated positions over time.

    Attributes
    ----------
    t_raw : (M,) times as in the file ; unit : str  their unit ("s", "ns", ...)
    position_m : (M, 3) ; fix : (M,) bool  rows with a position
    source : str ; report : dict  (rows, rows_no_fix, skipped_short, ...)
    """

    t_raw: np.ndarray
    unit: str
    position_m: np.ndarray
    fix: np.ndarray
    source: str = ""
    report: dict | None = None

    @property
    def t_s(self) -> np.ndarray:
        return self.t_raw * TIME_UNITS[self.unit]

    @property
    def t_ns(self) -> np.ndarray:
        """Times in (floating-point) nanoseconds; exact for nanosecond files."""
        return self.t_raw if self.unit == "ns" else self.t_raw * (TIME_UNITS[self.unit] / 1e-9)


_TIME_NAMES = ("t_s", "timestamp", "time", "t", "%time")


def read_track(path, *, time_unit: str | None = None, time_col=None,
               pos_cols=None) -> Track:
    """Read a track: trustloc's ``track.csv``/``track.tum``, or any CSV with a time and
    x, y, z columns (the Hanyang authors' ``LS.csv``: ``timestamp, x, y, z`` in ns).

    Parameters
    ----------
    path : str or Path
    time_unit : {"s", "ms", "us", "ns"}, optional
        Unit of the time column. Default: ``t_s`` and TUM files are seconds; a
        ``timestamp`` column whose first value exceeds 1e15 is nanoseconds since 1970
        (the rostopic/ROS convention), else the unit must be given.
    time_col, pos_cols : optional
        Column names or indices overriding the detection.
    """
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"No such track file: '{p}'")
    raw = p.read_bytes()
    try:
        first = raw.decode("utf-8-sig").lstrip().splitlines()[:1]
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise MeasurementFormatError(f"{p}: line {line}: not a text file ({exc.reason} at "
                                     f"byte {exc.start})") from None
    if p.suffix.lower() == ".tum" or (first and "," not in first[0]):
        return _read_tum(p, time_unit)
    tab = read_table(p, ",")
    names = [h.lower() for h in tab.header]
    if time_col is None:
        time_col = next((n for n in _TIME_NAMES if n in names), None)
        if time_col is None:
            raise MeasurementFormatError(f"{p}: no time column ({', '.join(_TIME_NAMES)}); "
                                         "give --time-col")
    if pos_cols is None:
        for cand in (("x_m", "y_m", "z_m"), ("x", "y", "z"), ("tx", "ty", "tz")):
            if all(c in names for c in cand):
                pos_cols = cand
                break
        else:
            raise MeasurementFormatError(f"{p}: no x, y, z columns (header: "
                                         f"{', '.join(tab.header)}); give --pos-cols")
    ti = _col(tab, time_col, "time")
    pi = [_col(tab, c, "position") for c in pos_cols]
    si = tab.header.index("status") if "status" in tab.header else None
    t, xyz, fix = [], [], []
    rep: dict = {"dropped": {}}
    for fields, line in zip(tab.rows, tab.line_no):
        tok = fields[ti]
        if not tok.strip():
            raise MeasurementFormatError(f"{p}: line {line}: blank time")
        tv = _parse_number(tok, str(p), line, tab.header[ti])
        if not np.isfinite(tv):                   # no time: the row is dropped, counted
            count_drop(rep, "non-finite", tab.header[ti])
            continue
        t.append(tv)
        cells = [fields[j] for j in pi]
        if all(not c.strip() for c in cells):
            xyz.append([np.nan] * 3)
            fix.append(False)
            continue
        v = [_parse_number(c, str(p), line, tab.header[j]) for c, j in zip(cells, pi)]
        if not np.all(np.isfinite(v)):            # a lost position: a row without a fix
            count_drop(rep, "non-finite", "position")
            xyz.append([np.nan] * 3)
            fix.append(False)
            continue
        xyz.append(v)
        ok = True
        if si is not None:
            ok = fields[si].strip() in ("OK", "MAX_ITER")
        fix.append(ok)
    if not t:
        raise MeasurementFormatError(f"{p}: no data rows")
    t = np.asarray(t, float)
    tname = tab.header[ti].lower()
    if time_unit is None:
        time_unit = guess_time_unit(tname, float(t[0]))
        if time_unit is None:
            raise MeasurementFormatError(f"{p}: the unit of time column {tab.header[ti]!r} "
                                         "is not known; give --time-unit s|ms|us|ns")
    xyz = np.asarray(xyz, float)
    fix = np.asarray(fix, bool)
    rep.update({"rows": int(t.size), "rows_no_fix": int((~fix).sum()),
                "skipped_short": tab.report["skipped_short"],
                "duplicate_times": int(np.count_nonzero(np.diff(t) == 0))})
    return Track(t, time_unit, xyz, fix, str(p), rep)


def _read_tum(p: Path, time_unit):
    t, xyz = [], []
    for k, line in enumerate(p.read_text(encoding="utf-8-sig").splitlines(), start=1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        parts = s.split()
        if len(parts) < 4:
            raise MeasurementFormatError(f"{p}: line {k}: expected 8 columns (TUM)")
        vals = [_parse_float(x, str(p), k, f"column {j + 1}") for j, x in enumerate(parts[:4])]
        t.append(vals[0])
        xyz.append(vals[1:])
    if not t:
        raise MeasurementFormatError(f"{p}: no data rows")
    t = np.asarray(t, float)
    xyz = np.asarray(xyz, float)
    fix = np.ones(t.size, bool)
    return Track(t, time_unit or "s", xyz, fix, str(p),
                 {"rows": int(t.size), "rows_no_fix": 0, "skipped_short": 0,
                  "duplicate_times": int(np.count_nonzero(np.diff(t) == 0))})


def write_track(path_csv, path_tum, t_s, position_m, status) -> None:
    """Write ``track.csv`` (``t_s, x_m, y_m, z_m, status``; blank position without a fix)
    and ``track.tum`` (8 columns, identity quaternion, fixes only)."""

    names = {int(s): s.name for s in Status}
    with open(path_csv, "w") as fh:
        fh.write("t_s,x_m,y_m,z_m,status\n")
        for t, p, s in zip(np.asarray(t_s, float).tolist(), np.asarray(position_m, float),
                           status):
            p = p.tolist()
            if np.all(np.isfinite(p)):
                fh.write(f"{t!r},{p[0]!r},{p[1]!r},{p[2]!r},{names[int(s)]}\n")
            else:
                fh.write(f"{t!r},,,,{names[int(s)]}\n")
    with open(path_tum, "w") as fh:
        fh.write("# timestamp tx ty tz qx qy qz qw\n")
        for t, p in zip(t_s, position_m):
            if np.all(np.isfinite(p)):
                fh.write(f"{t:.9f} {p[0]:.6f} {p[1]:.6f} {p[2]:.6f} 0 0 0 1\n")


def read_hanyang_truth(path):
    """Raw truth rows of a Hanyang ``trajectory.csv``: (t_ns float, x, y, z), file order."""
    tab = read_table(path, ",")
    cols = [_col(tab, c, "truth") for c in ("timestamp", "x", "y", "z")]
    arr = np.array([[_parse_number(f[c], str(path), ln, tab.header[c]) for c in cols]
                    for f, ln in zip(tab.rows, tab.line_no)], dtype=float).reshape(-1, 4)
    arr = arr[np.all(np.isfinite(arr), axis=1)]   # a lost truth row is dropped
    if arr.shape[0] < 2:
        raise MeasurementFormatError(f"{path}: fewer than 2 truth rows")
    # the policy of every truth reader (load_trajectory): stamps strictly increase, refused
    # (never sorted) otherwise
    bad = np.flatnonzero(np.diff(arr[:, 0]) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        what = "duplicate time stamp" if arr[i, 0] == arr[i - 1, 0] else "goes backwards"
        raise MeasurementFormatError(
            f"{path}: line {tab.line_no[i]}: time stamp {float(arr[i, 0])!r} after "
            f"{float(arr[i - 1, 0])!r} ({what}; the truth's stamps must strictly increase)")
    return arr[:, 0], arr[:, 1:]


def trajectory_type_of(path) -> str | None:
    """'A' or 'B' from a case folder name like ``LOS_Trajectory_A_Case_1``, else None."""
    for part in reversed(Path(path).resolve().parts):
        m = re.search(r"Trajectory_([AB])(?:_|$)", part)
        if m:
            return m.group(1)
    return None


def _window(t, xy, kind: str):
    x, y = xy[:, 0], xy[:, 1]
    if kind == "A":
        opens = (x > 49.3) & (y > -5)
        closes = (x <= 12) & (y > 3.4)
    else:
        opens = (x < 8.6) & (y < -7)
        closes = (x > 8.6) & (y < -7)
    o = np.flatnonzero(opens)
    if o.size == 0:
        raise InputError(f"The truth never enters the type-{kind} window's start region "
                         "(wrong --trajectory-type?)")
    c = np.flatnonzero(closes[o[0]:])
    if c.size == 0:
        raise InputError(f"The truth never reaches the type-{kind} window's end region "
                         "after its start (wrong --trajectory-type?)")
    return t[o[0]], t[o[0] + c[0]]


def hanyang_errors(track: Track, truth_t_ns, truth_xyz, trajectory_type: str, *,
                   height_offset_m: float = 1.0, truth_z_limit_m: float = 0.5):
    """Squared 3-D and 2-D errors of the track rows scored by the Hanyang protocol.

    Returns
    -------
    t_ns : (K,) scored row times ; e3_sq, e2_sq : (K,) squared errors ; info : dict
    """
    if trajectory_type not in ("A", "B"):
        raise bad_param("hanyang_errors", "trajectory_type", "'A' or 'B'", trajectory_type,
                        ConfigError)
    start, end = _window(truth_t_ns, truth_xyz, trajectory_type)
    inwin = (truth_t_ns >= start) & (truth_t_ns <= end)
    base = truth_t_ns[np.flatnonzero(inwin)[0]]
    keep = inwin & (np.abs(truth_xyz[:, 2]) < truth_z_limit_m)
    ot = truth_t_ns[keep] - base
    oxyz = truth_xyz[keep]
    tt = track.t_ns
    sel = (tt >= start) & (tt <= end)
    info = {"window_start_ns": float(start), "window_end_ns": float(end),
            "window_s": float((end - start) * 1e-9), "truth_rows_kept": int(keep.sum()),
            "rows_in_window": int(sel.sum()), "rows_no_fix": int((sel & ~track.fix).sum())}
    sel &= track.fix
    if ot.size == 0:
        raise InputError("No truth row inside the window passes the |z| filter")
    td = tt[sel] - base
    p = track.position_m[sel]
    j = np.searchsorted(ot, td, side="right")         # first truth strictly after
    before, after = j - 1, j
    truth = np.empty_like(p)
    lo = before < 0
    hi = after >= ot.size
    mid = ~lo & ~hi
    truth[lo] = oxyz[0]
    truth[hi] = oxyz[-1]
    b, a = before[mid], after[mid]
    ratio = (td[mid] - ot[b]) / (ot[a] - ot[b])
    truth[mid] = oxyz[b] + ratio[:, None] * (oxyz[a] - oxyz[b])
    dx = truth[:, 0] - p[:, 0]
    dy = truth[:, 1] - p[:, 1]
    dz = truth[:, 2] + height_offset_m - p[:, 2]
    e2 = dx ** 2 + dy ** 2
    e3 = e2 + dz ** 2
    info["_pairs"] = (p, truth + np.array([0.0, 0.0, height_offset_m]))
    return tt[sel], e3, e2, info


def plain_errors(track: Track, truth, *, height_offset_m: float = 0.0):
    """Squared 3-D and 2-D errors against a :class:`~trustloc.mobility.Trajectory`."""
    t = track.t_s
    inside = (t >= truth.t_start_s) & (t <= truth.t_end_s)
    sel = inside & track.fix
    ref = truth.position_at(t[sel])
    ref = ref + np.array([0.0, 0.0, height_offset_m])
    d = track.position_m[sel] - ref
    e2 = d[:, 0] ** 2 + d[:, 1] ** 2
    info = {"rows_outside_truth": int((~inside).sum()),
            "rows_no_fix": int((inside & ~track.fix).sum()),
            "_pairs": (track.position_m[sel], ref)}
    return t[sel], e2 + d[:, 2] ** 2, e2, info


def metrics_from_errors(e3_sq, e2_sq) -> dict:
    """``rmse_3d_m``, ``rmse_2d_m``, ``median_3d_m``, ``p95_3d_m``, ``n_epochs``."""
    if e3_sq.size == 0:
        raise InputError("No track row could be scored (none inside the truth/window with "
                         "a fix)")
    e3 = np.sqrt(e3_sq)
    return {"rmse_3d_m": float(np.sqrt(np.mean(e3_sq))),
            "rmse_2d_m": float(np.sqrt(np.mean(e2_sq))),
            "median_3d_m": float(np.median(e3)),
            "p95_3d_m": float(np.percentile(e3, 95)),
            "n_epochs": int(e3_sq.size)}


@dataclass
class Truth:
    """A truth read and checked once, before any solve (:func:`read_truth`).

    Attributes
    ----------
    protocol : "plain" or "hanyang" ; path : str
    trajectory : Trajectory (plain) ; t_ns, xyz : raw rows (hanyang) ; kind : "A"/"B"
    height_offset_m : float  added to the truth's z when scoring
    """

    protocol: str
    path: str
    height_offset_m: float
    trajectory: object = None
    t_ns: np.ndarray | None = None
    xyz: np.ndarray | None = None
    kind: str | None = None

    @property
    def t_s(self) -> np.ndarray:
        return self.t_ns * 1e-9 if self.protocol == "hanyang" else self.trajectory.t_s

    @property
    def pos_m(self) -> np.ndarray:
        return self.xyz if self.protocol == "hanyang" else self.trajectory.pos_m


def read_truth(truth_path, *, protocol: str = "plain", trajectory_type: str | None = None,
               height_offset_m: float | None = None, truth_options: dict | None = None
               ) -> Truth:
    """Read the truth of ``protocol`` (``hanyang``: the case's ``trajectory.csv`` with its
    type A/B from the folder name unless given; ``plain``: any trajectory file of
    :func:`trustloc.mobility.trajectories.load_trajectory`, ``truth_options`` its options).
    """
    if protocol not in PROTOCOLS:
        raise bad_param("evaluate", "protocol", f"one of {list(PROTOCOLS)}", protocol,
                        ConfigError)
    if protocol == "hanyang":
        try:
            tt, tx = read_hanyang_truth(truth_path)
        except MeasurementFormatError as exc:
            if "no column" not in str(exc):
                raise
            raise MeasurementFormatError(
                f"{exc}; the hanyang protocol scores against a case's own trajectory.csv: "
                f"give --protocol plain to score against another trajectory file") from None
        kind = trajectory_type or trajectory_type_of(Path(truth_path).parent)
        if kind is None:
            raise ConfigError(f"cannot tell the trajectory type (A or B) from "
                              f"'{Path(truth_path).parent.name}'; give --trajectory-type")
        _window(tt, tx, kind)                    # the window exists: checked before a solve
        return Truth("hanyang", str(truth_path), 1.0 if height_offset_m is None
                     else float(height_offset_m), t_ns=tt, xyz=tx, kind=kind)
    from ..mobility.trajectories import load_trajectory

    opts = dict(truth_options or {})
    try:
        traj = load_trajectory(truth_path, **opts)
    except TrajectoryFormatError as exc:
        msg = str(exc)
        m = re.search(r"time unit of column '(.+?)' is not fixed by the layout \(the first "
                      r"stamp ([-+0-9.eE]+)", msg)
        unit = guess_time_unit(m.group(1), float(m.group(2))) if m and \
            "time_unit" not in opts else None
        if unit is None:
            # the loader's hint names its Python option; on these commands it is --truth-...
            msg = re.sub(r"give time_unit=\S+ \(CLI: --(truth-)?time-unit\)",
                         "give --truth-time-unit s|ms|us|ns", msg)
            raise TrajectoryFormatError(msg) from None
        # the one time-unit rule of trustloc.io.timeunits, as for tracks
        traj = load_trajectory(truth_path, **{**opts, "time_unit": unit})
    return Truth("plain", str(truth_path), float(height_offset_m or 0.0), trajectory=traj)


def score_track(track: Track, truth: Truth, *, mask=None, with_pairs: bool = False):
    """Score ``track`` (rows with a fix, and in ``mask`` when given) against ``truth``;
    returns (metrics, times, e3_sq, e2_sq) and, ``with_pairs``, the (estimate, truth) pairs.
    """
    if mask is not None:
        track = Track(track.t_raw, track.unit, track.position_m, track.fix & np.asarray(mask),
                      track.source, track.report)
    if truth.protocol == "hanyang":
        t, e3, e2, info = hanyang_errors(track, truth.t_ns, truth.xyz, truth.kind,
                                         height_offset_m=truth.height_offset_m)
        info["trajectory_type"] = truth.kind
    else:
        t, e3, e2, info = plain_errors(track, truth.trajectory,
                                       height_offset_m=truth.height_offset_m)
    pairs = info.pop("_pairs")
    m = metrics_from_errors(e3, e2)
    m.update(protocol=truth.protocol, **info)
    return (m, t, e3, e2, pairs) if with_pairs else (m, t, e3, e2)


def evaluate_track(track: Track, truth_path, *, protocol: str = "plain",
                   trajectory_type: str | None = None, height_offset_m: float | None = None,
                   truth_options: dict | None = None):
    """Score ``track`` against the truth file; returns (metrics, times, e3_sq, e2_sq).

    ``metrics`` has the five metrics of :func:`metrics_from_errors`, ``protocol`` and the
    protocol's counts. ``trajectory_type`` (hanyang) defaults to the one in the truth's
    folder name. (:func:`read_truth` then :func:`score_track`.)
    """
    truth = read_truth(truth_path, protocol=protocol, trajectory_type=trajectory_type,
                       height_offset_m=height_offset_m, truth_options=truth_options)
    return score_track(track, truth)


# --------------------------------------------------------------------------- APE / RPE
ALIGNMENTS = ("none", "position", "se3")


def umeyama(est, ref, *, rotation: bool = True):
    """Least-squares rigid alignment ``ref ≈ R est + t`` (Umeyama 1991, no scale).

    Returns (R (3, 3), t (3,)); ``rotation=False`` gives R = I (translation only)."""
    x = np.asarray(est, float)
    y = np.asarray(ref, float)
    mx, my = x.mean(axis=0), y.mean(axis=0)
    if not rotation:
        return np.eye(3), my - mx
    C = (y - my).T @ (x - mx) / x.shape[0]
    U, _, Vt = np.linalg.svd(C)
    S = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        S[2, 2] = -1.0
    R = U @ S @ Vt
    return R, my - R @ mx


def ape_rpe(t_s, est, ref, *, align: str = "none", delta_s: float = 1.0,
            delta_m: float = 1.0) -> dict:
    """Absolute and relative position errors of paired rows (translation parts only).

    ``align``: ``none``; ``position`` (the mean offset removed); ``se3`` (rotation and
    translation, :func:`umeyama`). APE: the RMSE of ‖R est + t − ref‖. RPE per time: for each
    row i, the first row j at least ``delta_s`` later, the error ‖(est_j − est_i) − (ref_j −
    ref_i)‖ (after the rotation); RPE per distance: j the first row whose truth has travelled
    ``delta_m`` along its path from row i.
    """

    check_choice(align, ALIGNMENTS, "ape_rpe", "align")
    t = np.asarray(t_s, float)
    x = np.asarray(est, float)
    y = np.asarray(ref, float)
    R, tr = (np.eye(3), np.zeros(3)) if align == "none" or x.shape[0] < 3 else \
        umeyama(x, y, rotation=align == "se3")
    xa = x @ R.T + tr
    e = np.linalg.norm(xa - y, axis=1)
    out = {"alignment": align, "alignment_rotation": R.tolist(),
           "alignment_translation_m": tr.tolist(),
           "ape_rmse_m": float(np.sqrt(np.mean(e ** 2))) if e.size else None,
           "ape_median_m": float(np.median(e)) if e.size else None}

    def rel(j):
        ok = j < t.size
        i = np.flatnonzero(ok)
        j = j[ok]
        d = (xa[j] - xa[i]) - (y[j] - y[i])
        return float(np.sqrt(np.mean(np.sum(d * d, axis=1)))) if i.size else None, int(i.size)

    out["rpe_rmse_m"], out["rpe_pairs"] = rel(np.searchsorted(t, t + delta_s, side="left"))
    out["rpe_delta_s"] = float(delta_s)
    path = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(y, axis=0), axis=1))])
    out["rpe_per_distance_rmse_m"], out["rpe_per_distance_pairs"] = rel(
        np.searchsorted(path, path + delta_m, side="left"))
    out["rpe_delta_m"] = float(delta_m)
    return out
