"""MAGD and the fixed-step GD tracker (trustloc.estimators.magd)."""

from dataclasses import fields

import numpy as np
import pytest
from _oracles import oracle_kernels

from trustloc.errors import ConfigError, InputError
from trustloc.estimators.magd import (
    GDTrackerParams,
    MAGDParams,
    MAGDState,
    gd_tracker_step,
    magd_init,
    magd_step,
)
from trustloc.types import Links, Status


def _links(rng, B=6, N=10, noise=0.0, truth=None, mask_p=0.0):
    anchors = rng.uniform(-40, 40, (B, N, 3))
    truth = rng.normal(0, 5, (B, 3)) if truth is None else truth
    d = np.linalg.norm(anchors - truth[:, None], axis=-1)
    r = np.abs(d + noise * rng.standard_normal(d.shape))
    mask = rng.random((B, N)) >= mask_p
    mask[:, :4] = True
    return Links.create(anchors, r, np.full((B, N), 0.5), mask), truth


def _state_equal(a: MAGDState, b: MAGDState, *, exact=True):
    for f in fields(MAGDState):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if exact or x.dtype.kind in "biu":
            np.testing.assert_array_equal(x, y, err_msg=f.name)
        else:
            np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12, err_msg=f.name)


def test_zero_noise_static_target_converges(rng):
    links, truth = _links(rng, B=8, N=12)
    state = magd_init(8)
    for _ in range(15):
        est, state = magd_step(state, links, MAGDParams())
    err = np.linalg.norm(est.position_m - truth, axis=1)
    assert np.all(est.usable)
    # every step restarts at α_t >= ε_min = 5 m and halves on overshoot: with K = 30 the
    # precision is a few mm; more iterations reach numerical precision
    assert err.max() < 1e-2
    p = MAGDParams(max_iter=200)
    state = magd_init(8)
    for _ in range(3):
        est, state = magd_step(state, links, p)
    assert np.linalg.norm(est.position_m - truth, axis=1).max() < 1e-6


@pytest.mark.parametrize("init", ["centroid", "first_anchor", "nearest_anchor", "ls"])
def test_zero_noise_converges_from_every_start(rng, init):
    links, truth = _links(rng, B=4, N=9)
    state = magd_init(4, params=MAGDParams(init=init))
    for _ in range(10):
        est, state = magd_step(state, links, MAGDParams(init=init))
    assert np.linalg.norm(est.position_m - truth, axis=1).max() < 1e-2


def test_l1_gradient_exact_at_zero_noise_and_robust_to_one_outlier(rng):
    # zero noise: both gradients find the truth; one range 80 m too long: the L1 direction
    # (eq:optimize's loss) stays much closer to the truth than the residual-weighted L2 one
    links, truth = _links(rng, B=6, N=12)
    for grad in ("l1", "l2"):
        state = magd_init(6)
        for _ in range(15):
            est, state = magd_step(state, links, MAGDParams(gradient=grad, max_iter=60))
        assert np.linalg.norm(est.position_m - truth, axis=1).max() < 1e-2, grad
    r = links.range_m.copy()
    r[:, 0] += 80.0
    bad = Links.create(links.anchor_pos_m, r, links.sigma_p_m, links.mask)
    err = {}
    for grad in ("l1", "l2"):
        state = magd_init(6)
        for _ in range(15):
            est, state = magd_step(state, bad, MAGDParams(gradient=grad, max_iter=60))
        err[grad] = np.linalg.norm(est.position_m - truth, axis=1)
    assert np.median(err["l1"]) < 0.5 * np.median(err["l2"])


def test_fixed_step_tracker_converges_and_keeps_alpha(rng):
    links, truth = _links(rng, B=5, N=10)
    p = GDTrackerParams(alpha0=1.5)
    state = magd_init(5)
    for _ in range(10):
        est, state = gd_tracker_step(state, links, p)
    assert np.linalg.norm(est.position_m - truth, axis=1).max() < 0.2
    np.testing.assert_array_equal(state.alpha, 1.5)
    p = GDTrackerParams(alpha0=1.5, max_iter=200)
    for _ in range(3):
        est, state = gd_tracker_step(state, links, p)
    assert np.linalg.norm(est.position_m - truth, axis=1).max() < 1e-3
    assert est.method == "gd_fixed"


@pytest.mark.parametrize("kw", [
    {}, {"loss": "signed"}, {"loss": "mean_sq"}, {"step_per_anchor": True},
    {"carry_inner_rate": True}, {"init": "ls"}, {"init": "centroid"}, {"window": 2},
    {"alpha_max": 50.0, "momentum": 0.3}, {"gradient": "l1"},
    {"gradient": "l1", "loss": "signed"}])
