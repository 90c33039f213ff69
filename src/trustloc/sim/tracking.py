"""Tracking simulation of ``tab:setup1`` (Sec. V-D): a moving target among moving anchors.

Scenario (one run = one target; B runs are simulated at once)
------------------------------------------------------------
* The target u_k flies with speed ``V ~ U(0.6, 3.4)`` m/s redrawn every 10 s
  (:class:`trustloc.mobility.motion.TargetMotionParams`; heading a smooth random walk), or
  follows a recorded flight (:class:`trustloc.mobility.motion.TrajectoryTarget`: random yaw
  and random start in the flight, linear interpolation to the time step Δt).
* ``n_a`` anchors are drawn uniformly in the shell 1 m ≤ ‖offset‖ ≤ 50 m around the target
  (the 3GPP cooperative range, the d_max of Sec. IV-V) and move with it, each offset doing
  a random walk of 0.5 m/s per axis reflected back into the shell
  (:class:`trustloc.mobility.motion.EscortParams`), so all n_a anchors stay in range.
* Every anchor has one position-error level σ_p,n for the run (``σ²_p ~ U(0.1, 3)`` m²,
  :class:`trustloc.models.position.PositionErrorModel`) and broadcasts a fresh noisy
  position ``p° = p + e`` each step; ranges come from the RSSI model
  (:func:`trustloc.models.ranging.measure_range`, σ_r redrawn per link and step).
* ``T = 50 s`` with ``Δt = 1 s``: 50 estimates per run ("average errors from 50 estimates").

Each time step of every run is passed to :meth:`trustloc.localizer.Localizer.update` — the
exact code path of a live localizer — through :func:`run_tracking`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from .._validate import check_type
from ..config import Config, param
from ..data import find
from ..errors import ConfigError, InputError, bad_param
from ..localizer import Localizer
from ..mobility.motion import (
    EscortParams,
    TargetMotionParams,
    TrajectoryTarget,
    init_escort,
    simulate_target,
    step_escort,
)
from ..mobility.trajectories import load_trajectory
from ..models.position import PositionErrorModel
from ..models.ranging import RangingModel, measure_range

__all__ = ["TrackingScenario", "TrackingFrames", "TrackingResult", "make_frames",
           "run_tracking", "simulate_tracking", "load_flight", "find_flight", "DEFAULT_FLIGHT",
           "FLIGHT_ENV"]

#: file name of the recorded flight of the real-trajectory driver (UZH-FPV
#: indoor_forward_7, 10 Hz), found as ``trajectories/<name>`` by the data search of
#: :mod:`trustloc.data` (``$TRUSTLOC_FLIGHT``, a path, is a deprecated alias)
DEFAULT_FLIGHT = "uzhfpv_indoor_forward_7_snapdragon_gt_10hz.csv"
FLIGHT_ENV = "TRUSTLOC_FLIGHT"


@dataclass(frozen=True)
class TrackingScenario(Config):
    """The ``tab:setup1`` tracking scenario.

    Attributes
    ----------
    duration_s : float
        Simulation time T = 50 s (tab:setup1).
    dt_s : float
        Interval ΔT between two estimates; 1 s (not given by the paper; gives the "50
        estimates" of Sec. V-D). Estimates are made at t = 0, Δt, …, T − Δt.
    target : TargetMotionParams
        Motion of the synthetic target (V ~ U(0.6, 3.4) m/s, redrawn every 10 s).
    escort : EscortParams
        Anchors in the 50-m sphere around the target, moving with it plus jitter.
    ranging : RangingModel
        RSSI model (tab:pathpara).
    position : PositionErrorModel
        σ_p law (σ²_p ~ U(0.1, 3.0) m², tab:setup1).
    sigma_p_per : {"run", "step"}
        σ_p,n drawn once per anchor and run (default: an anchor's GNSS quality) or
        redrawn every step.
    """

    duration_s: float = param(50.0, gt=0.0, unit="s", doc="simulation time T (tab:setup1)")
    dt_s: float = param(1.0, gt=0.0, unit="s", reading=True,
                        doc="interval ΔT between two estimates (not given)")
    target: TargetMotionParams = param(default_factory=TargetMotionParams,
                                       doc="motion of the synthetic target")
    escort: EscortParams = param(default_factory=EscortParams,
                                 doc="anchors in the sphere around the target")
    ranging: RangingModel = param(default_factory=RangingModel,
                                  doc="RSSI path-loss model (tab:pathpara)")
    position: PositionErrorModel = param(default_factory=PositionErrorModel,
                                         doc="law of the anchors' position-error level σ_p")
    sigma_p_per: str = param("run", choices=("run", "step"),
                             doc="σ_p,n drawn once per anchor and run, or every step")

    def __post_init__(self):
        super().__post_init__()
        # not declarable: round(T / Δt) >= 1 is a condition on a derived quantity
        if self.n_steps < 1:
            raise bad_param("TrackingScenario", "dt_s", f"<= duration_s ({self.duration_s})",
                            self.dt_s, ConfigError)

    @property
    def n_steps(self) -> int:
        """Number of estimates per run, round(T / Δt)."""
        return int(round(self.duration_s / self.dt_s))


@dataclass(frozen=True)
class TrackingFrames:
    """What B runs' targets receive at each of T time steps (plus the ground truth).

    Attributes
    ----------
    t_s : (T,) times of the estimates (s)
    target_pos_m : (T, B, 3) true target positions
    anchor_true_m : (T, B, N, 3) true anchor positions
    anchor_pos_m : (T, B, N, 3) broadcast (noisy) anchor positions p°
    range_m : (T, B, N) measured RSSI ranges d°
    sigma_p_m : (T, B, N) broadcast position-error levels σ_p
    mask : (B, N) bool, the first n_a slots of each run (fixed over time)
    n_anchors : (B,) int, n_a of each run
    """

    t_s: np.ndarray
    target_pos_m: np.ndarray
    anchor_true_m: np.ndarray
    anchor_pos_m: np.ndarray
    range_m: np.ndarray
    sigma_p_m: np.ndarray
    mask: np.ndarray
    n_anchors: np.ndarray

    @property
    def n_steps(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def batch_size(self) -> int:
        return int(self.target_pos_m.shape[1])

    def run(self, b: int) -> TrackingFrames:
        """The frames of run ``b`` alone (batch of one)."""
        s = slice(b, b + 1)
        return TrackingFrames(self.t_s, self.target_pos_m[:, s], self.anchor_true_m[:, s],
                              self.anchor_pos_m[:, s], self.range_m[:, s],
                              self.sigma_p_m[:, s], self.mask[s], self.n_anchors[s])


@dataclass(frozen=True)
class TrackingResult:
    """Per-step output of :func:`run_tracking`.

    Attributes
    ----------
    position_m : (T, B, 3) estimates (NaN where a step failed)
    error_m : (T, B) ‖p̂ − p‖ (NaN where a step failed)
    status : (T, B) int8 :class:`trustloc.types.Status`
    iterations : (T, B) int
    method : str
    """

    position_m: np.ndarray
    error_m: np.ndarray
    status: np.ndarray
    iterations: np.ndarray
    method: str

    def mean_error_m(self) -> np.ndarray:
        """(B,) mean error over the steps of each run (failed steps excluded)."""
        with np.errstate(invalid="ignore"):
            return np.nanmean(self.error_m, axis=0)


def _n_anchor_array(n_anchors, func: str) -> np.ndarray:
    n = np.atleast_1d(np.asarray(n_anchors))
    if n.ndim != 1 or n.size == 0 or not np.issubdtype(n.dtype, np.integer) or np.any(n < 1):
        raise bad_param(func, "n_anchors", "a positive integer or a 1-D array of them",
                        n_anchors)
    return n.astype(np.int64)


def find_flight() -> Path | None:
    """The UZH-FPV flight found by the data search (:mod:`trustloc.data`), or None.

    ``$TRUSTLOC_FLIGHT`` (a file) is a deprecated alias, honoured with a warning.
    """
    return _data_file("uzhfpv_flight")


def _data_file(name: str) -> Path | None:
    """The file of the data set ``name`` found by the data search (:mod:`trustloc.data`),
    or None (also where the search finds something that is not a file)."""
    p = find(name)
    return p if p is not None and p.is_file() else None


@lru_cache(maxsize=4)
def load_flight(path: str | None = None):
    """Load (and cache) the recorded flight of the real-trajectory driver.

    Parameters
    ----------
    path : str, optional
        Any trajectory file :func:`trustloc.mobility.trajectories.load_trajectory` reads;
        default :func:`find_flight` (the UZH-FPV file found by the data search of
        :mod:`trustloc.data`).

    Returns
    -------
    Trajectory
    """
    p = Path(path) if path else find_flight()
    if p is None or not p.is_file():
        raise ConfigError(f"The flight file of the real-trajectory driver was not found "
                          f"({str(p) if p else DEFAULT_FLIGHT!r}); put it in DIR/trajectories/ "
                          "and pass --data DIR (or set TRUSTLOC_DATA=DIR).")
    return load_trajectory(p)


def make_frames(scenario: TrackingScenario, n_anchors, rng: np.random.Generator, *,
                flight=None) -> TrackingFrames:
    """Draw B runs of the scenario (ground truth and everything the targets receive).

    Parameters
    ----------
    scenario : TrackingScenario
    n_anchors : int or array_like of int, shape (B,)
        Anchors per run (n_a); runs with fewer anchors than the largest get masked slots.
        An int means one run.
    rng : numpy.random.Generator
    flight : Trajectory, optional
        A recorded flight to drive the target (random yaw and start per run, looped if
        too short) instead of the synthetic motion.

    Returns
    -------
    TrackingFrames
    """
    func = "make_frames"
    check_type(scenario, TrackingScenario, func, "scenario")
    check_type(rng, np.random.Generator, func, "rng")
    n_a = _n_anchor_array(n_anchors, func)
    B, N, T, dt = n_a.size, int(n_a.max()), scenario.n_steps, scenario.dt_s
    t_s = dt * np.arange(T)
    mask = np.arange(N)[None, :] < n_a[:, None]
    if flight is None:
        target_pos = simulate_target(T - 1, dt, B, rng, scenario.target)[1]
    else:
        drv = TrajectoryTarget.create(flight, B, rng, box_m=(1e4, 1e4, 1e4),
                                      duration_s=float(t_s[-1]) if T > 1 else dt,
                                      random_yaw=True, random_start=True)
        target_pos = drv.position_at(t_s) - 0.5e4
    escort = init_escort(B, N, rng, scenario.escort)
    sigma = scenario.position.sample_sigma((B, N), rng)
    anchor_true = np.empty((T, B, N, 3))
    anchor_pos = np.empty((T, B, N, 3))
    ranges = np.empty((T, B, N))
    sigmas = np.empty((T, B, N))
    for k in range(T):
        if k > 0:
            escort = step_escort(escort, dt, rng, scenario.escort)
            if scenario.sigma_p_per == "step":
                sigma = scenario.position.sample_sigma((B, N), rng)
        a_true = escort.positions(target_pos[k])
        anchor_true[k] = a_true
        sigmas[k] = sigma
        anchor_pos[k] = scenario.position.perturb(a_true, sigma, rng)
        dist = np.linalg.norm(a_true - target_pos[k][:, None, :], axis=-1)
        ranges[k] = measure_range(dist, rng, scenario.ranging)
    return TrackingFrames(t_s, target_pos, anchor_true, anchor_pos, ranges, sigmas, mask, n_a)


def run_tracking(frames: TrackingFrames, localizer) -> TrackingResult:
    """Feed the frames step by step to ``localizer.update`` and collect the estimates.

    Parameters
    ----------
    frames : TrackingFrames
    localizer : trustloc.localizer.Localizer
        A fresh (or reset) localizer; it is reset first and left holding the final state.

    Returns
    -------
    TrackingResult
    """
    check_type(frames, TrackingFrames, "run_tracking", "frames")
    if not hasattr(localizer, "update"):
        raise bad_param("run_tracking", "localizer", "a Localizer", type(localizer).__name__)
    localizer.reset()
    T, B = frames.n_steps, frames.batch_size
    pos = np.empty((T, B, 3))
    status = np.empty((T, B), dtype=np.int8)
    iters = np.empty((T, B), dtype=np.int64)
    method = ""
    for k in range(T):
        est = localizer.update(frames.anchor_pos_m[k], frames.range_m[k], frames.sigma_p_m[k],
                               mask=frames.mask)
        pos[k] = est.position_m
        status[k] = est.status
        iters[k] = est.iterations
        method = est.method
    err = np.linalg.norm(pos - frames.target_pos_m, axis=-1)
    return TrackingResult(pos, err, status, iters, method)


def simulate_tracking(scenario: TrackingScenario, n_anchors, rng: np.random.Generator, *,
                      method: str = "magd", flight=None, **localizer_kwargs
                      ) -> tuple[TrackingFrames, TrackingResult]:
    """Draw the runs (:func:`make_frames`) and track them with a new Localizer.

    Parameters
    ----------
    scenario, n_anchors, rng, flight
        See :func:`make_frames`.
    method : str
        Localizer method ("magd", "gd_fixed", "ls", …).
    **localizer_kwargs
        Passed to :class:`trustloc.localizer.Localizer` (``params``, ``alpha``,
        ``detector``, …).

    Returns
    -------
    frames : TrackingFrames
    result : TrackingResult

    Examples
    --------
    >>> import numpy as np
    >>> from trustloc.sim.tracking import TrackingScenario, simulate_tracking
    >>> frames, res = simulate_tracking(TrackingScenario(), [10, 20], np.random.default_rng(0))
    >>> res.error_m.shape
    (50, 2)
    """
    frames = make_frames(scenario, n_anchors, rng, flight=flight)
    try:
        loc = Localizer(method, **localizer_kwargs)
    except TypeError as exc:
        raise InputError(f"simulate_tracking: bad Localizer option ({exc}).") from None
    return frames, run_tracking(frames, loc)
