"""Motion models of the simulations: target, anchor swarm, escorts, stalkers, real flights.

Everything is batched over independent runs (leading axis ``B``) and functional: an
``init_*`` function draws the initial state with the given ``rng``, a ``step_*`` function
returns the next state and never mutates its input. States are frozen dataclasses holding
arrays.

* :class:`TargetMotionParams`, :func:`init_target`, :func:`step_target` — the moving target
  of ``tab:setup1`` (Sec. V-D): speed ``V ~ U(0.6, 3.4)`` m/s redrawn every
  ``speed_period_s``; heading either a smooth random walk or redrawn per period.
* :class:`RandomWaypointParams`, :func:`init_swarm`, :func:`step_swarm` — the anchors of
  ``tab:setup2`` (Sec. VII): ``n = 100`` UAVs in a ``[300, 300, 10]`` m map, each flying in a
  straight line at ``V ~ U(0.3, 1.7)`` m/s to a uniformly drawn destination and drawing a new
  destination (and speed) on arrival (random waypoint).
* :class:`EscortParams`, :func:`init_escort`, :func:`step_escort` — anchors initialised
  uniformly in a sphere around the target and moving with it plus a random-walk jitter
  (``tab:setup1``: "anchor UAVs randomly initialized within a spherical area surrounding the
  target").
* :class:`StalkingParams`, :func:`init_stalkers`, :func:`step_stalkers` — malicious UAVs that
  follow a victim at a stand-off distance (the stalking strategy of Sec. VI-A).
* :class:`TrajectoryTarget` — a real flight (:class:`~trustloc.mobility.trajectories.Trajectory`)
  placed in the map (centred or at a random place, random yaw, looped) driving the target.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .._validate import as_float_array, check_choice, check_positive, check_type
from ..config import Config, param
from ..errors import InputError, bad_param
from .trajectories import Trajectory

__all__ = [
    "TargetMotionParams", "TargetState", "init_target", "step_target", "simulate_target",
    "RandomWaypointParams", "SwarmState", "init_swarm", "step_swarm",
    "stationary_waypoints", "init_swarm_stationary", "simulate_swarm",
    "EscortParams", "EscortState", "init_escort", "step_escort",
    "StalkingParams", "StalkerState", "init_stalkers", "step_stalkers", "simulate_stalkers",
    "TrajectoryTarget", "place_trajectory", "flight_windows", "heading_legs", "uniform_ball",
]


def _check_rng(rng, func: str) -> np.random.Generator:
    return check_type(rng, np.random.Generator, func, "rng")


def _check_dt(dt_s, func: str) -> float:
    return float(check_positive(dt_s, func, "dt_s"))


def _check_batch(batch, func: str) -> int:
    return int(check_positive(batch, func, "batch", integer=True))


def uniform_ball(shape, rng: np.random.Generator, radius_m: float = 50.0,
                 inner_radius_m: float = 0.0) -> np.ndarray:
    """Points uniform in the spherical shell ``inner_radius_m <= |x| <= radius_m``.

    Parameters
    ----------
    shape : tuple of int
        Leading shape; the result has shape ``(*shape, 3)``.
    rng : numpy.random.Generator
    radius_m, inner_radius_m : float
        Outer and inner radius (m); ``inner_radius_m = 0`` gives the full ball.

    Returns
    -------
    ndarray, shape (*shape, 3)
        Uniform in volume: radius ``(r_i^3 + u (r_o^3 - r_i^3))^(1/3)``, isotropic direction.
    """
    func = "uniform_ball"
    _check_rng(rng, func)
    check_positive(radius_m, func, "radius_m")
    check_positive(inner_radius_m, func, "inner_radius_m", strict=False)
    if inner_radius_m >= radius_m:
        raise bad_param(func, "inner_radius_m", f"< radius_m ({radius_m})", inner_radius_m)
    shape = tuple(np.atleast_1d(shape).astype(int)) if not isinstance(shape, tuple) else shape
    v = rng.standard_normal(shape + (3,))
    v /= np.linalg.norm(v, axis=-1, keepdims=True)
    u = rng.random(shape)
    r = np.cbrt(inner_radius_m ** 3 + u * (radius_m ** 3 - inner_radius_m ** 3))
    return v * r[..., None]


def _reflect_box(pos: np.ndarray, vel_sign: np.ndarray, box: np.ndarray):
    """Mirror positions back into ``[0, box]`` per axis; flip the sign of crossed axes."""
    lo = pos < 0.0
    hi = pos > box
    pos = np.where(lo, -pos, np.where(hi, 2.0 * box - pos, pos))
    pos = np.clip(pos, 0.0, box)        # a step longer than the box: stop at the wall
    vel_sign = np.where(lo | hi, -vel_sign, vel_sign)
    return pos, vel_sign


# ====================================================================== target (tab:setup1)
@dataclass(frozen=True)
class TargetMotionParams(Config):
    """Motion of the target UAV u_k (``tab:setup1``, Sec. V-D).

    Attributes
    ----------
    speed_min_mps, speed_max_mps : float
        ``V ~ U(0.6, 3.4)`` m/s (tab:setup1).
    speed_period_s : float
        The speed (and, with ``heading_mode="per_period"``, the heading) is redrawn every
        ``speed_period_s`` seconds. Not given in the paper ("we introduced periodic changes
        in the movement speed"); default 10 s, i.e. 5 changes over T = 50 s.
    heading_mode : {"smooth", "per_period"}
        ``"smooth"``: the heading performs a random walk, ``dψ ~ N(0, σ_ψ² dt)`` every step
        (continuous turns); ``"per_period"``: a new heading ``U(0, 2π)`` at each redraw and
        straight flight in between.
    turn_std_rad_per_sqrt_s : float
        σ_ψ of the smooth heading walk (rad/√s); default 0.3 (a ~40° turn in 10 s, 1σ).
    pitch_max_rad : float
        Climb angle drawn ``U(-pitch_max, pitch_max)`` with each redraw; 0 (default) keeps
        level flight.
    box_m : tuple of 3 float or None
        If given, the target is kept in ``[0, box_m]`` by mirror reflection at the walls.
    random_phase : bool
        Draw each run's first redraw time ``U(0, speed_period_s)`` instead of having every
        run redraw at the same instants.
    """

    speed_min_mps: float = param(0.6, ge=0.0, unit="m/s", doc="lower bound of V ~ U (tab:setup1)")
    speed_max_mps: float = param(3.4, gt=0.0, unit="m/s", doc="upper bound of V ~ U (tab:setup1)")
    speed_period_s: float = param(10.0, gt=0.0, unit="s", reading=True,
                                  doc="the speed is redrawn every this many seconds (not given)")
    heading_mode: str = param("smooth", choices=("smooth", "per_period"), reading=True,
                              doc="heading: smooth random walk, or redrawn with the speed")
    turn_std_rad_per_sqrt_s: float = param(0.3, ge=0.0, unit="rad/√s",
                                           doc="σ_ψ of the smooth heading walk")
    pitch_max_rad: float = param(0.0, ge=0.0, lt=math.pi / 2, unit="rad",
                                 doc="climb angle drawn U(-pitch_max, pitch_max) per redraw")
    box_m: tuple[float, ...] | None = param(None, gt=0.0, length=3, unit="m",
                                            doc="keep the target in [0, box_m] (none: no walls)")
    random_phase: bool = param(False, doc="draw each run's first redraw time U(0, period)")

    __relations__ = (("speed_max_mps", ">=", "speed_min_mps"),)


@dataclass(frozen=True)
class TargetState:
    """State of B independent targets.

    Attributes
    ----------
    t_s : float
        Simulation time (s).
    pos_m : (B, 3) positions (m)
    speed_mps : (B,) current speed (m/s)
    heading_rad : (B,) azimuth of the velocity (rad, from +x towards +y)
    pitch_rad : (B,) climb angle (rad)
    time_to_redraw_s : (B,) time left before the next redraw (s)
    """

    t_s: float
    pos_m: np.ndarray
    speed_mps: np.ndarray
    heading_rad: np.ndarray
    pitch_rad: np.ndarray
    time_to_redraw_s: np.ndarray

    @property
    def velocity_mps(self) -> np.ndarray:
        """(B, 3) velocity (m/s)."""
        cp = np.cos(self.pitch_rad)
        return self.speed_mps[:, None] * np.stack(
            (cp * np.cos(self.heading_rad), cp * np.sin(self.heading_rad),
             np.sin(self.pitch_rad)), axis=-1)


def init_target(batch: int, rng: np.random.Generator,
                params: TargetMotionParams = TargetMotionParams(), start_m=None
                ) -> TargetState:
    """Draw the initial state of ``batch`` targets.

    Parameters
    ----------
    batch : int
        Number of independent runs B.
    rng : numpy.random.Generator
    params : TargetMotionParams
    start_m : array_like, shape (3,) or (B, 3), optional
        Start positions (m). Default: the box centre if ``params.box_m`` is set, else 0.

    Returns
    -------
    TargetState
    """
    func = "init_target"
    B = _check_batch(batch, func)
    _check_rng(rng, func)
    if start_m is None:
        start = np.zeros(3) if params.box_m is None else 0.5 * np.asarray(params.box_m, float)
    else:
        start = as_float_array(start_m, func, "start_m", last=3)
        if start.shape not in ((3,), (B, 3)):
            raise bad_param(func, "start_m", f"an array of shape (3,) or {(B, 3)}",
                            f"an array of shape {start.shape}")
    pos = np.array(np.broadcast_to(start, (B, 3)), dtype=np.float64)
    speed = rng.uniform(params.speed_min_mps, params.speed_max_mps, B)
    heading = rng.uniform(0.0, 2.0 * math.pi, B)
    pitch = rng.uniform(-params.pitch_max_rad, params.pitch_max_rad, B)
    ttr = (rng.uniform(0.0, params.speed_period_s, B) if params.random_phase
           else np.full(B, float(params.speed_period_s)))
    return TargetState(0.0, pos, speed, heading, pitch, ttr)


def step_target(state: TargetState, dt_s: float, rng: np.random.Generator,
                params: TargetMotionParams = TargetMotionParams()) -> TargetState:
    """Advance the targets by ``dt_s``.

    Redraws fall on step boundaries: at the start of a step, every run whose
    ``time_to_redraw_s <= 0`` draws a new speed (and heading/pitch in ``"per_period"``
    mode) and adds ``speed_period_s`` to its timer. Then the target flies straight at the
    current velocity for ``dt_s`` (smooth mode: the heading is perturbed first).

    Parameters
    ----------
    state : TargetState
    dt_s : float
        Time step (s).
    rng : numpy.random.Generator
    params : TargetMotionParams

    Returns
    -------
    TargetState
        A new state; ``state`` is not modified.
    """
    func = "step_target"
    dt = _check_dt(dt_s, func)
    _check_rng(rng, func)
    B = state.pos_m.shape[0]
    redraw = state.time_to_redraw_s <= 1e-12
    speed = np.where(redraw, rng.uniform(params.speed_min_mps, params.speed_max_mps, B),
                     state.speed_mps)
    ttr = state.time_to_redraw_s + np.where(redraw, params.speed_period_s, 0.0)
    if params.heading_mode == "per_period":
        heading = np.where(redraw, rng.uniform(0.0, 2.0 * math.pi, B), state.heading_rad)
    else:
        heading = state.heading_rad + params.turn_std_rad_per_sqrt_s * math.sqrt(dt) \
            * rng.standard_normal(B)
    pitch = np.where(redraw, rng.uniform(-params.pitch_max_rad, params.pitch_max_rad, B),
                     state.pitch_rad)
    cp = np.cos(pitch)
    direction = np.stack((cp * np.cos(heading), cp * np.sin(heading), np.sin(pitch)), -1)
    pos = state.pos_m + (speed * dt)[:, None] * direction
    if params.box_m is not None:
        box = np.asarray(params.box_m, dtype=np.float64)
        pos, sign = _reflect_box(pos, np.ones_like(pos), box)
        direction = direction * sign
        heading = np.arctan2(direction[:, 1], direction[:, 0])
        pitch = np.arcsin(np.clip(direction[:, 2], -1.0, 1.0))
    heading = np.mod(heading, 2.0 * math.pi)
    return TargetState(state.t_s + dt, pos, speed, heading, pitch, ttr - dt)


def simulate_target(n_steps: int, dt_s: float, batch: int, rng: np.random.Generator,
                    params: TargetMotionParams = TargetMotionParams(), start_m=None):
    """Positions of ``batch`` targets over ``n_steps`` steps (loop over time; 0 steps: the
    start only).

    Returns
    -------
    t_s : ndarray, shape (n_steps + 1,)
    pos_m : ndarray, shape (n_steps + 1, B, 3)
    speed_mps : ndarray, shape (n_steps, B)
        Speed used in each step.
    """
    check_positive(n_steps, "simulate_target", "n_steps", integer=True, strict=False)
    st = init_target(batch, rng, params, start_m)
    pos = [st.pos_m]
    spd = []
    for _ in range(n_steps):
        st = step_target(st, dt_s, rng, params)
        pos.append(st.pos_m)
        spd.append(st.speed_mps)
    speed = np.stack(spd) if spd else np.empty((0, st.pos_m.shape[0]))
    return np.arange(n_steps + 1) * float(dt_s), np.stack(pos), speed


# ====================================================================== swarm (tab:setup2)
@dataclass(frozen=True)
class RandomWaypointParams(Config):
    """Anchor swarm of ``tab:setup2`` (Sec. VII): random waypoint in a box.

    Attributes
    ----------
    box_m : (float, float, float)
        Map size (m); default ``[300, 300, 10]`` (tab:setup2).
    n_uav : int
        Number of UAVs; default 100 (tab:setup2).
    speed_min_mps, speed_max_mps : float
        ``V ~ U(0.3, 1.7)`` m/s (tab:setup2), redrawn for every leg.
    pause_s : float
        Hover time at each destination before the next leg; 0 (default; the paper names
        none).

    Notes
    -----
    Starting positions are uniform in the box. The random-waypoint model's stationary
    distribution is not uniform (UAVs cross the centre more often than they visit the
    edges), so the density at the centre grows during the first few hundred seconds; the
    measured neighbour counts are in ``docs/repro/mobility.md``.
    """

    box_m: tuple[float, ...] = param((300.0, 300.0, 10.0), gt=0.0, length=3, unit="m",
                                     doc="map size (tab:setup2)")
    n_uav: int = param(100, gt=0, doc="number of UAVs (tab:setup2)")
    speed_min_mps: float = param(0.3, gt=0.0, unit="m/s",
                                 doc="lower bound of V ~ U per leg (> 0: a UAV must arrive)")
    speed_max_mps: float = param(1.7, gt=0.0, unit="m/s", doc="upper bound of V ~ U per leg")
    pause_s: float = param(0.0, ge=0.0, unit="s", doc="hover time at each destination")

    __relations__ = (("speed_max_mps", ">=", "speed_min_mps"),)


@dataclass(frozen=True)
class SwarmState:
    """State of B independent swarms of n UAVs.

    Attributes
    ----------
    t_s : float
    pos_m : (B, n, 3) positions (m)
    dest_m : (B, n, 3) current destinations (m)
    speed_mps : (B, n) speeds of the current legs (m/s)
    pause_left_s : (B, n) hover time left at the last destination (s)
    legs : (B, n) int, number of destinations reached so far
    """

    t_s: float
    pos_m: np.ndarray
    dest_m: np.ndarray
    speed_mps: np.ndarray
    pause_left_s: np.ndarray
    legs: np.ndarray

    @property
    def velocity_mps(self) -> np.ndarray:
        """(B, n, 3) current velocity (m/s); 0 while hovering or at the destination."""
        d = self.dest_m - self.pos_m
        n = np.linalg.norm(d, axis=-1, keepdims=True)
        moving = (self.pause_left_s <= 0)[..., None] & (n > 0)
        return np.where(moving, d / np.where(n > 0, n, 1.0) * self.speed_mps[..., None], 0.0)


def init_swarm(batch: int, rng: np.random.Generator,
               params: RandomWaypointParams = RandomWaypointParams(), *,
               warmup_s: float = 0.0, warmup_dt_s: float = 5.0) -> SwarmState:
    """Uniform positions and destinations in the box, speeds ``U(speed_min, speed_max)``.

    Parameters
    ----------
    batch : int
        Number of independent runs B.
    rng : numpy.random.Generator
    params : RandomWaypointParams
    warmup_s : float
        Fly the swarm this long before returning (s), to approach the random-waypoint
        stationary distribution (denser at the centre: ~1000 s for the tab:setup2 map).
        Default 0: uniform start, as the paper's T = 15 s runs suggest. The clock
        (``t_s``) is reset to 0 after the warm-up.
    warmup_dt_s : float
        Step used during the warm-up (s).

    Returns
    -------
    SwarmState
    """
    func = "init_swarm"
    B = _check_batch(batch, func)
    _check_rng(rng, func)
    box = np.asarray(params.box_m, dtype=np.float64)
    n = params.n_uav
    pos = rng.random((B, n, 3)) * box
    dest = rng.random((B, n, 3)) * box
    speed = rng.uniform(params.speed_min_mps, params.speed_max_mps, (B, n))
    st = SwarmState(0.0, pos, dest, speed, np.zeros((B, n)), np.zeros((B, n), np.int64))
    check_positive(warmup_s, func, "warmup_s", strict=False)
    if warmup_s > 0:
        check_positive(warmup_dt_s, func, "warmup_dt_s")
        n_steps = int(math.ceil(warmup_s / warmup_dt_s))
        for _ in range(n_steps):
            st = step_swarm(st, warmup_s / n_steps, rng, params)
        st = SwarmState(0.0, st.pos_m, st.dest_m, st.speed_mps, st.pause_left_s, st.legs)
    return st


def step_swarm(state: SwarmState, dt_s: float, rng: np.random.Generator,
               params: RandomWaypointParams = RandomWaypointParams(), *,
               max_legs_per_step: int = 32) -> SwarmState:
    """Advance every UAV by ``dt_s`` along its random-waypoint path.

    A UAV that reaches its destination within the step draws a new destination (uniform in
    the box) and a new speed, hovers ``pause_s``, and uses the rest of the step on the new
    leg. All UAVs of all runs are advanced together; the loop is over legs completed within
    one step (rarely more than 1), never over UAVs or runs.

    Parameters
    ----------
    state : SwarmState
    dt_s : float
        Time step (s).
    rng : numpy.random.Generator
    params : RandomWaypointParams
    max_legs_per_step : int
        Safety cap on legs per step; time left after it is dropped (only reachable with
        steps far longer than a leg).

    Returns
    -------
    SwarmState
        A new state; the input is not modified. Positions stay inside the box (the box is
        convex and every leg joins two points of it).
    """
    func = "step_swarm"
    dt = _check_dt(dt_s, func)
    _check_rng(rng, func)
    box = np.asarray(params.box_m, dtype=np.float64)
    pos = state.pos_m.copy()
    dest = state.dest_m.copy()
    speed = state.speed_mps.copy()
    pause = state.pause_left_s.copy()
    legs = state.legs.copy()
    left = np.full(speed.shape, dt)
    for _ in range(max_legs_per_step):
        # hover first
        h = np.minimum(pause, left)
        pause -= h
        left -= h
        active = left > 0
        if not active.any():
            break
        d = dest - pos
        dist = np.linalg.norm(d, axis=-1)
        need = dist / speed                       # time to reach the destination
        arrive = active & (need <= left)
        go = active & ~arrive
        frac = np.where(go, left * speed / np.where(dist > 0, dist, 1.0), 0.0)
        pos += d * frac[..., None]
        left = np.where(go, 0.0, left)
        if arrive.any():
            k = int(arrive.sum())
            pos[arrive] = dest[arrive]
            left[arrive] -= need[arrive]
            dest[arrive] = rng.random((k, 3)) * box
            speed[arrive] = rng.uniform(params.speed_min_mps, params.speed_max_mps, k)
            pause[arrive] = params.pause_s
            legs[arrive] += 1
        else:
            break
    np.clip(pos, 0.0, box, out=pos)   # rounding only
    return SwarmState(state.t_s + dt, pos, dest, speed, pause, legs)


def stationary_waypoints(shape, box_m, rng: np.random.Generator):
    """Positions and current destinations drawn from the random-waypoint stationary law.

    With zero pause, a leg (A, B) between uniform points of the box is observed with
    probability proportional to its length, and the position is uniform along it (rejection
    sampling on the leg length, vectorised). Uniform starts reach this law only after many
    legs (~1000 s on the ``tab:setup2`` map); it concentrates UAVs in the middle of the map.

    Parameters
    ----------
    shape : tuple of int
        Leading shape, e.g. ``(B, n_uav)``.
    box_m : array_like, shape (3,)
        Map size (m).
    rng : numpy.random.Generator

    Returns
    -------
    pos_m, dest_m : ndarray, shape ``shape + (3,)``
    """
    n = int(np.prod(shape))
    box = np.asarray(box_m, float)
    lmax = float(np.linalg.norm(box))
    pos = np.empty((n, 3))
    dest = np.empty((n, 3))
    todo = np.arange(n)
    while todo.size:
        m = todo.size * 3
        a = rng.uniform(0, 1, (m, 3)) * box
        b = rng.uniform(0, 1, (m, 3)) * box
        acc = rng.uniform(0, lmax, m) < np.linalg.norm(b - a, axis=1)
        a, b = a[acc][:todo.size], b[acc][:todo.size]
        u = rng.uniform(0, 1, (a.shape[0], 1))
        k = a.shape[0]
        pos[todo[:k]] = a + u * (b - a)
        dest[todo[:k]] = b
        todo = todo[k:]
    return pos.reshape(*shape, 3), dest.reshape(*shape, 3)


def init_swarm_stationary(batch: int, rng: np.random.Generator,
                          params: RandomWaypointParams = RandomWaypointParams()) -> SwarmState:
    """A swarm started from the random-waypoint stationary law (:func:`stationary_waypoints`),
    speeds ``U(speed_min, speed_max)``; the alternative to :func:`init_swarm`'s uniform start
    (zero pause assumed by the law)."""
    B = _check_batch(batch, "init_swarm_stationary")
    _check_rng(rng, "init_swarm_stationary")
    n = params.n_uav
    pos, dest = stationary_waypoints((B, n), params.box_m, rng)
    speed = rng.uniform(params.speed_min_mps, params.speed_max_mps, (B, n))
    return SwarmState(0.0, pos, dest, speed, np.zeros((B, n)), np.zeros((B, n), np.int64))


def simulate_swarm(n_steps: int, dt_s: float, batch: int, rng: np.random.Generator,
                   params: RandomWaypointParams = RandomWaypointParams(), *,
                   stationary: bool = True) -> np.ndarray:
    """Positions of a random-waypoint swarm over ``n_steps`` steps (loop over time).

    Parameters
    ----------
    n_steps : int
        Number of recorded positions T.
    dt_s : float
    batch : int
    rng : numpy.random.Generator
    params : RandomWaypointParams
    stationary : bool
        Start from the stationary law (:func:`init_swarm_stationary`, default) or uniformly
        (:func:`init_swarm`).

    Returns
    -------
    pos_m : ndarray, shape (T, B, n_uav, 3)
        Positions at t = 0, Δt, …, (T−1)Δt. The state is advanced once more after the last
        record (T steps in all), so the draws consumed do not depend on how the positions
        are used.
    """
    check_positive(n_steps, "simulate_swarm", "n_steps", integer=True)
    st = (init_swarm_stationary(batch, rng, params) if stationary
          else init_swarm(batch, rng, params))
    out = np.empty((n_steps, st.pos_m.shape[0], params.n_uav, 3))
    for t in range(n_steps):
        out[t] = st.pos_m
        st = step_swarm(st, dt_s, rng, params)
    return out


# ====================================================================== escorts (tab:setup1)
@dataclass(frozen=True)
class EscortParams(Config):
    """Anchors around a moving target (``tab:setup1`` scenario of the MAGD experiment).

    Attributes
    ----------
    radius_m : float
        Radius of the sphere around the target the anchors are drawn in (m); default 50 m,
        the 3GPP broadcast range d_max used throughout Sec. IV-V (the text gives no radius
        for this experiment).
    inner_radius_m : float
        No anchor closer than this (m); default 1 m = d0 of the path-loss model
        (tab:pathpara), below which the RSSI range inverse is not meaningful.
    jitter_std_mps : float
        σ of the random walk each anchor's offset from the target performs: every step adds
        ``N(0, σ² dt)`` per axis (σ in m/√s, so ``σ √dt`` m per step, independent of how the
        time is cut into steps); default 0.5. Offsets leaving the shell are reflected
        radially back into it.
    """

    radius_m: float = param(50.0, gt=0.0, unit="m", reading=True,
                            doc="radius of the sphere the anchors are drawn in (not given)")
    inner_radius_m: float = param(1.0, ge=0.0, unit="m", doc="no anchor closer than this")
    jitter_std_mps: float = param(0.5, ge=0.0, unit="m/√s",
                                  doc="σ of the random walk of each anchor's offset")

    __relations__ = (("inner_radius_m", "<", "radius_m"),)


@dataclass(frozen=True)
class EscortState:
    """Offsets of n anchors from their target in B runs.

    Attributes
    ----------
    offset_m : (B, n, 3) anchor position minus target position (m)
    """

    offset_m: np.ndarray

    def positions(self, target_pos_m) -> np.ndarray:
        """(B, n, 3) anchor positions for target positions (B, 3)."""
        t = as_float_array(target_pos_m, "EscortState.positions", "target_pos_m", last=3)
        try:
            np.broadcast_shapes(t.shape[:-1] + (1, 3), self.offset_m.shape)
        except ValueError:
            raise bad_param("EscortState.positions", "target_pos_m",
                            f"an array of shape {self.offset_m.shape[:-2] + (3,)} (one target "
                            "per run)", f"an array of shape {t.shape}") from None
        return t[..., None, :] + self.offset_m


def init_escort(batch: int, n_anchors: int, rng: np.random.Generator,
                params: EscortParams = EscortParams()) -> EscortState:
    """Anchors uniform in the shell ``inner_radius_m <= |offset| <= radius_m``.

    Returns
    -------
    EscortState
        ``offset_m`` of shape (B, n_anchors, 3); add the target position to get the anchors.
    """
    func = "init_escort"
    B = _check_batch(batch, func)
    n = int(check_positive(n_anchors, func, "n_anchors", integer=True))
    _check_rng(rng, func)
    return EscortState(uniform_ball((B, n), rng, params.radius_m, params.inner_radius_m))


def _reflect_shell(off: np.ndarray, r_in: float, r_out: float) -> np.ndarray:
    r = np.linalg.norm(off, axis=-1, keepdims=True)
    r_safe = np.where(r > 0, r, 1.0)
    new_r = np.where(r > r_out, 2.0 * r_out - r, np.where(r < r_in, 2.0 * r_in - r, r))
    new_r = np.clip(new_r, r_in, r_out)
    out = off * (new_r / r_safe)
    zero = (r[..., 0] == 0)
    if zero.any():  # exactly at the centre: push out along +x
        out[zero] = np.array([r_in, 0.0, 0.0])
    return out


def step_escort(state: EscortState, dt_s: float, rng: np.random.Generator,
                params: EscortParams = EscortParams()) -> EscortState:
    """Jitter the offsets by ``N(0, jitter_std² dt)`` per axis, reflected into the shell.

    Returns
    -------
    EscortState
        New offsets; anchors follow the target rigidly apart from the jitter.
    """
    func = "step_escort"
    dt = _check_dt(dt_s, func)
    _check_rng(rng, func)
    off = state.offset_m + params.jitter_std_mps * math.sqrt(dt) \
        * rng.standard_normal(state.offset_m.shape)
    return EscortState(_reflect_shell(off, params.inner_radius_m, params.radius_m))


# ====================================================================== stalkers (Sec. VI-A)
@dataclass(frozen=True)
class StalkingParams(Config):
    """Malicious UAVs following one victim (stalking strategy, Sec. VI-A).

    Attributes
    ----------
    standoff_m : float
        Distance each stalker keeps from the victim (m); default 20 m, well inside the
        50 m broadcast range so that the stalkers stay the victim's neighbours.
    speed_max_mps : float or None
        Top speed of a stalker (m/s); ``None`` puts it on its stand-off point every step.
        Default 5 m/s (faster than the targets of tab:setup1/2, so they keep up).
    aim_noise_std_m : float
        The attacker knows the victim's true position "albeit with some ambiguity"
        (Sec. VII): stalkers aim at the victim's position plus ``N(0, σ² I3)``; default 1 m.
    horizontal : bool
        Stand-off directions in the horizontal plane (default, suits a 10 m high map), or
        isotropic in 3-D.
    """

    standoff_m: float = param(20.0, ge=0.0, unit="m",
                              doc="distance a stalker keeps from the victim")
    speed_max_mps: float | None = param(5.0, gt=0.0, unit="m/s",
                                        doc="top speed of a stalker (none: on its point each step)")
    aim_noise_std_m: float = param(1.0, ge=0.0, unit="m",
                                   doc="σ of the attacker's ambiguity about the victim's position")
    horizontal: bool = param(True, doc="stand-off directions horizontal (else isotropic 3-D)")


@dataclass(frozen=True)
class StalkerState:
    """m stalkers per run.

    Attributes
    ----------
    pos_m : (B, m, 3) positions (m)
    direction : (B, m, 3) unit vectors: where each stalker sits relative to the victim
    """

    pos_m: np.ndarray
    direction: np.ndarray


def _directions(shape, rng, horizontal: bool) -> np.ndarray:
    if horizontal:
        a = rng.uniform(0.0, 2.0 * math.pi, shape)
        return np.stack((np.cos(a), np.sin(a), np.zeros_like(a)), axis=-1)
    v = rng.standard_normal(tuple(shape) + (3,))
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def init_stalkers(victim_pos_m, n_stalkers: int, rng: np.random.Generator,
                  params: StalkingParams = StalkingParams(), start_pos_m=None
                  ) -> StalkerState:
    """Assign each stalker a stand-off direction; start at its stand-off point or elsewhere.

    Parameters
    ----------
    victim_pos_m : array_like, shape (B, 3)
    n_stalkers : int
    rng : numpy.random.Generator
    params : StalkingParams
    start_pos_m : array_like, shape (B, m, 3), optional
        Where the stalkers are now (e.g. malicious members of a swarm); default: on their
        stand-off points.

    Returns
    -------
    StalkerState
    """
    func = "init_stalkers"
    v = as_float_array(victim_pos_m, func, "victim_pos_m", last=3).reshape(-1, 3)
    m = int(check_positive(n_stalkers, func, "n_stalkers", integer=True))
    _check_rng(rng, func)
    d = _directions((v.shape[0], m), rng, params.horizontal)
    if start_pos_m is None:
        pos = v[:, None, :] + params.standoff_m * d
    else:
        pos = as_float_array(start_pos_m, func, "start_pos_m", last=3)
        if pos.shape != (v.shape[0], m, 3):
            raise bad_param(func, "start_pos_m", f"an array of shape {(v.shape[0], m, 3)}",
                            f"an array of shape {pos.shape}")
        pos = pos.copy()
    return StalkerState(pos, d)


def step_stalkers(state: StalkerState, victim_pos_m, dt_s: float, rng: np.random.Generator,
                  params: StalkingParams = StalkingParams()) -> StalkerState:
    """Move each stalker towards ``victim (+ aim noise) + standoff * direction``.

    The move is capped at ``speed_max_mps * dt_s``; with ``speed_max_mps=None`` the
    stalker lands on its aim point.

    Parameters
    ----------
    state : StalkerState
    victim_pos_m : array_like, shape (B, 3)
        True victim positions after this step.
    dt_s : float
    rng : numpy.random.Generator
    params : StalkingParams

    Returns
    -------
    StalkerState
    """
    func = "step_stalkers"
    dt = _check_dt(dt_s, func)
    _check_rng(rng, func)
    v = as_float_array(victim_pos_m, func, "victim_pos_m", last=3).reshape(-1, 3)
    if v.shape[0] != state.pos_m.shape[0]:
        raise bad_param(func, "victim_pos_m", f"an array of shape {(state.pos_m.shape[0], 3)}",
                        f"an array of shape {v.shape}")
    aim = v[:, None, :] + params.aim_noise_std_m * rng.standard_normal(state.pos_m.shape) \
        + params.standoff_m * state.direction
    move = aim - state.pos_m
    if params.speed_max_mps is not None:
        n = np.linalg.norm(move, axis=-1, keepdims=True)
        cap = params.speed_max_mps * dt
        move = move * np.minimum(1.0, cap / np.where(n > 0, n, 1.0))
    return StalkerState(state.pos_m + move, state.direction)


def simulate_stalkers(victim_pos_m, n_stalkers: int, dt_s: float, rng: np.random.Generator,
                      params: StalkingParams = StalkingParams(), *, box_m=None) -> np.ndarray:
    """Positions of stalkers following a victim's recorded path (loop over time).

    Parameters
    ----------
    victim_pos_m : array_like, shape (T, B, 3)
        The victim's true positions at every step.
    n_stalkers : int
    dt_s : float
    rng : numpy.random.Generator
    params : StalkingParams
    box_m : array_like, shape (3,), optional
        Clip the positions to the map ``[0, box]``.

    Returns
    -------
    ndarray, shape (T, B, n_stalkers, 3)
        :func:`init_stalkers` at step 0, :func:`step_stalkers` after.
    """
    v = as_float_array(victim_pos_m, "simulate_stalkers", "victim_pos_m", ndim_min=3, last=3)
    T = v.shape[0]
    out = np.empty((T, v.shape[1], int(n_stalkers), 3))
    st = init_stalkers(v[0], n_stalkers, rng, params)
    for t in range(T):
        if t:
            st = step_stalkers(st, v[t], dt_s, rng, params)
        out[t] = st.pos_m if box_m is None else np.clip(st.pos_m, 0.0, np.asarray(box_m))
    return out


# ====================================================================== real flights
def flight_windows(pos_m, n_steps: int, start_m, rng: np.random.Generator, *,
                   z_range_m=None) -> np.ndarray | None:
    """Random windows of a recorded flight placed in the map, one per run.

    Each run takes ``n_steps`` consecutive samples starting at a uniform index, moves the
    window's first sample to the origin, rotates it by a uniform yaw about that point and
    places it at the run's start point.

    Parameters
    ----------
    pos_m : array_like, shape (L, 3)
        Flight positions sampled at the simulation's time step.
    n_steps : int
    start_m : array_like, shape (B, 3)
        Where each run's window starts (m).
    rng : numpy.random.Generator
    z_range_m : (float, float), optional
        Clip the heights to this range (e.g. the map's ``(0, box_z)``).

    Returns
    -------
    ndarray, shape (T, B, 3), or None when the flight has fewer than ``n_steps`` samples
    (no draw is made then).
    """
    pos = np.asarray(pos_m, float)
    start = np.asarray(start_m, float)
    n_runs, L = start.shape[0], pos.shape[0]
    if L < n_steps:
        return None
    i0 = rng.integers(0, L - n_steps + 1, n_runs)
    seg = pos[i0[:, None] + np.arange(n_steps)[None, :]]          # (B, T, 3)
    seg = seg - seg[:, :1]
    yaw = rng.uniform(0, 2 * np.pi, n_runs)
    c, s = np.cos(yaw), np.sin(yaw)
    x = c[:, None] * seg[..., 0] - s[:, None] * seg[..., 1]
    y = s[:, None] * seg[..., 0] + c[:, None] * seg[..., 1]
    seg = np.stack([x, y, seg[..., 2]], axis=-1) + start[:, None, :]
    if z_range_m is not None:
        seg[..., 2] = np.clip(seg[..., 2], z_range_m[0], z_range_m[1])
    return np.swapaxes(seg, 0, 1)


def heading_legs(n_steps: int, dt_s: float, start_m, speed_range_mps,
                 rng: np.random.Generator, *, leg_s: float = 5.0, vz_max_mps: float = 0.1,
                 box_m=None) -> np.ndarray:
    """Synthetic flights: constant-velocity legs with a new heading every ``leg_s``.

    Per leg and run: heading ``U(0, 2π)``, horizontal speed ``U(speed_range)``, vertical
    speed ``U(−vz_max, vz_max)``.

    Parameters
    ----------
    n_steps : int
    dt_s : float
    start_m : array_like, shape (B, 3)
    speed_range_mps : (float, float)
    rng : numpy.random.Generator
    leg_s : float
        Leg duration (s), rounded to whole steps.
    vz_max_mps : float
    box_m : array_like, shape (3,), optional
        Clip the positions to ``[0, box]``.

    Returns
    -------
    ndarray, shape (T, B, 3)
    """
    start = np.asarray(start_m, float)
    n_runs = start.shape[0]
    lo, hi = speed_range_mps
    leg = max(1, int(round(leg_s / dt_s)))
    n_leg = -(-n_steps // leg)
    head = rng.uniform(0, 2 * np.pi, (n_leg, n_runs))
    v = rng.uniform(lo, hi, (n_leg, n_runs))
    vz = rng.uniform(-vz_max_mps, vz_max_mps, (n_leg, n_runs))
    vel = np.stack([v * np.cos(head), v * np.sin(head), vz], axis=-1)
    vel = np.repeat(vel, leg, axis=0)[:n_steps]
    pos = start[None] + np.concatenate([np.zeros((1, n_runs, 3)),
                                        np.cumsum(vel[:-1] * dt_s, axis=0)], axis=0)
    return pos if box_m is None else np.clip(pos, 0.0, np.asarray(box_m, float))


def place_trajectory(traj: Trajectory, box_m=(300.0, 300.0, 10.0), *,
                     duration_s: float | None = None, loop: str = "pingpong",
                     yaw_rad: float = 0.0, at_m=None, check_fit: bool = True) -> Trajectory:
    """Put a recorded flight in the map: rotate, centre, start at t = 0, loop if needed.

    Parameters
    ----------
    traj : Trajectory
    box_m : (float, float, float)
        Map size (m), default tab:setup2's ``[300, 300, 10]``.
    duration_s : float, optional
        Length of the result (s); loops (``loop``) or cuts the flight. Default: as recorded.
    loop : {"pingpong", "wrap"}
        See :meth:`Trajectory.looped`.
    yaw_rad : float
        Rotation about the vertical through the flight's bounding-box centre (rad).
    at_m : array_like, shape (3,), optional
        Where the bounding-box centre goes; default the map centre.
    check_fit : bool
        Raise :class:`InputError` if the placed flight leaves the map.

    Returns
    -------
    Trajectory
        Starting at ``t_s = 0``.
    """
    func = "place_trajectory"
    check_type(traj, Trajectory, func, "traj")
    box = as_float_array(box_m, func, "box_m", last=3).reshape(3)
    at = 0.5 * box if at_m is None else as_float_array(at_m, func, "at_m", last=3).reshape(3)
    tr = traj.transformed(yaw_rad=yaw_rad, rotate_about="centre").centered(at, start_time_s=0.0)
    if duration_s is not None:
        tr = tr.looped(duration_s, mode=loop)
    if check_fit and (np.any(tr.pos_m.min(axis=0) < -1e-9)
                      or np.any(tr.pos_m.max(axis=0) > box + 1e-9)):
        ext = tr.pos_m.max(axis=0) - tr.pos_m.min(axis=0)
        raise InputError(f"The 'traj' parameter of {func} must fit in the map {box.tolist()} m "
                         f"when placed at {at.tolist()}. Got a flight of extent "
                         f"{np.round(ext, 2).tolist()} m instead (use a larger box, another "
                         "at_m, or check_fit=False).")
    return tr


@dataclass(frozen=True)
class TrajectoryTarget:
    """A recorded flight driving B targets, each placed with its own yaw, position, start.

    Build it with :meth:`create`. ``position_at(t)`` evaluates all B targets at the common
    simulation time ``t`` in one vectorised call:
    ``p_b(t) = R_z(yaw_b) base(t + time_offset_b) + centre_b``, where ``base`` is the flight
    with its bounding-box centre at the origin, starting at 0 and looped to cover every
    requested time.

    Attributes
    ----------
    base : Trajectory
        The centred, looped flight (t from 0).
    yaw_rad : (B,) rotation of each run (rad)
    centre_m : (B, 3) where each run's bounding-box centre sits (m)
    time_offset_s : (B,) where in the flight each run starts (s)
    duration_s : float
        Simulation time covered (s).
    """

    base: Trajectory
    yaw_rad: np.ndarray
    centre_m: np.ndarray
    time_offset_s: np.ndarray
    duration_s: float
    _rot: np.ndarray = field(repr=False, default=None)

    def __post_init__(self):
        c, s = np.cos(self.yaw_rad), np.sin(self.yaw_rad)
        rot = np.zeros((self.yaw_rad.shape[0], 3, 3))
        rot[:, 0, 0], rot[:, 0, 1], rot[:, 1, 0], rot[:, 1, 1] = c, -s, s, c
        rot[:, 2, 2] = 1.0
        object.__setattr__(self, "_rot", rot)

    @property
    def batch_size(self) -> int:
        return int(self.yaw_rad.shape[0])

    @classmethod
    def create(cls, traj: Trajectory, batch: int, rng: np.random.Generator | None = None, *,
               box_m=(300.0, 300.0, 10.0), duration_s: float | None = None,
               loop: str = "pingpong", random_yaw: bool = False,
               random_position: bool = False, random_start: bool = False
               ) -> TrajectoryTarget:
        """Place ``traj`` in the map for ``batch`` runs.

        Parameters
        ----------
        traj : Trajectory
        batch : int
        rng : numpy.random.Generator, optional
            Needed when any ``random_*`` option is on.
        box_m : (float, float, float)
            Map (m), default tab:setup2.
        duration_s : float, optional
            Simulation time to cover (s); default the flight's duration. Longer times loop.
        loop : {"pingpong", "wrap"}
        random_yaw : bool
            Yaw ``U(0, 2π)`` per run (default: as recorded).
        random_position : bool
            Bounding-box centre uniform over the places where the flight (any yaw) fits in
            the map (default: the map centre).
        random_start : bool
            Start each run at a uniform time within the recorded flight (default: its
            beginning).

        Returns
        -------
        TrajectoryTarget
        """
        func = "TrajectoryTarget.create"
        check_type(traj, Trajectory, func, "traj")
        B = _check_batch(batch, func)
        if (random_yaw or random_position or random_start):
            _check_rng(rng, func)
        check_choice(loop, ("pingpong", "wrap"), func, "loop")
        box = as_float_array(box_m, func, "box_m", last=3).reshape(3)
        dur = traj.duration_s if duration_s is None else float(
            check_positive(duration_s, func, "duration_s"))
        lo, hi = traj.pos_m.min(axis=0), traj.pos_m.max(axis=0)
        c = 0.5 * (lo + hi)
        base_pos = traj.pos_m - c
        # horizontal radius about the centre: the flight fits at any yaw inside it
        rho = float(np.max(np.linalg.norm(base_pos[:, :2], axis=1)))
        half_z = 0.5 * float(hi[2] - lo[2])
        yaw = rng.uniform(0.0, 2.0 * math.pi, B) if random_yaw else np.zeros(B)
        if random_position:
            span_lo = np.array([rho, rho, half_z])
            span_hi = box - span_lo
            if np.any(span_hi < span_lo):
                raise InputError(f"The 'traj' parameter of {func} must fit in the map "
                                 f"{box.tolist()} m at any yaw (horizontal radius {rho:.3g} m, "
                                 f"height {2 * half_z:.3g} m). Got a flight too large instead.")
            centre = span_lo + rng.random((B, 3)) * (span_hi - span_lo)
        else:
            centre = np.broadcast_to(0.5 * box, (B, 3)).copy()
            ext = hi - lo
            fits_h = (2 * rho <= min(box[0], box[1])) if random_yaw else bool(
                np.all(ext[:2] <= box[:2]))
            if not (fits_h and ext[2] <= box[2]):
                raise InputError(f"The 'traj' parameter of {func} must fit in the map "
                                 f"{box.tolist()} m. Got a flight of extent "
                                 f"{np.round(ext, 2).tolist()} m instead.")
        t_off = rng.uniform(0.0, traj.duration_s, B) if random_start else np.zeros(B)
        base = Trajectory(traj.t_s - traj.t_start_s, base_pos, name=traj.name,
                          source=traj.source, meta=traj.meta)
        need = dur + float(t_off.max())
        if need > base.duration_s:
            base = base.looped(need, mode=loop)
        return cls(base, yaw, centre, t_off, dur)

    def position_at(self, t_s) -> np.ndarray:
        """Positions of the B targets at simulation time(s) ``t_s``.

        Parameters
        ----------
        t_s : float or array_like, shape (T,)
            Times in ``[0, duration_s]`` (s).

        Returns
        -------
        ndarray, shape (B, 3) for a scalar time, (T, B, 3) for an array of times.
        """
        t = as_float_array(t_s, "TrajectoryTarget.position_at", "t_s")
        if np.any(t < -1e-9) or np.any(t > self.duration_s * (1 + 1e-12) + 1e-9):
            raise InputError(f"The 't_s' parameter of TrajectoryTarget.position_at must lie in "
                             f"[0, {self.duration_s!r}]. Got {t_s!r} instead.")
        q = np.clip(t[..., None] + self.time_offset_s, 0.0, self.base.t_end_s)   # (..., B)
        p = self.base.position_at(q)                                            # (..., B, 3)
        return np.einsum("bij,...bj->...bi", self._rot, p) + self.centre_m
