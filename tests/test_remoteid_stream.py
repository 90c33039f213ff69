"""The streaming screening (trustloc.remoteid.stream): TAD equal to screen_log, each check
fired by a crafted claim and silent on an honest one, time outliers set aside."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

pytest.importorskip("pymap3d")

from trustloc.remoteid import decode as D
from trustloc.remoteid.stream import StreamParams, StreamScreener, screen_messages

LAT0, LON0 = 48.0, 11.0
M_PER_DEG_LAT = 111_194.9


def loc(t, e, n, *, sender="aa:00:00:00:00:01", speed=None, direction=None, alt=600.0,
        height=100.0, ts=None, counter=None, rssi=-60.0, transport="wifi_beacon", frame=0):
    r = D._empty_row()
    r.update(t_s=t, frame=frame, sender_id=sender, transport=transport, msg_type="location",
             lat_deg=LAT0 + n / M_PER_DEG_LAT,
             lon_deg=LON0 + e / (M_PER_DEG_LAT * math.cos(math.radians(LAT0))),
             alt_m=alt, alt_baro_m=math.nan, height_m=height, height_ref="over_takeoff",
             speed_mps=math.nan if speed is None else speed,
             direction_deg=math.nan if direction is None else direction,
             h_accuracy_m=3.0, v_accuracy_m=3.0, rssi_dbm=rssi,
             ts_hour_s=math.nan if ts is None else ts,
             counter=int(t * 10) % 256 if counter is None else counter)
    return r


def basic(t, sender, serial, transport="wifi_beacon"):
    r = D._empty_row()
    r.update(t_s=t, sender_id=sender, transport=transport, msg_type="basic_id",
             id_type="serial_number", text=serial)
    return r


def system(t, sender, e, n):
    r = D._empty_row()
    r.update(t_s=t, sender_id=sender, transport="wifi_beacon", msg_type="system",
             operator_lat_deg=LAT0 + n / M_PER_DEG_LAT,
             operator_lon_deg=LON0 + e / (M_PER_DEG_LAT * math.cos(math.radians(LAT0))))
    return r


def run(rows, **kw):
    sc, flags, evals = screen_messages([rows], **kw)
    return sc, {f["check"] for f in flags}, flags, evals


def honest_track(sender="aa:00:00:00:00:01", n=20, v=20.0):
    return [loc(float(k), v * k, 0.0, sender=sender, speed=v, direction=90.0, ts=10.0 + k)
            for k in range(n)]


def test_honest_track_raises_nothing():
    rows = honest_track() + [system(0.5, "aa:00:00:00:00:01", -20.0, 0.0),
                             basic(0.2, "aa:00:00:00:00:01", "SER-1")]
    rows.sort(key=lambda r: r["t_s"])
    sc, checks, _, _ = run(rows)
    assert checks == set()
    assert sc.senders()["aa:00:00:00:00:01"]["status"] == "ok"


@pytest.mark.parametrize("case, check", [
    ("speed", "speed"), ("jump", "jump"), ("accel", "acceleration"),
    ("claimed_speed", "velocity"), ("course", "velocity"), ("operator_far", "operator"),
    ("operator_moves", "operator"), ("takeoff", "takeoff"), ("backwards", "time"),
    ("repeat", "time"), ("serial_macs", "identity"), ("serials_on_mac", "identity")])
def test_each_check_fires_with_a_reason(case, check):
    rows = honest_track()
    s = "aa:00:00:00:00:01"
    if case == "speed":
        rows[5]["speed_mps"] = 150.0
    elif case == "jump":
        rows[6] = loc(6.0, 2000.0, 0.0, speed=20.0, direction=90.0, ts=16.0)
    elif case == "accel":
        for k in range(8, 20):                   # 10 m/s east, then suddenly 90 m/s north
            rows[k] = loc(float(k), 140.0, 90.0 * (k - 7), ts=10.0 + k)
    elif case == "claimed_speed":
        for r in rows:
            r["speed_mps"] = 40.0
    elif case == "course":
        for r in rows:
            r["direction_deg"] = 270.0
    elif case == "operator_far":
        rows.insert(3, system(2.5, s, 0.0, 30_000.0))
    elif case == "operator_moves":
        rows.insert(3, system(2.5, s, 0.0, 0.0))
        rows.insert(5, system(3.5, s, 0.0, 900.0))
    elif case == "takeoff":
        rows[10]["alt_m"] = 700.0
    elif case == "backwards":
        rows[10]["ts_hour_s"] = 5.0
    elif case == "repeat":
        rows[10]["ts_hour_s"] = rows[9]["ts_hour_s"]
    elif case == "serial_macs":
        rows.insert(1, basic(0.5, s, "SER-1"))
        rows.insert(2, basic(0.6, "aa:00:00:00:00:02", "SER-1"))
    elif case == "serials_on_mac":
        rows.insert(1, basic(0.5, s, "SER-1"))
        rows.insert(2, basic(0.6, s, "SER-2"))
    sc, checks, flags, _ = run(rows)
    assert check in checks, (case, checks)
    assert all(f["reason"] for f in flags)
    assert sc.senders()[s]["status"] == "flagged"
    assert checks <= {check, "velocity", "acceleration", "jump"}   # related kinematics only


def test_serial_on_a_ble_and_a_wifi_mac_is_not_flagged():
    rows = [basic(0.5, "aa:00:00:00:00:01", "SER-1"),
            basic(0.6, "aa:00:00:00:00:03", "SER-1", transport="ble_legacy")]
    _, checks, _, _ = run(rows)
    assert checks == set()


def test_stream_tad_equals_screen_log_and_catches_a_spoofer():
    from trustloc.io.log import enu_from_geodetic
    from trustloc.models.ranging import RangingModel, mean_rssi_dbm
    from trustloc.remoteid.screen import location_log, screen_log

    model = RangingModel(log_base="10", sigma_r_min_db=0.0, sigma_r_max_db=0.0)
    rx = (LAT0, LON0, 502.0)
    rows = []
    for k in range(12):
        e = 40.0 + 3 * k
        d = math.sqrt(e ** 2 + 0.0 + 98.0 ** 2)
        rssi = float(mean_rssi_dbm(np.array([d]), model)[0])
        rows.append(loc(float(k), e, 0.0, rssi=rssi, sender="honest"))
        rows.append(loc(k + 0.1, e, 300.0, rssi=rssi, sender="spoofer"))   # 300 m off
    sc, checks, flags, evals = run(rows, receivers={"rx0": rx}, ranging=model)
    log, _ = location_log(rows, origin=rx)
    ref = screen_log(log, {"rx0": enu_from_geodetic([rx[0]], [rx[1]], [rx[2]], rx)[0]}, model)
    key = lambda r: (r["t_s"], r["sender_id"], r["flagged"])
    assert [key(r) for r in evals] == [key(r) for r in ref.rows]
    np.testing.assert_allclose([r["reputation"] for r in evals],
                               [r["reputation"] for r in ref.rows], atol=1e-12)
    np.testing.assert_allclose([r["xi"] for r in evals], [r["xi"] for r in ref.rows],
                               atol=1e-9)
    assert {f["sender_id"] for f in flags if f["check"] == "rssi_range"} == {"spoofer"}
    senders = sc.senders()
    assert senders["spoofer"]["reputation"] < 0.5 < senders["honest"]["reputation"]


def test_time_outliers_are_set_aside_not_allocated():
    rows = honest_track()
    rows.insert(10, loc(4.29e9, 100.0, 0.0, ts=30.0))           # a record stamped in 2106
    sc, checks, _, evals = run(rows, receivers={"rx0": (LAT0, LON0, 500.0)})
    assert sc.counts["time_outliers"] == 1 and checks <= {"rssi_range"}
    # the clock follows when many agree (the first record was the outlier)
    sc = StreamScreener(params=StreamParams(reanchor_after=4))
    for r in [loc(1.0, 0, 0)] + [loc(5e6 + k, 10.0 * k, 0, ts=float(k)) for k in range(10)]:
        sc.feed(r)
    assert sc.counts["time_outliers"] == 4 and sc.counts["clock_reanchored"] == 1


def test_screen_log_sets_time_outliers_aside():
    from trustloc.io.log import MeasurementLog
    from trustloc.remoteid.screen import ScreenParams, screen_log

    t = np.array([1.7e9 + i for i in range(30)] + [4.29e9])
    n = t.size
    log = MeasurementLog(t_s=t, target_id=np.array(["rx"] * n, dtype=object),
                         anchor_id=np.array(["a"] * n, dtype=object),
                         anchor_pos_m=np.ones((n, 3)), range_m=np.full(n, np.nan),
                         rssi_dbm=np.full(n, -60.0), anchor_sigma_m=np.ones(n))
    res = screen_log(log, {"rx": (0, 0, 0)})
    assert res.reputation.shape == (30, 1, 1) and res.params["time_outliers"] == 1
    with pytest.raises(ValueError, match="epoch_s"):
        screen_log(log, {"rx": (0, 0, 0)}, params=ScreenParams(epoch_s=1e-9))


def test_cli_remoteid_receiver_with_a_2106_record(tmp_path):
    import resource

    from test_remoteid import beacon, write

    from trustloc.cli import main
    from trustloc.remoteid.encode import encode_location, encode_pack

    frames = [beacon(encode_pack([encode_location(48.0 + 2e-5 * i, 11.0, alt_m=600.0,
                                                  height_m=100.0, h_accuracy=11)]))
              for i in range(8)]
    cap = write(tmp_path, "c.pcap", frames)
    raw = bytearray(cap.read_bytes())
    off = 24 + 3 * (16 + len(bytes(frames[0])))                  # the 4th record's header
    raw[off:off + 4] = (4_290_000_000).to_bytes(4, "little")      # stamped in 2106
    cap.write_bytes(bytes(raw))
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    assert main(["remoteid", str(cap), "--out", str(tmp_path / "o"), "--receiver",
                 "48.0,11.0,500.0", "--quiet", "--no-plot"]) == 0
    grown_mb = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) / 1024
    assert grown_mb < 500
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["verdicts"]["counts"]["time_outliers"] == 1
    assert (tmp_path / "o" / "verdicts.csv").read_text().startswith("t_s,frame,sender_id")
