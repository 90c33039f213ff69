"""Motion functions the simulations share (trustloc.mobility.motion): flight windows, heading
legs, whole-run swarm and stalker roll-outs."""

import numpy as np
import pytest

from trustloc.mobility.motion import (
    RandomWaypointParams,
    StalkingParams,
    flight_windows,
    heading_legs,
    init_stalkers,
    init_swarm,
    init_swarm_stationary,
    simulate_stalkers,
    simulate_swarm,
    simulate_target,
    step_stalkers,
    step_swarm,
)


def test_flight_windows_are_rigid_placements(rng):
    t = np.linspace(0, 20, 201)
    flight = np.stack([np.cos(t), np.sin(2 * t), 0.1 * t], axis=1) * 5.0
    start = rng.uniform(50, 100, (4, 3))
    seg = flight_windows(flight, 30, start, rng)
    assert seg.shape == (30, 4, 3)
    np.testing.assert_allclose(seg[0], start, atol=1e-12)
    # a rotation about the vertical: step lengths and height changes are those of a window
    steps = np.linalg.norm(np.diff(seg, axis=0), axis=-1)                  # (29, 4)
    ref = np.linalg.norm(np.diff(flight, axis=0), axis=-1)
    for b in range(4):
        assert any(np.allclose(steps[:, b], ref[j:j + 29], rtol=1e-9)
                   for j in range(ref.shape[0] - 28))
    assert flight_windows(flight[:10], 30, start, rng) is None
    clipped = flight_windows(flight, 30, start, rng, z_range_m=(0.0, 51.0))
    assert clipped[..., 2].max() <= 51.0


def test_heading_legs_speed_and_legs(rng):
    start = np.zeros((3, 3))
    pos = heading_legs(40, 0.5, start, (0.3, 1.7), rng, leg_s=5.0, vz_max_mps=0.1)
    v = np.diff(pos, axis=0) / 0.5
    h = np.linalg.norm(v[..., :2], axis=-1)
    assert np.all((h >= 0.3 - 1e-12) & (h <= 1.7 + 1e-12))
    assert np.all(np.abs(v[..., 2]) <= 0.1 + 1e-12)
    # constant velocity within a 10-step leg, new heading at the next
    np.testing.assert_allclose(v[:9], np.broadcast_to(v[0], v[:9].shape), rtol=1e-9, atol=1e-12)
    box = (5.0, 5.0, 1.0)
    assert np.all(heading_legs(40, 0.5, start, (0.3, 1.7), rng, box_m=box) <= np.array(box))


def test_roll_outs_equal_the_step_loops():
    prm = RandomWaypointParams(box_m=(100.0, 100.0, 10.0), n_uav=7)
    for stationary, init in ((True, init_swarm_stationary), (False, init_swarm)):
        r1, r2 = np.random.default_rng(3), np.random.default_rng(3)
        pos = simulate_swarm(6, 0.5, 2, r1, prm, stationary=stationary)
        st = init(2, r2, prm)
        for t in range(6):
            np.testing.assert_array_equal(pos[t], st.pos_m)
            st = step_swarm(st, 0.5, r2, prm)
        assert r1.random() == r2.random()
    victim = np.cumsum(np.ones((5, 2, 3)), axis=0)
    r1, r2 = np.random.default_rng(4), np.random.default_rng(4)
    sp = StalkingParams()
    out = simulate_stalkers(victim, 3, 0.1, r1, sp)
    st = init_stalkers(victim[0], 3, r2, sp)
    np.testing.assert_array_equal(out[0], st.pos_m)
    for t in range(1, 5):
        st = step_stalkers(st, victim[t], 0.1, r2, sp)
        np.testing.assert_array_equal(out[t], st.pos_m)
    assert np.all(simulate_stalkers(victim, 3, 0.1, r1, sp, box_m=(3, 3, 3)) <= 3.0)


def test_stationary_start_is_denser_in_the_middle():
    prm = RandomWaypointParams(box_m=(300.0, 300.0, 10.0), n_uav=500)
    st = init_swarm_stationary(4, np.random.default_rng(0), prm)
    x = st.pos_m[..., 0].ravel()
    mid = np.mean(np.abs(x - 150.0) < 50.0)       # a third of the width
    assert mid > 0.40                               # uniform: 1/3; stationary law: ~0.48
    assert np.all((st.pos_m >= 0) & (st.pos_m <= np.array(prm.box_m)))


def test_simulate_target_zero_steps(rng):
    t, pos, speed = simulate_target(0, 0.1, 3, rng)
    assert t.shape == (1,) and pos.shape == (1, 3, 3) and speed.shape == (0, 3)
    with pytest.raises(Exception, match="n_steps"):
        simulate_target(-1, 0.1, 3, rng)
