"""Ranges as measured and numerical robustness (issue 14, items 1 and 2).

Every estimator, tracker and detector: negative ranges accepted; maps far from the origin;
nearly collinear/coplanar and duplicate anchors; a range of 0; one anchor left after
detection; σ of 0. Property tests (Hypothesis) for translation/rotation/anchor-order
invariance and for detector reputations in [0, 1]. Each case has a documented outcome with
a status; none gives a NaN outside the statuses that say so, a warning, or an exception from
inside NumPy.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from trustloc import Status, bounds
from trustloc.detectors import available_detectors, make_detector
from trustloc.detectors.base import Detector
from trustloc.errors import GeometryError, InputError
from trustloc.estimators import LSParams, anchor_conditioning, estimate
from trustloc.localizer import Localizer
from trustloc.plugins import registry

METHODS = tuple(registry("estimator").names(builtin=True))
LOC_METHODS = tuple(registry("tracker").names(builtin=True)) + METHODS

PROPS = settings(max_examples=25, deadline=None, derandomize=True,
                 suppress_health_check=[HealthCheck.too_slow])
DETECTORS = available_detectors()
EXACT = ("ls", "wls", "l1", "gn")     # exact at zero noise (GD is capped at K_max = 50 steps)


def _kw(method):
    return {"sigma_m": 1.0} if method in ("wls", "gn") else {}


@pytest.fixture(autouse=True)
def _warnings_are_errors():
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        yield


def _anchors(rng, n=8, spread=50.0):
    return rng.uniform(-spread, spread, (n, 3))


# --------------------------------------------------------------- item 1: negative ranges
@pytest.mark.parametrize("method", METHODS)
def test_negative_ranges_accepted_by_every_estimator(method):
    rng = np.random.default_rng(3)
    a = _anchors(rng, 10, 5.0)
    x = np.array([0.5, -0.2, 0.3])
    d = np.linalg.norm(a - x, axis=1) + rng.normal(0, 4.0, (200, 10))   # many below 0
    assert (d < 0).any()
    est = estimate(a, d, method=method, **_kw(method))
    assert np.all(np.isfinite(est.position_m)) and np.all(est.usable)


@pytest.mark.parametrize("method", ["ls", "wls", "l1"])
def test_linearised_methods_use_the_square(method):
    """LS/WLS/LN-1 see d° only through d°²: −d acts exactly as +d (documented)."""
    rng = np.random.default_rng(4)
    a = _anchors(rng)
    d = np.linalg.norm(a - [1.0, 2.0, 3.0], axis=1) + rng.normal(0, 1, (50, 8))
    flip = rng.random((50, 8)) < 0.3
    e1 = estimate(a, np.abs(d), method=method, **_kw(method))
    e2 = estimate(a, np.where(flip, -np.abs(d), np.abs(d)), method=method, **_kw(method))
    np.testing.assert_array_equal(e1.position_m, e2.position_m)


def test_gn_uses_the_sign():
    """GN's Gaussian likelihood sees −d as a large residual: the estimate moves towards
    the anchor, and the result is the minimum of Σ(‖p − p°‖ − d°)² (checked against a
    scipy minimisation)."""
    from scipy.optimize import minimize

    rng = np.random.default_rng(5)
    a = _anchors(rng, 8, 10.0)
    x = np.array([0.3, 0.1, -0.2])
    d = np.linalg.norm(a - x, axis=1)
    d[0] = -2.0
    p = estimate(a, d, method="gn").position_m

    def f(q):
        return np.sum((np.linalg.norm(a - q, axis=1) - d) ** 2)

    ref = minimize(f, p + 0.5, method="Nelder-Mead",
                   options={"xatol": 1e-10, "fatol": 1e-14, "maxiter": 20000}).x
    assert f(p) <= f(ref) + 1e-9
    assert np.linalg.norm(p - a[0]) < np.linalg.norm(x - a[0])


@pytest.mark.parametrize("method", LOC_METHODS)
@pytest.mark.parametrize("detector", ["none", "tad", "wdoc", "huber"])
def test_negative_ranges_in_trackers_and_detectors(method, detector):
    rng = np.random.default_rng(6)
    off = rng.uniform(-3, 3, (2, 9, 3))
    det = None if detector == "none" else make_detector(detector)
    loc = Localizer(method, detector=det)
    for t in range(4):
        tgt = np.array([[t, 0, 2.0], [0, t, 2.0]])
        anchors = tgt[:, None] + off
        r = np.linalg.norm(off, axis=-1) + rng.normal(0, 2.0, (2, 9))
        r[:, 0] = -1.5
        est = loc.update(anchors, r, sigma_p_m=np.full((2, 9), 0.3))
        # a detector may drop links until too few are left: that is a status, not an error
        ok = np.isin(est.status, (Status.OK, Status.MAX_ITER))
        assert np.all(ok | (est.status == Status.TOO_FEW_ANCHORS))
        assert np.all(np.isfinite(est.position_m[ok])) and np.all(np.isnan(est.position_m[~ok]))
        assert np.all((loc.reputation >= 0) & (loc.reputation <= 1))
    if detector == "none":
        assert np.all(ok)


# --------------------------------------------------------------- far from the origin
@pytest.mark.parametrize("offset", [1e6, 1e7])
@pytest.mark.parametrize("method", METHODS)
def test_far_from_origin_same_as_at_origin(method, offset):
    """A projected frame (coordinates of 1e6–1e7 m): the estimate is the one at the origin,
    shifted, to within the float spacing at that magnitude."""
    rng = np.random.default_rng(7)
    a = _anchors(rng)
    d = np.linalg.norm(a - [3.0, -4.0, 5.0], axis=1) + rng.normal(0, 0.5, (20, 8))
    c = np.array([offset, -0.5 * offset, 0.1 * offset])
    e0 = estimate(a, d, method=method, **_kw(method))
    e1 = estimate(a + c, d, method=method, **_kw(method))
    assert np.array_equal(e0.status, e1.status)
    tol = 1e-6 if method in EXACT else 1e-3
    np.testing.assert_allclose(e1.position_m - c, e0.position_m, rtol=0, atol=tol)


@pytest.mark.parametrize("method", ["magd", "gd_fixed", "gn"])
def test_tracker_far_from_origin(method):
    rng = np.random.default_rng(8)
    off = rng.uniform(-30, 30, (12, 3))
    noise = rng.normal(0, 0.5, (10, 12))
    out = []
    for c in (np.zeros(3), np.array([2e6, 3e6, 100.0])):
        loc = Localizer(method)
        for t in range(10):
            tgt = c + [2.0 * t, 0, 10]
            est = loc.update(tgt + off, np.linalg.norm(off, axis=1) + noise[t],
                             sigma_p_m=np.full(12, 0.5))
        out.append(est.position_m - c)
    np.testing.assert_allclose(out[1], out[0], rtol=0, atol=1e-4)


# --------------------------------------------------------------- degenerate geometry
def test_coplanar_and_collinear_anchors_status():
    rng = np.random.default_rng(9)
    a = _anchors(rng, 8)
    plane = a.copy()
    plane[:, 2] = 1e-9 * rng.standard_normal(8)        # nearly coplanar
    line = np.outer(np.linspace(-1, 1, 8), [10.0, 20, 30]) + 1e-9 * rng.standard_normal((8, 3))
    x = np.array([1.0, 2.0, 3.0])
    batch = np.stack([a, plane, line])
    d = np.linalg.norm(batch - x, axis=-1)
    for method in METHODS:
        est = estimate(batch, d, method=method, **_kw(method))
        assert est.status[0] in (Status.OK, Status.MAX_ITER)
        assert list(est.status[1:]) == [Status.DEGENERATE_GEOMETRY] * 2
        assert np.all(np.isnan(est.position_m[1:]))    # NaN exactly where the status says
        with pytest.raises(GeometryError, match="collinear or coplanar"):
            estimate(plane, d[1], method=method, **_kw(method))
    np.testing.assert_array_less(anchor_conditioning(batch)[1:], 1e-6)


def test_weak_geometry_can_be_reported_as_degenerate():
    """Nearly coplanar above the tolerance: a valid (weak) estimate; a larger
    geometry_rtol turns it into DEGENERATE_GEOMETRY instead of a noise-amplified fix."""
    rng = np.random.default_rng(10)
    a = _anchors(rng, 6)
    a[:, 2] = 1e-3 * rng.standard_normal(6)
    x = np.array([1.0, 2.0, 8.0])
    d = np.linalg.norm(a - x, axis=1)
    ratio = float(anchor_conditioning(a))
    assert 1e-6 < ratio < 1e-2
    e = estimate(a, d, method="ls")
    assert e.status == Status.OK and np.linalg.norm(e.position_m - x) < 1e-6  # exact data
    e = estimate(a[None], d[None], method="ls", params=LSParams(geometry_rtol=1e-2))
    assert e.status[0] == Status.DEGENERATE_GEOMETRY


def test_duplicate_anchors():
    rng = np.random.default_rng(11)
    a = _anchors(rng, 4)
    x = np.array([1.0, -2.0, 3.0])
    four = np.vstack([a, a, a[:2]])          # 10 slots, 4 distinct anchors
    three = np.vstack([a[:3], a[:3]])        # 6 slots, 3 distinct: coplanar
    for method in METHODS:
        e = estimate(four, np.linalg.norm(four - x, axis=1), method=method, **_kw(method))
        assert e.usable and np.all(np.isfinite(e.position_m))
        if method in EXACT:
            np.testing.assert_allclose(e.position_m, x, atol=1e-6)
        e = estimate(three[None], np.linalg.norm(three - x, axis=1)[None], method=method,
                     **_kw(method))
        assert e.status[0] == Status.DEGENERATE_GEOMETRY


@pytest.mark.parametrize("method", METHODS)
def test_range_zero_target_at_an_anchor(method):
    rng = np.random.default_rng(12)
    a = _anchors(rng)
    x = a[3].copy()
    d = np.linalg.norm(a - x, axis=1)
    assert d[3] == 0.0
    e = estimate(a, d, method=method, **_kw(method))
    assert e.usable and np.all(np.isfinite(e.position_m))
    if method in EXACT:
        np.testing.assert_allclose(e.position_m, x, atol=1e-6)


@pytest.mark.parametrize("detector", DETECTORS)
def test_range_zero_and_duplicates_in_detectors(detector):
    rng = np.random.default_rng(13)
    off = rng.uniform(-20, 20, (2, 10, 3))
    off[:, 5:8] = off[:, :3]                      # duplicates
    loc = Localizer("magd", detector=None if detector == "none" else make_detector(detector))
    for t in range(4):
        tgt = np.array([[t, 0, 10.0], [0, t, 10.0]])
        anchors = tgt[:, None] + off
        anchors[:, 0] = tgt                       # an anchor at the target: range 0
        r = np.linalg.norm(anchors - tgt[:, None], axis=-1)
        est = loc.update(anchors, r, sigma_p_m=np.full((2, 10), 0.3))
    assert np.all(np.isfinite(est.position_m)) and np.all(est.usable)
    assert np.all((loc.reputation >= 0) & (loc.reputation <= 1))


class _KeepOne(Detector):
    """A detector that leaves one link: what an aggressive detection can do."""

    name = "keep-one"

    def weights(self, state, links, ctx):
        w = np.zeros(links.mask.shape)
        w[:, 0] = 1.0
        return np.where(links.mask, w, 0.0), state


@pytest.mark.parametrize("method", LOC_METHODS)
def test_one_anchor_left_after_detection(method):
    """Status TOO_FEW_ANCHORS and a NaN position (as documented), never an exception."""
    rng = np.random.default_rng(14)
    off = rng.uniform(-30, 30, (10, 3))
    loc = Localizer(method, detector=_KeepOne())
    for t in range(3):
        tgt = np.array([t, 0, 10.0])
        est = loc.update(tgt + off, np.linalg.norm(off, axis=1), sigma_p_m=np.full(10, 0.5))
    assert est.status == Status.TOO_FEW_ANCHORS and np.all(np.isnan(est.position_m))


def test_sigma_zero():
    """σ_M = 0 (an exact range, infinite weight) is refused by the weighted methods with
    the parameter named; σ_p = 0 (exact anchor positions) is an ordinary input."""
    rng = np.random.default_rng(15)
    a = _anchors(rng)
    d = np.linalg.norm(a - [1.0, 2.0, 3.0], axis=1)
    for method in ("wls", "gn"):
        with pytest.raises(InputError, match="'sigma_m' parameter of .* > 0"):
            estimate(a, d, method=method, sigma_m=0.0)
    with pytest.raises(InputError, match="'sigma_m' parameter of crlb"):
        bounds.crlb(a, np.zeros(3), 0.0)
    for method in LOC_METHODS:
        loc = Localizer(method)
        est = loc.update(a, d, sigma_p_m=np.zeros(8))
        assert est.usable and np.all(np.isfinite(est.position_m))


@pytest.mark.parametrize("sigma", [1e-300, 1e-160, 1e-100, 1e100, 1e300])
def test_crlb_extreme_sigma_is_the_scaled_bound(sigma):
    """CRLB(σ) = σ² CRLB(1) for every representable σ: 0/inf only beyond the float range,
    never NaN (tiny σ used to fail inside crlb_from_fim)."""
    rng = np.random.default_rng(16)
    a = _anchors(rng)
    x = np.array([1.0, 2.0, 3.0])
    c1 = float(bounds.crlb(a, x, 1.0))
    c = float(bounds.crlb(a, x, sigma))
    with np.errstate(over="ignore", under="ignore"):
        want = c1 * sigma * sigma
    assert not np.isnan(c)
    if want == 0 or np.isinf(want):
        assert c == want
    elif want > 1e-300:
        assert c == pytest.approx(want, rel=1e-9)


# --------------------------------------------------------------- property tests
def _rotation(q):
    q = np.asarray(q, float)
    q = q / np.linalg.norm(q)
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


_problem = st.tuples(
    st.integers(0, 2**32 - 1),                                           # seed
    st.integers(5, 12),                                                  # anchors
    st.floats(0.0, 2.0),                                                 # noise (m)
    st.lists(st.floats(-1e6, 1e6), min_size=3, max_size=3),              # translation
    st.lists(st.floats(0.1, 1.0), min_size=4, max_size=4)                # rotation (quat)
    .map(lambda q: [v * s for v, s in zip(q, (1, -1, 1, -1))]))


def _draw(seed, n, noise):
    rng = np.random.default_rng(seed)
    a = rng.uniform(-40, 40, (n, 3))
    x = rng.uniform(-10, 10, 3)
    d = np.linalg.norm(a - x, axis=1) + rng.normal(0, noise, n)
    return a, d, rng.permutation(n)


@PROPS
@given(_problem, st.sampled_from(METHODS))
def test_static_estimators_invariance(prob, method):
    """p̂(R a + c, d) = R p̂(a, d) + c, and the anchor order does not matter."""
    seed, n, noise, c, q = prob
    a, d, perm = _draw(seed, n, noise)
    rot, c = _rotation(q), np.asarray(c)
    e0 = estimate(a, d, method=method, **_kw(method))
    e1 = estimate(a @ rot.T + c, d, method=method, **_kw(method))
    e2 = estimate(a[perm], d[perm], method=method, **_kw(method))
    assert e0.usable and e1.usable and e2.usable
    tol = 1e-6 * (1 + np.abs(c).max() * 1e-6) if method in ("ls", "wls", "gn") else 2e-3
    np.testing.assert_allclose(e1.position_m, e0.position_m @ rot.T + c, rtol=0,
                               atol=tol + 1e-9 * np.abs(c).max())
    np.testing.assert_allclose(e2.position_m, e0.position_m, rtol=0, atol=tol)


@PROPS
@given(_problem, st.sampled_from(LOC_METHODS))
def test_trackers_invariance(prob, method):
    """A Localizer run of a few steps: equivariant to rotation and translation of the whole
    scene, invariant to the order of the anchors. The trackers start at an order-free point
    here (``init="nearest_anchor"``): the default reading, ``"first_anchor"`` (start at the
    first anchor slot), depends on the order by definition."""
    from trustloc.estimators.magd import GDTrackerParams, MAGDParams

    params = {"magd": MAGDParams(init="nearest_anchor"),
              "gd_fixed": GDTrackerParams(init="nearest_anchor")}.get(method)
    seed, n, noise, c, q = prob
    rng = np.random.default_rng(seed)
    off = rng.uniform(-30, 30, (n, 3))
    nz = rng.normal(0, noise, (5, n))
    perm = rng.permutation(n)
    rot, c = _rotation(q), np.asarray(c)

    def run(transform, order):
        loc = Localizer(method, params=params)
        for t in range(5):
            tgt = np.array([1.5 * t, 0.5 * t, 10.0])
            est = loc.update(transform(tgt + off)[order],
                             (np.linalg.norm(off, axis=1) + nz[t])[order],
                             sigma_p_m=np.full(n, 0.5))
        return est

    ident = np.arange(n)
    e0 = run(lambda p: p, ident)
    e1 = run(lambda p: p @ rot.T + c, ident)
    e2 = run(lambda p: p, perm)
    # measured over 30 random scenes with translations up to 1e6 m: <= 2e-9 m for every method
    tol = 1e-6 + 1e-11 * np.abs(c).max()
    np.testing.assert_allclose(e1.position_m, e0.position_m @ rot.T + c, rtol=0, atol=tol)
    np.testing.assert_allclose(e2.position_m, e0.position_m, rtol=0, atol=tol)


@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**32 - 1), st.sampled_from(DETECTORS), st.sampled_from(LOC_METHODS),
       st.floats(0.0, 30.0), st.floats(-5.0, 5.0))
def test_detector_reputations_in_unit_interval(seed, detector, method, bias, range_shift):
    """Every detector with every estimator: reputations (the weights the estimator used) in
    [0, 1], 0 on empty slots, flags boolean — under attack, negative ranges and missing links."""
    rng = np.random.default_rng(seed)
    B, N = 2, 9
    off = rng.uniform(-25, 25, (B, N, 3))
    mask = rng.random((B, N)) < 0.85
    mask[:, :4] = True
    bad = rng.random((B, N)) < 0.3
    loc = Localizer(method, detector=None if detector == "none" else make_detector(detector),
                    n_ids=N)
    for t in range(4):
        tgt = np.array([[t, 0.0, 10.0], [0.0, -t, 10.0]])
        r = (np.linalg.norm(off, axis=-1) + rng.normal(0, 0.5, (B, N))
             + np.where(bad, bias, 0.0) + range_shift)
        est = loc.update(tgt[:, None] + off, r, sigma_p_m=rng.uniform(0, 1.5, (B, N)),
                         mask=mask)
        rep = loc.reputation
        assert rep.shape == (B, N) and np.all(np.isfinite(rep))
        assert np.all((rep >= 0) & (rep <= 1)) and np.all(rep[~mask] == 0)
        assert loc.flags.dtype == bool
        ok = np.isin(est.status, (Status.OK, Status.MAX_ITER))
        assert np.all(np.isfinite(est.position_m[ok]))
        assert np.all(np.isnan(est.position_m[~ok]))
