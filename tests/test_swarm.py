"""Motion models (tab:setup1, tab:setup2), placement of real flights, neighbour search."""

from __future__ import annotations

import math

import numpy as np
import pytest

from trustloc.errors import ConfigError, InputError
from trustloc.mobility import (
    EscortParams,
    RandomWaypointParams,
    StalkingParams,
    TargetMotionParams,
    Trajectory,
    TrajectoryTarget,
    density_box,
    init_escort,
    init_stalkers,
    init_swarm,
    init_target,
    mean_neighbors_uniform,
    neighbors,
    neighbors_bruteforce,
    place_trajectory,
    simulate_target,
    step_escort,
    step_stalkers,
    step_swarm,
    step_target,
    take_neighbors,
    uniform_ball,
)


def _run_swarm(seed, steps=60, dt=1.0, batch=6, params=RandomWaypointParams()):
    rng = np.random.default_rng(seed)
    st = init_swarm(batch, rng, params)
    out = [st.pos_m]
    for _ in range(steps):
        st = step_swarm(st, dt, rng, params)
        out.append(st.pos_m)
    return st, np.stack(out)


# ---------------------------------------------------------------- random waypoint swarm
def test_swarm_stays_in_box_and_respects_speeds():
    p = RandomWaypointParams(box_m=(60.0, 40.0, 10.0), n_uav=30)   # small: many arrivals
    st, traj = _run_swarm(3, steps=200, dt=2.0, batch=4, params=p)
    box = np.array(p.box_m)
    assert traj.min() >= 0.0 and np.all(traj.max(axis=(0, 1, 2)) <= box)
    step = np.linalg.norm(np.diff(traj, axis=0), axis=-1)
    assert step.max() <= p.speed_max_mps * 2.0 + 1e-9
    assert np.all((st.speed_mps >= 0.3) & (st.speed_mps <= 1.7))
    assert st.legs.sum() > 100                    # destinations were reached and redrawn
    assert st.t_s == pytest.approx(400.0)


def test_swarm_moves_at_leg_speed_between_arrivals():
    rng = np.random.default_rng(0)
    st = init_swarm(3, rng)
    nxt = step_swarm(st, 1.0, rng)
    no_arrival = nxt.legs == st.legs
    moved = np.linalg.norm(nxt.pos_m - st.pos_m, axis=-1)
    np.testing.assert_allclose(moved[no_arrival], st.speed_mps[no_arrival], rtol=1e-12, atol=0)
    # and straight towards the destination
    d0 = st.dest_m - st.pos_m
    cos = np.sum(d0 * (nxt.pos_m - st.pos_m), -1) / np.linalg.norm(d0, axis=-1) / moved
    np.testing.assert_allclose(cos[no_arrival], 1.0, rtol=0, atol=1e-9)


def test_swarm_reproducible_and_pure():
    a, ta = _run_swarm(11)
    b, tb = _run_swarm(11)
    c, tc = _run_swarm(12)
    np.testing.assert_array_equal(ta, tb)
    assert not np.allclose(ta[-1], tc[-1])
    rng = np.random.default_rng(1)
    st = init_swarm(2, rng)
    before = st.pos_m.copy()
    step_swarm(st, 5.0, rng)
    np.testing.assert_array_equal(st.pos_m, before)


def test_swarm_warmup_and_pause():
    rng = np.random.default_rng(2)
    p = RandomWaypointParams(box_m=(50.0, 50.0, 10.0), n_uav=20, pause_s=3.0)
    st = init_swarm(2, rng, p, warmup_s=200.0)
    assert st.t_s == 0.0 and st.legs.sum() > 0
    st2 = step_swarm(st, 0.5, rng, p)
    hovering = st.pause_left_s >= 0.5
    np.testing.assert_array_equal(st2.pos_m[hovering], st.pos_m[hovering])
    with pytest.raises(ConfigError, match="speed_max_mps"):
        RandomWaypointParams(speed_min_mps=2.0, speed_max_mps=1.0)
    with pytest.raises(InputError, match="dt_s"):
        step_swarm(st, 0.0, rng, p)


