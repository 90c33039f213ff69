"""scapy's reader and dissectors as the oracle of trustloc's raw-byte Remote ID framing
(test code, not the library).

The library reads captures and frames records from the bytes (``trustloc.remoteid.raw``).
This module does the same work with scapy (``RawPcapReader``, ``RadioTap``, ``Dot11``,
``BTLE_RF``, ``BTLE``), as the library did before the raw path existed, so the tests can
check that both give the same messages and the same counts. ``decode_capture_scapy`` is the
whole reference path; ``frame_containers`` plugs into ``decode_frame(..., framing=...)``.
"""

from __future__ import annotations

import struct
from pathlib import Path

from trustloc.errors import InputError
from trustloc.remoteid import decode as D
from trustloc.remoteid.decode import (
    BLE_ADV_ACCESS_ADDRESS,
    BLE_EXT_PDU_TYPE,
    BLE_LEGACY_PDU_TYPES,
    LINKTYPE_BLUETOOTH_LE_LL,
    LINKTYPE_BLUETOOTH_LE_LL_WITH_PHDR,
    LINKTYPE_IEEE802_11,
    LINKTYPE_NORDIC_BLE,
    LINKTYPE_RADIOTAP,
    NAN_OUI_TYPE,
    WFA_OUI,
    WIFI_BEACON_OUI,
    WIFI_BEACON_OUI_TYPE,
    CaptureStats,
    _ad_structures,
    _Container,
    _extended_adv,
    _nan_attributes,
    _Skip,
)

_NAN = float("nan")
_PHY_NAMES = {0: "1M", 1: "2M", 2: "coded"}

def iter_records(path: Path, stats: CaptureStats):
    """Yield ``(frame_number, t_s, linktype, data)`` from a pcap or pcapng file."""
    from scapy.error import Scapy_Exception
    from scapy.utils import RawPcapNgReader, RawPcapReader

    try:
        reader = RawPcapReader(str(path))
    except FileNotFoundError:
        raise InputError(f"No such capture file: '{path}'") from None
    except (Scapy_Exception, OSError, struct.error, EOFError) as exc:
        raise InputError(f"{path}: not a pcap or pcapng capture ({exc})") from None
    ng = isinstance(reader, RawPcapNgReader)
    n = 0
    try:
        while True:
            try:
                data, meta = reader._read_packet()
            except EOFError:
                break
            except (Scapy_Exception, OSError, struct.error, ValueError, IndexError,
                    KeyError) as exc:
                stats.unreadable_tail = f"after frame {n}: {exc}"
                break
            if data is None:
                continue
            n += 1
            if ng:
                lt = meta.linktype
                res = meta.tsresol or 1_000_000
                t = ((meta.tshigh << 32) | meta.tslow) / res
                if meta.wirelen is not None and meta.wirelen > len(data):
                    stats.cut_frames += 1
            else:
                lt = reader.linktype
                t = meta.sec + meta.usec * (1e-9 if getattr(reader, "nano", False) else 1e-6)
                if meta.wirelen > meta.caplen:
                    stats.cut_frames += 1
            yield n, float(t), int(lt), bytes(data)
    finally:
        reader.close()




def frame_containers(data: bytes, linktype: int):
    """(containers, rssi_dbm, channel, phy) of one frame, or :class:`_Skip`.

    scapy dissects arbitrary bytes leniently, but its element classes may still raise on
    contradictory content; anything but a deliberate skip is counted ``malformed``.
    """
    try:
        if linktype in (LINKTYPE_RADIOTAP, LINKTYPE_IEEE802_11):
            found, rssi, chan = wifi_containers(data, linktype)
            return found, rssi, chan, ""
        if linktype in (LINKTYPE_NORDIC_BLE, LINKTYPE_BLUETOOTH_LE_LL,
                        LINKTYPE_BLUETOOTH_LE_LL_WITH_PHDR):
            return ble_containers(data, linktype)
    except _Skip:
        raise
    except Exception:
        raise _Skip("malformed") from None
    raise _Skip("unsupported_linktype")




