"""Error models: ranging, position, combined error, reference table, uniform-σ PDF."""

from __future__ import annotations

import itertools
import time

import numpy as np
import pytest
from scipy import integrate, stats

from trustloc.attacks import SEC_VI_C
from trustloc.errors import ConfigError, InputError
from trustloc.models import combined as cm
from trustloc.models import position as pm
from trustloc.models import ranging as rm


# ------------------------------------------------------------------------------- ranging
def test_pathloss_defaults_and_mean_rssi():
    m = rm.RangingModel()
    assert (m.n_p, m.d0_m, m.p0_dbm, m.sigma_r_min_db, m.sigma_r_max_db) == (3.0, 1.0, -30.0,
                                                                              0.5, 2.0)
    assert m.log_base == "e"
    # natural-log reading (default): -30 - 30 ln(d)
    np.testing.assert_allclose(rm.mean_rssi_dbm([1.0, np.e, np.e**2]), [-30.0, -60.0, -90.0],
                               rtol=0, atol=1e-12)
    # textbook dB reading: -30 - 30 log10(d)
    m10 = rm.RangingModel(log_base="10")
    np.testing.assert_allclose(rm.mean_rssi_dbm([1.0, 10.0, 100.0], m10), [-30.0, -60.0, -90.0],
                               rtol=0, atol=1e-12)
    # the two readings differ only by kappa: log10 = natural log with σ_r scaled by ln 10
    assert m10.kappa == pytest.approx(np.log(10.0) * m.kappa, rel=1e-14)
    with pytest.raises(ValueError, match="'log_base'"):
        rm.RangingModel(log_base="2")


@pytest.mark.parametrize("base", ["e", "10"])
def test_range_inversion_both_log_readings(base):
    m = rm.RangingModel(log_base=base)
    d = np.array([0.7, 3.0, 42.0, 150.0])
    np.testing.assert_allclose(rm.range_from_rssi(rm.mean_rssi_dbm(d, m), m), d, rtol=1e-13)
    rng = np.random.default_rng(3)
    r1 = rm.measure_range(d, rng, m, sigma_r_db=1.5)
    rng = np.random.default_rng(3)
    r2 = rm.range_from_rssi(rm.rssi_dbm(d, rng, m, sigma_r_db=1.5), m)
    np.testing.assert_allclose(r1, r2, rtol=1e-12)


def test_range_from_rssi_inverts_mean_pathloss():
    d = np.array([0.7, 3.0, 42.0, 150.0])
    np.testing.assert_allclose(rm.range_from_rssi(rm.mean_rssi_dbm(d)), d, rtol=1e-13)


def test_measure_range_equals_rssi_then_inversion():
    d = np.linspace(1.0, 100.0, 50)
    r1 = rm.measure_range(d, np.random.default_rng(7))
    r2 = rm.range_from_rssi(rm.rssi_dbm(d, np.random.default_rng(7)))
    np.testing.assert_allclose(r1, r2, rtol=1e-12)
    assert rm.measure_range(0.0, np.random.default_rng(0)) == 0.0


@pytest.mark.parametrize("shape", [(), (7,), (3, 50_000)])
def test_measure_range_blocks_on_threads_equal_the_plain_expression(shape):
    """In-place, blocked, threaded arithmetic: the plain draws and formula, bit for bit."""
    m = rm.RangingModel()
    d = np.random.default_rng(1).uniform(0.0, 80.0, shape)
    rng = np.random.default_rng(5)
    sig = rng.uniform(m.sigma_r_min_db, m.sigma_r_max_db, size=shape)
    plain = d * np.exp(-m.kappa * (sig * rng.standard_normal(shape)))
    for threads in (1, 3):
        got = rm.measure_range(d, np.random.default_rng(5), m, threads=threads)
        np.testing.assert_array_equal(got, plain)
        assert np.shape(got) == shape
    # σ_r given (broadcast): the same noise draws, no σ_r draw
    rng = np.random.default_rng(6)
    plain = d * np.exp(-m.kappa * (1.25 * rng.standard_normal(shape)))
    got = rm.measure_range(d, np.random.default_rng(6), m, sigma_r_db=1.25, threads=2)
    np.testing.assert_array_equal(got, plain)


