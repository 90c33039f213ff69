"""The security simulation of Sec. VII (``tab:setup2``): a swarm, liars, detectors, MAGD.

One call simulates a batch of independent runs. In each run 100 anchor UAVs fly to random
destinations in a [300, 300, 10] m map, a target UAV follows a real (or synthetic) flight
placed in the map, anchors within 50 m broadcast their noisy positions and σ_p, the target
measures RSSI ranges, malicious anchors falsify what they send (:mod:`trustloc.attacks`), and
the target localizes itself once per time step with MAGD and a detector.

Common random numbers. The world (anchor motion, σ_p, malicious set, position noise, range
noise, target flight) is drawn from one child stream of the generator and the attacks from
per-attack child streams, before any detector runs. Every detector column is then run on
exactly the same links, and every attack row shares the world with the no-attack row, so
the differences between cells are those of the detectors and the attacks, not of the draws.
The attack rows are stacked into one batch so that each detector runs one loop over time.

Time step: the paper gives T = 15 s but no Δt; we use Δt = 0.1 s (150 steps), a 10-Hz
broadcast (``SecurityScenario.dt_s``). Anchors start from the stationary distribution of the
random-waypoint model (uniform start points reach the steady state only after many legs;
the stationary model concentrates anchors in the middle of the map) and the target flies in
the middle of the map, which gives about 15 anchors within 50 m (``tab:setup2``: "an
average of 15").

The stalking scenario (``tab:performTP``) adds followers: the malicious anchors and ten
uploaders fly in formation around the victim (the attacker knows the victim's true position
up to an ambiguity), the uploaders localize themselves with MAGD + TAD and upload their
reputations to a :class:`~trustloc.detectors.rp.ReputationCloud`, and three of them are
malicious and upload falsified reputations.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import lru_cache
from pathlib import Path

import numpy as np

from .._validate import check_choice, check_positive, require_memory
from ..attacks import (
    REPUTATION_LIES,
    TAB_SETUP2,
    AttackConfig,
    ManipulationOffsets,
    attack_schedule,
    falsify,
    falsify_reputations,
    jam_ranges,
    parse_mode_strategy,
)
from ..config import Config, param
from ..detectors.base import Detector
from ..detectors.metrics import ConfusionCounts, detection_counts
from ..detectors.rp import ReputationCloud, RPParams, TADRPDetector
from ..detectors.tad import TADDetector, TADParams
from ..errors import ConfigError
from ..estimators.magd import MAGDParams
from ..localizer import Localizer
from ..mobility.motion import (
    RandomWaypointParams,
    StalkingParams,
    flight_windows,
    heading_legs,
    simulate_stalkers,
    simulate_swarm,
)
from ..mobility.trajectories import load_trajectory
from ..models.combined import default_table
from ..models.position import PositionErrorModel
from ..models.ranging import RangingModel, sample_sigma_r
from .tracking import _data_file

TARGET_MOTIONS = ("trajectory", "synthetic")
TRAJECTORY_ENV = "TRUSTLOC_TRAJECTORY"


@dataclass(frozen=True)
class SecurityScenario(Config):
    """The scenario of ``tab:setup2`` (and the stalking variant of ``tab:performTP``).

    Attributes
    ----------
    map_m : (3,) map size [300, 300, 10] m
    n_anchors : int, 100 anchor UAVs
    n_malicious : int, 33 malicious anchors
    speed_range_mps : (2,) anchor speed V ~ U(0.3, 1.7) m/s, drawn per leg
    duration_s : float, T = 15 s
    dt_s : float, time step Δt (not given; 0.1 s)
    radius_m : float, cooperative localization range 50 m
    position : PositionErrorModel, σ²_p ~ U(0.1, 3) (variance reading)
    ranging : RangingModel, ``tab:pathpara``
    target_motion : {"trajectory", "synthetic"}
        ``"trajectory"``: a real flight (``trajectory_path``, else the EuRoC V1_02 file found
        by the data search of :mod:`trustloc.data`), a random window of
        ``duration_s`` resampled to ``dt_s``, rotated by a random yaw and placed around the
        map centre; ``"synthetic"``: constant-speed legs, V ~ U(0.3, 1.7) m/s, heading redrawn
        every 5 s. Falls back to synthetic (recorded in the result) when no file is found.
    trajectory_path : str, optional
    target_spread_m : float
        The flight's start is placed uniformly within ± this of the map centre (x, y);
        80 m gives the "about 15 anchors within 50 m" of Sec. VII.
    stationary_start : bool
        Start anchors from the random-waypoint stationary distribution (default True).
    magd : MAGDParams, ``tab:setup1``
    attack_start_step : int
        First time step at which the malicious anchors may falsify (not given by the
        paper). 0 (default): from the first step, before the target holds any estimate —
        a detector that needs the previous estimate (TAD, ``order="before"``) is blind at
        that step and the first fix can lock in to a falsified one. 1: the target's first
        estimate is made on clean data, so detection is live from the first attacked step.
    """

    map_m: tuple[float, ...] = param((300.0, 300.0, 10.0), gt=0.0, length=3, unit="m",
                                     doc="map size (tab:setup2)")
    n_anchors: int = param(100, gt=0, doc="number of anchor UAVs")
    n_malicious: int = param(33, ge=0, doc="number of malicious anchors")
    speed_range_mps: tuple[float, ...] = param((0.3, 1.7), ge=0.0, length=2, unit="m/s",
                                               doc="anchor speed V ~ U(lo, hi), drawn per leg")
    duration_s: float = param(15.0, gt=0.0, unit="s", doc="simulated time T")
    dt_s: float = param(0.1, gt=0.0, unit="s", reading=True, doc="time step Δt (not given)")
    radius_m: float = param(50.0, gt=0.0, unit="m", doc="cooperative localization range")
    position: PositionErrorModel = param(default_factory=PositionErrorModel,
                                         doc="law of the anchors' position-error level σ_p")
    ranging: RangingModel = param(default_factory=RangingModel,
                                  doc="RSSI path-loss model (tab:pathpara)")
    target_motion: str = param("trajectory", choices=TARGET_MOTIONS,
                               doc="target flight: a recorded trajectory or synthetic legs")
    trajectory_path: str | None = param(None, doc="flight file (none: the EuRoC V1_02 file "
                                        "found by the data search)")
    target_spread_m: float = param(80.0, ge=0.0, unit="m",
                                   doc="flight start uniform within ± this of the map centre")
    stationary_start: bool = param(True, reading=True, doc="anchors start from the "
                                   "random-waypoint stationary distribution (else uniform)")
    magd: MAGDParams = param(default_factory=MAGDParams, doc="the target's MAGD tracker")
    attack_start_step: int = param(0, ge=0, reading=True,
                                   doc="first step at which malicious anchors may falsify")

    __relations__ = (("n_malicious", "<=", "n_anchors"),)

    def __post_init__(self):
        super().__post_init__()
        # make_world holds about 11 float64 values per anchor and step of a run (true and
        # broadcast positions, their errors, the noise draws): refused up front when one
        # run alone exceeds the machine's memory (--set n_anchors=100000000000)

        require_memory(88.0 * self.n_steps * self.n_anchors,
                       f"one run's world ({self.n_anchors} anchors x {self.n_steps} steps of "
                       f"duration_s / dt_s)", ConfigError)

    @property
    def n_steps(self) -> int:
        return max(1, int(round(self.duration_s / self.dt_s)))


@dataclass(frozen=True)
class StalkingScenario(Config):
    """The stalking scenario of ``tab:performTP`` (Sec. VII).

    Attributes
    ----------
    base : SecurityScenario
        Map, swarm and models (``n_malicious`` is replaced by ``malicious_share``).
    malicious_share : float, 0.3 of the anchors are malicious and stalk the victim
    n_uploaders : int, 10 UAVs upload reputations
    n_lying_uploaders : int, 3 of them are malicious and upload falsified reputations
    n_steps : int, 100 time steps
    follow : trustloc.mobility.motion.StalkingParams
        How the followers (the malicious UAVs and, with ``uploader_placement="followers"``,
        the honest uploaders) fly: :func:`~trustloc.mobility.motion.step_stalkers`, a
        stand-off point 20 m from the victim in a random horizontal direction, aimed at the
        victim's true position plus N(0, 1 m² I3) — the attacker's "ambiguity" — at up to
        5 m/s.
    reputation_lie : str, see :func:`trustloc.attacks.falsify_reputations`
    uploader_placement : {"followers", "swarm"}
        Where the honest uploaders fly: ``"followers"`` in the victim's formation (they see
        the stalkers all the time, and are as outnumbered by them as the victim);
        ``"swarm"`` as ordinary random-waypoint members of the swarm (the paper only says
        "ten UAVs uploaded their local reputations"); ``"ring"`` in a formation of their own
        around the victim at ``uploader_ring_m`` (same stalker model, larger stand-off).
    uploader_ring_m : float
        Stand-off distance of the honest uploaders with ``uploader_placement="ring"``
        (default 40 m: the victim and most stalkers stay in their 50 m range, but fewer
        stalkers than around the victim). Unused otherwise.
    cloud_delay_steps : {0, 1}
        Cloud latency. 1 (default): the victim at step t reads the uploads of step t−1
        (the uploaders localize after the victim); 0: it reads those of step t (the
        uploaders evaluate the same step's broadcasts first). Not given in the paper.
    """

    base: SecurityScenario = param(default_factory=SecurityScenario,
                                   doc="map, swarm and models (n_malicious from the share)")
    malicious_share: float = param(0.3, ge=0.0, le=1.0,
                                   doc="share of the anchors that are malicious and stalk")
    n_uploaders: int = param(10, gt=0, doc="UAVs that upload their local reputations")
    n_lying_uploaders: int = param(3, ge=0, doc="malicious uploaders (falsified reputations)")
    n_steps: int = param(100, gt=0, doc="time steps")
    follow: StalkingParams = param(default_factory=StalkingParams,
                                   doc="how the followers fly (stand-off, speed, aim noise)")
    reputation_lie: str = param("invert", choices=REPUTATION_LIES, reading=True,
                                doc="what falsified uploaded reputations say")
    uploader_placement: str = param("followers", choices=("followers", "swarm", "ring"),
                                    reading=True, doc="where the honest uploaders fly")
    uploader_ring_m: float = param(40.0, gt=0.0, unit="m",
                                   doc="stand-off of the honest uploaders when placed in a ring")
    cloud_delay_steps: int = param(1, choices=(0, 1), reading=True,
                                   doc="cloud latency in steps (not given)")

    def __post_init__(self):
        super().__post_init__()
        # not declarable: the fit depends on n_malicious, derived from the share and
        # base.n_anchors (a nested table)
        f = "StalkingScenario"
        n_mal = self.n_malicious
        if self.n_lying_uploaders > min(self.n_uploaders, n_mal) or \
                self.n_uploaders - self.n_lying_uploaders > self.base.n_anchors - n_mal:
            raise ConfigError(f"The uploaders of {f} do not fit the swarm: "
                              f"{self.n_uploaders} uploaders with {self.n_lying_uploaders} "
                              f"liars among {n_mal} malicious of {self.base.n_anchors}.")

    @property
    def n_malicious(self) -> int:
        return int(round(self.malicious_share * self.base.n_anchors))


def log10_pathloss_ranging(ranging: RangingModel | None = None) -> RangingModel:
    """The ranging model with ``eq:pathloss``'s "log" read as log10 (the textbook dB model).

    The package default reads the unnamed "log" as the natural log (``RangingModel.log_base``,
    the reading that reproduces the paper's reported errors); log10 is the same model with
    σ_r multiplied by ln 10 in range terms. The security experiments report it as a
    *noise-sensitivity scenario* beside the main tables (docs/repro/security.md).
    """
    r = ranging if ranging is not None else RangingModel()
    return replace(r, log_base="10")


#: names of the ranging scenarios of the security experiments
NOISE_SCENARIOS = ("paper", "log10_pathloss")


def scenario_ranging(noise: str, ranging: RangingModel | None = None) -> RangingModel:
    """``"paper"``: ``ranging`` (default ``tab:pathpara`` with the package's log reading);
    ``"log10_pathloss"``: :func:`log10_pathloss_ranging`."""
    check_choice(noise, NOISE_SCENARIOS, "scenario_ranging", "noise")
    r = ranging if ranging is not None else RangingModel()
    return r if noise == "paper" else log10_pathloss_ranging(r)


# ------------------------------------------------------------------------------------------
# the tracking loop: trustloc.localizer.Localizer, one update per time step
# ------------------------------------------------------------------------------------------
def _localizer(detector: Detector | None, n_ids: int, magd: MAGDParams,
               ranging: RangingModel | None = None, tracker: tuple | None = None):
    """MAGD + detector with the error-model table (μ^f, σ^f) of *this scenario's* ranging
    model (the table must describe the simulated noise; a scenario with another
    ``RangingModel`` previously got the default table). ``tracker``: ``(method, params)``
    of another :class:`~trustloc.localizer.Localizer` method instead of MAGD with
    ``magd``."""
    # default_table() and default_table(RangingModel()) are separate cache entries: keep
    # the no-argument call for the default model so that every user shares one table
    table = (default_table() if ranging is None or ranging == RangingModel()
             else default_table(ranging))
    method, params = tracker if tracker is not None else ("magd", magd)
    return Localizer(method, detector=detector, params=params, n_ids=int(n_ids),
                     error_table=table)


# ------------------------------------------------------------------------------------------
# world generation
# ------------------------------------------------------------------------------------------
def random_waypoint(n_runs: int, n_uav: int, n_steps: int, dt_s: float, box_m,
                    speed_range_mps, rng: np.random.Generator, *, stationary: bool = True
                    ) -> np.ndarray:
    """The scenario's anchor motion: :func:`trustloc.mobility.motion.simulate_swarm` with the
    random-waypoint parameters of ``tab:setup2`` (stationary start by default).

    Returns
    -------
    pos_m : (T, B, n, 3) true positions at t = 0, Δt, …, (T−1)Δt.
    """
    lo, hi = speed_range_mps
    prm = RandomWaypointParams(box_m=tuple(float(b) for b in box_m), n_uav=int(n_uav),
                               speed_min_mps=float(lo), speed_max_mps=float(hi))
    return simulate_swarm(n_steps, dt_s, n_runs, rng, prm, stationary=stationary)


def default_trajectory_path() -> Path | None:
    """The EuRoC flight found by the data search (:mod:`trustloc.data`), or None.

    ``$TRUSTLOC_TRAJECTORY`` (a file) is a deprecated alias, honoured with a warning.
    """
    return _data_file("euroc_flight")


@lru_cache(maxsize=4)
def _load_resampled(path: str, dt_s: float):

    tr = load_trajectory(path)
    rs = tr.resample(dt_s, gap_policy="interpolate")
    if isinstance(rs, list):
        rs = max(rs, key=len)
    return np.asarray(rs.pos_m, dtype=float)


def target_motion(scn: SecurityScenario, n_runs: int, n_steps: int,
                  rng: np.random.Generator) -> tuple[np.ndarray, str]:
    """Target positions (T, B, 3) and the motion actually used ("trajectory:<file>" …)."""
    box = np.asarray(scn.map_m, float)
    centre = box / 2.0
    start = centre + np.concatenate(
        [rng.uniform(-scn.target_spread_m, scn.target_spread_m, (n_runs, 2)),
         np.zeros((n_runs, 1))], axis=1)
    path = scn.trajectory_path or default_trajectory_path()
    if scn.target_motion == "trajectory" and path is not None and Path(path).is_file():
        seg = flight_windows(_load_resampled(str(path), float(scn.dt_s)), n_steps, start, rng,
                             z_range_m=(0.0, box[2]))
        if seg is not None:
            return seg, f"trajectory:{Path(path).name}"
    # synthetic: constant-speed legs with a new heading every 5 s
    pos = heading_legs(n_steps, scn.dt_s, start, scn.speed_range_mps, rng, leg_s=5.0,
                       vz_max_mps=0.1, box_m=box)
    return pos, "synthetic" if scn.target_motion == "synthetic" else "synthetic (no file)"


@dataclass
class World:
    """Everything drawn before any attack or detector (common random numbers)."""

    anchor_true_m: np.ndarray     # (T, B, n, 3)
    anchor_bcast_m: np.ndarray    # (T, B, n, 3) honest broadcast positions p°
    sigma_p_m: np.ndarray         # (B, n)
    malicious: np.ndarray         # (B, n) bool
    target_m: np.ndarray          # (T, B, Q, 3) true positions of the localizing UAVs
    range_noise: np.ndarray       # (T, B, Q, n) standard-normal draws of the RSSI noise
    sigma_r_db: np.ndarray        # (T, B, Q, n)
    self_id: np.ndarray           # (B, Q) anchor id of each query (-1 if not an anchor)
    motion: str = ""


def _ranges(world: World, t: int, ranging: RangingModel) -> tuple[np.ndarray, np.ndarray]:
    """True distances (B, Q, n) and measured RSSI ranges at step t."""
    d = np.linalg.norm(world.target_m[t][:, :, None, :] - world.anchor_true_m[t][:, None],
                       axis=-1)
    # eq:pathloss inverted, d° = d e^{−κX}: models.ranging.measure_range with the noise X
    # drawn up front (common random numbers across attack rows and detectors)
    meas = d * np.exp(-ranging.kappa * world.sigma_r_db[t] * world.range_noise[t])
    return d, meas


def _noise_draws(shape, scn: SecurityScenario, rng):

    return rng.standard_normal(shape), sample_sigma_r(shape, rng, scn.ranging)


def make_world(scn: SecurityScenario, n_runs: int, rng: np.random.Generator) -> World:
    """The ``tab:setup2`` world: a swarm, a malicious subset and one target per run."""
    T, n = scn.n_steps, scn.n_anchors
    anchors = random_waypoint(n_runs, n, T, scn.dt_s, scn.map_m, scn.speed_range_mps, rng,
                              stationary=scn.stationary_start)
    sig = scn.position.sample_sigma((n_runs, n), rng)
    e = rng.standard_normal((T, n_runs, n, 3)) * (sig / math.sqrt(3.0))[None, :, :, None]
    mal = np.zeros((n_runs, n), bool)
    order = np.argsort(rng.random((n_runs, n)), axis=1)[:, :scn.n_malicious]
    np.put_along_axis(mal, order, True, axis=1)
    tgt, motion = target_motion(scn, n_runs, T, rng)
    z, sr = _noise_draws((T, n_runs, 1, n), scn, rng)
    return World(anchors, anchors + e, sig, mal, tgt[:, :, None, :], z, sr,
                 np.full((n_runs, 1), -1), motion)


def _select(dist, mask_extra, radius):
    """Compress (B, Q, n) in-range anchors into (B·Q, K) slots (K = max count)."""
    B, Q, n = dist.shape
    inr = (dist <= radius) & mask_extra
    flat = inr.reshape(B * Q, n)
    K = max(int(flat.sum(axis=1).max(initial=0)), 1)
    idx = np.argsort(~flat, axis=1, kind="stable")[:, :K]
    m = np.take_along_axis(flat, idx, axis=1)
    return idx, m


def _gather(a, idx):
    """a (B·Q, n, ...) gathered along axis 1 by idx (B·Q, K)."""
    if a.ndim == 2:
        return np.take_along_axis(a, idx, axis=1)
    return np.take_along_axis(a, idx[..., None], axis=1)


# ------------------------------------------------------------------------------------------
# results
# ------------------------------------------------------------------------------------------
@dataclass
class SecurityResult:
    """Per-step records of one batch.

    Attributes
    ----------
    attacks : list of attack names (rows), detectors : list of detector names (columns)
    error_m : dict detector -> (n_attacks, B, T) localization errors (m)
    counts : dict detector -> ConfusionCounts of (n_attacks, T) int arrays, summed over runs
        and links: the detector's flags against the falsification ground truth
    n_links : (B, T) anchors in range of the target
    falsified_share : (n_attacks,) share of falsified links (the realised p_a)
    motion : str, the target motion used
    run_counts : dict detector -> ConfusionCounts of (n_attacks, B) int arrays, summed over
        steps and links: the same flags per run (for standard errors over runs)
    """

    attacks: list
    detectors: list
    error_m: dict
    counts: dict
    n_links: np.ndarray
    falsified_share: np.ndarray
    motion: str = ""
    run_counts: dict = field(default_factory=dict)


def _broadcast(world: World, t: int, attack: AttackConfig, active_t, rng, held=None):
    """Falsified broadcast positions and σ_p (B, n, ...) of one attack row at step t
    (``held``: a :class:`~trustloc.attacks.ManipulationOffsets` of the row)."""
    off = None if held is None else held.offsets(t, world.anchor_bcast_m[t].shape, rng)
    pos, _, sig = falsify(attack, world.anchor_bcast_m[t],
                          None, np.broadcast_to(world.sigma_p_m, active_t.shape),
                          active_t, rng, offsets_m=off)
    return pos, sig


def _delay(schedule: np.ndarray, start: int) -> np.ndarray:
    """The attack schedule (T, B, n) with no falsification before step ``start``."""
    if start <= 0:
        return schedule
    out = np.array(schedule, copy=True)
    out[:start] = False
    return out


def simulate_security(scn: SecurityScenario, attacks: dict[str, AttackConfig],
                      detectors: dict[str, Callable[[], Detector]], n_runs: int,
                      rng: np.random.Generator, *, world: World | None = None,
                      tracker: tuple | None = None) -> SecurityResult:
    """Run every (attack row x detector column) on the same world.

    Parameters
    ----------
    scn : SecurityScenario
    attacks : dict name -> AttackConfig (rows; mode "none" for the no-attack row)
    detectors : dict name -> factory returning a fresh Detector (columns)
    n_runs : int, independent runs B
    rng : numpy.random.Generator
    world : World, optional (drawn from ``rng`` when omitted)
    tracker : (method, params), optional
        The target's :class:`~trustloc.localizer.Localizer` method and its parameters
        (default: MAGD with ``scn.magd``).

    Returns
    -------
    SecurityResult
    """
    check_positive(n_runs, "simulate_security", "n_runs", integer=True)
    world_rng, attack_rng = rng.spawn(2)
    w = world if world is not None else make_world(scn, n_runs, world_rng)
    T, B, n = w.anchor_true_m.shape[:3]
    names = list(attacks)
    R = len(names)
    a_rngs = attack_rng.spawn(R)
    sched = [_delay(attack_schedule(attacks[k], w.malicious, T, a_rngs[i]),
                    scn.attack_start_step) for i, k in enumerate(names)]
    held = [ManipulationOffsets(attacks[k]) for k in names]
    # pre-build the links of every step (identical for every detector column)
    steps = []
    n_links = np.zeros((B, T), int)
    fshare = np.zeros((R, 2))
    for t in range(T):
        d, meas = _ranges(w, t, scn.ranging)                       # (B, 1, n)
        idx, m = _select(d, np.ones_like(d, bool), scn.radius_m)     # (B, K)
        n_links[:, t] = m.sum(axis=1)
        rng_l = np.where(m, _gather(meas[:, 0], idx), 0.0)
        pos_rows, sig_rows, flag_rows, rng_rows = [], [], [], []
        for i, k in enumerate(names):
            pos_b, sig_b = _broadcast(w, t, attacks[k], sched[i][t], a_rngs[i], held[i])
            pos_rows.append(_gather(pos_b, idx))
            sig_rows.append(np.where(m, _gather(sig_b, idx), 0.0))
            fl = _gather(sched[i][t], idx) & m
            flag_rows.append(fl)
            rng_rows.append(jam_ranges(attacks[k], rng_l, fl, a_rngs[i]))
            fshare[i] += fl.sum(), m.sum()
        ids = np.where(m, idx, -1)
        steps.append((np.concatenate(pos_rows), np.concatenate(rng_rows),
                      np.concatenate(sig_rows), np.tile(m, (R, 1)), np.tile(ids, (R, 1)),
                      np.concatenate(flag_rows)))
    truth = w.target_m[:, :, 0, :]                                   # (T, B, 3)
    error, counts, run_counts = {}, {}, {}
    for dname, factory in detectors.items():
        loop = _localizer(factory(), n, scn.magd, scn.ranging, tracker)
        err = np.full((R * B, T), np.nan)
        cnt = ConfusionCounts.zeros((R, T))
        per_run = ConfusionCounts.zeros((R, B))
        for t, (pos, rl, sg, m, ids, fl) in enumerate(steps):
            est = loop.update(pos, rl, sg, m, ids)
            err[:, t] = np.linalg.norm(est.position_m - np.tile(truth[t], (R, 1)), axis=-1)
            f = (np.asarray(loop.flags, bool) & m).reshape(R, B, -1)
            c_run = detection_counts(f, fl.reshape(R, B, -1), m.reshape(R, B, -1), axis=2)
            per_run = per_run + c_run
            c = c_run.total(axis=1)
            for k, v in zip(("tp", "fn", "fp", "tn"), (c.tp, c.fn, c.fp, c.tn)):
                getattr(cnt, k)[:, t] = v
        error[dname] = err.reshape(R, B, T)
        counts[dname] = cnt
        run_counts[dname] = per_run
    share = fshare[:, 0] / np.maximum(fshare[:, 1], 1)
    return SecurityResult(names, list(detectors), error, counts, n_links, share, w.motion,
                          run_counts)


# ------------------------------------------------------------------------------------------
# stalking + reputation propagation (tab:performTP)
# ------------------------------------------------------------------------------------------
@dataclass
class StalkingResult:
    """Errors (B, T) of the victim per configuration, and the uploaders' mean error.

    ``counts``: configuration -> ConfusionCounts of (B,) int arrays, the victim's flags
    against the falsified links, summed over steps and links (all zero for no detection).
    """

    error_m: dict
    n_links: np.ndarray
    falsified_share: float
    motion: str = ""
    counts: dict = field(default_factory=dict)


def make_stalking_world(st: StalkingScenario, n_runs: int, rng: np.random.Generator):
    """World of the stalking scenario: the victim (query 0) and the uploaders (1..M).

    Anchor ids: 0 … n_mal−1 malicious followers (the first ``n_lying_uploaders`` of them
    upload), n_mal … n_mal+n_honest_up−1 honest uploaders (followers, swarm members or a
    ring, ``uploader_placement``), the rest random waypoint. Returns (World, uploader_id
    (B, M), uploader_lies (B, M)).
    """
    base = st.base
    scn = replace(base, duration_s=st.n_steps * base.dt_s, n_malicious=st.n_malicious)
    T, n = scn.n_steps, scn.n_anchors
    n_mal = st.n_malicious
    n_hon_up = st.n_uploaders - st.n_lying_uploaders
    n_follow = n_mal + (n_hon_up if st.uploader_placement == "followers" else 0)
    anchors = random_waypoint(n_runs, n, T, scn.dt_s, scn.map_m, scn.speed_range_mps, rng,
                              stationary=scn.stationary_start)
    tgt, motion = target_motion(scn, n_runs, T, rng)                # (T, B, 3)
    # followers: the stalker model of trustloc.mobility (stand-off points around the
    # attacker's noisy knowledge of the victim's true position)
    if n_follow:
        anchors[:, :, :n_follow] = simulate_stalkers(tgt, n_follow, scn.dt_s, rng, st.follow,
                                                     box_m=scn.map_m)
    if st.uploader_placement == "ring" and n_hon_up:
        # the honest uploaders: a formation of their own at the larger stand-off distance
        ring = replace(st.follow, standoff_m=float(st.uploader_ring_m))
        anchors[:, :, n_mal:n_mal + n_hon_up] = simulate_stalkers(tgt, n_hon_up, scn.dt_s,
                                                                  rng, ring, box_m=scn.map_m)
    sig = scn.position.sample_sigma((n_runs, n), rng)
    e = rng.standard_normal((T, n_runs, n, 3)) * (sig / math.sqrt(3.0))[None, :, :, None]
    mal = np.zeros((n_runs, n), bool)
    mal[:, :n_mal] = True
    up_id = np.concatenate([np.arange(st.n_lying_uploaders),
                            n_mal + np.arange(n_hon_up)])
    up_id = np.broadcast_to(up_id, (n_runs, st.n_uploaders)).copy()
    lies = np.zeros((n_runs, st.n_uploaders), bool)
    lies[:, :st.n_lying_uploaders] = True
    queries = np.concatenate([tgt[:, :, None, :],
                              np.take_along_axis(anchors, up_id[None, :, :, None]
                                                 .repeat(T, 0), axis=2)], axis=2)
    Q = 1 + st.n_uploaders
    z, sr = _noise_draws((T, n_runs, Q, n), scn, rng)
    self_id = np.concatenate([np.full((n_runs, 1), -1), up_id], axis=1)
    return (World(anchors, anchors + e, sig, mal, queries, z, sr, self_id, motion),
            up_id, lies, scn)


def _upload(uploaders, links, shape, min_seen, up_id, lies, malicious, cloud_h, lie_clouds):
    """One step of the uploaders (MAGD + TAD on ``links`` = (pos, σ_p, range, mask, ids)),
    then publish their reputations: honest to ``cloud_h``, with the liars' rows falsified
    to every cloud of ``lie_clouds`` (lie -> cloud)."""
    pos, sig, rl, m, ids = links
    uploaders.update(pos, rl, sig, m, ids)
    ds = uploaders.detector_state
    rep = ds["reputation"].reshape(shape)
    valid = ds["seen"].reshape(shape) >= min_seen
    cloud_h.publish(rep, up_id, valid)
    for lie, cloud in lie_clouds.items():
        fake = falsify_reputations(rep, lies, malicious, lie=lie)
        cloud.publish(fake, up_id, valid | lies[:, :, None])


def simulate_stalking(st: StalkingScenario, attack: AttackConfig, n_runs: int,
                      rng: np.random.Generator, *, tad: TADParams | None = None,
                      rp_kw: dict | None = None, extra_lies: tuple = (),
                      rp=None, tracker: tuple | None = None) -> StalkingResult:
    """Victim errors for no attack, no detection, TAD, TAD+RP, TAD+RP under lies.

    ``rp``: a :class:`~trustloc.detectors.rp.RPParams` (its ``tad`` is the TAD of every
    localizer); overrides ``tad`` and ``rp_kw``. ``tracker``: ``(method, params)`` of the
    victims' and uploaders' :class:`~trustloc.localizer.Localizer` (default MAGD).

    ``extra_lies``: further :func:`~trustloc.attacks.falsify_reputations` lies, each run as
    one more victim ``"tad_rp_falsified_reputation:<lie>"`` on the same world (the default
    lie is ``st.reputation_lie``).

    The uploaders (anchors following the victim) run MAGD + TAD on the same broadcasts and
    upload their local reputations (those of anchors they evaluated) every step; the victim
    at step t uses the uploads of step t − ``st.cloud_delay_steps`` (default t−1). Honest
    RP: all ten upload their own TAD reputations; falsified RP: the three malicious
    uploaders upload :func:`~trustloc.attacks.falsify_reputations` instead.
    """
    if rp is not None:
        tad = rp.tad
    tad = tad if tad is not None else TADParams()
    world_rng, attack_rng = rng.spawn(2)
    w, up_id, lies, scn = make_stalking_world(st, n_runs, world_rng)
    T, B, n = w.anchor_true_m.shape[:3]
    M = st.n_uploaders
    sched = _delay(attack_schedule(attack, w.malicious, T, attack_rng),
                   st.base.attack_start_step)
    none_sched = np.zeros_like(sched)
    held = ManipulationOffsets(attack)
    cloud_h, cloud_f = ReputationCloud(), ReputationCloud()
    rp = rp if rp is not None else RPParams(tad=tad, **(rp_kw or {}))
    victims = {
        "no_attack": (_localizer(Detector(), n, scn.magd, scn.ranging, tracker), False),
        "no_detection": (_localizer(Detector(), n, scn.magd, scn.ranging, tracker), True),
        "tad": (_localizer(TADDetector(tad), n, scn.magd, scn.ranging, tracker), True),
        "tad_rp": (_localizer(TADRPDetector(rp, cloud_h), n, scn.magd, scn.ranging, tracker), True),
        "tad_rp_falsified_reputation": (_localizer(TADRPDetector(rp, cloud_f), n,
                                                     scn.magd, scn.ranging, tracker), True),
    }
    lie_clouds = {st.reputation_lie: cloud_f}
    for lie in extra_lies:
        if lie not in lie_clouds:
            lie_clouds[lie] = ReputationCloud()
            victims[f"tad_rp_falsified_reputation:{lie}"] = (
                _localizer(TADRPDetector(rp, lie_clouds[lie]), n, scn.magd, scn.ranging, tracker),
                True)
    uploaders = _localizer(TADDetector(tad), n, scn.magd, scn.ranging, tracker)
    err = {k: np.full((B, T), np.nan) for k in victims}
    cnt = {k: ConfusionCounts.zeros((B,)) for k in victims}
    n_links = np.zeros((B, T), int)
    nf = np.zeros(2)
    not_self = w.self_id[:, :, None] != np.arange(n)[None, None, :]
    for t in range(T):
        d, meas = _ranges(w, t, scn.ranging)                         # (B, Q, n)
        idx, m = _select(d, not_self, scn.radius_m)                  # (B·Q, K)
        Q = d.shape[1]
        m_q = m.reshape(B, Q, -1)
        n_links[:, t] = m_q[:, 0].sum(axis=1)
        meas_f = meas.reshape(B * Q, n)
        rl = np.where(m, _gather(meas_f, idx), 0.0)
        ids = np.where(m, idx, -1)
        built = {}
        for atk, s in (("clean", none_sched[t]), ("attacked", sched[t])):
            pos_b, sig_b = _broadcast(w, t, attack if atk == "attacked" else
                                      AttackConfig(mode="none"), s, attack_rng,
                                      held if atk == "attacked" else None)
            pos_q = np.repeat(pos_b, Q, axis=0)
            sig_q = np.repeat(sig_b, Q, axis=0)
            act_q = np.repeat(s, Q, axis=0)
            fl_q = _gather(act_q, idx) & m
            # jamming also lengthens the ranges (d° + d̃)⁺; other modes draw nothing here
            rl_q = rl if atk == "clean" else jam_ranges(attack, rl, fl_q, attack_rng)
            built[atk] = (_gather(pos_q, idx), np.where(m, _gather(sig_q, idx), 0.0), fl_q,
                          rl_q)
        fl = built["attacked"][2].reshape(B, Q, -1)[:, 0]
        nf += fl.sum(), m_q[:, 0].sum()
        vsel = np.arange(B) * Q
        usel = (np.arange(B)[:, None] * Q + 1 + np.arange(M)[None]).ravel()

        up_links = tuple(a[usel] for a in built["attacked"][:2]) + \
            (built["attacked"][3][usel], m[usel], ids[usel])
        if st.cloud_delay_steps == 0:   # the victims of step t read the uploads of step t
            _upload(uploaders, up_links, (B, M, n), rp.min_seen, up_id, lies, w.malicious,
                    cloud_h, lie_clouds)
        for name, (loop, attacked) in victims.items():
            pos_l, sig_l, fl_l, rl_l = built["attacked" if attacked else "clean"]
            est = loop.update(pos_l[vsel], rl_l[vsel], sig_l[vsel], m[vsel], ids[vsel])
            err[name][:, t] = np.linalg.norm(est.position_m - w.target_m[t, :, 0], axis=-1)
            cnt[name] = cnt[name] + detection_counts(np.asarray(loop.flags, bool) & m[vsel],
                                                     fl_l[vsel], m[vsel], axis=1)
        if st.cloud_delay_steps == 1:   # after the victims: step t+1 reads these uploads
            _upload(uploaders, up_links, (B, M, n), rp.min_seen, up_id, lies, w.malicious,
                    cloud_h, lie_clouds)
    return StalkingResult(err, n_links, float(nf[0] / max(nf[1], 1)), w.motion, cnt)


# ------------------------------------------------------------------------------------------
# rows for the experiments (flat dicts) and their reduction
# ------------------------------------------------------------------------------------------
#: the attack rows of tab:performAD, in the paper's order
PERFORM_AD_ROWS = ("no_attack", "coordinated_manipulation", "random_manipulation",
                   "coordinated_bias", "random_bias")


def paper_attacks(base: AttackConfig | None = None, names=PERFORM_AD_ROWS
                  ) -> dict[str, AttackConfig]:
    """AttackConfig per row name ``"<strategy>_<mode>"`` (``"no_attack"``), from ``base``
    (default :data:`trustloc.attacks.TAB_SETUP2`, the scenario's parameters)."""
    base = base if base is not None else TAB_SETUP2
    out = {}
    for name in names:
        mode, strategy = parse_mode_strategy(name)
        out[name] = replace(base, mode=mode, strategy=strategy)
    return out


def security_rows(res: SecurityResult, dt_s: float, *, curves: bool = True,
                  runs_rows: bool = True, attack_tags: dict | None = None,
                  detector_tags: dict | None = None, **tags) -> list:
    """Flat rows of a :class:`SecurityResult`.

    ``kind="mean"``: one per (attack, detector) with the run-mean error over all steps, the
    confusion counts and the number of runs; ``kind="run"`` (with ``runs_rows``): one per
    (attack, detector, Monte-Carlo run) with the same columns for that run alone
    (``runs = 1``) and its index ``run`` (``block`` x runs per block + the run's place in the
    batch: the same index for every attack and detector evaluated on the same world, common
    random numbers); ``kind="curve"``: one per (attack, detector, step) with the error
    averaged over the runs (for the error-vs-time figures).

    The ``attack`` and ``detector`` columns hold the row and column names of the
    simulation, unless ``attack_tags`` / ``detector_tags`` map a name to the columns that
    describe it (e.g. ``{"tad_0.95": {"detector": "tad", "threshold": 0.95}}``): settings
    travel in columns of their own, never inside a name.
    """
    attack_tags = attack_tags or {}
    detector_tags = detector_tags or {}
    rows = []
    for d in res.detectors:
        err = res.error_m[d]                                  # (R, B, T)
        cnt = res.counts[d]                                   # ConfusionCounts (R, T)
        d_cols = {"detector": d, **detector_tags.get(d, {})}
        for i, a in enumerate(res.attacks):
            a_cols = {"attack": a, **attack_tags.get(a, {})}
            e = err[i]
            c_all = cnt[i].total()
            # the steps a detector can evaluate (t >= 1: a previous estimate exists)
            c_eval = cnt[i, 1:].total()
            with np.errstate(invalid="ignore"):
                run_mean = np.nanmean(e, axis=1)
            rows.append(dict(tags, kind="mean", **a_cols, **d_cols,
                             runs=int(np.isfinite(run_mean).sum()),
                             error_m=float(np.nanmean(run_mean)),
                             error_sq_m2=float(np.nanmean(run_mean ** 2)),
                             failed_steps=int((~np.isfinite(e)).sum()),
                             **c_all.as_row(), tp_eval=c_eval.tp, fn_eval=c_eval.fn,
                             falsified_share=float(res.falsified_share[i]),
                             mean_links=float(res.n_links.mean())))
            if runs_rows:
                rows.extend(_run_rows(res, d, i, run_mean, dict(tags, **a_cols, **d_cols)))
            if curves:
                with np.errstate(invalid="ignore"):
                    c = np.nanmean(e, axis=0)
                for t, v in enumerate(c):
                    rows.append(dict(tags, kind="curve", **a_cols, **d_cols,
                                     t_s=round(t * dt_s, 6), runs=int(e.shape[0]),
                                     error_m=float(v)))
    return rows


def _run_rows(res: SecurityResult, d: str, i: int, run_mean: np.ndarray, cols: dict) -> list:
    """The ``kind="run"`` rows of attack row ``i`` and detector ``d`` (see security_rows)."""
    e = res.error_m[d][i]                                     # (B, T)
    n_runs = e.shape[0]
    offset = int(cols.get("block", 0)) * n_runs
    rc = res.run_counts.get(d)
    links = res.n_links.mean(axis=-1) if np.ndim(res.n_links) == 2 else None
    out = []
    for j in range(n_runs):
        counts = rc[i, j].as_row() if rc is not None else {}
        out.append(dict(cols, kind="run", run=offset + j,
                        runs=int(np.isfinite(run_mean[j])),
                        error_m=float(run_mean[j]), error_sq_m2=float(run_mean[j] ** 2),
                        failed_steps=int((~np.isfinite(e[j])).sum()), **counts,
                        falsified_share=float(res.falsified_share[i]),
                        mean_links=float(links[j]) if links is not None
                        else float(np.mean(res.n_links))))
    return out


@dataclass
class _MeanAccumulator:
    """Run-weighted sums of ``kind="mean"`` rows (one key of :func:`reduce_means`)."""

    runs: int = 0
    error_sum: float = 0.0           # Σ runs · error_m
    error_sq_sum: float = 0.0        # Σ runs · error_sq_m2
    share_sum: float = 0.0           # Σ runs · falsified_share
    links_sum: float = 0.0           # Σ runs · mean_links
    counts: ConfusionCounts = field(default_factory=ConfusionCounts)
    evaluated: ConfusionCounts = field(default_factory=ConfusionCounts)   # steps t >= 1

    def add(self, r: dict) -> None:
        n = r["runs"]
        self.runs += n
        self.error_sum += n * r["error_m"]
        self.error_sq_sum += n * r["error_sq_m2"]
        self.share_sum += n * r["falsified_share"]
        self.links_sum += n * r["mean_links"]
        c = ConfusionCounts.from_row(r)
        self.counts = self.counts + c
        self.evaluated = self.evaluated + ConfusionCounts(r.get("tp_eval", c.tp),
                                                          r.get("fn_eval", c.fn))

    def result(self) -> dict:
        n = max(self.runs, 1)
        mean = self.error_sum / n
        var = max(self.error_sq_sum / n - mean ** 2, 0.0)
        return {"error_m": float(mean), "error_se_m": float(math.sqrt(var / n)),
                "P_d": self.counts.detection_rate,
                "P_d_evaluated": self.evaluated.detection_rate,
                "P_f": self.counts.false_alarm_rate,
                "runs": int(self.runs), "p_a": float(self.share_sum / n),
                "mean_links": float(self.links_sum / n)}


def reduce_means(rows, keys=("attack", "detector")) -> dict:
    """Run-weighted reduction of ``kind="mean"`` rows by ``keys`` (a row without a key
    column, e.g. no ``threshold`` for the ``"none"`` detector, has None there).

    Returns ``{key tuple: {"error_m", "error_se_m", "P_d", "P_d_evaluated", "P_f", "runs",
    "p_a", "mean_links"}}``; ``P_d``/``P_f`` pool the confusion counts over links and steps
    (NaN where undefined), ``P_d_evaluated`` over the steps t >= 1 only (at t = 0 no
    detector that needs a previous estimate can flag), ``error_se_m`` is the standard error
    over runs.
    """
    acc: dict = {}
    for r in rows:
        if r.get("kind") != "mean":
            continue
        acc.setdefault(tuple(r.get(x) for x in keys), _MeanAccumulator()).add(r)
    return {k: a.result() for k, a in acc.items()}


def reduce_curves(rows, keys=("attack", "detector")) -> dict:
    """``{key tuple: (t_s (T,), error_m (T,))}`` run-weighted over the curve rows."""
    acc: dict = {}
    for r in rows:
        if r.get("kind") != "curve" or not np.isfinite(r["error_m"]):
            continue
        k = tuple(r[x] for x in keys)
        c = acc.setdefault(k, {}).setdefault(float(r["t_s"]), [0.0, 0])
        c[0] += r["error_m"] * r["runs"]
        c[1] += r["runs"]
    out = {}
    for k, d in acc.items():
        t = np.array(sorted(d))
        out[k] = (t, np.array([d[x][0] / d[x][1] for x in t]))
    return out
