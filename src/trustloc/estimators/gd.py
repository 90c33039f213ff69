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
)
from .ls import _run_linear

INITS = ("centroid", "ls")


@params_class
class GDParams(Config):
    """Parameters of :func:`gd` (Sec. V-B: K_max = 50, [α₀, β] = [1.5, 0.8], θ_GD = 1e-5)."""

    max_iter: int = param(50, gt=0, doc="K_max, maximum iterations")
    alpha0: float = param(1.5, gt=0.0, unit="m", doc="initial step length α₀")
    beta: float = param(0.8, gt=0.0, lt=1.0, doc="discount β applied to α on a cost increase")
    tol: float = param(1e-5, gt=0.0, unit="m", doc="θ_GD, threshold on the decrease of f and on α")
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
    %(problem)s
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
    return solve(func, "gd", "gd", prob, _args(func, prob, p, threads), p.geometry_rtol, threads)


def _args(func: str, prob, p: GDParams, threads=None) -> tuple:
    """The kernels' arguments: the start (``prob``'s x0, else per ``p.init``: the LS solution,
    0 where it is unusable, or none: the centroid) and the parameters."""
    x = prob.x0_m
    if x is None and p.init == "ls":
        start = _run_linear(func, prob, None, p.geometry_rtol, "ls", threads)
        x = np.ascontiguousarray(np.where(start.usable[..., None], start.position_m,
                                          0.0).reshape(-1, 3))
    return (*optional(x, 3), float(p.geometry_rtol), float(p.alpha0), float(p.beta),
            int(p.max_iter), float(p.tol), bool(p.reject_increase))


@sequential
def gd_sequential(anchor_pos_m, range_m, *, mask=None, params: GDParams | None = None):
    """:func:`gd` on a sequence of problems, each started from the last usable estimate.

    What ``Localizer("gd")`` gives when fed one row per step without a detector (its warm
    start: the previous usable estimate; before the first, the start of ``params.init``),
    in one compiled loop instead of a Python call per step.

    Parameters
    ----------
    anchor_pos_m : array_like, shape (B, N, 3)
    range_m : array_like, shape (B, N)
    mask : array_like of bool, shape (B, N), optional
    params : GDParams, optional
    """
    func = "gd_sequential"
    p, prob = setup_sequence(func, params, GDParams, anchor_pos_m, range_m, mask=mask)
    return solve_sequence(func, "gd", prob, _args(func, prob, p), p.geometry_rtol)
