"""Decode Open Drone ID (ASTM F3411 / ASD-STAN prEN 4709-002) from pcap and pcapng captures.

Layers, outside in:

1. **Capture file** — pcap or pcapng, read from the bytes by
   :func:`trustloc.remoteid.raw.iter_capture` (time stamps, link types, cut frames).
2. **Link framing**, by link type (:mod:`trustloc.remoteid.raw`):

   ========================  ==================================================================
   link type                 framing
   ========================  ==================================================================
   127 radiotap              the radiotap header (RSSI from dBm antenna signal, channel
                             frequency, bad-FCS flag), then the 802.11 frame
   105 IEEE 802.11           the 802.11 frame (no RSSI)
   272 Nordic BLE sniffer    the sniffer's header (board, protocol 2/3, flags, channel, RSSI)
                             then the BLE link-layer packet
   256 BLE LL with PHDR      the pseudo-header (RSSI, CRC flags, PHY) then the LL packet
   251 BLE LL               the LL packet (no RSSI)
   ========================  ==================================================================

   The test suite checks this framing against scapy's dissectors (``RadioTap``, ``Dot11``,
   ``BTLE_RF``, ``BTLE``) on the shared captures and on cut and random frames.

3. **Transport** (where the Open Drone ID bytes sit):

   * ``wifi_beacon`` — a Beacon (or Probe Response) vendor-specific element (ID 221) with OUI
     FA-0B-BC and OUI type 0x0D: message counter, then a message pack;
   * ``wifi_nan`` — a NAN Service Discovery Frame (public action frame, vendor specific,
     OUI 50-6F-9A type 0x13) whose Service Descriptor attribute (0x03) carries the service ID
     ``SHA-256("org.opendroneid.remoteid")[:6]``; its service info is a message counter and a
     message pack;
   * ``ble_legacy`` — a Bluetooth 4 legacy advertisement (ADV_IND / ADV_NONCONN_IND /
     ADV_SCAN_IND / SCAN_RSP) with a 16-bit-UUID service data AD structure (type 0x16),
     UUID 0xFFFA, application code 0x0D, message counter, one message;
   * ``ble_long_range`` — a Bluetooth 5 extended advertisement (PDU type 7, normally on the
     coded PHY), same AD structure, message counter, a message pack.

4. **Messages** — 25 bytes each; the high nibble of byte 0 is the type (0 Basic ID,
   1 Location, 2 Authentication, 3 Self ID, 4 System, 5 Operator ID, 0xF message pack), the
   low nibble the protocol version (0–2 decoded). A message pack is ``[0xF?, 25, N]`` and N
   messages (N <= 9).

Policy for irregular frames (each counted in :class:`CaptureStats`, never fatal):

* ``no_odid`` — frames without Open Drone ID content (other traffic, NAN synchronisation
  beacons, extended-advertising pointers whose data is in an auxiliary packet);
* ``crc_error`` — BLE packets whose sniffer CRC flag is bad or whose CRC-24 (recomputed with
  the BLE CRC-24) does not match, and 802.11 frames radiotap marks bad-FCS;
  their bytes are corrupt, so none of their messages is used;
* ``truncated`` — a length field points past the end of the captured bytes (cut frames);
* ``malformed`` — contradictory framing (a pack whose message size is not 25, more than 9
  messages, a nested pack, a header that cannot be parsed);
* ``unsupported_linktype`` / ``unsupported_format`` — other link types, Nordic protocol
  versions other than 2 and 3.

Within a good frame, a message of unknown type (6–14) or protocol version > 2 is skipped and
counted in ``message_skipped``; a pack with zero messages counts in ``empty_packs``. A
capture whose tail cannot be read stops there (``unreadable_tail``).

Field decoding follows the published layout (the Open Drone ID core library's
``opendroneid.h``): latitude/longitude int32 × 1e-7 deg (both 0: no fix), altitudes uint16
× 0.5 − 1000 m (−1000: unknown), horizontal speed ×0.25 m/s, or ×0.75 + 63.75 m/s with the
speed multiplier (255 m/s: unknown), vertical speed int8 × 0.5 m/s (63: unknown), direction
byte + 180 with the east/west bit (361: unknown), time stamp uint16 tenths of a second
after the hour (0xFFFF: unknown), accuracy nibbles as enumerations (below). Unknown values
are left empty (NaN) in the output, which is the standard's own "no value".
"""

from __future__ import annotations

import hashlib
import math
import struct
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import ConfigError, InputError
from . import raw

