"""LN-1's ADMM stopping rule (Sec. V-B) against an exact LP solve."""

import numpy as np
from _oracles import oracle_kernels

from trustloc.geometry import sample_spherical_cap


def _lad_optimum(a, d):
    """Exact LN-1 (least absolute deviations on eq. of Sec. V-A) by an LP (HiGHS)."""
    from scipy.optimize import linprog

    n = len(d)
    A = np.c_[-2 * a, np.ones(n)]
    b = d ** 2 - (a ** 2).sum(1)
    res = linprog(np.r_[np.zeros(4), np.ones(n)],
                  A_ub=np.block([[A, -np.eye(n)], [-A, -np.eye(n)]]), b_ub=np.r_[b, -b],
                  bounds=[(None, None)] * 4 + [(0, None)] * n, method="highs")
    assert res.status == 0
    return res.x[:3], res.fun


def test_admm_residual_stopping_reaches_the_lp_optimum_at_the_paper_defaults(rng):
    """At K_max = 300, ρ = 0.3, θ_LN = 1e-3 (Sec. V-B) the residual rule ends within
    0.01 % (median) of the exact LN-1 cost; the former slack-change rule stops far earlier
    and well above it."""
    from trustloc.estimators.l1 import ADMMParams, l1

    B, N = 24, 30
    a = sample_spherical_cap(5.0, N, rng, d_max_m=50.0, batch=B)
    d = np.linalg.norm(a, axis=-1) * np.exp(0.05 * rng.standard_normal((B, N)))
    opt = np.array([_lad_optimum(a[i], d[i])[1] for i in range(B)])
    new = l1(a, d, params=ADMMParams())
    old = l1(a, d, params=ADMMParams(stopping="slack_change"))
    gap_new = (new.cost - opt) / opt
    gap_old = (old.cost - opt) / opt
    assert np.all(gap_new > -1e-9) and np.all(gap_old > -1e-9)    # LP is the optimum
    assert np.median(gap_new) < 1e-4
    assert np.median(gap_old) > 10 * np.median(gap_new)
    assert np.median(old.iterations) < np.median(new.iterations)
    for stopping in ("residuals", "slack_change"):   # kernel == NumPy reference
        p = ADMMParams(stopping=stopping, max_iter=80)
        k = l1(a, d, params=p)
        with oracle_kernels():
            r = l1(a, d, params=p)
        np.testing.assert_array_equal(k.iterations, r.iterations)
        np.testing.assert_allclose(k.position_m, r.position_m, rtol=0, atol=1e-6)
