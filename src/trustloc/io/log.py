"""The measurement log: container, delimited-table parsing with counted rules, CSV/Parquet I/O.

See :mod:`trustloc.io` for the format. The parsing helpers here are shared by every reader
(``log``, ``csv``, ``hanyang-uwb``, ``hanyang-static``), so that each applies the same rules
for blank cells, summary lines, NaN literals, unsorted and duplicate rows.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import MeasurementFormatError, bad_param
from . import FORMAT_VERSION, GEODETIC_COLUMNS, LOG_COLUMNS
from ._deps import require
from .outputs import csv_cell, csv_uncell

__all__ = [
    "MeasurementLog",
    "VALUE_LIMITS",
    "value_problem",
    "count_drop",
    "drops_summary",
    "reader_summary",
    "Table",
    "read_table",
    "log_from_table",
    "read_log",
    "write_log",
    "enu_from_geodetic",
]

META_PREFIX = "#trustloc-log"
_REQUIRED = ("t_s", "target_id", "anchor_id")
_XYZ = ("anchor_x_m", "anchor_y_m", "anchor_z_m")
_STRING = ("target_id", "anchor_id")
# a range may be negative (additive noise, offset-corrected UWB; issue 14): only σ_p may not
_NONNEG = ("anchor_sigma_m",)


def _new_report() -> dict:
    return {"rows_read": 0, "rows": 0, "skipped_blank": 0, "skipped_short": 0,
            "blank_lines": 0, "sorted_rows": 0, "merged_duplicates": 0, "extra_columns": [],
            "dropped": {}}


#: plausible values of the measured quantities; a value outside is "implausible" and
#: dropped (a lost-signal RSSI sentinel such as -999 dBm, a range of 1e9 m from a radio that
#: reports "no range" that way). Negative ranges down to -5 m stay (offset-corrected UWB).
#: Coordinates: latitude in [-90, 90], longitude in [-180, 180], Cartesian positions and
#: heights within 1e9 m (2.6 times the Moon's distance; their squares would overflow the
#: solvers) — a latitude of 91 used to give positions beyond 1e6 m with status OK. σ_p is
#: bounded the same way: its square enters every weight.
VALUE_LIMITS = {"range_m": (-5.0, 1e4), "rssi_dbm": (-200.0, 30.0),
                "anchor_sigma_m": (0.0, 1e9), "lat_deg": (-90.0, 90.0),
                "lon_deg": (-180.0, 180.0), "alt_m": (-1e9, 1e9),
                "anchor_x_m": (-1e9, 1e9), "anchor_y_m": (-1e9, 1e9),
                "anchor_z_m": (-1e9, 1e9)}


def value_problem(name: str, v: float) -> str | None:
    """Why a parsed value of log column ``name`` is dropped (``"non-finite"``,
    ``"implausible"``), or None when it is kept. Columns without limits only need to be
    finite."""
    if not math.isfinite(v):
        return "non-finite"
    lo, hi = VALUE_LIMITS.get(name, (-math.inf, math.inf))
    if not lo <= v <= hi:
        return "implausible"
    return None


def count_drop(report: dict, reason: str, column: str, n: int = 1) -> None:
    """Count ``n`` dropped values of ``column`` for ``reason`` in ``report["dropped"]``
    (keys ``"<reason> <column>"``, the words of the summary line)."""
    d = report.setdefault("dropped", {})
    key = f"{reason} {column}"
    d[key] = int(d.get(key, 0)) + int(n)


def drops_summary(report: dict) -> str:
    """``"dropped 3 non-finite rssi_dbm, 1 implausible range_m"``, or ``""`` when nothing was
    dropped (the reader counts of a summary line)."""
    d = {k: v for k, v in (report.get("dropped") or {}).items() if v}
    if not d:
        return ""
    return "dropped " + ", ".join(f"{v} {k}" for k, v in sorted(d.items()))


@dataclass(frozen=True, eq=False)
class MeasurementLog:
    """Messages received by targets from anchors, one row each, sorted by time.

    Attributes
    ----------
    t_s : ndarray (M,)
        Receive times, seconds on the recording's clock (non-decreasing).
    target_id, anchor_id : ndarray of str (M,)
    anchor_pos_m : ndarray (M, 3)
        Broadcast anchor positions, m (local frame; ENU when converted from geodetic).
    range_m, rssi_dbm, anchor_sigma_m : ndarray (M,)
        Measured range (m), RSSI (dBm), claimed position std (m); NaN marks "absent in this
        row" (the readers never let a NaN from the file through).
    origin : dict or None
        ENU origin ``{"lat_deg", "lon_deg", "alt_m"}`` when the anchors were geodetic.
    report : dict
        What the reader did: ``rows_read``, ``rows``, ``skipped_blank``, ``skipped_short``,
        ``blank_lines``, ``sorted_rows``, ``merged_duplicates``, ``extra_columns`` and any
        reader-specific counts.
    source : str
        Where the log came from.
    """

    t_s: np.ndarray
    target_id: np.ndarray
    anchor_id: np.ndarray
    anchor_pos_m: np.ndarray
    range_m: np.ndarray
    rssi_dbm: np.ndarray
    anchor_sigma_m: np.ndarray
    origin: dict | None = None
    report: dict = field(default_factory=dict)
    source: str = ""

    def __len__(self) -> int:
        return int(self.t_s.shape[0])

    def __repr__(self) -> str:
        return (f"MeasurementLog({len(self)} rows, targets={self.targets()}, "
                f"anchors={self.anchors()}, source={self.source!r})")

    @property
    def has_range(self) -> bool:
        """True when some row carries a range."""
        return bool(np.isfinite(self.range_m).any())

    @property
    def has_rssi(self) -> bool:
        """True when some row carries an RSSI."""
        return bool(np.isfinite(self.rssi_dbm).any())

    @property
    def duration_s(self) -> float:
        """Time from the first to the last row (s)."""
        return float(self.t_s[-1] - self.t_s[0]) if len(self) else 0.0

    def targets(self) -> list[str]:
        """Distinct target ids in order of first appearance."""
        return _first_appearance(self.target_id)[0]

    def anchors(self) -> list[str]:
        """Distinct anchor ids in order of first appearance."""
        return _first_appearance(self.anchor_id)[0]

    def anchor_codes(self) -> tuple[list[str], np.ndarray]:
        """``(anchors(), index)``: the distinct anchor ids in order of first appearance and,
        for every row, the position of its anchor in that list (int64), without a Python
        object per row."""
        return _first_appearance(self.anchor_id)

    def subset(self, rows) -> MeasurementLog:
        """The log restricted to ``rows`` (a boolean mask or indices; order kept)."""
        idx = np.asarray(rows)
        return MeasurementLog(self.t_s[idx], self.target_id[idx], self.anchor_id[idx],
                              self.anchor_pos_m[idx], self.range_m[idx], self.rssi_dbm[idx],
                              self.anchor_sigma_m[idx], self.origin, dict(self.report),
                              self.source)

    def replace(self, **arrays) -> MeasurementLog:
        """A copy with some arrays replaced (same length), e.g. falsified anchor positions."""
        kw = {k: getattr(self, k) for k in ("t_s", "target_id", "anchor_id", "anchor_pos_m",
                                            "range_m", "rssi_dbm", "anchor_sigma_m")}
        for k, v in arrays.items():
            if k not in kw:
                raise bad_param("MeasurementLog.replace", k, f"one of {sorted(kw)}", k)
            v = np.asarray(v)
            if v.shape[:1] != (len(self),):
                raise bad_param("MeasurementLog.replace", k, f"an array of {len(self)} rows",
                                f"shape {v.shape}")
            kw[k] = v
        return MeasurementLog(**kw, origin=self.origin, report=dict(self.report),
                              source=self.source)

    def for_target(self, target_id: str) -> MeasurementLog:
        """Rows received by one target (the same arrays, not a copy, when every row is)."""
        targets = self.targets()
        if target_id not in targets:
            raise bad_param("MeasurementLog.for_target", "target_id",
                            f"one of {targets}", target_id)
        if len(targets) == 1:
            return MeasurementLog(self.t_s, self.target_id, self.anchor_id, self.anchor_pos_m,
                                  self.range_m, self.rssi_dbm, self.anchor_sigma_m,
                                  self.origin, dict(self.report), self.source)
        return self.subset(self.target_id == target_id)


def _first_appearance(ids: np.ndarray) -> tuple[list[str], np.ndarray]:
    """Distinct values of ``ids`` in order of first appearance, and each row's index."""
    ids = np.asarray(ids)
    if ids.size == 0:
        return [], np.zeros(0, np.int64)
    uniq, first, inv = np.unique(ids, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")
    rank = np.empty(order.size, np.int64)
    rank[order] = np.arange(order.size)
    return [str(x) for x in uniq[order]], rank[inv.reshape(-1)]


# --------------------------------------------------------------------------- tables
@dataclass
class Table:
    """A delimited file read verbatim: header, data rows with their 1-based line numbers."""

    path: str
    header: list[str]
    rows: list[list[str]]
    line_no: list[int]
    meta: dict
    report: dict


def read_table(path, delimiter: str | None = ",") -> Table:
    """Read a delimited text file: first non-blank line the header, the rest data rows.

    Blank lines are skipped and counted; rows with fewer fields than the header (trailing
    summary lines) are skipped and counted; a row with more fields than the header raises
    unless the extra fields are blank (trailing delimiters). A first line starting with
    ``#trustloc-log`` carries the log's JSON metadata.

    Parameters
    ----------
    path : str or Path
    delimiter : str or None
        One character; None sniffs ``,`` ``;`` tab ``|`` from the header line.
    """
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"No such measurement file: '{p}'")
    try:
        raw = p.read_bytes()
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise MeasurementFormatError(f"{p}: line {line}: not a text file ({exc.reason} at "
                                     f"byte {exc.start})") from None
    except OSError as exc:
        raise MeasurementFormatError(f"{p}: cannot read: {exc.strerror or exc}") from None
    lines = text.splitlines()
    report = _new_report()
    meta: dict = {}
    i = 0
    while i < len(lines) and not lines[i].strip():
        i += 1
    if i < len(lines) and lines[i].startswith(META_PREFIX):
        meta = parse_meta(lines[i][len(META_PREFIX):].strip() or "{}", f"{p}: line {i + 1}")
        i += 1
        while i < len(lines) and not lines[i].strip():
            i += 1
    if i >= len(lines):
        raise MeasurementFormatError(f"{p}: empty file (no header line)")
    if delimiter is None:
        counts = {d: lines[i].count(d) for d in (",", ";", "\t", "|")}
        delimiter = max(counts, key=counts.get)
        if counts[delimiter] == 0:
            raise MeasurementFormatError(f"{p}: line {i + 1}: cannot tell the delimiter of "
                                         "the header; give it (--delimiter)")
    header_line = i + 1
    body = lines[i:]
    for k, ln in enumerate(body):
        if "\x00" in ln:               # NUL padding of a truncated recording
            if ln.replace("\x00", "").strip():
                raise MeasurementFormatError(f"{p}: line {header_line + k}: NUL bytes "
                                             "inside a data line")
            body[k] = ""
            report["nul_lines"] = report.get("nul_lines", 0) + 1
    header = [h.strip() for h in _split_line(body[0], delimiter, p, header_line)]
    rows, nums = [], []
    width = len(header)
    for k, ln in enumerate(body[1:], start=header_line + 1):
        fields = _split_line(ln, delimiter, p, k) if ln else []
        if not fields or all(not f.strip() for f in fields):
            report["blank_lines"] += 1
            continue
        if len(fields) < width:
            report["skipped_short"] += 1
            continue
        if len(fields) > width:
            if any(f.strip() for f in fields[width:]):
                raise MeasurementFormatError(
                    f"{p}: line {k}: {len(fields)} fields, but the header (line "
                    f"{header_line}) has {width}")
            fields = fields[:width]
        rows.append(fields)
        nums.append(k)
    report["rows_read"] = len(rows) + report["skipped_short"]
    if rows and not text.endswith(("\n", "\r")):
        report["unterminated_last_line"] = 1     # kept, and said: a recording cut mid-row?
    return Table(str(p), header, rows, nums, meta, report)


