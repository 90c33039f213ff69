"""TAD (alg:TDAD): reputation dynamics, detection of a bias, false-alarm rate in noise."""

import math

import numpy as np
import pytest
from scipy.stats import norm

from trustloc.detectors.base import DetectionContext
from trustloc.detectors.factory import make_detector
from trustloc.detectors.tad import TADDetector, TADParams, reputation_step, residual_cdf
from trustloc.errors import ConfigError, InputError
from trustloc.types import Links


def test_reputation_sequence_of_the_notes():
    p = TADParams()
    r = np.array(1.0)
    seq = []
    for pen in (False, False, True, True, False, False):
        r = reputation_step(r, pen, p)
        seq.append(float(r))
    np.testing.assert_allclose(seq, [1, 1, 0.2, 0, 0.7, 1], atol=1e-12)


def test_printed_update_drives_trusted_anchor_to_zero():
    p = TADParams(update_reading="printed")
    r = reputation_step(reputation_step(np.array(1.0), False, p), False, p)
    assert r == pytest.approx(0.0, abs=1e-12)


def _detect(det, st, links, pos, ctx):
    """One protocol step with ``pos`` as both the previous and the current estimate."""
    ctx = DetectionContext(ctx.mu_f_m, ctx.sigma_f_m, None, np.asarray(pos, float))
    _, st = det.weights(st, links, ctx)
    return det.update(st, links, pos, ctx)


def _scene(rng, B, N, sigma_f=2.0, mu_f=0.3):
    """Target at the origin; ranges whose residual d̂ − d° + μ^f is exactly N(0, σ_f²)."""
    pos = rng.uniform(-40, 40, (B, N, 3))
    d_true = np.linalg.norm(pos, axis=-1)
    mu = np.full((B, N), mu_f)
    sig = np.full((B, N), sigma_f)
    d_meas = d_true + mu + rng.normal(0, sigma_f, (B, N))
    links = Links.create(pos, np.abs(d_meas), np.ones((B, N)), None,
                         np.broadcast_to(np.arange(N), (B, N)))
    return links, DetectionContext(mu, sig)


@pytest.mark.parametrize("order", ["before", "after"])
@pytest.mark.parametrize("reading,expected", [("two_sided", 0.05), ("one_sided", 0.10)])
def test_false_alarm_rate_in_noise(rng, reading, expected, order):
    det = TADDetector(TADParams(cdf_reading=reading, order=order))
    B, N, T = 200, 15, 20
    st = det.init_state(B, N)
    n_flag = 0
    for _ in range(T):
        links, ctx = _scene(rng, B, N)
        flags, st = _detect(det, st, links, np.zeros((B, 3)), ctx)
        n_flag += flags.sum()
    n = B * N * T
    # binomial tolerance: 5 standard deviations
    assert abs(n_flag / n - expected) < 5 * math.sqrt(expected * (1 - expected) / n)
    # honest anchors keep (nearly) full reputation: the stationary mean reputation under a
    # penalty probability q is >= 1 - q * (1 - 0.2) * (1 + 0.5 + ...) bounded well above 0.8
    # stationary mean reputation of an honest anchor: > 0.9 at 5 %, > 0.85 at 10 % penalties
    assert st["reputation"].mean() > (0.9 if reading == "two_sided" else 0.85)


@pytest.mark.parametrize("order", ["before", "after"])
def test_constant_bias_penalised_then_recovers(rng, order):
    det = TADDetector(TADParams(order=order))
    B, N = 64, 15
    st = det.init_state(B, N)
    bias = np.zeros((N, 3))
    bias[0] = [20.0, 20.0, 20.0]
    rep0 = []
    for t in range(12):
        links, ctx = _scene(rng, B, N, sigma_f=1.0)
        if t < 6:
            links = Links(links.anchor_pos_m + bias, links.range_m, links.sigma_p_m,
                          links.mask, links.anchor_id)
        _, st = _detect(det, st, links, np.zeros((B, 3)), ctx)
        rep0.append(st["reputation"][:, 0].mean())
    rep0 = np.array(rep0)
    # a 34.6 m bias shifts the range residual by ~20 m on average: penalised within 2 steps
    assert rep0[1] < 0.2
    # recovers within 3 attack-free steps (0 -> 0.7 -> 1) apart from rare misses
    assert rep0[8] > 0.9
    # honest anchors untouched by the biased one
    assert st["reputation"][:, 1:].mean() > 0.9


