"""The shared fitting cores: one least-squares initialiser, one weighted Gauss–Newton core.

Everything that needs a start point or a weighted range fit calls these, so that each
equation lives in one place:

* :func:`ls_start` — the weighted linear least squares of Sec. V-A (``u = (AᵀWA)⁻¹AᵀWb``,
  solved in the anchor-centred frame of :mod:`trustloc.estimators.ls` by the same compiled
  kernel as :func:`~trustloc.estimators.ls` and :func:`~trustloc.estimators.wls`), with the
  package's one degeneracy test (fewer than 4 links, or a centred anchor matrix whose
  σ_min/σ_max is below :data:`~trustloc.estimators.GEOMETRY_RTOL`). Used by the detectors'
  fits (:mod:`trustloc.detectors.robust`, ``doc``, ``recursive``) and by MAGD's cold start.
* :func:`gauss_newton_fit` — batched weighted range-only Gauss–Newton with backtracking,
  ``min_p Σ_n w_n (‖p − a_n‖ − ρ_n)²``: the core of the detectors' maximum-likelihood fits
  and of their iteratively re-weighted least squares (IRLS: the caller changes ``w`` between
  calls). A compiled loop kernel and a plain-NumPy reference give the same results to
  rounding.

The static estimator :func:`~trustloc.estimators.gn` is the separate Levenberg–Marquardt
solver of the estimator comparison (adaptive damping, optional exact Hessian, status codes);
the backtracking core here is the cheaper fixed-budget fit the detectors run many times per
step.
"""

from __future__ import annotations

import numpy as np

from ..types import Status
from ._common import GEOMETRY_RTOL, prepare
from .ls import _run_linear

try:  # numba is a dependency, but keep the module importable without a working JIT
    from numba import njit
except ImportError:  # pragma: no cover
    njit = None

__all__ = ["DIST_EPS_M", "BACKTRACK", "damped_step", "gauss_newton_fit",
           "gauss_newton_fit_numpy", "ls_start"]

#: numerical floor for distances in Jacobians (m)
DIST_EPS_M = 1e-9
#: step fractions tried by the Gauss-Newton backtracking
BACKTRACK = (1.0, 0.5, 0.25, 0.125, 0.0625)
_DIST_EPS_M = DIST_EPS_M
_BACKTRACK = BACKTRACK


