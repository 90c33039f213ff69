"""Least squares (LS) localization, Sec. V-A of Fang, Han & Schotten (2025).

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

from .. import plugins
from ..config import Config
from ._frontend import fill_doc, geometry_rtol_param, optional, params_class, setup, solve


@params_class
class LSParams(Config):
    """Parameters of :func:`ls` (Sec. V-A; no tunable constants in the paper)."""

    geometry_rtol: float = geometry_rtol_param()


def _run_linear(func, prob, weights, rtol, method, threads=None):
    """The closed-form (weighted) LS of ``prob``; ``weights`` None for plain LS."""
    w, has_w = optional(weights, 1)
    return solve(func, method, "ls", prob, (w, has_w, rtol), rtol, threads)


@fill_doc
@plugins.builtin("estimator", "ls", params=LSParams, takes_x0=False, takes_sigma=False,
                 iterative=False)
def ls(anchor_pos_m, range_m, *, mask=None, params: LSParams | None = None,
       backend: str | None = None, threads: int | None = None):
    """Least-squares position from anchor positions and ranges (Sec. V-A).

    Parameters
    ----------
    %(problem)s
    params : LSParams, optional
    %(backend_threads)s

    Returns
    -------
    Estimate
        ``position_m (..., 3)``; ``cost`` = ‖A u − b‖² (m⁴); ``iterations`` 0. Negative
        ranges are accepted and act as their absolute value (only d°_n² enters).

    Raises
    ------
    %(raises)s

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
    p, prob = setup(func, backend, params, LSParams, anchor_pos_m, range_m, mask=mask)
    return _run_linear(func, prob, None, p.geometry_rtol, "ls", threads)
