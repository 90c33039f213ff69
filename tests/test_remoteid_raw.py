"""The raw-byte fast path of Remote ID decoding against scapy's framing, its speed on a
capture full of other traffic, and the System message's classification and time stamp."""

from __future__ import annotations

import math
import time
from collections import Counter

import numpy as np
import pytest

pytest.importorskip("scapy")

import _scapy_framing as S
from scapy.layers.bluetooth4LE import BTLE
from scapy.layers.dot11 import Dot11, Dot11Beacon, Dot11Elt, RadioTap
from scapy.utils import PcapNgWriter
from test_remoteid import (
    LOCATION,
    SHARED,
    beacon,
    ble_legacy,
    nan_frame,
    needs_shared,
    nordic,
    sda,
    write,
)

from trustloc.errors import InputError
from trustloc.remoteid import decode as D
from trustloc.remoteid import raw
from trustloc.remoteid.encode import (
    encode_basic_id,
    encode_location,
    encode_pack,
    encode_system,
)

NAMES = ("odid_wifi_sample.pcap", "odid_wifi_bcn_sample.pcap", "odid_bt5_lr_sample.pcapng")


def _same(a, b) -> bool:
    def norm(v):
        return None if isinstance(v, float) and math.isnan(v) else v
    return {k: norm(v) for k, v in a.items()} == {k: norm(v) for k, v in b.items()}


@needs_shared
@pytest.mark.parametrize("name", NAMES)
def test_raw_path_equals_scapy_path_on_shared_captures(name):
    ref = S.decode_capture_scapy(SHARED / name)
    fast = D.decode_capture(SHARED / name)
    assert len(ref.rows) == len(fast.rows) > 0
    assert all(_same(a, b) for a, b in zip(ref.rows, fast.rows))
    assert ref.stats == fast.stats


def _fixture_frames():
    pack = encode_pack([encode_basic_id("SER1"), encode_location(**LOCATION),
                        encode_system(48.1, 11.5, classification_type=1, category=2,
                                      ua_class=3)])
    return [(bytes(beacon(pack)), 127), (bytes(nan_frame(sda(bytes([1]) + pack))), 127),
            (bytes(ble_legacy(encode_location(**LOCATION))), 256)]


def test_raw_path_equals_scapy_on_fixtures_and_their_cuts():
    for f, lt in _fixture_frames():
        for n in range(len(f) + 1):
            out = []
            for framing in (S.frame_containers, None):
                st = D.CaptureStats("x")
                out.append((D.decode_frame(f[:n], lt, 1.0, 1, st, framing), st))
            (ra, sa), (rb, sb) = out
            assert len(ra) == len(rb) and all(_same(a, b) for a, b in zip(ra, rb))
            if ra:                               # a decodable frame: identical accounting
                assert sa == sb
            else:                                # both skip it, for a counted reason
                assert set(sb.frames_skipped) <= set(D.FRAME_SKIP_REASONS)
                assert sum(sb.frames_skipped.values()) == 1


def test_raw_path_never_raises_on_junk():
    rng = np.random.default_rng(3)
    sigs = raw.SIGNATURES
    for lt in D.SUPPORTED_LINKTYPES:
        for i in range(300):
            junk = bytearray(rng.integers(0, 256, rng.integers(0, 160)).astype(np.uint8))
            if i % 2 and len(junk) > 40:          # plant a signature: reach the parsers
                s = sigs[i % 3]
                k = int(rng.integers(0, len(junk) - len(s)))
                junk[k:k + len(s)] = s
            st = D.CaptureStats("x")
            D.decode_frame(bytes(junk), lt, 0.0, 1, st)
            assert st.frames_read == 1
            assert st.frames_with_odid + sum(st.frames_skipped.values()) == 1


def test_crc24_matches_scapy():
    rng = np.random.default_rng(0)
    for n in (0, 1, 2, 7, 40, 255):
        b = rng.integers(0, 256, n).astype(np.uint8).tobytes()
        assert raw.crc24(b) == BTLE.compute_crc(b)


def test_pcapng_reader_and_nordic(tmp_path):
    from test_remoteid import BLE_ADDR  # noqa: F401

    ll = bytes(ble_legacy(encode_location(**LOCATION)))[10:]
    p = tmp_path / "n.pcapng"
    from scapy.packet import Raw
    w = PcapNgWriter(str(p))
    for i in range(3):
        pkt = Raw(nordic(ll))
        pkt.time = 5000.25 + i
        w.linktype = 272
        w.write(pkt)
    w.close()
    a, b = S.decode_capture_scapy(p), D.decode_capture(p)
    assert len(a.rows) == len(b.rows) == 3
    assert all(_same(x, y) for x, y in zip(a.rows, b.rows)) and a.stats == b.stats