#: the longest field a log line may hold (a measurement cell is a few dozen characters)
MAX_FIELD_CHARS = 4096


def _split_line(line: str, delimiter: str, path, line_no: int) -> list[str]:
    """The fields of one physical line. Quotes are CSV quoting, checked per line: a field
    that opens a quote and does not close it on its line is an error naming the line (it
    never swallows the lines after it)."""
    if '"' not in line:
        fields = line.split(delimiter)
    else:
        try:
            fields = next(csv.reader([line], delimiter=delimiter, strict=True))
        except csv.Error as exc:
            raise MeasurementFormatError(f"{path}: line {line_no}: unbalanced or misplaced "
                                         f"quote ({exc})") from None
        except StopIteration:   # pragma: no cover - a non-empty line gives a row
            fields = []
    if len(line) > MAX_FIELD_CHARS and any(len(f) > MAX_FIELD_CHARS for f in fields):
        n = max(len(f) for f in fields)
        raise MeasurementFormatError(f"{path}: line {line_no}: a field of {n} characters (the "
                                     f"limit is {MAX_FIELD_CHARS}); not a measurement cell")
    return fields


def parse_meta(text: str, where: str) -> dict:
    """The JSON of a ``#trustloc-log`` line (or Parquet metadata), checked: an object whose
    ``origin``, if any, is ``{"lat_deg", "lon_deg", "alt_m"}`` of finite numbers in range.
    ``where`` (file and line) starts the one-line error."""
    try:
        meta = json.loads(text)
    except (ValueError, RecursionError) as exc:   # JSONDecodeError, bad UTF-8, deep nesting
        raise MeasurementFormatError(f"{where}: bad {META_PREFIX} metadata "
                                     f"({getattr(exc, 'msg', type(exc).__name__)})") from None
    if not isinstance(meta, dict):
        raise MeasurementFormatError(f"{where}: {META_PREFIX} metadata must be a JSON object. "
                                     f"Got {type(meta).__name__} {_short(meta)} instead.")
    o = meta.get("origin")
    if o is not None:
        meta["origin"] = check_origin(o, f"{where}: {META_PREFIX} metadata 'origin'")
    return meta


