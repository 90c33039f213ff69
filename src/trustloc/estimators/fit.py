"""The shared fitting cores: one least-squares initialiser, one weighted Gauss–Newton core.

Everything that needs a start point or a weighted range fit calls these, so that each
equation lives in one place:

* :func:`ls_start` — the weighted linear least squares of Sec. V-A (``u = (AᵀWA)⁻¹AᵀWb``,
  solved in the anchor-centred frame of :mod:`trustloc.estimators.ls` by the same compiled
  kernel as :func:`~trustloc.estimators.ls` and :func:`~trustloc.estimators.wls`), with the
  package's one degeneracy test (fewer than 4 links, or a centred anchor matrix whose
  σ_min/σ_max is below :data:`~trustloc.estimators.GEOMETRY_RTOL`). Used by the detectors'
  fits (:mod:`trustloc.detectors.robust`, ``doc``, ``recursive``) and by MAGD's cold start.
* :func:`gauss_newton_fit` — batched weighted range-only Gauss–Newton,
  ``min_p Σ_n w_n (‖p − a_n‖ − ρ_n)²`` plus an optional Gaussian prior on the position (a
  known height, a previous fix), with a backtracking line search (default) or
  Levenberg–Marquardt damping: the detectors' maximum-likelihood fits and their iteratively
  re-weighted least squares (IRLS: the caller changes ``w`` between calls) and the real-data
  solver :func:`trustloc.real.solvers.gn_height`.

Both run the one compiled Gauss–Newton / Levenberg–Marquardt core,
:func:`trustloc.estimators._kernels.gn_core`, which the static estimator
:func:`~trustloc.estimators.gn` (LM, exact Hessian, status codes, LS start with a centroid
restart) runs too. Its plain-NumPy oracle lives with the tests (``tests/_oracles.py``).
"""

from __future__ import annotations

import warnings

import numpy as np

from .._validate import as_float_array, check_choice, check_positive
from ..errors import bad_param
from ..types import Status
from ._frontend import GEOMETRY_RTOL, deprecated_backend, prepare
from ._kernels import DIST_EPS_M, NO_PRIOR, Damping, Prior, fit_kernel
from .ls import _run_linear

__all__ = ["DIST_EPS_M", "DAMPINGS", "gauss_newton_fit", "ls_start"]

#: the step rules of :func:`gauss_newton_fit`
DAMPINGS = ("line_search", "lm")
#: Levenberg–Marquardt damping of :func:`gauss_newton_fit` (``damping="lm"``): the defaults
#: of :class:`~trustloc.estimators.GNParams` (exact Hessian, λ0 = 1e-3, λ x/÷ 10)
LM_DAMPING = Damping(True, 1e-3, 10.0, 10.0, False)
#: the backtracking line search (``damping="line_search"``: Gauss–Newton matrix)
LINE_SEARCH = Damping(False, 0.0, 1.0, 1.0, True)


def ls_start(anchor_pos_m, range_m, weight=None, *, geometry_rtol: float = GEOMETRY_RTOL,
             backend: str | None = None):
    """Weighted linear least-squares positions of a batch (Sec. V-A), NaN where degenerate.

    Parameters
    ----------
    anchor_pos_m : (..., N, 3)
        Anchor positions (m); at least one leading (batch) axis.
    range_m : (..., N)
        Ranges (m), e.g. measured ranges or bias-corrected ones ρ = d° − μ^f.
    weight : (..., N), optional
        Non-negative link weights W_nn (0 excludes a link); default 1 for every link.
    geometry_rtol : float
        The degeneracy tolerance (default the package's :data:`GEOMETRY_RTOL`).
    backend : None
        Deprecated and ignored (the compiled kernel runs).

    Returns
    -------
    position_m : (..., 3)
        NaN where ``ok`` is False.
    ok : (...) bool
        False with fewer than 4 weighted links or collinear/coplanar anchors.
    """
    deprecated_backend(backend, "ls_start")
    a = np.asarray(anchor_pos_m, dtype=np.float64)
    d = np.asarray(range_m, dtype=np.float64)
    if weight is None:
        w, mask = None, None
    else:
        w = np.asarray(weight, dtype=np.float64)
        mask = w > 0
    batch = np.broadcast_shapes(a.shape[:-2], d.shape[:-1],
                                () if w is None else w.shape[:-1])
    if not batch:          # one problem: keep the batched contract (no GeometryError)
        a, d = a[None], d[None]
        mask = None if mask is None else mask[None]
        w = None if w is None else w[None]
    prob = prepare("ls_start", a, d, None, mask, None, check_values=False)
    n = prob.mask.shape[-1]
    wk = None if w is None else np.ascontiguousarray(
        np.broadcast_to(np.where(mask, w, 0.0), (batch or (1,)) + (n,)).reshape(-1, n))
    est = _run_linear("ls_start", prob, wk, geometry_rtol, "ls")
    ok = est.status == Status.OK
    pos = np.where(ok[..., None], est.position_m, np.nan)
    if not batch:
        pos, ok = pos[0], ok[0]
    return pos, ok


