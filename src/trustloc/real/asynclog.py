"""Asynchronous ranging logs simulated along recorded flights (the study of docs/real-data.md).

A two-way-ranging (TWR) tag measures one anchor at a time: :func:`simulate_async_log` walks
a flight (EuRoC, UZH-FPV ground truth, ...) and emits one range per slot of an
:class:`AsyncSchedule` — round robin over the anchors or a random anchor per slot, at
``rate_hz`` ranges per second in total, each slot jittered by up to a fifth of its length —
with

* random drops (``drop``: the share of slots with no range);
* a per-anchor range bias drawn uniformly in ``bias_m`` (m);
* Gaussian noise ``sigma_m``;
* NLOS outliers: a share ``nlos_share`` of the ranges is longer by a uniform draw in
  ``nlos_m`` (m).

The anchors sit on the corners and faces of the flight's bounding box grown by
``margin_m`` (:func:`anchor_layout`), alternating in height so that no four are coplanar.
``time_scale`` stretches the flight's time (4: a quarter of its speed), to bring a racing
flight into the speed range of the study. The returned log is a
:class:`~trustloc.io.log.MeasurementLog` like a reader's; the truth is the flight sampled
where it is needed (:class:`~trustloc.mobility.trajectories.Trajectory`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validate import check_choice
from ..errors import bad_param
from ..io.log import _finish, _new_report

__all__ = ["AsyncSchedule", "anchor_layout", "simulate_async_log"]


@dataclass(frozen=True)
class AsyncSchedule:
    """One asynchronous ranging schedule (see the module docstring)."""

    name: str
    n_anchors: int = 6
    rate_hz: float = 10.0
    order: str = "round-robin"
    drop: float = 0.1
    nlos_share: float = 0.1
    nlos_m: tuple = (0.5, 3.0)
    bias_m: tuple = (0.1, 0.3)
    sigma_m: float = 0.1
    margin_m: float = 1.0
    time_scale: float = 1.0

    def __post_init__(self):
        check_choice(self.order, ("round-robin", "random"), "AsyncSchedule", "order")
        if not 4 <= self.n_anchors <= 12:
            raise bad_param("AsyncSchedule", "n_anchors", "4 to 12", self.n_anchors)
        if not self.rate_hz > 0:
            raise bad_param("AsyncSchedule", "rate_hz", "a positive rate", self.rate_hz)
        for k in ("drop", "nlos_share"):
            if not 0 <= getattr(self, k) < 1:
                raise bad_param("AsyncSchedule", k, "a share in [0, 1)", getattr(self, k))


def anchor_layout(pos_m, n: int, margin_m: float = 1.0) -> np.ndarray:
    """``n`` (4–12) anchor positions on the grown bounding box of a flight's positions."""
    p = np.asarray(pos_m, float)
    lo, hi = p.min(axis=0) - margin_m, p.max(axis=0) + margin_m
    mid = (lo + hi) / 2
    c = [(0, 0, 0), (1, 1, 0), (1, 0, 1), (0, 1, 1), (1, 0, 0), (0, 1, 0), (0, 0, 1),
         (1, 1, 1)]
    pts = [lo + (hi - lo) * np.array(k, float) for k in c]
    faces = [(lo[0], mid[1], lo[2] + 0.75 * (hi[2] - lo[2])),
             (hi[0], mid[1], lo[2] + 0.25 * (hi[2] - lo[2])),
             (mid[0], lo[1], lo[2] + 0.25 * (hi[2] - lo[2])),
             (mid[0], hi[1], lo[2] + 0.75 * (hi[2] - lo[2]))]
    pts += [np.array(f, float) for f in faces]
    return np.array(pts[:n])


def simulate_async_log(trajectory, schedule: AsyncSchedule, rng) -> tuple:
    """An asynchronous ranging log along ``trajectory`` (a ``Trajectory``).

    Returns
    -------
    log : MeasurementLog  (target ``tag``, anchors ``A0``… with their broadcast positions)
    truth : (t_s, pos_m)  the flight on the log's clock (stretched by ``time_scale``)
    info : dict  the anchor positions and drawn biases
    """
    s = schedule
    t_f = (np.asarray(trajectory.t_s, float) - float(trajectory.t_s[0])) * s.time_scale
    p_f = np.asarray(trajectory.pos_m, float)
    anchors = anchor_layout(p_f, s.n_anchors, s.margin_m)
    bias = rng.uniform(s.bias_m[0], s.bias_m[1], s.n_anchors)
    slot = 1.0 / s.rate_hz
    n = int(np.floor(t_f[-1] / slot))
    t = np.arange(n) * slot + rng.uniform(0.0, 0.2 * slot, n)
    t = t[t <= t_f[-1]]
    n = t.size
    if s.order == "round-robin":
        k = np.arange(n) % s.n_anchors
    else:
        k = rng.integers(0, s.n_anchors, n)
    keep = rng.random(n) >= s.drop
    t, k = t[keep], k[keep]
    pos = np.column_stack([np.interp(t, t_f, p_f[:, j]) for j in range(3)])
    d = np.linalg.norm(pos - anchors[k], axis=1)
    r = d + bias[k] + rng.normal(0.0, s.sigma_m, t.size)
    nlos = rng.random(t.size) < s.nlos_share
    r[nlos] += rng.uniform(s.nlos_m[0], s.nlos_m[1], int(nlos.sum()))
    m = t.size
    rep = _new_report()
    rep["rows_read"] = m
    log = _finish(t, np.full(m, "tag").astype(str),
                  np.array([f"A{j}" for j in k]).astype(str), anchors[k].copy(), r,
                  np.full(m, np.nan), np.full(m, np.nan), None, rep, f"simulated:{s.name}")
    info = {"anchors_m": anchors.tolist(), "bias_m": bias.tolist(),
            "nlos_ranges": int(nlos.sum()), "ranges": int(m)}
    return log, (t_f, p_f), info