__all__ = [
    "MESSAGE_SIZE", "PACK_MAX_MESSAGES", "TRANSPORTS", "MSG_TYPES", "MESSAGE_COLUMNS",
    "H_ACCURACY_M", "V_ACCURACY_M", "SPEED_ACCURACY_MPS", "NAN_SERVICE_ID",
    "MessageError", "CaptureStats", "CaptureDecode",
    "decode_message", "decode_payload", "decode_capture", "decode_captures", "decode_frame",
    "frame_containers", "carry_sender", "anchor_utc", "iter_raw_records", "ENGINES",
    "sigma_p_from_accuracy", "require_scapy",
]

MESSAGE_SIZE = 25
PACK_MAX_MESSAGES = 9
PROTOCOL_VERSIONS = (0, 1, 2)
TRANSPORTS = ("wifi_beacon", "wifi_nan", "ble_legacy", "ble_long_range")
#: message type nibble -> name
MSG_TYPES = {0: "basic_id", 1: "location", 2: "auth", 3: "self_id", 4: "system",
             5: "operator_id"}
PACK_TYPE = 0xF

#: horizontal accuracy enumeration -> 95 % bound (m); 0 is "unknown", 13-15 reserved
H_ACCURACY_M = {1: 18520.0, 2: 7408.0, 3: 3704.0, 4: 1852.0, 5: 926.0, 6: 555.6, 7: 185.2,
                8: 92.6, 9: 30.0, 10: 10.0, 11: 3.0, 12: 1.0}
#: vertical (geodetic and barometric) accuracy enumeration -> 95 % bound (m)
V_ACCURACY_M = {1: 150.0, 2: 45.0, 3: 25.0, 4: 10.0, 5: 3.0, 6: 1.0}
#: speed accuracy enumeration -> 95 % bound (m/s)
SPEED_ACCURACY_MPS = {1: 10.0, 2: 3.0, 3: 1.0, 4: 0.3}
STATUS_NAMES = {0: "undeclared", 1: "ground", 2: "airborne", 3: "emergency",
                4: "remote_id_failure"}
#: EU UA category (System byte 17, high nibble; classification type 1 = EU)
EU_CATEGORY_NAMES = {0: "undeclared", 1: "open", 2: "specific", 3: "certified"}
#: EU UA class (System byte 17, low nibble): 0 undeclared, 1-7 classes C0-C6
EU_CLASS_NAMES = {0: "undeclared", **{k: f"C{k - 1}" for k in range(1, 8)}}
#: the System time stamp counts seconds from 2019-01-01 00:00:00 UTC
ODID_EPOCH_UNIX_S = 1546300800
ID_TYPE_NAMES = {0: "none", 1: "serial_number", 2: "caa_registration", 3: "utm_uuid",
                 4: "specific_session"}

WIFI_BEACON_OUI = b"\xfa\x0b\xbc"
WIFI_BEACON_OUI_TYPE = 0x0D
WFA_OUI = b"\x50\x6f\x9a"
NAN_OUI_TYPE = 0x13
NAN_SERVICE_NAME = "org.opendroneid.remoteid"
#: the NAN service ID of Open Drone ID: the first 6 bytes of SHA-256 of the service name
NAN_SERVICE_ID = hashlib.sha256(NAN_SERVICE_NAME.encode("ascii")).digest()[:6]
NAN_ATTR_SERVICE_DESCRIPTOR = 0x03
BLE_ODID_UUID = 0xFFFA
BLE_ODID_APP_CODE = 0x0D
AD_SERVICE_DATA_16 = 0x16
BLE_ADV_ACCESS_ADDRESS = 0x8E89BED6
BLE_LEGACY_PDU_TYPES = {0: "ADV_IND", 2: "ADV_NONCONN_IND", 4: "SCAN_RSP", 6: "ADV_SCAN_IND"}
BLE_EXT_PDU_TYPE = 7

LINKTYPE_IEEE802_11 = 105
LINKTYPE_RADIOTAP = 127
LINKTYPE_BLUETOOTH_LE_LL = 251
LINKTYPE_BLUETOOTH_LE_LL_WITH_PHDR = 256
LINKTYPE_NORDIC_BLE = 272
SUPPORTED_LINKTYPES = (LINKTYPE_IEEE802_11, LINKTYPE_RADIOTAP, LINKTYPE_BLUETOOTH_LE_LL,
                       LINKTYPE_BLUETOOTH_LE_LL_WITH_PHDR, LINKTYPE_NORDIC_BLE)