def test_sigma_floor_defeats_tiny_claimed_sigma(rng):
    B, N = 1, 3
    pos = np.array([[[10.0, 0, 0], [0, 10.0, 0], [0, 0, 10.0]]])
    d = np.array([[10.3, 10.0, 10.0]])          # 0.3 m residual on link 0
    links = Links.create(pos, d, None, None, None)
    ctx = DetectionContext(np.zeros((B, N)), np.full((B, N), 0.04))
    p2 = TADParams(cdf_reading="two_sided")
    xi_floor = residual_cdf(np.zeros((1, 3)), links, ctx.mu_f_m, ctx.sigma_f_m, p2)
    xi_raw = residual_cdf(np.zeros((1, 3)), links, ctx.mu_f_m, ctx.sigma_f_m,
                          TADParams(sigma_floor_m=0.0, cdf_reading="two_sided"))
    np.testing.assert_allclose(xi_floor[0, 0], 2 * norm.cdf(0.3 / math.sqrt(0.1)) - 1,
                               rtol=1e-10)
    assert xi_raw[0, 0] > 0.999 and xi_floor[0, 0] < 0.95


def test_mu_removed_once(rng):
    pos = np.array([[[10.0, 0, 0]]])
    links = Links.create(pos, np.array([[12.0]]))
    # d̂ − d° + μ = 10 − 12 + 2 = 0: no error at all
    xi = residual_cdf(np.zeros((1, 3)), links, np.array([[2.0]]), np.array([[1.0]]),
                      TADParams(cdf_reading="two_sided"))
    assert xi[0, 0] == pytest.approx(0.0, abs=1e-12)
    xi1 = residual_cdf(np.zeros((1, 3)), links, np.array([[2.0]]), np.array([[1.0]]),
                       TADParams(cdf_reading="one_sided"))
    assert xi1[0, 0] == pytest.approx(0.5, abs=1e-12)


def test_lower_threshold_flags_more(rng):
    links, ctx = _scene(rng, 100, 15)
    counts = [TADDetector(TADParams(threshold=e)).flags(links, np.zeros((100, 3)), ctx).sum()
              for e in (0.8, 0.9, 0.95, 0.98)]
    assert counts == sorted(counts, reverse=True) and counts[0] > counts[-1]


def test_weights_gather_and_absent_anchors_keep_reputation():
    det = TADDetector(TADParams(order="after"))
    st = det.init_state(2, 5)
    st["reputation"][0, 3] = 0.25
    pos = np.zeros((2, 2, 3)) + [[[10.0, 0, 0]], [[0, 10.0, 0]]]
    links = Links.create(pos, np.full((2, 2), 10.0), None, np.array([[True, True],
                                                                     [True, False]]),
                         np.array([[3, 1], [2, -1]]))
    w, _ = det.weights(st, links, DetectionContext(np.zeros((2, 2)), np.ones((2, 2))))
    np.testing.assert_allclose(w, [[0.25, 1.0], [1.0, 0.0]])
    _, st2 = det.update(st, links, np.zeros((2, 3)),
                        DetectionContext(np.zeros((2, 2)), np.ones((2, 2))))
    # anchors 0 and 4 were never in range: unchanged; state not mutated in place
    np.testing.assert_array_equal(st2["reputation"][:, [0, 4]], 1.0)
    assert st["reputation"][0, 3] == 0.25 and st2["reputation"][0, 3] > 0.25
    np.testing.assert_array_equal(st2["seen"], [[0, 1, 0, 1, 0], [0, 0, 1, 0, 0]])


@pytest.mark.parametrize("order", ["before", "after"])
def test_nan_estimate_is_not_evaluated(order):
    det = TADDetector(TADParams(order=order))
    st = det.init_state(1, 1)
    links = Links.create(np.array([[[10.0, 0, 0]]]), np.array([[50.0]]))
    flags, st2 = _detect(det, st, links, np.full((1, 3), np.nan),
                         DetectionContext(np.zeros((1, 1)), np.ones((1, 1))))
    assert not flags.any() and st2["reputation"][0, 0] == 1.0