def test_sigma_r_redrawn_per_link(rng):
    s = rm.sample_sigma_r((20000,), rng)
    assert s.min() >= 0.5 and s.max() <= 2.0
    assert stats.kstest(s, stats.uniform(0.5, 1.5).cdf).pvalue > 1e-3


def test_lognormal_moments_against_quadrature():
    m = rm.RangingModel()
    k = m.kappa
    a, b = m.sigma_r_min_db, m.sigma_r_max_db
    e1 = integrate.quad(lambda s: np.exp(0.5 * k * k * s * s), a, b)[0] / (b - a)
    e2 = integrate.quad(lambda s: np.exp(2.0 * k * k * s * s), a, b)[0] / (b - a)
    m1, m2 = rm.lognormal_factor_moments(m)
    np.testing.assert_allclose([m1, m2], [e1, e2], rtol=1e-12)
    # a degenerate (fixed) σ_r gives the plain log-normal moments
    f = rm.RangingModel(sigma_r_min_db=1.0, sigma_r_max_db=1.0)
    np.testing.assert_allclose(rm.lognormal_factor_moments(f),
                               [np.exp(0.5 * k * k), np.exp(2 * k * k)], rtol=1e-12)


@pytest.mark.parametrize("dist_m", [5.0, 50.0, 100.0])
def test_range_error_monte_carlo_vs_closed_form(dist_m):
    rng = np.random.default_rng(int(dist_m))
    n = 200_000
    err = rm.measure_range(np.full(n, dist_m), rng) - dist_m
    mean, std = rm.range_error_moments(dist_m)
    # mean: 5 standard errors; std: 2 % (its standard error is ~0.2 % here)
    assert abs(err.mean() - mean) < 5 * std / np.sqrt(n)
    np.testing.assert_allclose(err.std(), std, rtol=0.02)
    assert mean > 0  # small positive mean of the log-normal inversion


def test_range_error_grows_linearly():
    mean, std = rm.range_error_moments([10.0, 20.0, 40.0])
    np.testing.assert_allclose(std / [10.0, 20.0, 40.0], std[0] / 10.0, rtol=1e-12)
    np.testing.assert_allclose(mean / [10.0, 20.0, 40.0], mean[0] / 10.0, rtol=1e-12)


@pytest.mark.parametrize("kw, name", [({"n_p": 0.0}, "n_p"), ({"d0_m": -1.0}, "d0_m"),
                                      ({"sigma_r_min_db": 3.0}, "sigma_r_max_db")])
def test_ranging_model_bad_params(kw, name):
    with pytest.raises(ConfigError, match=f"The '{name}' parameter of RangingModel must be"):
        rm.RangingModel(**kw)


def test_ranging_bad_input(rng):
    with pytest.raises(InputError, match="'dist_m' parameter of mean_rssi_dbm must be > 0"):
        rm.mean_rssi_dbm([1.0, 0.0])
    with pytest.raises(InputError, match="'true_dist_m' parameter of measure_range"):
        rm.measure_range([-1.0], rng)
    with pytest.raises(InputError, match="finite"):
        rm.measure_range([np.nan], rng)
    with pytest.raises(InputError, match="'model' parameter of measure_range"):
        rm.measure_range([1.0], rng, model="x")


# ------------------------------------------------------------------------------ position
def test_position_reading_variance(rng):
    m = pm.PositionErrorModel()
    assert m.sigma_p_reading == "variance"
    s = m.sample_sigma((30000,), rng)
    assert stats.kstest(s**2, stats.uniform(0.1, 2.9).cdf).pvalue > 1e-3
    np.testing.assert_allclose(m.sigma_p_min_m, np.sqrt(0.1), rtol=1e-15)
    np.testing.assert_allclose(m.sigma_p_max_m, np.sqrt(3.0), rtol=1e-15)
    assert s.min() >= m.sigma_p_min_m