FRAME_SKIP_REASONS = ("no_odid", "crc_error", "truncated", "malformed",
                      "unsupported_linktype", "unsupported_format")

#: columns of ``messages.csv`` in order (one row per message occurrence)
MESSAGE_COLUMNS = (
    "t_s", "capture", "frame", "transport", "sender_id", "uas_id", "rssi_dbm", "channel",
    "phy", "counter", "pack_index", "msg_type", "proto_version",
    "lat_deg", "lon_deg", "alt_m", "alt_baro_m", "height_m", "height_ref", "status",
    "direction_deg", "speed_mps", "vspeed_mps", "h_accuracy_m", "v_accuracy_m",
    "baro_accuracy_m", "speed_accuracy_mps", "ts_hour_s", "ts_accuracy_s",
    "id_type", "ua_type", "text", "operator_lat_deg", "operator_lon_deg", "operator_alt_m",
    "operator_location_type", "classification_type", "area_count", "area_radius_m",
    "area_ceiling_m", "area_floor_m", "auth_type", "auth_page",
    "ua_category", "ua_class", "system_time_utc_s", "ts_utc_s",
)

_NAN = float("nan")


def require_scapy():
    """Import scapy or raise a one-line :class:`ConfigError` saying how to install it."""
    try:
        import scapy  # noqa: F401
    except ImportError:
        raise ConfigError("reading Remote ID captures needs the optional package 'scapy', "
                          "which is not installed: pip install 'trustloc[remoteid]' "
                          "(or pip install scapy)") from None
    # scapy warns on stderr about missing optional tooling; keep the command line quiet
    import logging

    logging.getLogger("scapy.runtime").setLevel(logging.ERROR)
    logging.getLogger("scapy.loading").setLevel(logging.ERROR)
    return scapy


class MessageError(InputError):
    """A 25-byte message or a message pack that cannot be decoded.

    Attributes
    ----------
    reason : str
        ``"truncated"``, ``"malformed"``, ``"unknown_type"`` or ``"unsupported_version"``.
    """

    def __init__(self, reason: str, detail: str):
        super().__init__(f"Open Drone ID {reason}: {detail}")
        self.reason = reason


#: a frame that is counted and skipped (``reason`` in :data:`FRAME_SKIP_REASONS`)
_Skip = raw.Skip


# ------------------------------------------------------------------------------------------
# the 25-byte messages
# ------------------------------------------------------------------------------------------
def _alt(raw: int) -> float:
    """uint16 altitude encoding: raw × 0.5 − 1000 m; raw 0 (−1000 m) is "unknown"."""
    return _NAN if raw == 0 else raw * 0.5 - 1000.0


def _text(raw: bytes) -> str:
    """A NUL-padded ASCII field; non-printable content is rendered as hex."""
    s = raw.rstrip(b"\x00")
    if all(32 <= c < 127 for c in s):
        return s.decode("ascii")
    return "0x" + s.hex()


def _latlon(lat_raw: int, lon_raw: int) -> tuple[float, float]:
    if lat_raw == 0 and lon_raw == 0:
        return _NAN, _NAN
    # divided, not multiplied by 1e-7: the decimal value (45.5457468, not 45.545746799999996)
    lat, lon = lat_raw / 1e7, lon_raw / 1e7
    if abs(lat) > 90.0 or abs(lon) > 180.0:
        return _NAN, _NAN
    return lat, lon


def _decode_basic_id(b: bytes) -> dict:
    id_type, ua_type = b[1] >> 4, b[1] & 0x0F
    return {"id_type": ID_TYPE_NAMES.get(id_type, str(id_type)), "ua_type": ua_type,
            "text": _text(b[2:22])}


