"""LN-1 (l1 plane fitting) localization solved by ADMM, Sec. V-A/V-B.

    min_{u, w} ‖w‖₁  subject to  A u − w = b        (A, b, u as in :mod:`.ls`)

i.e. least absolute deviations on the linearised squared-range equations. Splitting
(scaled ADMM, Boyd et al. 2011, Sec. 6.1), with y the scaled dual variable:

    u^{k+1} = argmin_u ‖A u − w^k − b + y^k‖²  = (AᵀA)⁻¹ Aᵀ (b + w^k − y^k)
    w^{k+1} = S_{1/ρ}(A u^{k+1} − b + y^k)      (soft threshold at 1/ρ)
    y^{k+1} = y^k + A u^{k+1} − w^{k+1} − b

started at w = y = 0 (so u¹ is the LS solution). Stopping (``ADMMParams.stopping``): by
default the standard criterion of Boyd et al. (2011, Sec. 3.3.1) with absolute and relative
tolerances on the primal residual r = A u − w − b and the dual residual
s = ρ Aᵀ(w^{k+1} − w^k),

    ‖r‖₂ ≤ √n ε_abs + θ_LN max(‖A u‖₂, ‖w‖₂, ‖b‖₂),   ‖s‖₂ ≤ √4 ε_abs + θ_LN ‖ρ Aᵀ y‖₂.

‖Aᵀ y‖ vanishes at the LN-1 optimum (u is unconstrained), so the dual test is effectively
absolute and at the paper's K_max = 300 most trials use every iteration, ending within
~0.01 % of the exact ℓ1 optimum (tested against an LP solve). The former rule
(``"slack_change"``: ‖r‖, ‖w^{k+1} − w^k‖ ≤ θ_LN max(…)) stopped after about 50 iterations,
0.2–1.8 % above it. Both are evaluated in the anchor-centred frame so that the iteration is
exactly translation invariant. Sec. V-B: K_max = 300, ρ = 0.3, θ_LN = 1e-3. The u-update
reuses one Cholesky factor of the 3x3 centred scatter matrix per trial.
"""

from __future__ import annotations

from .. import plugins
from ..config import Config, param
from ._frontend import fill_doc, geometry_rtol_param, params_class, setup, solve

#: stopping rules of the ADMM iteration (index = the kernels' stop_code)
STOPPING_RULES = ("residuals", "slack_change")


@params_class
class ADMMParams(Config):
    """Parameters of :func:`l1` (Sec. V-B: K_max = 300, ρ = 0.3, θ_LN = 1e-3)."""

    max_iter: int = param(300, gt=0, doc="K_max, maximum ADMM iterations")
    rho: float = param(0.3, gt=0.0, unit="1/m²",
                       doc="ADMM penalty ρ (b is in m²); the soft threshold is 1/ρ")
    tol: float = param(1e-3, gt=0.0, doc="θ_LN, relative primal/dual residual tolerance")
    tol_abs: float = param(1e-4, gt=0.0,
                           doc="absolute tolerance of the residual rule (stopping='residuals'; "
                               "m²-scale, not given by the paper)")
    stopping: str = param(
        "residuals", choices=STOPPING_RULES,
        doc="'residuals': Boyd et al. (2011, Sec. 3.3.1), ‖r‖ ≤ √n ε_abs + θ_LN max(‖Au‖, "
            "‖w‖, ‖b‖) and ‖s‖ ≤ √4 ε_abs + θ_LN ‖ρ Aᵀ y‖ (r = Au − w − b, s = ρ Aᵀ(w^{k+1} − "
            "w^k)); 'slack_change': the former rule ‖r‖, ‖w^{k+1} − w^k‖ ≤ θ_LN max(…), which "
            "at the paper's constants stops after about 50 iterations 0.3–1.3 % above the "
            "optimal ℓ1 cost")
    geometry_rtol: float = geometry_rtol_param()


@fill_doc
@plugins.builtin("estimator", "l1", params=ADMMParams, takes_x0=False, takes_sigma=False,
                 iterative=True)
def l1(anchor_pos_m, range_m, *, mask=None, params: ADMMParams | None = None,
       max_iter: int | None = None, tol: float | None = None, backend: str | None = None,
       threads: int | None = None):
    """LN-1 position by ADMM (Sec. V-A).

    Parameters
    ----------
    %(problem)s
    params : ADMMParams, optional
    %(max_iter_tol)s
    %(backend_threads)s

    Returns
    -------
    Estimate
        ``cost`` = ‖A u − b‖₁ (m²); ``status`` OK when the residual criteria hold,
        MAX_ITER otherwise (the last iterate is returned).

    Raises
    ------
    %(raises)s
    """
    func = "l1"
    p, prob = setup(func, backend, params, ADMMParams, anchor_pos_m, range_m, mask=mask,
                    max_iter=max_iter, tol=tol)
    return solve(func, "l1", "admm", prob,
                 (p.geometry_rtol, float(p.rho), int(p.max_iter), float(p.tol),
                  float(p.tol_abs), STOPPING_RULES.index(p.stopping)),
                 p.geometry_rtol, threads)
