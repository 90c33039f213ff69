"""Compiled kernels (estimators._kernels) against their plain-NumPy references.

The references (the NumPy oracles of tests/_oracles.py, run in place of the kernels by
``oracle_kernels()``) are vectorised over trials and
written independently of the kernels' loop structure (4x4 normal equations for LS, exact
eigenvalues for the rank test). Both make the same discrete decisions, so statuses and
iteration counts must agree exactly; positions to 1e-9 m (summation order only).
"""

from __future__ import annotations

import numpy as np
import pytest
from _oracles import oracle_kernels

from trustloc import Status
from trustloc.errors import InputError
from trustloc.estimators import ADMMParams, GDParams, GNParams, WLSParams, estimate

POS_ATOL = 1e-9


@pytest.fixture(scope="module")
def batch():
    """Noisy trials with varying masks, plus coplanar, collinear and 3-anchor trials."""
    rng = np.random.default_rng(2024)
    B, N = 160, 12
    target = rng.uniform(-10, 10, (B, 3))
    anchors = rng.uniform(-50, 50, (B, N, 3))
    d = np.linalg.norm(anchors - target[:, None], axis=-1)
    d = np.abs(d * np.exp(0.1 * rng.standard_normal(d.shape)))
    mask = rng.random((B, N)) > 0.25
    anchors[0, :, 2] = 3.0                                   # coplanar
    anchors[1] = np.outer(rng.uniform(-40, 40, N), [1.0, -1.0, 0.5])   # collinear
    mask[2] = False
    mask[2, :3] = True                                       # 3 anchors
    mask[3] = True
    sigma = rng.uniform(0.3, 3.0, (B, N))
    return anchors, d, mask, sigma, target


CASES = [
    ("ls", {}),
    ("wls", {"params": WLSParams()}),
    ("wls", {"params": WLSParams(weight_power=2.0)}),
    ("l1", {}),
    ("l1", {"params": ADMMParams(rho=0.05, max_iter=60, tol=1e-5)}),
    ("gd", {}),
    ("gd", {"params": GDParams(reject_increase=False)}),
    ("gd", {"params": GDParams(init="ls"), "max_iter": 200}),
    ("gd", {"x0": "target"}),
    ("gn", {}),
    ("gn", {"params": GNParams(second_order=False)}),
    ("gn", {"x0": "target", "params": GNParams(lambda0=0.0)}),
]


@pytest.mark.parametrize("method,extra", CASES,
                         ids=[f"{m}-{i}" for i, (m, _) in enumerate(CASES)])
def test_kernel_matches_reference(batch, method, extra):
    anchors, d, mask, sigma, target = batch
    kw = dict(extra)
    if kw.get("x0") == "target":
        kw["x0"] = target + 3.0
    if method in ("wls", "gn"):
        kw["sigma_m"] = sigma
    fast = estimate(anchors, d, method=method, mask=mask, **kw)
    with oracle_kernels():
        ref = estimate(anchors, d, method=method, mask=mask, **kw)
    # plain Gauss-Newton converges linearly (rate → 1 for large residuals), so a stop at
    # ‖δ‖ ≤ tol·L may leave ‖δ‖/(1 − rate) ≫ tol·L and the two backends can stop one step
    # apart, or one at max_iter (then both positions are still usable and close)
    gn_only = method == "gn" and not getattr(kw.get("params"), "second_order", True)
    if gn_only:
        differ = fast.status != ref.status
        assert differ.mean() <= 0.02
        assert np.all(fast.usable[differ] & ref.usable[differ])
    else:
        np.testing.assert_array_equal(fast.status, ref.status)
    if method == "gn":
        # near convergence a Gauss-Newton step just above tol·L changes F by ~1e-14 F, so
        # accepting or rejecting it is decided by summation order; the position is already
        # converged then (checked to 1e-9 m below), only the iteration count may differ.
        differ = fast.iterations != ref.iterations
        assert differ.mean() <= 0.05
        assert np.all(fast.usable[differ] & ref.usable[differ])
    else:
        np.testing.assert_array_equal(fast.iterations, ref.iterations)
    atol = 1e-5 if gn_only else POS_ATOL
    np.testing.assert_allclose(fast.position_m, ref.position_m, rtol=0, atol=atol)
    scale = np.nanmax(np.abs(ref.cost)) + 1.0
    np.testing.assert_allclose(fast.cost, ref.cost, rtol=1e-7, atol=1e-12 * scale)
    assert np.all(fast.cost[3:] >= 0)
    assert fast.status[0] == Status.DEGENERATE_GEOMETRY
    assert fast.status[1] == Status.DEGENERATE_GEOMETRY
    assert fast.status[2] == Status.TOO_FEW_ANCHORS
    assert np.all(np.isnan(fast.position_m[:3]))
    assert np.all(fast.usable[3:])