def _decode_location(b: bytes) -> dict:
    flags = b[1]
    status, height_ref, ew, mult = flags >> 4, (flags >> 2) & 1, (flags >> 1) & 1, flags & 1
    direction = b[2] + 180 * ew
    speed = b[3] * 0.25 if mult == 0 else b[3] * 0.75 + 255 * 0.25
    (vs_raw,) = struct.unpack_from("<b", b, 4)
    vspeed = vs_raw * 0.5
    lat_raw, lon_raw = struct.unpack_from("<ii", b, 5)
    lat, lon = _latlon(lat_raw, lon_raw)
    alt_baro, alt_geo, height = struct.unpack_from("<HHH", b, 13)
    v_acc, h_acc = b[19] >> 4, b[19] & 0x0F
    baro_acc, speed_acc = b[20] >> 4, b[20] & 0x0F
    (ts,) = struct.unpack_from("<H", b, 21)
    ts_acc = b[23] & 0x0F
    return {
        "status": STATUS_NAMES.get(status, str(status)),
        "height_ref": "over_ground" if height_ref else "over_takeoff",
        "direction_deg": float(direction) if direction <= 360 else _NAN,
        "speed_mps": speed if speed < 255.0 else _NAN,
        "vspeed_mps": vspeed if abs(vspeed) <= 62.0 else _NAN,
        "lat_deg": lat, "lon_deg": lon,
        "alt_baro_m": _alt(alt_baro), "alt_m": _alt(alt_geo), "height_m": _alt(height),
        "h_accuracy_m": H_ACCURACY_M.get(h_acc, _NAN),
        "v_accuracy_m": V_ACCURACY_M.get(v_acc, _NAN),
        "baro_accuracy_m": V_ACCURACY_M.get(baro_acc, _NAN),
        "speed_accuracy_mps": SPEED_ACCURACY_MPS.get(speed_acc, _NAN),
        "ts_hour_s": ts / 10 if ts <= 36000 else _NAN,
        "ts_accuracy_s": ts_acc / 10 if ts_acc else _NAN,
    }


def _decode_auth(b: bytes) -> dict:
    return {"auth_type": b[1] >> 4, "auth_page": b[1] & 0x0F}


def _decode_self_id(b: bytes) -> dict:
    return {"id_type": str(b[1]), "text": _text(b[2:25])}


def _decode_system(b: bytes) -> dict:
    op_loc_type, classification = b[1] & 0x03, (b[1] >> 2) & 0x07
    lat_raw, lon_raw = struct.unpack_from("<ii", b, 2)
    lat, lon = _latlon(lat_raw, lon_raw)
    area_count, area_radius = struct.unpack_from("<HB", b, 10)
    ceiling, floor = struct.unpack_from("<HH", b, 13)
    cat_class = b[17]
    op_alt, stamp = struct.unpack_from("<HI", b, 18)
    eu = classification == 1
    return {"operator_lat_deg": lat, "operator_lon_deg": lon, "operator_alt_m": _alt(op_alt),
            "operator_location_type": op_loc_type, "classification_type": classification,
            "area_count": area_count, "area_radius_m": area_radius * 10.0,
            "area_ceiling_m": _alt(ceiling), "area_floor_m": _alt(floor),
            "ua_category": EU_CATEGORY_NAMES.get(cat_class >> 4, str(cat_class >> 4))
            if eu else "",
            "ua_class": EU_CLASS_NAMES.get(cat_class & 0x0F, str(cat_class & 0x0F))
            if eu else "",
            "system_time_utc_s": float(ODID_EPOCH_UNIX_S + stamp) if stamp else _NAN}


def _decode_operator_id(b: bytes) -> dict:
    return {"id_type": str(b[1]), "text": _text(b[2:22])}


_DECODERS = {0: _decode_basic_id, 1: _decode_location, 2: _decode_auth, 3: _decode_self_id,
             4: _decode_system, 5: _decode_operator_id}


def decode_message(msg: bytes) -> dict:
    """Decode one 25-byte Open Drone ID message.

    Parameters
    ----------
    msg : bytes
        At least 25 bytes (only the first 25 are read).

    Returns
    -------
    dict
        ``msg_type`` (a name of :data:`MSG_TYPES`), ``proto_version`` and the type's fields
        (column names of :data:`MESSAGE_COLUMNS`; unknown values NaN).

    Raises
    ------
    MessageError
        ``reason`` ``"truncated"`` (fewer than 25 bytes), ``"unknown_type"``,
        ``"unsupported_version"`` (> 2) or ``"malformed"`` (a message pack where a single
        message is expected).
    """
    b = bytes(msg)
    if len(b) < MESSAGE_SIZE:
        raise MessageError("truncated", f"a message has {MESSAGE_SIZE} bytes, got {len(b)}")
    mtype, version = b[0] >> 4, b[0] & 0x0F
    if mtype == PACK_TYPE:
        raise MessageError("malformed", "a message pack inside a message pack")
    if mtype not in _DECODERS:
        raise MessageError("unknown_type", f"message type {mtype}")
    if version not in PROTOCOL_VERSIONS:
        raise MessageError("unsupported_version", f"protocol version {version}")
    out = {"msg_type": MSG_TYPES[mtype], "proto_version": version}
    out.update(_DECODERS[mtype](b[:MESSAGE_SIZE]))
    return out


