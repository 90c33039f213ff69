"""Least squares (LS) localisation, Sec. V-A of Fang, Han & Schotten (2025).

The squared-range equations ‖p − p°_n‖² = d°_n² are linear in u = [x, y, z, ‖p‖²]:

    A u = b,  A_n = [−2 x_n, −2 y_n, −2 z_n, 1],  b_n = d°_n² − ‖p°_n‖²,
    u = (Aᵀ A)⁻¹ Aᵀ b.

The fourth unknown is left free (the constraint u_4 = ‖p‖² is not imposed), as in the paper.
We solve the identical problem in the anchor-centred frame q_n = p°_n − c, where the normal
matrix decouples: with Σ q_n = 0, the first three unknowns are r = −½ S⁻¹ Σ q_n b'_n
(S = Σ q_n q_nᵀ, b'_n = d°_n² − ‖q_n‖²) and p = c + r. This is an invertible affine
reparametrisation of u, so the solution equals the paper's formula exactly while the
3x3 system is far better conditioned than the raw 4x4 one (coordinates far from the origin
no longer cancel).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._threads import run_sliced
from .._validate import check_choice
from ..config import Config, param
from . import _kernels, _reference
from ._common import GEOMETRY_RTOL, finish, outputs, prepare, resolve_params

BACKENDS = ("numba", "numpy")


@dataclass(frozen=True)
class LSParams(Config):
    """Parameters of :func:`ls` (Sec. V-A; no tunable constants in the paper).

    Attributes
    ----------
    geometry_rtol : float
        Relative tolerance on σ_min/σ_max of the centred anchor matrix below which the
        anchors count as collinear/coplanar (see :mod:`trustloc.estimators._common`).
    """

    geometry_rtol: float = param(GEOMETRY_RTOL, gt=0.0, lt=1.0,
                                 doc="relative σ_min/σ_max below which anchors are degenerate")


def _run_linear(func, prob, weights, rtol, method, backend, threads=None):
    B = prob.range_m.shape[0]
    pos, st, it, cost = outputs(B)
    has_w = weights is not None
    w = weights if has_w else np.empty((1, 1))
    impl = _kernels.ls_kernel if backend == "numba" else _reference.ls_reference
    run_sliced(impl, (prob.anchor_pos_m, prob.range_m, prob.mask, w, has_w, rtol, pos, st, it,
                      cost), B, threads, func, work_per_row=prob.range_m.shape[1],
               parallel=backend == "numba")
    return finish(func, prob, pos, st, it, cost, method, rtol)


def ls(anchor_pos_m, range_m, *, mask=None, params: LSParams | None = None,
       backend: str = "numba", threads: int | None = None):
    """Least-squares position from anchor positions and ranges (Sec. V-A).

    Parameters
    ----------
    anchor_pos_m : array_like, shape (N, 3) or (..., N, 3)
        Broadcast anchor positions p°_n, metres.
    range_m : array_like, shape (N,) or (..., N)
        Measured ranges d°_n, metres (leading axes broadcast with ``anchor_pos_m``).
    mask : array_like of bool, shape (..., N), optional
        True for the links to use (default all).
    params : LSParams, optional
    backend : {"numba", "numpy"}
        Compiled kernel (default) or the plain-NumPy reference.
    threads : int, optional
        Threads for a large batch (default ``TRUSTLOC_THREADS`` or every core; small
        batches use one). Results do not depend on it (:mod:`trustloc._threads`).

    Returns
    -------
    Estimate
        ``position_m (..., 3)``; ``cost`` = ‖A u − b‖² (m⁴); ``iterations`` 0.

    Raises
    ------
    InputError
        Bad shapes or NaN/inf (negative ranges are accepted and act as their absolute value).
    GeometryError
        Single problem with fewer than 4 anchors or collinear/coplanar anchors (a batch
        reports ``Status.TOO_FEW_ANCHORS`` / ``DEGENERATE_GEOMETRY`` per trial instead).

    Examples
    --------
    >>> import numpy as np
    >>> anchors = np.array([[0., 0, 0], [10, 0, 0], [0, 10, 0], [0, 0, 10], [10, 10, 10]])
    >>> target = np.array([2., 3, 4])
    >>> est = ls(anchors, np.linalg.norm(anchors - target, axis=1))
    >>> np.round(est.position_m, 6)
    array([2., 3., 4.])
    """
    func = "ls"
    check_choice(backend, BACKENDS, func, "backend")
    params = resolve_params(func, params, LSParams)
    prob = prepare(func, anchor_pos_m, range_m, None, mask, None,
                   check_values=backend == "numpy")
    return _run_linear(func, prob, None, params.geometry_rtol, "ls", backend, threads)