def _short(v) -> str:
    r = repr(v)
    return r if len(r) <= 60 else r[:57] + "..."


def check_origin(o, what: str) -> dict:
    """An ENU origin ``{"lat_deg", "lon_deg", "alt_m"}`` (or a 3-sequence) of finite numbers
    with latitude in [-90, 90] and longitude in [-180, 180]; a one-line error otherwise."""
    keys = ("lat_deg", "lon_deg", "alt_m")
    if isinstance(o, dict):
        vals = [o.get(k) for k in keys]
    elif isinstance(o, (list, tuple)) and len(o) == 3:
        vals = list(o)
    else:
        raise MeasurementFormatError(f"{what} must be an object with keys {list(keys)}. "
                                     f"Got {_short(o)} instead.")
    for k, v in zip(keys, vals):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise MeasurementFormatError(f"{what} must have a finite number under {k!r}. "
                                         f"Got {_short(v)} instead.")
    lat, lon, alt = (float(v) for v in vals)
    if not (-90 <= lat <= 90 and -180 <= lon <= 180 and abs(alt) <= MAX_ABS_M):
        raise MeasurementFormatError(f"{what} must have lat_deg in [-90, 90], lon_deg in "
                                     f"[-180, 180] and |alt_m| <= {MAX_ABS_M:g}. Got "
                                     f"({lat!r}, {lon!r}, {alt!r}) instead.")
    return {"lat_deg": lat, "lon_deg": lon, "alt_m": alt}


