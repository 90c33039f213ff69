"""Gradient-descent (GD) localisation on the l1 range residual, Sec. V-A/V-B.

    f(p) = Σ_n | ‖p°_n − p‖ − d°_n |                       (eq:optimize)
    g^i = −∇f(p^{i−1}),   p^i = p^{i−1} + α^i g^i/‖g^i‖

The step length α starts at α₀ and is multiplied by the discount β whenever a step would
increase f ("to prevent over-descending"); with ``reject_increase=True`` (default) such a
step is also undone, so f decreases monotonically. Stopping (status OK): an accepted step
lowers f by less than θ_GD (m), or α falls below θ_GD (m), or ∇f = 0; otherwise MAX_ITER
after K_max steps. Sec. V-B: K_max = 50, [α₀, β] = [1.5, 0.8], θ_GD = 1e-5.

The paper does not give the start; ``init="centroid"`` (default) starts at the anchor
centroid, ``init="ls"`` at the LS solution; an explicit ``x0`` overrides both.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._threads import run_sliced
from .._validate import check_choice
from ..config import Config, param
from . import _kernels, _reference
from ._common import GEOMETRY_RTOL, finish, outputs, prepare, resolve_params
from .ls import BACKENDS

INITS = ("centroid", "ls")


@dataclass(frozen=True)
class GDParams(Config):
    """Parameters of :func:`gd` (Sec. V-B: K_max = 50, [α₀, β] = [1.5, 0.8], θ_GD = 1e-5).

    Attributes
    ----------
    max_iter : int
        K_max.
    alpha0 : float
        Initial step length α₀, metres.
    beta : float
        Discount β ∈ (0, 1) applied to α on a cost increase.
    tol : float
        θ_GD, metres (threshold on the decrease of f and on α).
    init : {"centroid", "ls"}
        Starting point when no ``x0`` is given (not stated in the paper).
    reject_increase : bool
        Undo a step that increased f (True) or keep it and only shrink α (False).
    geometry_rtol : float
        See :class:`~trustloc.estimators.ls.LSParams`.
    """

    max_iter: int = param(50, gt=0, doc="K_max, maximum iterations")
    alpha0: float = param(1.5, gt=0.0, unit="m", doc="initial step length α₀")
    beta: float = param(0.8, gt=0.0, lt=1.0, doc="discount β applied to α on a cost increase")
    tol: float = param(1e-5, gt=0.0, unit="m", doc="θ_GD, threshold on the decrease of f and α")
    init: str = param("centroid", choices=INITS, reading=True,
                      doc="starting point when no x0 is given (not stated in the paper)")
    reject_increase: bool = param(True, doc="undo a step that increased f (else only shrink α)")
    geometry_rtol: float = param(GEOMETRY_RTOL, gt=0.0, lt=1.0,
                                 doc="relative σ_min/σ_max below which anchors are degenerate")


def gd(anchor_pos_m, range_m, *, mask=None, x0=None, params: GDParams | None = None,
       max_iter: int | None = None, tol: float | None = None, backend: str = "numba",
       threads: int | None = None):
    """Normalised gradient descent on Σ |‖p°_n − p‖ − d°_n| (Sec. V-A).

    Parameters
    ----------
    anchor_pos_m : array_like, shape (N, 3) or (..., N, 3)
        Anchor positions, metres.
    range_m : array_like, shape (N,) or (..., N)
        Measured ranges, metres.
    mask : array_like of bool, shape (..., N), optional
    x0 : array_like, shape (3,) or (..., 3), optional
        Starting point, metres (default per ``params.init``).
    params : GDParams, optional
    max_iter, tol : optional
        Override ``params.max_iter`` / ``params.tol``.
    backend : {"numba", "numpy"}
    threads : int, optional
        Threads for a large batch (default ``TRUSTLOC_THREADS`` or every core; small
        batches use one). Results do not depend on it (:mod:`trustloc._threads`).

    Returns
    -------
    Estimate
        ``cost`` = f(p̂) in metres.
    """
    func = "gd"
    check_choice(backend, BACKENDS, func, "backend")
    p = resolve_params(func, params, GDParams, max_iter, tol)
    prob = prepare(func, anchor_pos_m, range_m, None, mask, x0,
                   check_values=backend == "numpy")
    B = prob.range_m.shape[0]
    x = prob.x0_m
    if x is None and p.init == "ls":
        from .ls import _run_linear

        start = _run_linear(func, prob, None, p.geometry_rtol, "ls", backend, threads)
        x = np.ascontiguousarray(np.where(start.usable[..., None], start.position_m,
                                          0.0).reshape(B, 3))
    has_x0 = x is not None
    xa = x if has_x0 else np.empty((1, 3))
    pos, st, it, cost = outputs(B)
    impl = _kernels.gd_kernel if backend == "numba" else _reference.gd_reference
    run_sliced(impl, (prob.anchor_pos_m, prob.range_m, prob.mask, xa, has_x0, p.geometry_rtol,
                      float(p.alpha0), float(p.beta), int(p.max_iter), float(p.tol),
                      bool(p.reject_increase), pos, st, it, cost),
               B, threads, func, work_per_row=prob.range_m.shape[1],
               parallel=backend == "numba")
    return finish(func, prob, pos, st, it, cost, "gd", p.geometry_rtol)
