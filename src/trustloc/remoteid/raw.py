"""The raw-byte fast path: captures and frames to Open Drone ID containers without scapy.

:mod:`trustloc.remoteid.decode` first framed every record with scapy (``RadioTap``,
``Dot11``, ``BTLE``); dissecting a frame that way costs about a millisecond, which caps a
capture at a few hundred frames per second. This module parses the same layers straight
from the bytes, in the order of the layouts (radiotap, IEEE 802.11 management frames,
the Nordic BLE sniffer header, ``LINKTYPE_BLUETOOTH_LE_LL_WITH_PHDR``, the BLE link layer),
and reads pcap / pcapng files itself:

* **pre-check** — after the link header's own integrity flags (radiotap bad FCS, the BLE
  sniffer's CRC flag), a frame is searched for the byte signature of its transport: the
  Beacon vendor element ``FA-0B-BC 0D``, the NAN service ID
  ``SHA-256("org.opendroneid.remoteid")[:6]`` or the BLE service data ``16 FA FF 0D``. A
  frame with none of them is counted ``no_odid`` and dropped before anything else is parsed
  (one ``bytes.find`` per signature, in C);
* **framing** — what remains is parsed as :mod:`~trustloc.remoteid.decode` documents, with
  the same skip reasons; the BLE CRC-24 is a table-driven version of scapy's
  ``BTLE.compute_crc``.

The scapy framing that came first is kept as the test suite's reference
(``tests/_scapy_framing.py``): both give the same messages and counts on the shared real
captures, on every cut of the fixture frames and on random junk.
"""

from __future__ import annotations

import struct

from ..errors import InputError

__all__ = ["iter_capture", "frame_containers", "has_odid_signature", "crc24", "SIGNATURES",
           "CaptureReadError"]

_NAN = float("nan")

LINKTYPE_IEEE802_11 = 105
LINKTYPE_RADIOTAP = 127
LINKTYPE_BLUETOOTH_LE_LL = 251
LINKTYPE_BLUETOOTH_LE_LL_WITH_PHDR = 256
LINKTYPE_NORDIC_BLE = 272

WIFI_BEACON_SIG = b"\xfa\x0b\xbc\x0d"
BLE_SIG = b"\x16\xfa\xff\x0d"


def _nan_service_id() -> bytes:
    import hashlib

    return hashlib.sha256(b"org.opendroneid.remoteid").digest()[:6]


NAN_SIG = _nan_service_id()
#: byte signatures of the transports (any one present: the frame may carry Remote ID)
SIGNATURES = (WIFI_BEACON_SIG, NAN_SIG, BLE_SIG)


class CaptureReadError(Exception):
    """A capture record that cannot be read (the rest of the file is unreadable)."""


class Skip(Exception):
    """A frame that is counted and skipped under ``reason``."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


def has_odid_signature(data: bytes) -> bool:
    """The cheap pre-check: does ``data`` contain any transport's Open Drone ID signature?"""
    return WIFI_BEACON_SIG in data or NAN_SIG in data or BLE_SIG in data


# ------------------------------------------------------------------------------------------
# capture files
# ------------------------------------------------------------------------------------------
def iter_capture(fh, name: str = "capture", start_frame: int = 0):
    """Yield ``(frame_number, t_s, linktype, data, cut)`` from an open pcap / pcapng file.

    Parameters
    ----------
    fh : binary file object, positioned at the start
    name : str
        For error messages.
    start_frame : int
        Frames numbered up to and including this one are read past without being yielded
        (resume).

    Raises
    ------
    InputError
        The file is not a pcap or pcapng capture (bad magic).
    CaptureReadError
        A record cannot be read; raised when reached (the frames before were yielded).
    """
    head = fh.read(4)
    if len(head) < 4:
        raise InputError(f"{name}: not a pcap or pcapng capture (file shorter than 4 bytes)")
    if head == b"\x0a\x0d\x0d\x0a":
        yield from _iter_pcapng(fh, head, name, start_frame)
        return
    magic = head
    if magic in (b"\xd4\xc3\xb2\xa1", b"\x4d\x3c\xb2\xa1"):
        e = "<"
    elif magic in (b"\xa1\xb2\xc3\xd4", b"\xa1\xb2\x3c\x4d"):
        e = ">"
    else:
        raise InputError(f"{name}: not a pcap or pcapng capture (magic {magic.hex()})")
    nano = magic in (b"\x4d\x3c\xb2\xa1", b"\xa1\xb2\x3c\x4d")
    rest = fh.read(20)
    if len(rest) < 20:
        raise InputError(f"{name}: not a pcap or pcapng capture (header cut)")
    linktype = struct.unpack(e + "I", rest[16:20])[0] & 0x0FFFFFFF
    frac = 1e-9 if nano else 1e-6
    hdr = struct.Struct(e + "IIII")
    read = fh.read
    n = 0
    while True:
        h = _read(read, 16, n, "record header", at_end=True)
        if not h:
            return
        sec, usec, caplen, wirelen = hdr.unpack(h)
        if caplen > 262144 * 4:
            raise CaptureReadError(f"after frame {n}: record length {caplen}")
        data = _read(read, caplen, n, "record")
        n += 1
        if n <= start_frame:
            continue
        yield n, float(sec + usec * frac), linktype, data, wirelen > caplen


