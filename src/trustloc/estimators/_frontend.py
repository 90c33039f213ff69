"""Input checks, batching and result assembly shared by every static estimator.

The public functions accept one problem — ``anchor_pos_m (N, 3)``, ``range_m (N,)`` — or a
batch — ``(..., N, 3)`` and ``(..., N)`` whose leading axes broadcast against each other.
They are flattened to ``(B, N, 3)`` for the compiled kernels and reshaped back.

Degenerate input
----------------
* NaN/inf (where ``mask`` is True), wrong shapes: :class:`InputError`.
  Slots where ``mask`` is False are never read, so they may hold NaN padding.
* Every finite range is accepted, negative ones too: a range measured under additive noise
  (the paper's model, Sec. IV-A) or corrected for an offset can be below zero near an
  anchor. What each method does with it is stated in :mod:`trustloc.estimators`.
* For a single problem, fewer than 4 usable anchors or collinear/coplanar anchors raise
  :class:`GeometryError`. In a batch the trial gets ``Status.TOO_FEW_ANCHORS`` or
  ``Status.DEGENERATE_GEOMETRY`` and a NaN position; the other trials are unaffected.
* Coplanar anchors leave a mirror ambiguity (the reflection of the target through the anchor
  plane fits the ranges equally well). It is detected as rank deficiency of the centred
  anchor matrix Q (rows p°_n − c): the trial is degenerate when (σ_min/σ_max)² of Q is below
  ``geometry_rtol²`` (approximated, within a factor of about 3, by determinant and 2x2-minor
  ratios of QᵀQ; see :func:`trustloc.estimators._kernels._rank_ok`).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from .._docfill import docfiller
from .._threads import run_sliced
from .._validate import as_float_array, as_mask, check_choice, check_in_range, check_positive
from ..config import param
from ..errors import GeometryError, InputError, bad_param
from ..types import Estimate, Status
from . import _kernels

#: default relative tolerance on σ_min/σ_max of the centred anchor matrix
GEOMETRY_RTOL = 1e-6

#: numpydoc text of the parameters, results and errors the estimators share
#: (``%(name)s`` lines in their docstrings, see :mod:`trustloc._docfill`)
DOCS = {
    "anchor_pos_m": """
        anchor_pos_m : array_like, shape (N, 3) or (..., N, 3)
            Broadcast anchor positions p°_n, metres.""",
    "range_m": """
        range_m : array_like, shape (N,) or (..., N)
            Measured ranges d°_n, metres (leading axes broadcast with ``anchor_pos_m``).""",
    "mask": """
        mask : array_like of bool, shape (..., N), optional
            True for the links to use (default all).""",
    "max_iter_tol": """
        max_iter, tol : optional
            Override ``params.max_iter`` / ``params.tol``.""",
    "backend_threads": """
        backend : None
            Deprecated and ignored: the compiled kernel runs (the plain-NumPy references
            are test oracles now, ``tests/_oracles.py``); ``"numpy"`` warns.
        threads : int, optional
            Threads for a large batch (default ``TRUSTLOC_THREADS`` or every core; small
            batches use one). Results do not depend on it (:mod:`trustloc._threads`).""",
    "raises": """
        InputError
            Bad shapes or NaN/inf values where ``mask`` is True.
        GeometryError
            Single problem with fewer than 4 anchors or collinear/coplanar anchors (a batch
            reports ``Status.TOO_FEW_ANCHORS`` / ``DEGENERATE_GEOMETRY`` per trial instead).""",
}

#: the inputs of an estimator without ``sigma_m``, in signature order
DOCS["problem"] = DOCS["anchor_pos_m"] + DOCS["range_m"] + DOCS["mask"]

#: decorator filling the ``%(name)s`` lines of an estimator's docstring from :data:`DOCS`
fill_doc = docfiller(DOCS)


def params_class(cls):
    """Declare an estimator's parameter class: a frozen dataclass (a :class:`Config`) whose
    docstring's ``%(name)s`` lines are filled from :data:`DOCS`."""
    return fill_doc(dataclass(frozen=True)(cls))