def decode_payload(payload: bytes, skipped: Counter | None = None) -> list[dict]:
    """Decode what follows the transport's message counter: one message or a message pack.

    Parameters
    ----------
    payload : bytes
    skipped : collections.Counter, optional
        Receives the reasons of messages skipped inside a good pack (``unknown_type``,
        ``unsupported_version``, ``malformed``).

    Returns
    -------
    list of dict
        The decoded messages, each with ``pack_index`` (0-based position in the pack; 0 for
        a single message). An empty pack gives ``[]``.

    Raises
    ------
    MessageError
        The payload as a whole is unusable: ``"truncated"`` (shorter than the header or the
        pack's declared messages) or ``"malformed"`` (message size other than 25, more than
        9 messages). A single message of unknown type or version raises as in
        :func:`decode_message`.
    """
    b = bytes(payload)
    if not b:
        raise MessageError("truncated", "no message after the counter")
    if b[0] >> 4 != PACK_TYPE:
        m = decode_message(b)
        m["pack_index"] = 0
        return [m]
    if len(b) < 3:
        raise MessageError("truncated", "message pack header cut")
    size, count = b[1], b[2]
    if size != MESSAGE_SIZE:
        raise MessageError("malformed", f"pack message size {size} (must be {MESSAGE_SIZE})")
    if count > PACK_MAX_MESSAGES:
        raise MessageError("malformed", f"pack of {count} messages (at most "
                           f"{PACK_MAX_MESSAGES})")
    if len(b) < 3 + count * MESSAGE_SIZE:
        raise MessageError("truncated", f"pack declares {count} messages, "
                           f"{(len(b) - 3) // MESSAGE_SIZE} complete ones present")
    out = []
    for i in range(count):
        chunk = b[3 + i * MESSAGE_SIZE: 3 + (i + 1) * MESSAGE_SIZE]
        try:
            m = decode_message(chunk)
        except MessageError as exc:
            if skipped is not None:
                skipped[exc.reason] += 1
            continue
        m["pack_index"] = i
        out.append(m)
    return out


def sigma_p_from_accuracy(h_accuracy_m: float, v_accuracy_m: float = _NAN) -> float:
    """σ_p (m) of a claimed position from its 95 % horizontal and vertical accuracy bounds.

    trustloc's position error model (Sec. III-B, :mod:`trustloc.models.combined`) is an
    isotropic 3-D Gaussian with ``E‖e‖² = σ_p²``. The Remote ID accuracy classes are 95 %
    bounds: on the horizontal radial error (a 2-D Gaussian with per-axis s_h:
    ``h = s_h √(−2 ln 0.05) ≈ 2.448 s_h``) and on the vertical error (``v = 1.960 s_v``).
    The RMS 3-D error is then ``σ_p = √(2 s_h² + s_v²)``; an unknown vertical class takes
    ``s_v = s_h`` (isotropic).

    Parameters
    ----------
    h_accuracy_m : float
        Horizontal 95 % bound (m), > 0.
    v_accuracy_m : float, optional
        Vertical 95 % bound (m); NaN for unknown.

    Returns
    -------
    float
    """
    h = float(h_accuracy_m)
    if not (math.isfinite(h) and h > 0):
        raise InputError(f"The 'h_accuracy_m' parameter of sigma_p_from_accuracy must be a "
                         f"finite bound > 0. Got {h_accuracy_m!r} instead.")
    s_h = h / math.sqrt(-2.0 * math.log(0.05))
    v = float(v_accuracy_m)
    s_v = v / 1.959963984540054 if (math.isfinite(v) and v > 0) else s_h
    return math.sqrt(2.0 * s_h * s_h + s_v * s_v)


# ------------------------------------------------------------------------------------------
# transports
# ------------------------------------------------------------------------------------------
@dataclass
class _Container:
    """Open Drone ID bytes found in one frame: what follows the transport's counter."""

    transport: str
    sender_id: str
    counter: int
    payload: bytes


def _mac_from_le(b: bytes) -> str:
    """A BLE address (transmitted least significant byte first) as ``aa:bb:cc:dd:ee:ff``."""
    return ":".join(f"{x:02x}" for x in reversed(b))


