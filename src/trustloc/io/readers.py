"""Readers for real layouts, each returning a :class:`~trustloc.io.log.MeasurementLog`.

* :func:`read_hanyang_uwb` — a case folder of the Hanyang outdoor UWB dataset: one
  rostopic CSV export per anchor (``%time, field.stamp, field.id, field.x, field.y,
  field.z, field.distanceFromTag, field.rssi, field.rssi_fp``), ``trajectory.csv`` beside
  them the RTK ground truth.
* :func:`read_csv_log` — any delimited file with a column mapping.
* :func:`read_rosbag` — ROS 1 ``.bag`` files and ROS 2 bag folders (sqlite3/mcap) through the
  pure-Python ``rosbags`` library, topic and field names as options.
* :func:`read_hanyang_static` — a folder of ``<d>m.csv`` files recorded at known distances
  (RSSI/range samples for calibration).
* :func:`read_measurements` — dispatch on ``format``.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from .._validate import check_choice
from ..errors import ConfigError, MeasurementFormatError, bad_param
from ._deps import require
from .log import (
    MeasurementLog,
    _finish,
    _new_report,
    _parse_number,
    count_drop,
    log_from_table,
    read_log,
    read_table,
    value_problem,
)
from .timeunits import TIME_UNITS

__all__ = [
    "FORMATS",
    "TIME_UNITS",
    "read_measurements",
    "read_hanyang_uwb",
    "hanyang_anchor_files",
    "read_csv_log",
    "read_rosbag",
    "read_hanyang_static",
    "StaticSamples",
    "default_truth",
]

FORMATS = ("log", "hanyang-uwb", "csv", "rosbag")
_HANYANG_COLS = {"anchor_id": "field.id", "anchor_x_m": "field.x", "anchor_y_m": "field.y",
                 "anchor_z_m": "field.z", "range_m": "field.distanceFromTag",
                 "rssi_dbm": "field.rssi"}
_HANYANG_TIME = {"stamp": "field.stamp", "receive": "%time"}


def read_measurements(path, format: str = "log", **options) -> MeasurementLog:
    """Read measurements in one of :data:`FORMATS`; ``options`` go to the format's reader."""
    check_choice(format, FORMATS, "read_measurements", "format")
    if format == "log":
        return read_log(path, **options)
    if format == "hanyang-uwb":
        return read_hanyang_uwb(path, **options)
    if format == "csv":
        return read_csv_log(path, **options)
    return read_rosbag(path, **options)


# --------------------------------------------------------------------------- Hanyang UWB
def _scan_hanyang(folder) -> tuple[list[Path], dict[str, str]]:
    """The per-anchor rostopic exports of a case folder (a .csv whose header has
    ``field.distanceFromTag``), sorted by name, and the .csv files that are empty or
    unreadable (an anchor's lost export?) with that reason; other CSVs (the truth, the
    authors' results) are neither."""
    d = Path(folder)
    if not d.is_dir():
        if d.exists():
            raise MeasurementFormatError(f"{d}: --format hanyang-uwb expects a case folder "
                                         "(per-anchor CSV files and trajectory.csv), not a file")
        raise FileNotFoundError(f"No such case folder: '{d}'")
    anchors, skipped = [], {}
    for f in sorted(d.glob("*.csv")):
        try:
            with open(f, encoding="utf-8-sig") as fh:
                head = fh.readline()
                blank = not head.strip() and not fh.read().strip()
        except (OSError, UnicodeDecodeError):
            skipped[f.name] = "unreadable"
            continue
        if "field.distanceFromTag" in head:
            anchors.append(f)
        elif blank:
            skipped[f.name] = "empty"
    if not anchors:
        raise MeasurementFormatError(f"{d}: no per-anchor rostopic CSV export (a .csv whose "
                                     "header has field.distanceFromTag)")
    return anchors, skipped


def hanyang_anchor_files(folder) -> list[Path]:
    """The per-anchor rostopic exports of a Hanyang case folder (header has
    ``field.distanceFromTag``), sorted by name."""
    return _scan_hanyang(folder)[0]