def _flat_problem(anchor_pos_m, rho_m, weight, x0_m, mask):
    """The batch shape and C-contiguous float64 ``(P, N, 3)``, ``(P, N)``, ``(P, N)`` arrays,
    the ``(P, N)`` link mask (weight ≠ 0 and ``mask``) and a fresh ``(P, 3)`` start (P rows
    of the broadcast batch)."""
    x0 = np.asarray(x0_m, dtype=np.float64)
    shape = np.broadcast_shapes(x0.shape[:-1], np.shape(rho_m)[:-1])
    N = np.shape(rho_m)[-1]
    a = np.ascontiguousarray(np.broadcast_to(anchor_pos_m, shape + (N, 3)).reshape(-1, N, 3),
                             dtype=np.float64)
    rho = np.ascontiguousarray(np.broadcast_to(rho_m, shape + (N,)).reshape(-1, N),
                               dtype=np.float64)
    w = np.ascontiguousarray(np.broadcast_to(np.asarray(weight, dtype=np.float64),
                                             shape + (N,)).reshape(-1, N))
    m = w != 0.0
    if mask is not None:
        m &= np.broadcast_to(np.asarray(mask, dtype=bool), shape + (N,)).reshape(-1, N)
    x = np.broadcast_to(x0, shape + (3,)).reshape(-1, 3).copy()
    return shape, a, rho, w, np.ascontiguousarray(m), x


def _prior(func, prior_m, prior_sigma_m, shape):
    """The :class:`Prior` record of ``prior_m`` / ``prior_sigma_m`` for the flat batch."""
    if prior_m is None and prior_sigma_m is None:
        return NO_PRIOR
    if prior_m is None or prior_sigma_m is None:
        missing = "prior_m" if prior_m is None else "prior_sigma_m"
        raise bad_param(func, missing, "an array (prior_m and prior_sigma_m go together)",
                        None)
    sig = as_float_array(prior_sigma_m, func, "prior_sigma_m", finite=False)
    if np.any(np.isnan(sig)) or np.any(sig <= 0):
        raise bad_param(func, "prior_sigma_m", "standard deviations > 0 (inf: no prior on "
                        "that axis)", f"values in [{np.nanmin(sig)}, {np.nanmax(sig)}]")
    with np.errstate(divide="ignore"):
        prec = np.broadcast_to(1.0 / sig ** 2, shape + (3,)).reshape(-1, 3)
    mean = as_float_array(prior_m, func, "prior_m", finite=False)
    mean = np.broadcast_to(mean, shape + (3,)).reshape(-1, 3)
    if not np.all(np.isfinite(mean[prec > 0])):
        raise bad_param(func, "prior_m", "finite values on the axes that have a prior",
                        "NaN/inf")
    return Prior(np.ascontiguousarray(np.where(prec > 0, mean, 0.0)),
                 np.ascontiguousarray(prec), True)