def geometry_rtol_param():
    """The ``geometry_rtol`` field of every estimator's parameters (default 1e-6)."""
    return param(GEOMETRY_RTOL, gt=0.0, lt=1.0,
                 doc="relative tolerance on σ_min/σ_max of the centred anchor matrix below "
                     "which the anchors count as collinear/coplanar (degenerate)")


@dataclass(frozen=True)
class Problem:
    """A validated, flattened batch of localization problems.

    Attributes
    ----------
    anchor_pos_m : (B, N, 3) C-contiguous float64
    range_m : (B, N) C-contiguous float64
    mask : (B, N) C-contiguous bool
    sigma_m : (B, N) float64 or None
    x0_m : (B, 3) float64 or None
    batch_shape : tuple, the caller's leading axes (``()`` for a single problem)
    """

    anchor_pos_m: np.ndarray
    range_m: np.ndarray
    mask: np.ndarray
    sigma_m: np.ndarray | None
    x0_m: np.ndarray | None
    batch_shape: tuple

    @property
    def single(self) -> bool:
        return self.batch_shape == ()


def _finite_where(x: np.ndarray, m: np.ndarray, func: str, name: str, *, axis3: bool) -> None:
    fin = np.isfinite(x)
    if fin.all():
        return
    bad = ~fin.all(axis=-1) if axis3 else ~fin
    n_bad = int(np.count_nonzero(bad & m))
    if n_bad:
        raise InputError(f"The {name!r} parameter of {func} must be finite where 'mask' is "
                         f"True. Got {n_bad} link(s) with NaN/inf values instead.")


def _check_values(func, ab, rb, m):
    _finite_where(ab, m, func, "anchor_pos_m", axis3=True)
    _finite_where(rb, m, func, "range_m", axis3=False)


def _check_sigma(func, sb, m):
    _finite_where(sb, m, func, "sigma_m", axis3=False)
    if np.any((sb <= 0) & m):
        raise InputError(f"The 'sigma_m' parameter of {func} must be > 0 where 'mask' "
                         f"is True. Got minimum "
                         f"{float(np.min(np.where(m, sb, np.inf)))!r} instead.")


def weights(sigma: np.ndarray, power: float) -> np.ndarray:
    """C-contiguous weights σ^(−power), with fast paths for powers 1 and 2.

    The weight keeps the sign of σ (``sign(σ) |σ|^(−power)``), so that a negative σ gives a
    negative weight for every power and the kernels' ``weight > 0`` check rejects it (a
    plain ``σ^(−2)`` would be positive and a negative σ would pass silently). For σ > 0 the
    values are the plain σ^(−power), bit for bit.
    """
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if power == 1.0:
            w = 1.0 / sigma
        elif power == 2.0:
            w = 1.0 / (sigma * np.abs(sigma))
        else:
            w = np.copysign(np.abs(sigma) ** (-power), sigma)
    return np.ascontiguousarray(w)


