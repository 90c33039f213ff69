"""Measurement logs: the long format, messy-file rules, readers (hanyang-uwb, csv, rosbag)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from trustloc.errors import ConfigError, MeasurementFormatError
from trustloc.io import LOG_COLUMNS
from trustloc.io.log import MeasurementLog, read_log, read_table, write_log
from trustloc.io.readers import (
    concat_logs,
    read_csv_log,
    read_hanyang_static,
    read_measurements,
    read_rosbag,
)

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "measurements" / "uwb-hanyang"
needs_data = pytest.mark.skipif(not DATA.is_dir(), reason="Hanyang UWB data not present")

HEADER = ",".join(LOG_COLUMNS[:8])


def _write(tmp_path, text, name="log.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def _log(n=5):
    t = np.arange(n) * 0.1 + 100.0
    return MeasurementLog(t, np.array(["t1"] * n), np.array([str(i % 3) for i in range(n)]),
                          np.column_stack([np.arange(n), np.ones(n), np.zeros(n)]) * 1.5,
                          np.linspace(1, 2, n), np.full(n, -70.5), np.full(n, np.nan),
                          None, {}, "mem")


# --------------------------------------------------------------------------- format
def test_csv_round_trip_exact(tmp_path):
    lg = _log(7)
    p = write_log(lg, tmp_path / "a.csv")
    back = read_log(p)
    assert np.array_equal(back.t_s, lg.t_s)
    assert np.array_equal(back.anchor_pos_m, lg.anchor_pos_m)
    assert np.array_equal(back.range_m, lg.range_m)
    assert list(back.anchor_id) == list(lg.anchor_id)
    assert np.isnan(back.anchor_sigma_m).all()          # absent column stays absent
    head = p.read_text().splitlines()
    assert head[0].startswith("#trustloc-log")
    assert head[1] == HEADER


def test_parquet_round_trip_and_origin(tmp_path):
    pytest.importorskip("pyarrow")
    lg = _log(6).replace(anchor_sigma_m=np.array([0.1, np.nan, 0.2, 0.3, np.nan, 0.5]))
    lg = MeasurementLog(lg.t_s, lg.target_id, lg.anchor_id, lg.anchor_pos_m, lg.range_m,
                        lg.rssi_dbm, lg.anchor_sigma_m,
                        {"lat_deg": 49.4, "lon_deg": 7.7, "alt_m": 250.0}, {}, "")
    p = write_log(lg, tmp_path / "a.parquet")
    back = read_log(p)
    assert np.array_equal(back.t_s, lg.t_s)
    assert np.array_equal(np.isnan(back.anchor_sigma_m), np.isnan(lg.anchor_sigma_m))
    assert back.origin == lg.origin


def test_messy_rules_counted(tmp_path):
    text = (f"{HEADER},extra col #\n"
            "3.0,t,a,0,0,0,5.0,,x\n"
            "1.0,t,a,0,0,0,4.0,-60,y\n"
            "\n"
            "2.0,t,b,1,0,0,,,z\n"            # neither range nor rssi: skipped (blank)
            "2.0,t,b,1,0,0,3.0,,z\n"
            "2.0,t,b,1,0,0,3.5,,z\n"         # duplicate (t, target, anchor): merged
            "2.5,,b,1,0,0,3.5,,z\n"          # blank target: skipped
            "Distance Mean,10.08\n")          # trailing summary line
    lg = read_log(_write(tmp_path, text))
    rep = lg.report
    assert rep["skipped_blank"] == 2 and rep["skipped_short"] == 1 and rep["blank_lines"] == 1
    assert rep["merged_duplicates"] == 1
    assert rep["extra_columns"] == ["extra col #"]
    assert rep["sorted_rows"] > 0
    assert np.all(np.diff(lg.t_s) >= 0)
    assert list(lg.t_s) == [1.0, 2.0, 3.0]
    assert lg.range_m[1] == pytest.approx(3.25)          # merged by the mean
    assert np.isnan(lg.rssi_dbm[2]) and lg.rssi_dbm[0] == -60


def test_text_that_is_not_a_number_names_file_and_line(tmp_path):
    text = f"{HEADER}\n1.0,t,a,0,0,0,4.0,-60\n2.0,t,a,0,0,0,abc,-60\n"
    p = _write(tmp_path, text)
    with pytest.raises(MeasurementFormatError) as e:
        read_log(p)
    msg = str(e.value)
    assert str(p) in msg and "line 3" in msg and "is not a number" in msg and "\n" not in msg


@pytest.mark.parametrize("bad", ["nan", "inf", "-inf"])
def test_a_lost_range_is_dropped_and_counted_the_row_kept(tmp_path, bad):
    """A non-finite value is a lost measurement (issue 19): dropped, counted, and the row's
    other valid fields kept (here the RSSI)."""
    text = f"{HEADER}\n1.0,t,a,0,0,0,4.0,-60\n2.0,t,a,0,0,0,{bad},-61\n"
    lg = read_log(_write(tmp_path, text))
    assert len(lg) == 2 and lg.rssi_dbm[1] == -61 and np.isnan(lg.range_m[1])
    assert lg.report["dropped"] == {"non-finite range_m": 1}


def test_negative_range_kept_negative_sigma_dropped(tmp_path):
    """A range is kept as measured, negative too (issue 14); a negative σ_p is implausible:
    dropped and counted."""
    text = f"{HEADER}\n1.0,t,a,0,0,0,4.0,-60\n2.0,t,a,0,0,0,-0.25,-60\n"
    assert read_log(_write(tmp_path, text)).range_m[1] == -0.25
    bad = (f"{HEADER},anchor_sigma_m\n1.0,t,a,0,0,0,4.0,-60,0.5\n"
           f"2.0,t,a,0,0,0,4.0,-60,-0.5\n")
    lg = read_log(_write(tmp_path, bad))
    assert lg.report["dropped"] == {"implausible anchor_sigma_m": 1}


def test_missing_columns_and_unreadable(tmp_path):
    with pytest.raises(MeasurementFormatError, match="missing required column"):
        read_log(_write(tmp_path, "t_s,anchor_id,range_m\n1,a,2\n"))
    with pytest.raises(MeasurementFormatError, match="range_m or rssi_dbm"):
        read_log(_write(tmp_path, ",".join(LOG_COLUMNS[:6]) + "\n1,t,a,0,0,0\n"))
    b = tmp_path / "bin.csv"
    b.write_bytes(b"\xff\xfe\x00\x81garbage")
    with pytest.raises(MeasurementFormatError, match="not a text file"):
        read_log(b)
    with pytest.raises(MeasurementFormatError, match="empty file"):
        read_log(_write(tmp_path, "\n\n", "empty.csv"))


def test_nul_padding_counted_and_nul_inside_refused(tmp_path):
    lg = read_log(_write(tmp_path, f"{HEADER}\n1.0,t,a,0,0,0,4.0,-60\n\x00\x00\x00\n"))
    assert len(lg) == 1 and lg.report["nul_lines"] == 1
    with pytest.raises(MeasurementFormatError, match="line 2: NUL"):
        read_log(_write(tmp_path, f"{HEADER}\n1.0,t,a\x00,0,0,0,4.0,-60\n", "n.csv"))


def test_hash_in_header_is_a_name(tmp_path):
    tab = read_table(_write(tmp_path, "Transmission #,RSSI(dBm)\n1,-70\n2,-71\n"))
    assert tab.header == ["Transmission #", "RSSI(dBm)"]
    assert len(tab.rows) == 2


def test_geodetic_to_enu(tmp_path):
    pytest.importorskip("pymap3d")
    # 0.001 deg of latitude north of the origin is ~110.6 m north; altitude +10 m is up
    text = ("t_s,target_id,anchor_id,lat_deg,lon_deg,alt_m,range_m\n"
            "0,t,a,49.0,8.0,100.0,5\n"
            "1,t,b,49.001,8.0,110.0,6\n")
    lg = read_log(_write(tmp_path, text))
    assert lg.origin == {"lat_deg": 49.0, "lon_deg": 8.0, "alt_m": 100.0}
    assert np.allclose(lg.anchor_pos_m[0], 0.0, atol=1e-9)
    e, n, u = lg.anchor_pos_m[1]
    assert abs(e) < 1e-6 and 110.0 < n < 111.5 and u == pytest.approx(10.0, abs=0.01)
    # written and read back: ENU metres, origin kept
    back = read_log(write_log(lg, tmp_path / "enu.csv"))
    assert back.origin == lg.origin
    assert np.allclose(back.anchor_pos_m, lg.anchor_pos_m)


def test_csv_reader_mapping(tmp_path):
    p = _write(tmp_path, "time;node;px;py;pz;dist\n1000;A;0;0;1;3.5\n2000;B;1;0;1;4.0\n",
               "any.txt")
    lg = read_csv_log(p, columns={"t_s": "time", "anchor_id": "node", "anchor_x_m": "px",
                                  "anchor_y_m": "py", "anchor_z_m": "pz", "range_m": "dist"},
                      time_unit="ms", target_id="drone")
    assert list(lg.t_s) == [1.0, 2.0]
    assert list(lg.target_id) == ["drone", "drone"]
    assert lg.report["extra_columns"] == []
    with pytest.raises(ConfigError, match="columns"):
        read_csv_log(p, columns={"when": "time"})


# --------------------------------------------------------------------------- Hanyang
def _hanyang_slice(tmp_path, case="LOS_Trajectory_A_Case_1", rows=60):
    src = DATA / "dynamic" / case
    dst = tmp_path / case
    dst.mkdir()
    for f in ("A3.csv", "A5.csv", "A9.csv", "A12.csv", "trajectory.csv"):
        lines = (src / f).read_text().splitlines()
        (dst / f).write_text("\n".join(lines[:rows + 1]) + "\n")
    return dst


@needs_data
def test_hanyang_reader_on_slice(tmp_path):
    d = _hanyang_slice(tmp_path)
    lg = read_measurements(d, "hanyang-uwb")
    assert len(lg) == 4 * 60
    assert sorted(lg.anchors()) == ["12", "3", "5", "9"]
    assert lg.report["extra_columns"] == ["%time", "field.rssi_fp"]
    # the message stamp (ns) in seconds, the broadcast position and the range of row 1
    first = (DATA / "dynamic/LOS_Trajectory_A_Case_1/A3.csv").read_text().splitlines()[1]
    f = first.split(",")
    k = np.flatnonzero(lg.anchor_id == "3")[0]
    assert lg.t_s[k] == pytest.approx(int(f[1]) * 1e-9, abs=1e-6)
    assert np.allclose(lg.anchor_pos_m[k], [float(f[3]), float(f[4]), float(f[5])])
    assert lg.range_m[k] == float(f[6]) and lg.rssi_dbm[k] == float(f[7])
    assert np.all(np.diff(lg.t_s) >= 0)


@needs_data
def test_hanyang_static_quirks():
    s = read_hanyang_static(DATA / "static" / "NLOS_height_100.0cm",
                            columns=("RSSI(dBm)",))
    # six trailing summary lines per file, except 30m.csv: truncated, NUL-padded, none
    files = s.report["files"]
    assert all(v["skipped_short"] == (0 if k == "30m.csv" else 6) for k, v in files.items())
    assert s.report["nul_lines"] == 1
    assert set(np.unique(s.distance_m)) == set(range(4, 61, 2))
    # a non-numeric cell in a column that is read: file, line, problem
    with pytest.raises(MeasurementFormatError, match=r"46m\.csv: line 33.*anchor_id"):
        read_hanyang_static(DATA / "static" / "NLOS_height_100.0cm",
                            columns=("RSSI(dBm)", "anchor_id"))


def test_concat_counts():
    a, b = _log(3), _log(3)
    out = concat_logs([a, b])
    assert len(out) == 3 and out.report["merged_duplicates"] == 3


# --------------------------------------------------------------------------- rosbag
ANCHOR_ROS2 = ("builtin_interfaces/Time stamp\nstring id\nfloat64 x\nfloat64 y\nfloat64 z\n"
               "float64 distanceFromTag\nfloat64 rssi\n")
ANCHOR_ROS1 = ("time stamp\nstring id\nfloat64 x\nfloat64 y\nfloat64 z\n"
               "float64 distanceFromTag\nfloat64 rssi\n")
MSGS = [(1.5, "3", (1.0, 2.0, 0.5), 7.25, -80.0), (1.6, "5", (1.0, -2.0, 2.0), 6.5, -81.0),
        (1.7, "3", (1.0, 2.0, 0.5), 7.5, -79.5)]


def _write_bag(path, ros: int):
    pytest.importorskip("rosbags")
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    if ros == 2:
        from rosbags.rosbag2 import Writer
        ts = get_typestore(Stores.ROS2_HUMBLE)
        name, text = "uwb_msgs/msg/Anchor", ANCHOR_ROS2
    else:
        from rosbags.rosbag1 import Writer
        ts = get_typestore(Stores.ROS1_NOETIC)
        name, text = "uwb_msgs/msg/Anchor", ANCHOR_ROS1
    ts.register(get_types_from_msg(text, name))
    Msg = ts.types[name]
    Time = ts.types["builtin_interfaces/msg/Time"]
    kw = {"version": 9} if ros == 2 else {}
    with Writer(path, **kw) as w:
        conns = {}
        for t, aid, (x, y, z), r, s in MSGS:
            topic = f"/uwb/anchor{aid}"
            if topic not in conns:
                conns[topic] = w.add_connection(topic, name, typestore=ts)
            sec = int(t)
            msg = Msg(stamp=Time(sec=sec, nanosec=int(round((t - sec) * 1e9))), id=aid, x=x,
                      y=y, z=z, distanceFromTag=r, rssi=s)
            ser = ts.serialize_cdr(msg, name) if ros == 2 else ts.serialize_ros1(msg, name)
            w.write(conns[topic], int(t * 1e9) + 1000, ser)


@pytest.mark.parametrize("ros", [1, 2])
def test_rosbag_reader(tmp_path, ros):
    path = tmp_path / ("b.bag" if ros == 1 else "b2")
    _write_bag(path, ros)
    lg = read_rosbag(path)
    assert len(lg) == 3
    assert list(lg.anchor_id) == ["3", "5", "3"]
    assert np.allclose(lg.t_s, [m[0] for m in MSGS], atol=1e-9)
    assert np.allclose(lg.range_m, [m[3] for m in MSGS])
    assert np.allclose(lg.anchor_pos_m[1], MSGS[1][2])
    # bag receive time instead of the stamp; topic as anchor id; one topic only
    lg2 = read_rosbag(path, time_field="bag", id_field="", topics=["/uwb/anchor3"])
    assert list(lg2.anchor_id) == ["/uwb/anchor3"] * 2
    assert np.allclose(lg2.t_s, [1.5 + 1e-6, 1.7 + 1e-6], atol=1e-9)
    with pytest.raises(MeasurementFormatError, match="no topic"):
        read_rosbag(path, topics=["/nope"])
    with pytest.raises(MeasurementFormatError, match="no field 'pos'"):
        read_rosbag(path, position_fields=("pos", "y", "z"))


def test_rosbag_unreadable(tmp_path):
    pytest.importorskip("rosbags")
    p = tmp_path / "x.bag"
    p.write_bytes(b"not a bag")
    with pytest.raises(MeasurementFormatError, match="not a readable ROS bag"):
        read_rosbag(p)


def test_metadata_line_json(tmp_path):
    p = write_log(_log(2), tmp_path / "m.csv")
    meta = json.loads(p.read_text().splitlines()[0].split(" ", 1)[1])
    assert meta["format_version"] == 1