#: the largest height of a geodetic origin (m), as for the coordinates of VALUE_LIMITS
MAX_ABS_M = 1e9


def reader_summary(report: dict) -> str:
    """One line of reader counts: ``"2460 rows read; skipped 2 short rows; merged 19
    duplicates; dropped 3 non-finite rssi_dbm"`` (only the counts that are not zero)."""
    parts = [f"{int(report.get('rows_read', report.get('rows', 0)))} rows read"]
    skips = [(report.get("skipped_blank", 0), "with a blank required cell"),
             (report.get("skipped_short", 0), "short rows"),
             (report.get("skipped_dropped", 0), "rows left without a usable value"),
             (report.get("nul_lines", 0), "NUL lines")]
    sk = [f"{int(n)} {w}" for n, w in skips if n]
    if sk:
        parts.append("skipped " + ", ".join(sk))
    if report.get("merged_duplicates"):
        parts.append(f"merged {int(report['merged_duplicates'])} duplicates")
    if report.get("sorted_rows"):
        parts.append(f"sorted {int(report['sorted_rows'])} rows")
    if report.get("skipped_files"):
        parts.append("skipped " + ", ".join(f"{n} ({why})" for n, why in
                                            sorted(report["skipped_files"].items())))
    if report.get("unterminated_last_line"):
        n = int(report["unterminated_last_line"])
        parts.append(f"kept {n} last line{'s' if n > 1 else ''} without a line end (a "
                     f"recording cut mid-row? check its last values)")
    d = drops_summary(report)
    if d:
        parts.append(d)
    return "; ".join(parts)


def _parse_number(tok: str, path: str, line: int, name: str) -> float:
    """A number as written (NaN and ±inf included); text that is not a number raises."""
    try:
        return float(tok)
    except ValueError:
        raise MeasurementFormatError(f"{path}: line {line}, column {name!r}: {tok.strip()!r} "
                                     "is not a number") from None


def _parse_float(tok: str, path: str, line: int, name: str) -> float:
    """A finite number; anything else raises (for fields that have no lost-value policy)."""
    v = _parse_number(tok, path, line, name)
    if not math.isfinite(v):
        raise MeasurementFormatError(f"{path}: line {line}, column {name!r}: non-finite value "
                                     f"{tok.strip()!r}")
    return v


def _col(table: Table, spec, what: str) -> int:
    """Index of a column given by exact name, case-insensitive name or 0-based index."""
    if isinstance(spec, int):
        if not 0 <= spec < len(table.header):
            raise MeasurementFormatError(f"{table.path}: column index {spec} for {what} is "
                                         f"outside the header's {len(table.header)} columns")
        return spec
    if spec in table.header:
        return table.header.index(spec)
    low = [h.lower() for h in table.header]
    if str(spec).lower() in low:
        return low.index(str(spec).lower())
    if str(spec).isdigit():
        return _col(table, int(spec), what)
    raise MeasurementFormatError(f"{table.path}: no column {spec!r} for {what} (header: "
                                 f"{', '.join(table.header)})")


