"""Baseline detectors: WDOC, TWDOC, recursive (paper baselines) and RAIM, Huber, RANSAC.

Static batches of targets with honest Gaussian ranges (σ^f known exactly) and, where stated,
one gross outlier link (+12 m, i.e. 12–40 σ). Tolerances are explicit and stated per test;
rates are compared with binomial allowances of at least 4 standard deviations.
"""

from __future__ import annotations

import numpy as np
import pytest
from _oracles import gauss_newton_fit_oracle, hypotheses_oracle, oracle_kernels

from trustloc.detectors.base import DetectionContext
from trustloc.detectors.doc import TWDOCDetector, WDOCDetector, degree_of_consistency
from trustloc.detectors.recursive import RecursiveDetector
from trustloc.detectors.robust import (
    HuberDetector,
    RAIMDetector,
    RANSACDetector,
    _hypotheses_nb,
    minimal_subsets,
    prepare_links,
)
from trustloc.errors import ConfigError, InputError
from trustloc.estimators import GEOMETRY_RTOL, ls
from trustloc.estimators._kernels import NO_PRIOR
from trustloc.estimators.fit import LINE_SEARCH, gauss_newton_fit, ls_start
from trustloc.types import Links

OUTLIER_SLOT = 5
OUTLIER_M = 12.0


def make_batch(rng, B=200, N=20, outlier_m=0.0, drop=0.0):
    """Targets at the origin area, anchors 10–50 m away, σ^f ~ U(0.3, 1.0) m."""
    tgt = rng.uniform(-5.0, 5.0, (B, 3))
    u = rng.normal(size=(B, N, 3))
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    anchors = tgt[:, None] + u * rng.uniform(10.0, 50.0, (B, N, 1))
    sig = rng.uniform(0.3, 1.0, (B, N))
    rng_m = np.linalg.norm(anchors - tgt[:, None], axis=-1) + rng.normal(size=(B, N)) * sig
    if outlier_m:
        rng_m[:, OUTLIER_SLOT] += outlier_m
    mask = np.ones((B, N), dtype=bool)
    if drop:
        mask = rng.random((B, N)) > drop
        mask[:, :8] = True          # at least 8 links per target
        mask[:, OUTLIER_SLOT] = True
    links = Links.create(anchors, np.abs(rng_m), np.ones((B, N)), mask=mask)
    ctx = DetectionContext(mu_f_m=np.zeros((B, N)), sigma_f_m=sig)
    return tgt, links, ctx


ALL = [WDOCDetector, TWDOCDetector, RecursiveDetector, RAIMDetector, HuberDetector,
       RANSACDetector]
#: largest acceptable fraction of honest links flagged without outliers (σ known exactly):
#: the residual tests' nominal rates are 5 % (recursive, |z| > 1.96), ~2.5 % (DOC < 0.05),
#: p_fa / N (RAIM) and 0.27 % (|z| > 3: Huber, RANSAC)
CLEAN_FLAG_MAX = {"wdoc": 0.06, "twdoc": 0.03, "recursive": 0.08, "raim": 0.01,
                  "huber": 0.01, "ransac": 0.01}
#: with one gross outlier: (detector, max honest flag rate, max median distance to the clean
#: fit in m, max mean weight of the outlier). The one-round recursive approach tests against
#: a first estimate the outlier pulled by ~1.4 m, so it flags many honest links and recovers
#: only part of the way (the paper's criticism); three rounds recover.
OUTLIER_CASES = [
    (WDOCDetector(), 0.08, 0.35, 0.05),
    (TWDOCDetector(), 0.04, 0.35, 0.05),
    (RecursiveDetector(), 0.35, 0.60, 0.05),
    (RecursiveDetector(n_rounds=3), 0.12, 0.30, 0.05),
    (RAIMDetector(), 0.01, 0.35, 0.05),
    (HuberDetector(), 0.02, 0.35, 0.12),       # Huber weight c/|z| ~ 0.07 at z ~ 18
    (HuberDetector(loss="cauchy"), 0.02, 0.35, 0.05),
    (RANSACDetector(), 0.02, 0.35, 0.05),
    (RANSACDetector(score="lts"), 0.02, 0.35, 0.05),
]


