"""Remote ID (Open Drone ID): decoding real captures and scapy-built fixtures, the
measurement log, and TAD screening of the claims (synthetic demo included)."""

from __future__ import annotations

import hashlib
import json
import math
import struct
from collections import Counter

import numpy as np
import pytest

pytest.importorskip("scapy")
pytest.importorskip("pymap3d")

import _scapy_framing as S
from scapy.layers.bluetooth import EIR_Hdr, EIR_ServiceData16BitUUID
from scapy.layers.bluetooth4LE import BTLE, BTLE_ADV, BTLE_ADV_NONCONN_IND, BTLE_RF
from scapy.layers.dot11 import (
    Dot11,
    Dot11Action,
    Dot11Beacon,
    Dot11Elt,
    Dot11EltVendorSpecific,
    RadioTap,
)
from scapy.packet import Raw
from scapy.utils import PcapNgWriter, wrpcap

from trustloc.data import find
from trustloc.detectors.tad import TADParams
from trustloc.remoteid import decode as D
from trustloc.remoteid.encode import (
    encode_basic_id,
    encode_location,
    encode_operator_id,
    encode_pack,
    encode_self_id,
    encode_system,
)

SHARED = find("remoteid")
needs_shared = pytest.mark.skipif(SHARED is None or not (SHARED / "odid_wifi_sample.pcap")
                                  .exists(), reason="shared Remote ID captures not present")
MAC = "84:cc:a8:00:00:01"
BLE_ADDR = "c0:11:22:33:44:55"


# ------------------------------------------------------------------------------ fixtures
def beacon(payload: bytes, counter: int = 5, mac: str = MAC, rssi: int = -47):
    """A radiotap Beacon with the Open Drone ID vendor element (OUI FA-0B-BC, type 0x0D)."""
    return (RadioTap(present="dBm_AntSignal", dBm_AntSignal=rssi)
            / Dot11(type=0, subtype=8, addr1="ff:ff:ff:ff:ff:ff", addr2=mac, addr3=mac)
            / Dot11Beacon() / Dot11Elt(ID=0, info=b"DRONE")
            / Dot11EltVendorSpecific(oui=0xFA0BBC, info=bytes([0x0D, counter]) + payload))


def sda(info: bytes, *, control: int = 0x10, service_id: bytes = D.NAN_SERVICE_ID,
        binding: bytes | None = None, mfilter: bytes | None = None,
        srf: bytes | None = None) -> bytes:
    """A NAN Service Descriptor attribute (ID 0x03)."""
    body = service_id + bytes([1, 0, control])
    if binding is not None:
        body += binding
    if mfilter is not None:
        body += bytes([len(mfilter)]) + mfilter
    if srf is not None:
        body += bytes([len(srf)]) + srf
    if control & 0x10:
        body += bytes([len(info)]) + info
    return bytes([0x03]) + struct.pack("<H", len(body)) + body


def nan_frame(attrs: bytes, mac: str = MAC, rssi: int = -51):
    """A radiotap NAN Service Discovery Frame (public action, vendor specific, WFA NAN)."""
    return (RadioTap(present="dBm_AntSignal", dBm_AntSignal=rssi)
            / Dot11(type=0, subtype=13, addr1="51:6f:9a:01:00:00", addr2=mac,
                    addr3="50:6f:9a:01:00:00")
            / Dot11Action(category=4) / Raw(bytes([0x09]) + D.WFA_OUI + bytes([0x13]) + attrs))


def ble_legacy(msg: bytes, counter: int = 3, addr: str = BLE_ADDR, rssi: int = -66):
    """A Bluetooth 4 legacy ADV_NONCONN_IND with ODID service data, LL with PHDR (256)."""
    return (BTLE_RF(signal=rssi, sig_power_valid=1, crc_checked=1, crc_valid=1)
            / BTLE() / BTLE_ADV(TxAdd=1)
            / BTLE_ADV_NONCONN_IND(AdvA=addr, data=[
                EIR_Hdr() / EIR_ServiceData16BitUUID(svc_uuid=0xFFFA)
                / Raw(bytes([0x0D, counter]) + msg)]))


def nordic(ll: bytes, *, rssi: int = 70, flags: int = 0x01, channel: int = 37) -> bytes:
    """A Nordic BLE sniffer (protocol 3) record around a link-layer packet."""
    hdr = bytes([10, flags, channel, rssi, 0, 0]) + b"\x00" * 4
    body = hdr + ll
    return bytes([0x01]) + struct.pack("<H", len(body)) + bytes([3]) + b"\x00\x00" + \
        bytes([0x02]) + body