def wifi_containers(data: bytes, linktype: int) -> tuple[list[_Container], float, float]:
    """(containers, rssi_dbm, channel MHz) of an 802.11 frame."""
    from scapy.layers.dot11 import Dot11, Dot11Elt, RadioTap

    rssi, chan = _NAN, _NAN
    try:
        if linktype == LINKTYPE_RADIOTAP:
            if len(data) < 8:
                raise _Skip("truncated")
            (rt_len,) = struct.unpack_from("<H", data, 2)
            if len(data) < rt_len:
                raise _Skip("truncated")
            pkt = RadioTap(data)
            s = getattr(pkt, "dBm_AntSignal", None)
            if s is not None:
                rssi = float(s)
            f = getattr(pkt, "ChannelFrequency", None)
            if f is not None:
                chan = float(f)
            flags = getattr(pkt, "Flags", None)
            if flags is not None and "badFCS" in str(flags):
                raise _Skip("crc_error")
        else:
            pkt = Dot11(data)
        d = pkt.getlayer(Dot11)
    except _Skip:
        raise
    except Exception:                            # scapy could not dissect the header
        raise _Skip("malformed") from None
    if d is None:
        raise _Skip("malformed")
    if d.type != 0:                               # not a management frame
        raise _Skip("no_odid")
    sender = (d.addr2 or "").lower()
    found: list[_Container] = []
    if d.subtype in (5, 8):                       # probe response, beacon
        elt = pkt.getlayer(Dot11Elt)
        while isinstance(elt, Dot11Elt):
            if elt.ID == 221:
                body = bytes(elt)[2:]
                if elt.len is None or len(body) < elt.len:
                    raise _Skip("truncated")
                body = body[:elt.len]
                if body[:3] == WIFI_BEACON_OUI and body[3:4] == bytes([WIFI_BEACON_OUI_TYPE]):
                    if len(body) < 6:
                        raise _Skip("truncated")
                    found.append(_Container("wifi_beacon", sender, body[4], body[5:]))
                elif body[:3] == WFA_OUI and body[3:4] == bytes([NAN_OUI_TYPE]):
                    found.extend(_nan_attributes(body[4:], sender))
            nxt = elt.payload
            elt = nxt if isinstance(nxt, Dot11Elt) else None
    elif d.subtype == 13:                         # action
        body = bytes(d.payload)
        # public action (4), vendor specific (9), Wi-Fi Alliance OUI, NAN
        if len(body) >= 6 and body[0] == 4 and body[1] == 9 and body[2:5] == WFA_OUI \
                and body[5] == NAN_OUI_TYPE:
            found.extend(_nan_attributes(body[6:], sender))
    if not found:
        raise _Skip("no_odid")
    return found, rssi, chan




def nordic_header(data: bytes) -> tuple[bytes, float, float, str, bool]:
    """(LL packet, rssi_dbm, channel, phy, crc_ok) from a Nordic BLE sniffer record."""
    if len(data) < 8:
        raise _Skip("truncated")
    proto, pkt_id = data[3], data[6]
    if proto not in (2, 3):
        raise _Skip("unsupported_format")
    if pkt_id not in (0x02, 0x06):               # not a received-packet event
        raise _Skip("no_odid")
    hlen = data[7]
    if hlen < 10 or len(data) < 7 + hlen:
        raise _Skip("truncated")
    flags, channel, rssi_neg = data[8], data[9], data[10]
    phy = _PHY_NAMES.get((flags >> 4) & 0x07, "other")
    return data[7 + hlen:], -float(rssi_neg), float(channel), phy, bool(flags & 0x01)




def ble_containers(data: bytes, linktype: int) -> tuple[list[_Container], float, float, str]:
    """(containers, rssi_dbm, channel, phy) of a BLE link-layer record."""
    from scapy.layers.bluetooth4LE import BTLE, BTLE_ADV, BTLE_RF

    rssi, chan, phy, crc_flag = _NAN, _NAN, "", None
    if linktype == LINKTYPE_NORDIC_BLE:
        ll, rssi, chan, phy, crc_flag = nordic_header(data)
    elif linktype == LINKTYPE_BLUETOOTH_LE_LL_WITH_PHDR:
        if len(data) < 10:
            raise _Skip("truncated")
        rf = BTLE_RF(data[:10])
        if rf.sig_power_valid:
            rssi = float(rf.signal)
        chan = float(rf.rf_channel)
        phy = {0: "1M", 1: "2M", 2: "coded"}.get(int(rf.phy), "other")
        if rf.crc_checked:
            crc_flag = bool(rf.crc_valid)
        ll = data[10:]
    else:
        ll = data
    if crc_flag is False:
        raise _Skip("crc_error")
    if len(ll) < 4 + 2:
        raise _Skip("truncated")
    if struct.unpack_from("<I", ll, 0)[0] != BLE_ADV_ACCESS_ADDRESS:
        raise _Skip("no_odid")                    # a data-channel packet
    off = 5 if phy == "coded" else 4              # coded PHY: coding indicator after the AA
    if len(ll) < off + 2:
        raise _Skip("truncated")
    length = ll[off + 1]
    pdu = ll[off: off + 2 + length]
    crc = ll[off + 2 + length: off + 5 + length]
    if len(pdu) < 2 + length or len(crc) < 3:
        raise _Skip("truncated")
    if BTLE.compute_crc(pdu) != crc:
        raise _Skip("crc_error")
    pdu_type = pdu[0] & 0x0F
    if pdu_type in BLE_LEGACY_PDU_TYPES:
        if length < 6:
            raise _Skip("truncated")
        try:
            adv = BTLE_ADV(pdu)
            sender = str(adv.payload.AdvA).lower()
        except Exception:
            raise _Skip("malformed") from None
        found = _ad_structures(pdu[8:], "ble_legacy", sender)
    elif pdu_type == BLE_EXT_PDU_TYPE:
        found = _extended_adv(pdu[2:])
    else:
        raise _Skip("no_odid")
    if not found:
        raise _Skip("no_odid")
    return found, rssi, chan, phy




def decode_capture_scapy(path, *, capture: str | None = None) -> D.CaptureDecode:
    """``trustloc.remoteid.decode.decode_capture`` with scapy's reader and framing."""
    p = Path(path)
    stats = CaptureStats(capture=capture or p.name)
    rows: list[dict] = []
    for n, t, lt, data in iter_records(p, stats):
        rows.extend(D.decode_frame(data, lt, t, n, stats, framing=frame_containers))
    D.carry_sender(rows)
    return D.CaptureDecode(rows, stats)