# ---------------------------------------------------------------- target (tab:setup1)
def test_target_speed_range_and_periodic_redraws():
    p = TargetMotionParams(speed_period_s=5.0)
    rng = np.random.default_rng(4)
    t, pos, speed = simulate_target(50, 1.0, 200, rng, p)
    assert pos.shape == (51, 200, 3) and speed.shape == (50, 200)
    assert speed.min() >= 0.6 and speed.max() <= 3.4
    # without a box the displacement per step equals the speed used in that step
    np.testing.assert_allclose(np.linalg.norm(np.diff(pos, axis=0), axis=-1), speed,
                               rtol=1e-12, atol=0)
    changes = np.any(np.diff(speed, axis=0) != 0, axis=1)
    np.testing.assert_array_equal(np.flatnonzero(changes) + 1, [5, 10, 15, 20, 25, 30, 35,
                                                                40, 45])
    # speeds over all periods are U(0.6, 3.4): mean 2.0, std 2.8/sqrt(12)
    per = speed[::5].ravel()
    assert abs(per.mean() - 2.0) < 4 * (2.8 / math.sqrt(12)) / math.sqrt(per.size)
    np.testing.assert_allclose(pos[:, :, 2], 0.0, rtol=0, atol=0)   # level flight


def test_target_heading_modes():
    rng = np.random.default_rng(5)
    p = TargetMotionParams(speed_period_s=4.0, heading_mode="per_period")
    st = init_target(50, rng, p)
    hs = []
    for _ in range(8):
        st = step_target(st, 1.0, rng, p)
        hs.append(st.heading_rad)
    hs = np.array(hs)
    np.testing.assert_array_equal(hs[0], hs[2])           # straight within a period
    assert np.all(hs[3] != hs[4])                          # redrawn at t = 4 s
    ps = TargetMotionParams(turn_std_rad_per_sqrt_s=0.3)
    st = init_target(2000, rng, ps)
    st2 = step_target(st, 0.25, rng, ps)
    dpsi = np.angle(np.exp(1j * (st2.heading_rad - st.heading_rad)))
    assert np.std(dpsi) == pytest.approx(0.3 * 0.5, rel=0.1)


def test_target_in_box_reflects():
    p = TargetMotionParams(box_m=(20.0, 20.0, 10.0), pitch_max_rad=0.5, speed_period_s=3.0)
    rng = np.random.default_rng(6)
    t, pos, _ = simulate_target(300, 1.0, 20, rng, p)
    assert pos.min() >= 0.0
    assert np.all(pos.max(axis=(0, 1)) <= [20.0, 20.0, 10.0])
    np.testing.assert_allclose(pos[0], np.broadcast_to([10, 10, 5], (20, 3)), rtol=0, atol=0)


def test_target_reproducible():
    a = simulate_target(20, 0.5, 5, np.random.default_rng(9))[1]
    b = simulate_target(20, 0.5, 5, np.random.default_rng(9))[1]
    np.testing.assert_array_equal(a, b)
    with pytest.raises(InputError, match="rng"):
        init_target(3, 42)


# ---------------------------------------------------------------- escorts and stalkers
def test_uniform_ball_is_uniform_in_volume():
    rng = np.random.default_rng(7)
    x = uniform_ball((40000,), rng, 50.0, 1.0)
    r = np.linalg.norm(x, axis=-1)
    assert r.min() >= 1.0 and r.max() <= 50.0
    # P(r <= R/2) = ((R/2)^3 - 1) / (R^3 - 1) for a uniform shell
    expect = (25.0 ** 3 - 1) / (50.0 ** 3 - 1)
    assert np.mean(r <= 25.0) == pytest.approx(expect, abs=4 * math.sqrt(expect / 40000))
    np.testing.assert_allclose(x.mean(0), 0.0, rtol=0, atol=1.0)


def test_escort_follows_target_within_shell():
    rng = np.random.default_rng(8)
    p = EscortParams(radius_m=30.0, inner_radius_m=2.0, jitter_std_mps=2.0)
    e = init_escort(5, 12, rng, p)
    tgt = init_target(5, rng)
    for _ in range(100):
        tgt = step_target(tgt, 0.5, rng)
        e2 = step_escort(e, 0.5, rng, p)
        assert not np.shares_memory(e2.offset_m, e.offset_m)
        e = e2
        r = np.linalg.norm(e.positions(tgt.pos_m) - tgt.pos_m[:, None], axis=-1)
        assert r.min() >= 2.0 - 1e-9 and r.max() <= 30.0 + 1e-9
    jit = np.linalg.norm(step_escort(e, 0.01, rng, p).offset_m - e.offset_m, axis=-1)
    assert jit.mean() < 1.0
    with pytest.raises(ConfigError, match="inner_radius_m"):
        EscortParams(radius_m=5.0, inner_radius_m=6.0)