def test_position_reading_std(rng):
    m = pm.PositionErrorModel(sigma_p_reading="std")
    s = m.sample_sigma((30000,), rng)
    assert stats.kstest(s, stats.uniform(0.1, 2.9).cdf).pvalue > 1e-3
    assert m.sigma_p_min_m == 0.1 and m.sigma_p_max_m == 3.0


@pytest.mark.parametrize("reading", ["variance", "std"])
def test_position_quadrature_moments(reading):
    m = pm.PositionErrorModel(sigma_p_reading=reading)
    sig, w = m.quadrature(16)
    np.testing.assert_allclose(w.sum(), 1.0, rtol=1e-14)
    np.testing.assert_allclose(np.sum(w * sig**2), m.mean_sigma2_m2(), rtol=1e-12)


def test_perturb_covariance(rng):
    n = 200_000
    p = np.zeros((n, 3))
    q = pm.perturb_position(p, 1.5, rng)
    cov = np.cov(q.T)
    np.testing.assert_allclose(cov, np.eye(3) * 1.5**2 / 3.0, atol=0.02)
    assert np.all(p == 0)  # input untouched
    # per-point σ broadcast over the batch, zero σ leaves the point unchanged
    q2 = pm.PositionErrorModel().perturb(np.ones((2, 4, 3)), np.zeros((2, 4)), rng)
    np.testing.assert_array_equal(q2, np.ones((2, 4, 3)))


def test_position_bad_input(rng):
    with pytest.raises(ConfigError, match="'sigma_p_reading' parameter of PositionErrorModel"):
        pm.PositionErrorModel(sigma_p_reading="power")
    with pytest.raises(ConfigError, match="'high' parameter of PositionErrorModel"):
        pm.PositionErrorModel(low=2.0, high=1.0)
    with pytest.raises(InputError, match="'sigma_p_m' parameter of perturb_position must "
                                         "broadcast"):
        pm.perturb_position(np.zeros((4, 3)), np.ones(5), rng)
    with pytest.raises(InputError, match="'pos_m' parameter of perturb_position"):
        pm.perturb_position(np.zeros((4, 2)), 1.0, rng)


# ------------------------------------------------------------------------------ combined
def test_noncentral_chi3_mean_against_quadrature_and_limits():
    for d, s in [(0.3, 1.0), (5.0, 1.0), (40.0, 0.5), (1.0, 3.0)]:
        # E‖d u + e‖ = s E[√X] with X ~ non-central χ²(3, (d/s)²): 1-D quadrature of the
        # scipy density, independent of the closed form
        lam2 = (d / s) ** 2
        hi = stats.ncx2.ppf(1 - 1e-14, 3, lam2)
        ref = s * integrate.quad(lambda x, nc=lam2: np.sqrt(x) * stats.ncx2.pdf(x, 3, nc), 0, hi,
                                 epsabs=1e-12, epsrel=1e-11, limit=200)[0]
        np.testing.assert_allclose(cm.noncentral_chi3_mean(d, s), ref, rtol=1e-8)
    np.testing.assert_allclose(cm.noncentral_chi3_mean(0.0, 2.0), 4 * np.sqrt(2 / np.pi),
                               rtol=1e-14)
    np.testing.assert_allclose(cm.noncentral_chi3_mean(7.0, 0.0), 7.0, rtol=0)
    assert cm.noncentral_chi3_mean(0.0, 0.0) == 0.0
    # continuity at tiny distances
    np.testing.assert_allclose(cm.noncentral_chi3_mean(1e-9, 1.0), 2 * np.sqrt(2 / np.pi),
                               rtol=1e-9)


@pytest.mark.parametrize("dist_m, sigma_p_m", [(1.0, 1.5), (20.0, 1.0), (60.0, 1.7),
                                               (120.0, 0.3), (3.0, 0.0)])