def _nan_attributes(attrs: bytes, sender: str) -> list[_Container]:
    """Open Drone ID service descriptor attributes in a run of NAN attributes."""
    out = []
    i = 0
    while i < len(attrs):
        if i + 3 > len(attrs):
            raise _Skip("truncated")
        aid = attrs[i]
        (alen,) = struct.unpack_from("<H", attrs, i + 1)
        body = attrs[i + 3: i + 3 + alen]
        if len(body) < alen:
            raise _Skip("truncated")
        i += 3 + alen
        if aid != NAN_ATTR_SERVICE_DESCRIPTOR or body[:6] != NAN_SERVICE_ID:
            continue
        if len(body) < 9:
            raise _Skip("truncated")
        control = body[8]
        off = 9
        if control & 0x40:                       # binding bitmap
            off += 2
        for bit in (0x04, 0x08):                 # matching filter, service response filter
            if control & bit:
                if off >= len(body):
                    raise _Skip("truncated")
                off += 1 + body[off]
        if not control & 0x10:                   # no service info: nothing to decode
            continue
        if off >= len(body):
            raise _Skip("truncated")
        info_len = body[off]
        info = body[off + 1: off + 1 + info_len]
        if len(info) < info_len or info_len < 2:
            raise _Skip("truncated")
        out.append(_Container("wifi_nan", sender, info[0], info[1:]))
    return out


_PHY_NAMES = {0: "1M", 1: "2M", 2: "coded"}


def _ad_structures(ad: bytes, transport: str, sender: str) -> list[_Container]:
    """Open Drone ID service data in a run of advertising data structures."""
    out = []
    i = 0
    while i < len(ad):
        n = ad[i]
        if n == 0:                                # zero padding ends the data
            break
        if i + 1 + n > len(ad):
            raise _Skip("truncated")
        typ, val = ad[i + 1], ad[i + 2: i + 1 + n]
        i += 1 + n
        if typ != AD_SERVICE_DATA_16 or len(val) < 2:
            continue
        if struct.unpack_from("<H", val, 0)[0] != BLE_ODID_UUID:
            continue
        if len(val) < 4:
            raise _Skip("truncated")
        if val[2] != BLE_ODID_APP_CODE:
            continue
        if len(val) < 5:
            raise _Skip("truncated")
        out.append(_Container(transport, sender, val[3], val[4:]))
    return out


#: extended header fields (flag bit -> size in bytes), in transmission order
_EXT_FIELDS = ((0x01, 6), (0x02, 6), (0x04, 1), (0x08, 2), (0x10, 3), (0x20, 18), (0x40, 1))


def _extended_adv(payload: bytes) -> list[_Container]:
    """Common extended advertising payload: extended header, then advertising data."""
    if not payload:
        raise _Skip("truncated")
    hlen = payload[0] & 0x3F
    if len(payload) < 1 + hlen:
        raise _Skip("truncated")
    sender = ""
    if hlen:
        flags = payload[1]
        off = 2
        for bit, size in _EXT_FIELDS:
            if flags & bit:
                if off + size > 1 + hlen:
                    raise _Skip("malformed")
                if bit == 0x01:
                    sender = _mac_from_le(payload[off: off + 6])
                off += size
    return _ad_structures(payload[1 + hlen:], "ble_long_range", sender or "unknown")


# ------------------------------------------------------------------------------------------
# captures
# ------------------------------------------------------------------------------------------
@dataclass
class CaptureStats:
    """What a capture held and what was skipped, and why.

    Attributes
    ----------
    capture : str
        The capture's name (file name).
    linktypes : Counter
        Frames per link type.
    frames_read, frames_with_odid : int
    frames_skipped : Counter
        Frames per reason of :data:`FRAME_SKIP_REASONS`.
    message_skipped : Counter
        Messages skipped inside good frames, per reason.
    empty_packs : int
        Open Drone ID containers with a pack of zero messages.
    cut_frames : int
        Frames the capture itself stored shorter than on the air (snap length).
    unreadable_tail : str
        Empty, or why reading stopped early.
    """

    capture: str
    linktypes: Counter = field(default_factory=Counter)
    frames_read: int = 0
    frames_with_odid: int = 0
    frames_skipped: Counter = field(default_factory=Counter)
    message_skipped: Counter = field(default_factory=Counter)
    empty_packs: int = 0
    cut_frames: int = 0
    unreadable_tail: str = ""


@dataclass
class CaptureDecode:
    """Rows of one capture (one dict per message occurrence, keys of
    :data:`MESSAGE_COLUMNS`) and its :class:`CaptureStats`."""

    rows: list
    stats: CaptureStats


_EMPTY_ROW = dict.fromkeys(MESSAGE_COLUMNS)


def _empty_row() -> dict:
    return _EMPTY_ROW.copy()


ENGINES = ("raw",)


