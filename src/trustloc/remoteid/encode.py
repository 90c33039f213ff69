"""Encode Open Drone ID messages (the inverse of :mod:`trustloc.remoteid.decode`).

For test fixtures and synthetic captures: each function returns the 25 bytes of one message
in the published layout (``opendroneid.h``); NaN (or None) encodes the standard's "unknown"
value of a field. Values are rounded to the field's resolution and clamped to its range.
"""

from __future__ import annotations

import math
import struct

from ..errors import InputError
from .decode import MESSAGE_SIZE, PACK_MAX_MESSAGES

__all__ = ["encode_basic_id", "encode_location", "encode_self_id", "encode_system",
           "encode_operator_id", "encode_pack"]


def _known(x) -> bool:
    return x is not None and math.isfinite(float(x))


def _header(mtype: int, version: int) -> int:
    if not 0 <= version <= 15:
        raise InputError(f"The 'version' parameter must be in [0, 15]. Got {version!r} instead.")
    return (mtype << 4) | version


def _alt_raw(alt_m) -> int:
    if not _known(alt_m):
        return 0
    return max(0, min(65535, round((float(alt_m) + 1000.0) / 0.5)))


def _deg_raw(x) -> int:
    return 0 if not _known(x) else round(float(x) * 1e7)


def _ascii(text: str, size: int, name: str) -> bytes:
    b = (text or "").encode("ascii")
    if len(b) > size:
        raise InputError(f"The {name!r} parameter must have at most {size} ASCII characters. "
                         f"Got {len(b)} instead.")
    return b.ljust(size, b"\x00")


def encode_basic_id(uas_id: str, *, id_type: int = 1, ua_type: int = 2,
                    version: int = 2) -> bytes:
    """Basic ID: ID type (1 serial number), UA type (2 multirotor), 20-character ID."""
    return bytes([_header(0, version), ((id_type & 0xF) << 4) | (ua_type & 0xF)]) + \
        _ascii(uas_id, 20, "uas_id") + b"\x00" * 3


def encode_location(lat_deg, lon_deg, *, alt_m=None, alt_baro_m=None, height_m=None,
                    speed_mps=None, vspeed_mps=None, direction_deg=None, status: int = 2,
                    height_over_ground: bool = False, h_accuracy: int = 0,
                    v_accuracy: int = 0, baro_accuracy: int = 0, speed_accuracy: int = 0,
                    ts_hour_s=None, ts_accuracy: int = 0, version: int = 2) -> bytes:
    """Location/vector message.

    Parameters
    ----------
    lat_deg, lon_deg : float or None
        Position (both None/NaN: no fix).
    alt_m, alt_baro_m, height_m : float, optional
        Geodetic (WGS-84) altitude, barometric altitude, height (m).
    speed_mps, vspeed_mps, direction_deg : float, optional
        Ground speed (m/s), vertical speed (m/s, up positive), course (deg from north).
    status : int
        0 undeclared, 1 ground, 2 airborne, 3 emergency.
    h_accuracy, v_accuracy, baro_accuracy, speed_accuracy, ts_accuracy : int
        Accuracy enumerations (0 unknown).
    ts_hour_s : float, optional
        Seconds after the full hour.
    """
    if not _known(direction_deg):
        direction = 361
    else:
        direction = round(float(direction_deg)) % 360
    ew, dir_raw = (0, direction) if direction < 180 else (1, direction - 180)
    if not _known(speed_mps):
        mult, sp_raw = 1, 255
    else:
        s = max(0.0, float(speed_mps))
        if s <= 255 * 0.25:
            mult, sp_raw = 0, round(s / 0.25)
        else:
            mult, sp_raw = 1, min(254, round((s - 255 * 0.25) / 0.75))
    vs_raw = 126 if not _known(vspeed_mps) else round(max(-62.0, min(62.0, vspeed_mps)) / 0.5)
    flags = ((status & 0xF) << 4) | (int(bool(height_over_ground)) << 2) | (ew << 1) | mult
    ts = 0xFFFF if not _known(ts_hour_s) else max(0, min(36000, round(float(ts_hour_s) * 10)))
    lat, lon = (0, 0) if not (_known(lat_deg) and _known(lon_deg)) else \
        (_deg_raw(lat_deg), _deg_raw(lon_deg))
    body = struct.pack("<BBBBbiiHHHBBHBB", _header(1, version), flags, dir_raw, sp_raw,
                       vs_raw, lat, lon, _alt_raw(alt_baro_m), _alt_raw(alt_m),
                       _alt_raw(height_m), ((v_accuracy & 0xF) << 4) | (h_accuracy & 0xF),
                       ((baro_accuracy & 0xF) << 4) | (speed_accuracy & 0xF), ts,
                       ts_accuracy & 0xF, 0)
    assert len(body) == MESSAGE_SIZE
    return body


def encode_self_id(text: str, *, desc_type: int = 0, version: int = 2) -> bytes:
    """Self ID: description type and a 23-character text."""
    return bytes([_header(3, version), desc_type & 0xFF]) + _ascii(text, 23, "text")


def encode_system(operator_lat_deg=None, operator_lon_deg=None, *, operator_alt_m=None,
                  operator_location_type: int = 0, classification_type: int = 0,
                  area_count: int = 1, area_radius_m: float = 0.0, area_ceiling_m=None,
                  area_floor_m=None, category: int = 0, ua_class: int = 0,
                  version: int = 2) -> bytes:
    """System message: operator location, operating area, classification."""
    lat, lon = (0, 0) if not (_known(operator_lat_deg) and _known(operator_lon_deg)) else \
        (_deg_raw(operator_lat_deg), _deg_raw(operator_lon_deg))
    body = struct.pack("<BBiiHBHHBH", _header(4, version),
                       ((classification_type & 0x7) << 2) | (operator_location_type & 0x3),
                       lat, lon, area_count, max(0, min(255, round(area_radius_m / 10.0))),
                       _alt_raw(area_ceiling_m), _alt_raw(area_floor_m),
                       ((category & 0xF) << 4) | (ua_class & 0xF), _alt_raw(operator_alt_m))
    return body + b"\x00" * (MESSAGE_SIZE - len(body))


def encode_operator_id(text: str, *, id_type: int = 0, version: int = 2) -> bytes:
    """Operator ID: type and a 20-character ID."""
    return bytes([_header(5, version), id_type & 0xFF]) + _ascii(text, 20, "text") + \
        b"\x00" * 3


def encode_pack(messages, *, version: int = 2) -> bytes:
    """A message pack ``[0xF?, 25, N] + N × 25 bytes`` (N <= 9)."""
    msgs = [bytes(m) for m in messages]
    if len(msgs) > PACK_MAX_MESSAGES or any(len(m) != MESSAGE_SIZE for m in msgs):
        raise InputError(f"The 'messages' parameter of encode_pack must be at most "
                         f"{PACK_MAX_MESSAGES} messages of {MESSAGE_SIZE} bytes. Got "
                         f"{[len(m) for m in msgs]} instead.")
    return bytes([_header(0xF, version), MESSAGE_SIZE, len(msgs)]) + b"".join(msgs)