def write(tmp_path, name, frames, linktype=None):
    p = tmp_path / name
    pkts = []
    for i, f in enumerate(frames):
        pkt = Raw(f) if isinstance(f, bytes) else f
        pkt.time = 1000.0 + 0.5 * i
        pkts.append(pkt)
    wrpcap(str(p), pkts, linktype=linktype)
    return p


LOCATION = dict(lat_deg=48.1351253, lon_deg=11.5819806, alt_m=612.5, alt_baro_m=605.0,
                height_m=87.5, speed_mps=12.25, vspeed_mps=-1.5, direction_deg=271.0,
                h_accuracy=10, v_accuracy=4, speed_accuracy=3, ts_hour_s=1834.7,
                ts_accuracy=2)


def _check_location(r):
    assert r["msg_type"] == "location"
    assert r["lat_deg"] == pytest.approx(48.1351253, abs=1e-9)
    assert r["lon_deg"] == pytest.approx(11.5819806, abs=1e-9)
    assert r["alt_m"] == 612.5 and r["alt_baro_m"] == 605.0 and r["height_m"] == 87.5
    assert r["speed_mps"] == 12.25 and r["vspeed_mps"] == -1.5
    assert r["direction_deg"] == 271.0
    assert r["h_accuracy_m"] == 10.0 and r["v_accuracy_m"] == 10.0
    assert r["speed_accuracy_mps"] == 1.0
    assert r["ts_hour_s"] == pytest.approx(1834.7) and r["ts_accuracy_s"] == pytest.approx(0.2)
    assert r["status"] == "airborne"


# ------------------------------------------------------------------------------ messages
def test_location_from_hand_packed_bytes():
    """The decoder against bytes packed here from the published layout (not the encoder)."""
    b = bytearray(25)
    b[0] = 0x12                                       # Location, protocol version 2
    b[1] = (2 << 4) | (0 << 2) | (1 << 1) | 0         # airborne, over take-off, EW, ×0.25
    b[2] = 91                                         # 91 + 180 = 271°
    b[3] = 49                                         # 49 × 0.25 = 12.25 m/s
    struct.pack_into("<b", b, 4, -3)                  # -1.5 m/s
    struct.pack_into("<ii", b, 5, 481351253, 115819806)
    struct.pack_into("<HHH", b, 13, 3210, 3225, 2175)  # 605, 612.5, 87.5 m
    b[19] = (4 << 4) | 10
    b[20] = (0 << 4) | 3
    struct.pack_into("<H", b, 21, 18347)
    b[23] = 2
    _check_location(D.decode_message(bytes(b)))
    assert bytes(b) == encode_location(**LOCATION)


def test_location_unknown_values_and_speed_encodings():
    r = D.decode_message(encode_location(None, None))
    for k in ("lat_deg", "lon_deg", "alt_m", "alt_baro_m", "height_m", "speed_mps",
              "vspeed_mps", "direction_deg", "h_accuracy_m", "ts_hour_s"):
        assert math.isnan(r[k]), k
    for s in (0.0, 63.75, 64.5, 120.0, 254.25):
        assert D.decode_message(encode_location(1.0, 1.0, speed_mps=s))["speed_mps"] == s
    for d in (0.0, 179.0, 180.0, 359.0):
        assert D.decode_message(encode_location(1.0, 1.0, direction_deg=d))[
            "direction_deg"] == d
    for v in (-62.0, 0.5, 62.0):
        assert D.decode_message(encode_location(1.0, 1.0, vspeed_mps=v))["vspeed_mps"] == v


def test_other_messages_and_pack():
    pack = encode_pack([encode_basic_id("SN-12345"), encode_self_id("survey"),
                        encode_system(48.1, 11.5, operator_alt_m=520.0, area_radius_m=250,
                                      classification_type=1, category=1, ua_class=2),
                        encode_operator_id("DEU-OP-42")])
    m = D.decode_payload(pack)
    assert [x["msg_type"] for x in m] == ["basic_id", "self_id", "system", "operator_id"]
    assert [x["pack_index"] for x in m] == [0, 1, 2, 3]
    assert m[0]["text"] == "SN-12345" and m[0]["id_type"] == "serial_number"
    assert m[1]["text"] == "survey"
    assert m[2]["operator_lat_deg"] == pytest.approx(48.1, abs=1e-9)
    assert m[2]["operator_alt_m"] == 520.0 and m[2]["area_radius_m"] == 250.0
    assert m[2]["classification_type"] == 1
    assert m[3]["text"] == "DEU-OP-42"


