"""Gauss–Newton / Levenberg–Marquardt maximum-likelihood localization (beyond the paper).

Under the paper's model d°_n ~ N(‖p − p°_n‖, σ_n²) (Sec. IV-A) the maximum-likelihood
estimate minimises

    F(p) = Σ_n (‖p − p°_n‖ − d°_n)² / σ_n²,

and it is asymptotically efficient: its covariance approaches the CRLB of eq:fim3D/eq:CRLB.
Each iteration solves (M + μ I) δ = −g with g = Σ w_n r_n u_n (u_n the unit vector from
anchor to estimate, r_n the range residual, w_n = 1/σ_n²), μ = λ Σ w_n/3 = λ tr(H)/3 (a
rotation-invariant Levenberg–Marquardt damping) and M either the Gauss–Newton matrix
H = Σ w_n u_n u_nᵀ or, with ``second_order=True`` (default), the exact Hessian of F/2,
Σ w_n (1 − r_n/ρ_n) u_n u_nᵀ + (Σ w_n r_n/ρ_n) I (ρ_n the distance to anchor n). The exact
Hessian keeps Newton's quadratic convergence when the residuals are not small (RSSI
ranges: |r_n|/ρ_n ≈ 0.03 median, 0.08 at the 90th percentile with the default natural-log
path loss, about twice that with log10), where plain Gauss–Newton converges only linearly;
both cost one pass over the anchors. Where M + μI is not positive definite (the exact Hessian
far from the optimum) λ is raised as after a rejected step. λ ← λ/λ_down after a step that
lowers F, λ ← λ·λ_up after one that does not (the step is then undone). Stops (OK) after a
step ‖δ‖ ≤ tol·L (taken without the cost test, whose outcome is rounding noise at that scale),
L the RMS distance of the anchors from their centroid.

Start: ``x0`` if given; otherwise the unweighted LS solution of :mod:`.ls` (computed in the
pass that builds the centred scatter matrix). Documented fallback: when the LS start is not
finite, or the iteration ends at ``max_iter`` without meeting the tolerance, the iteration is
run again from the anchor centroid and the result with the lower F is kept (its status is
reported; ``iterations`` counts both runs).
"""

from __future__ import annotations

from .. import plugins
from ..config import Config, param
from ._frontend import (
    fill_doc,
    geometry_rtol_param,
    optional,
    params_class,
    sequential,
    setup,
    setup_sequence,
    solve,
    solve_sequence,
    weights,
)
from ._kernels import NO_PRIOR, Damping


@params_class
class GNParams(Config):
    """Parameters of :func:`gn` (not in the paper; chosen for full convergence)."""

    max_iter: int = param(50, gt=0, doc="maximum Levenberg–Marquardt iterations")
    tol: float = param(1e-7, gt=0.0,
                       doc="relative step tolerance (‖δ‖ ≤ tol·L, L the RMS anchor spread)")
    lambda0: float = param(1e-3, ge=0.0, doc="initial LM damping, relative to tr(H)/3 = Σ w/3")
    lambda_up: float = param(10.0, gt=1.0, doc="factor increasing the LM damping")
    lambda_down: float = param(10.0, gt=1.0, doc="factor decreasing the LM damping")
    second_order: bool = param(True, doc="use the exact Hessian where positive definite "
                                         "(Newton–LM) instead of the Gauss–Newton matrix")
    geometry_rtol: float = geometry_rtol_param()


@fill_doc
@plugins.builtin("estimator", "gn", params=GNParams, takes_x0=True, takes_sigma=True,
                 iterative=True, paper=False)
def gn(anchor_pos_m, range_m, *, sigma_m=None, mask=None, x0=None,
       params: GNParams | None = None, max_iter: int | None = None, tol: float | None = None,
       backend: str | None = None, threads: int | None = None):
    """Maximum-likelihood position by Levenberg–Marquardt.

    Parameters
    ----------
    %(anchor_pos_m)s
    %(range_m)s
    sigma_m : float or array_like broadcastable to (..., N), optional
        Per-link range-error std σ_n (metres, > 0); weights 1/σ_n². Default equal weights.
    %(mask)s
    x0 : array_like, shape (3,) or (..., 3), optional
        Starting point, metres (default LS, with the centroid fallback described above).
    params : GNParams, optional
    %(max_iter_tol)s
    %(backend_threads)s

    Returns
    -------
    Estimate
        ``cost`` = F(p̂) (dimensionless with ``sigma_m``, m² without).

    Raises
    ------
    %(raises)s
    """
    func = "gn"
    p, prob = setup(func, backend, params, GNParams, anchor_pos_m, range_m, sigma_m=sigma_m,
                    mask=mask, x0=x0, max_iter=max_iter, tol=tol)
    return solve(func, "gn", "gn", prob, _args(prob, p, optional(prob.x0_m, 3)),
                 p.geometry_rtol, threads)


def _args(prob, p: GNParams, x0: tuple = ()) -> tuple:
    """The kernels' arguments: the weights 1/σ² (if any), ``x0`` (the batch kernel's start)
    and the parameters."""
    w = optional(None if prob.sigma_m is None else weights(prob.sigma_m, 2.0), 1)
    damping = Damping(bool(p.second_order), float(p.lambda0), float(p.lambda_up),
                      float(p.lambda_down), False)
    return (*w, *x0, float(p.geometry_rtol), int(p.max_iter), float(p.tol), damping, NO_PRIOR)


@sequential
def gn_sequential(anchor_pos_m, range_m, *, sigma_m=None, mask=None,
                  params: GNParams | None = None):
    """:func:`gn` on a sequence of problems, each started from the last usable estimate.

    What ``Localizer("gn")`` gives when fed one row per step without a detector (its warm
    start: the previous usable estimate, the first from the LS start with the centroid
    fallback), in one compiled loop instead of a Python call per step; each row's result is
    that of :func:`gn` on the row with that ``x0``.

    Parameters
    ----------
    anchor_pos_m : array_like, shape (B, N, 3)
    range_m : array_like, shape (B, N)
    sigma_m : float or array_like broadcastable to (B, N), optional
    mask : array_like of bool, shape (B, N), optional
    params : GNParams, optional
    """
    func = "gn_sequential"
    p, prob = setup_sequence(func, params, GNParams, anchor_pos_m, range_m, sigma_m=sigma_m,
                             mask=mask)
    return solve_sequence(func, "gn", prob, _args(prob, p), p.geometry_rtol)