def prepare(func: str, anchor_pos_m, range_m, sigma_m=None, mask=None, x0=None, *,
            check_values: bool = True) -> Problem:
    """Validate and flatten the arguments of an estimator (see module docstring).

    With ``check_values=False`` the NaN/inf and sign checks of ``anchor_pos_m`` and
    ``range_m`` are left to the compiled kernels, which flag them in the status array during
    their first pass (:func:`finish` then raises the same InputError).
    """
    a = as_float_array(anchor_pos_m, func, "anchor_pos_m", ndim_min=2, last=3, finite=False)
    r = as_float_array(range_m, func, "range_m", ndim_min=1, finite=False)
    N = a.shape[-2]
    if r.shape[-1] != N:
        raise bad_param(func, "range_m", f"an array whose last axis has size {N} (one range "
                        f"per anchor of 'anchor_pos_m' {a.shape})", f"shape {r.shape}")
    try:
        batch = np.broadcast_shapes(a.shape[:-2], r.shape[:-1])
    except ValueError:
        raise bad_param(func, "range_m", f"an array whose leading axes broadcast with those "
                        f"of 'anchor_pos_m' {a.shape}", f"shape {r.shape}") from None
    shape = batch + (N,)
    m = as_mask(mask, shape, func)
    if N == 0:
        raise bad_param(func, "anchor_pos_m", "an array with at least one anchor",
                        f"shape {a.shape}", cls=GeometryError)
    ab = a if a.shape[:-1] == shape else np.broadcast_to(a, shape + (3,))
    rb = r if r.shape == shape else np.broadcast_to(r, shape)
    if check_values:
        _check_values(func, ab, rb, m)
    B = int(np.prod(batch, dtype=np.int64))
    a3 = np.ascontiguousarray(ab).reshape(B, N, 3)
    r2 = np.ascontiguousarray(rb).reshape(B, N)
    m2 = np.ascontiguousarray(m).reshape(B, N)
    s2 = None
    if sigma_m is not None:
        s = as_float_array(sigma_m, func, "sigma_m", finite=False)
        sb = broadcast(s, shape, func, "sigma_m",
                       f"a scalar or an array broadcastable to {shape}")
        # without check_values the kernels check σ through the weights 1/σ^k (see weights())
        if check_values:
            _check_sigma(func, sb, m)
        s2 = np.ascontiguousarray(sb).reshape(B, N)
    x2 = None
    if x0 is not None:
        xa = as_float_array(x0, func, "x0", ndim_min=1, last=3)
        xb = broadcast(xa, batch + (3,), func, "x0", f"an array broadcastable to {batch + (3,)}")
        x2 = np.ascontiguousarray(xb).reshape(B, 3)
    return Problem(a3, r2, m2, s2, x2, tuple(batch))


def broadcast(x: np.ndarray, shape: tuple, func: str, name: str, expected: str,
              got: str = "shape {}") -> np.ndarray:
    """``np.broadcast_to(x, shape)``; a parameter error (``expected``, ``got``) if it fails."""
    try:
        return np.broadcast_to(x, shape)
    except ValueError:
        raise bad_param(func, name, expected, got.format(x.shape)) from None


def outputs(B: int):
    """Allocate the kernel outputs (pos, status, iterations, cost)."""
    return (np.empty((B, 3)), np.empty(B, dtype=np.int8), np.zeros(B, dtype=np.int64),
            np.empty(B))


def configure(func: str, backend, params, cls, max_iter=None, tol=None):
    """Warn for a deprecated ``backend`` and return the parameters (:func:`resolve_params`)."""
    deprecated_backend(backend, func)
    return resolve_params(func, params, cls, max_iter, tol)


def setup(func: str, backend, params, cls, anchor_pos_m, range_m, *, sigma_m=None,
          mask=None, x0=None, max_iter=None, tol=None):
    """:func:`configure` and :func:`prepare` of an estimator call: ``(params, problem)``.

    The values are checked by the compiled kernels (see :func:`prepare`).
    """
    p = configure(func, backend, params, cls, max_iter, tol)
    return p, prepare(func, anchor_pos_m, range_m, sigma_m, mask, x0,
                      check_values=False)


def setup_sequence(func: str, params, cls, anchor_pos_m, range_m, *, sigma_m=None,
                   mask=None):
    """:func:`setup` of a ``*_sequential`` estimator (one sequence of problems, each started
    from the last usable estimate): ``(params, problem)``; the batch must be 1-D."""

    p, prob = setup(func, None, params, cls, anchor_pos_m, range_m, sigma_m=sigma_m,
                    mask=mask)
    if len(prob.batch_shape) != 1:
        raise bad_param(func, "anchor_pos_m", "an array of shape (B, N, 3) (one sequence)",
                        f"an array of batch shape {prob.batch_shape}")
    return p, prob