def log_from_table(table: Table, columns: dict | None = None, *, time_scale: float = 1.0,
                   constants: dict | None = None, origin=None,
                   required_any=("range_m", "rssi_dbm")) -> MeasurementLog:
    """Build a :class:`MeasurementLog` from a :class:`Table` and a column mapping.

    Parameters
    ----------
    table : Table
    columns : dict, optional
        Log column -> source column (name or index). Default: every log column under its own
        name (and the geodetic names), the log format itself.
    time_scale : float
        Multiplies the time column to give seconds (1e-9 for nanoseconds).
    constants : dict, optional
        Values for log columns the file lacks (e.g. ``{"target_id": "tag"}``).
    origin : sequence (lat_deg, lon_deg, alt_m), optional
        ENU origin for geodetic anchors (default the first row's anchor, or the file's
        recorded origin).
    required_any : tuple
        At least one of these columns must be mapped.
    """
    p = table.path
    constants = dict(constants or {})
    if columns is None:
        columns = {c: c for c in LOG_COLUMNS + GEODETIC_COLUMNS if c in table.header}
    idx = {k: _col(table, v, k) for k, v in columns.items() if v is not None}
    geodetic = not any(c in idx for c in _XYZ) and any(c in idx for c in GEODETIC_COLUMNS)
    need = list(_REQUIRED) + list(GEODETIC_COLUMNS if geodetic else _XYZ)
    missing = [c for c in need if c not in idx and c not in constants]
    if missing:
        raise MeasurementFormatError(f"{p}: missing required column(s) {', '.join(missing)} "
                                     f"(header: {', '.join(table.header)})")
    if not any(c in idx for c in required_any):
        raise MeasurementFormatError(f"{p}: needs a {' or '.join(required_any)} column "
                                     f"(header: {', '.join(table.header)})")
    report = dict(table.report)
    used = set(idx.values())
    report["extra_columns"] = [h for j, h in enumerate(table.header) if j not in used]
    numeric = [c for c in idx if c not in _STRING]
    req_num = [c for c in need if c in idx and c not in _STRING]
    req_str = [c for c in _STRING if c in idx]
    opt_meas = [c for c in ("range_m", "rssi_dbm") if c in idx]
    cols = {c: [] for c in idx}
    lines = []
    for fields, line in zip(table.rows, table.line_no):
        if any(not fields[idx[c]].strip() for c in req_num + req_str) or (
                opt_meas and all(not fields[idx[c]].strip() for c in opt_meas)):
            report["skipped_blank"] += 1
            continue
        vals = {}
        lost = None
        for c in numeric:
            tok = fields[idx[c]]
            if not tok.strip():
                vals[c] = math.nan                  # optional and blank: absent
                continue
            v = _parse_number(tok, p, line, table.header[idx[c]])
            why = value_problem(c, v)
            if why is not None:
                count_drop(report, why, c)
                if c in req_num:                    # no time/position: the row is unusable
                    lost = c
                v = math.nan
            vals[c] = v
        if lost is None and opt_meas and all(not math.isfinite(vals[c]) for c in opt_meas):
            lost = "measurement"
        if lost is not None:
            report["skipped_dropped"] = report.get("skipped_dropped", 0) + 1
            continue
        for c in req_str:   # ids as written by csv_cell (spreadsheet-safe) read back
            cols[c].append(csv_uncell(fields[idx[c]].strip()))
        for c in numeric:
            cols[c].append(vals[c])
        lines.append(line)
    n = len(lines)
    if n == 0:
        dr = drops_summary(report)
        raise MeasurementFormatError(f"{p}: no data rows (after skipping "
                                     f"{report['skipped_blank']} with blank cells and "
                                     f"{report['skipped_short']} short rows"
                                     + (f"; {dr}" if dr else "") + ")")

    return _assemble(cols, n, constants, geodetic, table.meta, origin, time_scale, report, p)


def _assemble(cols: dict, n: int, constants: dict, geodetic: bool, meta: dict, origin,
              time_scale: float, report: dict, p) -> MeasurementLog:
    """The log from parsed columns (lists or arrays): times scaled, geodetic anchors to ENU,
    then :func:`_finish` (shared by the standard reader and the pyarrow one)."""

    def num(c):
        if c in cols:
            return np.asarray(cols[c], dtype=np.float64)
        if c in constants:
            return np.full(n, float(constants[c]))
        return np.full(n, np.nan)

    def text(c):
        if c in cols:
            return np.asarray(cols[c], dtype=str)
        return np.full(n, str(constants[c]), dtype=object).astype(str)

    t = num("t_s")
    if time_scale != 1.0:
        t = t * time_scale
    rec_origin = None
    if geodetic:
        lat, lon, alt = num("lat_deg"), num("lon_deg"), num("alt_m")
        if origin is None and meta.get("origin"):
            o = check_origin(meta["origin"], f"{p}: metadata 'origin'")
            origin = (o["lat_deg"], o["lon_deg"], o["alt_m"])
        if origin is None:
            origin = (lat[0], lon[0], alt[0])
        o = check_origin(tuple(origin), "the 'origin' parameter of log_from_table")
        origin = (o["lat_deg"], o["lon_deg"], o["alt_m"])
        pos = enu_from_geodetic(lat, lon, alt, origin)
        rec_origin = {"lat_deg": float(origin[0]), "lon_deg": float(origin[1]),
                      "alt_m": float(origin[2])}
    elif "_pos" in cols:               # the (n, 3) positions of the pyarrow reader
        pos = cols.pop("_pos")
        o = meta.get("origin")
        rec_origin = dict(o) if o else None
    else:
        pos = np.empty((n, 3))
        for j, c in enumerate(_XYZ):
            pos[:, j] = num(c)
            cols.pop(c, None)          # the column's memory goes as soon as it is copied
        o = meta.get("origin")
        rec_origin = dict(o) if o else None
    return _finish(t, text("target_id"), text("anchor_id"), pos, num("range_m"),
                   num("rssi_dbm"), num("anchor_sigma_m"), rec_origin, report, p)


#: a stamp is out of the log's span when it lies more than this many interquartile ranges
#: (at least :data:`SPAN_FENCE_MIN_S`) beyond the quartiles of the log's stamps ...
SPAN_FENCE_IQR = 10.0
SPAN_FENCE_MIN_S = 3600.0
#: ... and such stamps are few: at most this share of the rows (else they are data, kept)
SPAN_OUTLIER_SHARE = 0.01