def frame_containers(data: bytes, linktype: int, framing=None):
    """(containers, rssi_dbm, channel, phy) of one frame, or raise the skip (``.reason``).

    The raw-byte framing of :mod:`trustloc.remoteid.raw` (a signature pre-check, then the
    layers parsed from the bytes). ``framing``, a callable ``(data, linktype)`` with the same
    result, replaces it (the test suite's scapy framing, ``tests/_scapy_framing.py``, is the
    reference it is checked against). Anything but a deliberate skip counts ``malformed``.
    """
    try:
        if framing is not None:
            return framing(data, linktype)
        return raw.frame_containers(data, linktype, make_container=_Container,
                                    nan_attributes=_nan_attributes,
                                    ad_structures=_ad_structures,
                                    extended_adv=_extended_adv)
    except _Skip:
        raise
    except Exception:                             # contradictory content: never fatal
        raise _Skip("malformed") from None


def decode_frame(data: bytes, linktype: int, t_s: float, frame: int, stats: CaptureStats,
                 framing=None) -> list[dict]:
    """The message rows of one capture record; ``stats`` counts the frame's outcome.

    Parameters
    ----------
    data : bytes
        The record as captured (link header included).
    linktype : int
    t_s : float
        The record's time stamp (s).
    frame : int
        Its 1-based number in the capture.
    stats : CaptureStats
        Updated: ``frames_read``, ``linktypes``, ``frames_with_odid``, ``frames_skipped``,
        ``message_skipped``, ``empty_packs``.
    framing : callable, optional
        Replaces the raw-byte framing (see :func:`frame_containers`).

    Returns
    -------
    list of dict
        One row per message (keys of :data:`MESSAGE_COLUMNS`; ``uas_id`` and ``ts_utc_s``
        are filled afterwards from the sender's other messages, see :func:`carry_sender`).
    """
    stats.frames_read += 1
    stats.linktypes[linktype] += 1
    try:
        found, rssi, chan, phy = frame_containers(data, linktype, framing)
    except _Skip as exc:
        stats.frames_skipped[exc.reason] += 1
        return []
    frame_rows = []
    failed = []
    for c in found:
        try:
            msgs = decode_payload(c.payload, stats.message_skipped)
        except MessageError as exc:
            failed.append(exc.reason)
            continue
        if not msgs:
            stats.empty_packs += 1
        for m in msgs:
            r = _empty_row()
            r.update(t_s=t_s, capture=stats.capture, frame=frame, transport=c.transport,
                     sender_id=c.sender_id, rssi_dbm=rssi, channel=chan, phy=phy,
                     counter=c.counter)
            r.update(m)
            frame_rows.append(r)
    # a frame whose only Open Drone ID content is a cut or contradictory payload is
    # skipped under that reason; otherwise each failed payload counts as a message skip
    framing = [f for f in failed if f in ("truncated", "malformed")]
    if framing and not frame_rows and len(framing) == len(failed):
        stats.frames_skipped[framing[0]] += 1
        return []
    for f in failed:
        stats.message_skipped[f] += 1
    stats.frames_with_odid += 1
    return frame_rows


def open_capture(path):
    """Open a capture file for :func:`trustloc.remoteid.raw.iter_capture` (one-line errors)."""
    p = Path(path)
    try:
        return open(p, "rb")
    except FileNotFoundError:
        raise InputError(f"No such capture file: '{p}'") from None
    except IsADirectoryError:
        raise InputError(f"{p}: not a pcap or pcapng capture (a directory)") from None


def iter_raw_records(path, stats: CaptureStats, start_frame: int = 0):
    """Yield ``(frame, t_s, linktype, data)`` of a capture with the raw reader; cut frames
    and an unreadable tail are recorded in ``stats``."""
    p = Path(path)
    with open_capture(p) as fh:
        try:
            for n, t, lt, data, cut in raw.iter_capture(fh, str(p), start_frame):
                if cut:
                    stats.cut_frames += 1
                yield n, t, lt, data
        except raw.CaptureReadError as exc:
            stats.unreadable_tail = str(exc)


