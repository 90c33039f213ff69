"""Fuzzed measurement logs (trustloc.io) and Remote ID captures (trustloc.remoteid)
(issue 14, item 3). A bad log gives one MeasurementFormatError line naming the file, the line
and the problem; its counted policies (blank cells, summary lines) stay. A capture is either
not a capture (one InputError line naming the file) or decoded with every unreadable frame
skipped and counted by reason — never another exception."""

from __future__ import annotations

import numpy as np
import pytest
from _fuzz import FUZZ, mutated
from _fuzz import write as _write
from hypothesis import given
from hypothesis import strategies as st

from trustloc.errors import InputError, MeasurementFormatError

HEADER = "t_s,target_id,anchor_id,anchor_x_m,anchor_y_m,anchor_z_m,range_m,rssi_dbm"
_ROWS = [f"{0.1 * i:.1f},tag,A{i % 4},{i % 4 * 10.0},{(i % 3) * 5.0},2.0,{5 + i * 0.5},-60"
         for i in range(12)]
GOOD = HEADER + "\n" + "\n".join(_ROWS) + "\n"


def _read(path):
    from trustloc.io.log import read_log

    return read_log(path)


def test_good_log_reads():
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as d:
        log = _read(_write(Path(d), "good.csv", GOOD))
    assert len(log) == 12 and np.all(np.isfinite(log.range_m))


_BAD_LOGS = [
    ("binary", GOOD.replace(_ROWS[4], "1.2,ta\x00g,A1,0,0,2,5,-60"), "NUL", 6),
    ("not-utf8", GOOD.encode().replace(b"A3", b"A\xe9"), "not a text file", 5),
    ("empty", "", "empty file", None),
    ("header-only", HEADER + "\n", "no data rows", None),
    ("text-number", GOOD.replace(_ROWS[5], _ROWS[5].replace(",-60", ",-60 dBm")),
     "not a number", 7),
    ("wrong-delimiter", GOOD.replace(",", ";"), "missing required column", None),
    ("missing-header", "\n".join(_ROWS) + "\n", "missing required column", None),
    ("other-units", GOOD.replace("range_m,rssi_dbm", "range_mm,rssi_mw"), "range_m or rssi_dbm",
     None),
    ("too-many-fields", GOOD.replace(_ROWS[6], _ROWS[6] + ",7"), "fields", 8),
]


@pytest.mark.parametrize("name, content, problem, line", _BAD_LOGS,
                         ids=[c[0] for c in _BAD_LOGS])
def test_bad_log_one_line_with_file_line_problem(tmp_path, name, content, problem, line):
    path = _write(tmp_path, f"{name}.csv", content)
    with pytest.raises(MeasurementFormatError) as ei:
        _read(path)
    msg = str(ei.value)
    assert "\n" not in msg and msg.startswith(path), msg
    assert problem.lower() in msg.lower(), msg
    if line is not None:
        assert f"line {line}" in msg, msg


def test_log_column_in_other_units_is_reported_not_used(tmp_path):
    """A range column in another unit (``range_mm``) is not read as metres: it is an extra
    column, named in the report, and the log keeps its RSSI only."""
    log = _read(_write(tmp_path, "mm.csv", GOOD.replace("range_m", "range_mm")))
    assert "range_mm" in log.report["extra_columns"] and np.all(np.isnan(log.range_m))


def test_log_policies_stay_skipped_and_counted(tmp_path):
    """Blank cells in a required field and trailing summary lines are skipped and counted,
    not errors (the measurement-log rules)."""
    text = (HEADER + "\n" + "\n".join(_ROWS[:6]) + "\n"
            + _ROWS[6].replace(",tag,", ",,") + "\n" + "\n".join(_ROWS[7:]) + "\n\n"
            + "Distance Mean,10.08\n")
    log = _read(_write(tmp_path, "policy.csv", text))
    assert len(log) == 11
    assert log.report["skipped_blank"] == 1 and log.report["skipped_short"] == 1


_LOG_TOKENS = st.sampled_from([",", ";", "\n", "\r\n", "\t", " ", "0", "1.5", "-3", "1e400",
                               "nan", "inf", "tag", "A1", '"', "#", "\x00", "é", "t_s",
                               "target_id", "anchor_id", "anchor_x_m", "range_m", "rssi_dbm",
                               "#trustloc-log {", "}"])


@FUZZ
@given(st.one_of(st.binary(max_size=300),
                 st.lists(_LOG_TOKENS, max_size=80).map(lambda t: "".join(t).encode())))