def test_kernel_equals_numpy_reference(rng, kw):
    p = MAGDParams(**kw)
    B, N = 12, 9
    s_k = magd_init(B, params=p)
    s_r = magd_init(B, params=p)
    truth = rng.normal(0, 3, (B, 3))
    for t in range(8):
        truth = truth + rng.normal(0, 1.5, (B, 3))
        links, _ = _links(rng, B, N, noise=1.0, truth=truth, mask_p=0.3)
        if t == 3:  # one target with too few anchors this step
            m = links.mask.copy()
            m[0, 3:] = False
            links = Links.create(links.anchor_pos_m, links.range_m, links.sigma_p_m, m)
        rep = np.where(rng.random((B, N)) < 0.2, 0.0, rng.uniform(0.3, 1.0, (B, N)))
        mu = rng.normal(0, 0.2, (B, N))
        sig = rng.uniform(0.5, 3.0, (B, N))
        e_k, s_k = magd_step(s_k, links, p, reputation=rep, mu_f_m=mu, sigma_f_m=sig)
        with oracle_kernels():
            e_r, s_r = magd_step(s_r, links, p, reputation=rep, mu_f_m=mu, sigma_f_m=sig)
        np.testing.assert_allclose(e_k.position_m, e_r.position_m, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(e_k.cost, e_r.cost, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(e_k.status, e_r.status)
        np.testing.assert_array_equal(e_k.iterations, e_r.iterations)
        _state_equal(s_k, s_r, exact=False)
        if t == 3:
            assert e_k.status[0] == Status.TOO_FEW_ANCHORS


@pytest.mark.parametrize("gradient", ["l1", "l2"])
def test_fixed_tracker_kernel_equals_reference(rng, gradient):
    p = GDTrackerParams(alpha0=0.7, gradient=gradient)
    B, N = 10, 8
    s_k, s_r = magd_init(B), magd_init(B)
    for _ in range(5):
        links, _ = _links(rng, B, N, noise=1.0, mask_p=0.2)
        sig = rng.uniform(0.5, 3.0, (B, N))
        e_k, s_k = gd_tracker_step(s_k, links, p, sigma_f_m=sig)
        with oracle_kernels():
            e_r, s_r = gd_tracker_step(s_r, links, p, sigma_f_m=sig)
        np.testing.assert_allclose(e_k.position_m, e_r.position_m, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(e_k.iterations, e_r.iterations)
        _state_equal(s_k, s_r, exact=False)


def test_zero_reputation_equals_dropping_the_link(rng):
    B, N = 6, 10
    s_a, s_b = magd_init(B), magd_init(B)
    truth = rng.normal(0, 3, (B, 3))
    for _ in range(6):
        links, _ = _links(rng, B, N, noise=1.0, truth=truth)
        drop = rng.random((B, N)) < 0.25
        drop[:, :4] = False
        rep = np.where(drop, 0.0, 1.0)
        sig = rng.uniform(0.5, 3.0, (B, N))
        mu = rng.normal(0, 0.3, (B, N))
        e_a, s_a = magd_step(s_a, links, reputation=rep, mu_f_m=mu, sigma_f_m=sig)
        dropped = Links.create(links.anchor_pos_m, links.range_m, links.sigma_p_m,
                               links.mask & ~drop)
        e_b, s_b = magd_step(s_b, dropped, mu_f_m=mu, sigma_f_m=sig)
        np.testing.assert_array_equal(e_a.position_m, e_b.position_m)
        _state_equal(s_a, s_b)


def test_fractional_reputation_changes_the_estimate(rng):
    links, _ = _links(rng, B=3, N=8, noise=2.0)
    rep = np.ones((3, 8))
    rep[:, 0] = 0.2
    e1, _ = magd_step(magd_init(3), links)
    e2, _ = magd_step(magd_init(3), links, reputation=rep)
    assert not np.allclose(e1.position_m, e2.position_m, atol=1e-9)


def test_state_is_not_mutated(rng):
    links, _ = _links(rng, B=4, N=8, noise=1.0)
    state = magd_init(4)
    _, state = magd_step(state, links)
    before = state.copy()
    _, new = magd_step(state, links)
    _state_equal(state, before)
    assert new.position_m is not state.position_m
    _, _ = gd_tracker_step(state, links)
    _state_equal(state, before)


def test_step1_and_step3_rates(rng):
    """t = 0: α = max(ε_max/n, ε_min); t = 1 is always 'stable' (D̄_1 = D̿): α − β2."""
    for N in (5, 8, 20):
        links, _ = _links(rng, B=2, N=N)
        p = MAGDParams()
        _, s = magd_step(magd_init(2), links, p)
        np.testing.assert_allclose(s.alpha, max(p.eps_max / N, p.eps_min), rtol=0, atol=0)
        _, s = magd_step(s, links, p)
        np.testing.assert_allclose(s.alpha, max(p.eps_max / N, p.eps_min) - p.beta2,
                                   rtol=1e-15)
        assert np.all(s.loss_count == 1) and np.all(s.t == 2)


def test_step3_floor_and_step4_growth(rng):
    links, _ = _links(rng, B=1, N=10, noise=1.0)
    p = MAGDParams(alpha_max=100.0, window=4)
    _, s = magd_step(magd_init(1, params=p), links, p)
    # fake history: small rate, stable loss, and a window full of large ρ terms
    s2 = MAGDState(**{**{f.name: getattr(s, f.name) for f in fields(s)},
                      "alpha": np.array([0.3]), "window": np.full((1, 4), 3.0),
                      "window_count": np.array([3])})
    _, s3 = magd_step(s2, links, p)
    term = s3.window[0, 3]
    rho = (9.0 + term) / 4.0
    assert rho > p.rho_threshold
    base = max(0.3 - p.beta2, p.eps_min / 10) if abs(
        s3.last_loss[0] - s3.loss_mean[0]) / s3.loss_mean[0] <= p.stable_ratio else 0.3
    np.testing.assert_allclose(s3.alpha[0], base * rho, rtol=1e-12)
    # default cap: never above the Step-1 rate
    _, s4 = magd_step(s2, links, MAGDParams(window=4))
    assert s4.alpha[0] <= max(50 / 10, 5) + 1e-12


def test_too_few_anchors_keeps_state(rng):
    links, _ = _links(rng, B=3, N=8, noise=0.5)
    _, s = magd_step(magd_init(3), links)
    m = links.mask.copy()
    m[1, 2:] = False  # only 2 anchors for target 1
    few = Links.create(links.anchor_pos_m, links.range_m, links.sigma_p_m, m)
    est, s2 = magd_step(s, few)
    assert est.status[1] == Status.TOO_FEW_ANCHORS
    assert np.all(np.isnan(est.position_m[1])) and np.isnan(est.cost[1])
    assert np.all(np.isfinite(est.position_m[[0, 2]]))
    np.testing.assert_array_equal(s2.position_m[1], s.position_m[1])
    assert s2.t[1] == s.t[1] and s2.t[0] == s.t[0] + 1


def test_x0_start_is_used(rng):
    links, truth = _links(rng, B=2, N=8)
    p = MAGDParams(max_iter=1)
    x0 = truth + np.array([3.0, 0.0, 0.0])
    est, _ = magd_step(magd_init(2, x0, params=p), links, p)
    # one iteration of length α/… from x0: within α of x0
    assert np.all(np.linalg.norm(est.position_m - x0, axis=1) <= max(50 / 8, 5) + 1e-9)
    assert np.all(est.iterations == 1)


def test_moving_target_is_tracked(rng):
    B, N = 20, 15
    state = magd_init(B)
    offsets = rng.uniform(-30, 30, (B, N, 3))
    errs = []
    for t in range(30):
        truth = np.tile([2.0 * t, -1.0 * t, 0.5 * t], (B, 1))
        links = Links.create(truth[:, None] + offsets, np.linalg.norm(offsets, axis=-1))
        est, state = magd_step(state, links)
        errs.append(np.linalg.norm(est.position_m - truth, axis=1))
    assert np.max(errs[5:]) < 1e-2


@pytest.mark.parametrize("kw,match", [
    ({"loss": "median"}, "loss"), ({"beta1": 1.5}, "beta1"), ({"max_iter": 0}, "max_iter"),
    ({"window": 0}, "window"), ({"init": "origin"}, "init"), ({"alpha_max": -1.0}, "alpha_max"),
])
def test_bad_params_raise(kw, match):
    with pytest.raises(ConfigError, match=match):
        MAGDParams(**kw)


def test_bad_inputs_raise(rng):
    links, _ = _links(rng, B=3, N=6)
    with pytest.raises(InputError, match="'state'"):
        magd_step(magd_init(2), links)
    with pytest.raises(InputError, match="'state'"):
        magd_step("no", links)
    with pytest.raises(InputError, match="'links'"):
        magd_step(magd_init(3), np.zeros((3, 6, 3)))
    with pytest.raises(InputError, match="'reputation'.*\\[0, 1\\]"):
        magd_step(magd_init(3), links, reputation=np.full((3, 6), 2.0))
    with pytest.raises(InputError, match="'sigma_f_m'.*> 0"):
        magd_step(magd_init(3), links, sigma_f_m=np.zeros((3, 6)))
    with pytest.raises(InputError, match="'mu_f_m'.*broadcastable"):
        magd_step(magd_init(3), links, mu_f_m=np.zeros((3, 5)))
    with pytest.raises(InputError, match="window"):
        magd_step(magd_init(3, params=MAGDParams(window=3)), links, MAGDParams(window=4))
    with pytest.raises(InputError, match="'params'"):
        magd_step(magd_init(3), links, GDTrackerParams())
    with pytest.raises(InputError, match="'batch'"):
        magd_init(0)
    with pytest.raises(InputError, match="'x0_m'"):
        magd_init(3, np.zeros((2, 3)))
    with pytest.raises(ConfigError, match="'alpha0'"):
        GDTrackerParams(alpha0=0.0)
    with pytest.raises(ConfigError, match="'gradient'"):
        GDTrackerParams(gradient="l3")
    with pytest.raises(ConfigError, match="'gradient'"):
        MAGDParams(gradient="huber")
