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