def run(det, links, ctx):
    w, st = det.weights(det.init_state(links.batch_size, links.n_slots), links, ctx)
    flags, _ = det.update(st, links, np.full((links.batch_size, 3), np.nan), ctx)
    return w, flags


def refit(links, ctx, weights, x0):
    a, rho, sig, _ = prepare_links(links, ctx, "test")
    return gauss_newton_fit(a, rho, weights / sig ** 2, x0, n_iter=20)[0]


@pytest.mark.parametrize("det,honest_max,dist_max,w_max", OUTLIER_CASES,
                         ids=lambda v: repr(v) if not isinstance(v, float) else "")
def test_flags_gross_outlier_and_recovers_clean_solution(det, honest_max, dist_max, w_max):
    rng = np.random.default_rng(7)
    tgt, links, ctx = make_batch(rng, outlier_m=OUTLIER_M)
    w, flags = run(det, links, ctx)
    assert flags[:, OUTLIER_SLOT].mean() >= 0.95
    honest = np.delete(flags, OUTLIER_SLOT, axis=1)
    assert honest.mean() <= honest_max
    # the weighted fit lands on the clean (outlier-free) solution
    clean_w = np.ones(links.mask.shape)
    clean_w[:, OUTLIER_SLOT] = 0.0
    x_clean = refit(links, ctx, clean_w, tgt)
    x_all = refit(links, ctx, np.ones(links.mask.shape), tgt)
    x_det = refit(links, ctx, w, tgt)
    d_det = np.median(np.linalg.norm(x_det - x_clean, axis=-1))
    d_all = np.median(np.linalg.norm(x_all - x_clean, axis=-1))   # ~1.4 m
    assert d_det <= dist_max
    assert d_det <= 0.45 * d_all
    assert w[:, OUTLIER_SLOT].mean() <= w_max


@pytest.mark.parametrize("cls", ALL, ids=lambda c: c.name)
def test_few_flags_without_outliers_and_weight_contract(cls):
    rng = np.random.default_rng(11)
    _, links, ctx = make_batch(rng, drop=0.3)
    det = cls()
    w, flags = run(det, links, ctx)
    assert w.shape == links.mask.shape and flags.shape == links.mask.shape
    assert np.all((w >= 0.0) & (w <= 1.0))
    assert np.all(w[~links.mask] == 0.0) and not np.any(flags[~links.mask])
    rate = flags[links.mask].mean()
    assert rate <= CLEAN_FLAG_MAX[det.name], rate


@pytest.mark.parametrize("cls", ALL, ids=lambda c: c.name)
def test_batched_equals_per_target(cls):
    rng = np.random.default_rng(3)
    _, links, ctx = make_batch(rng, B=6, outlier_m=OUTLIER_M, drop=0.2)
    det = cls()
    w, flags = run(det, links, ctx)
    for b in range(links.batch_size):
        lb = Links.create(links.anchor_pos_m[b:b + 1], links.range_m[b:b + 1],
                          links.sigma_p_m[b:b + 1], mask=links.mask[b:b + 1])
        cb = DetectionContext(mu_f_m=ctx.mu_f_m[b:b + 1], sigma_f_m=ctx.sigma_f_m[b:b + 1])
        wb, fb = run(det, lb, cb)
        np.testing.assert_allclose(wb[0], w[b], rtol=0, atol=1e-7)
        np.testing.assert_array_equal(fb[0], flags[b])


def test_raim_false_alarm_rate_matches_p_fa():
    """First chi-square test on honest Gaussian ranges fails with probability p_fa.

    4000 targets, N = 10 (7 dof): the binomial standard deviation of the rate is 0.0034 at
    p_fa = 0.05; allow 4 of them plus 0.005 for the linearisation of the range model.
    """
    rng = np.random.default_rng(2024)
    _, links, ctx = make_batch(rng, B=4000, N=10)
    for p_fa in (0.05, 0.2):
        det = RAIMDetector(p_fa=p_fa, max_exclusions=0)
        _, _, alarm = det.fde(links, ctx)
        sd = np.sqrt(p_fa * (1 - p_fa) / alarm.size)
        assert abs(alarm.mean() - p_fa) <= 4 * sd + 0.005, (p_fa, alarm.mean())