@pytest.mark.parametrize("mutate, reason", [
    (lambda p: p[:1] + bytes([24]) + p[2:], "malformed"),             # message size 24
    (lambda p: p[:2] + bytes([10]) + p[3:], "malformed"),             # 10 > 9 messages
    (lambda p: p[:2] + bytes([3]) + p[3:], "truncated"),              # 3 declared, 2 there
    (lambda p: p[:40], "truncated"),                                   # cut inside message 2
    (lambda p: p[:2], "truncated"),                                    # cut header
])
def test_corrupt_message_packs(mutate, reason):
    pack = encode_pack([encode_basic_id("A"), encode_location(1.0, 2.0)])
    with pytest.raises(D.MessageError) as exc:
        D.decode_payload(mutate(pack))
    assert exc.value.reason == reason


def test_pack_skips_bad_members_and_counts():
    unknown = bytes([0x72]) + bytes(24)               # type 7: not defined
    future = bytes([0x13]) + bytes(24)                # Location, protocol version 3
    nested = encode_pack([encode_basic_id("X")])[:25]
    pack = encode_pack([encode_basic_id("OK1"), unknown, future, nested,
                        encode_location(1.0, 2.0)])
    skipped = Counter()
    m = D.decode_payload(pack, skipped)
    assert [x["msg_type"] for x in m] == ["basic_id", "location"]
    assert [x["pack_index"] for x in m] == [0, 4]
    assert skipped == Counter(unknown_type=1, unsupported_version=1, malformed=1)
    assert D.decode_payload(encode_pack([])) == []


def test_nan_service_id_is_the_hash_of_the_service_name():
    assert D.NAN_SERVICE_ID == hashlib.sha256(b"org.opendroneid.remoteid").digest()[:6]
    assert D.NAN_SERVICE_ID.hex() == "8869199d9209"


def test_sigma_p_from_accuracy():
    s = 3.0
    h = s * math.sqrt(-2 * math.log(0.05))
    assert D.sigma_p_from_accuracy(h, 1.959963984540054 * s) == pytest.approx(math.sqrt(3) * s)
    assert D.sigma_p_from_accuracy(h) == pytest.approx(math.sqrt(3) * s)   # isotropic
    # the 95 % radial quantile of the 2-D Gaussian it assumes is the bound (Monte Carlo)
    rng = np.random.default_rng(3)
    sh = D.sigma_p_from_accuracy(10.0, 10.0 * 1.959963984540054 / math.sqrt(
        -2 * math.log(0.05)))
    e = rng.standard_normal((200_000, 2)) * (sh / math.sqrt(3))
    assert np.quantile(np.hypot(e[:, 0], e[:, 1]), 0.95) == pytest.approx(10.0, rel=0.01)
    with pytest.raises(ValueError, match="h_accuracy_m"):
        D.sigma_p_from_accuracy(float("nan"))


# ------------------------------------------------------------------------------ framing
def test_wifi_beacon_fixture_round_trip(tmp_path):
    pack = encode_pack([encode_basic_id("SN-77"), encode_location(**LOCATION)])
    p = write(tmp_path, "b.pcap", [beacon(pack, counter=9)])
    d = D.decode_capture(p)
    assert d.stats.frames_read == 1 and d.stats.frames_with_odid == 1
    assert [r["msg_type"] for r in d.rows] == ["basic_id", "location"]
    r = d.rows[1]
    _check_location(r)
    assert r["transport"] == "wifi_beacon" and r["sender_id"] == MAC
    assert r["rssi_dbm"] == -47.0 and r["counter"] == 9 and r["uas_id"] == "SN-77"
    assert r["t_s"] == pytest.approx(1000.0)


def test_nan_fixtures_edge_cases(tmp_path):
    info = bytes([4]) + encode_pack([encode_location(**LOCATION)])
    other = bytes([0x00, 0x02, 0x00, 0x01, 0x02])          # a master indication attribute
    frames = [
        nan_frame(sda(info)),                                                  # plain
        nan_frame(other + sda(info, control=0x10 | 0x40 | 0x04 | 0x08, binding=b"\x01\x00",
                              mfilter=b"\x02ab", srf=b"\x00")),                # options
        nan_frame(sda(info, service_id=b"\x01\x02\x03\x04\x05\x06")),          # foreign
        nan_frame(sda(info, control=0x00)),                                    # no info
        nan_frame(sda(info)[:-10]),                                            # cut attr
        nan_frame(sda(info) + sda(bytes([5]) + encode_pack([encode_basic_id("N2")]))),
    ]
    d = D.decode_capture(write(tmp_path, "n.pcap", frames))
    st = d.stats
    assert st.frames_read == 6 and st.frames_with_odid == 3
    assert st.frames_skipped == Counter(no_odid=2, truncated=1)
    assert [(r["frame"], r["msg_type"]) for r in d.rows] == [
        (1, "location"), (2, "location"), (6, "location"), (6, "basic_id")]
    for r in d.rows[:3]:
        _check_location(r)
        assert r["transport"] == "wifi_nan" and r["counter"] == 4 and r["rssi_dbm"] == -51.0
    assert {r["uas_id"] for r in d.rows} == {"N2"}       # carried to the earlier frames