def out_of_span(t: np.ndarray) -> np.ndarray:
    """Mask of time stamps far outside the span of the others (a clock glitch: one row
    stamped in 2106, or at -1e308 s).

    A stamp is out of span when it lies more than ``SPAN_FENCE_IQR`` interquartile ranges
    (at least ``SPAN_FENCE_MIN_S`` seconds) below the first or above the third quartile of
    all the stamps, and such stamps are at most ``SPAN_OUTLIER_SHARE`` of the rows (at least
    one); otherwise nothing is out of span (a long pause between two sessions is data).
    """
    t = np.asarray(t, float)
    if t.size < 3:
        return np.zeros(t.size, bool)
    q1, q3 = np.quantile(t, [0.25, 0.75])
    w = max(SPAN_FENCE_IQR * (q3 - q1), SPAN_FENCE_MIN_S)
    bad = (t < q1 - w) | (t > q3 + w)
    n = int(bad.sum())
    if n == 0 or n > max(1, int(SPAN_OUTLIER_SHARE * t.size)):
        return np.zeros(t.size, bool)
    return bad


def _safe_mean(vals: np.ndarray, axis=None):
    """Mean that never overflows (1e308 and 1e308 average to 1e308, not inf)."""
    scale = np.max(np.abs(vals), axis=axis, keepdims=True) if vals.size else 1.0
    scale = np.where(scale > 0, scale, 1.0)
    m = np.mean(vals / scale, axis=axis, keepdims=True) * scale
    return m.reshape(() if axis is None else np.delete(vals.shape, axis))


def _finish(t, tgt, anc, pos, rng, rssi, sig, origin, report, source) -> MeasurementLog:
    """Set aside out-of-span stamps, sort by time (stable) and merge duplicate
    (t_s, target_id, anchor_id) rows; count each."""
    far = out_of_span(t)
    if far.any():
        report["out_of_span"] = int(report.get("out_of_span", 0)) + int(far.sum())
        report["out_of_span_t_s"] = sorted(float(x) for x in t[far])[:10]
        keep = ~far
        t, tgt, anc, pos, rng, rssi, sig = (a[keep] for a in (t, tgt, anc, pos, rng, rssi,
                                                               sig))
    if t.size and not np.all(t[1:] >= t[:-1]):      # a sorted log is not copied
        order = np.argsort(t, kind="stable")
        report["sorted_rows"] = int(np.count_nonzero(order != np.arange(t.size)))
        t, tgt, anc, pos, rng, rssi, sig = (a[order] for a in (t, tgt, anc, pos, rng, rssi,
                                                               sig))
    else:
        report["sorted_rows"] = 0
    dup = np.zeros(t.size, dtype=bool)
    same_t = np.flatnonzero(np.diff(t) == 0)
    if same_t.size:
        groups: dict = {}
        # rows with equal times are adjacent after the sort; group the runs by key (only
        # the rows whose stamp repeats)
        cand = np.zeros(t.size, bool)
        cand[same_t] = True
        cand[same_t + 1] = True
        run_start = 0
        for i in np.flatnonzero(cand).tolist():
            if not (i > 0 and t[i] == t[i - 1]):
                run_start = i
            groups.setdefault((run_start, tgt[i], anc[i]), []).append(i)
        for rows in groups.values():
            if len(rows) > 1:
                first, rest = rows[0], rows[1:]
                for a in (rng, rssi, sig):
                    vals = a[rows]
                    ok = np.isfinite(vals)
                    a[first] = _safe_mean(vals[ok]) if ok.any() else np.nan
                pos[first] = _safe_mean(pos[rows], axis=0)
                dup[rest] = True
    report["merged_duplicates"] = int(dup.sum())
    report["rows"] = int(t.size - dup.sum())
    if dup.any():
        keep = ~dup
        t, tgt, anc, pos, rng, rssi, sig = (a[keep] for a in (t, tgt, anc, pos, rng, rssi,
                                                              sig))
    return MeasurementLog(t, tgt, anc, pos, rng, rssi, sig, origin, report, str(source))


def enu_from_geodetic(lat_deg, lon_deg, alt_m, origin) -> np.ndarray:
    """WGS-84 geodetic positions to local East-North-Up metres about ``origin`` (pymap3d).

    Parameters
    ----------
    lat_deg, lon_deg, alt_m : array_like (M,)
    origin : (lat_deg, lon_deg, alt_m)

    Returns
    -------
    ndarray (M, 3)
        East, north, up (m).
    """
    pm = require("pymap3d")
    e, n, u = pm.geodetic2enu(np.asarray(lat_deg, float), np.asarray(lon_deg, float),
                              np.asarray(alt_m, float), float(origin[0]), float(origin[1]),
                              float(origin[2]))
    return np.column_stack([np.atleast_1d(e), np.atleast_1d(n), np.atleast_1d(u)])


# --------------------------------------------------------------------------- log I/O
def read_log(path, *, origin=None) -> MeasurementLog:
    """Read a measurement log (CSV, or Parquet for ``.parquet``/``.pq``).

    Parameters
    ----------
    path : str or Path
    origin : (lat_deg, lon_deg, alt_m), optional
        ENU origin for geodetic anchors (default: the recorded origin, else the first row).

    Raises
    ------
    MeasurementFormatError
        Missing columns, non-numbers, NaN/inf, negative ranges (file, line and problem).
    """
    p = Path(path)
    if p.suffix.lower() in (".parquet", ".pq"):
        return _read_parquet(p, origin)
    fast = _read_csv_arrow(p, origin)
    if fast is not None:
        if len(fast) and _unterminated(p):
            fast.report["unterminated_last_line"] = 1
        return fast
    log = log_from_table(read_table(p, ","), origin=origin)
    log.report["reader"] = "csv"
    return log