def test_link_moments_vs_monte_carlo(dist_m, sigma_p_m):
    rng = np.random.default_rng(int(dist_m * 10 + sigma_p_m * 100))
    n = 200_000
    eps = cm.sample_link_error(np.full(n, dist_m), sigma_p_m, rng)
    mu, sig = cm.link_error_moments(dist_m, sigma_p_m)
    assert abs(eps.mean() - mu) < 5 * sig / np.sqrt(n)
    np.testing.assert_allclose(eps.std(), sig, rtol=0.02)


def test_table_builds_fast_and_is_cached():
    t0 = time.perf_counter()
    tab = cm.ErrorTable.build()
    assert time.perf_counter() - t0 < 1.0
    assert tab.dist_m[0] == 0.5 and tab.dist_m[-1] == 150.0
    assert tab.sigma_p_m[0] == 0.0 and tab.sigma_p_m[-1] == 4.0
    assert cm.default_table() is cm.default_table()
    with pytest.raises(ValueError):
        tab.mu_f_m[0, 0] = 1.0  # read-only


def test_table_interpolation_matches_closed_form(rng):
    tab = cm.default_table()
    d = rng.uniform(0.5, 150.0, 50_000)
    s = rng.uniform(0.0, 4.0, 50_000)
    mu, sig = tab.lookup(d, s)
    mu_x, sig_x = cm.link_error_moments(d, s)
    np.testing.assert_allclose(mu, mu_x, rtol=0, atol=0.01)
    np.testing.assert_allclose(sig, sig_x, rtol=0.03, atol=0.003)
    # grid nodes are exact, points outside the grid use the closed form
    i, j = 37, 11
    np.testing.assert_allclose(tab.lookup(tab.dist_m[i], tab.sigma_p_m[j]),
                               (tab.mu_f_m[i, j], tab.sigma_f_m[i, j]), rtol=1e-12)
    out_d = np.array([0.1, 200.0, 10.0])
    out_s = np.array([1.0, 1.0, 6.0])
    np.testing.assert_allclose(np.array(tab.lookup(out_d, out_s)),
                               np.array(cm.link_error_moments(out_d, out_s)), rtol=1e-14)


def test_table_vs_monte_carlo():
    rng = np.random.default_rng(3)
    for d, s in [(8.0, 1.2), (45.0, 0.5), (90.0, 1.7)]:
        eps = cm.sample_link_error(np.full(100_000, d), s, rng)
        mu, sig = cm.link_stats(d, s)
        assert abs(eps.mean() - mu) < 5 * sig / np.sqrt(eps.size)
        np.testing.assert_allclose(eps.std(), sig, rtol=0.025)


def test_table_lookup_shapes_and_errors():
    mu, sig = cm.link_stats(np.full((4, 6), 10.0), np.full(6, 1.0))
    assert mu.shape == sig.shape == (4, 6)
    # a negative measured range is looked up at distance 0 (the true distance is >= 0)
    np.testing.assert_array_equal(cm.link_stats([-1.0], [1.0]), cm.link_stats([0.0], [1.0]))
    with pytest.raises(InputError, match="'sigma_p_m' parameter of ErrorTable.lookup must "
                                         "broadcast"):
        cm.link_stats(np.ones(4), np.ones(3))


def test_uniform_sigma_pdf_integrates_to_one_and_methods_agree():
    a, b = 0.5, 3.0
    total = integrate.quad(lambda x: cm.uniform_sigma_gaussian_pdf(x, a, b), -40, 40,
                           points=[0.0], limit=200)[0]
    np.testing.assert_allclose(total, 1.0, rtol=1e-8)
    x = np.linspace(-12, 12, 97)
    np.testing.assert_allclose(cm.uniform_sigma_gaussian_pdf(x, a, b),
                               cm.uniform_sigma_gaussian_pdf(x, a, b, method="e1"),
                               rtol=1e-8, atol=1e-16)
    # at the centre: ln(b/a)/((b-a)√(2π))
    np.testing.assert_allclose(cm.uniform_sigma_gaussian_pdf(0.0, a, b),
                               np.log(b / a) / ((b - a) * np.sqrt(2 * np.pi)), rtol=1e-10)