def test_stalkers_keep_standoff_and_speed_cap():
    rng = np.random.default_rng(10)
    p = StalkingParams(standoff_m=15.0, speed_max_mps=4.0, aim_noise_std_m=0.0)
    victim = np.array([[0.0, 0.0, 5.0], [100.0, 100.0, 5.0]])
    s = init_stalkers(victim, 4, rng, p, start_pos_m=np.zeros((2, 4, 3)))
    for _ in range(60):
        victim = victim + [1.0, 0.5, 0.0]
        s2 = step_stalkers(s, victim, 1.0, rng, p)
        assert np.linalg.norm(s2.pos_m - s.pos_m, axis=-1).max() <= 4.0 + 1e-9
        s = s2
    d = np.linalg.norm(s.pos_m - victim[:, None], axis=-1)
    np.testing.assert_allclose(d, 15.0, rtol=0, atol=1e-6)
    np.testing.assert_allclose(s.pos_m[..., 2], 5.0, rtol=0, atol=1e-9)   # horizontal


# ---------------------------------------------------------------- real flights in the map
def _flight():
    t = np.linspace(0.0, 10.0, 101)
    return Trajectory(t, np.stack([3 * np.cos(t), 2 * np.sin(t), 1 + 0.1 * t], axis=1),
                      name="ellipse")


def test_trajectory_target_centred_matches_place_trajectory():
    tr = _flight()
    tt = TrajectoryTarget.create(tr, 3, duration_s=25.0)
    placed = place_trajectory(tr, duration_s=25.0)
    q = np.array([0.0, 3.3, 12.0, 25.0])
    np.testing.assert_allclose(tt.position_at(q), np.repeat(placed.position_at(q)[:, None], 3, 1),
                               rtol=0, atol=1e-9)
    assert tt.position_at(1.0).shape == (3, 3)
    with pytest.raises(InputError, match="t_s"):
        tt.position_at(26.0)


def test_trajectory_target_random_placements_fit_and_differ():
    tr = _flight()
    rng = np.random.default_rng(12)
    tt = TrajectoryTarget.create(tr, 64, rng, box_m=(40.0, 30.0, 10.0), duration_s=40.0,
                                 random_yaw=True, random_position=True, random_start=True)
    p = tt.position_at(np.linspace(0, 40.0, 81))
    assert p.shape == (81, 64, 3)
    assert p.min() >= -1e-9 and np.all(p.max(axis=(0, 1)) <= [40.0, 30.0, 10.0 + 1e-9])
    assert np.ptp(tt.yaw_rad) > 1.0 and np.ptp(tt.time_offset_s) > 1.0
    # each run is the flight rotated and shifted: distances between times are preserved
    d_run = np.linalg.norm(p[10] - p[0], axis=-1)
    d_ref = np.linalg.norm(tt.base.position_at(tt.time_offset_s + 5.0)
                           - tt.base.position_at(tt.time_offset_s), axis=-1)
    np.testing.assert_allclose(d_run, d_ref, rtol=1e-9, atol=1e-9)
    with pytest.raises(InputError, match="fit"):
        TrajectoryTarget.create(tr, 2, rng, box_m=(4.0, 4.0, 10.0), random_position=True)
    with pytest.raises(InputError, match="fit"):
        place_trajectory(tr, box_m=(5.0, 5.0, 10.0))


# ---------------------------------------------------------------- neighbours
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_neighbors_equal_bruteforce(seed):
    rng = np.random.default_rng(seed)
    anchors = rng.random((400, 3)) * [200.0, 200.0, 10.0]
    queries = rng.random((120, 3)) * [200.0, 200.0, 10.0]
    for kw in ({}, {"max_neighbors": 4}):
        got = neighbors(queries, anchors, 30.0, **kw)
        ref = neighbors_bruteforce(queries, anchors, 30.0, **kw)
        np.testing.assert_array_equal(got[0], ref[0])
        np.testing.assert_array_equal(got[1], ref[1])
        np.testing.assert_allclose(got[2], ref[2], rtol=1e-12, atol=1e-12)
    got = neighbors(anchors, anchors, 30.0, exclude_self=True)
    ref = neighbors_bruteforce(anchors, anchors, 30.0, exclude_self=True)
    np.testing.assert_array_equal(got[0], ref[0])
    assert not np.any(got[0] == np.arange(400)[:, None])
    assert np.all(np.diff(np.where(got[1], got[2], 1e300), axis=1) >= 0)   # nearest first


