"""Gradient-descent (GD) localization on the l1 range residual, Sec. V-A/V-B.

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

import numpy as np

from .. import plugins
from ..config import Config, param
from ._frontend import fill_doc, geometry_rtol_param, optional, params_class, setup, solve
from .ls import _run_linear

INITS = ("centroid", "ls")


@params_class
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
    %(geometry_rtol)s
    """

    max_iter: int = param(50, gt=0, doc="K_max, maximum iterations")
    alpha0: float = param(1.5, gt=0.0, unit="m", doc="initial step length α₀")
    beta: float = param(0.8, gt=0.0, lt=1.0, doc="discount β applied to α on a cost increase")
    tol: float = param(1e-5, gt=0.0, unit="m", doc="θ_GD, threshold on the decrease of f and α")
    init: str = param("centroid", choices=INITS, reading=True,
                      doc="starting point when no x0 is given (not stated in the paper)")
    reject_increase: bool = param(True, doc="undo a step that increased f (else only shrink α)")
    geometry_rtol: float = geometry_rtol_param()


@fill_doc
@plugins.builtin("estimator", "gd", params=GDParams, takes_x0=True, takes_sigma=False,
                 iterative=True)
def gd(anchor_pos_m, range_m, *, mask=None, x0=None, params: GDParams | None = None,
       max_iter: int | None = None, tol: float | None = None, backend: str | None = None,
       threads: int | None = None):
    """Normalised gradient descent on Σ |‖p°_n − p‖ − d°_n| (Sec. V-A).

    Parameters
    ----------
    %(anchor_pos_m)s
    %(range_m)s
    %(mask)s
    x0 : array_like, shape (3,) or (..., 3), optional
        Starting point, metres (default per ``params.init``).
    params : GDParams, optional
    %(max_iter_tol)s
    %(backend_threads)s

    Returns
    -------
    Estimate
        ``cost`` = f(p̂) in metres.

    Raises
    ------
    %(raises)s
    """
    func = "gd"
    p, prob = setup(func, backend, params, GDParams, anchor_pos_m, range_m, mask=mask, x0=x0,
                    max_iter=max_iter, tol=tol)
    x = prob.x0_m
    if x is None and p.init == "ls":
        start = _run_linear(func, prob, None, p.geometry_rtol, "ls", threads)
        x = np.ascontiguousarray(np.where(start.usable[..., None], start.position_m,
                                          0.0).reshape(-1, 3))
    xa, has_x0 = optional(x, 3)
    return solve(func, "gd", "gd", prob,
                 (xa, has_x0, p.geometry_rtol, float(p.alpha0), float(p.beta),
                  int(p.max_iter), float(p.tol), bool(p.reject_increase)),
                 p.geometry_rtol, threads)
