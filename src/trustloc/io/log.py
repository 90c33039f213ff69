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


def _new_report() -> dict:
    return {"rows_read": 0, "rows": 0, "skipped_blank": 0, "skipped_short": 0,
            "blank_lines": 0, "sorted_rows": 0, "merged_duplicates": 0, "extra_columns": [],
            "dropped": {}}


#: plausible values of the measured quantities; a value outside is "implausible" and
#: dropped (a lost-signal RSSI sentinel such as -999 dBm, a range of 1e9 m from a radio that
#: reports "no range" that way). Negative ranges down to -5 m stay (offset-corrected UWB).
VALUE_LIMITS = {"range_m": (-5.0, 1e4), "rssi_dbm": (-200.0, 30.0),
                "anchor_sigma_m": (0.0, math.inf)}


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
        return list(dict.fromkeys(self.target_id.tolist()))

    def anchors(self) -> list[str]:
        """Distinct anchor ids in order of first appearance."""
        return list(dict.fromkeys(self.anchor_id.tolist()))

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
        """Rows received by one target."""
        if target_id not in self.targets():
            raise bad_param("MeasurementLog.for_target", "target_id",
                            f"one of {self.targets()}", target_id)
        return self.subset(self.target_id == target_id)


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
        try:
            meta = json.loads(lines[i][len(META_PREFIX):].strip() or "{}")
        except json.JSONDecodeError as exc:
            raise MeasurementFormatError(f"{p}: line {i + 1}: bad {META_PREFIX} metadata "
                                         f"({exc.msg})") from None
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
    reader = csv.reader(body, delimiter=delimiter)
    header = [h.strip() for h in next(reader)]
    rows, nums = [], []
    width = len(header)
    for k, fields in enumerate(reader, start=header_line + 1):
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
    return Table(str(p), header, rows, nums, meta, report)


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
        for c in req_str:
            cols[c].append(fields[idx[c]].strip())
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

    t = num("t_s") * time_scale
    rec_origin = None
    if geodetic:
        lat, lon, alt = num("lat_deg"), num("lon_deg"), num("alt_m")
        if origin is None and table.meta.get("origin"):
            o = table.meta["origin"]
            origin = (o["lat_deg"], o["lon_deg"], o["alt_m"])
        if origin is None:
            origin = (lat[0], lon[0], alt[0])
        pos = enu_from_geodetic(lat, lon, alt, origin)
        rec_origin = {"lat_deg": float(origin[0]), "lon_deg": float(origin[1]),
                      "alt_m": float(origin[2])}
    else:
        pos = np.column_stack([num(c) for c in _XYZ])
        o = table.meta.get("origin")
        rec_origin = dict(o) if o else None
    return _finish(t, text("target_id"), text("anchor_id"), pos, num("range_m"),
                   num("rssi_dbm"), num("anchor_sigma_m"), rec_origin, report, p)


def _finish(t, tgt, anc, pos, rng, rssi, sig, origin, report, source) -> MeasurementLog:
    """Sort by time (stable) and merge duplicate (t_s, target_id, anchor_id) rows; count."""
    order = np.argsort(t, kind="stable")
    report["sorted_rows"] = int(np.count_nonzero(order != np.arange(t.size)))
    t, tgt, anc, pos, rng, rssi, sig = (a[order] for a in (t, tgt, anc, pos, rng, rssi, sig))
    dup = np.zeros(t.size, dtype=bool)
    same_t = np.flatnonzero(np.diff(t) == 0)
    if same_t.size:
        groups: dict = {}
        # rows with equal times are adjacent after the sort; group the runs by key
        run_start = None
        for i in range(t.size):
            if i > 0 and t[i] == t[i - 1]:
                pass
            else:
                run_start = i
            groups.setdefault((run_start, tgt[i], anc[i]), []).append(i)
        for rows in groups.values():
            if len(rows) > 1:
                first, rest = rows[0], rows[1:]
                for a in (rng, rssi, sig):
                    vals = a[rows]
                    ok = np.isfinite(vals)
                    a[first] = vals[ok].mean() if ok.any() else np.nan
                pos[first] = pos[rows].mean(axis=0)
                dup[rest] = True
    report["merged_duplicates"] = int(dup.sum())
    keep = ~dup
    report["rows"] = int(keep.sum())
    return MeasurementLog(t[keep], tgt[keep], anc[keep], pos[keep], rng[keep], rssi[keep],
                          sig[keep], origin, report, str(source))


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
    return log_from_table(read_table(p, ","), origin=origin)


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
        meta = json.loads(tab.schema.metadata[b"trustloc"])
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
            w.writerow([d[i] if c in _STRING else _fmt(d[i]) for c, d in zip(cols, data)])
    return p
