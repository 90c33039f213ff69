"""FIM and CRLB: independent references, the AM–HM bound, invariances, attack bounds."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from trustloc import bounds as b
from trustloc import geometry as g
from trustloc.errors import InputError

AXES = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1.0]])


def _jacobian_complex_step(anchors, target):
    """d ‖p − a_n‖ / dp by the complex-step method (exact to rounding), shape (N, 3)."""
    h = 1e-30
    J = np.empty((len(anchors), 3))
    for j in range(3):
        p = target.astype(complex)
        p[j] += 1j * h
        J[:, j] = np.sqrt(np.sum((p - anchors) ** 2, axis=-1)).imag / h
    return J


def _jacobian_central(anchors, target, h=1e-5):
    J = np.empty((len(anchors), 3))
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        J[:, j] = (np.linalg.norm(target + e - anchors, axis=-1)
                   - np.linalg.norm(target - e - anchors, axis=-1)) / (2 * h)
    return J


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(4, 25))
def test_crlb_matches_independent_inverse(seed, n):
    rng = np.random.default_rng(seed)
    anchors = rng.uniform(-50, 50, (3, n, 3))
    targets = rng.uniform(-20, 20, (3, 3))
    sigma = rng.uniform(0.3, 6.0, (3, n))
    c = b.crlb(anchors, targets, sigma)
    f = b.fim(anchors, targets, sigma)
    for k in range(3):
        J = _jacobian_complex_step(anchors[k], targets[k])
        ref_fim = J.T @ np.diag(1 / sigma[k] ** 2) @ J
        np.testing.assert_allclose(f[k], ref_fim, rtol=1e-12, atol=1e-14)
        if np.linalg.cond(ref_fim) < 1e6:
            ref = np.trace(np.linalg.inv(ref_fim))
            np.testing.assert_allclose(c[k], ref, rtol=1e-9)


def test_fim_central_differences(rng):
    anchors = rng.uniform(-30, 30, (12, 3))
    t = np.array([1.0, -2.0, 0.5])
    J = _jacobian_central(anchors, t)
    np.testing.assert_allclose(b.fim(anchors, t, 2.0), J.T @ J / 4.0, rtol=1e-7, atol=1e-10)


def test_fim_is_expected_hessian_of_nll(rng):
    """I = E[∇² (−log f)] by Monte Carlo of the score outer product (statistical check)."""
    anchors = rng.uniform(-30, 30, (8, 3))
    t = np.array([0.5, 0.2, -0.3])
    sig = 1.5
    d = np.linalg.norm(t - anchors, axis=-1)
    J = _jacobian_complex_step(anchors, t)
    noise = rng.standard_normal((100_000, 8)) * sig
    score = (noise / sig**2) @ J                       # ∇ log f at the truth
    emp = score.T @ score / len(score)
    np.testing.assert_allclose(emp, b.fim(anchors, t, sig), rtol=0, atol=0.02 * np.trace(emp))
    assert d.min() > 0


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(3, 40))
def test_crlb_at_least_nine_sigma2_over_n(seed, n):
    rng = np.random.default_rng(seed)
    anchors = g.sample_sphere(50.0, n, rng, batch=5)
    sigma = float(rng.uniform(0.2, 8.0))
    c = b.crlb(anchors, np.zeros(3), sigma)
    assert np.all(c >= b.crlb_tight(sigma, n) * (1 - 1e-12))
    assert np.all(b.crlb_tight(sigma, n) > b.crlb_paper_closed_form(sigma, n))
    # per-link σ: tr(I⁻¹) >= 9 / Σ 1/σ_n²
    s = rng.uniform(0.2, 8.0, (5, n))
    c = b.crlb(anchors, np.zeros(3), s)
    assert np.all(c >= 9.0 / np.sum(1 / s**2, axis=-1) * (1 - 1e-12))


def test_isotropic_anchors_attain_tight_bound(rng):
    R = Rotation.random(random_state=1).as_matrix()
    for scale in (1.0, 37.0):
        anchors = (AXES * scale) @ R.T + np.array([3.0, -4.0, 5.0])
        c = b.crlb(anchors, np.array([3.0, -4.0, 5.0]), 2.5)
        np.testing.assert_allclose(c, b.crlb_tight(2.5, 6), rtol=1e-12)
        np.testing.assert_allclose(c, 1.5 * b.crlb_paper_closed_form(2.5, 6), rtol=1e-12)


def test_random_sphere_mean_crlb_approaches_tight_bound():
    rng = np.random.default_rng(0)
    anchors = g.sample_sphere(50.0, 200, rng, batch=400)
    ratio = b.crlb(anchors, np.zeros(3), 1.0) / b.crlb_tight(1.0, 200)
    assert 1.0 <= ratio.min() and ratio.mean() < 1.03


def test_fim_order_invariance_and_rotation_equivariance(rng):
    anchors = rng.uniform(-40, 40, (4, 15, 3))
    t = rng.uniform(-5, 5, (4, 3))
    sig = rng.uniform(0.5, 3, (4, 15))
    f = b.fim(anchors, t, sig)
    perm = rng.permutation(15)
    np.testing.assert_allclose(b.fim(anchors[:, perm], t, sig[:, perm]), f, rtol=1e-12,
                               atol=1e-15)
    R = Rotation.random(random_state=2).as_matrix()
    fr = b.fim(anchors @ R.T, t @ R.T, sig)
    np.testing.assert_allclose(fr, R @ f @ R.T, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(b.crlb(anchors @ R.T, t @ R.T, sig), b.crlb(anchors, t, sig),
                               rtol=1e-10)
    shift = np.array([100.0, -50.0, 7.0])
    np.testing.assert_allclose(b.fim(anchors + shift, t + shift, sig), f, rtol=1e-9,
                               atol=1e-13)


def test_mask_equals_dropping_links(rng):
    anchors = rng.uniform(-40, 40, (10, 3))
    mask = np.array([1, 1, 0, 1, 1, 0, 1, 1, 1, 0], bool)
    np.testing.assert_allclose(b.crlb(anchors, np.zeros(3), 2.0, mask=mask),
                               b.crlb(anchors[mask], np.zeros(3), 2.0), rtol=1e-12)


def test_masked_padding_is_ignored(rng):
    anchors = rng.uniform(-40, 40, (2, 9, 3))
    sig = rng.uniform(0.5, 3.0, (2, 9))
    mask = np.ones((2, 9), bool)
    mask[0, 6:] = False
    mask[1, 4:] = False
    padded = np.where(mask[..., None], anchors, np.nan)
    sig_padded = np.where(mask, sig, 0.0)
    np.testing.assert_allclose(b.crlb(padded, np.zeros(3), sig_padded, mask=mask),
                               b.crlb(anchors, np.zeros(3), sig, mask=mask), rtol=1e-13)
    np.testing.assert_allclose(b.crlb(padded[0, :6], np.zeros(3), sig[0, :6]),
                               b.crlb(padded, np.zeros(3), sig_padded, mask=mask)[0],
                               rtol=1e-12)
    with pytest.raises(InputError, match="'anchor_pos_m' parameter of crlb must be finite "
                                         "where 'mask' is True"):
        b.crlb(padded, np.zeros(3), sig)


def test_singular_geometry_gives_inf_never_nan(rng):
    t = np.zeros(3)
    planar = np.c_[rng.uniform(-10, 10, (8, 2)), np.zeros(8)]
    collinear = np.outer(rng.uniform(1, 10, 6), [1.0, 2.0, 3.0])
    cases = [planar, collinear, AXES[:2], np.zeros((0, 3)), np.zeros((5, 3))]
    for a in cases:
        assert b.crlb(a, t, 1.0) == np.inf
    assert b.crlb(AXES, t, 1.0, mask=np.zeros(6, bool)) == np.inf
    assert b.crlb(AXES, t, np.inf) == np.inf
    out = b.crlb(np.stack([AXES, np.c_[AXES[:, :2], np.zeros(6)]]), t, 1.0)
    assert np.isfinite(out[0]) and out[1] == np.inf and not np.any(np.isnan(out))


def test_scale_matrix_and_scaled_crlb(rng):
    np.testing.assert_allclose(b.scale_matrix(50 / np.sqrt(3), 50.0), np.ones((3, 3)),
                               rtol=1e-12)
    rz = 5.0
    S = b.scale_matrix(rz, 50.0)
    s = np.sqrt(2 * (50**2 - rz**2)) / (2 * rz)
    np.testing.assert_allclose(S, [[1, 1, s], [1, 1, s], [s, s, (50**2 - rz**2) / (2 * rz**2)]],
                               rtol=1e-14)
    anchors = g.sample_spherical_cap(rz, 30, rng, batch=20)
    f = b.fim(anchors, np.zeros(3), 3.0)
    inv = np.linalg.inv(f)
    ref = inv[:, 0, 0] + inv[:, 1, 1] + inv[:, 2, 2] / s**2
    np.testing.assert_allclose(b.crlb_scaled(anchors, np.zeros(3), 3.0, rz), ref, rtol=1e-9)
    # s >= 1 below the isotropic R_z: the scaled bound is lower
    assert np.all(b.crlb_scaled(anchors, np.zeros(3), 3.0, rz) < b.crlb(anchors, np.zeros(3),
                                                                         3.0))
    assert b.scale_matrix(np.array([3.0, 10.0])).shape == (2, 3, 3)
    # one R_z per geometry broadcasts; a mismatched R_z array is an InputError
    per = b.crlb_scaled(anchors[:2], np.zeros(3), 3.0, np.array([rz, 2 * rz]))
    np.testing.assert_allclose(per[1], b.crlb_scaled(anchors[1], np.zeros(3), 3.0, 2 * rz),
                               rtol=1e-12)
    with pytest.raises(InputError, match="'r_z_m' parameter of fim_scaled must be a scalar "
                                         "or an array broadcastable"):
        b.crlb_scaled(anchors, np.zeros(3), 3.0, np.array([3.0, 10.0, 12.0]))


def test_fim_under_attack_mixture(rng):
    anchors = g.sample_sphere(50.0, 20, rng, batch=4)
    t = np.zeros(3)
    f0 = b.fim(anchors, t, 4.0)
    fm = b.fim(anchors, t, np.sqrt(16.0 + 400.0))
    np.testing.assert_allclose(b.fim_under_attack(anchors, t, 4.0, 0.0), f0, rtol=1e-14)
    np.testing.assert_allclose(b.fim_under_attack(anchors, t, 4.0, 1.0), fm, rtol=1e-14)
    np.testing.assert_allclose(b.fim_under_attack(anchors, t, 4.0, 0.3), 0.7 * f0 + 0.3 * fm,
                               rtol=1e-13)
    fj = b.fim_under_attack(anchors, t, 4.0, 1.0, mode="jamming", variance_reading="los")
    np.testing.assert_allclose(fj, b.fim(anchors, t, np.sqrt(16.0 + 8.0 / 3)), rtol=1e-14)


def test_crlb_under_attack_isotropic_closed_forms():
    t = np.zeros(3)
    anchors = np.concatenate([AXES * r for r in (5.0, 20.0, 40.0)])     # 18 isotropic links
    n, sig = 18, 3.0
    p = np.array([0.15, 0.35, 0.55, 0.75])
    base = 9 * sig**2 / n
    for mode, a in (("jamming", 8.0), ("manipulation", 400.0)):
        r = b.crlb_under_attack(mode, p, anchors, t, sig)
        np.testing.assert_allclose(r.crlb1_m2, base, rtol=1e-12)
        expect = 9.0 / (n * ((1 - p) / sig**2 + p / (sig**2 + a)))
        np.testing.assert_allclose(r.crlb2_m2, expect, rtol=1e-12)
        assert np.all(np.diff(r.crlb2_m2) > 0) and np.all(r.crlb2_m2 >= r.crlb1_m2)
        h = b.crlb_under_attack(mode, p, anchors, t, sig, crlb1_reading="honest_only")
        np.testing.assert_allclose(h.crlb1_m2, base / (1 - p), rtol=1e-12)
    r = b.crlb_under_attack("bias", p, anchors, t, sig)
    np.testing.assert_allclose(r.bias2_m2, p * 27.0 / 3.0, rtol=1e-12)       # p ‖B̃‖²/3
    np.testing.assert_allclose(r.crlb2_m2, base + p * 9.0, rtol=1e-12)
    np.testing.assert_allclose(np.diff(r.crlb2_m2, 2), 0.0, atol=1e-12)      # linear in p_a
    e = b.crlb_under_attack("bias", p, anchors, t, sig, bias_reading="estimator")
    np.testing.assert_allclose(e.bias2_m2, p**2 * 27.0, rtol=1e-12)


def test_crlb_under_attack_batch_broadcast(rng):
    anchors = g.sample_sphere(50.0, 20, rng, batch=7)
    p = np.array([0.15, 0.45, 0.75])[:, None]
    r = b.crlb_under_attack("manipulation", p, anchors, np.zeros(3), 4.0)
    assert r.crlb2_m2.shape == (3, 7) and r.crlb1_m2.shape == (7,)
    single = b.crlb_under_attack("manipulation", 0.45, anchors[2], np.zeros(3), 4.0)
    np.testing.assert_allclose(r.crlb2_m2[1, 2], single.crlb2_m2, rtol=1e-12)


def test_crlb_reduced():
    np.testing.assert_allclose(b.crlb_reduced(4.0, 20, 0.3, 0.8, 0.05),
                               9 * 16 / (20 * (1 - 0.24 - 0.05)), rtol=1e-14)
    np.testing.assert_allclose(b.crlb_reduced(4.0, 20, 0.0, 0.0, 0.0), b.crlb_tight(4.0, 20),
                               rtol=1e-14)
    np.testing.assert_allclose(b.crlb_reduced(4.0, 20, 0.2, 0.5, 0.0, closed_form="paper"),
                               6 * 16 / 18, rtol=1e-14)
    assert b.crlb_reduced(1.0, 4, 0.5, 1.0, 0.0) == np.inf
    pd = np.linspace(0, 1, 5)
    assert np.all(np.diff(b.crlb_reduced(1.0, 30, 0.4, pd, 0.05)) > 0)


def test_bounds_bad_input():
    with pytest.raises(InputError, match="'sigma_m' parameter of fim must be > 0"):
        b.fim(AXES, np.zeros(3), 0.0)
    with pytest.raises(InputError, match="'sigma_m' parameter of fim must be a scalar or "
                                         "broadcast"):
        b.fim(AXES, np.zeros(3), np.ones(5))
    with pytest.raises(InputError, match="'anchor_pos_m' parameter of fim"):
        b.fim(np.ones((4, 2)), np.zeros(3), 1.0)
    with pytest.raises(InputError, match="'target_m' parameter of crlb"):
        b.crlb(np.ones((2, 4, 3)), np.zeros((3, 3)), 1.0)
    with pytest.raises(InputError, match="'anchor_pos_m' parameter of fim must be finite"):
        b.fim(np.full((4, 3), np.nan), np.zeros(3), 1.0)
    with pytest.raises(InputError, match="'p_a' parameter of crlb_under_attack must be in"):
        b.crlb_under_attack("bias", 1.5, AXES, np.zeros(3), 1.0)
    with pytest.raises(InputError, match="'mode' parameter of crlb_under_attack"):
        b.crlb_under_attack("spoofing", 0.1, AXES, np.zeros(3), 1.0)
    with pytest.raises(InputError, match="'r_z_m' parameter of scale_matrix"):
        b.scale_matrix(0.0)
    with pytest.raises(InputError, match="'n' parameter of crlb_tight must be > 0"):
        b.crlb_tight(1.0, 0)
    with pytest.raises(InputError, match="'p_d' parameter of crlb_reduced"):
        b.crlb_reduced(1.0, 10, 0.1, -0.1, 0.0)
    seven = np.stack([AXES] * 7)
    with pytest.raises(InputError, match="'p_a' parameter of crlb_under_attack must be a "
                                         "scalar or an array broadcastable"):
        b.crlb_under_attack("jamming", np.array([0.1, 0.2, 0.3]), seven, np.zeros(3), 1.0)
    with pytest.raises(InputError, match="'p_a' parameter of fim_under_attack must be a "
                                         "scalar or an array broadcastable"):
        b.fim_under_attack(seven, np.zeros(3), 1.0, np.array([0.1, 0.2, 0.3]))
    assert b.fim_under_attack(seven, np.zeros(3), 1.0, np.full((3, 1), 0.2)).shape == (
        3, 7, 3, 3)
    with pytest.raises(InputError, match="'params' parameter of crlb_under_attack must be an "
                                         "AttackConfig"):
        b.crlb_under_attack("bias", 0.1, AXES, np.zeros(3), 1.0, params={"bias_m": 1})
    with pytest.raises(InputError, match="'params' parameter of fim_under_attack must be an "
                                         "AttackConfig"):
        b.fim_under_attack(AXES, np.zeros(3), 1.0, 0.3, params="strong")
    with pytest.raises(InputError, match="'params' parameter of falsified_sigma_m must be an "
                                         "AttackConfig"):
        b.falsified_sigma_m("jamming", 1.0, params=None)


def test_gauss_newton_mle_attains_crlb():
    """The ML estimate of an efficient (small-noise) problem has MSE ≈ tr(I⁻¹)."""
    rng = np.random.default_rng(8)
    anchors = g.sample_sphere(40.0, 12, rng)
    anchors = anchors[np.linalg.norm(anchors, axis=-1) > 5.0]
    t = np.array([1.0, -1.0, 0.5])
    sig = rng.uniform(0.05, 0.2, len(anchors))
    n_trials = 4000
    d = np.linalg.norm(t - anchors, axis=-1)
    meas = d + sig * rng.standard_normal((n_trials, len(anchors)))
    p = np.broadcast_to(t, (n_trials, 3)).copy()
    w = 1.0 / sig**2
    for _ in range(8):                                          # batched Gauss–Newton (WLS)
        diff = p[:, None, :] - anchors
        dist = np.linalg.norm(diff, axis=-1)
        J = diff / dist[..., None]
        r = meas - dist
        H = np.einsum("bn,bni,bnj->bij", np.broadcast_to(w, r.shape), J, J)
        gr = np.einsum("bn,bni,bn->bi", np.broadcast_to(w, r.shape), J, r)
        p = p + np.linalg.solve(H, gr[..., None])[..., 0]
    mse = np.mean(np.sum((p - t) ** 2, axis=-1))
    # relative standard error of the MSE estimate is about sqrt(2/(3 n)) ≈ 1.3 %
    np.testing.assert_allclose(mse, b.crlb(anchors, t, sig), rtol=0.08)