def test_ble_legacy_fixtures_phdr_and_nordic(tmp_path):
    msgs = [encode_basic_id("BT4-SERIAL-1"), encode_location(**LOCATION)]
    frames = [ble_legacy(m, counter=i, rssi=-66) for i, m in enumerate(msgs)]
    d = D.decode_capture(write(tmp_path, "l.pcap", frames, linktype=256))
    assert d.stats.frames_with_odid == 2
    assert [r["transport"] for r in d.rows] == ["ble_legacy"] * 2
    assert {r["sender_id"] for r in d.rows} == {BLE_ADDR}
    assert [r["rssi_dbm"] for r in d.rows] == [-66.0, -66.0]
    _check_location(d.rows[1])
    assert d.rows[1]["uas_id"] == "BT4-SERIAL-1" and d.rows[1]["counter"] == 1
    # the same advertisements behind a Nordic sniffer header, in a pcapng file
    ll = [bytes(f)[10:] for f in frames]
    p = tmp_path / "l.pcapng"
    w = PcapNgWriter(str(p))
    w.linktype = 272
    for i, b in enumerate(ll):
        pkt = Raw(nordic(b, rssi=71))
        pkt.time = 5.0 + i
        w.write(pkt)
    w.close()
    d2 = D.decode_capture(p)
    assert d2.stats.linktypes == Counter({272: 2})
    assert [r["rssi_dbm"] for r in d2.rows] == [-71.0, -71.0]
    assert [r["t_s"] for r in d2.rows] == [5.0, 6.0]
    _check_location(d2.rows[1])


def test_ble_crc_errors_are_skipped(tmp_path):
    good = bytes(ble_legacy(encode_location(**LOCATION)))
    flipped = bytearray(good)
    flipped[30] ^= 0x40                                  # a payload bit: CRC-24 mismatch
    flagged = bytes(BTLE_RF(signal=-60, sig_power_valid=1, crc_checked=1, crc_valid=0)) + \
        good[10:]                                         # sniffer says CRC bad
    d = D.decode_capture(write(tmp_path, "c.pcap", [good, bytes(flipped), flagged],
                               linktype=256))
    assert d.stats.frames_skipped == Counter(crc_error=2)
    assert len(d.rows) == 1
    # 802.11: radiotap's bad-FCS flag
    from scapy.layers.dot11 import Dot11FCS

    pack = encode_pack([encode_location(1.0, 2.0)])
    mk = lambda fl: (RadioTap(present="Flags+dBm_AntSignal", Flags=fl, dBm_AntSignal=-40)
                     / Dot11FCS(type=0, subtype=8, addr2=MAC) / Dot11Beacon()
                     / Dot11EltVendorSpecific(oui=0xFA0BBC, info=bytes([0x0D, 1]) + pack))
    d = D.decode_capture(write(tmp_path, "f.pcap", [mk("FCS"), mk("FCS+badFCS")]))
    assert d.stats.frames_skipped == Counter(crc_error=1) and len(d.rows) == 1


def test_missing_scapy_is_one_clear_error(monkeypatch):
    import sys

    from trustloc.errors import ConfigError

    monkeypatch.setitem(sys.modules, "scapy", None)
    with pytest.raises(ConfigError, match=r"pip install 'trustloc\[remoteid\]'"):
        D.require_scapy()


def test_ranging_toml(tmp_path):
    from trustloc.errors import ConfigError
    from trustloc.remoteid.screen import load_ranging

    (tmp_path / "a.toml").write_text('n_p = 2.5\np0_dbm = -45.0\nlog_base = "10"\n')
    m = load_ranging(tmp_path / "a.toml")
    assert (m.n_p, m.p0_dbm, m.log_base) == (2.5, -45.0, "10")
    (tmp_path / "b.toml").write_text('[ranging]\nnp = 2.5\n')
    with pytest.raises(ConfigError, match="b.toml"):
        load_ranging(tmp_path / "b.toml")