def test_system_message_category_class_and_time_stamp():
    t_sys = 239_846_400                           # 2026-08-08 00:00:00 UTC from 2019-01-01
    import struct
    m = bytearray(encode_system(45.5, 6.1, classification_type=1, category=2, ua_class=4))
    struct.pack_into("<I", m, 20, t_sys + 1234)
    d = D.decode_message(bytes(m))
    assert (d["ua_category"], d["ua_class"]) == ("specific", "C3")
    assert d["system_time_utc_s"] == D.ODID_EPOCH_UNIX_S + t_sys + 1234
    # not EU: category and class are blank
    d = D.decode_message(encode_system(45.5, 6.1, classification_type=0, category=2,
                                       ua_class=4))
    assert d["ua_category"] == "" and math.isnan(d["system_time_utc_s"])


def test_location_hour_anchored_by_system_time_stamp(tmp_path):
    import struct
    utc_sys = D.ODID_EPOCH_UNIX_S + 239_846_400 + 3599      # 23:59:59 one second before
    m = bytearray(encode_system(45.5, 6.1))
    struct.pack_into("<I", m, 20, utc_sys - D.ODID_EPOCH_UNIX_S)
    loc_before = encode_location(**{**LOCATION, "ts_hour_s": 3598.5})
    loc_after = encode_location(**{**LOCATION, "ts_hour_s": 1.5})   # past the full hour
    frames = [beacon(encode_pack([loc_before])), beacon(encode_pack([bytes(m)])),
              beacon(encode_pack([loc_after]))]
    d = D.decode_capture(write(tmp_path, "s.pcap", frames, linktype=127))
    loc = [r for r in d.rows if r["msg_type"] == "location"]
    # frames are 0.5 s apart (write()): the first Location is anchored by the later System
    assert loc[0]["ts_utc_s"] == pytest.approx(utc_sys - 0.5, abs=0.01)
    assert loc[1]["ts_utc_s"] == pytest.approx(utc_sys + 2.5, abs=0.01)
    assert D.anchor_utc(math.nan, 0, 1, 0) != D.anchor_utc(math.nan, 0, 1, 0)   # NaN


def test_coordinates_are_their_decimal_value():
    d = D.decode_message(encode_location(45.5457468, 6.1234567))
    assert repr(d["lat_deg"]) == "45.5457468" and repr(d["lon_deg"]) == "6.1234567"


@pytest.mark.slow
def test_other_traffic_passes_at_20000_frames_per_second(tmp_path):
    """issue 19 item 8: a capture full of other traffic, dropped by the raw pre-check."""
    other = []
    for i in range(200):
        mac = f"02:00:00:00:{i // 256:02x}:{i % 256:02x}"
        other.append(RadioTap(present="dBm_AntSignal", dBm_AntSignal=-60)
                     / Dot11(type=0, subtype=8, addr1="ff:ff:ff:ff:ff:ff", addr2=mac,
                             addr3=mac) / Dot11Beacon()
                     / Dot11Elt(ID=0, info=f"cafe-wifi-{i}".encode())
                     / Dot11Elt(ID=1, info=b"\x82\x84\x8b\x96")
                     / Dot11Elt(ID=221, info=b"\x00\x50\xf2\x02" + b"\x00" * 20))
    import struct
    n = 40_000
    frames = [bytes(f) for f in other]
    odid = bytes(beacon(encode_pack([encode_location(**LOCATION)])))
    path = tmp_path / "busy.pcap"
    with open(path, "wb") as fh:                  # a plain pcap, radiotap link type
        fh.write(struct.pack("<IHHiIII", 0xA1B2C3D4, 2, 4, 0, 0, 65535, 127))
        for i in range(n):
            f = odid if i == n // 2 else frames[i % len(frames)]
            fh.write(struct.pack("<IIII", 1000 + i // 1000, (i % 1000) * 1000, len(f),
                                 len(f)) + f)
    best = 0.0
    for _ in range(3):
        t0 = time.perf_counter()
        d = D.decode_capture(path)
        best = max(best, n / (time.perf_counter() - t0))
    assert d.stats.frames_read == n and len(d.rows) == 1
    assert d.stats.frames_skipped == Counter(no_odid=n - 1)
    print(f"other traffic: {best:.0f} frames/s")
    assert best >= 20_000, f"{best:.0f} frames/s"


@needs_shared
def test_engine_scapy_is_deprecated_and_served_by_the_raw_path():
    name = NAMES[0]
    with pytest.warns(DeprecationWarning, match="engine='scapy'"):
        old = D.decode_capture(SHARED / name, engine="scapy")
    new = D.decode_capture(SHARED / name)
    assert len(old.rows) == len(new.rows) > 0 and old.stats == new.stats
    with pytest.raises(InputError, match="'engine' parameter"):
        D.decode_capture(SHARED / name, engine="fast")
