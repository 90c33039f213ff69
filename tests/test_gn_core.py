"""The one weighted Gauss–Newton / LM core through ``estimators.fit.gauss_newton_fit``:
priors (a known height, a previous fix), masks, both damping rules and every status."""

from __future__ import annotations

import numpy as np
import pytest
from _oracles import gauss_newton_fit_oracle
from scipy.optimize import least_squares

from trustloc import Status
from trustloc.errors import InputError
from trustloc.estimators.fit import gauss_newton_fit
from trustloc.real.solvers import gn_height


def _problem(rng, B=40, N=8, noise=0.3):
    a = rng.uniform(-20, 20, (B, N, 3))
    p = rng.uniform(-3, 3, (B, 3))
    d = np.linalg.norm(a - p[:, None], axis=-1)
    return a, p, d + noise * rng.standard_normal(d.shape), rng.uniform(0.5, 2.0, (B, N))


@pytest.mark.parametrize("damping", ["line_search", "lm"])
def test_exact_recovery_at_zero_noise(rng, damping):
    a, p, _, w = _problem(rng)
    d = np.linalg.norm(a - p[:, None], axis=-1)
    x, cost, it, st = gauss_newton_fit(a, d, w, p + rng.normal(0, 2, p.shape), n_iter=50,
                                       tol_m=1e-12, damping=damping, info=True)
    np.testing.assert_allclose(x, p, rtol=0, atol=1e-9)
    assert np.all(cost < 1e-16) and np.all(st == Status.OK) and np.all(it >= 1)


def test_line_search_agrees_with_the_oracle_and_is_the_default(rng):
    a, p, d, w = _problem(rng)
    x0 = p + rng.normal(0, 2, p.shape)
    x, c = gauss_newton_fit(a, d, w, x0, n_iter=30, tol_m=1e-10)
    xo, co = gauss_newton_fit_oracle(a, d, w, x0, n_iter=30, tol_m=1e-10)
    # plain Gauss-Newton converges linearly: rounding-level differences in the steps leave
    # the two a few 1e-8 m apart after 30 iterations (the costs agree far closer)
    np.testing.assert_allclose(x, xo, rtol=0, atol=1e-6)
    np.testing.assert_allclose(c, co, rtol=1e-10)
    x2, _ = gauss_newton_fit(a, d, w, x0, n_iter=30, tol_m=1e-10, damping="line_search")
    np.testing.assert_array_equal(x, x2)


def test_mask_equals_zero_weight_and_masked_slots_are_not_read(rng):
    a, p, d, w = _problem(rng)
    m = rng.random(w.shape) < 0.8
    m[:, :4] = True
    x0 = p + 1.0
    x1, c1 = gauss_newton_fit(a, d, np.where(m, w, 0.0), x0)
    d_nan = np.where(m, d, np.nan)
    x2, c2 = gauss_newton_fit(a, d_nan, w, x0, mask=m)
    np.testing.assert_array_equal(x1, x2)
    np.testing.assert_array_equal(c1, c2)


def test_height_prior_matches_scipy_on_the_augmented_residuals(rng):
    """3 anchors + a known height: the prior makes the fit well posed; the minimum is the
    one of scipy's least_squares on [√w (ρ − d), (z − h)/σ_h]."""
    a, p, d, w = _problem(rng, B=20, N=3, noise=0.05)
    h, sh = p[:, 2] + 0.02, 0.05
    x0 = p + rng.normal(0, 0.5, p.shape)
    x, c, _, st = gauss_newton_fit(a, d, w, x0, n_iter=100, tol_m=1e-12, damping="lm",
                                   prior_m=np.c_[np.zeros((20, 2)), h],
                                   prior_sigma_m=(np.inf, np.inf, sh), info=True)
    assert np.all(st == Status.OK)
    for i in range(20):
        def res(q, i=i):
            return np.r_[np.sqrt(w[i]) * (np.linalg.norm(q - a[i], axis=1) - d[i]),
                         (q[2] - h[i]) / sh]
        ref = least_squares(res, x0[i], xtol=1e-15, ftol=1e-15, gtol=1e-15)
        assert c[i] <= 2 * ref.cost * (1 + 1e-9) + 1e-18       # scipy's cost is F/2
        np.testing.assert_allclose(x[i], ref.x, rtol=0, atol=1e-6)


def test_previous_fix_prior_pulls_towards_it(rng):
    a, p, d, w = _problem(rng, B=10)
    prev = p + 5.0
    x_free, _ = gauss_newton_fit(a, d, w, p, n_iter=50)
    x_tight, _ = gauss_newton_fit(a, d, w, p, n_iter=50, prior_m=prev, prior_sigma_m=1e-4)
    x_loose, _ = gauss_newton_fit(a, d, w, p, n_iter=50, prior_m=prev, prior_sigma_m=1e4)
    np.testing.assert_allclose(x_tight, prev, atol=1e-3)
    np.testing.assert_allclose(x_loose, x_free, atol=1e-4)


def test_statuses_and_bad_input(rng):
    a, p, d, w = _problem(rng, B=3)
    x0 = p + 3.0
    x0[1] = np.nan
    x, c, it, st = gauss_newton_fit(a, d, w, x0, n_iter=1, tol_m=1e-12, info=True)
    assert st[1] == Status.NON_FINITE and np.isnan(c[1]) and np.isnan(x[1]).all()
    assert st[0] == Status.MAX_ITER and it[0] == 1
    _, _, _, st = gauss_newton_fit(a, d, w, x0, n_iter=100, info=True)
    assert st[0] == Status.OK
    with pytest.raises(InputError, match="'damping'"):
        gauss_newton_fit(a, d, w, x0, damping="newton")
    with pytest.raises(InputError, match="'prior_sigma_m'"):
        gauss_newton_fit(a, d, w, x0, prior_m=p, prior_sigma_m=0.0)
    with pytest.raises(InputError, match="'prior_sigma_m'"):
        gauss_newton_fit(a, d, w, x0, prior_m=p)
    with pytest.warns(DeprecationWarning):
        gauss_newton_fit(a, d, w, x0, backend="numpy")


def test_gn_height_is_the_core_with_a_height_prior(rng):
    a, p, d, _ = _problem(rng, B=1, N=3, noise=0.02)
    x0 = p[0] + 0.3
    pos, it, cost = gn_height(a[0], d[0], x0, sigma_m=0.1, height_m=p[0, 2],
                              height_sigma_m=0.05)
    ref, c2, it2, _ = gauss_newton_fit(a[0], d[0], np.full(3, 1.0 / 0.1 ** 2), x0, n_iter=200,
                                       tol_m=1e-6, damping="lm", info=True,
                                       prior_m=(0, 0, p[0, 2]),
                                       prior_sigma_m=(np.inf, np.inf, 0.05))
    np.testing.assert_array_equal(pos, ref)
    assert (it, cost) == (int(it2), float(c2))
    assert np.linalg.norm(pos - p[0]) < 0.2


def test_gauss_newton_fit_numpy_is_a_deprecated_alias(rng):
    from trustloc.estimators.fit import gauss_newton_fit_numpy

    a, p, d, w = _problem(rng, B=5)
    with pytest.warns(DeprecationWarning, match="gauss_newton_fit_numpy"):
        x, c = gauss_newton_fit_numpy(a, d, w, p + 1.0)
    x2, c2 = gauss_newton_fit(a, d, w, p + 1.0)
    np.testing.assert_array_equal(x, x2)
    np.testing.assert_array_equal(c, c2)