def _read(read, size: int, n: int, what: str, *, at_end: bool = False) -> bytes:
    """``size`` bytes (with ``at_end``, ``b""`` at the end of the file too); fewer is a
    :class:`CaptureReadError` "after frame ``n``: ``what`` cut"."""
    b = read(size)
    if len(b) < size and not (at_end and not b):
        raise CaptureReadError(f"after frame {n}: {what} cut")
    return b


def _iter_pcapng(fh, first: bytes, name: str, start_frame: int):
    read = fh.read
    rest = read(8)
    if len(rest) < 8:
        raise InputError(f"{name}: not a pcap or pcapng capture (section header cut)")
    bom = rest[4:8]
    if bom == b"\x4d\x3c\x2b\x1a":
        e = "<"
    elif bom == b"\x1a\x2b\x3c\x4d":
        e = ">"
    else:
        raise InputError(f"{name}: not a pcapng capture (byte-order magic {bom.hex()})")
    (blen,) = struct.unpack(e + "I", rest[:4])
    if blen < 28 or blen % 4:
        raise InputError(f"{name}: not a pcapng capture (section header length {blen})")
    read(blen - 12)
    interfaces: list[tuple[int, int]] = []          # (linktype, tsresol)
    u32 = struct.Struct(e + "II")
    n = 0
    t_last = _NAN
    while True:
        h = _read(read, 8, n, "block header", at_end=True)
        if not h:
            return
        btype, blen = u32.unpack(h)
        if blen < 12 or blen % 4 or blen > 64 * 1024 * 1024:
            raise CaptureReadError(f"after frame {n}: block length {blen}")
        body = _read(read, blen - 8, n, "block")[:-4]
        if btype == 0x0A0D0D0A:                              # a new section
            sbom = body[:4]
            e = "<" if sbom == b"\x4d\x3c\x2b\x1a" else ">"
            u32 = struct.Struct(e + "II")
            interfaces = []
        elif btype == 1:                                     # interface description
            if len(body) < 8:
                raise CaptureReadError(f"after frame {n}: interface block cut")
            lt = struct.unpack(e + "H", body[:2])[0]
            interfaces.append((lt, _tsresol(body[8:], e)))
        elif btype in (6, 2):                                # enhanced / obsolete packet
            if len(body) < 20:
                raise CaptureReadError(f"after frame {n}: packet block cut")
            if btype == 6:
                iid, hi, lo, caplen, wirelen = struct.unpack(e + "IIIII", body[:20])
            else:
                iid, _, hi, lo, caplen, wirelen = struct.unpack(e + "HHIIII", body[:20])
            if iid >= len(interfaces):
                raise CaptureReadError(f"after frame {n}: packet of an undeclared interface")
            data = body[20:20 + caplen]
            lt, res = interfaces[iid]
            n += 1
            t_last = ((hi << 32) | lo) / res
            if n <= start_frame:
                continue
            yield n, float(t_last), lt, data, wirelen > len(data)
        elif btype == 3:                                     # simple packet: no time stamp
            if not interfaces or len(body) < 4:
                raise CaptureReadError(f"after frame {n}: simple packet block cut")
            (wirelen,) = struct.unpack(e + "I", body[:4])
            data = body[4:4 + min(wirelen, len(body) - 4)]
            n += 1
            if n <= start_frame:
                continue
            yield n, float(t_last), interfaces[0][0], data, wirelen > len(data)