def solve_sequence(func: str, method: str, prob: Problem, args: tuple, rtol: float) -> Estimate:
    """:func:`solve` of a ``*_sequential`` estimator: ``_kernels.<method>_chain_kernel`` runs
    the whole sequence in one call (each row warm-started from the last usable estimate)."""
    pos, st, it, cost = outputs(prob.range_m.shape[0])
    if prob.range_m.shape[0]:
        getattr(_kernels, method + "_chain_kernel")(prob.anchor_pos_m, prob.range_m, prob.mask,
                                                    *args, pos, st, it, cost)
    return finish(func, prob, pos, st, it, cost, method, rtol)


def sequential(fn):
    """Decorator of ``NAME_sequential``: its docstring ends with :data:`SEQUENTIAL_DOC`."""
    if fn.__doc__:           # None under python -OO
        fn.__doc__ += SEQUENTIAL_DOC.format(name=fn.__name__.removesuffix("_sequential"))
    return fn


#: the docstring sections every ``*_sequential`` estimator shares (after its first lines)
SEQUENTIAL_DOC = """
    Returns
    -------
    Estimate
        Of shape (B,), the rows in order.

    Raises
    ------
    InputError
        Wrong shapes or invalid values (as :func:`{name}`).
"""


def deprecated_backend(backend, func: str) -> None:
    """Warn for the deprecated ``backend=`` of a public function (one release).

    The plain-NumPy references became test oracles (``tests/_oracles.py``); every call runs
    the compiled kernel, whose results they match to rounding.
    """
    if backend is None or backend == "numba":
        return
    check_choice(backend, ("numba", "numpy"), func, "backend")
    warnings.warn(f"{func}(backend={backend!r}) is deprecated and ignored: the NumPy "
                  f"references are test oracles now, and the compiled kernel runs.",
                  DeprecationWarning, stacklevel=3)


def optional(x, ncols: int):
    """``(x, True)``, or for ``x=None`` a (1, ncols) placeholder the kernels never read."""
    return (x, True) if x is not None else (np.empty((1, ncols)), False)


def solve(func: str, method: str, kernel: str, prob: Problem, args: tuple, rtol: float,
          threads=None) -> Estimate:
    """Run one estimator's kernel on ``prob`` and return the :class:`Estimate` (:func:`finish`).

    ``_kernels.<kernel>_kernel`` is called with ``args`` between the inputs ``(a, d, m)`` and
    the outputs, on ``threads`` slices of the batch (:func:`trustloc._threads.run_sliced`).
    """
    B, N = prob.range_m.shape
    pos, st, it, cost = outputs(B)
    run_sliced(getattr(_kernels, kernel + "_kernel"),
               (prob.anchor_pos_m, prob.range_m, prob.mask, *args, pos, st, it, cost),
               B, threads, func, work_per_row=N)
    return finish(func, prob, pos, st, it, cost, method, rtol)


def finish(func: str, prob: Problem, pos, status, iters, cost, method: str,
           rtol: float) -> Estimate:
    """Reshape kernel outputs to the caller's batch; raise for a failed single problem."""
    if status.size and status.max() >= _kernels.INVALID_BASE:
        # a kernel found invalid values: rerun the NumPy checks for the exact message
        _check_values(func, prob.anchor_pos_m, prob.range_m, prob.mask)
        if prob.sigma_m is not None:
            _check_sigma(func, prob.sigma_m, prob.mask)
        if prob.sigma_m is not None:
            raise InputError(f"The 'anchor_pos_m', 'range_m' and 'sigma_m' parameters of "
                             f"{func} must be finite numbers of moderate size (|x| < 1e300, "
                             f"weights 1/sigma_m^p < 1e300). Got values whose sum overflows "
                             f"instead.")
        raise InputError(f"The 'anchor_pos_m' and 'range_m' parameters of {func} must be "
                         f"finite numbers of moderate size (|x| < 1e300). Got values whose "
                         f"sum overflows instead.")
    if prob.single:
        st = int(status[0])
        if st == Status.TOO_FEW_ANCHORS:
            n = int(np.count_nonzero(prob.mask[0]))
            raise bad_param(func, "anchor_pos_m", "at least 4 usable anchors (where 'mask' "
                            "is True)", f"{n} usable anchor(s)", cls=GeometryError)
        if st == Status.DEGENERATE_GEOMETRY:
            raise GeometryError(
                f"The 'anchor_pos_m' parameter of {func} must not be collinear or coplanar "
                f"(the centred anchor matrix is rank-deficient at relative tolerance "
                f"{rtol:g}, which leaves the target position ambiguous). Got degenerate "
                f"anchors instead.")
    bs = prob.batch_shape
    return Estimate(position_m=pos.reshape(bs + (3,)), status=status.reshape(bs),
                    iterations=iters.reshape(bs), cost=cost.reshape(bs), method=method)


