"""A SYNTHETIC Remote ID swarm with one spoofer, as Wi-Fi Beacon frames.

Around a receiver, ``n_honest`` drones fly circles and broadcast, every ``period_s``, a
Beacon with an Open Drone ID message pack (Basic ID, Location, System, Operator ID) whose
claims are their true positions; the RSSI in the radiotap header is drawn from the path-loss
model at the true distance (``eq:pathloss``). The **spoofer** stands still
``spoofer_true_m`` from the receiver but claims a ghost drone circling ``ghost_north_m``
north: a kinematically clean track whose RSSI is far too strong for its claimed distance,
which only the RSSI test (TAD) can catch.

Everything is a function of ``(seed, frame number)``, so a source restarted at frame ``n``
continues with the very frames an uninterrupted one would have produced. The same frames
can be written as a pcap (:func:`write_capture`, the benchmark's synthetic capture).
"""

from __future__ import annotations

import math
import struct

import numpy as np

from ..models.ranging import RangingModel, mean_rssi_dbm
from ..remoteid.encode import (
    encode_basic_id,
    encode_location,
    encode_operator_id,
    encode_pack,
    encode_system,
)

__all__ = ["DEMO_RECEIVER", "Swarm", "write_capture", "SPOOFER_SERIAL"]

#: the demo's receiver (WGS-84 deg, deg, m)
DEMO_RECEIVER = (48.137154, 11.576124, 520.0)
SPOOFER_SERIAL = "DEMO-GHOST-0001"
_M_LAT = 111_194.9


def _radiotap_beacon(mac: bytes, ssid: bytes, rssi: int, counter: int,
                     pack: bytes | None) -> bytes:
    """A radiotap (channel, antenna signal) Beacon; ``pack``: the Open Drone ID vendor
    element's message pack (None: a Beacon without Remote ID, with a rates element)."""
    rt = struct.pack("<BBHIHHb", 0, 0, 13, (1 << 3) | (1 << 5), 2437, 0x00A0, rssi)
    hdr = b"\x80\x00\x00\x00" + b"\xff" * 6 + mac + mac + b"\x00\x00"
    fixed = b"\x00" * 8 + b"\x64\x00\x01\x04"
    body = rt + hdr + fixed + bytes([0, len(ssid)]) + ssid
    if pack is None:
        return body + b"\x01\x04\x82\x84\x8b\x96"
    vend = b"\xfa\x0b\xbc\x0d" + bytes([counter & 0xFF]) + pack
    return body + bytes([221, len(vend)]) + vend