def _tsresol(opts: bytes, e: str) -> int:
    """The interface's time stamp resolution (ticks per second; default 10^6)."""
    i = 0
    while i + 4 <= len(opts):
        code, olen = struct.unpack(e + "HH", opts[i:i + 4])
        if code == 0:
            break
        if code == 9 and olen == 1 and i + 5 <= len(opts):
            v = opts[i + 4]
            return (2 if v & 128 else 10) ** (v & 127)
        i += 4 + olen + (-olen % 4)
    return 1_000_000


# ------------------------------------------------------------------------------------------
# frames
# ------------------------------------------------------------------------------------------
#: radiotap fields of the first presence word up to the antenna signal: (size, alignment)
_RT_FIELDS = ((8, 8), (1, 1), (1, 1), (4, 2), (2, 1), (1, 1))


def _radiotap(data: bytes):
    """(802.11 frame, rssi_dbm, channel MHz, fcs_included) of a radiotap record."""
    if len(data) < 8:
        raise Skip("truncated")
    (rt_len,) = struct.unpack_from("<H", data, 2)
    if len(data) < rt_len or rt_len < 8:
        raise Skip("truncated")
    (present,) = struct.unpack_from("<I", data, 4)
    off = 8
    p = present
    while p & 0x80000000:                              # extended presence bitmaps
        if off + 4 > rt_len:
            raise Skip("malformed")
        (p,) = struct.unpack_from("<I", data, off)
        off += 4
    rssi, chan, flags = _NAN, _NAN, 0
    for bit, (size, align) in enumerate(_RT_FIELDS):
        if not present & (1 << bit):
            continue
        off += -off % align
        if off + size > rt_len:
            raise Skip("malformed")
        if bit == 1:
            flags = data[off]
        elif bit == 3:
            chan = float(struct.unpack_from("<H", data, off)[0])
        elif bit == 5:
            rssi = float(struct.unpack_from("<b", data, off)[0])
        off += size
    if flags & 0x40:                                   # bad FCS
        raise Skip("crc_error")
    return data[rt_len:], rssi, chan, bool(flags & 0x10)


def _mac(b: bytes) -> str:
    return ":".join(f"{x:02x}" for x in b)


def _mac_le(b: bytes) -> str:
    return ":".join(f"{x:02x}" for x in reversed(b))


def _wifi(data: bytes, linktype: int, make_container, nan_attributes):
    rssi, chan, fcs = _NAN, _NAN, False
    if linktype == LINKTYPE_RADIOTAP:
        frame, rssi, chan, fcs = _radiotap(data)
    else:
        frame = data
    if not (WIFI_BEACON_SIG in frame or NAN_SIG in frame):
        raise Skip("no_odid")
    if fcs:
        frame = frame[:-4]
    if len(frame) < 2:
        raise Skip("malformed")
    fc = frame[0]
    if (fc >> 2) & 3 != 0:                             # not a management frame
        raise Skip("no_odid")
    subtype = fc >> 4
    sender = _mac(frame[10:16]) if len(frame) >= 16 else ""
    found = []
    if subtype in (5, 8):                              # probe response, beacon
        i, n = 36, len(frame)
        while i + 2 <= n:
            eid, elen = frame[i], frame[i + 1]
            body = frame[i + 2: i + 2 + elen]
            i += 2 + elen
            if eid != 221:
                continue
            if len(body) < elen:
                raise Skip("truncated")
            if body[:4] == WIFI_BEACON_SIG:
                if len(body) < 6:
                    raise Skip("truncated")
                found.append(make_container("wifi_beacon", sender, body[4], body[5:]))
            elif body[:4] == b"\x50\x6f\x9a\x13":
                found.extend(nan_attributes(body[4:], sender))
    elif subtype == 13:                                # action
        body = frame[24:]
        if len(body) >= 6 and body[0] == 4 and body[1] == 9 and body[2:6] == b"\x50\x6f\x9a\x13":
            found.extend(nan_attributes(body[6:], sender))
    if not found:
        raise Skip("no_odid")
    return found, rssi, chan, ""


_PHY_NAMES = {0: "1M", 1: "2M", 2: "coded"}


def _crc_table() -> list[int]:
    # scapy's BTLE.compute_crc: a reflected 24-bit LFSR, feedback 0x5a6000 with bit 23 set
    poly = 0x800000 | 0x5A6000
    table = []
    for v in range(256):
        s = v
        for _ in range(8):
            s = (s >> 1) ^ poly if s & 1 else s >> 1
        table.append(s)
    return table


_CRC_TABLE = _crc_table()