def gauss_newton_fit(anchor_pos_m, rho_m, weight, x0_m, *, n_iter: int = 10,
                     tol_m: float = 1e-7, mask=None, prior_m=None, prior_sigma_m=None,
                     damping: str = "line_search", info: bool = False,
                     backend: str | None = None):
    """Batched weighted range-only Gauss–Newton / Levenberg–Marquardt fit.

    Minimises ``Σ_n w_n (‖p − a_n‖ − ρ_n)² + Σ_k (p_k − m_k)² / s_k²`` (the second sum only
    with a prior) independently for every leading index, from ``x0_m``, with the package's
    one Gauss–Newton core (:func:`trustloc.estimators._kernels.gn_core`). Each row stops once
    its step is at most ``tol_m`` (so batched and per-row calls agree) or after ``n_iter``
    iterations.

    Parameters
    ----------
    anchor_pos_m : (..., N, 3)
    rho_m : (..., N)
        Ranges (m), e.g. bias-corrected ones.
    weight : (..., N)
        Link weights (e.g. 1/σ²); 0 drops a link.
    x0_m : (..., 3)
        Starting points (rows with NaN stay NaN, with NaN cost).
    n_iter : int
        Maximum iterations.
    tol_m : float
        Step length (m) at or below which a row stops.
    mask : (..., N) bool, optional
        Links to use (default: every link with a non-zero weight); masked slots are not read.
    prior_m, prior_sigma_m : (..., 3), optional
        A Gaussian prior on the position: mean (m) and per-axis std (m, > 0; ``inf``: no
        prior on that axis, whose mean is then not read). A known height h:
        ``prior_m=(0, 0, h)``, ``prior_sigma_m=(inf, inf, σ_h)``; a previous fix p′ with
        std σ: ``prior_m=p′``, ``prior_sigma_m=σ``. Fewer than 3 links suffice where the
        prior makes the problem well posed.
    damping : {"line_search", "lm"}
        ``"line_search"`` (default): Gauss–Newton steps with a tiny fixed damping
        ``1e-9 tr(H) + 1e-12`` (distances floored at :data:`DIST_EPS_M` in the Jacobian)
        and backtracking over the step fractions 1, ½ … 1/16 (a row stops when none lowers
        the cost). ``"lm"``: Levenberg–Marquardt with the exact
        Hessian and the adaptive damping of :class:`~trustloc.estimators.GNParams`.
    info : bool
        Also return the iterations and the status of every row.
    backend : None
        Deprecated and ignored (the NumPy reference is a test oracle now).

    Returns
    -------
    position_m : (..., 3)
    cost : (...)
        The objective at ``position_m`` (weighted residual sum of squares, plus the prior).
    iterations, status : (...), only with ``info=True``
        Iterations taken; :class:`trustloc.types.Status` (OK: converged or no descent step
        left, MAX_ITER, NON_FINITE: the start was not finite).
    """
    func = "gauss_newton_fit"
    deprecated_backend(backend, func)
    check_choice(damping, DAMPINGS, func, "damping")
    check_positive(n_iter, func, "n_iter", integer=True, strict=False)
    shape, a, rho, w, m, x = _flat_problem(anchor_pos_m, rho_m, weight, x0_m, mask)
    prior = _prior(func, prior_m, prior_sigma_m, shape)
    P = x.shape[0]
    cost, status, iters = np.empty(P), np.empty(P, np.int8), np.empty(P, np.int64)
    fit_kernel(a, rho, m, w, x, int(n_iter), float(tol_m),
               LM_DAMPING if damping == "lm" else LINE_SEARCH, prior, cost, status, iters)
    pos, cost = x.reshape(shape + (3,)), cost.reshape(shape)
    if info:
        return pos, cost, iters.reshape(shape), status.reshape(shape)
    return pos, cost


def gauss_newton_fit_numpy(*args, **kwargs):
    """Deprecated alias of :func:`gauss_newton_fit` (one release): the plain-NumPy reference
    became a test oracle (``tests/_oracles.py``); this runs the compiled core."""
    warnings.warn("gauss_newton_fit_numpy is deprecated: it runs gauss_newton_fit (the NumPy "
                  "reference is a test oracle now)", DeprecationWarning, stacklevel=2)
    return gauss_newton_fit(*args, **kwargs)