def test_truncated_and_foreign_frames_never_crash(tmp_path):
    rng = np.random.default_rng(7)
    pack = encode_pack([encode_basic_id("T"), encode_location(**LOCATION)])
    full = [bytes(beacon(pack)), bytes(nan_frame(sda(bytes([1]) + pack))),
            bytes(ble_legacy(encode_location(**LOCATION)))[:]]
    lts = [127, 127, 256]
    for f, lt in zip(full, lts):
        for n in range(len(f)):
            try:
                S.frame_containers(f[:n], lt)
            except D._Skip as exc:
                assert exc.reason in D.FRAME_SKIP_REASONS
    for lt in D.SUPPORTED_LINKTYPES:
        for _ in range(150):
            junk = rng.integers(0, 256, rng.integers(0, 120)).astype(np.uint8).tobytes()
            try:
                S.frame_containers(junk, lt)
            except D._Skip as exc:
                assert exc.reason in D.FRAME_SKIP_REASONS
    # cut frames in a capture and an unsupported link type are counted, not fatal
    frames = [full[0][: len(full[0]) - 20], full[0]]
    d = D.decode_capture(write(tmp_path, "t.pcap", frames, linktype=127))
    assert d.stats.frames_skipped == Counter(truncated=1) and d.stats.frames_with_odid == 1
    d = D.decode_capture(write(tmp_path, "e.pcap", [b"\x00" * 40], linktype=1))
    assert d.stats.frames_skipped == Counter(unsupported_linktype=1)


def test_unreadable_tail_and_bad_files(tmp_path):
    p = write(tmp_path, "g.pcap", [beacon(encode_pack([encode_location(1.0, 2.0)]))] * 3)
    raw = p.read_bytes()
    (tmp_path / "cut.pcap").write_bytes(raw[:-30] + b"\xff" * 5)
    d = D.decode_capture(tmp_path / "cut.pcap")
    assert d.stats.frames_with_odid == 2                 # the last record is incomplete
    (tmp_path / "x.pcap").write_bytes(b"not a capture at all")
    with pytest.raises(ValueError, match="not a pcap"):
        D.decode_capture(tmp_path / "x.pcap")
    with pytest.raises(ValueError, match="No such capture"):
        D.decode_capture(tmp_path / "missing.pcap")


# ------------------------------------------------------------------------------ shared
@pytest.fixture(scope="module")
def shared():
    names = ("odid_wifi_sample.pcap", "odid_wifi_bcn_sample.pcap", "odid_bt5_lr_sample.pcapng")
    return {n: D.decode_capture(SHARED / n) for n in names}


def _per(d):
    return Counter((r["transport"], r["msg_type"]) for r in d.rows)


@needs_shared
def test_shared_wifi_sample(shared):
    d = shared["odid_wifi_sample.pcap"]
    st = d.stats
    assert st.frames_read == 63 and st.frames_with_odid + st.frames_skipped["no_odid"] == 63
    c = _per(d)
    assert c[("wifi_nan", "location")] > 0 and c[("wifi_beacon", "location")] > 0
    assert sum(v for (t, m), v in c.items() if m == "basic_id") == 0   # it sends none
    assert {r["sender_id"] for r in d.rows} == {"84:cc:a8:60:43:24"}
    # per-transport counts as documented in docs/real-data.md (regression)
    assert c == Counter({("wifi_beacon", "location"): 15, ("wifi_nan", "location"): 16,
                         ("wifi_beacon", "self_id"): 2, ("wifi_nan", "self_id"): 2,
                         ("wifi_beacon", "system"): 2, ("wifi_nan", "system"): 2,
                         ("wifi_beacon", "operator_id"): 2, ("wifi_nan", "operator_id"): 1})
    locs = [r for r in d.rows if r["msg_type"] == "location"]
    assert all(r["speed_mps"] == 20.5 for r in locs)      # README: constant 20.5 m/s
    # the two transports carry the same Location under the same counter
    by = {}
    for r in locs:
        by.setdefault(r["counter"], {})[r["transport"]] = (r["lat_deg"], r["lon_deg"])
    both = [v for v in by.values() if len(v) == 2]
    assert len(both) >= 10 and all(v["wifi_nan"] == v["wifi_beacon"] for v in both)
    # claims lie near the operator position of the System messages
    op = [r for r in d.rows if r["msg_type"] == "system"][0]
    for r in locs:
        dn = (r["lat_deg"] - op["operator_lat_deg"]) * 111_000
        de = (r["lon_deg"] - op["operator_lon_deg"]) * 111_000 * math.cos(math.radians(45.5))
        assert math.hypot(dn, de) < 500
    rssi = sorted(r["rssi_dbm"] for r in d.rows)
    assert -39 <= rssi[1] and rssi[-1] <= -33           # README range, one outlier at -89
    assert rssi[0] == -89.0