def _swapbits(a: int) -> int:
    return int(f"{a:08b}"[::-1], 2)


_CRC_INIT_ADV = (_swapbits(0x55) | (_swapbits(0x55) << 8) | (_swapbits(0x55) << 16))


def crc24(pdu: bytes, init: int = _CRC_INIT_ADV) -> bytes:
    """BLE CRC-24 over ``pdu`` as the 3 bytes transmitted (scapy's ``BTLE.compute_crc``
    with the advertising channel's initial value 0x555555)."""
    s = init
    t = _CRC_TABLE
    for b in pdu:
        s = (s >> 8) ^ t[(s ^ b) & 0xFF]
    return bytes((s & 0xFF, (s >> 8) & 0xFF, (s >> 16) & 0xFF))


def _nordic(data: bytes):
    if len(data) < 8:
        raise Skip("truncated")
    proto, pkt_id = data[3], data[6]
    if proto not in (2, 3):
        raise Skip("unsupported_format")
    if pkt_id not in (0x02, 0x06):
        raise Skip("no_odid")
    hlen = data[7]
    if hlen < 10 or len(data) < 7 + hlen:
        raise Skip("truncated")
    flags, channel, rssi_neg = data[8], data[9], data[10]
    phy = _PHY_NAMES.get((flags >> 4) & 0x07, "other")
    return data[7 + hlen:], -float(rssi_neg), float(channel), phy, bool(flags & 0x01)


def _ble(data: bytes, linktype: int, make_container, ad_structures, extended_adv):
    rssi, chan, phy, crc_flag = _NAN, _NAN, "", None
    if linktype == LINKTYPE_NORDIC_BLE:
        ll, rssi, chan, phy, crc_flag = _nordic(data)
    elif linktype == LINKTYPE_BLUETOOTH_LE_LL_WITH_PHDR:
        if len(data) < 10:
            raise Skip("truncated")
        (flags,) = struct.unpack_from("<H", data, 8)
        if flags & 0x0002:
            rssi = float(struct.unpack_from("<b", data, 1)[0])
        chan = float(data[0])
        phy = _PHY_NAMES.get((flags >> 14) & 0x03, "other")
        if flags & 0x0400:
            crc_flag = bool(flags & 0x0800)
        ll = data[10:]
    else:
        ll = data
    if crc_flag is False:
        raise Skip("crc_error")
    if BLE_SIG not in ll:
        raise Skip("no_odid")
    if len(ll) < 6:
        raise Skip("truncated")
    if ll[:4] != b"\xd6\xbe\x89\x8e":                  # not the advertising access address
        raise Skip("no_odid")
    off = 5 if phy == "coded" else 4
    if len(ll) < off + 2:
        raise Skip("truncated")
    length = ll[off + 1]
    pdu = ll[off: off + 2 + length]
    crc = ll[off + 2 + length: off + 5 + length]
    if len(pdu) < 2 + length or len(crc) < 3:
        raise Skip("truncated")
    if crc24(pdu) != crc:
        raise Skip("crc_error")
    pdu_type = pdu[0] & 0x0F
    if pdu_type in (0, 2, 4, 6):
        if length < 6:
            raise Skip("truncated")
        found = ad_structures(pdu[8:], "ble_legacy", _mac_le(pdu[2:8]))
    elif pdu_type == 7:
        found = extended_adv(pdu[2:])
    else:
        raise Skip("no_odid")
    if not found:
        raise Skip("no_odid")
    return found, rssi, chan, phy


def frame_containers(data: bytes, linktype: int, *, make_container, nan_attributes,
                     ad_structures, extended_adv):
    """(containers, rssi_dbm, channel, phy) of one frame from its bytes, or :class:`Skip`.

    The transport parsers that work on bytes already (NAN attributes, BLE advertising data
    and extended advertising headers) are :mod:`~trustloc.remoteid.decode`'s own, passed in,
    so the two framings share them.
    """
    if linktype == LINKTYPE_RADIOTAP or linktype == LINKTYPE_IEEE802_11:
        return _wifi(data, linktype, make_container, nan_attributes)
    if linktype in (LINKTYPE_NORDIC_BLE, LINKTYPE_BLUETOOTH_LE_LL,
                    LINKTYPE_BLUETOOTH_LE_LL_WITH_PHDR):
        return _ble(data, linktype, make_container, ad_structures, extended_adv)
    raise Skip("unsupported_linktype")

