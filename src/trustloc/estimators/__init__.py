"""Static position estimators of Sec. V-A (LS, WLS, LN-1, GD) and maximum likelihood (GN).

One entry point, :func:`estimate`, dispatches on ``method``; every method is also a function
in its module (:func:`ls`, :func:`wls`, :func:`l1`, :func:`gd`, :func:`gn`). All are batched
over any leading axes, accept a ``mask`` for a varying number of anchors and return a
:class:`trustloc.types.Estimate`. The adaptive tracking estimator MAGD lives in
:mod:`trustloc.estimators.magd` and is not imported here (import it explicitly).

Measured ranges
---------------
Every finite range is accepted, negative ones too (a range measured under the paper's
additive Gaussian error, Sec. IV-A, can be negative near an anchor; so can an
offset-corrected UWB range). Clipping them (``np.abs``, ``max(d, 0)``) biases the estimate,
so the methods use them as measured:

* ``"ls"``, ``"wls"``, ``"l1"``: the linearised equations of Sec. V-A use d°_n² only, so a
  range of −d acts exactly as +d (the sign is lost by the squaring, not by a clip).
* ``"gd"``, ``"gn"``: the residual ‖p − p°_n‖ − d°_n is used as is; a negative range is a
  large residual pulling the estimate towards anchor n, which is what the Gaussian
  likelihood (``"gn"``) and the l1 objective eq:optimize (``"gd"``) say.
* A range of exactly 0 is an ordinary measurement (the target is at the anchor); the
  gradient of ‖p − p°_n‖ at the anchor itself is taken as 0.

Only NaN/inf (where ``mask`` is True) and wrong shapes are rejected.

Plug-in estimators
------------------
A function registered with :func:`trustloc.plugins.register_estimator` (from code or an
installed package's ``trustloc.plugins`` entry point) is one more ``method`` of
:func:`estimate` and of :class:`trustloc.Localizer`; :func:`available_estimators` lists
the built-ins and the plug-ins.
"""

from __future__ import annotations

from ..errors import ConfigError, InputError, bad_param
from ..plugins import failed_note, registry
from ..types import Estimate
from ._frontend import GEOMETRY_RTOL, anchor_conditioning
# imported in the paper's order (Sec. V-A), which is the registry's and every list's
from .ls import LSParams, ls
from .wls import WLSParams, wls
from .l1 import ADMMParams, l1
from .gd import GDParams, gd
from .gn import GNParams, gn

__all__ = [
    "GEOMETRY_RTOL",
    "ADMMParams",
    "GDParams",
    "GNParams",
    "LSParams",
    "WLSParams",
    "anchor_conditioning",
    "available_estimators",
    "estimate",
    "gd",
    "gn",
    "l1",
    "ls",
    "wls",
]


def available_estimators() -> list[str]:
    """The static methods of :func:`estimate`: the built-ins, then plug-ins' registrations."""
    return registry("estimator").names()


def __getattr__(name):
    # METHODS and PARAMS were hand-kept lists before 0.3; the registry is the one list now
    if name in ("METHODS", "PARAMS"):
        import warnings

        warnings.warn(f"trustloc.estimators.{name} is deprecated: use "
                      f"trustloc.plugins.registry('estimator')", DeprecationWarning,
                      stacklevel=2)
        es = registry("estimator").entries(builtin=True)
        return (tuple(e.name for e in es) if name == "METHODS"
                else {e.name: e.options["params"] for e in es})
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _run_plugin(entry, anchor_pos_m, range_m, *, sigma_m, mask, x0, max_iter, tol,
                params) -> Estimate:
    """Run a plug-in estimator (see :func:`trustloc.plugins.register_estimator`)."""
    if params is None and entry.options.get("params") is not None:
        params = entry.options["params"]()
    kw = {"mask": mask, "sigma_m": sigma_m, "x0": x0, "params": params}
    if max_iter is not None:
        kw["max_iter"] = max_iter
    if tol is not None:
        kw["tol"] = tol
    est = entry.obj(anchor_pos_m, range_m, **kw)
    if not isinstance(est, Estimate):
        raise ConfigError(f"Estimator {entry.name!r} (registered by {entry.origin}) must "
                          f"return a trustloc.types.Estimate. Got {type(est).__name__} "
                          f"instead.")
    return est