@needs_shared
def test_shared_wifi_beacon_sample(shared):
    d = shared["odid_wifi_bcn_sample.pcap"]
    assert d.stats.frames_read == 21 and d.stats.frames_with_odid == 21
    c = _per(d)
    assert c == Counter({("wifi_beacon", m): 21 for m in ("basic_id", "location", "self_id",
                                                          "system", "operator_id")})
    assert {r["uas_id"] for r in d.rows} == {"MFG1A0123456789"}
    assert all(-35 <= r["rssi_dbm"] <= -31 for r in d.rows)


@needs_shared
def test_shared_bt5_long_range(shared):
    from scapy.layers.bluetooth4LE import BTLE

    d = shared["odid_bt5_lr_sample.pcapng"]
    st = d.stats
    raw = (SHARED / "odid_bt5_lr_sample.pcapng").read_bytes()
    assert st.frames_read == 274 and st.linktypes == Counter({272: 274})
    c = _per(d)
    assert set(t for t, _ in c) == {"ble_long_range"}
    assert c[("ble_long_range", "location")] > 0 and c[("ble_long_range", "basic_id")] > 0
    assert c == Counter({("ble_long_range", "basic_id"): 225, ("ble_long_range", "location"): 222,
                         ("ble_long_range", "self_id"): 216, ("ble_long_range", "system"): 207,
                         ("ble_long_range", "operator_id"): 199})          # as documented
    assert {r["uas_id"] for r in d.rows} == {"SSEVTFG93700070"}
    assert b"SSEVTFG93700070" in raw
    assert {r["phy"] for r in d.rows} == {"coded"}
    locs = [r for r in d.rows if r["msg_type"] == "location"]
    assert all(math.isnan(r["lat_deg"]) for r in locs)   # README: no GNSS fix
    assert all(-62 <= r["rssi_dbm"] <= -52 for r in d.rows)
    # the framing offsets (Nordic header, coding indicator) are right: the CRC-24 recomputed
    # over each PDU matches exactly where the sniffer's CRC-OK flag is set
    from scapy.utils import RawPcapReader

    agree = bad = 0
    for data, _ in RawPcapReader(str(SHARED / "odid_bt5_lr_sample.pcapng")):
        ll, _, _, phy, ok = S.nordic_header(data)
        off = 5 if phy == "coded" else 4
        n = ll[off + 1]
        match = BTLE.compute_crc(ll[off: off + 2 + n]) == ll[off + 2 + n: off + 5 + n]
        agree += match == ok
        bad += not ok
    assert agree == 274 and bad > 0
    assert st.frames_skipped == Counter(crc_error=bad)
    assert st.empty_packs > 0 and st.frames_with_odid == 274 - bad


# ------------------------------------------------------------------------------ log, CLI
def test_measurements_read_back_with_the_log_reader(tmp_path):
    from trustloc.io.log import read_log, write_log
    from trustloc.remoteid.screen import location_log

    frames = [beacon(encode_pack([encode_location(48.0 + 1e-4 * i, 11.0, alt_m=500.0 + i,
                                                  h_accuracy=10, v_accuracy=4)]),
                     rssi=-60 - i) for i in range(5)]
    frames.append(beacon(encode_pack([encode_location(None, None)])))
    d = D.decode_capture(write(tmp_path, "m.pcap", frames))
    log, counts = location_log(d.rows, origin=(48.0, 11.0, 500.0))
    assert counts["rows"] == 5 and counts["skipped_no_fix"] == 1
    write_log(log, tmp_path / "measurements.csv")
    back = read_log(tmp_path / "measurements.csv")
    assert len(back) == 5 and back.origin == {"lat_deg": 48.0, "lon_deg": 11.0, "alt_m": 500.0}
    assert back.targets() == ["rx0"] and back.anchors() == [MAC]
    np.testing.assert_allclose(back.rssi_dbm, [-60, -61, -62, -63, -64])
    # north offsets of 1e-4 deg of latitude: about 11.1 m each
    np.testing.assert_allclose(back.anchor_pos_m[:, 1], 11.12 * np.arange(5), rtol=2e-3)
    np.testing.assert_allclose(back.anchor_pos_m[:, 2], np.arange(5), atol=0.02)
    np.testing.assert_allclose(back.anchor_sigma_m, D.sigma_p_from_accuracy(10.0, 10.0))


