"""Mobility: recorded flights, motion models of the simulations, neighbour search.

* :mod:`~trustloc.mobility.trajectories` — :class:`Trajectory`, :func:`load_trajectory`
  (TUM, EuRoC, rostopic CSV, generic delimited files), resampling with gap policies.
* :mod:`~trustloc.mobility.swarm` — the moving target of ``tab:setup1``, the random-waypoint
  anchor swarm of ``tab:setup2`` (uniform or stationary start), escorts (anchors in a sphere
  around the target), stalkers, :class:`TrajectoryTarget` (a real flight placed in the map),
  random flight windows and synthetic heading legs. The simulations (:mod:`trustloc.sim`)
  take all their motion from here.
* :mod:`~trustloc.mobility.neighbors` — fixed-radius neighbour search (a compiled cell
  grid, a k-d tree for very sparse maps), padded ``(Q, K)`` outputs or compressed rows
  (:func:`neighbor_lists`), and :func:`density_box` for swarms of any size.
"""

from __future__ import annotations

from .neighbors import (
                        REFERENCE_DENSITY,
                        density_box,
                        mean_neighbors_uniform,
                        neighbor_lists,
                        neighbors,
                        neighbors_bruteforce,
                        take_neighbors,
)
from .swarm import (
                        EscortParams,
                        EscortState,
                        RandomWaypointParams,
                        StalkerState,
                        StalkingParams,
                        SwarmState,
                        TargetMotionParams,
                        TargetState,
                        TrajectoryTarget,
                        flight_windows,
                        heading_legs,
                        init_escort,
                        init_stalkers,
                        init_swarm,
                        init_swarm_stationary,
                        init_target,
                        place_trajectory,
                        simulate_stalkers,
                        simulate_swarm,
                        simulate_target,
                        stationary_waypoints,
                        step_escort,
                        step_stalkers,
                        step_swarm,
                        step_target,
                        uniform_ball,
)
from .trajectories import FORMATS, GAP_POLICIES, TIME_UNITS, Trajectory, load_trajectory

__all__ = [
    "Trajectory", "load_trajectory", "FORMATS", "GAP_POLICIES", "TIME_UNITS",
    "neighbors", "neighbor_lists", "neighbors_bruteforce", "take_neighbors", "density_box",
    "mean_neighbors_uniform", "REFERENCE_DENSITY",
    "TargetMotionParams", "TargetState", "init_target", "step_target", "simulate_target",
    "RandomWaypointParams", "SwarmState", "init_swarm", "step_swarm",
    "stationary_waypoints", "init_swarm_stationary", "simulate_swarm",
    "EscortParams", "EscortState", "init_escort", "step_escort",
    "StalkingParams", "StalkerState", "init_stalkers", "step_stalkers", "simulate_stalkers",
    "TrajectoryTarget", "place_trajectory", "flight_windows", "heading_legs", "uniform_ball",
]