def estimate(anchor_pos_m, range_m, *, method: str, sigma_m=None, mask=None, x0=None,
             max_iter: int | None = None, tol: float | None = None, params=None,
             backend: str | None = None, threads: int | None = None) -> Estimate:
    """Estimate target positions from anchor positions and ranges.

    Parameters
    ----------
    anchor_pos_m : array_like, shape (N, 3) or (..., N, 3)
        Broadcast anchor positions p°_n, metres.
    range_m : array_like, shape (N,) or (..., N)
        Measured ranges d°_n, metres, any finite value (negative ones too); leading axes
        broadcast with ``anchor_pos_m``.
    method : {"ls", "wls", "l1", "gd", "gn"} or a plug-in's name
        "ls"/"wls": (weighted) linear least squares of Sec. V-A; "l1": LN-1 by ADMM;
        "gd": the paper's normalised gradient descent; "gn": Levenberg–Marquardt maximum
        likelihood (beyond the paper); any name registered with
        :func:`trustloc.plugins.register_estimator` (given ``mask``, ``sigma_m``, ``x0``,
        ``params`` and, when set, ``max_iter``/``tol``).
    sigma_m : float or array_like broadcastable to (..., N), optional
        Per-link modelled range-error std σ_M,n, metres. Required by "wls"
        (weights 1/σ), used by "gn" (weights 1/σ²), ignored by the others.
    mask : array_like of bool, shape (..., N), optional
        True for usable links; masked slots are never read (may hold NaN).
    x0 : array_like, shape (3,) or (..., 3), optional
        Starting point of "gd"/"gn" (ignored by the others).
    max_iter, tol : optional
        Override the iteration limit / tolerance of the method's parameters
        (not allowed for the closed forms "ls"/"wls").
    params : LSParams, WLSParams, ADMMParams, GDParams or GNParams, optional
        The method's parameters (paper defaults).
    backend : None
        Deprecated and ignored (the plain-NumPy references are test oracles now; the
        compiled kernel always runs).
    threads : int, optional
        Threads for one large batch: it is cut into contiguous slices solved at once, one
        per thread (default ``TRUSTLOC_THREADS``, else every core; a batch too small to gain
        stays on one thread). The results are bit-identical whatever the number
        (:mod:`trustloc._threads`).

    Returns
    -------
    Estimate
        ``position_m (..., 3)``, ``status (...)`` int8 (:class:`trustloc.types.Status`),
        ``iterations``, ``cost`` (the method's objective) and ``method``.

    Raises
    ------
    InputError
        Wrong shapes or last axis, NaN/inf, non-positive sigmas (negative ranges are
        accepted: see "Measured ranges" above).
    GeometryError
        A single problem (``anchor_pos_m`` of shape (N, 3)) with fewer than 4 usable anchors or
        collinear/coplanar anchors. In a batch these trials get status TOO_FEW_ANCHORS /
        DEGENERATE_GEOMETRY and a NaN position instead.

    Examples
    --------
    >>> import numpy as np
    >>> from trustloc.estimators import estimate
    >>> anchors = np.array([[0., 0, 0], [10, 0, 0], [0, 10, 0], [0, 0, 10], [10, 10, 10]])
    >>> d = np.linalg.norm(anchors - [1., 2, 3], axis=1)
    >>> np.round(estimate(anchors, d, method="gn").position_m, 6)
    array([1., 2., 3.])
    """
    func = "estimate"
    entry = registry("estimator").entry(method) if isinstance(method, str) else None
    if entry is None:
        raise InputError(f"The 'method' parameter of {func} must be one of "
                         f"{available_estimators()}. Got {method!r} instead.{failed_note()}")
    if not entry.builtin:
        return _run_plugin(entry, anchor_pos_m, range_m, sigma_m=sigma_m, mask=mask, x0=x0,
                           max_iter=max_iter, tol=tol, params=params)
    opts = entry.options
    kw = {"mask": mask, "params": params, "threads": threads}
    if backend is not None:
        kw["backend"] = backend          # the method warns that it is deprecated
    if opts["iterative"]:
        kw.update(max_iter=max_iter, tol=tol)
    elif max_iter is not None or tol is not None:
        name = "max_iter" if max_iter is not None else "tol"
        raise bad_param(func, name, f"None for the closed-form method {method!r}",
                        max_iter if max_iter is not None else tol)
    if opts["takes_sigma"]:
        kw["sigma_m"] = sigma_m
    if opts["takes_x0"]:
        kw["x0"] = x0
    return entry.obj(anchor_pos_m, range_m, **kw)
