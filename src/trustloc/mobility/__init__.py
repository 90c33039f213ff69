"""Mobility: recorded flights, motion models of the simulations, neighbour search.

* :mod:`~trustloc.mobility.trajectories` — :class:`Trajectory`, :func:`load_trajectory`
  (TUM, EuRoC, rostopic CSV, generic delimited files), resampling with gap policies.
* :mod:`~trustloc.mobility.motion` — the moving target of ``tab:setup1``, the random-waypoint
  anchor swarm of ``tab:setup2`` (uniform or stationary start), escorts (anchors in a sphere
  around the target), stalkers, :class:`TrajectoryTarget` (a real flight placed in the map),
  random flight windows and synthetic heading legs. The simulations (:mod:`trustloc.sim`)
  take all their motion from here.
* :mod:`~trustloc.mobility.neighbors` — fixed-radius neighbour search (a compiled cell
  grid, a k-d tree for very sparse maps), padded ``(Q, K)`` outputs or compressed rows
  (:func:`neighbor_lists`), and :func:`density_box` for swarms of any size.
"""

from __future__ import annotations

from .motion import *  # noqa: F403
from .motion import __all__ as _SWARM_ALL

# every public name of neighbors and swarm is re-exported: their __all__ is the one list
from .neighbors import *  # noqa: F403
from .neighbors import __all__ as _NEIGHBORS_ALL
from .trajectories import FORMATS, GAP_POLICIES, TIME_UNITS, Trajectory, load_trajectory

__all__ = [
    "Trajectory", "load_trajectory", "FORMATS", "GAP_POLICIES", "TIME_UNITS",
    *_NEIGHBORS_ALL, *_SWARM_ALL,
]