def ls_start(anchor_pos_m, range_m, weight=None, *, geometry_rtol: float = GEOMETRY_RTOL,
             backend: str = "numba"):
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
    backend : {"numba", "numpy"}

    Returns
    -------
    position_m : (..., 3)
        NaN where ``ok`` is False.
    ok : (...) bool
        False with fewer than 4 weighted links or collinear/coplanar anchors.
    """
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
    prob = prepare("ls_start", a, d, None, mask, None, check_values=backend == "numpy")
    n = prob.mask.shape[-1]
    wk = None if w is None else np.ascontiguousarray(
        np.broadcast_to(np.where(mask, w, 0.0), (batch or (1,)) + (n,)).reshape(-1, n))
    est = _run_linear("ls_start", prob, wk, geometry_rtol, "ls", backend)
    ok = est.status == Status.OK
    pos = np.where(ok[..., None], est.position_m, np.nan)
    if not batch:
        pos, ok = pos[0], ok[0]
    return pos, ok


def _normal_equations(w, jac, r):
    """``(JᵀWJ, JᵀWr)`` for batched ``w (..., N)``, ``jac (..., N, 3)``, ``r (..., N)``."""
    wj = jac * w[..., None]
    hess = np.matmul(np.swapaxes(wj, -1, -2), jac)
    grad = np.matmul(np.swapaxes(wj, -1, -2), r[..., None])[..., 0]
    return hess, grad


def _cost(p, anchor_pos_m, rho_m, w):
    diff = p[..., None, :] - anchor_pos_m
    r = np.sqrt(np.sum(diff * diff, -1)) - rho_m
    return np.sum(w * r * r, -1)


def _flat_problem(anchor_pos_m, rho_m, weight, x0_m):
    """The batch shape and C-contiguous float64 ``(P, N, 3)``, ``(P, N)``, ``(P, N)`` arrays
    and a fresh ``(P, 3)`` start (P rows of the broadcast batch)."""
    x0 = np.asarray(x0_m, dtype=np.float64)
    shape = np.broadcast_shapes(x0.shape[:-1], np.shape(rho_m)[:-1])
    N = np.shape(rho_m)[-1]
    a = np.ascontiguousarray(np.broadcast_to(anchor_pos_m, shape + (N, 3)).reshape(-1, N, 3),
                             dtype=np.float64)
    rho = np.ascontiguousarray(np.broadcast_to(rho_m, shape + (N,)).reshape(-1, N),
                               dtype=np.float64)
    w = np.ascontiguousarray(np.broadcast_to(np.asarray(weight, dtype=np.float64),
                                             shape + (N,)).reshape(-1, N))
    x = np.broadcast_to(x0, shape + (3,)).reshape(-1, 3).copy()
    return shape, a, rho, w, x


def gauss_newton_fit(anchor_pos_m, rho_m, weight, x0_m, *, n_iter: int = 10,
                     tol_m: float = 1e-7, backend: str = "numba"):
    """Batched weighted range-only Gauss-Newton with backtracking.

    Minimises ``Σ_n w_n (‖p − a_n‖ − ρ_n)²`` independently for every leading index. Each row
    stops once its step is below ``tol_m`` (so batched and per-row calls agree). A step that
    increases the cost is halved up to 4 times, otherwise the row keeps its iterate and stops.
    Damping ``1e-9 tr(H) + 1e-12`` keeps the normal equations solvable.

    Parameters
    ----------
    anchor_pos_m : (..., N, 3)
    rho_m : (..., N)
    weight : (..., N) non-negative weights
    x0_m : (..., 3) starting points (rows with NaN stay NaN)
    n_iter : int
    tol_m : float
    backend : {"numba", "numpy"}
        Compiled loop kernel or the plain-NumPy reference
        (:func:`gauss_newton_fit_numpy`); both give the same result to rounding.

    Returns
    -------
    position_m : (..., 3)
    cost : (...) weighted residual sum of squares at ``position_m`` (m² x weight)
    """
    if backend == "numpy" or _gn_nb is None:
        return gauss_newton_fit_numpy(anchor_pos_m, rho_m, weight, x0_m, n_iter=n_iter,
                                      tol_m=tol_m)
    shape, a, rho, w, x = _flat_problem(anchor_pos_m, rho_m, weight, x0_m)
    cost = _gn_nb(a, rho, w, x, int(n_iter), float(tol_m))
    return x.reshape(shape + (3,)), cost.reshape(shape)


def _damped_step_py(m00, m01, m02, m11, m12, m22, g0, g1, g2):
    """Gauss-Newton step s = -(M + δI)⁻¹ g of the symmetric 3x3 normal matrix M (upper
    triangle given), δ = 1e-9 tr M + 1e-12, solved by the adjugate."""
    damp = 1e-9 * (m00 + m11 + m22) + 1e-12
    m00 += damp
    m11 += damp
    m22 += damp
    A = m11 * m22 - m12 * m12
    Bc = -(m01 * m22 - m12 * m02)
    C = m01 * m12 - m11 * m02
    E = m00 * m22 - m02 * m02
    F = -(m00 * m12 - m01 * m02)
    I_ = m00 * m11 - m01 * m01
    det = m00 * A + m01 * Bc + m02 * C
    return (-(A * g0 + Bc * g1 + C * g2) / det, -(Bc * g0 + E * g1 + F * g2) / det,
            -(C * g0 + F * g1 + I_ * g2) / det)


damped_step = (njit(cache=True, inline="always")(_damped_step_py) if njit is not None
               else _damped_step_py)
_damped_step = damped_step


def _gn_py(a, rho, w, x, n_iter, tol_m):  # pragma: no cover - compiled by numba
    """Loop kernel of :func:`gauss_newton_fit`; updates ``x (P, 3)`` in place, returns cost."""
    P, N = rho.shape
    cost = np.full(P, np.nan)
    for p in range(P):
        if not (np.isfinite(x[p, 0]) and np.isfinite(x[p, 1]) and np.isfinite(x[p, 2])):
            continue
        c_old = 0.0
        for n in range(N):
            d0 = x[p, 0] - a[p, n, 0]
            d1 = x[p, 1] - a[p, n, 1]
            d2 = x[p, 2] - a[p, n, 2]
            r = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2) - rho[p, n]
            c_old += w[p, n] * r * r
        for _ in range(n_iter):
            m00 = m01 = m02 = m11 = m12 = m22 = 0.0
            g0 = g1 = g2 = 0.0
            for n in range(N):
                wn = w[p, n]
                if wn == 0.0:
                    continue
                d0 = x[p, 0] - a[p, n, 0]
                d1 = x[p, 1] - a[p, n, 1]
                d2 = x[p, 2] - a[p, n, 2]
                dist = max(np.sqrt(d0 * d0 + d1 * d1 + d2 * d2), _DIST_EPS_M)
                r = dist - rho[p, n]
                j0 = d0 / dist
                j1 = d1 / dist
                j2 = d2 / dist
                m00 += wn * j0 * j0
                m01 += wn * j0 * j1
                m02 += wn * j0 * j2
                m11 += wn * j1 * j1
                m12 += wn * j1 * j2
                m22 += wn * j2 * j2
                g0 += wn * j0 * r
                g1 += wn * j1 * r
                g2 += wn * j2 * r
            s0, s1, s2 = _damped_step(m00, m01, m02, m11, m12, m22, g0, g1, g2)
            accepted = False
            c0 = x[p, 0]
            c1 = x[p, 1]
            c2 = x[p, 2]
            for t in _BACKTRACK:
                c0 = x[p, 0] + t * s0
                c1 = x[p, 1] + t * s1
                c2 = x[p, 2] + t * s2
                cc = 0.0
                for n in range(N):
                    e0 = c0 - a[p, n, 0]
                    e1 = c1 - a[p, n, 1]
                    e2 = c2 - a[p, n, 2]
                    r = np.sqrt(e0 * e0 + e1 * e1 + e2 * e2) - rho[p, n]
                    cc += w[p, n] * r * r
                if cc <= c_old:
                    accepted = True
                    c_old = cc
                    break
            if not accepted:
                break
            step = np.sqrt((c0 - x[p, 0]) ** 2 + (c1 - x[p, 1]) ** 2 + (c2 - x[p, 2]) ** 2)
            x[p, 0] = c0
            x[p, 1] = c1
            x[p, 2] = c2
            if not step > tol_m:
                break
        cost[p] = c_old
    return cost


def gauss_newton_fit_numpy(anchor_pos_m, rho_m, weight, x0_m, *, n_iter: int = 10,
                           tol_m: float = 1e-7):
    """Plain-NumPy reference of :func:`gauss_newton_fit`: the same arguments (less
    ``backend``), the same iteration and results to rounding, vectorised over the rows that
    are still moving."""
    shape, a, rho, w, x = _flat_problem(anchor_pos_m, rho_m, weight, x0_m)
    cost = np.full(x.shape[0], np.nan)
    act = np.flatnonzero(np.all(np.isfinite(x), -1))
    if act.size:
        cost[act] = _cost(x[act], a[act], rho[act], w[act])
    eye = np.eye(3)
    for _ in range(n_iter):
        if act.size == 0:
            break
        xa, aa, ra, wa = x[act], a[act], rho[act], w[act]
        diff = xa[:, None, :] - aa
        dist = np.maximum(np.sqrt(np.sum(diff * diff, -1)), _DIST_EPS_M)
        jac = diff / dist[..., None]
        hess, grad = _normal_equations(wa, jac, dist - ra)
        damp = 1e-9 * np.trace(hess, axis1=-2, axis2=-1) + 1e-12
        step = -np.linalg.solve(hess + damp[:, None, None] * eye, grad[..., None])[..., 0]
        c_old = cost[act]
        new_x = xa.copy()
        new_c = c_old.copy()
        pending = np.ones(act.size, dtype=bool)
        for t in _BACKTRACK:
            rows = np.flatnonzero(pending)
            if rows.size == 0:
                break
            cand = xa[rows] + t * step[rows]
            cc = _cost(cand, aa[rows], ra[rows], wa[rows])
            take = cc <= c_old[rows]
            new_x[rows[take]] = cand[take]
            new_c[rows[take]] = cc[take]
            pending[rows[take]] = False
        moved = ~pending
        step_len = np.where(moved, np.linalg.norm(new_x - xa, axis=-1), 0.0)
        x[act] = new_x
        cost[act] = new_c
        act = act[moved & (step_len > tol_m)]
    return x.reshape(shape + (3,)), cost.reshape(shape)


_gn_nb = njit(cache=True)(_gn_py) if njit is not None else None