def read_hanyang_uwb(folder, *, time: str = "stamp", target_id: str = "tag") -> MeasurementLog:
    """Read a Hanyang UWB case folder into one log (all anchors, merged in time).

    Parameters
    ----------
    folder : str or Path
        Case folder, e.g. ``dynamic/LOS_Trajectory_A_Case_1``.
    time : {"stamp", "receive"}
        ``field.stamp`` (the message's own stamp, default; the authors' real-time LS uses it)
        or ``%time`` (the recorder's receive time). Both are nanoseconds.
    target_id : str
        Name given to the tag.

    Returns
    -------
    MeasurementLog
        ``report`` adds ``anchor_files`` and the per-file counts.
    """
    check_choice(time, tuple(_HANYANG_TIME), "read_hanyang_uwb", "time")
    parts = []
    per_file = {}
    files, skipped = _scan_hanyang(folder)
    for f in files:
        tab = read_table(f, ",")
        cols = dict(_HANYANG_COLS, t_s=_HANYANG_TIME[time])
        lg = log_from_table(tab, cols, time_scale=1e-9, constants={"target_id": target_id})
        parts.append(lg)
        per_file[f.name] = {k: lg.report.get(k, 0) for k in (
            "rows", "skipped_blank", "skipped_short", "skipped_dropped", "sorted_rows",
            "merged_duplicates")}
        per_file[f.name]["dropped"] = dict(lg.report.get("dropped", {}))
    log = concat_logs(parts, source=str(folder))
    log.report["anchor_files"] = per_file
    if skipped:           # an anchor's lost export?: named, never passed over
        log.report["skipped_files"] = skipped
    log.report["extra_columns"] = sorted({c for p in parts for c in p.report["extra_columns"]})
    return log


def concat_logs(logs: list[MeasurementLog], source: str = "") -> MeasurementLog:
    """Merge several logs into one sorted log (counts summed; duplicates merged and counted)."""
    if not logs:
        raise bad_param("concat_logs", "logs", "at least one log", logs)
    rep = _new_report()
    rep["skipped_dropped"] = 0
    for lg in logs:
        for k in ("rows_read", "skipped_blank", "skipped_short", "blank_lines",
                  "skipped_dropped"):
            rep[k] += int(lg.report.get(k, 0))
        if lg.report.get("unterminated_last_line"):
            rep["unterminated_last_line"] = rep.get("unterminated_last_line", 0) + 1
        for k, v in lg.report.get("dropped", {}).items():
            rep["dropped"][k] = rep["dropped"].get(k, 0) + int(v)
        if lg.report.get("out_of_span"):
            rep["out_of_span"] = rep.get("out_of_span", 0) + int(lg.report["out_of_span"])
    within = sum(int(lg.report.get("merged_duplicates", 0)) for lg in logs)
    cat = [np.concatenate([getattr(lg, a) for lg in logs]) for a in
           ("t_s", "target_id", "anchor_id", "anchor_pos_m", "range_m", "rssi_dbm",
            "anchor_sigma_m")]
    origin = logs[0].origin
    out = _finish(*cat, origin, rep, source)
    out.report["merged_duplicates"] += within
    # rows out of order *within* a file; interleaving files is not "unsorted"
    out.report["sorted_rows"] = sum(int(lg.report.get("sorted_rows", 0)) for lg in logs)
    return out


def default_truth(folder) -> Path | None:
    """``trajectory.csv`` of a Hanyang case folder, if there."""
    p = Path(folder) / "trajectory.csv"
    return p if p.is_file() else None