def test_order_before_weights_this_step_with_the_previous_estimate():
    """order="before": a liar caught with p̂_{t−1} is down-weighted at step t already."""
    det = TADDetector(TADParams(order="before"))
    st = det.init_state(1, 2)
    pos = np.array([[[10.0, 0, 0], [0, 10.0, 0]]])
    links = Links.create(pos, np.array([[10.0, 30.0]]), None, None, np.array([[0, 1]]))
    ctx = DetectionContext(np.zeros((1, 2)), np.ones((1, 2)), None, np.zeros((1, 3)))
    w, st = det.weights(st, links, ctx)
    np.testing.assert_allclose(w, [[1.0, 0.2]])
    flags, st = det.update(st, links, np.full((1, 3), 5.0), ctx)
    np.testing.assert_array_equal(flags, [[False, True]])
    assert "pending_flags" not in st
    # no previous estimate (first step): nothing evaluated
    st0 = det.init_state(1, 2)
    w0, st0 = det.weights(st0, links, DetectionContext(np.zeros((1, 2)), np.ones((1, 2))))
    np.testing.assert_array_equal(w0, 1.0)


@pytest.mark.parametrize("order", ["before", "after"])
def test_exclude_flagged_zeroes_the_flagged_link_and_readmits_it(order):
    """exclude_flagged: a link flagged at its latest evaluation weighs 0 (not r = 0.2);
    once it is judged normal again it returns with its reputation."""
    pos = np.array([[[10.0, 0, 0], [0, 10.0, 0]]])
    liar = Links.create(pos, np.array([[10.0, 30.0]]), None, None, np.array([[0, 1]]))
    honest = Links.create(pos, np.array([[10.0, 10.0]]), None, None, np.array([[0, 1]]))
    ctx = DetectionContext(np.zeros((1, 2)), np.ones((1, 2)), None, np.zeros((1, 3)))
    w = {}
    for excl in (False, True):
        det = TADDetector(TADParams(order=order, exclude_flagged=excl))
        st = det.init_state(1, 2)
        out = []
        for links in (liar, liar, honest, honest):
            wt, st = det.weights(st, links, ctx)
            out.append(wt[0, 1])
            _, st = det.update(st, links, np.zeros((1, 3)), ctx)
        w[excl] = out
    if order == "before":    # this step's detection weights this step
        np.testing.assert_allclose(w[False], [0.2, 0.0, 0.7, 1.0])
        np.testing.assert_allclose(w[True], [0.0, 0.0, 0.7, 1.0])
    else:                    # the previous step's detection weights this step
        np.testing.assert_allclose(w[False], [1.0, 0.2, 0.0, 0.7])
        np.testing.assert_allclose(w[True], [1.0, 0.0, 0.0, 0.7])


def test_bad_input_and_registry():
    with pytest.raises(ConfigError, match="'threshold' parameter of TADParams"):
        TADParams(threshold=1.5)
    with pytest.raises(ConfigError, match="'cdf_reading'"):
        TADParams(cdf_reading="both")
    det = TADDetector()
    st = det.init_state(1, 2)
    links = Links.create(np.zeros((1, 1, 3)), np.ones((1, 1)), None, None, np.array([[5]]))
    with pytest.raises(InputError, match="anchor_id"):
        det.weights(st, links, DetectionContext(np.zeros((1, 1)), np.ones((1, 1))))
    d = make_detector("tad", threshold=0.9)
    assert isinstance(d, TADDetector) and d.params.threshold == 0.9
    with pytest.raises(ConfigError):
        make_detector("tad", thresh=0.9)
    with pytest.raises(ConfigError):
        make_detector("magic")
    assert make_detector("none").name == "none"


@pytest.mark.parametrize("reading", ["one_sided", "two_sided"])
def test_zero_spread_without_floor_makes_any_error_improbable(reading):
    """σ^f = 0 with sigma_floor_m = 0: a nonzero error has ξ = 1 (it used to read as
    z = 0, i.e. ξ = 0.5 / 0, never penalised); a zero error keeps z = 0."""
    pos = np.array([[[10.0, 0, 0], [0, 10.0, 0]]])
    links = Links.create(pos, np.array([[15.0, 10.0]]))
    p = TADParams(sigma_floor_m=0.0, cdf_reading=reading)
    xi = residual_cdf(np.zeros((1, 3)), links, np.zeros((1, 2)), np.zeros((1, 2)), p)
    assert xi[0, 0] == 1.0
    assert xi[0, 1] == pytest.approx(0.5 if reading == "one_sided" else 0.0, abs=1e-15)
    flags = TADDetector(p).flags(links, np.zeros((1, 3)),
                                 DetectionContext(np.zeros((1, 2)), np.zeros((1, 2))))
    np.testing.assert_array_equal(flags, [[True, False]])
    # a NaN estimate still gives NaN (not evaluated)
    xn = residual_cdf(np.full((1, 3), np.nan), links, np.zeros((1, 2)), np.zeros((1, 2)), p)
    assert np.all(np.isnan(xn))
