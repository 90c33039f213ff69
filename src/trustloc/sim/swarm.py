"""Whole-swarm self-localisation: every UAV localises itself from its neighbours.

One time step of a swarm in which every UAV is both a target and an anchor (Sec. I: a UAV
hears the position broadcasts of the UAVs within 50 m, 3GPP Rel-17): find each UAV's
neighbours, draw the broadcast positions p° (``eq:PosErr2``) and the RSSI ranges d°
(``eq:pathloss``) on the real links, then solve every UAV at once with
``estimate(method="gn")`` or advance a MAGD tracker by one step (Sec. IV).

This is the library function behind ``trustloc bench --only swarm`` and the soak run.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np

from .._validate import as_float_array, check_positive
from ..errors import bad_param
from ..estimators import estimate
from ..estimators.magd import magd_init, magd_step
from ..mobility.neighbors import neighbors, take_neighbors
from ..models.position import DEFAULT_POSITION, PositionErrorModel
from ..models.ranging import DEFAULT_RANGING, RangingModel, measure_range
from ..types import Links

__all__ = ["SwarmFix", "localize_swarm"]

SOLVERS = ("gn", "magd")


class SwarmFix(NamedTuple):
    """Result of :func:`localize_swarm` (unpacks as ``estimate, state, n_links``).

    Attributes
    ----------
    estimate : Estimate
        One position estimate per UAV, with statuses (a UAV with fewer than four
        neighbours or a degenerate neighbourhood gets a status, not a position).
    state : MAGDState or None
        The tracker state after the step (``solver="magd"``), else None.
    n_links : int
        Number of directed neighbour links (sum of the neighbour counts).
    """

    estimate: object
    state: object
    n_links: int


def localize_swarm(pos_m, rng: np.random.Generator, *, solver: str = "gn", state=None,
                   radius_m: float = 50.0, position_model: PositionErrorModel = DEFAULT_POSITION,
                   ranging_model: RangingModel = DEFAULT_RANGING,
                   timings: dict | None = None) -> SwarmFix:
    """One swarm time step: every UAV localises itself from its neighbours.

    Parameters
    ----------
    pos_m : array_like, shape (n, 3)
        True positions of the n UAVs (m).
    rng : numpy.random.Generator
        Source of the broadcast-position errors and the RSSI noise.
    solver : {"gn", "magd"}
        ``estimate(method="gn")`` on the padded neighbour links, or one ``magd_step`` from
        ``state``.
    state : MAGDState, optional
        Tracker state for ``solver="magd"`` (a fresh one, ``magd_init(n)``, when omitted).
    radius_m : float
        Communication range (m); default 50 m (Sec. I).
    position_model : PositionErrorModel
        Draws each UAV's σ_p and its broadcast position p° (``eq:PosErr2``).
    ranging_model : RangingModel
        RSSI ranging model of the links (``eq:pathloss``).
    timings : dict, optional
        Filled with the seconds spent in ``neighbors`` (search), ``links`` (broadcast
        positions, ranges, padded link arrays) and ``solve``.

    Returns
    -------
    SwarmFix
        ``(estimate, state, n_links)``.
    """
    func = "localize_swarm"
    if solver not in SOLVERS:
        raise bad_param(func, "solver", f"one of {SOLVERS}", repr(solver))
    pos = as_float_array(pos_m, func, "pos_m", ndim_min=2, last=3)
    if pos.ndim != 2:
        raise bad_param(func, "pos_m", "an array of shape (n, 3)", f"shape {pos.shape}")
    check_positive(radius_m, func, "radius_m")
    t = timings if timings is not None else {}
    t0 = time.perf_counter()
    idx, mask, dist = neighbors(pos, pos, radius_m, exclude_self=True)
    t1 = time.perf_counter()
    n = pos.shape[0]
    sigma_p = position_model.sample_sigma((n,), rng)
    broadcast = position_model.perturb(pos, sigma_p, rng)       # each UAV's own p°
    anchors = take_neighbors(broadcast, idx)                    # (n, K, 3)
    # RSSI ranges on the real links only (the padded slots are about half of n x K)
    ranges = np.zeros(mask.shape)
    ranges[mask] = measure_range(dist[mask], rng, ranging_model)
    t2 = time.perf_counter()
    new_state = None
    if solver == "gn":
        est = estimate(anchors, ranges, method="gn", mask=mask)
    else:
        links = Links.create(anchors, ranges, take_neighbors(sigma_p, idx), mask, idx)
        if state is None:
            state = magd_init(n)
        est, new_state = magd_step(state, links)
    t3 = time.perf_counter()
    t["neighbors"] = t1 - t0
    t["links"] = t2 - t1
    t["solve"] = t3 - t2
    return SwarmFix(est, new_state, int(mask.sum()))