def test_uniform_sigma_pdf_matches_histogram(rng):
    a, b, mu = 1.0, 4.0, 0.5
    n = 400_000
    x = mu + rng.uniform(a, b, n) * rng.standard_normal(n)
    edges = np.linspace(-10, 11, 43)
    counts, _ = np.histogram(x, edges)
    prob = np.array([integrate.quad(lambda t: cm.uniform_sigma_gaussian_pdf(t, a, b, mu_m=mu),
                                    lo, hi)[0] for lo, hi in itertools.pairwise(edges)])
    expected = n * prob
    # every bin within 5 Poisson standard deviations (+1 count)
    assert np.all(np.abs(counts - expected) <= 5 * np.sqrt(expected) + 1)


def test_fit_uniform_sigma_recovers_parameters(rng):
    a, b = 0.8, 2.5
    n = 1_000_000
    x = rng.uniform(a, b, n) * rng.standard_normal(n)
    fa, fb = cm.fit_uniform_sigma(x, mu_m=0.0)
    np.testing.assert_allclose([fa, fb], [a, b], atol=0.08)
    # a pure Gaussian gives a = b
    fa, fb = cm.fit_uniform_sigma(rng.standard_normal(n) * 2.0, mu_m=0.0)
    assert fb - fa < 0.15 and abs(fb - 2.0) < 0.05


def test_pooled_moments_vs_monte_carlo():
    rng = np.random.default_rng(11)
    for cov in (10.0, 50.0):
        ed, em = cm.sample_pooled_errors(cov, 300_000, rng)
        mean, std = cm.pooled_error_moments(cov)
        assert abs(em.mean() - mean) < 5 * std / np.sqrt(em.size)
        np.testing.assert_allclose(em.std(), std, rtol=0.015)
        rmean, rstd = cm.pooled_range_error_moments(cov)
        assert abs(ed.mean() - rmean) < 5 * rstd / np.sqrt(ed.size)
        np.testing.assert_allclose(ed.std(), rstd, rtol=0.015)
    ed, em = cm.sample_pooled_errors(30.0, 300_000, rng, distance_law="uniform",
                                     position=pm.PositionErrorModel(sigma_p_reading="std"))
    np.testing.assert_allclose(em.std(), cm.sigma_m_vs_coverage(
        30.0, distance_law="uniform", position=pm.PositionErrorModel(sigma_p_reading="std")),
        rtol=0.015)


def test_sigma_m_grows_with_coverage():
    cov = np.arange(5.0, 101.0, 5.0)
    s = cm.sigma_m_vs_coverage(cov)
    assert s.shape == cov.shape
    assert np.all(np.diff(s) > 0)
    # large coverage: dominated by the ranging error, linear in R
    _, rstd = cm.pooled_range_error_moments(100.0)
    np.testing.assert_allclose(s[-1], rstd, rtol=0.05)


def test_combined_bad_input():
    with pytest.raises(InputError, match="'coverage_m' parameter of pooled_error_moments"):
        cm.sigma_m_vs_coverage([0.0, 5.0])
    with pytest.raises(InputError, match="'distance_law' parameter of pooled_error_moments"):
        cm.sigma_m_vs_coverage(5.0, distance_law="shell")
    with pytest.raises(InputError, match="'b_m' parameter of uniform_sigma_gaussian_pdf"):
        cm.uniform_sigma_gaussian_pdf([0.0], 2.0, 1.0)
    with pytest.raises(InputError, match="'method' parameter of uniform_sigma_gaussian_pdf"):
        cm.uniform_sigma_gaussian_pdf([0.0], 1.0, 2.0, method="mc")


