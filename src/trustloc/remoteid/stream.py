"""Incremental screening of Remote ID claims: one message at a time, state per sender.

:class:`StreamScreener` is the screening of both ``trustloc remoteid`` (the batch command
feeds it a capture's decoded messages in order) and ``trustloc monitor`` (which feeds it
messages as they are heard), so a replay gives the batch command's verdicts. Its checks,
each flag carrying its reason:

=================  =========================================================================
check              what is flagged
=================  =========================================================================
``speed``          a claimed ground speed above ``max_speed_mps``
``jump``           consecutive claimed fixes further apart than ``max_speed_mps`` allows
                   (beyond both fixes' stated accuracy)
``acceleration``   the track's implied velocity changing faster than ``max_accel_mps2``
``velocity``       the claimed speed or direction disagreeing with the track's own motion
``rssi_range``     TAD (``alg:TDAD``): the RSSI-implied range against the claimed distance
                   to each receiver; the sender's reputation, averaged over its last
                   ``reputation_window`` evaluations, below ``reputation_threshold``
``operator``       the operator position far from the claims, or moving implausibly fast
``takeoff``        the take-off altitude implied by altitude minus height over take-off
                   changing between messages
``identity``       one serial number on several MAC addresses of one radio family, or
                   several serial numbers on one MAC address
``time``           a Location time stamp that runs backwards, or repeats with a new position
=================  =========================================================================

The TAD test is :func:`trustloc.remoteid.screen.screen_log`'s, per (receiver, sender),
computed link by link when an epoch closes (the first message of a later epoch, or
:meth:`StreamScreener.flush`): the same numbers for time-ordered input, without tables
sized by the span. A frame time more than ``time_outlier_s`` from the screener's clock is an
outlier: counted and set aside (issue 22); ``reanchor_after`` consecutive outliers that
agree move the clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..config import Config, param
from ..errors import bad_param
from ..models.ranging import RangingModel, range_from_rssi
from ..types import Links
from .decode import basic_id_rank, sigma_p_from_accuracy

__all__ = ["StreamParams", "StreamScreener", "screen_messages", "CHECKS", "EVALUATION_COLUMNS",
           "FLAG_COLUMNS"]

CHECKS = ("speed", "jump", "acceleration", "velocity", "rssi_range", "operator", "takeoff",
          "identity", "time")
#: columns of a TAD evaluation row (``screening.csv``)
EVALUATION_COLUMNS = ("t_s", "receiver_id", "sender_id", "claim_e_m", "claim_n_m",
                      "claim_u_m", "rssi_dbm", "range_m", "claimed_dist_m", "sigma_p_m",
                      "mu_f_m", "sigma_f_m", "xi", "flagged", "reputation")
#: columns of a flag row (``verdicts.csv``)
FLAG_COLUMNS = ("t_s", "frame", "sender_id", "check", "value", "reason")

_A = 6378137.0
_E2 = 6.69437999014e-3


def _ecef(lat_deg: float, lon_deg: float, alt_m: float):
    la, lo = math.radians(lat_deg), math.radians(lon_deg)
    sl, cl, so, co = math.sin(la), math.cos(la), math.sin(lo), math.cos(lo)
    n = _A / math.sqrt(1.0 - _E2 * sl * sl)
    return ((n + alt_m) * cl * co, (n + alt_m) * cl * so, (n * (1.0 - _E2) + alt_m) * sl)


class _Frame:
    """A local East-North-Up frame about a geodetic origin (WGS-84, scalar math)."""

    __slots__ = ("o", "sl", "cl", "so", "co")

    def __init__(self, lat_deg: float, lon_deg: float, alt_m: float):
        self.o = _ecef(lat_deg, lon_deg, alt_m)
        la, lo = math.radians(lat_deg), math.radians(lon_deg)
        self.sl, self.cl, self.so, self.co = math.sin(la), math.cos(la), math.sin(lo), \
            math.cos(lo)

    def enu(self, lat_deg: float, lon_deg: float, alt_m: float):
        x, y, z = _ecef(lat_deg, lon_deg, alt_m)
        dx, dy, dz = x - self.o[0], y - self.o[1], z - self.o[2]
        e = -self.so * dx + self.co * dy
        n = -self.sl * self.co * dx - self.sl * self.so * dy + self.cl * dz
        u = self.cl * self.co * dx + self.cl * self.so * dy + self.sl * dz
        return e, n, u


def _fin(x) -> bool:
    """A finite number (message fields are floats, ints or None)."""
    return x is not None and x - x == 0


@dataclass(frozen=True)
class StreamParams(Config):
    """Thresholds of the streaming screening (defaults: generous bounds for small UAS)."""

    epoch_s: float = param(1.0, gt=0.0, unit="s", doc="epoch length for TAD evaluations")
    missing_sigma_p_m: float = param(0.0, ge=0.0, unit="m",
                                     doc="σ_p of a claim without a stated accuracy")
    unknown_h_accuracy_m: float = param(18520.0, gt=0.0, unit="m",
                                        doc="95 % bound of an 'unknown' accuracy class (TAD)")
    reputation_threshold: float = param(0.5, ge=0.0, le=1.0,
                                        doc="a sender whose mean reputation over the window "
                                            "is below this is flagged")
    reputation_window: int = param(10, ge=1, integer=True,
                                   doc="evaluations averaged for the RSSI flag")
    max_speed_mps: float = param(100.0, gt=0.0, unit="m/s", doc="fastest plausible UAS")
    max_accel_mps2: float = param(50.0, gt=0.0, unit="m/s^2",
                                  doc="largest plausible acceleration")
    min_dt_s: float = param(0.5, gt=0.0, unit="s",
                            doc="shortest interval between fixes used for kinematics")
    kinematic_accuracy_m: float = param(30.0, ge=0.0, unit="m",
                                        doc="position slack of a fix of unknown accuracy")
    speed_tolerance_mps: float = param(8.0, ge=0.0, unit="m/s",
                                       doc="claimed against implied speed")
    direction_tolerance_deg: float = param(60.0, gt=0.0, le=180.0, unit="deg",
                                           doc="claimed against implied course")
    min_direction_speed_mps: float = param(5.0, ge=0.0, unit="m/s",
                                           doc="course compared above this implied speed")
    operator_max_distance_m: float = param(15000.0, gt=0.0, unit="m",
                                           doc="farthest plausible drone-operator distance")
    operator_max_speed_mps: float = param(60.0, gt=0.0, unit="m/s",
                                          doc="fastest plausible operator motion")
    takeoff_tolerance_m: float = param(30.0, gt=0.0, unit="m",
                                       doc="change of the implied take-off altitude")
    time_outlier_s: float = param(3600.0, gt=0.0, unit="s",
                                  doc="a frame this far from the clock is an outlier")
    reanchor_after: int = param(16, ge=1, integer=True,
                                doc="agreeing outliers in a row that move the clock")


class _Sender:
    __slots__ = ("fix", "vel", "last_loc", "takeoff_alt", "operator", "loc_ts",
                 "flags", "messages", "uas_id", "id_rank", "serials", "reps")

    def __init__(self):
        self.fix = None          # (t, e, n, u, slack) of the kinematic reference fix
        self.vel = None          # (t, ve, vn) implied velocity at the reference
        self.last_loc = None
        self.takeoff_alt = None
        self.operator = None     # (t, e, n)
        self.loc_ts = {}         # transport -> (ts_hour_s, counter, lat, lon)
        self.flags: dict = {}    # check -> {"count", "reason", "t_s", "value"}
        self.messages = 0
        self.uas_id = ""
        self.id_rank = None
        self.serials: dict = {}  # id_type -> set of ids
        self.reps: list = []     # sender reputation after its latest evaluations


class StreamScreener:
    """Screen Remote ID messages as they arrive.

    Parameters
    ----------
    receivers : dict, optional
        ``{receiver id: (lat_deg, lon_deg, alt_m)}``; without receivers there is no RSSI
        test (the other checks run).
    ranging : RangingModel, optional
        Path-loss model (default :func:`trustloc.remoteid.screen.demo_ranging`).
    tad : TADParams, optional
    params : StreamParams, optional
    target_of : callable, optional
        ``row -> receiver id`` (default: the only receiver).

    Notes
    -----
    :meth:`feed` returns the flag rows (:data:`FLAG_COLUMNS`) the message raised and the TAD
    evaluation rows (:data:`EVALUATION_COLUMNS`) of any epoch it closed;
    :meth:`flush` closes the last epoch. :meth:`senders` gives each sender's state.
    """

    def __init__(self, receivers: dict | None = None, ranging: RangingModel | None = None,
                 *, tad=None, params: StreamParams | None = None, target_of=None,
                 error_table=None):
        from ..detectors.tad import TADDetector, TADParams
        from ..models.combined import default_table
        from .screen import demo_ranging

        self.params = params or StreamParams()
        self.ranging = ranging or demo_ranging()
        if not isinstance(self.ranging, RangingModel):
            raise bad_param("StreamScreener", "ranging", "a RangingModel",
                            type(self.ranging).__name__)
        self.tad = tad or TADParams()
        self.det = TADDetector(self.tad)
        self.receivers = dict(receivers or {})
        self.rx_geo = {}
        self.frame = None
        if self.receivers:
            first = next(iter(self.receivers.values()))
            self.frame = _Frame(*first)
            self.rx_geo = {k: self.frame.enu(*v) for k, v in self.receivers.items()}
            self.table = error_table or default_table(self.ranging)
        self.target_of = target_of or (lambda r: next(iter(self.receivers)))
        self.state: dict[str, _Sender] = {}
        self.links: dict = {}        # (rx, sender) -> [reputation, seen, flagged, evals, pens]
        self.sender_links: dict = {}  # sender -> its link keys
        self.pending: dict = {}      # (rx, sender) -> claim of the open epoch
        self.t0 = None
        self.k = None
        self.clock = None
        self.outlier_run: list = []
        self.counts = {"messages": 0, "time_outliers": 0, "clock_reanchored": 0,
                       "tad_rows": 0, "evaluations": 0}
        self.serial_macs: dict = {}  # (serial, family) -> set of senders
        self.local = {}              # sender -> _Frame for kinematics without receivers

    # ---------------------------------------------------------------------------- feed
    def feed(self, row: dict) -> tuple[list, list]:
        """Screen one decoded message; returns ``(flags, evaluations)``."""
        self.counts["messages"] += 1
        t = row["t_s"]
        if not self._clock_ok(t):
            return [], []
        s = self.state.get(row["sender_id"])
        if s is None:
            s = self.state[row["sender_id"]] = _Sender()
        s.messages += 1
        flags: list = []
        evals: list = []
        mt = row["msg_type"]
        if mt == "location":
            self._location(row, s, flags, evals)
        elif mt == "basic_id":
            self._basic_id(row, s, flags)
        elif mt == "system":
            self._system(row, s, flags)
        return flags, evals

    def flush(self) -> tuple[list, list]:
        """Close the open epoch; returns ``(flags, evaluations)`` as :meth:`feed`."""
        flags: list = []
        evals = self._close_epoch(flags)
        return flags, evals

    def _clock_ok(self, t: float) -> bool:
        p = self.params
        if not _fin(t):
            self.counts["time_outliers"] += 1
            return False
        if self.clock is None or abs(t - self.clock) <= p.time_outlier_s:
            if self.clock is None or t > self.clock:
                self.clock = t
            self.outlier_run = []
            return True
        self.counts["time_outliers"] += 1
        run = self.outlier_run
        if run and abs(t - run[0]) > p.time_outlier_s:
            run.clear()
        run.append(t)
        if len(run) >= p.reanchor_after:             # the clock itself was the outlier
            self.clock = max(run)
            self.counts["clock_reanchored"] += 1
            run.clear()
        return False

    def _flag(self, flags, row, s: _Sender, check: str, value: float, reason: str) -> None:
        f = s.flags.get(check)
        if f is None:
            f = s.flags[check] = {"count": 0}
        f.update(count=f["count"] + 1, reason=reason, t_s=row["t_s"], value=value)
        flags.append({"t_s": row["t_s"], "frame": row.get("frame"),
                      "sender_id": row["sender_id"], "check": check, "value": value,
                      "reason": reason})

    def _frame_of(self, row, lat: float, lon: float) -> _Frame:
        """The receivers' frame, or without receivers the sender's own (about its first fix)."""
        if self.frame is not None:
            return self.frame
        frame = self.local.get(row["sender_id"])
        if frame is None:
            frame = self.local[row["sender_id"]] = _Frame(lat, lon, 0.0)
        return frame

    # ----------------------------------------------------------------------- Location
    def _location(self, row, s: _Sender, flags, evals) -> None:
        p = self.params
        lat, lon = row["lat_deg"], row["lon_deg"]
        sp = row["speed_mps"]
        if _fin(sp) and sp > p.max_speed_mps:
            self._flag(flags, row, s, "speed", sp, f"claimed speed {sp:g} m/s above "
                       f"{p.max_speed_mps:g} m/s")
        if not (_fin(lat) and _fin(lon)):
            return
        self._time_stamp(row, s, flags)
        alt = row["alt_m"] if _fin(row["alt_m"]) else row["alt_baro_m"]
        h = row["height_m"]
        if _fin(alt) and _fin(h) and row.get("height_ref") == "over_takeoff":
            to = alt - h
            if s.takeoff_alt is None:
                s.takeoff_alt = to
            elif abs(to - s.takeoff_alt) > p.takeoff_tolerance_m:
                self._flag(flags, row, s, "takeoff", to - s.takeoff_alt,
                           f"take-off altitude {to:.1f} m (altitude - height) moved "
                           f"{to - s.takeoff_alt:+.1f} m from {s.takeoff_alt:.1f} m")
        e, n, u = self._frame_of(row, lat, lon).enu(lat, lon, alt if _fin(alt) else 0.0)
        s.last_loc = (row["t_s"], e, n, u)
        self._kinematics(row, s, flags, e, n)
        if s.operator is not None:
            _, oe, on = s.operator
            d = math.hypot(e - oe, n - on)
            if d > p.operator_max_distance_m:
                self._flag(flags, row, s, "operator", d, f"claim {d:.0f} m from the "
                           f"operator position (more than {p.operator_max_distance_m:g} m)")
        if self.frame is not None and _fin(alt) and _fin(row["rssi_dbm"]):
            self._tad_claim(row, (e, n, u), evals, flags)

    def _kinematics(self, row, s: _Sender, flags, e: float, n: float) -> None:
        p = self.params
        t = row["t_s"]
        acc = row["h_accuracy_m"]
        slack = acc if _fin(acc) and acc <= 1000.0 else p.kinematic_accuracy_m
        ref = s.fix
        if ref is None:
            s.fix = (t, e, n, slack)
            return
        dt = t - ref[0]
        if dt < p.min_dt_s:
            return
        de, dn = e - ref[1], n - ref[2]
        dist = math.hypot(de, dn)
        allowed = p.max_speed_mps * dt + slack + ref[3]
        if dist > allowed:
            self._flag(flags, row, s, "jump", dist, f"moved {dist:.0f} m in {dt:.1f} s "
                       f"(at most {allowed:.0f} m at {p.max_speed_mps:g} m/s)")
        ve, vn = de / dt, dn / dt
        if s.vel is not None:
            dtv = t - s.vel[0]
            a = math.hypot(ve - s.vel[1], vn - s.vel[2]) / dtv if dtv > 0 else 0.0
            a_allowed = p.max_accel_mps2 + 2.0 * (slack + ref[3]) / (dt * dtv)
            if a > a_allowed:
                self._flag(flags, row, s, "acceleration", a, f"implied acceleration "
                           f"{a:.1f} m/s² (at most {a_allowed:.1f} m/s²)")
        v = math.hypot(ve, vn)
        sp, dr = row["speed_mps"], row["direction_deg"]
        v_slack = (slack + ref[3]) / dt
        if _fin(sp) and abs(sp - v) > p.speed_tolerance_mps + v_slack:
            self._flag(flags, row, s, "velocity", sp - v, f"claimed speed {sp:g} m/s, the "
                       f"track moves at {v:.1f} m/s over {dt:.1f} s")
        elif _fin(dr) and v >= p.min_direction_speed_mps + v_slack:
            course = math.degrees(math.atan2(ve, vn)) % 360.0
            diff = abs((dr - course + 180.0) % 360.0 - 180.0)
            if diff > p.direction_tolerance_deg:
                self._flag(flags, row, s, "velocity", diff, f"claimed course {dr:g}°, the "
                           f"track heads {course:.0f}° ({diff:.0f}° apart)")
        s.vel = (t, ve, vn)
        s.fix = (t, e, n, slack)

    def _time_stamp(self, row, s: _Sender, flags) -> None:
        ts = row["ts_hour_s"]
        if not _fin(ts):
            return
        key = row["transport"]
        prev = s.loc_ts.get(key)
        cur = (ts, row["counter"], row["lat_deg"], row["lon_deg"])
        s.loc_ts[key] = cur
        if prev is None or prev[1] == cur[1]:
            return
        back = (prev[0] - ts) % 3600.0            # the hour wraps
        if ts == prev[0] and (prev[2], prev[3]) != (cur[2], cur[3]):
            self._flag(flags, row, s, "time", 0.0, f"time stamp {ts:g} s after the hour "
                       f"repeats with a new position (counter {prev[1]} -> {cur[1]})")
        elif 0.0 < back < 1800.0:
            self._flag(flags, row, s, "time", -back, f"time stamp runs backwards "
                       f"{back:.1f} s ({prev[0]:g} -> {ts:g} s after the hour)")

    # ------------------------------------------------------------ Basic ID, System
    def _basic_id(self, row, s: _Sender, flags) -> None:
        br = basic_id_rank(row)
        if br is None:
            return
        if s.id_rank is None or br[0] < s.id_rank:
            s.id_rank, s.uas_id = br[0], br[1]
        ids = s.serials.setdefault(row["id_type"], set())
        if br[1] not in ids:
            ids.add(br[1])
            if len(ids) > 1:
                self._flag(flags, row, s, "identity", len(ids), f"{len(ids)} {row['id_type']}"
                           f" IDs on MAC {row['sender_id']}: {', '.join(sorted(ids))}")
        if row["id_type"] != "serial_number":
            return
        fam = "ble" if str(row["transport"]).startswith("ble") else "wifi"
        macs = self.serial_macs.setdefault((br[1], fam), set())
        if row["sender_id"] not in macs:
            macs.add(row["sender_id"])
            if len(macs) > 1:
                for mac in sorted(macs):
                    other = self.state.get(mac)
                    if other is not None:
                        self._flag(flags, {**row, "sender_id": mac}, other, "identity",
                                   len(macs), f"serial {br[1]} broadcast by {len(macs)} "
                                   f"{fam} MACs: {', '.join(sorted(macs))}")

    def _system(self, row, s: _Sender, flags) -> None:
        p = self.params
        lat, lon = row["operator_lat_deg"], row["operator_lon_deg"]
        if not (_fin(lat) and _fin(lon)):
            return
        e, n, _ = self._frame_of(row, lat, lon).enu(lat, lon, 0.0)
        t = row["t_s"]
        if s.operator is not None:
            t0, e0, n0 = s.operator
            d = math.hypot(e - e0, n - n0)
            dt = t - t0
            if d > p.operator_max_speed_mps * max(dt, 0.0) + 2.0 * p.kinematic_accuracy_m:
                self._flag(flags, row, s, "operator", d, f"operator position moved {d:.0f} m "
                           f"in {dt:.1f} s")
        s.operator = (t, e, n)

    # ----------------------------------------------------------------------- TAD
    def _tad_claim(self, row, enu, evals, flags) -> None:
        p = self.params
        t = row["t_s"]
        if self.t0 is None:
            self.t0, self.k = t, 0
        k = math.floor((t - self.t0) / p.epoch_s)
        if k > self.k:
            evals.extend(self._close_epoch(flags))
            self.k = k
        h = row["h_accuracy_m"] if _fin(row["h_accuracy_m"]) else p.unknown_h_accuracy_m
        v = row["v_accuracy_m"] if _fin(row["v_accuracy_m"]) else math.nan
        rx = str(self.target_of(row))
        if rx not in self.rx_geo:
            raise bad_param("StreamScreener", "receivers", f"a position for receiver {rx!r}",
                            sorted(self.rx_geo))
        self.counts["tad_rows"] += 1
        self.pending[(rx, row["sender_id"])] = (t, enu, float(row["rssi_dbm"]),
                                                 sigma_p_from_accuracy(h, v), row)

    def _close_epoch(self, flags: list) -> list:
        if not self.pending:
            return []
        from ..detectors.base import DetectionContext
        from ..detectors.tad import residual_cdf

        keys = sorted(self.pending)
        claims = [self.pending[k] for k in keys]
        self.pending = {}
        L = len(keys)
        pos = np.array([c[1] for c in claims], dtype=float).reshape(L, 1, 3)
        rssi = np.array([c[2] for c in claims], dtype=float)
        rng_m = np.asarray(range_from_rssi(rssi, self.ranging), dtype=float).reshape(L, 1)
        sig = np.array([c[3] for c in claims], dtype=float).reshape(L, 1)
        rx_pos = np.array([self.rx_geo[k[0]] for k in keys], dtype=float)
        mask = np.ones((L, 1), dtype=bool)
        links = Links(pos, rng_m, sig, mask, np.zeros((L, 1), dtype=np.int64))
        mu, sf = self.table.lookup(rng_m.ravel(), sig.ravel())
        mu = np.asarray(mu, dtype=float).reshape(L, 1)
        sf = np.asarray(sf, dtype=float).reshape(L, 1)
        state = self.det.init_state(L, 1)
        for i, k in enumerate(keys):
            st = self.links.get(k)
            if st is not None:
                state["reputation"][i, 0], state["seen"][i, 0], state["flagged"][i, 0] = \
                    st[0], st[1], st[2]
        ctx = DetectionContext(mu_f_m=mu, sigma_f_m=sf, prev_position_m=rx_pos.copy())
        _, state = self.det.weights(state, links, ctx)
        fl, state = self.det.update(state, links, rx_pos.copy(), ctx)
        xi = residual_cdf(rx_pos, links, mu, sf, self.tad)
        dist = np.linalg.norm(pos[:, 0, :] - rx_pos, axis=-1)
        rows = []
        touched = set()
        for i, k in enumerate(keys):
            st = self.links.get(k)
            if st is None:
                st = self.links[k] = [0.0, 0, False, 0, 0]
                self.sender_links.setdefault(k[1], []).append(k)
            st[0] = float(state["reputation"][i, 0])
            st[1] = int(state["seen"][i, 0])
            st[2] = bool(state["flagged"][i, 0])
            st[3] += 1
            st[4] += int(bool(fl[i, 0]))
            c = claims[i]
            rows.append({"t_s": float(c[0]), "receiver_id": k[0], "sender_id": k[1],
                         "claim_e_m": float(pos[i, 0, 0]), "claim_n_m": float(pos[i, 0, 1]),
                         "claim_u_m": float(pos[i, 0, 2]), "rssi_dbm": float(rssi[i]),
                         "range_m": float(rng_m[i, 0]), "claimed_dist_m": float(dist[i]),
                         "sigma_p_m": float(sig[i, 0]), "mu_f_m": float(mu[i, 0]),
                         "sigma_f_m": float(sf[i, 0]), "xi": float(xi[i, 0]),
                         "flagged": bool(fl[i, 0]), "reputation": st[0]})
            touched.add(k[1])
        self.counts["evaluations"] += L
        by_sender = {r["sender_id"]: r for r in rows}
        p = self.params
        for snd in sorted(touched):
            rep = self.reputation(snd)
            s = self.state[snd]
            s.reps.append(rep)
            del s.reps[:-p.reputation_window]
            mean = sum(s.reps) / len(s.reps)
            if len(s.reps) >= min(3, p.reputation_window) and mean < p.reputation_threshold:
                r = by_sender[snd]
                c = next(cl for k, cl in zip(keys, claims) if k[1] == snd)
                self._flag(flags, c[4], s, "rssi_range", mean,
                           f"reputation {mean:.2f} < {p.reputation_threshold:g} over the last "
                           f"{len(s.reps)} evaluations: claims {r['claimed_dist_m']:.0f} m "
                           f"from {r['receiver_id']}, RSSI {r['rssi_dbm']:g} dBm implies "
                           f"{r['range_m']:.0f} m")
        return rows

    # ----------------------------------------------------------------------- state
    def reputation(self, sender_id: str):
        """Mean TAD reputation over the receivers that have heard ``sender_id`` (None: never
        evaluated)."""
        keys = self.sender_links.get(sender_id)
        if not keys:
            return None
        return sum(self.links[k][0] for k in keys) / len(keys)

    def senders(self) -> dict:
        """Per sender: ``uas_id``, ``messages``, ``reputation``, ``flags`` (check ->
        count, last reason, time, value) and ``status`` (``"flagged"`` / ``"ok"``)."""
        out = {}
        for sid, s in self.state.items():
            rep = self.reputation(sid)
            out[sid] = {"uas_id": s.uas_id, "messages": s.messages, "reputation": rep,
                        "flags": {k: dict(v) for k, v in s.flags.items()},
                        "status": "flagged" if s.flags else "ok"}
        return out

    def summary(self) -> dict:
        """:meth:`trustloc.remoteid.screen.Screening.summary`'s shape: per sender and
        receiver, evaluations, penalties and the final reputation, plus the flags."""
        out: dict = {"receivers": sorted(self.rx_geo), "senders": {},
                     "counts": dict(self.counts)}
        for sid, info in sorted(self.senders().items()):
            per_rx = {rx: {"evaluations": v[3], "penalties": v[4], "reputation_final": v[0]}
                      for (rx, s), v in sorted(self.links.items()) if s == sid}
            out["senders"][sid] = {"per_receiver": per_rx,
                                   "reputation_final": info["reputation"],
                                   "status": info["status"],
                                   "flags": {k: {"count": v["count"], "reason": v["reason"]}
                                             for k, v in sorted(info["flags"].items())}}
        return out


def screen_messages(captures, receivers: dict | None = None,
                    ranging: RangingModel | None = None, *, params: StreamParams | None = None,
                    target_of=None, tad=None):
    """Screen decoded captures with one :class:`StreamScreener`, as the monitor would.

    Parameters
    ----------
    captures : list of list of dict
        Each capture's message rows in capture order; captures are merged by time (each
        one's own order kept), so one capture is screened exactly in its frame order.
    receivers, ranging, params, target_of, tad
        As :class:`StreamScreener`.

    Returns
    -------
    (StreamScreener, list, list)
        The screener (its final state) and every flag and evaluation row, in order.
    """
    import heapq

    sc = StreamScreener(receivers, ranging, tad=tad, params=params, target_of=target_of)
    flags: list = []
    evals: list = []
    for r in heapq.merge(*captures, key=lambda r: r["t_s"]):
        f, e = sc.feed(r)
        flags.extend(f)
        evals.extend(e)
    f, e = sc.flush()
    flags.extend(f)
    evals.extend(e)
    return sc, flags, evals