def test_raim_stops_at_min_links_and_alarms():
    rng = np.random.default_rng(5)
    _, links, ctx = make_batch(rng, B=50, N=6)
    r = links.range_m.copy()
    r[:, :3] += np.array([15.0, -20.0, 25.0])      # half the links lie: cannot be repaired
    bad = Links.create(links.anchor_pos_m, np.abs(r), links.sigma_p_m)
    active, _, alarm = RAIMDetector(min_links=5).fde(bad, ctx)
    assert np.all(active.sum(-1) >= 4)
    assert alarm.mean() > 0.5


def test_recursive_uses_the_trackers_first_estimate():
    rng = np.random.default_rng(9)
    tgt, links, ctx = make_batch(rng, B=50, outlier_m=OUTLIER_M)
    calls = []

    class Est:
        def __init__(self, p):
            self.position_m = p

    def estimate_with(w):
        calls.append(np.array(w))
        return Est(tgt)           # a tracker that happens to be exactly right

    ctx2 = DetectionContext(mu_f_m=ctx.mu_f_m, sigma_f_m=ctx.sigma_f_m,
                            estimate_with=estimate_with)
    det = RecursiveDetector(flagged_weight=0.25)
    w, flags = run(det, links, ctx2)
    assert len(calls) == 1 and np.all(calls[0] == 1.0)
    assert flags[:, OUTLIER_SLOT].all()
    assert set(np.unique(w)) <= {0.25, 1.0}
    # honest links tested at the true position: |z| > 1.96 for about 5 %
    assert np.delete(flags, OUTLIER_SLOT, axis=1).mean() <= 0.05 + 4 * np.sqrt(0.05 * 0.95 / 950)


def test_doc_pvalues_uniform_when_honest_and_tiny_for_outlier():
    """Honest Gaussian links: the leave-one-out p-value DOC is ~U(0, 1) (4000 values; the
    5 % tail within 0.015 of 0.05); a +30 m outlier gets DOC ~ 0."""
    rng = np.random.default_rng(1)
    tgt, links, ctx = make_batch(rng, B=200)
    a, rho, sig, mask = prepare_links(links, ctx, "test")
    doc, _ = degree_of_consistency(a, rho, sig, mask, tgt, kernel="pvalue")
    assert np.all((doc >= 0) & (doc <= 1))
    assert abs(np.median(doc) - 0.5) < 0.05
    assert abs(np.mean(doc < 0.05) - 0.05) < 0.015
    tgt, links, ctx = make_batch(rng, B=100, outlier_m=30.0)
    a, rho, sig, mask = prepare_links(links, ctx, "test")
    doc, _ = degree_of_consistency(a, rho, sig, mask, tgt, kernel="gaussian")
    assert np.median(doc[:, OUTLIER_SLOT]) < 1e-6