def _bruteforce_naive(q, a, r, exclude_self):
    """Plain-Python reference: the sorted neighbour set of every query."""
    out = []
    for i in range(len(q)):
        s = [j for j in range(len(a)) if np.linalg.norm(q[i] - a[j]) <= r
             and not (exclude_self and i == j)]
        out.append(sorted(s))
    return out


def test_neighbors_batched_and_naive_reference():
    rng = np.random.default_rng(3)
    pts = rng.random((5, 60, 3)) * [80.0, 80.0, 10.0]
    idx, mask, dist = neighbors(pts, pts, 20.0, exclude_self=True)
    assert idx.shape[:2] == (5, 60)
    for b in range(5):
        ref = _bruteforce_naive(pts[b], pts[b], 20.0, True)
        got = [sorted(row[m].tolist()) for row, m in zip(idx[b], mask[b])]
        assert got == ref
        d = np.linalg.norm(pts[b][:, None] - pts[b][np.where(mask[b], idx[b], 0)], axis=-1)
        np.testing.assert_allclose(dist[b][mask[b]], d[mask[b]], rtol=0, atol=1e-12)
    assert np.all(idx[~mask] == -1) and np.all(np.isinf(dist[~mask]))
    g = take_neighbors(pts, idx, fill=np.nan)
    assert g.shape == idx.shape + (3,)
    np.testing.assert_allclose(g[mask], pts[np.nonzero(mask)[0], idx[mask]], rtol=0, atol=0)
    assert np.all(np.isnan(g[~mask]))


def test_neighbors_edge_cases_and_errors():
    p = np.array([[0.0, 0, 0], [50.0, 0, 0], [50.0 + 1e-9, 0, 0]])
    idx, mask, d = neighbors(p[:1], p, 50.0)
    assert idx.tolist() == [[0, 1]]                     # distance exactly the radius counts
    idx, mask, d = neighbors(np.zeros((2, 3)), np.zeros((0, 3)), 10.0)
    assert idx.shape == (2, 0)
    with pytest.raises(InputError, match="exclude_self"):
        neighbors(p[:2], p, 10.0, exclude_self=True)
    with pytest.raises(InputError, match="radius_m"):
        neighbors(p, p, -1.0)
    with pytest.raises(InputError, match="anchor_pos_m"):
        neighbors(np.zeros((2, 4, 3)), np.zeros((3, 4, 3)))


def test_density_box_and_mean_neighbors():
    assert density_box(100) == (300.0, 300.0, 10.0)
    lx, ly, lz = density_box(100_000)
    assert lz == 10.0
    assert 100_000 / (lx * ly * lz) == pytest.approx(100 / (300 * 300 * 10), rel=1e-12)
    # the interior formula against a simulation in a map large enough to ignore its edges
    rng = np.random.default_rng(4)
    n = 20_000
    box = np.array(density_box(n))
    pts = rng.random((n, 3)) * box
    inner = np.all((pts[:, :2] > 50.0) & (pts[:, :2] < box[:2] - 50.0), axis=1)
    _, mask, _ = neighbors(pts[inner], pts, 50.0)
    counts = mask.sum(1) - 1                              # the query itself is an anchor
    assert counts.mean() == pytest.approx(mean_neighbors_uniform(n, box), rel=0.03)
    assert mean_neighbors_uniform(100) == pytest.approx(8.58, abs=0.01)


def test_shape_mismatches_are_input_errors_naming_the_parameter():
    # these used to escape as NumPy's broadcasting ValueError / a float() ValueError
    rng = np.random.default_rng(11)
    with pytest.raises(InputError, match="'start_m' parameter of init_target"):
        init_target(3, rng, start_m=np.zeros((2, 3)))
    st = init_target(3, rng, start_m=np.arange(9.0).reshape(3, 3))   # (B, 3) still fine
    np.testing.assert_array_equal(st.pos_m, np.arange(9.0).reshape(3, 3))
    e = init_escort(2, 4, rng)
    with pytest.raises(InputError, match="'target_pos_m' parameter of EscortState.positions"):
        e.positions(np.zeros((3, 3)))
    np.testing.assert_array_equal(e.positions(np.ones(3)), 1.0 + e.offset_m)
    tr = Trajectory(np.arange(5.0), np.c_[np.arange(5.0), np.zeros(5), np.zeros(5)])
    tt = TrajectoryTarget.create(tr, 2)
    with pytest.raises(InputError, match="'t_s' parameter of TrajectoryTarget.position_at"):
        tt.position_at("soon")
    with pytest.raises(InputError, match="'t_s' parameter of TrajectoryTarget.position_at"):
        tt.position_at(np.nan)