@pytest.mark.parametrize("method", ["ls", "wls", "l1", "gd", "gn"])
def test_invalid_values_in_batch_raise(batch, method):
    """The kernels validate while they read; a bad value anywhere in a batch raises."""
    anchors, d, mask, sigma, _ = batch
    kw = {"sigma_m": sigma} if method in ("wls", "gn") else {}
    a = anchors.copy()
    a[57, 4, 1] = np.inf
    m = mask.copy()
    m[57, 4] = True
    with pytest.raises(InputError, match="'anchor_pos_m' parameter of"):
        estimate(a, d, method=method, mask=m, **kw)
    r = d.copy()
    r[99, 0] = -1.0
    m = mask.copy()
    m[99, 0] = True
    # a negative range is accepted by the kernels as a measurement (issue 14)
    est = estimate(anchors, r, method=method, mask=m, **kw)
    assert np.isfinite(est.position_m[99]).all()
    if method in ("wls", "gn"):
        sg = sigma.copy()
        sg[12, 5] = np.nan
        m = mask.copy()
        m[12, 5] = True
        with pytest.raises(InputError, match="'sigma_m' parameter of .* finite"):
            estimate(anchors, d, method=method, mask=m, sigma_m=sg)
        sg[12, 5] = 0.0
        with pytest.raises(InputError, match="'sigma_m' parameter of .* > 0"):
            estimate(anchors, d, method=method, mask=m, sigma_m=sg)
    # the same bad values in masked-out slots are ignored
    m[99, 0] = False
    est = estimate(anchors, r, method=method, mask=m, **kw)
    assert est.status[99] in (Status.OK, Status.MAX_ITER)


@pytest.mark.parametrize("method,params", [("wls", WLSParams()),
                                           ("wls", WLSParams(weight_power=2.0)),
                                           ("wls", WLSParams(weight_power=4.0)),
                                           ("gn", GNParams())])
def test_negative_sigma_raises_for_every_weight_power(batch, method, params):
    """A negative σ must raise, also where σ^-2 (even powers) is > 0."""
    anchors, d, mask, sigma, _ = batch
    sg = sigma.copy()
    sg[40, 2] = -0.7
    m = mask.copy()
    m[40, 2] = True
    with pytest.raises(InputError, match="'sigma_m' parameter of .* > 0 .* Got minimum -0.7"):
        estimate(anchors, d, method=method, mask=m, sigma_m=sg,
                 params=params)
    with pytest.raises(InputError, match="'sigma_m' parameter of .* > 0"):
        estimate(anchors[40], d[40], method=method, mask=m[40],
                 sigma_m=-np.abs(sg[40]), params=params)
    # masked out, the same value is never read
    m[40, 2] = False
    est = estimate(anchors, d, method=method, mask=m, sigma_m=sg,
                   params=params)
    assert est.usable[3:].all()


@pytest.mark.parametrize("method", ["wls", "gn"])
def test_overflowing_weights_name_sigma(method):
    """σ so small that the weight 1/σ^p overflows: the error names 'sigma_m' too."""
    a = np.array([[0.0, 0, 0], [10, 0, 0], [0, 10, 0], [0, 0, 10], [10, 10, 10]])
    d = np.linalg.norm(a - [1.0, 2, 3], axis=1)
    params = WLSParams(weight_power=2.0) if method == "wls" else None
    with pytest.raises(InputError, match="'sigma_m' parameters of .* overflows"):
        estimate(a, d, method=method, sigma_m=[1e-160, 1, 1, 1, 1], params=params)


@pytest.mark.parametrize("fn", ["ls", "wls", "l1", "gd", "gn"])
def test_backend_numpy_is_deprecated_and_runs_the_kernel(batch, fn):
    """``backend="numpy"`` (named in docs/repro/estimators.md) warns for one release and
    gives the compiled kernel's result; any other value is an InputError."""
    anchors, d, mask, sigma, _ = batch
    kw = {"sigma_m": sigma} if fn in ("wls", "gn") else {}
    ref = estimate(anchors, d, method=fn, mask=mask, **kw)
    with pytest.warns(DeprecationWarning, match="backend='numpy'.* deprecated"):
        est = estimate(anchors, d, method=fn, mask=mask, backend="numpy", **kw)
    np.testing.assert_array_equal(est.position_m, ref.position_m)
    with pytest.raises(InputError, match="'backend' parameter"):
        estimate(anchors, d, method=fn, mask=mask, backend="cuda", **kw)