def test_ransac_kernel_matches_numpy_reference():
    rng = np.random.default_rng(4)
    _, links, ctx = make_batch(rng, B=40, N=12, outlier_m=OUTLIER_M, drop=0.2)
    a, rho, sig, mask = prepare_links(links, ctx, "test")
    idx, _ = minimal_subsets(mask, 24, np.random.default_rng(0))
    for mode in (0, 1):
        x_ref, s_ref = hypotheses_oracle(a, rho, sig, mask, idx, 3.0, 2, mode)
        x_nb, s_nb = _hypotheses_nb(a, rho, sig, mask, idx.astype(np.int64), 3.0, 2, mode,
                                    LINE_SEARCH, NO_PRIOR)
        np.testing.assert_allclose(s_nb, s_ref, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(x_nb, x_ref, rtol=0, atol=1e-8)


def test_minimal_subsets_use_only_valid_distinct_slots():
    rng = np.random.default_rng(0)
    mask = rng.random((30, 9)) > 0.4
    mask[:, :4] = True
    idx, ok = minimal_subsets(mask, 50, rng)
    assert ok.all()
    assert np.all(np.take_along_axis(np.repeat(mask[:, None], 50, 1), idx, -1))
    assert np.all(np.diff(idx, axis=-1) > 0)


def test_ls_start_exact_at_zero_noise_and_degenerate_flag(rng):
    a = rng.uniform(-20, 20, (5, 8, 3))
    p = rng.uniform(-3, 3, (5, 3))
    d = np.linalg.norm(a - p[:, None], axis=-1)
    x, ok = ls_start(a, d, np.ones((5, 8)))
    assert ok.all()
    np.testing.assert_allclose(x, p, rtol=0, atol=1e-8)
    a_flat = a.copy()
    a_flat[..., 2] = 0.0
    a_line = a_flat.copy()
    a_line[..., 1] = 0.0
    for bad in (a_flat, a_line):
        x2, ok2 = ls_start(bad, d, np.ones((5, 8)))
        assert not ok2.any() and np.all(np.isnan(x2))
    _, ok3 = ls_start(a, d, np.r_[1, 1, 1, 0, 0, 0, 0, 0][None].repeat(5, 0))
    assert not ok3.any()


def test_ls_start_is_the_estimators_ls_with_one_degeneracy_test(rng):
    """The detectors' and MAGD's start is estimators.wls's solution and status, and weight
    0 is the same as a masked link."""
    a = rng.uniform(-20, 20, (50, 7, 3))
    a[:10, :, 2] = 1e-9 * rng.standard_normal((10, 7))     # nearly coplanar: degenerate
    p = rng.uniform(-3, 3, (50, 3))
    d = np.linalg.norm(a - p[:, None], axis=-1) + 0.1 * rng.standard_normal((50, 7))
    w = rng.uniform(0.5, 2.0, (50, 7)) * (rng.random((50, 7)) < 0.8)
    x, ok = ls_start(a, d, w)
    ref = ls(a, d, mask=w > 0)
    np.testing.assert_array_equal(ok, ref.status == 0)
    assert not ok[:10].any() and ok[10:].sum() > 20
    x_m, _ = ls_start(a, d, (w > 0).astype(float))
    np.testing.assert_allclose(x_m[ok], ref.position_m[ok], rtol=0, atol=1e-9)
    with oracle_kernels():
        x_np, ok_np = ls_start(a, d, w)
    np.testing.assert_allclose(x_np[ok & ok_np], x[ok & ok_np], rtol=0, atol=1e-7)
    assert GEOMETRY_RTOL == 1e-6


def test_gauss_newton_fit_backends_agree(rng):
    a = rng.uniform(-20, 20, (30, 9, 3))
    p = rng.uniform(-3, 3, (30, 3))
    rho = np.linalg.norm(a - p[:, None], axis=-1) + 0.3 * rng.standard_normal((30, 9))
    w = rng.uniform(0.5, 2.0, (30, 9))
    x0 = p + rng.normal(0, 2.0, (30, 3))
    x1, c1 = gauss_newton_fit(a, rho, w, x0, n_iter=15)
    x2, c2 = gauss_newton_fit_oracle(a, rho, w, x0, n_iter=15)
    # both stop once a step is below tol_m = 1e-7 m: they agree to that scale
    np.testing.assert_allclose(x1, x2, rtol=0, atol=1e-6)
    np.testing.assert_allclose(c1, c2, rtol=1e-9)
    # the fit is a local minimum of the weighted cost: the gradient vanishes
    diff = x1[:, None] - a
    dist = np.linalg.norm(diff, axis=-1)
    g = np.einsum("bn,bni->bi", w * (dist - rho) / dist, diff)
    assert np.max(np.abs(g)) < 1e-5


@pytest.mark.parametrize("make", [
    lambda: RAIMDetector(p_fa=0.0), lambda: RAIMDetector(p_fa=1.5),
    lambda: RAIMDetector(min_links=4), lambda: RAIMDetector(max_exclusions=-1),
    lambda: HuberDetector(loss="l2"), lambda: HuberDetector(c=-1.0),
    lambda: HuberDetector(n_irls=0), lambda: RANSACDetector(n_subsets=0),
    lambda: RANSACDetector(score="median"), lambda: RANSACDetector(inlier_z=0.0),
    lambda: WDOCDetector(kernel="box"), lambda: WDOCDetector(doc_threshold=1.0),
    lambda: TWDOCDetector(exclusion="some"), lambda: TWDOCDetector(max_rounds=0),
    lambda: RecursiveDetector(confidence=1.0), lambda: RecursiveDetector(flagged_weight=1.0),
    lambda: RecursiveDetector(n_rounds=True),
])
def test_bad_parameters_raise_config_error(make):
    with pytest.raises(ConfigError, match="parameter of"):
        make()


@pytest.mark.parametrize("cls", ALL, ids=lambda c: c.name)
def test_bad_context_raises_input_error(cls):
    rng = np.random.default_rng(0)
    _, links, ctx = make_batch(rng, B=3, N=8)
    det = cls()
    bad = DetectionContext(mu_f_m=np.zeros((3, 7)), sigma_f_m=ctx.sigma_f_m)
    with pytest.raises(InputError, match="'ctx.mu_f_m' parameter"):
        det.weights(det.init_state(3, 8), links, bad)
    bad = DetectionContext(mu_f_m=ctx.mu_f_m, sigma_f_m=np.full((3, 8), np.nan))
    with pytest.raises(InputError, match="finite"):
        det.weights(det.init_state(3, 8), links, bad)
    with pytest.raises(InputError, match="'links' parameter"):
        det.weights(det.init_state(3, 8), "links", ctx)


def test_names_match_registry_keys():
    assert [c.name for c in ALL] == ["wdoc", "twdoc", "recursive", "raim", "huber", "ransac"]


def test_too_few_links_means_no_detection():
    rng = np.random.default_rng(8)
    _, links, ctx = make_batch(rng, B=10, N=4, outlier_m=0.0)
    for cls in ALL:
        det = cls()
        w, flags = run(det, links, ctx)
        assert not flags.any(), cls.name
        assert np.all(w > 0), cls.name


@pytest.mark.parametrize("cls", ALL, ids=lambda c: c.name)
def test_translation_invariance(cls):
    """Shifting every anchor by the same vector leaves weights and flags unchanged."""
    rng = np.random.default_rng(21)
    _, links, ctx = make_batch(rng, B=20, outlier_m=OUTLIER_M, drop=0.2)
    shifted = Links.create(links.anchor_pos_m + np.array([120.0, -75.0, 4.0]),
                           links.range_m, links.sigma_p_m, mask=links.mask)
    w1, f1 = run(cls(), links, ctx)
    w2, f2 = run(cls(), shifted, ctx)
    np.testing.assert_allclose(w2, w1, rtol=0, atol=1e-6)
    np.testing.assert_array_equal(f2, f1)


@pytest.mark.parametrize("cls", [c for c in ALL if c is not RANSACDetector],
                         ids=lambda c: c.name)
def test_slot_permutation_equivariance(cls):
    """Reordering the anchor slots reorders weights and flags the same way (RANSAC's
    subsets are drawn per slot, so it is equivariant only in distribution)."""
    rng = np.random.default_rng(22)
    _, links, ctx = make_batch(rng, B=20, outlier_m=OUTLIER_M)
    perm = rng.permutation(links.n_slots)
    lp = Links.create(links.anchor_pos_m[:, perm], links.range_m[:, perm],
                      links.sigma_p_m[:, perm], mask=links.mask[:, perm])
    cp = DetectionContext(mu_f_m=ctx.mu_f_m[:, perm], sigma_f_m=ctx.sigma_f_m[:, perm])
    w1, f1 = run(cls(), links, ctx)
    w2, f2 = run(cls(), lp, cp)
    np.testing.assert_allclose(w2, w1[:, perm], rtol=0, atol=1e-6)
    np.testing.assert_array_equal(f2, f1[:, perm])



def test_degree_of_consistency_finite_on_ill_conditioned_fits():
    # regression: one target of a detector-comparison run (tests/data/doc_nan_case.npz, 9
    # active links, re-weighting prior) whose leave-one-out Hessian is so ill-conditioned
    # that the rounded predicted-residual variance went negative: DOC was NaN and MAGD raised
    from pathlib import Path

    from trustloc.detectors.doc import degree_of_consistency

    z = np.load(Path(__file__).parent / "data" / "doc_nan_case.npz")
    doc, e = degree_of_consistency(z["anchor_pos_m"], z["rho_m"], z["sigma_m"], z["active"],
                                   z["x0_m"], kernel=str(z["kernel"]), n_iter=int(z["n_iter"]),
                                   prior=z["prior"])
    assert np.all(np.isfinite(doc)) and np.all((doc >= 0) & (doc <= 1))
    assert np.all(np.isfinite(e))