class Swarm:
    """The synthetic swarm's frames.

    Parameters
    ----------
    seed : int
    receiver : (lat, lon, alt)
    ranging : RangingModel, optional
        The path loss drawn (default :func:`trustloc.remoteid.screen.demo_ranging`).
    n_honest : int
    period_s : float
        Each drone's broadcast period.
    t0 : float
        Time of frame 1 (s since 1970).
    """

    def __init__(self, seed: int = 0, receiver=DEMO_RECEIVER, ranging: RangingModel | None = None,
                 *, n_honest: int = 6, period_s: float = 0.5, t0: float = 1.8e9,
                 spoofer_true_m: float = 80.0, ghost_north_m: float = 900.0):
        from ..remoteid.screen import demo_ranging

        self.seed = int(seed)
        self.rx = tuple(float(v) for v in receiver)
        self.ranging = ranging or demo_ranging()
        self.n = n_honest + 1
        self.period = float(period_s)
        self.t0 = float(t0)
        rng = np.random.default_rng([self.seed, 12345])
        ang = rng.uniform(0, 2 * math.pi, n_honest)
        dist = rng.uniform(30.0, 160.0, n_honest)
        centers = [(d * math.sin(a), d * math.cos(a)) for a, d in zip(ang, dist)]
        self.drones = []
        for i in range(n_honest):
            r = float(rng.uniform(30.0, 90.0))
            v = float(rng.uniform(6.0, 14.0))
            self.drones.append({"center": centers[i], "r": r, "w": v / r * (1 if i % 2 else -1),
                                "phase": float(rng.uniform(0, 2 * math.pi)), "v": v,
                                "h": float(rng.uniform(40.0, 110.0)), "serial": f"DEMO-{i:04d}",
                                "mac": bytes([0x02, 0xD0, 0, 0, 0, i + 1]), "spoofer": False})
        self.drones.append({"center": (0.0, ghost_north_m), "r": 120.0, "w": 12.0 / 120.0,
                            "phase": 0.0, "v": 12.0, "h": 80.0, "serial": SPOOFER_SERIAL,
                            "mac": bytes([0x02, 0xD0, 0, 0, 0, 0xEE]), "spoofer": True,
                            "true": (spoofer_true_m, 0.0, 1.5)})

    def mac(self, i: int) -> str:
        return ":".join(f"{b:02x}" for b in self.drones[i]["mac"])

    def _geo(self, e: float, n: float, u: float):
        lat = self.rx[0] + n / _M_LAT
        lon = self.rx[1] + e / (_M_LAT * math.cos(math.radians(self.rx[0])))
        return lat, lon, self.rx[2] + u

    def frame(self, k: int) -> tuple[float, bytes]:
        """``(t_s, frame bytes)`` of frame ``k`` (1-based)."""
        i = (k - 1) % self.n
        step = (k - 1) // self.n
        d = self.drones[i]
        t_rel = step * self.period + i * self.period / self.n
        a = d["phase"] + d["w"] * t_rel
        ce, cn = d["center"]
        e, n = ce + d["r"] * math.cos(a), cn + d["r"] * math.sin(a)
        ve, vn = -d["r"] * d["w"] * math.sin(a), d["r"] * d["w"] * math.cos(a)
        course = math.degrees(math.atan2(ve, vn)) % 360.0
        true = d["true"] if d["spoofer"] else (e, n, d["h"])
        dist = math.sqrt(true[0] ** 2 + true[1] ** 2 + (true[2] - 2.0) ** 2)
        g = np.random.default_rng([self.seed, k])
        s_lo, s_hi = self.ranging.sigma_r_min_db, self.ranging.sigma_r_max_db
        sig = g.uniform(s_lo, s_hi) if s_hi > s_lo else s_lo
        rssi = float(mean_rssi_dbm(np.array([max(dist, 1.0)]), self.ranging)[0]) + \
            sig * g.standard_normal()
        rssi = int(max(-127, min(0, round(rssi))))
        t = self.t0 + t_rel
        lat, lon, alt = self._geo(e, n, d["h"])
        op = self._geo(ce, cn, 0.0)
        ts_hour = round((t % 3600.0) * 10) / 10 % 3600.0
        pack = encode_pack([
            encode_basic_id(d["serial"]),
            encode_location(lat, lon, alt_m=alt, height_m=d["h"], speed_mps=d["v"],
                            direction_deg=course, vspeed_mps=0.0, h_accuracy=10,
                            v_accuracy=4, speed_accuracy=3, ts_hour_s=ts_hour, ts_accuracy=2),
            _system(op, t),
            encode_operator_id(f"OP-{d['serial']}")])
        return t, _radiotap_beacon(d["mac"], f"DRONE-{i}".encode(), rssi, step, pack)


def _system(op, t: float) -> bytes:
    from ..remoteid.decode import ODID_EPOCH_UNIX_S

    m = bytearray(encode_system(op[0], op[1], operator_alt_m=op[2], operator_location_type=1,
                                classification_type=1, category=1, ua_class=2))
    struct.pack_into("<I", m, 20, max(0, int(t) - ODID_EPOCH_UNIX_S))
    return bytes(m)


def write_capture(path, n_messages: int = 100_000, *, seed: int = 0, swarm: Swarm | None = None,
                  other_frames_per_odid: int = 0) -> dict:
    """Write the swarm's frames to a pcap (radiotap) until ``n_messages`` messages.

    Parameters
    ----------
    path : str or Path
    n_messages : int
        At least this many Open Drone ID messages (4 per frame).
    seed : int
    swarm : Swarm, optional
    other_frames_per_odid : int
        Foreign frames (a plain Beacon without Remote ID) after each Remote ID frame.

    Returns
    -------
    dict
        ``frames``, ``odid_frames``, ``messages``, ``duration_s``.
    """
    sw = swarm or Swarm(seed)
    n_frames = -(-int(n_messages) // 4)
    other = _radiotap_beacon(b"\x02\x11\x22\x33\x44\x55", b"cafe", -70, 0, None)
    total = 0
    t = sw.t0
    with open(path, "wb") as fh:
        fh.write(struct.pack("<IHHiIII", 0xA1B2C3D4, 2, 4, 0, 0, 65535, 127))
        for k in range(1, n_frames + 1):
            t, f = sw.frame(k)
            for data, tt in [(f, t)] + [(other, t)] * other_frames_per_odid:
                sec = int(tt)
                fh.write(struct.pack("<IIII", sec, int(round((tt - sec) * 1e6)) % 1_000_000,
                                     len(data), len(data)) + data)
                total += 1
    return {"frames": total, "odid_frames": n_frames, "messages": 4 * n_frames,
            "duration_s": t - sw.t0}