def test_defaults_match_paper_golden_values():
    import json
    from pathlib import Path

    from trustloc import bounds
    from trustloc.experiments import get

    gold = json.loads((Path(__file__).parent / "data" / "paper_models_bounds.json")
                      .read_text(encoding="utf-8"))
    pl = gold["pathloss"]
    m = rm.RangingModel()
    assert (m.n_p, m.d0_m, m.p0_dbm, m.sigma_r_min_db, m.sigma_r_max_db) == (
        pl["n_p"], pl["d0_m"], pl["p0_dbm"], pl["sigma_r_min_db"], pl["sigma_r_max_db"])
    pe = gold["position_error"]
    assert (pm.PositionErrorModel().low, pm.PositionErrorModel().high) == (pe["low"], pe["high"])
    at = gold["attack"]
    ap = SEC_VI_C                  # the one attack type (trustloc.attacks), Sec. VI-C values
    assert (ap.sigma_j2, ap.sigma_m2, list(ap.bias_vector_m)) == (
        at["sigma_j2_m2"], at["sigma_m2_m2"], at["bias_m"])
    assert bounds.crlb_paper_closed_form(1.0, 1) == gold["closed_form"]["factor"]
    alt = gold["altitude"]
    exp = get("crlb-altitude")
    cells = exp.cells(exp.config())
    rz = sorted(c["r_z_m"] for c in cells if c["kind"] == "cap")
    assert (rz[0], rz[-1]) == (alt["r_z_min_m"], alt["r_z_max_m"])
    assert exp.config().n_rep == alt["repetitions"]
    assert get("crlb-coverage").config().n_rep == gold["crlb_coverage"]["repetitions"]
    exp = get("error-model")
    cov = [c["coverage_m"] for c in exp.cells(exp.config()) if c["kind"] == "coverage"]
    em = gold["error_model"]
    assert (min(cov), max(cov)) == (em["coverage_min_m"], em["coverage_max_m"])


def test_models_shape_and_degenerate_input_errors(rng):
    """Bad shapes and zero-spread samples raise InputError naming the parameter."""
    with pytest.raises(InputError, match="'sigma_r_db' parameter of measure_range must be "
                                         "broadcastable"):
        rm.measure_range(np.ones(3), rng, sigma_r_db=np.ones(2))
    with pytest.raises(InputError, match="'sigma_r_db' parameter of measure_range"):
        rm.measure_range(np.ones(3), rng, sigma_r_db=np.ones((2, 3)))
    with pytest.raises(InputError, match="'sigma_r_db' parameter of rssi_dbm must be "
                                         "broadcastable"):
        rm.rssi_dbm(np.ones(3), rng, sigma_r_db=np.ones(2))
    # per-link σ_r that does broadcast still works
    assert rm.measure_range(np.ones((2, 3)), rng, sigma_r_db=np.ones(3)).shape == (2, 3)
    with pytest.raises(InputError, match="'sigma_p_m' parameter of link_error_moments must "
                                         "broadcast"):
        cm.link_error_moments(np.ones(3), np.ones(2))
    with pytest.raises(InputError, match="'sigma_p_m' parameter of sample_link_error must "
                                         "broadcast"):
        cm.sample_link_error(np.ones(3), np.ones(2), rng)
    with pytest.raises(InputError, match="'samples_m' parameter of fit_uniform_sigma"):
        cm.fit_uniform_sigma([1.5, 1.5, 1.5])
    with pytest.raises(InputError, match="'samples_m' parameter of fit_uniform_sigma"):
        cm.fit_uniform_sigma([0.0, 0.0], mu_m=0.0)
    with pytest.raises(InputError, match="'counts' parameter of fit_uniform_sigma_binned"):
        cm.fit_uniform_sigma_binned([-1.0, 0.0, 1.0], [0, 0])
    with pytest.raises(InputError, match="'m2' parameter of fit_uniform_sigma_moments"):
        cm.fit_uniform_sigma_moments(0.0, 0.0)
    with pytest.raises(InputError, match="'m4' parameter of fit_uniform_sigma_moments"):
        cm.fit_uniform_sigma_moments(1.0, np.nan)