def decode_capture(path, *, capture: str | None = None, engine: str = "raw") -> CaptureDecode:
    """Decode every Open Drone ID message of one pcap / pcapng capture.

    Parameters
    ----------
    path : str or Path
    capture : str, optional
        Name recorded in the ``capture`` column (default: the file name).
    engine : {"raw"}
        The raw-byte reader and framing of :mod:`trustloc.remoteid.raw`, which drops frames
        without an Open Drone ID signature before parsing them. ``"scapy"`` (scapy's reader
        and dissectors) is deprecated: it gave the same messages and counts, checked on the
        shared captures; it is served by the raw path, with a warning, for one release.

    Returns
    -------
    CaptureDecode
        One row per message occurrence (repeated beacons are not merged), in capture order;
        ``uas_id`` is the sender's Basic ID (a serial number when it sends one, else the
        first Basic ID it sent in this capture), carried to every message of that sender;
        ``ts_utc_s`` anchors a Location time stamp's hour with the sender's System time
        stamp (:func:`carry_sender`).

    Raises
    ------
    InputError
        The file does not exist or is not a pcap/pcapng capture.
    """
    if engine == "scapy":
        import warnings

        warnings.warn("decode_capture(engine='scapy') is deprecated: the raw-byte framing "
                      "gives the same messages and serves it", DeprecationWarning,
                      stacklevel=2)
        engine = "raw"
    if engine not in ENGINES:
        raise InputError(f"The 'engine' parameter of decode_capture must be one of {ENGINES}. "
                         f"Got {engine!r} instead.")
    p = Path(path)
    stats = CaptureStats(capture=capture or p.name)
    rows: list[dict] = []
    for n, t, lt, data in iter_raw_records(p, stats):
        rows.extend(decode_frame(data, lt, t, n, stats))
    carry_sender(rows)
    return CaptureDecode(rows, stats)


def anchor_utc(ts_hour_s: float, t_s: float, system_utc_s: float, system_t_s: float) -> float:
    """Absolute UTC time (s since 1970) of a Location time stamp (tenths of a second after
    the full hour), the hour anchored by a System time stamp of the same sender.

    The System message was heard at capture time ``system_t_s``; the Location message at
    ``t_s``, so the Location's UTC time is near ``system_utc_s + (t_s - system_t_s)``. Of
    the three candidate hours around that reference the nearest is taken.
    """
    if not (math.isfinite(ts_hour_s) and math.isfinite(system_utc_s)):
        return _NAN
    ref = system_utc_s + (t_s - system_t_s)
    if not math.isfinite(ref):
        return _NAN
    hour = math.floor(ref / 3600.0) * 3600.0
    best = min((hour + k * 3600.0 + ts_hour_s for k in (-1, 0, 1)), key=lambda v: abs(v - ref))
    return round(best, 1)


def basic_id_rank(row: dict):
    """``(rank, text)`` of a Basic ID row for the sender's ``uas_id`` (serial number rank 0,
    other ID types 1; lower wins, then the first heard), or None for other rows."""
    if row["msg_type"] != "basic_id" or not row["text"]:
        return None
    return (0 if row["id_type"] == "serial_number" else 1, row["text"])


def carry_sender(rows: list[dict]) -> None:
    """Fill what a row takes from its sender's other messages, in place.

    * ``uas_id`` from the sender's Basic ID (a serial number preferred, else the first);
    * ``ts_utc_s`` of a Location row: its time stamp with the hour anchored by the
      sender's latest System time stamp heard before it, or, before any, by its first
      (:func:`anchor_utc`).
    """
    best: dict[str, tuple[int, str]] = {}
    first_sys: dict[str, tuple[float, float]] = {}
    for r in rows:
        br = basic_id_rank(r)
        if br is not None:
            cur = best.get(r["sender_id"])
            if cur is None or br[0] < cur[0]:
                best[r["sender_id"]] = br
        if r["msg_type"] == "system" and _finite_num(r.get("system_time_utc_s")):
            first_sys.setdefault(r["sender_id"], (r["system_time_utc_s"], r["t_s"]))
    last_sys: dict[str, tuple[float, float]] = {}
    for r in rows:
        s = r["sender_id"]
        hit = best.get(s)
        r["uas_id"] = hit[1] if hit else ""
        if r["msg_type"] == "system" and _finite_num(r.get("system_time_utc_s")):
            last_sys[s] = (r["system_time_utc_s"], r["t_s"])
        elif r["msg_type"] == "location":
            ref = last_sys.get(s) or first_sys.get(s)
            r["ts_utc_s"] = anchor_utc(r["ts_hour_s"], r["t_s"], *ref) if ref else _NAN


def _finite_num(x) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x)


def decode_captures(paths, engine: str = "raw") -> list[CaptureDecode]:
    """:func:`decode_capture` for each path (names made unique if two files share one)."""
    out = []
    seen: Counter = Counter()
    for p in paths:
        name = Path(p).name
        seen[name] += 1
        out.append(decode_capture(p, capture=name if seen[name] == 1
                                  else f"{name}#{seen[name]}", engine=engine))
    return out