def _unterminated(p: Path) -> bool:
    """Whether the file's last byte is not a line end (its last row may be cut off)."""
    with open(p, "rb") as fh:
        fh.seek(0, 2)
        if fh.tell() == 0:
            return False
        fh.seek(-1, 2)
        return fh.read(1) not in (b"\n", b"\r")


#: logs smaller than this are read by the standard reader (as fast for them)
ARROW_MIN_BYTES = 1 << 16
#: bytes in a header line that send a log to the standard reader
_IRREGULAR = (b'"', b"\x00", b"\r")


def _count_lines(p: Path, chunk: int = 1 << 22) -> int:
    """Number of lines of a file (newlines, plus a last line without one)."""
    n, last = 0, b"\n"
    with open(p, "rb") as fh:
        while block := fh.read(chunk):
            n += block.count(b"\n")
            last = block[-1:]
    return n + (last != b"\n")


def _arrow_numbers(arr, dtype) -> np.ndarray:
    """A null-free Arrow array of fixed-width numbers as a NumPy view of its buffer (the
    Arrow ``to_numpy`` would import pandas, 50 MB and a second, for nothing here)."""
    if arr.null_count:
        raise ValueError("nulls")
    dt = np.dtype(dtype)
    return np.frombuffer(arr.buffers()[1], dtype=dt, count=len(arr),
                         offset=arr.offset * dt.itemsize)


def _read_csv_arrow(p: Path, origin) -> MeasurementLog | None:
    """The pyarrow fast path of :func:`read_log` (CSV), or None to use the standard reader.

    It serves files without anything the standard reader would skip, count or refuse (no
    quotes, blank lines, short rows, blank cells, NaN/inf, bounds or encoding problems);
    for every other file it returns None, so the standard reader gives the same result, or
    the same one-line error with the line number. The two agree on every file
    (``tests/test_fuzz_real_inputs.py::test_fast_and_standard_log_readers_agree``).
    """
    try:
        if not p.is_file() or p.stat().st_size < ARROW_MIN_BYTES:
            return None                       # small files: the standard reader is as fast
    except OSError:
        return None                           # the standard reader says why, in its words
    try:                                      # (and pyarrow, ~100 MB, is not imported)
        import pyarrow as pa
        import pyarrow.csv as pacsv
    except ImportError:
        return None
    try:
        with open(p, "rb") as fh:
            first = fh.readline()
            head = fh.readline() if first.startswith(META_PREFIX.encode()) else first
        meta_line = first if head is not first else None
        if any(b in head for b in _IRREGULAR) or not head.endswith(b"\n"):
            return None
        header = [h.strip() for h in head.decode("utf-8").rstrip("\n").split(",")]
    except (OSError, UnicodeDecodeError):
        return None
    if first.startswith(b"\xef\xbb\xbf") or len(set(header)) != len(header) or not all(header):
        return None
    meta = {}
    if meta_line is not None:
        meta = parse_meta(meta_line.decode("utf-8", "replace")[len(META_PREFIX):].strip()
                          or "{}", f"{p}: line 1")
    columns = {c: c for c in LOG_COLUMNS + GEODETIC_COLUMNS if c in header}
    geodetic = not any(c in columns for c in _XYZ) and any(c in columns for c in
                                                           GEODETIC_COLUMNS)
    need = list(_REQUIRED) + list(GEODETIC_COLUMNS if geodetic else _XYZ)
    if any(c not in columns for c in need) or not any(c in columns for c in
                                                     ("range_m", "rssi_dbm")):
        return None
    types = {c: (pa.dictionary(pa.int32(), pa.string()) if c in _STRING else pa.float64())
             for c in columns}
    skip = 2 if meta_line else 1
    n = _count_lines(p) - skip                # an upper bound: the arrays are sized once
    if n <= 0:
        return None
    cols: dict = {c: (np.empty(n, np.int32) if c in _STRING else np.empty(n)) for c in columns
                  if geodetic or c not in _XYZ}
    if not geodetic:                          # the positions go to their (n, 3) array at once
        pos = np.empty((n, 3))
        cols.update({c: pos[:, j] for j, c in enumerate(_XYZ)})
    codes: dict = {c: {} for c in _STRING if c in columns}
    try:   # a Python file (no memory map: the file's pages would count as our memory) in
        # 256 kB blocks, one thread: the reader adds ~15 MB, the arrays are the log's own
        fh = open(p, "rb")
        reader = pacsv.open_csv(
            fh, read_options=pacsv.ReadOptions(skip_rows=skip, column_names=header,
                                               use_threads=False, block_size=1 << 18),
            # no quoting (a quote stays in the cell and sends the file to the standard
            # reader); an empty line is an error here (the standard reader counts it)
            parse_options=pacsv.ParseOptions(delimiter=",", quote_char=False,
                                             newlines_in_values=False,
                                             ignore_empty_lines=False),
            convert_options=pacsv.ConvertOptions(
                column_types=types, include_columns=list(columns), strings_can_be_null=False,
                null_values=[]),
            memory_pool=pa.system_memory_pool())
        k = 0
        for batch in reader:
            m = batch.num_rows
            if k + m > n:
                return None
            for c in columns:
                arr = batch.column(c)
                if c in codes:                # batch dictionary -> one code table
                    table = codes[c]
                    local = np.array([table.setdefault(v, len(table))
                                      for v in arr.dictionary.to_pylist()], np.int32)
                    cols[c][k:k + m] = local[_arrow_numbers(arr.indices, np.int32)]
                else:
                    cols[c][k:k + m] = _arrow_numbers(arr, np.float64)
            k += m
    except (pa.ArrowInvalid, pa.ArrowTypeError, OSError, ValueError):
        return None                           # e.g. a short row: the standard reader counts it
    finally:
        fh.close()
    n = k
    if n == 0:
        return None
    for c in columns:
        if c in codes:
            raw = list(codes[c])
            if any(not v or v != v.strip() or '"' in v or "\x00" in v for v in raw):
                return None                   # blank, padded or quoted ids: standard reader
            cols[c] = np.asarray([csv_uncell(v) for v in raw], dtype=str)[cols[c][:n]]
        else:
            a = cols[c] = cols[c][:n]   # (a view: the file's line count bounds the rows)
            lo, hi = VALUE_LIMITS.get(c, (-math.inf, math.inf))
            if not (np.all(np.isfinite(a)) and np.all(a >= lo) and np.all(a <= hi)):
                return None                   # the standard reader drops and counts them
    report = _new_report()
    report["rows_read"] = n
    report["extra_columns"] = [h for h in header if h not in columns]
    report["reader"] = "pyarrow"
    if not geodetic:
        for c in _XYZ:
            cols.pop(c)
        cols["_pos"] = pos[:n]
    return _assemble(cols, n, {}, geodetic, meta, origin, 1.0, report, str(p))


