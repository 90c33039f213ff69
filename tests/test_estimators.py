"""Shared and per-method checks of the static estimators (trustloc.estimators).

Tolerances
----------
* Zero noise: ls, wls, l1 and gn recover the target to 1e-6 m (LS-type closed forms are
  exact; ADMM starts at the LS solution, whose residual is then zero; GN stops after a step
  ≤ 1e-8·L). gd stops when α < θ_GD = 1e-5 m or f decreases by < θ_GD, so with enough
  iterations its error is within 1e-3 m (100 θ_GD).
* Equivariance/invariance: 1e-6 m (rounding of coordinates ~1e3 m, tolerances 1e-8 L).
* GN efficiency: the Monte-Carlo MSE over M = 20,000 trials has relative standard error
  sqrt(2 tr(C²))/tr(C)/sqrt(M) ≤ sqrt(2/M) = 1.0 %; we allow 4 %.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog

from trustloc import Status
from trustloc.errors import ConfigError, GeometryError, InputError
from trustloc.estimators import (
    METHODS,
    ADMMParams,
    GDParams,
    GNParams,
    LSParams,
    WLSParams,
    estimate,
    gd,
    gn,
    l1,
    ls,
    wls,
)

TIGHT = {"ls": 1e-6, "wls": 1e-6, "l1": 1e-6, "gn": 1e-6, "gd": 1e-3}


def _sphere(rng, shape, radius=(20.0, 50.0)):
    v = rng.standard_normal(shape + (3,))
    v /= np.linalg.norm(v, axis=-1, keepdims=True)
    return v * rng.uniform(*radius, size=shape + (1,))


def _problem(rng, B=64, N=12, noise=0.0):
    target = rng.uniform(-5, 5, (B, 3))
    anchors = target[:, None, :] + _sphere(rng, (B, N))
    d = np.linalg.norm(anchors - target[:, None, :], axis=-1)
    d = np.abs(d + noise * rng.standard_normal(d.shape))
    sigma = rng.uniform(0.5, 2.0, (B, N))
    return anchors, d, sigma, target


def _kw(method, sigma):
    kw = {"sigma_m": sigma} if method in ("wls", "gn") else {}
    if method == "gd":
        kw["max_iter"] = 1000
    return kw


@pytest.mark.parametrize("method", METHODS)
def test_zero_noise_recovery(method, rng):
    a, d, s, t = _problem(rng)
    est = estimate(a, d, method=method, **_kw(method, s))
    assert np.all(est.converged)
    err = np.linalg.norm(est.position_m - t, axis=-1)
    assert err.max() <= TIGHT[method]
    assert est.method == method and est.position_m.shape == (64, 3)


@pytest.mark.parametrize("method", METHODS)
def test_single_problem_shapes(method, rng):
    a, d, s, t = _problem(rng, B=1)
    est = estimate(a[0], d[0], method=method, **_kw(method, s[0]))
    assert est.position_m.shape == (3,) and est.status.shape == ()
    np.testing.assert_allclose(est.position_m, t[0], rtol=0, atol=TIGHT[method])


@pytest.mark.parametrize("method", METHODS)
def test_anchor_order_invariance(method, rng):
    a, d, s, _ = _problem(rng, noise=0.5)
    perm = rng.permutation(a.shape[1])
    e1 = estimate(a, d, method=method, **_kw(method, s))
    e2 = estimate(a[:, perm], d[:, perm], method=method, **_kw(method, s[:, perm]))
    np.testing.assert_allclose(e2.position_m, e1.position_m, rtol=0, atol=1e-6)


def _rotation(rng):
    q, r = np.linalg.qr(rng.standard_normal((3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


@pytest.mark.parametrize("method", METHODS)
def test_translation_rotation_equivariance(method, rng):
    a, d, s, _ = _problem(rng, noise=0.5)
    R = _rotation(rng)
    shift = np.array([1200.0, -800.0, 350.0])
    e1 = estimate(a, d, method=method, **_kw(method, s))
    e2 = estimate(a @ R.T + shift, d, method=method, **_kw(method, s))
    np.testing.assert_allclose(e2.position_m, e1.position_m @ R.T + shift, rtol=0, atol=1e-6)


@pytest.mark.parametrize("method", METHODS)
def test_mask_equals_dropping_anchors(method, rng):
    a, d, s, _ = _problem(rng, B=6, N=10, noise=0.5)
    keep = [np.sort(rng.choice(10, size=k, replace=False)) for k in (4, 5, 6, 7, 9, 10)]
    mask = np.zeros((6, 10), bool)
    for i, kk in enumerate(keep):
        mask[i, kk] = True
    a_pad = np.where(mask[..., None], a, np.nan)   # masked slots are never read
    d_pad = np.where(mask, d, np.nan)
    batch = estimate(a_pad, d_pad, method=method, mask=mask, **_kw(method, s))
    for i, kk in enumerate(keep):
        one = estimate(a[i, kk], d[i, kk], method=method, **_kw(method, s[i, kk]))
        np.testing.assert_allclose(batch.position_m[i], one.position_m, rtol=0, atol=1e-9)
        assert batch.status[i] == one.status


def test_ls_matches_paper_formula(rng):
    """(AᵀA)⁻¹Aᵀb with the raw rows [−2x, −2y, −2z, 1] (Sec. V-A), far from the origin."""
    a, d, _, _ = _problem(rng, B=8, N=9, noise=1.0)
    a = a + np.array([300.0, -200.0, 50.0])
    est = ls(a, d)
    for i in range(8):
        A = np.c_[-2 * a[i], np.ones(9)]
        b = d[i] ** 2 - (a[i] ** 2).sum(1)
        u = np.linalg.lstsq(A, b, rcond=None)[0]
        np.testing.assert_allclose(est.position_m[i], u[:3], rtol=0, atol=1e-7)
        np.testing.assert_allclose(est.cost[i], np.sum((A @ u - b) ** 2), rtol=1e-6)


@pytest.mark.parametrize("power", [1.0, 2.0])
def test_wls_matches_weighted_formula(power, rng):
    """(AᵀWA)⁻¹AᵀWb with W = diag(σ^-power) (power 1 is the paper's printed W)."""
    a, d, s, _ = _problem(rng, B=8, N=9, noise=1.0)
    est = wls(a, d, s, params=WLSParams(weight_power=power))
    for i in range(8):
        A = np.c_[-2 * a[i], np.ones(9)]
        b = d[i] ** 2 - (a[i] ** 2).sum(1)
        W = np.diag(s[i] ** -power)
        u = np.linalg.solve(A.T @ W @ A, A.T @ W @ b)
        np.testing.assert_allclose(est.position_m[i], u[:3], rtol=0, atol=1e-7)
    # WLS with equal weights is LS
    np.testing.assert_allclose(wls(a, d, 2.0).position_m, ls(a, d).position_m, atol=1e-9)


def test_l1_reaches_lp_optimum(rng):
    """ADMM's LN-1 cost approaches the exact LAD optimum from an LP (HiGHS)."""
    a, d, _, _ = _problem(rng, B=4, N=10, noise=1.0)
    d[:, 0] += 15.0   # one gross outlier: LN-1 should resist it better than LS
    est = l1(a, d, params=ADMMParams(max_iter=20000, tol=1e-7))
    for i in range(4):
        c = a[i].mean(0)
        q = a[i] - c
        A = np.c_[-2 * q, np.ones(10)]
        b = d[i] ** 2 - (q ** 2).sum(1)
        # variables [u (4), t (10)]: min Σt s.t. −t ≤ Au − b ≤ t
        cost = np.r_[np.zeros(4), np.ones(10)]
        A_ub = np.block([[A, -np.eye(10)], [-A, -np.eye(10)]])
        res = linprog(cost, A_ub=A_ub, b_ub=np.r_[b, -b], bounds=[(None, None)] * 4
                      + [(0, None)] * 10, method="highs")
        assert res.status == 0
        assert est.cost[i] <= res.fun * (1 + 1e-4) + 1e-9
        assert est.cost[i] >= res.fun * (1 - 1e-9) - 1e-9


def test_l1_defaults_are_paper_values():
    p = ADMMParams()
    assert (p.max_iter, p.rho, p.tol) == (300, 0.3, 1e-3)
    g = GDParams()
    assert (g.max_iter, g.alpha0, g.beta, g.tol) == (50, 1.5, 0.8, 1e-5)
    assert WLSParams().weight_power == 1.0


def test_gd_monotone_and_overrides(rng):
    a, d, _, t = _problem(rng, noise=0.5)
    x0 = t + 5.0
    f0 = np.abs(np.linalg.norm(a - x0[:, None], axis=-1) - d).sum(-1)
    est = gd(a, d, x0=x0)
    assert np.all(est.cost <= f0)
    np.testing.assert_allclose(
        est.cost, np.abs(np.linalg.norm(a - est.position_m[:, None], axis=-1) - d).sum(-1),
        rtol=1e-12)
    short = gd(a, d, x0=x0, max_iter=3)
    assert short.iterations.max() <= 3 and np.all(short.status == Status.MAX_ITER)
    ls_start = gd(a, d, params=GDParams(init="ls"), max_iter=1000)
    assert np.all(ls_start.converged)


def test_gn_efficiency_against_crlb():
    """GN is the ML estimator: its MSE approaches tr(CRLB) (eq:fim3D, eq:CRLB)."""
    from trustloc.bounds import crlb

    rng = np.random.default_rng(7)
    M, N = 20_000, 20
    target = np.zeros(3)
    anchors = _sphere(rng, (N,), radius=(25.0, 45.0))
    sigma = rng.uniform(0.2, 0.6, N)
    true_d = np.linalg.norm(anchors - target, axis=-1)
    d = true_d + sigma * rng.standard_normal((M, N))
    est = gn(anchors, d, sigma_m=sigma)
    assert np.all(est.converged)
    mse = np.mean(np.sum((est.position_m - target) ** 2, axis=-1))
    bound = float(crlb(anchors, target, sigma))
    assert abs(mse / bound - 1.0) <= 0.04
    # and it beats LS, which is not efficient
    mse_ls = np.mean(np.sum((ls(anchors, d).position_m - target) ** 2, axis=-1))
    assert mse_ls > mse


def test_gn_fallback_and_x0(rng):
    a, d, s, t = _problem(rng, noise=0.3)
    e_ls = gn(a, d, sigma_m=s)
    e_x0 = gn(a, d, sigma_m=s, x0=t)
    np.testing.assert_allclose(e_x0.position_m, e_ls.position_m, rtol=0, atol=1e-6)
    far = gn(a, d, sigma_m=s, x0=np.array([1e4, 0.0, 0.0]), params=GNParams(max_iter=200))
    assert np.all(far.converged)
    np.testing.assert_allclose(far.position_m, e_ls.position_m, rtol=0, atol=1e-6)
    # documented fallback: a run from the LS start that ends at max_iter is repeated from
    # the anchor centroid; the lower F is kept and iterations count both runs
    short = gn(a, d, sigma_m=s, max_iter=2)
    r_ls = gn(a, d, sigma_m=s, max_iter=2, x0=ls(a, d).position_m)
    r_c = gn(a, d, sigma_m=s, max_iter=2, x0=a.mean(axis=1))
    assert np.all(short.status == Status.MAX_ITER) and np.all(short.iterations == 4)
    np.testing.assert_allclose(short.cost, np.minimum(r_ls.cost, r_c.cost), rtol=1e-9)
    pick = np.where((r_ls.cost <= r_c.cost)[:, None], r_ls.position_m, r_c.position_m)
    np.testing.assert_allclose(short.position_m, pick, rtol=0, atol=1e-9)


# ---------------------------------------------------------------------------------------
# degenerate input
# ---------------------------------------------------------------------------------------
def _good_single(rng):
    a, d, s, _ = _problem(rng, B=1, N=6)
    return a[0], d[0], s[0]


@pytest.mark.parametrize("method", METHODS)
def test_bad_input_errors(method, rng):
    a, d, s = _good_single(rng)
    kw = {"sigma_m": s} if method in ("wls", "gn") else {}
    bad_a = a.copy()
    bad_a[2, 1] = np.nan
    with pytest.raises(InputError, match="'anchor_pos_m' parameter of .* must be finite"):
        estimate(bad_a, d, method=method, **kw)
    bad_d = d.copy()
    bad_d[0] = np.inf
    with pytest.raises(InputError, match="'range_m' parameter of .* must be finite"):
        estimate(a, bad_d, method=method, **kw)
    # negative ranges are measurements, not errors (issue 14): a finite estimate comes back
    assert np.all(np.isfinite(estimate(a, d - 1e3, method=method, **kw).position_m))
    with pytest.raises(InputError, match="'range_m' parameter"):
        estimate(a, d[:-1], method=method, **kw)
    with pytest.raises(InputError, match="'anchor_pos_m' parameter .* last axis has size 3"):
        estimate(a[:, :2], d, method=method, **kw)
    with pytest.raises(InputError, match="'range_m' parameter .* broadcast"):
        estimate(np.stack([a, a]), np.stack([d, d, d]), method=method, **kw)
    with pytest.raises(InputError, match="'mask' parameter"):
        estimate(a, d, method=method, mask=np.ones(3, bool), **kw)


def test_bad_parameter_errors(rng):
    a, d, _ = _good_single(rng)
    with pytest.raises(InputError, match="'method' parameter of estimate"):
        estimate(a, d, method="magic")
    with pytest.raises(InputError, match="'sigma_m' parameter of wls"):
        estimate(a, d, method="wls")
    with pytest.raises(InputError, match="'sigma_m' parameter of .* > 0"):
        estimate(a, d, method="gn", sigma_m=np.zeros(6))
    with pytest.raises(InputError, match="'params' parameter of gd"):
        estimate(a, d, method="gd", params=GNParams())
    with pytest.raises(InputError, match="'max_iter' parameter of estimate"):
        estimate(a, d, method="ls", max_iter=3)
    with pytest.raises(InputError, match="'max_iter' parameter of gn"):
        estimate(a, d, method="gn", max_iter=0)
    with pytest.raises(InputError, match="'x0' parameter of gd"):
        estimate(a, d, method="gd", x0=[1.0, 2.0])
    with pytest.raises(ConfigError, match="'beta' parameter of GDParams"):
        GDParams(beta=1.5)
    with pytest.raises(ConfigError, match="'geometry_rtol' parameter of LSParams"):
        LSParams(geometry_rtol=0.0)


def _coplanar(rng, n=8):
    a = np.c_[rng.uniform(-30, 30, (n, 2)), np.zeros(n)]
    return a


def _collinear(rng, n=8):
    return np.outer(rng.uniform(-30, 30, n), [1.0, 2.0, -0.5])


@pytest.mark.parametrize("method", METHODS)
def test_single_degenerate_geometry_raises(method, rng):
    target = np.array([1.0, 2.0, 10.0])
    kw = {"sigma_m": 1.0} if method in ("wls", "gn") else {}
    for a in (_coplanar(rng), _collinear(rng)):
        d = np.linalg.norm(a - target, axis=-1)
        with pytest.raises(GeometryError, match="collinear or coplanar"):
            estimate(a, d, method=method, **kw)
    a = _sphere(rng, (3,))
    with pytest.raises(GeometryError, match="at least 4 usable anchors"):
        estimate(a, np.linalg.norm(a, axis=-1), method=method, **kw)
    a = _sphere(rng, (6,))
    with pytest.raises(GeometryError, match="at least 4 usable anchors"):
        estimate(a, np.linalg.norm(a, axis=-1), method=method,
                 mask=[True, True, False, True, False, False], **kw)


@pytest.mark.parametrize("method", METHODS)
def test_batch_statuses(method, rng):
    """Bad trials get a status and NaN, never a silent NaN or a mirror marked converged."""
    target = np.array([1.0, 2.0, 10.0])
    good = target + _sphere(rng, (8,))
    cop = _coplanar(rng)               # mirror ambiguity: target or its reflection z → −z
    col = _collinear(rng)
    a = np.stack([good, cop, col, good])
    d = np.linalg.norm(a - target, axis=-1)
    mask = np.ones((4, 8), bool)
    mask[3, 3:] = False                # 3 usable anchors
    kw = {"sigma_m": 1.0} if method in ("wls", "gn") else {}
    if method == "gd":
        kw["max_iter"] = 1000
    est = estimate(a, d, method=method, mask=mask, **kw)
    assert est.status.tolist() == [Status.OK, Status.DEGENERATE_GEOMETRY,
                                   Status.DEGENERATE_GEOMETRY, Status.TOO_FEW_ANCHORS]
    assert np.all(np.isfinite(est.position_m[0]))
    assert np.all(np.isnan(est.position_m[1:])) and np.all(np.isnan(est.cost[1:]))
    assert list(est.usable) == [True, False, False, False]


def test_near_coplanar_threshold(rng):
    """geometry_rtol is relative: a 1e-3 m relief on a 60 m plane passes at 1e-6, not 1e-3."""
    a = _coplanar(rng, 10)
    a[:, 2] = rng.uniform(-1e-3, 1e-3, 10)
    d = np.linalg.norm(a - [0.0, 0.0, 5.0], axis=-1)
    ls(a, d)                                             # accepted at the default 1e-6
    with pytest.raises(GeometryError):
        ls(a, d, params=LSParams(geometry_rtol=1e-3))
    with pytest.raises(GeometryError):                   # scale invariant
        ls(a * 1e4, d * 1e4, params=LSParams(geometry_rtol=1e-3))


def test_broadcast_anchors_over_trials(rng):
    a, d, s, _ = _problem(rng, B=1, N=8)
    D = d[0] + 0.3 * rng.standard_normal((5, 7, 8))
    D = np.abs(D)
    est = estimate(a[0], D, method="gn", sigma_m=s[0])
    assert est.position_m.shape == (5, 7, 3)
    one = estimate(a[0], D[3, 2], method="gn", sigma_m=s[0])
    np.testing.assert_allclose(est.position_m[3, 2], one.position_m, rtol=0, atol=1e-12)


# ---------------------------------------------------------------------------------------
# properties over generated geometries (hypothesis)
# ---------------------------------------------------------------------------------------
from hypothesis import given, settings
from hypothesis import strategies as st


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(5, 25),
       scale=st.floats(1e-2, 1e4), offset=st.floats(-1e5, 1e5))
def test_property_exact_recovery_any_scale(seed, n, scale, offset):
    """Exact ranges: ls, wls and gn recover the target to 1e-9 relative to the anchor scale,
    for any anchor count, scale (1 cm … 10 km) and offset from the origin (±100 km)."""
    rng = np.random.default_rng(seed)
    target = np.full(3, offset) + scale * rng.uniform(-0.3, 0.3, 3)
    anchors = target + scale * _sphere(rng, (n,), radius=(0.5, 1.0))
    d = np.linalg.norm(anchors - target, axis=-1)
    sig = rng.uniform(0.5, 2.0, n)
    tol = 1e-9 * scale + 1e-12 * abs(offset) * 10
    for method, kw in (("ls", {}), ("wls", {"sigma_m": sig}), ("gn", {"sigma_m": sig})):
        est = estimate(anchors, d, method=method, **kw)
        assert est.status == Status.OK
        assert np.linalg.norm(est.position_m - target) <= tol