def test_fuzzed_log_bytes(tmp_path, data):
    path = _write(tmp_path, "fuzz.csv", data)
    try:
        log = _read(path)
    except MeasurementFormatError as exc:
        assert "\n" not in str(exc) and str(exc).startswith(path)
        return
    assert np.all(np.isfinite(log.t_s)) and np.all(np.isfinite(log.anchor_pos_m))
    assert np.all(np.diff(log.t_s) >= 0)


@FUZZ
@given(st.data())
def test_fuzzed_mutations_of_a_valid_log(tmp_path, data):
    path = _write(tmp_path, "mut.csv", mutated(data, GOOD))
    try:
        log = _read(path)
    except MeasurementFormatError as exc:
        assert "\n" not in str(exc) and str(exc).startswith(path)
        return
    assert np.all(np.isfinite(log.anchor_pos_m)) and len(log) >= 1


_LOST = [  # (name, content, the row count left, the drop counts)
    ("nan-rssi", GOOD.replace(_ROWS[2], _ROWS[2].replace(",-60", ",nan")), 12,
     {"non-finite rssi_dbm": 1}),
    ("inf-z", GOOD.replace(_ROWS[3], _ROWS[3].replace(",2.0,", ",inf,")), 11,
     {"non-finite anchor_z_m": 1}),
    ("overflow-z", GOOD.replace(_ROWS[3], _ROWS[3].replace(",2.0,", ",1e400,")), 11,
     {"non-finite anchor_z_m": 1}),
    ("sentinel-rssi", GOOD.replace(_ROWS[4], _ROWS[4].replace(",-60", ",-999")), 12,
     {"implausible rssi_dbm": 1}),
    ("impossible-range", GOOD.replace(_ROWS[5], _ROWS[5].replace(",7.5,", ",1e9,")), 12,
     {"implausible range_m": 1}),
    ("both-lost", GOOD.replace(_ROWS[6], _ROWS[6].replace(",8.0,-60", ",-inf,-inf")), 11,
     {"non-finite range_m": 1, "non-finite rssi_dbm": 1}),
]


@pytest.mark.parametrize("name, content, rows, dropped", _LOST, ids=[c[0] for c in _LOST])
def test_lost_values_dropped_per_value_and_counted(tmp_path, name, content, rows, dropped):
    """Issue 19 item 1: a lost value is dropped, the row's other valid fields kept; a row
    without time/position or without any measurement left is skipped; each drop counted."""
    from trustloc.io.log import drops_summary

    log = _read(_write(tmp_path, f"{name}.csv", content))
    assert len(log) == rows
    assert log.report["dropped"] == dropped
    assert np.all(np.isfinite(log.anchor_pos_m)) and np.all(np.isfinite(log.t_s))
    assert np.all(np.isfinite(log.range_m) | np.isfinite(log.rssi_dbm))
    for k, v in dropped.items():
        assert f"{v} {k}" in drops_summary(log.report)
    if name == "nan-rssi":     # the row's range is kept
        row = np.flatnonzero(np.isnan(log.rssi_dbm))
        assert row.size == 1 and log.range_m[row[0]] == pytest.approx(6.0)