# --------------------------------------------------------------------------- generic CSV
def read_csv_log(path, *, columns: dict | None = None, time_unit: str = "s",
                 delimiter: str | None = None, target_id: str | None = None,
                 anchor_id: str | None = None, origin=None) -> MeasurementLog:
    """Read any delimited file whose rows are messages, with a column mapping.

    Parameters
    ----------
    path : str or Path
    columns : dict, optional
        Log column (``t_s``, ``target_id``, ``anchor_id``, ``anchor_x_m``... or
        ``lat_deg``...) -> the file's column name or 0-based index. Unmapped log columns
        are looked up under their own names.
    time_unit : {"s", "ms", "us", "ns"}
        Unit of the time column.
    delimiter : str, optional
        One character (``"tab"`` for a tab); default sniffed from the header.
    target_id, anchor_id : str, optional
        Constant ids for files without such a column (one target, or one anchor per file).
    origin : (lat_deg, lon_deg, alt_m), optional
        ENU origin for geodetic anchors.
    """
    func = "read_csv_log"
    check_choice(time_unit, tuple(TIME_UNITS), func, "time_unit")
    if delimiter == "tab":
        delimiter = "\t"
    if delimiter is not None and len(delimiter) != 1:
        raise bad_param(func, "delimiter", "one character or 'tab'", delimiter, ConfigError)
    tab = read_table(path, delimiter)
    mapping = {}
    names = ("t_s", "target_id", "anchor_id", "anchor_x_m", "anchor_y_m", "anchor_z_m",
             "range_m", "rssi_dbm", "anchor_sigma_m", "lat_deg", "lon_deg", "alt_m")
    columns = dict(columns or {})
    unknown = set(columns) - set(names)
    if unknown:
        raise bad_param(func, "columns", f"keys among {list(names)}", sorted(unknown),
                        ConfigError)
    low = [h.lower() for h in tab.header]
    for c in names:
        if c in columns:
            mapping[c] = columns[c]
        elif c.lower() in low:
            mapping[c] = c
    consts = {}
    for k, v in (("target_id", target_id), ("anchor_id", anchor_id)):
        if v is not None:
            mapping.pop(k, None)
            consts[k] = v
    if "target_id" not in mapping and "target_id" not in consts:
        consts["target_id"] = "target"
    return log_from_table(tab, mapping, time_scale=TIME_UNITS[time_unit], constants=consts,
                          origin=origin)


# --------------------------------------------------------------------------- rosbag
def _get(msg, dotted: str):
    obj = msg
    for part in dotted.split("."):
        if not hasattr(obj, part):
            raise AttributeError(part)
        obj = getattr(obj, part)
    return obj


def _as_seconds(v, unit_scale: float) -> float:
    if hasattr(v, "sec"):
        ns = getattr(v, "nanosec", getattr(v, "nsec", 0))
        # integer nanoseconds, then seconds: the rounding of a rostopic CSV's ns column
        return float(int(v.sec) * 1_000_000_000 + int(ns)) * 1e-9
    return float(v) * unit_scale


#: ``--ros-distro`` names -> rosbags type stores
ROS_DISTROS = {"noetic": "ROS1_NOETIC", "dashing": "ROS2_DASHING", "eloquent": "ROS2_ELOQUENT",
               "foxy": "ROS2_FOXY", "galactic": "ROS2_GALACTIC", "humble": "ROS2_HUMBLE",
               "iron": "ROS2_IRON", "jazzy": "ROS2_JAZZY", "kilted": "ROS2_KILTED"}


def _bag_distro(p: Path) -> str | None:
    """The ROS distribution a bag names: ``ros_distro`` in a ROS 2 bag's metadata.yaml, else
    the sqlite3 storage's ``schema`` table (Humble writes it there); None when neither."""
    import sqlite3

    if not p.is_dir():
        return None
    meta = p / "metadata.yaml"
    if meta.is_file():
        m = re.search(r"^\s*ros_distro:\s*(\S+)", meta.read_text(errors="replace"), re.M)
        if m and m.group(1).strip("'\"").lower() in ROS_DISTROS:
            return m.group(1).strip("'\"").lower()
    for db in sorted(p.glob("*.db3")):
        try:
            con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
            try:
                row = con.execute("SELECT ros_distro FROM schema").fetchone()
            finally:
                con.close()
        except sqlite3.Error:
            continue
        if row and str(row[0]).lower() in ROS_DISTROS:
            return str(row[0]).lower()
    return None


def _msg_files(msg_paths, bag_names=None) -> list[Path]:
    """The ``.msg`` files given: files as named; of a folder, those whose message name a
    bag type has (all of them when the bag's types are not known)."""
    out = []
    for m in msg_paths or ():
        q = Path(m)
        if q.is_dir():
            out += [f for f in sorted(q.rglob("*.msg"))
                    if not bag_names or f.stem in bag_names]
        elif q.is_file():
            out.append(q)
        else:
            raise FileNotFoundError(f"No such .msg file or folder: '{q}' (--msg)")
    return out