def test_cli_end_to_end(tmp_path, capsys):
    from trustloc.cli import main

    frames = [beacon(encode_pack([encode_basic_id("SN-CLI"),
                                  encode_location(48.0 + 2e-5 * i, 11.0, alt_m=600.0,
                                                  height_m=100.0, h_accuracy=11,
                                                  v_accuracy=5)]), rssi=-80)
              for i in range(6)]
    cap = write(tmp_path, "cli.pcap", frames)
    toml = tmp_path / "ranging.toml"
    toml.write_text('[ranging]\nn_p = 2.0\np0_dbm = -40.0\nlog_base = "10"\n')
    out = tmp_path / "out"
    rc = main(["remoteid", str(cap), "--out", str(out), "--receiver", "48.0,11.0,500.0",
               "--ranging", str(toml), "--quiet"])
    assert rc == 0
    s = json.loads((out / "summary.json").read_text())
    c = s["captures"]["cli.pcap"]
    assert c["messages_per_transport"]["wifi_beacon"]["location"] == 6
    assert c["rssi_dbm"]["all"]["min"] == -80.0
    assert s["measurements"]["rows"] == 6
    # range from RSSI through the given model: 10^((-40 + 80) / 20) = 100 m
    rows = (out / "measurements.csv").read_text().splitlines()
    assert rows[1].split(",")[0] and "range_m" in rows[1]
    assert float(rows[2].split(",")[rows[1].split(",").index("range_m")]) == \
        pytest.approx(100.0)
    assert s["screening"]["senders"][MAC]["per_receiver"]["rx0"]["evaluations"] >= 3
    assert (out / "screening.csv").exists() and (out / "messages.csv").exists()
    assert main(["remoteid", str(cap), "--out", str(out), "--receiver", "1,2"]) == 1
    assert main(["remoteid", str(cap), "--out", str(out), "--receiver", "1,2,3",
                 "--receiver", "4,5,6"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(e.startswith("trustloc: error:") for e in err)


# ------------------------------------------------------------------------------ screening
def _log(t, rx_ids, anchors, pos, rssi, sigma):
    from trustloc.io.log import MeasurementLog

    n = len(t)
    return MeasurementLog(t_s=np.asarray(t, float), target_id=np.array(rx_ids, dtype=object),
                          anchor_id=np.array(anchors, dtype=object),
                          anchor_pos_m=np.asarray(pos, float), range_m=np.full(n, np.nan),
                          rssi_dbm=np.asarray(rssi, float),
                          anchor_sigma_m=np.asarray(sigma, float))


def test_screening_zero_noise_honest_vs_offset_and_circle():
    """Noise-free RSSI: honest claims are never penalised, a claim 150 m off is penalised
    every epoch (reputation 1 → 0.2 → 0), and a claim moved along the receiver's range
    sphere is invisible to that receiver (the RSSI-only ambiguity)."""
    from trustloc.models.ranging import RangingModel, mean_rssi_dbm
    from trustloc.remoteid.screen import screen_log

    model = RangingModel(log_base="10", sigma_r_min_db=0.0, sigma_r_max_db=0.0)
    rx = np.array([0.0, 0.0, 2.0])
    T = 8
    truth = np.array([[40.0 + 3 * k, 30.0, 50.0] for k in range(T)])
    d = np.linalg.norm(truth - rx, axis=1)
    p = mean_rssi_dbm(d, model)
    ang = np.radians(70.0)
    rot = np.array([[math.cos(ang), -math.sin(ang), 0], [math.sin(ang), math.cos(ang), 0],
                    [0, 0, 1]])
    circle = rx + (truth - rx) @ rot.T                  # same distance, another bearing
    offset = truth + np.array([0.0, 150.0, 0.0])
    t = np.repeat(np.arange(T, dtype=float), 3)
    anchors = ["honest", "offset", "circle"] * T
    pos = np.stack([truth, offset, circle], axis=1).reshape(-1, 3)
    log = _log(t, ["rx"] * (3 * T), anchors, pos, np.repeat(p, 3), np.full(3 * T, 1.0))
    res = screen_log(log, {"rx": rx}, model)
    k = {s: i for i, s in enumerate(res.senders)}
    assert not res.flagged[:, 0, k["honest"]].any()
    assert not res.flagged[:, 0, k["circle"]].any()
    assert res.flagged[:, 0, k["offset"]].all()
    np.testing.assert_allclose(res.reputation[:3, 0, k["offset"]], [0.2, 0.0, 0.0], atol=1e-12)
    assert (res.reputation[:, 0, k["honest"]] == 1.0).all()
    # ξ recorded per evaluation equals an independent computation of alg:TDAD's CDF
    from scipy.special import ndtr

    from trustloc.models.combined import link_stats

    for r in res.rows:
        mu, sf = link_stats(r["range_m"], r["sigma_p_m"], model)
        e = abs(r["claimed_dist_m"] - r["range_m"] + float(mu))
        z = ndtr(e / max(float(sf), math.sqrt(0.1)))
        if TADParams().cdf_reading == "two_sided":     # alg:TDAD's CDF of the folded Ê
            z = 2.0 * z - 1.0
        assert r["xi"] == pytest.approx(z, abs=1e-9)


def test_screening_input_errors():
    from trustloc.remoteid.screen import screen_log

    log = _log([0.0], ["rx"], ["a"], [[1.0, 2.0, 3.0]], [-60.0], [1.0])
    with pytest.raises(ValueError, match="receivers"):
        screen_log(log, {"other": (0, 0, 0)})
    with pytest.raises(ValueError, match="ranging"):
        screen_log(log, {"rx": (0, 0, 0)}, ranging="log10")


def test_synthetic_demo_statistics(tmp_path):
    """SYNTHETIC demo on a decoded claimed track: the ghost spoofer's reputation is far
    below the honest sender's, the honest penalty rate is near TAD's nominal rate (1 − ε^t
    = 5 % under the two-sided CDF reading, 10 % one-sided), the circle spoofer escapes rx0
    but not the others, and a
    6 dB calibration error ruins the honest sender."""
    from trustloc.remoteid.report import plot_demo
    from trustloc.remoteid.screen import DemoParams, synthetic_demo

    frames = []
    for i in range(16):
        lat = 45.545 + 8e-5 * math.sin(i / 3.0)
        lon = -122.972 + 1.1e-4 * math.cos(i / 3.0)
        frames.append(beacon(encode_pack([encode_location(lat, lon, alt_m=237.0,
                                                          height_m=100.0, h_accuracy=9,
                                                          v_accuracy=3)]), counter=i))
    d = D.decode_capture(write(tmp_path, "track.pcap", frames))
    demo = synthetic_demo(d.rows, params=DemoParams(n_runs=40,
                                                    calibration_offsets_db=(0.0, 6.0)))
    assert demo["label"] == "synthetic"
    g, c = demo["statistics"]["ghost"], demo["statistics"]["circle"]
    assert g["honest"]["sender_reputation_mean"] > 0.8
    assert g["spoofer"]["sender_reputation_mean"] < 0.4
    rate = np.mean(g["honest"]["penalty_rate_per_receiver"] +
                   c["honest"]["penalty_rate_per_receiver"])
    tad = TADParams()
    # an honest |Ê| exceeds ε^t's quantile with 1 − ε^t (two-sided ξ) or 2(1 − ε^t) (one-sided)
    nominal = (1.0 - tad.threshold) * (1.0 if tad.cdf_reading == "two_sided" else 2.0)
    assert 0.5 * nominal < rate < 1.5 * nominal
    assert c["spoofer"]["penalty_rate_per_receiver"][0] < 0.1       # on rx0's sphere
    assert max(c["spoofer"]["penalty_rate_per_receiver"][1:]) > 0.5
    assert demo["calibration_sweep"]["+6.0"]["honest"]["sender_reputation_mean"] < 0.3
    assert demo["calibration_sweep"]["+0.0"]["honest"]["sender_reputation_mean"] > 0.8
    plot_demo(demo, tmp_path / "demo.png", dpi=40)
    assert (tmp_path / "demo.png").stat().st_size > 5_000


def test_a_cut_capture_is_said_on_the_terminal(tmp_path, capsys):
    """A capture cut mid-record is read up to the cut, and the summary lines say so (not
    only summary.json)."""
    from trustloc.cli import main

    src = SHARED / "odid_bt5_lr_sample.pcapng"
    if not src.is_file():
        pytest.skip("the shared capture is not here")
    cut = tmp_path / "cut.pcapng"
    cut.write_bytes(src.read_bytes()[:3000])
    assert main(["remoteid", str(cut), "--out", str(tmp_path / "out")]) == 0
    assert "WARNING: read up to an unreadable tail" in capsys.readouterr().out