def resolve_params(func: str, params, cls, max_iter=None, tol=None):
    """Return ``params`` (default ``cls()``) with ``max_iter``/``tol`` overrides applied."""
    import dataclasses

    if params is None:
        params = cls()
    elif not isinstance(params, cls):
        raise bad_param(func, "params", f"a {cls.__name__} instance or None",
                        type(params).__name__)
    changes = {}
    if max_iter is not None:
        if not hasattr(params, "max_iter"):
            raise bad_param(func, "max_iter", f"None for {cls.__name__} (closed form)",
                            max_iter)
        check_positive(max_iter, func, "max_iter", integer=True)
        changes["max_iter"] = int(max_iter)
    if tol is not None:
        if not hasattr(params, "tol"):
            raise bad_param(func, "tol", f"None for {cls.__name__} (closed form)", tol)
        check_positive(tol, func, "tol")
        changes["tol"] = float(tol)
    return dataclasses.replace(params, **changes) if changes else params


def check_rtol(value, func: str) -> float:
    return check_in_range(value, 0.0, 1.0, func, "geometry_rtol", lo_open=True, hi_open=True)


def anchor_conditioning(anchor_pos_m, mask=None) -> np.ndarray:
    """How far the usable anchors of each problem are from collinear/coplanar.

    The ratio σ_min/σ_max of the centred anchor matrix Q (rows p°_n − c, c the centroid of
    the usable anchors): 1 for an isotropic spread, 0 for coplanar (or collinear, or fewer
    than 4 distinct) anchors. The estimators report ``Status.DEGENERATE_GEOMETRY`` when it is
    below ``geometry_rtol`` (default :data:`GEOMETRY_RTOL` = 1e-6, up to the factor ~3 of
    the kernels' minor-ratio test). Above it an estimate is returned with status OK, and
    its error grows like (range noise)/ratio: a nearly coplanar set of anchors is a valid
    but weak geometry. Raise ``geometry_rtol`` in the method's parameters (e.g.
    ``LSParams(geometry_rtol=1e-2)``) to have weak geometries reported as degenerate.

    Parameters
    ----------
    anchor_pos_m : array_like, shape (..., N, 3)
    mask : array_like of bool, shape (..., N), optional

    Returns
    -------
    ratio : ndarray, shape (...)
        In [0, 1]; 0 where fewer than 2 anchors are usable.
    """
    func = "anchor_conditioning"
    a = as_float_array(anchor_pos_m, func, "anchor_pos_m", ndim_min=2, last=3, finite=False)
    m = as_mask(mask, a.shape[:-1], func)
    _finite_where(a, m, func, "anchor_pos_m", axis3=True)
    w = m.astype(np.float64)
    cnt = w.sum(-1)
    a0 = np.where(m[..., None], a, 0.0)
    c = a0.sum(-2) / np.maximum(cnt, 1.0)[..., None]
    q = np.where(m[..., None], a0 - c[..., None, :], 0.0)
    s = np.linalg.svd(q, compute_uv=False)               # (..., min(N, 3)), descending
    if s.shape[-1] < 3:
        return np.zeros(s.shape[:-1])
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(s[..., 0] > 0, s[..., 2] / s[..., 0], 0.0)
    return np.where(cnt >= 2, r, 0.0)