def _typestore(p: Path, ros_distro, msg_paths, bag_types):
    """The type store for a bag: the named (or the bag's own) distro's, with the custom
    ``.msg`` files registered under the bag's type names (matched by message name)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    distro = (ros_distro or "").lower() or _bag_distro(p)
    if distro and distro not in ROS_DISTROS:
        raise bad_param("read_rosbag", "ros_distro", f"one of {', '.join(ROS_DISTROS)}",
                        ros_distro, ConfigError)
    by_name: dict = {}
    for t in bag_types:
        by_name.setdefault(t.rsplit("/", 1)[-1], []).append(t)
    files = _msg_files(msg_paths, set(by_name))
    if not distro and not files:
        return None, None
    store = get_typestore(Stores[ROS_DISTROS[distro or "humble"]])
    for f in files:
        names = by_name.get(f.stem) or [f"{f.parent.parent.name}/msg/{f.stem}"]
        for full in names:
            try:
                store.register(get_types_from_msg(f.read_text() + "\n", full))
            except Exception as exc:  # rosbags' parser raises its own error classes
                raise MeasurementFormatError(f"{f}: not a readable .msg file "
                                             f"({str(exc).splitlines()[0]})") from None
    return store, distro


def read_rosbag(path, *, topics=None, time_field: str = "stamp", id_field: str = "id",
                position_fields=("x", "y", "z"), range_field: str | None = "distanceFromTag",
                rssi_field: str | None = "rssi", target_id: str = "tag",
                time_unit: str = "s", ros_distro: str | None = None,
                msg_paths=()) -> MeasurementLog:
    """Read anchor messages from a ROS 1 bag or ROS 2 bag folder (``rosbags``, no ROS).

    Parameters
    ----------
    path : str or Path
        A ``.bag`` file (ROS 1) or a ROS 2 bag folder (``metadata.yaml`` + db3/mcap).
    topics : sequence of str, optional
        Topics to read (default: every topic whose message has ``range_field`` or
        ``rssi_field``).
    time_field : str
        Dotted field with the message time (a ``Time`` or a number in ``time_unit``);
        ``"bag"`` takes the bag's receive time.
    id_field : str
        Dotted field with the anchor id; ``""`` uses the topic name.
    position_fields : 3 dotted field names
        Broadcast anchor position (m).
    range_field, rssi_field : str or None
        Range (m) and RSSI (dBm) fields; None when the message has none.
    target_id : str
    time_unit : {"s", "ms", "us", "ns"}
        Unit of a numeric ``time_field``.
    ros_distro : str, optional
        For a bag that stores no message definitions (a Humble recorder's): the type store
        of this distribution (:data:`ROS_DISTROS`); default the one the bag names.
    msg_paths : sequence of paths
        Custom messages' ``.msg`` files or folders of them, registered under the bag's type
        name of the same message name (``Anchor.msg`` -> ``localizer_dwm1001/msg/Anchor``).

    Raises
    ------
    MeasurementFormatError
        Unreadable bag, unknown topic, a field missing from a message, NaN/inf values.
    """
    func = "read_rosbag"
    check_choice(time_unit, tuple(TIME_UNITS), func, "time_unit")
    if len(position_fields) != 3:
        raise bad_param(func, "position_fields", "3 field names", position_fields, ConfigError)
    hl = require("rosbags.highlevel", "ROS bags")
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"No such bag: '{p}'")
    rows = {k: [] for k in ("t", "anc", "x", "y", "z", "r", "s")}
    bag_types = _bag_types(p)
    store, distro = _typestore(p, ros_distro, msg_paths, bag_types)
    try:
        reader = hl.AnyReader([p], default_typestore=store)
        reader.open()
    except Exception as exc:  # rosbags raises several reader-specific classes
        text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        if "type definitions" in text or "default_typestore" in text:
            raise ConfigError(f"{p}: the bag stores no message definitions and does not name "
                              f"its ROS distribution: give --ros-distro "
                              f"{'|'.join(ROS_DISTROS)} (and --msg for custom messages)") \
                from None
        raise MeasurementFormatError(f"{p}: not a readable ROS bag ({text})") from None
    try:
        conns = list(reader.connections)
        if topics:
            known = {c.topic for c in conns}
            missing = [t for t in topics if t not in known]
            if missing:
                raise MeasurementFormatError(f"{p}: no topic {', '.join(missing)} (topics: "
                                             f"{', '.join(sorted(known))})")
            conns = [c for c in conns if c.topic in topics]
        unknown = sorted({c.msgtype for c in conns
                          if c.msgtype not in reader.typestore.fielddefs})
        if unknown:
            raise ConfigError(f"{p}: message type {', '.join(unknown)} is not known: give its "
                              f".msg file with --msg"
                              + ("" if distro or ros_distro else
                                 " (and the bag's distribution with --ros-distro)"))
        n_msgs = 0
        n_skipped = 0
        dropped: dict = {}
        skipped_topics = set()
        for conn, stamp_ns, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            fields_ok = any(f and _has(msg, f) for f in (range_field, rssi_field))
            if not fields_ok:
                if topics:
                    raise MeasurementFormatError(
                        f"{p}: topic {conn.topic} ({conn.msgtype}) has no field "
                        f"{range_field!r} or {rssi_field!r}")
                skipped_topics.add(conn.topic)
                continue
            n_msgs += 1
            where = f"{p}: topic {conn.topic}, message {n_msgs}"
            try:
                t = stamp_ns * 1e-9 if time_field == "bag" else \
                    _as_seconds(_get(msg, time_field), TIME_UNITS[time_unit])
                anc = conn.topic if not id_field else str(_get(msg, id_field))
                xyz = [float(_get(msg, f)) for f in position_fields]
                r = float(_get(msg, range_field)) if range_field and _has(msg, range_field) \
                    else np.nan
                s = float(_get(msg, rssi_field)) if rssi_field and _has(msg, rssi_field) \
                    else np.nan
            except AttributeError as exc:
                raise MeasurementFormatError(f"{where} ({conn.msgtype}): no field "
                                             f"{exc.args[0]!r}") from None
            rep_b = {"dropped": dropped}
            if not np.isfinite(t) or not all(np.isfinite(xyz)):
                for name, v in (("t_s", t), ("anchor_x_m", xyz[0]), ("anchor_y_m", xyz[1]),
                                ("anchor_z_m", xyz[2])):
                    if not np.isfinite(v):
                        count_drop(rep_b, "non-finite", name)
                n_skipped += 1
                continue
            has_r = bool(range_field) and _has(msg, range_field)
            has_s = bool(rssi_field) and _has(msg, rssi_field)
            why = value_problem("range_m", r) if has_r else None
            if why is not None:
                count_drop(rep_b, why, "range_m")
                r = np.nan
            why = value_problem("rssi_dbm", s) if has_s else None
            if why is not None:
                count_drop(rep_b, why, "rssi_dbm")
                s = np.nan
            if not (np.isfinite(r) or np.isfinite(s)):
                n_skipped += 1
                continue
            for k, v in zip(rows, (t, anc, *xyz, r, s)):
                rows[k].append(v)
    finally:
        reader.close()
    if not rows["t"]:
        raise MeasurementFormatError(f"{p}: no anchor messages (fields {range_field!r}/"
                                     f"{rssi_field!r}) on topics "
                                     f"{', '.join(sorted(c.topic for c in conns)) or 'none'}")
    n = len(rows["t"])
    rep = _new_report()
    rep["rows_read"] = n + n_skipped
    rep["skipped_dropped"] = n_skipped
    rep["dropped"] = dropped
    rep["skipped_topics"] = sorted(skipped_topics)
    return _finish(np.asarray(rows["t"], float), np.full(n, target_id).astype(str),
                   np.asarray(rows["anc"], dtype=str),
                   np.column_stack([rows["x"], rows["y"], rows["z"]]).astype(float),
                   np.asarray(rows["r"], float), np.asarray(rows["s"], float),
                   np.full(n, np.nan), None, rep, str(p))


def _bag_types(p: Path) -> list[str]:
    """Message type names a ROS 2 bag folder's metadata.yaml lists (none for ROS 1)."""
    meta = p / "metadata.yaml" if p.is_dir() else None
    if meta is None or not meta.is_file():
        return []
    return re.findall(r"^\s*type:\s*(\S+/\S+)\s*$", meta.read_text(errors="replace"), re.M)


def _has(msg, dotted: str) -> bool:
    try:
        _get(msg, dotted)
        return True
    except AttributeError:
        return False


# --------------------------------------------------------------------------- static
class StaticSamples:
    """Samples recorded at known distances (one file per distance).

    Attributes
    ----------
    distance_m : ndarray (K,)  true distance of each sample
    values : dict name -> ndarray (K,)  the sampled columns (NaN where a cell was blank)
    report : dict  per-file and total counts (rows, skipped_blank, skipped_short)
    source : str
    """

    def __init__(self, distance_m, values, report, source):
        self.distance_m = distance_m
        self.values = values
        self.report = report
        self.source = source

    def __len__(self) -> int:
        return int(self.distance_m.size)


def _static_kind(column: str) -> str:
    """The log quantity a static-set column holds, for its value limits."""
    low = column.lower()
    if "rssi" in low or "dbm" in low:
        return "rssi_dbm"
    if "dist" in low or "range" in low:
        return "range_m"
    return column


_DIST_NAME = re.compile(r"^(\d+(?:\.\d+)?)m$")


def read_hanyang_static(folder, columns=("RSSI(dBm)", "Distance")) -> StaticSamples:
    """Read a folder of ``<d>m.csv`` files (true distance d metres from each name).

    Parameters
    ----------
    folder : str or Path
    columns : sequence of str
        Columns to read from every file (exact header names; ``#`` and parentheses are part
        of names). A sample whose cell is blank is NaN in that column and counted.

    Returns
    -------
    StaticSamples
    """
    d = Path(folder)
    if not d.is_dir():
        raise FileNotFoundError(f"No such folder: '{d}'") if not d.exists() else \
            MeasurementFormatError(f"{d}: --format hanyang-static expects a folder of "
                                   "<d>m.csv files")
    files = []
    for f in d.glob("*.csv"):
        m = _DIST_NAME.match(f.stem)
        if m:
            files.append((float(m.group(1)), f))
    if not files:
        raise MeasurementFormatError(f"{d}: no <d>m.csv files (e.g. 10m.csv)")
    files.sort()
    dist, vals = [], {c: [] for c in columns}
    per_file = {}
    tot = {"rows": 0, "skipped_short": 0, "blank_cells": {c: 0 for c in columns},
           "blank_lines": 0, "nul_lines": 0, "dropped": {}}
    for dm, f in files:
        tab = read_table(f, ",")
        idx = {}
        for c in columns:
            if c not in tab.header:
                raise MeasurementFormatError(f"{f}: no column {c!r} (header: "
                                             f"{', '.join(tab.header)})")
            idx[c] = tab.header.index(c)
        frep: dict = {"dropped": {}}
        for fields, line in zip(tab.rows, tab.line_no):
            for c in columns:
                tok = fields[idx[c]]
                if tok.strip():
                    v = _parse_number(tok, str(f), line, c)
                    why = value_problem(_static_kind(c), v)
                    if why is not None:      # a lost signal (-inf dBm): dropped, counted
                        count_drop(frep, why, c)
                        count_drop(tot, why, c)
                        v = np.nan
                    vals[c].append(v)
                else:
                    vals[c].append(np.nan)
                    tot["blank_cells"][c] += 1
            dist.append(dm)
        per_file[f.name] = {"distance_m": dm, "rows": len(tab.rows),
                            "skipped_short": tab.report["skipped_short"],
                            "dropped": frep["dropped"]}
        tot["rows"] += len(tab.rows)
        tot["skipped_short"] += tab.report["skipped_short"]
        tot["blank_lines"] += tab.report["blank_lines"]
        tot["nul_lines"] += tab.report.get("nul_lines", 0)
    rep = dict(tot, files=per_file)
    return StaticSamples(np.asarray(dist), {c: np.asarray(v, float) for c, v in vals.items()},
                         rep, str(d))