def _read_parquet(p: Path, origin) -> MeasurementLog:
    if not p.exists():
        raise FileNotFoundError(f"No such measurement file: '{p}'")
    pq = require("pyarrow.parquet", "Parquet logs")
    try:
        tab = pq.read_table(p)
    except Exception as exc:  # pyarrow raises its own ArrowInvalid/OSError kinds
        raise MeasurementFormatError(f"{p}: not a readable Parquet file "
                                     f"({str(exc).splitlines()[0]})") from None
    meta = {}
    if tab.schema.metadata and b"trustloc" in tab.schema.metadata:
        raw = tab.schema.metadata[b"trustloc"]
        meta = parse_meta(raw.decode("utf-8", "replace"), f"{p}: Parquet metadata 'trustloc'")
    names = tab.column_names
    # Parquet has no lines: give each row as "line" = row number + 2 (as if a CSV with header)
    data = {n: tab.column(n).to_pylist() for n in names}
    nrows = tab.num_rows
    rows = []
    for i in range(nrows):
        row = []
        for n in names:
            v = data[n][i]
            if v is None:
                row.append("")
            elif isinstance(v, float):
                row.append(repr(v))
            else:
                row.append(str(v))
        rows.append(row)
    table = Table(str(p), list(names), rows, list(range(2, nrows + 2)), meta, _new_report())
    table.report["rows_read"] = nrows
    return log_from_table(table, origin=origin)


def _fmt(v: float) -> str:
    return "" if not math.isfinite(v) else repr(float(v))


def write_log(log: MeasurementLog, path) -> Path:
    """Write ``log`` as CSV, or Parquet for ``.parquet``/``.pq`` (pyarrow).

    Only columns with some value are written (``range_m``, ``rssi_dbm``, ``anchor_sigma_m``
    are optional); absent values are blank cells (CSV) or nulls (Parquet). The ENU origin
    and the format version go to the metadata line / schema metadata.
    """
    p = Path(path)
    cols = list(LOG_COLUMNS[:6]) + [c for c in LOG_COLUMNS[6:]
                                    if np.isfinite(getattr(log, c)).any()]
    meta = {"format_version": FORMAT_VERSION}
    if log.origin:
        meta["origin"] = log.origin

    def column(c):
        if c in _XYZ:
            return log.anchor_pos_m[:, _XYZ.index(c)]
        return getattr(log, c)

    if p.suffix.lower() in (".parquet", ".pq"):
        pa = require("pyarrow", "Parquet logs")
        pq = require("pyarrow.parquet", "Parquet logs")
        arrays = {}
        for c in cols:
            a = column(c)
            if c in _STRING:
                arrays[c] = pa.array(a.tolist(), type=pa.string())
            else:
                arrays[c] = pa.array(a, type=pa.float64(), mask=~np.isfinite(a))
        tab = pa.table(arrays).replace_schema_metadata({"trustloc": json.dumps(meta)})
        pq.write_table(tab, p)
        return p
    with open(p, "w", newline="") as fh:
        fh.write(f"{META_PREFIX} {json.dumps(meta)}\n")
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(cols)
        data = [column(c) for c in cols]
        for i in range(len(log)):
            w.writerow([csv_cell(d[i]) if c in _STRING else _fmt(d[i])
                        for c, d in zip(cols, data)])
    return p
