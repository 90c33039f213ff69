"""Attack modes and strategies (Sec. VI-A): moments of the draws, schedules, errors."""

import math

import numpy as np
import pytest

from trustloc import bounds
from trustloc.attacks import (
    SEC_VI_C,
    TAB_SETUP2,
    AttackConfig,
    attack_links,
    attack_schedule,
    falsified_link_rate,
    falsify,
    falsify_reputations,
    jam_ranges,
    parse_mode_strategy,
)
from trustloc.errors import ConfigError, InputError
from trustloc.types import Links


def _links(rng, B=4, N=6):
    pos = rng.uniform(-50, 50, (B, N, 3))
    rng_m = rng.uniform(5, 50, (B, N))
    sig = rng.uniform(0.3, 1.7, (B, N))
    mask = rng.random((B, N)) < 0.8
    return Links.create(pos, rng_m, sig, mask, np.where(mask, np.arange(N), -1))


def test_jamming_moments(rng):
    cfg = AttackConfig(mode="jamming", sigma_j2=8.0)
    n = 200_000
    pos = np.zeros((n, 3))
    d = np.full(n, 20.0)
    sig = np.full(n, 1.0)
    p, r, s = falsify(cfg, pos, d, sig, np.ones(n, bool), rng)
    # p~ ~ N(0, 8/3 I3): per-axis variance 8/3 (5-sigma tolerance on the sample variance)
    tol_var = 5 * (8 / 3) * math.sqrt(2 / n)
    np.testing.assert_allclose(p.var(axis=0), 8 / 3, atol=tol_var)
    np.testing.assert_allclose(p.mean(axis=0), 0.0, atol=5 * math.sqrt(8 / 3 / n))
    # d~ ~ U(0, 8): mean 4, variance 64/12
    dt = r - 20.0
    assert dt.min() >= 0 and dt.max() <= 8.0
    np.testing.assert_allclose(dt.mean(), 4.0, atol=5 * math.sqrt(64 / 12 / n))
    np.testing.assert_allclose(s, 1.0 + math.sqrt(8.0), rtol=1e-12)


def test_jamming_range_clipped_nonnegative(rng):
    cfg = AttackConfig(mode="jamming", sigma_j2=8.0)
    _, r, _ = falsify(cfg, np.zeros((10, 3)), np.zeros(10), np.ones(10), np.ones(10, bool), rng)
    assert np.all(r >= 0)


def test_one_jamming_law_for_broadcasts_and_links():
    """falsify's range part is jam_ranges; falsify without ranges draws the same stream."""
    cfg = AttackConfig(mode="jamming", sigma_j2=8.0)
    pos, d = np.zeros((50, 3)), np.linspace(0.0, 30.0, 50)
    act = np.arange(50) % 3 == 0
    r1, r2, r3 = (np.random.default_rng(7) for _ in range(3))
    _, r_f, _ = falsify(cfg, pos, d, np.ones(50), act, r1)
    r2.normal(size=pos.shape)                       # falsify's position offsets come first
    np.testing.assert_array_equal(r_f, jam_ranges(cfg, d, act, r2))
    np.testing.assert_array_equal(r_f[~act], d[~act])
    _, none, _ = falsify(cfg, pos, None, np.ones(50), act, r3)
    assert none is None and r3.random() == r1.random() == r2.random()
    r4 = np.random.default_rng(7)
    assert jam_ranges(AttackConfig(mode="bias"), d, act, r4) is d   # other modes: no draw
    assert r4.random() == np.random.default_rng(7).random()


def test_paper_parameter_sets():
    """One attack type carries both of the paper's parameter sets (Sec. VI-C, tab:setup2)."""
    assert (SEC_VI_C.sigma_j2, SEC_VI_C.sigma_m2) == (8.0, 400.0)
    np.testing.assert_array_equal(SEC_VI_C.bias_vector_m, [3.0, 3.0, 3.0])
    assert (TAB_SETUP2.sigma_j2, TAB_SETUP2.sigma_m2, TAB_SETUP2.rate) == (8.0, 600.0, 0.7)
    np.testing.assert_array_equal(TAB_SETUP2.bias_vector_m, [6.0, 6.0, 6.0])
    # the bounds read the same type: σ'² = σ² + σ̃_M² (power reading)
    np.testing.assert_allclose(bounds.falsified_sigma_m("manipulation", 1.0, TAB_SETUP2),
                               math.sqrt(601.0), rtol=1e-12)
    np.testing.assert_allclose(bounds.falsified_sigma_m("manipulation", 1.0),
                               math.sqrt(401.0), rtol=1e-12)


@pytest.mark.parametrize("reading,expected", [("per_axis", [6, 6, 6]),
                                              ("norm", [6 / math.sqrt(3)] * 3)])
def test_bias_vector(rng, reading, expected):
    cfg = AttackConfig(mode="bias", bias_m=6.0, bias_reading=reading)
    np.testing.assert_allclose(cfg.bias_vector_m, expected, rtol=1e-12)
    pos = rng.normal(size=(5, 3))
    act = np.array([True, False, True, False, False])
    p, r, s = falsify(cfg, pos, np.ones(5), np.ones(5), act, rng)
    np.testing.assert_allclose(p[act] - pos[act], np.tile(expected, (2, 1)), rtol=1e-12)
    np.testing.assert_array_equal(p[~act], pos[~act])
    np.testing.assert_array_equal(r, 1.0)
    np.testing.assert_array_equal(s, 1.0)


@pytest.mark.parametrize("reading,mean,var", [
    ("zero_mean", 0.0, 600 / 3),
    ("zero_mean_printed_width", 0.0, (200.0) ** 2 / 12),
    ("printed", 100.0, (200.0) ** 2 / 12)])
