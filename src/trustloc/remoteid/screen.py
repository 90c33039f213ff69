"""Plausibility screening of Remote ID claims with TAD's reputation (``alg:TDAD``).

Setting. A receiver at a known position p_k hears sender n broadcast a claimed position
p°_n with its RSSI; the path-loss model (``eq:pathloss``, :class:`RangingModel`) turns the
RSSI into a range d°_n. This is the paper's link with the roles of Sec. VI: the receiver is
the target, the sender the anchor whose broadcast position may be falsified. The receiver's
position is surveyed, so ``alg:TDAD``'s "current position estimate" *is* p_k and TAD runs
unchanged — :class:`trustloc.detectors.tad.TADDetector` through its detector protocol
(``init_state`` / ``weights`` / ``update``), exactly as :class:`trustloc.localizer.Localizer`
drives it, with ``DetectionContext.prev_position_m`` = p_k::

    (μ^f, σ^f) = error_table(ranging).lookup(d°_n, σ_p,n)     # σ_p from the accuracy class
    Ê_n = |‖p_k − p°_n‖ − d°_n + μ^f|,  ξ_n = Φ(Ê_n / max(σ^f, σ_p,min))
    penalty if ξ_n > ε^t, else reward;  r ← clip(γ (r − 1) + 1 + r̂, 0, 1)

Epochs. Messages arrive asynchronously; time is cut into epochs of ``epoch_s`` from the
log's first row and, per (receiver, sender), the epoch's last Location message is
evaluated (its claim and its own RSSI). A sender not heard in an epoch keeps its
reputation (no evidence either way, as in TAD). Reputation is per (receiver, sender); the
sender-level figure reported is the mean over the receivers that have heard it.

What it can tell and what it cannot
-----------------------------------
* It tests one thing: is the claimed distance to each receiver consistent with the range
  the RSSI implies, within the spread the error model expects. A claim far from where the
  signal comes from is caught within a few epochs.
* One receiver constrains only the distance: every claim on the sphere of radius d° around
  it is equally plausible. A spoofer who knows the receiver's position can move its claim
  along that sphere (the RSSI-range circle on the ground) and is never penalised there;
  only other receivers at other bearings break the ambiguity (``synthetic_demo``'s
  "circle" scenario).
* RSSI ranging is coarse: under ``log_base="10"`` (the physically plausible reading for
  radios) 1 dB of RSSI error is a 7.7 % range error at n_p = 3, so σ^f grows with distance
  and small offsets (below a few σ^f) are invisible.
* It depends on calibration: a path-loss model a few dB off rescales every range
  (``exp(κ Δ)``) and turns honest senders into suspects (or hides spoofers); the demo's
  calibration sweep quantifies this. Real receivers differ by antenna, orientation,
  body shadowing and multipath, none of which the log-normal model carries.
* A spoofer that also controls its transmit power (or transmits from where it claims to
  be) defeats RSSI screening entirely; so does a correct claim sent with a forged ID. It
  says nothing about identity (Basic ID) claims.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .._validate import check_type
from ..config import Config, param
from ..errors import ConfigError, InputError, bad_param
from ..models.ranging import RangingModel, range_from_rssi, rssi_dbm
from ..types import Links

__all__ = ["ScreenParams", "Screening", "screen_log", "time_outliers", "demo_ranging",
           "synthetic_demo",
           "DemoParams", "location_log", "load_ranging"]

def demo_ranging() -> RangingModel:
    """The path-loss model screening assumes when none is given: ``tab:pathpara``'s
    parameters read with ``log_base="10"``, the physically plausible reading for real radios
    (:mod:`trustloc.models.ranging`)."""
    return RangingModel(log_base="10")


@dataclass(frozen=True)
class ScreenParams(Config):
    """How claims are grouped for TAD.

    Attributes
    ----------
    epoch_s : float
        Epoch length (s): per (receiver, sender) the epoch's last Location message is
        evaluated.
    missing_sigma_p_m : float
        σ_p used for a row without ``anchor_sigma_m`` (TAD's floor σ_p,min applies anyway).
    """

    epoch_s: float = param(1.0, gt=0.0, unit="s", doc="epoch length for TAD evaluations")
    missing_sigma_p_m: float = param(0.0, ge=0.0, unit="m",
                                     doc="σ_p of a claim without a stated accuracy")
    time_outlier_s: float = param(3600.0, gt=0.0, unit="s",
                                  doc="a time stamp this far from the capture's main span "
                                      "is an outlier, set aside")
    max_table_bytes: float = param(2.0 * 2**30, gt=0.0, unit="B",
                                   doc="largest epoch × receiver × sender table allowed")


def time_outliers(t, gap_s: float) -> np.ndarray:
    """Mask of time stamps outside the capture's main span.

    Sorted time stamps are cut into runs wherever two neighbours are more than ``gap_s``
    apart; the run holding the most stamps (the earliest on a tie) is the span, every other
    stamp an outlier (a record stamped in 2106 in a capture of 2023). No table is sized by
    the outliers.
    """
    t = np.asarray(t, dtype=float)
    out = ~np.isfinite(t)
    idx = np.flatnonzero(~out)
    if idx.size == 0:
        return out
    order = idx[np.argsort(t[idx], kind="stable")]
    ts = t[order]
    cuts = np.flatnonzero(np.diff(ts) > gap_s) + 1
    starts = np.concatenate([[0], cuts])
    ends = np.concatenate([cuts, [ts.size]])
    best = int(np.argmax(ends - starts))
    keep = np.zeros(t.shape, dtype=bool)
    keep[order[starts[best]:ends[best]]] = True
    return ~keep


@dataclass
class Screening:
    """Result of :func:`screen_log`.

    Attributes
    ----------
    receivers, senders : list of str
        Receiver (target) and sender (anchor) ids; arrays index them in this order.
    epoch_t_s : ndarray (K,)
        End time of each epoch (log clock).
    reputation : ndarray (K, B, N)
        Reputation after each epoch (the initial value before a sender is first heard).
    evaluated, flagged : ndarray (K, B, N) bool
        Link evaluated in the epoch; penalised in the epoch.
    rows : list of dict
        One per evaluation: ``t_s, receiver_id, sender_id, claim_e_m, claim_n_m, claim_u_m,
        rssi_dbm, range_m, claimed_dist_m, sigma_p_m, mu_f_m, sigma_f_m, xi, flagged,
        reputation``.
    receiver_enu_m : ndarray (B, 3)
    params : dict
        The ranging model, TAD and screening parameters used.
    """

    receivers: list
    senders: list
    epoch_t_s: np.ndarray
    reputation: np.ndarray
    evaluated: np.ndarray
    flagged: np.ndarray
    rows: list
    receiver_enu_m: np.ndarray
    params: dict = field(default_factory=dict)

    def first_heard(self) -> np.ndarray:
        """(B, N) index of the first epoch a link was evaluated (-1: never)."""
        ev = self.evaluated
        first = np.argmax(ev, axis=0)
        return np.where(ev.any(axis=0), first, -1)

    def sender_reputation(self) -> np.ndarray:
        """(K, N) mean reputation over the receivers that have heard the sender so far
        (NaN before any has)."""
        heard = np.cumsum(self.evaluated, axis=0) > 0
        num = np.where(heard, self.reputation, 0.0).sum(axis=1)
        cnt = heard.sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(cnt > 0, num / np.maximum(cnt, 1), np.nan)

    def summary(self) -> dict:
        """Per (receiver, sender): evaluations, penalties, mean/min/final reputation; per
        sender: the final and time-averaged receiver-mean reputation."""
        out: dict = {"receivers": list(self.receivers), "senders": {}}
        heard = np.cumsum(self.evaluated, axis=0) > 0
        srep = self.sender_reputation()
        for n, s in enumerate(self.senders):
            per_rx = {}
            for b, r in enumerate(self.receivers):
                h = heard[:, b, n]
                if not h.any():
                    continue
                rep = self.reputation[h, b, n]
                per_rx[r] = {"evaluations": int(self.evaluated[:, b, n].sum()),
                             "penalties": int(self.flagged[:, b, n].sum()),
                             "reputation_mean": float(rep.mean()),
                             "reputation_min": float(rep.min()),
                             "reputation_final": float(rep[-1])}
            sr = srep[:, n]
            fin = sr[np.isfinite(sr)]
            out["senders"][s] = {
                "per_receiver": per_rx,
                "reputation_final": float(fin[-1]) if fin.size else None,
                "reputation_mean": float(fin.mean()) if fin.size else None,
            }
        out["params"] = self.params
        return out


def _receiver_positions(receivers, log_targets) -> tuple[list, np.ndarray]:
    if not isinstance(receivers, dict) or not receivers:
        raise bad_param("screen_log", "receivers",
                        "a non-empty dict {receiver id: (x, y, z) in the log's frame}",
                        type(receivers).__name__)
    ids = [t for t in log_targets if t in receivers]
    missing = [t for t in log_targets if t not in receivers]
    if missing:
        raise bad_param("screen_log", "receivers", f"a position for every receiver of the "
                        f"log {log_targets}", f"none for {missing}")
    pos = np.array([np.asarray(receivers[t], dtype=float).reshape(3) for t in ids])
    if not np.all(np.isfinite(pos)):
        raise bad_param("screen_log", "receivers", "finite positions", pos.tolist())
    return ids, pos


def screen_log(log, receivers: dict, ranging: RangingModel | None = None, *,
               tad=None, params: ScreenParams | None = None, error_table=None,
               keep_rows: bool = True) -> Screening:
    """Rate each sender of a measurement log with TAD's reputation, per receiver.

    Parameters
    ----------
    log : trustloc.io.log.MeasurementLog
        Targets are receivers, anchors are senders; each row a Location claim
        (``anchor_pos_m`` in the log's local frame) with ``rssi_dbm`` and/or ``range_m``
        and, optionally, ``anchor_sigma_m``.
    receivers : dict
        ``{target_id: (x, y, z)}`` receiver positions in the log's frame (ENU about
        ``log.origin`` for geodetic logs), m.
    ranging : RangingModel, optional
        Path-loss model turning RSSI into range and sizing the expected error (default
        :func:`demo_ranging`). Rows with a ``range_m`` use it as measured.
    tad : trustloc.detectors.tad.TADParams, optional
        TAD parameters (default ``tab:setup2``).
    params : ScreenParams, optional
    error_table : object with ``lookup(range_m, sigma_p_m)``, optional
        Default :func:`trustloc.models.combined.default_table` for ``ranging``.
    keep_rows : bool
        Record one row per evaluation in :attr:`Screening.rows` (default True).

    Returns
    -------
    Screening
    """
    from ..detectors.base import DetectionContext
    from ..detectors.tad import TADDetector, TADParams, residual_cdf
    from ..models.combined import default_table

    func = "screen_log"
    ranging = demo_ranging() if ranging is None else ranging
    check_type(ranging, RangingModel, func, "ranging")
    tad = TADParams() if tad is None else tad
    check_type(tad, TADParams, func, "tad")
    params = ScreenParams() if params is None else params
    table = default_table(ranging) if error_table is None else error_table
    if len(log) == 0:
        raise bad_param(func, "log", "a log with at least one row", "an empty log")
    rx_ids, rx_pos = _receiver_positions(receivers, log.targets())
    senders = log.anchors()
    s_index = {s: i for i, s in enumerate(senders)}
    r_index = {r: i for i, r in enumerate(rx_ids)}

    rng_m = np.array(log.range_m, dtype=float)
    rssi = np.array(log.rssi_dbm, dtype=float)
    need = ~np.isfinite(rng_m)
    if np.any(need & ~np.isfinite(rssi)):
        raise bad_param(func, "log", "a range or an RSSI in every row",
                        f"{int(np.sum(need & ~np.isfinite(rssi)))} row(s) with neither")
    if np.any(need):
        rng_m[need] = range_from_rssi(rssi[need], ranging)
    sig = np.array(log.anchor_sigma_m, dtype=float)
    sig = np.where(np.isfinite(sig), sig, params.missing_sigma_p_m)

    t = np.asarray(log.t_s, dtype=float)
    outlier = time_outliers(t, params.time_outlier_s)
    t_in = t[~outlier]
    t0 = float(t_in.min())
    span = float(t_in.max()) - t0
    B, N = len(rx_ids), len(senders)
    # bound the tables before allocating them: (K, B, N) float64 + 2 bool + int64
    K_f = math.floor(span / params.epoch_s) + 1.0
    need = K_f * B * N * 18.0
    if need > params.max_table_bytes:
        raise ConfigError(f"The 'epoch_s' parameter of screen_log must give at most "
                          f"{params.max_table_bytes / 2**30:.1f} GiB of epoch tables. Got "
                          f"{params.epoch_s!r} s over a span of {span:.0f} s, {B} receiver(s) "
                          f"and {N} sender(s): {need / 2**30:.1f} GiB instead.")
    k_of = np.where(outlier, -1, np.floor((np.where(outlier, t0, t) - t0)
                                          / params.epoch_s)).astype(np.int64)
    K = int(k_of.max()) + 1
    # the last row per (epoch, receiver, sender): rows are time sorted, later ones overwrite
    last = np.full((K, B, N), -1, dtype=np.int64)
    bi = np.array([r_index[x] for x in log.target_id.tolist()])
    ni = np.array([s_index[x] for x in log.anchor_id.tolist()])
    order = np.argsort(t, kind="stable")
    order = order[~outlier[order]]
    last[k_of[order], bi[order], ni[order]] = order

    det = TADDetector(tad)
    state = det.init_state(B, N)
    ids = np.broadcast_to(np.arange(N), (B, N)).copy()
    reputation = np.empty((K, B, N))
    evaluated = np.zeros((K, B, N), dtype=bool)
    flagged = np.zeros((K, B, N), dtype=bool)
    rows = []
    for k in range(K):
        sel = last[k]
        mask = sel >= 0
        if mask.any():
            idx = np.where(mask, sel, 0)
            links = Links(np.ascontiguousarray(log.anchor_pos_m[idx], dtype=float),
                          np.where(mask, rng_m[idx], 1.0),
                          np.where(mask, sig[idx], 0.0), mask.copy(),
                          np.where(mask, ids, -1))
            mu = np.zeros((B, N))
            sf = np.ones((B, N))
            mu[mask], sf[mask] = table.lookup(links.range_m[mask], links.sigma_p_m[mask])
            ctx = DetectionContext(mu_f_m=mu, sigma_f_m=sf, prev_position_m=rx_pos.copy())
            _, state = det.weights(state, links, ctx)
            fl, state = det.update(state, links, rx_pos.copy(), ctx)
            xi = residual_cdf(rx_pos, links, mu, sf, tad)
            evaluated[k] = mask
            flagged[k] = np.asarray(fl, dtype=bool) & mask
            dist = np.linalg.norm(links.anchor_pos_m - rx_pos[:, None, :], axis=-1)
            rep_now = state["reputation"]
            for b, n in zip(*np.nonzero(mask)) if keep_rows else ():
                i = int(sel[b, n])
                rows.append({
                    "t_s": float(t[i]), "receiver_id": rx_ids[b], "sender_id": senders[n],
                    "claim_e_m": float(links.anchor_pos_m[b, n, 0]),
                    "claim_n_m": float(links.anchor_pos_m[b, n, 1]),
                    "claim_u_m": float(links.anchor_pos_m[b, n, 2]),
                    "rssi_dbm": float(rssi[i]), "range_m": float(rng_m[i]),
                    "claimed_dist_m": float(dist[b, n]), "sigma_p_m": float(sig[i]),
                    "mu_f_m": float(mu[b, n]), "sigma_f_m": float(sf[b, n]),
                    "xi": float(xi[b, n]), "flagged": bool(flagged[k, b, n]),
                    "reputation": float(rep_now[b, n])})
        reputation[k] = state["reputation"]
    epoch_t = t0 + params.epoch_s * (np.arange(K) + 1.0)
    used = {"ranging": {k: getattr(ranging, k) for k in ("n_p", "d0_m", "p0_dbm",
                                                          "sigma_r_min_db", "sigma_r_max_db",
                                                          "log_base")},
            "tad": {k: getattr(tad, k) for k in ("reward", "penalty", "forget", "threshold",
                                                 "sigma_floor_m", "cdf_reading",
                                                 "update_reading", "branch_reading",
                                                 "order")},
            "epoch_s": params.epoch_s, "time_outliers": int(outlier.sum())}
    return Screening(rx_ids, senders, epoch_t, reputation, evaluated, flagged, rows,
                     rx_pos, used)


# ------------------------------------------------------------------------------------------
# decoded Location messages -> measurement log
# ------------------------------------------------------------------------------------------
def location_log(rows, *, target_of=None, origin=None, ranging: RangingModel | None = None,
                 unknown_h_accuracy_m: float = 18520.0):
    """The Location messages of decoded rows as a measurement log (anchors = senders).

    Parameters
    ----------
    rows : list of dict
        Rows of :func:`trustloc.remoteid.decode.decode_capture`.
    target_of : callable, optional
        ``row -> target (receiver) id``; default ``"rx0"`` for every row.
    origin : (lat_deg, lon_deg, alt_m), optional
        ENU origin (default: the first usable claim).
    ranging : RangingModel, optional
        When given, ``range_m`` = the RSSI inverted through it; otherwise RSSI only.
    unknown_h_accuracy_m : float
        95 % horizontal bound assumed for a claim whose accuracy class is "unknown" (default
        the coarsest defined class, 10 NM = 18.52 km).

    Returns
    -------
    (MeasurementLog or None, dict)
        The log (None when no message is usable) and counts: ``location_messages``,
        ``rows``, ``skipped_no_fix``, ``skipped_no_altitude``, ``skipped_no_rssi``,
        ``altitude_from_baro``, ``h_accuracy_unknown``.
    """
    from ..io.log import MeasurementLog, enu_from_geodetic
    from .decode import sigma_p_from_accuracy

    counts = {"location_messages": 0, "rows": 0, "skipped_no_fix": 0,
              "skipped_no_altitude": 0, "skipped_no_rssi": 0, "altitude_from_baro": 0,
              "h_accuracy_unknown": 0}
    target_of = target_of or (lambda r: "rx0")
    keep = []
    for r in rows:
        if r["msg_type"] != "location":
            continue
        counts["location_messages"] += 1
        if not (_finite(r["lat_deg"]) and _finite(r["lon_deg"])):
            counts["skipped_no_fix"] += 1
            continue
        alt = r["alt_m"]
        if not _finite(alt):
            if _finite(r["alt_baro_m"]):
                alt = r["alt_baro_m"]
                counts["altitude_from_baro"] += 1
            else:
                counts["skipped_no_altitude"] += 1
                continue
        if not _finite(r["rssi_dbm"]):
            counts["skipped_no_rssi"] += 1
            continue
        h = r["h_accuracy_m"]
        if not _finite(h):
            counts["h_accuracy_unknown"] += 1
            h = unknown_h_accuracy_m
        v = r["v_accuracy_m"] if _finite(r["v_accuracy_m"]) else math.nan
        keep.append((float(r["t_s"]), str(target_of(r)), str(r["sender_id"]),
                     float(r["lat_deg"]), float(r["lon_deg"]), float(alt),
                     float(r["rssi_dbm"]), sigma_p_from_accuracy(h, v)))
    if not keep:
        return None, counts
    keep.sort(key=lambda x: x[0])
    arr = list(zip(*keep))
    lat, lon, alt = (np.array(a, dtype=float) for a in arr[3:6])
    if origin is None:
        origin = (lat[0], lon[0], alt[0])
    org = {"lat_deg": float(origin[0]), "lon_deg": float(origin[1]),
           "alt_m": float(origin[2])}
    pos = enu_from_geodetic(lat, lon, alt, origin)
    rssi = np.array(arr[6], dtype=float)
    rng = range_from_rssi(rssi, ranging) if ranging is not None else np.full(rssi.shape,
                                                                              np.nan)
    counts["rows"] = len(keep)
    log = MeasurementLog(t_s=np.array(arr[0], dtype=float),
                         target_id=np.array(arr[1], dtype=object),
                         anchor_id=np.array(arr[2], dtype=object), anchor_pos_m=pos,
                         range_m=rng, rssi_dbm=rssi,
                         anchor_sigma_m=np.array(arr[7], dtype=float), origin=org,
                         report={"source": "remoteid"}, source="remoteid")
    return log, counts


def _finite(x) -> bool:
    return x is not None and isinstance(x, (int, float)) and math.isfinite(x)


def load_ranging(path) -> RangingModel:
    """A :class:`RangingModel` from a TOML file: :func:`trustloc.io.models.load_ranging`
    (the one loader; it reads ``calibrate``'s ``ranging.toml``)."""
    from ..io.models import load_ranging as _load

    return _load(path)


# ------------------------------------------------------------------------------------------
# the synthetic demonstration
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DemoParams(Config):
    """Stated geometry of the synthetic screening demo (all positions ENU, m).

    The origin is on the ground below the honest sender's first claim (claimed geodetic
    altitude minus claimed height above take-off). Receivers stand on a circle of
    ``receiver_radius_m`` around the horizontal centroid of the claimed track, at bearings
    90°, 210° and 330° (east of north: the first due east), ``receiver_height_m`` up.
    """

    receiver_radius_m: float = param(80.0, gt=0.0, unit="m",
                                     doc="radius of the receivers' circle")
    receiver_height_m: float = param(2.0, unit="m", doc="receiver antenna height")
    n_receivers: int = param(3, ge=1, integer=True, doc="number of receivers")
    spoofer_offset_e_m: float = param(-20.0, unit="m",
                                      doc="spoofer's true position east of the centroid")
    spoofer_offset_n_m: float = param(-40.0, unit="m",
                                      doc="spoofer's true position north of the centroid")
    spoofer_height_m: float = param(1.5, unit="m", doc="spoofer's true antenna height")
    ghost_shift_n_m: float = param(150.0, unit="m",
                                   doc="the ghost track: the honest claims moved north")
    spoofer_delay_s: float = param(0.05, ge=0.0, unit="s",
                                   doc="spoofer's messages follow the honest ones by")
    n_runs: int = param(200, ge=1, integer=True, doc="Monte-Carlo runs for the statistics")
    calibration_offsets_db: tuple = param((-6.0, -3.0, 0.0, 3.0, 6.0), unit="dB",
                                          doc="screener's P_r(d0) minus the true one")


def _honest_track(rows):
    """Claims of the (capture, sender) with the most usable Location fixes."""
    from collections import Counter

    ok = [r for r in rows if r["msg_type"] == "location" and _finite(r["lat_deg"])
          and _finite(r["lon_deg"]) and _finite(r["alt_m"]) and _finite(r["height_m"])]
    if not ok:
        raise InputError("The synthetic screening demo needs decoded Location messages with "
                         "a fix, a geodetic altitude and a height. Got none instead.")
    (cap, snd), _ = Counter((r["capture"], r["sender_id"]) for r in ok).most_common(1)[0]
    track = sorted((r for r in ok if r["capture"] == cap and r["sender_id"] == snd),
                   key=lambda r: r["t_s"])
    return cap, snd, track


def synthetic_demo(rows, *, ranging: RangingModel | None = None, tad=None,
                   params: DemoParams | None = None, screen: ScreenParams | None = None,
                   seed: int = 0) -> dict:
    """SYNTHETIC screening demo built on decoded claims, with one spoofed sender injected.

    The honest sender H is the decoded sender with the most usable Location fixes; its
    claims are kept as broadcast (times, positions, accuracy classes), and its *true*
    position at each message is the claim minus a draw of the claimed position error
    (isotropic Gaussian, E‖e‖² = σ_p², from the accuracy classes; independent per message).
    A spoofer S stands still at a stated point and broadcasts, right after each of H's
    messages, a claim of its own:

    * ``"ghost"`` — H's claimed track moved ``ghost_shift_n_m`` north (a drone that is not
      there);
    * ``"circle"`` — the same ghost bearing as seen from receiver rx0, but at S's true
      distance from rx0: a claim on rx0's RSSI-range circle (a spoofer that knows rx0).

    Every receiver hears every message; RSSI is drawn from ``eq:pathloss`` (``ranging``) at
    the true distance. The screener uses ``ranging`` too (calibrated), except in the
    calibration sweep (ghost scenario), where its P_r(d0) is off by each of
    ``calibration_offsets_db``. Monte-Carlo runs are independent rows of one batched TAD
    run (the detector's batch axis), seeded ``[seed, run]``.

    Returns
    -------
    dict
        ``"label": "synthetic"``, the stated geometry and models, ``"runs"`` (the run-0
        :class:`Screening` per scenario, for the figure) and ``"statistics"`` /
        ``"calibration_sweep"`` (means over ``n_runs`` runs, per receiver and per sender).
    """

    ranging = demo_ranging() if ranging is None else ranging
    params = DemoParams() if params is None else params
    cap, snd, track = _honest_track(rows)
    geo = _demo_geometry(track, params)
    R, B = params.n_runs, len(geo["receivers_enu_m"])
    M = len(geo["t_s"])
    # the honest sender's true positions: its claims minus the claimed position error
    rng = np.random.default_rng([seed, 0])
    truth_h = geo["claims"][None] + rng.standard_normal((R, M, 3)) * \
        (geo["sigma_p"][None, :, None] / math.sqrt(3.0))
    rx = geo["receivers_enu_m"]
    d_h = np.linalg.norm(truth_h[:, :, None, :] - rx[None, None], axis=-1)      # (R, M, B)
    d_s = np.broadcast_to(np.linalg.norm(geo["spoofer_true_enu_m"] - rx, axis=-1),
                          (R, M, B))
    receivers = {f"r{r}:rx{b}": rx[b] for r in range(R) for b in range(B)}
    out = {"label": "synthetic",
           "honest_source": {"capture": cap, "sender_id": snd, "location_messages": M,
                             "duration_s": float(geo["t_s"][-1] - geo["t_s"][0])},
           "spoofer_id": SPOOFER_ID,
           "geometry": {k: (v.tolist() if isinstance(v, np.ndarray) else v)
                        for k, v in geo.items() if k in (
                            "origin", "centroid_en_m", "receiver_bearings_deg",
                            "receivers_enu_m", "spoofer_true_enu_m")},
           "ranging": _model_dict(ranging),
           "demo_params": {k: getattr(params, k) for k in params.__dataclass_fields__},
           "seed": seed, "runs": {}, "statistics": {}, "calibration_sweep": {}}
    out["demo_params"]["calibration_offsets_db"] = list(params.calibration_offsets_db)
    out["geometry"]["honest_sigma_p_m"] = [float(geo["sigma_p"].min()),
                                           float(geo["sigma_p"].max())]
    for scenario in ("ghost", "circle"):
        p_h = rssi_dbm(np.maximum(d_h, 1e-3), rng, ranging)
        p_s = rssi_dbm(np.maximum(d_s, 1e-3), rng, ranging)
        log = _demo_log(geo, scenario, params, p_h, p_s)
        res = screen_log(log, receivers, ranging, tad=tad, params=screen, keep_rows=False)
        out["statistics"][scenario] = _run_statistics(res, R, B)
        one = log.subset(np.char.startswith(log.target_id.astype(str), "r0:"))
        out["runs"][scenario] = screen_log(one, {f"r0:rx{b}": rx[b] for b in range(B)},
                                           ranging, tad=tad, params=screen)
        if scenario != "ghost":
            continue
        for d in params.calibration_offsets_db:
            biased = RangingModel(**{**_model_dict(ranging), "p0_dbm": ranging.p0_dbm + d})
            res = screen_log(log, receivers, biased, tad=tad, params=screen,
                             keep_rows=False)
            out["calibration_sweep"][f"{float(d):+.1f}"] = _run_statistics(res, R, B)
    return out


def _model_dict(m: RangingModel) -> dict:
    return {k: getattr(m, k) for k in ("n_p", "d0_m", "p0_dbm", "sigma_r_min_db",
                                       "sigma_r_max_db", "log_base")}


def _demo_geometry(track, params: DemoParams) -> dict:
    from ..io.log import enu_from_geodetic
    from .decode import sigma_p_from_accuracy

    lat = np.array([r["lat_deg"] for r in track])
    lon = np.array([r["lon_deg"] for r in track])
    alt = np.array([r["alt_m"] for r in track])
    ground = float(track[0]["alt_m"] - track[0]["height_m"])
    origin = (float(lat[0]), float(lon[0]), ground)
    claims = enu_from_geodetic(lat, lon, alt, origin)
    sig = np.array([sigma_p_from_accuracy(r["h_accuracy_m"] if _finite(r["h_accuracy_m"])
                                          else 18520.0,
                                          r["v_accuracy_m"] if _finite(r["v_accuracy_m"])
                                          else math.nan) for r in track])
    c = claims[:, :2].mean(axis=0)
    bearings = (90.0 + 120.0 * np.arange(params.n_receivers)) % 360.0
    th = np.radians(bearings)
    rx = np.column_stack([c[0] + params.receiver_radius_m * np.sin(th),
                          c[1] + params.receiver_radius_m * np.cos(th),
                          np.full(th.shape, params.receiver_height_m)])
    spoofer = np.array([c[0] + params.spoofer_offset_e_m, c[1] + params.spoofer_offset_n_m,
                        params.spoofer_height_m])
    ghost = claims + np.array([0.0, params.ghost_shift_n_m, 0.0])
    u = ghost - rx[0]
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    circle = rx[0] + np.linalg.norm(spoofer - rx[0]) * u
    return {"origin": {"lat_deg": origin[0], "lon_deg": origin[1], "alt_m": origin[2]},
            "t_s": np.array([r["t_s"] for r in track]), "claims": claims, "sigma_p": sig,
            "centroid_en_m": c, "receiver_bearings_deg": bearings, "receivers_enu_m": rx,
            "spoofer_true_enu_m": spoofer, "ghost_claims_enu_m": ghost,
            "circle_claims_enu_m": circle, "honest_sender": track[0]["sender_id"]}


#: anchor id of the injected sender in the synthetic demo
SPOOFER_ID = "spoofer (synthetic)"


def _demo_log(geo, scenario, params, p_h, p_s):
    """The synthetic log: R runs × B receivers as targets ``r{run}:rx{b}``, two senders."""
    from ..io.log import MeasurementLog

    R, M, B = p_h.shape
    claims_s = geo["ghost_claims_enu_m"] if scenario == "ghost" else geo["circle_claims_enu_m"]
    t_h = geo["t_s"]
    tgt_rb = np.array([f"r{r}:rx{b}" for r in range(R) for b in range(B)], dtype=object)
    # row order (run, message, receiver) for each sender
    tgt = np.tile(tgt_rb.reshape(R, 1, B), (1, M, 1)).reshape(-1)
    t_one = np.broadcast_to(t_h[None, :, None], (R, M, B)).reshape(-1)
    pos_h = np.broadcast_to(geo["claims"][None, :, None, :], (R, M, B, 3)).reshape(-1, 3)
    pos_s = np.broadcast_to(claims_s[None, :, None, :], (R, M, B, 3)).reshape(-1, 3)
    sig = np.broadcast_to(geo["sigma_p"][None, :, None], (R, M, B)).reshape(-1)
    n = t_one.size
    t = np.concatenate([t_one, t_one + params.spoofer_delay_s])
    anc = np.array([geo["honest_sender"]] * n + [SPOOFER_ID] * n, dtype=object)
    order = np.argsort(t, kind="stable")
    return MeasurementLog(t_s=t[order], target_id=np.concatenate([tgt, tgt])[order],
                          anchor_id=anc[order],
                          anchor_pos_m=np.concatenate([pos_h, pos_s])[order],
                          range_m=np.full(2 * n, np.nan),
                          rssi_dbm=np.concatenate([p_h.reshape(-1), p_s.reshape(-1)])[order],
                          anchor_sigma_m=np.concatenate([sig, sig])[order],
                          origin=geo["origin"], report={"label": "synthetic"},
                          source="synthetic demo")


def _run_statistics(res: Screening, R: int, B: int) -> dict:
    """Means over runs, per sender kind: penalty rate, mean and final reputation per
    receiver; the receiver-mean reputation of the sender and the fraction of runs whose
    final receiver-mean reputation is below 0.5; the same for the minimum over receivers."""
    idx = np.array([res.receivers.index(f"r{r}:rx{b}") for r in range(R) for b in range(B)])
    K = res.reputation.shape[0]
    out = {}
    for n, s in enumerate(res.senders):
        kind = "spoofer" if s == SPOOFER_ID else "honest"
        ev = res.evaluated[:, idx, n].reshape(K, R, B)
        pen = res.flagged[:, idx, n].reshape(K, R, B)
        rep = res.reputation[:, idx, n].reshape(K, R, B)
        heard = np.cumsum(ev, axis=0) > 0
        rate = pen.sum(axis=0) / np.maximum(ev.sum(axis=0), 1)                    # (R, B)
        with np.errstate(invalid="ignore"):
            rep_mean = np.where(heard, rep, 0).sum(axis=0) / np.maximum(heard.sum(axis=0), 1)
            srep = np.where(heard, rep, 0).sum(axis=2) / np.maximum(heard.sum(axis=2), 1)
        any_heard = heard.any(axis=2)                                               # (K, R)
        s_mean = np.array([srep[any_heard[:, r], r].mean() for r in range(R)])
        s_final = srep[-1]
        # the most suspicious receiver's view: the minimum over the receivers that heard it
        s_min_final = np.where(heard[-1], rep[-1], np.inf).min(axis=1)
        out[kind] = {
            "penalty_rate_per_receiver": rate.mean(axis=0).round(4).tolist(),
            "reputation_mean_per_receiver": rep_mean.mean(axis=0).round(4).tolist(),
            "reputation_final_per_receiver": rep[-1].mean(axis=0).round(4).tolist(),
            "sender_reputation_mean": round(float(s_mean.mean()), 4),
            "sender_reputation_final": round(float(s_final.mean()), 4),
            "fraction_final_below_0.5": round(float(np.mean(s_final < 0.5)), 4),
            "min_over_receivers_final": round(float(s_min_final.mean()), 4),
            # the receiver-mean reputation after each epoch, averaged over the runs
            "sender_reputation_by_epoch": [
                round(float(srep[k][any_heard[k]].mean()), 4) if any_heard[k].any()
                else None for k in range(K)],
            "fraction_min_final_below_0.5": round(float(np.mean(s_min_final < 0.5)), 4),
            "runs": R}
    return out