def test_bad_log_cli_exit_1_no_outputs(tmp_path, capsys):
    from trustloc.cli import main

    path = _write(tmp_path, "bad.csv", GOOD.replace(_ROWS[2], _ROWS[2].replace(",-60",
                                                                               ",-60 dBm")))
    out = tmp_path / "out"
    assert main(["localize", path, "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("trustloc: error: ") and path in err[0]
    assert not out.exists() or not any(out.iterdir())


# ------------------------------------------------------------------ Remote ID captures
def _capture(name):
    from trustloc.data import find

    p = find(f"remoteid/{name}")
    if p is None:
        pytest.skip(f"remoteid/{name} not in the data folder")
    return p.read_bytes()


def _decode(path):
    pytest.importorskip("scapy")
    from trustloc.remoteid.decode import decode_capture

    return decode_capture(path)


@pytest.mark.parametrize("content", [b"", b"\x00" * 10, b"not a capture at all\n",
                                     b"\xd4\xc3\xb2\xa1"])   # a pcap magic and nothing else
def test_not_a_capture_one_line(tmp_path, content):
    path = _write(tmp_path, "bad.pcap", content)
    try:
        res = _decode(path)
    except InputError as exc:
        assert "\n" not in str(exc) and path in str(exc)
        return
    assert res.rows == [] and res.stats.frames_read == 0


@FUZZ
@given(st.sampled_from(["odid_wifi_bcn_sample.pcap", "odid_wifi_sample.pcap",
                        "odid_bt5_lr_sample.pcapng"]), st.data())
def test_fuzzed_captures(tmp_path, name, data):
    """Real sample captures with bytes flipped, inserted or the file cut: decoded (with the
    damage skipped and counted by reason) or one InputError line; decoded positions finite
    or absent (NaN marks absent)."""
    raw = bytearray(_capture(name))
    for _ in range(data.draw(st.integers(1, 8))):
        op = data.draw(st.sampled_from(["replace", "insert", "truncate"]))
        i = data.draw(st.integers(0, len(raw) - 1))
        if op == "replace":
            raw[i] = data.draw(st.integers(0, 255))
        elif op == "insert":
            raw.insert(i, data.draw(st.integers(0, 255)))
        else:
            raw = raw[: max(i, 1)]
    path = _write(tmp_path, name, bytes(raw))
    try:
        res = _decode(path)
    except InputError as exc:
        assert "\n" not in str(exc) and path in str(exc)
        return
    st_ = res.stats
    assert st_.frames_read >= st_.frames_with_odid
    for r in res.rows:
        for k in ("lat_deg", "lon_deg"):
            v = r.get(k)
            if v is not None and not (isinstance(v, float) and np.isnan(v)):
                assert np.isfinite(v) and abs(v) <= 180


# ------------------------------------------------- the pyarrow fast path (issue 22, item 7)
def _both(path, monkeypatch):
    """(fast log or None, standard log or the MeasurementFormatError)."""
    pytest.importorskip("pyarrow")
    from pathlib import Path

    import trustloc.io.log as L

    monkeypatch.setattr(L, "ARROW_MIN_BYTES", 0)
    fast = L._read_csv_arrow(Path(path), None)
    try:
        std = L.log_from_table(L.read_table(path, ","))
    except MeasurementFormatError as exc:
        std = exc
    return fast, std


def _same(a, b):
    for k in ("t_s", "anchor_pos_m", "range_m", "rssi_dbm", "anchor_sigma_m"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)
    np.testing.assert_array_equal(a.anchor_id, b.anchor_id)
    np.testing.assert_array_equal(a.target_id, b.target_id)
    assert a.origin == b.origin
    for k in ("rows", "skipped_blank", "skipped_short", "blank_lines", "sorted_rows",
              "merged_duplicates", "extra_columns", "out_of_span"):
        assert a.report.get(k) == b.report.get(k), k


def test_fast_reader_serves_a_plain_log(tmp_path, monkeypatch):
    from trustloc.io.log import read_log

    path = _write(tmp_path, "plain.csv", '#trustloc-log {"format_version": 1}\n' + GOOD)
    fast, std = _both(path, monkeypatch)
    assert fast is not None and fast.report["reader"] == "pyarrow"
    _same(fast, std)
    assert read_log(path).report["reader"] == "pyarrow"


_FAST_TOKENS = st.sampled_from([",", "\n", "\r\n", " ", "0", "1.5", "-3", "1e400", "nan",
                                "inf", "tag", "A1", '"', "\x00", "é", "1_0", "0x10", "+2",
                                ".5", "-", "=A1", "'=A1", "1e308", "2e9", "\t"])


@FUZZ
@given(st.data())
def test_fast_and_standard_log_readers_agree(tmp_path, monkeypatch, data):
    """On valid logs with random cells, rows and line breaks changed: the fast path gives
    the standard reader's log, or stands aside (None) — never another answer, and never a
    log where the standard reader refuses the file."""
    rows = list(_ROWS)
    for _ in range(data.draw(st.sampled_from([0, 0, 0, 1, 1, 2, 4]))):
        i = data.draw(st.integers(0, len(rows) - 1))
        cells = rows[i].split(",")
        j = data.draw(st.integers(0, len(cells) - 1))
        cells[j] = data.draw(st.one_of(
            st.sampled_from(["0", "1.5", "-3", "+2", ".5", "2e9", "1e-3", "B7", "-A", "=x"]),
            st.lists(_FAST_TOKENS, min_size=0, max_size=3).map("".join)))
        rows[i] = ",".join(cells)
    if data.draw(st.booleans()):
        rows.insert(data.draw(st.integers(0, len(rows))), rows[0])        # a duplicate
    if data.draw(st.booleans()):
        rows.reverse()                                                    # out of order
    text = HEADER + "\n" + "\n".join(rows) + data.draw(st.sampled_from(["\n", "", "\n\n"]))
    path = _write(tmp_path, "f.csv", text)
    fast, std = _both(path, monkeypatch)
    if isinstance(std, MeasurementFormatError):
        assert fast is None, (text, std)
    elif fast is not None:
        _same(fast, std)


# ------------------------------------------ every reader (issue 22, item 8): two outcomes
def _one_line_error(exc, path):
    msg = str(exc)
    assert "\n" not in msg and str(path) in msg, msg


_CELL = st.sampled_from(["-60", "-60.5", "", " ", "nan", "inf", "1e400", "1e308", "-1e308",
                         '"', '"-60"', "x", "\x00", "é", "1_0", "=A1", "-", "0"])


@FUZZ
@given(st.data())
def test_fuzzed_static_folders(tmp_path, data):
    """read_hanyang_static (calibrate): a StaticSamples with finite-or-NaN values, or one
    MeasurementFormatError line naming the file."""
    import tempfile
    from pathlib import Path

    from trustloc.io.readers import read_hanyang_static

    d = Path(tempfile.mkdtemp(dir=tmp_path))
    for dist in (2, 4):
        rows = [data.draw(_CELL) + "," + data.draw(st.sampled_from([str(dist), "", "x"]))
                for _ in range(data.draw(st.integers(0, 5)))]
        raw = ("RSSI(dBm),Distance\n" + "\n".join(rows) + "\n").encode()
        if data.draw(st.booleans()):
            raw = mutated(data, raw.decode("utf-8", "replace"))
        (d / f"{dist}m.csv").write_bytes(raw)
    try:
        s = read_hanyang_static(d)
    except MeasurementFormatError as exc:
        assert "\n" not in str(exc) and str(d) in str(exc)
        return
    for v in s.values.values():
        assert np.all(np.isfinite(v) | np.isnan(v))


_TRACK = "t_s,x_m,y_m,z_m,status\n" + "".join(f"{0.1 * k:.1f},{k},0,1,OK\n" for k in range(8))


@FUZZ
@given(st.one_of(st.binary(max_size=200), st.data()))
def test_fuzzed_tracks(tmp_path, data):
    """read_track (evaluate): a Track with finite times, or one MeasurementFormatError."""
    from trustloc.real.evaluate import read_track

    raw = data if isinstance(data, bytes) else mutated(data, _TRACK)
    path = _write(tmp_path, "track.csv", raw)
    try:
        tr = read_track(path)
    except MeasurementFormatError as exc:
        _one_line_error(exc, path)
        return
    assert np.all(np.isfinite(tr.t_raw))


_TRUTH = "timestamp,x,y,z\n" + "".join(f"{1.7e18 + k * 1e8:.0f},{k},0,1\n" for k in range(8))


@FUZZ
@given(st.data())
def test_fuzzed_hanyang_truth(tmp_path, data):
    """read_hanyang_truth: strictly increasing finite stamps, or one line (the policy of
    every truth reader: time order and duplicates refused)."""
    from trustloc.real.evaluate import read_hanyang_truth

    lines = _TRUTH.splitlines()
    if data.draw(st.booleans()):
        i = data.draw(st.integers(1, len(lines) - 2))
        lines[i], lines[i + 1] = lines[i + 1], lines[i]
    text = "\n".join(lines) + "\n"
    path = _write(tmp_path, "trajectory.csv", mutated(data, text) if data.draw(st.booleans())
                  else text)
    try:
        t, xyz = read_hanyang_truth(path)
    except MeasurementFormatError as exc:
        _one_line_error(exc, path)
        return
    assert np.all(np.diff(t) > 0) and np.all(np.isfinite(xyz))


@FUZZ
@given(st.data())
def test_fuzzed_csv_logs_with_mappings(tmp_path, data):
    """read_csv_log (``--format csv``) with any delimiter, unit and mapping: a log or one
    line (MeasurementFormatError for the file, ConfigError for the options)."""
    from trustloc.errors import ConfigError
    from trustloc.io.readers import read_csv_log

    delim = data.draw(st.sampled_from([",", ";", "\t", "|"]))
    text = GOOD.replace(",", delim)
    if data.draw(st.booleans()):
        text = mutated(data, text).decode("utf-8", "replace")
    path = _write(tmp_path, "log.txt", text)
    cols = data.draw(st.dictionaries(
        st.sampled_from(["t_s", "anchor_id", "range_m", "rssi_dbm", "lat_deg", "nope"]),
        st.sampled_from(["t_s", "anchor_id", "range_m", "0", "7", "99", "missing"]),
        max_size=3))
    try:
        log = read_csv_log(path, columns=cols, time_unit=data.draw(st.sampled_from(
            ["s", "ms", "ns"])), delimiter=data.draw(st.sampled_from([None, delim, "tab",
                                                                      ";;"])))
    except (MeasurementFormatError, ConfigError) as exc:
        assert "\n" not in str(exc)
        return
    assert np.all(np.isfinite(log.t_s)) and np.all(np.isfinite(log.anchor_pos_m))


@pytest.mark.parametrize("meta", [b"{bad json", b"[1, 2]", b'{"origin": "x"}',
                                  b'{"origin": {"lat_deg": 91, "lon_deg": 0, "alt_m": 0}}',
                                  b"\xff\xfe", b"[" * 100000])
def test_parquet_metadata_checked(tmp_path, meta):
    pa = pytest.importorskip("pyarrow")
    pq = pytest.importorskip("pyarrow.parquet")
    from trustloc.io.log import read_log

    tab = pa.table({"t_s": [0.0, 0.1, 0.2], "target_id": ["t"] * 3, "anchor_id": ["a", "b", "c"],
                    "anchor_x_m": [0.0, 1.0, 2.0], "anchor_y_m": [0.0] * 3,
                    "anchor_z_m": [0.0] * 3, "range_m": [1.0, 2.0, 3.0]})
    p = tmp_path / "log.parquet"
    pq.write_table(tab.replace_schema_metadata({b"trustloc": meta}), p)
    with pytest.raises(MeasurementFormatError) as ei:
        read_log(p)
    _one_line_error(ei.value, p)


def test_log_readers_checked_against_their_counts(tmp_path):
    """A row opening with an unbalanced quote names its line (it used to swallow 389 of 400
    rows as 'skipped_short: 1'); latitude beyond 90 is refused; merging 1e308 duplicates
    stays finite; a stamp far out of the log's span is set aside and counted."""
    from trustloc.io.log import _finish, _new_report, read_log

    with pytest.raises(MeasurementFormatError, match="line 5: unbalanced"):
        read_log(_write(tmp_path, "q.csv", GOOD.replace(_ROWS[3], '"' + _ROWS[3])))
    geo = ("t_s,target_id,anchor_id,lat_deg,lon_deg,alt_m,range_m\n"
           "0,t,a,50,8,0,5\n0.1,t,b,91,8,0,5\n0.2,t,c,50,181,0,5\n0.3,t,d,50.0001,8,0,5\n")
    g = read_log(_write(tmp_path, "g.csv", geo))   # the lost-value policy: dropped, counted
    assert g.anchors() == ["a", "d"] and g.report["skipped_dropped"] == 2
    assert g.report["dropped"] == {"implausible lat_deg": 1, "implausible lon_deg": 1}
    assert np.all(np.abs(g.anchor_pos_m) < 1e3)
    t = np.array([1.0, 1.0, 2.0])
    big = np.array([1e308, 1e308, 5.0])
    log = _finish(t, np.array(["t"] * 3), np.array(["a", "a", "b"]), np.full((3, 3), 1e308),
                  big.copy(), np.full(3, np.nan), np.full(3, np.nan), None, _new_report(), "x")
    assert log.report["merged_duplicates"] == 1 and log.range_m[0] == 1e308
    assert np.all(np.isfinite(log.anchor_pos_m))
    rows = [r for r in _ROWS] + [_ROWS[0].replace("0.0,", "4291747200.0,", 1)]
    log = read_log(_write(tmp_path, "far.csv", HEADER + "\n" + "\n".join(rows) + "\n"))
    assert log.report["out_of_span"] == 1 and log.t_s.max() < 10
    # a long pause between two sessions of many rows is data, not an outlier
    two = [r.replace(r.split(",")[0], str(float(r.split(",")[0]) + 1e6), 1) for r in _ROWS]
    log = read_log(_write(tmp_path, "two.csv", HEADER + "\n" + "\n".join(_ROWS + two) + "\n"))
    assert "out_of_span" not in log.report and len(log) == 24


def test_a_last_line_without_a_line_end_is_kept_and_said(tmp_path):
    """A log cut mid-row (its last line has no line end) parses, and the summary says so:
    the value may be cut (21.250 -> "2"), which no parser can tell from a real 2.0."""
    from trustloc.io.log import read_log, read_table, reader_summary

    cut = GOOD.rstrip("\n")[:-4]                   # the last row cut inside its last fields
    for name, text, said in (("whole.csv", GOOD, False), ("cut.csv", cut, True)):
        p = _write(tmp_path, name, text)
        for report in (read_log(p).report, read_table(p).report):
            assert bool(report.get("unterminated_last_line")) is said, name
            assert ("without a line end" in reader_summary(report)) is said, name