def test_manipulation_moments(rng, reading, mean, var):
    cfg = AttackConfig(mode="manipulation", sigma_m2=600.0, manipulation_reading=reading)
    n = 200_000
    p, r, s = falsify(cfg, np.zeros((n, 3)), np.full(n, 10.0), np.ones(n), np.ones(n, bool),
                      rng)
    np.testing.assert_allclose(p.mean(axis=0), mean, atol=5 * math.sqrt(var / n))
    # uniform: var of sample variance ≈ (μ4 − σ⁴)/n with μ4 = 9/5 σ⁴
    np.testing.assert_allclose(p.var(axis=0), var, atol=5 * var * math.sqrt(0.8 / n))
    np.testing.assert_allclose(s, 1 / math.sqrt(600.0), rtol=1e-12)
    np.testing.assert_array_equal(r, 10.0)


def test_random_schedule_rate_and_independence(rng):
    cfg = AttackConfig(mode="bias", strategy="random", rate=0.7)
    mal = np.zeros((50, 40), bool)
    mal[:, :13] = True
    act = attack_schedule(cfg, mal, 200, rng)
    assert act.shape == (200, 50, 40)
    assert not act[:, :, 13:].any()
    frac = act[:, :, :13].mean()
    n = 200 * 50 * 13
    assert abs(frac - 0.7) < 5 * math.sqrt(0.21 / n)
    # independent anchors: the share of steps where all malicious attack together is ~0.7^13
    together = act[:, :, :13].all(axis=-1).mean()
    assert together < 0.05


def test_coordinated_frames_synchronised(rng):
    cfg = AttackConfig(mode="manipulation", strategy="coordinated", rate=0.7, frame_steps=5)
    mal = rng.random((30, 20)) < 0.33
    mal[:, 0] = True
    act = attack_schedule(cfg, mal, 103, rng)
    # in every step of every run, the malicious anchors are all on or all off
    on = act[:, :, 0]
    np.testing.assert_array_equal(act, on[:, :, None] & mal[None])
    # constant within each frame of 5 steps
    for start in range(0, 103, 5):
        blk = on[start:start + 5]
        assert np.all(blk == blk[0])
    frames = on[::5]
    n = frames.size
    assert abs(frames.mean() - 0.7) < 5 * math.sqrt(0.21 / n)


def test_no_attack_schedule_consumes_no_draws():
    r1 = np.random.default_rng(3)
    r2 = np.random.default_rng(3)
    act = attack_schedule(AttackConfig(mode="none"), np.ones((2, 3), bool), 4, r1)
    assert not act.any()
    assert r1.random() == r2.random()


def test_attack_links_flags_and_passthrough(rng):
    links = _links(rng)
    act = rng.random(links.mask.shape) < 0.5
    cfg = AttackConfig(mode="bias")
    out, flags = attack_links(links, act, cfg, rng)
    np.testing.assert_array_equal(flags, act & links.mask)
    moved = np.any(out.anchor_pos_m != links.anchor_pos_m, axis=-1)
    np.testing.assert_array_equal(moved, flags)
    np.testing.assert_array_equal(out.mask, links.mask)
    np.testing.assert_array_equal(out.anchor_id, links.anchor_id)
    out0, f0 = attack_links(links, act, AttackConfig(mode="none"), rng)
    assert not f0.any()
    np.testing.assert_array_equal(out0.anchor_pos_m, links.anchor_pos_m)


def test_falsify_reputations():
    up = np.full((1, 3, 4), 0.8)
    um = np.array([[False, True, False]])
    mal = np.array([[True, False, False, True]])
    out = falsify_reputations(up, um, mal)
    np.testing.assert_array_equal(out[0, 1], [1, 0, 0, 1])
    np.testing.assert_array_equal(out[0, [0, 2]], 0.8)


def test_p_a_definition():
    assert falsified_link_rate(0.33, 0.7) == pytest.approx(0.231, rel=1e-12)


def test_bad_inputs():
    with pytest.raises(ConfigError):
        parse_mode_strategy("sneaky_bias")
    assert parse_mode_strategy("coordinated_manipulation") == ("manipulation", "coordinated")
    with pytest.raises(ConfigError, match="'mode' parameter of AttackConfig"):
        AttackConfig(mode="spoof")
    with pytest.raises(ConfigError, match="'rate'"):
        AttackConfig(rate=1.5)
    with pytest.raises(InputError, match="'malicious'"):
        attack_schedule(AttackConfig(), np.ones(3), 4, np.random.default_rng(0))


@pytest.mark.parametrize("mode", ["jamming", "bias", "manipulation"])
def test_attack_links_never_falsifies_empty_slots(rng, mode):
    """Every mode, every slot active: only the used links change (positions, ranges, σ_p)."""
    links = _links(rng, B=6, N=8)
    out, flags = attack_links(links, np.ones(links.mask.shape, bool), AttackConfig(mode=mode),
                              rng)
    np.testing.assert_array_equal(flags, links.mask)
    e = ~links.mask
    np.testing.assert_array_equal(out.anchor_pos_m[e], links.anchor_pos_m[e])
    np.testing.assert_array_equal(out.range_m[e], links.range_m[e])
    np.testing.assert_array_equal(out.sigma_p_m[e], links.sigma_p_m[e])
    assert np.all(np.any(out.anchor_pos_m[links.mask] != links.anchor_pos_m[links.mask], -1))
    if mode == "jamming":
        assert np.all(out.range_m[links.mask] >= links.range_m[links.mask])
        assert np.any(out.range_m[links.mask] > links.range_m[links.mask])
