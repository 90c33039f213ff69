"""Small containers shared by estimators, detectors and the simulation.

Shapes: ``B`` trials/targets (any number of leading axes is allowed where documented),
``N`` anchor slots per target (``mask`` marks the used ones).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from ._validate import as_float_array, as_mask
from .errors import InputError


class Status(IntEnum):
    """Per-trial outcome of an estimator."""

    OK = 0                   #: converged (or a closed-form solve succeeded)
    MAX_ITER = 1             #: stopped at the iteration limit; the estimate is the last iterate
    TOO_FEW_ANCHORS = 2      #: fewer than 4 usable anchors; position is NaN
    DEGENERATE_GEOMETRY = 3  #: collinear/coplanar anchors (rank-deficient); position is NaN
    NON_FINITE = 4           #: the iteration produced NaN/inf; position is NaN


@dataclass(frozen=True)
class Estimate:
    """Result of :func:`trustloc.estimate` (batched).

    Attributes
    ----------
    position_m : ndarray, shape (..., 3)
        Estimated target positions. NaN exactly where ``status`` is TOO_FEW_ANCHORS,
        DEGENERATE_GEOMETRY or NON_FINITE.
    status : ndarray of int8, shape (...)
        :class:`Status` codes.
    iterations : ndarray of int, shape (...)
        Iterations used (0 for closed forms).
    cost : ndarray, shape (...)
        Final value of the method's objective at ``position_m``.
    method : str
    """

    position_m: np.ndarray
    status: np.ndarray
    iterations: np.ndarray
    cost: np.ndarray
    method: str

    @property
    def converged(self) -> np.ndarray:
        """Boolean array, True where ``status == Status.OK``."""
        return self.status == Status.OK

    @property
    def usable(self) -> np.ndarray:
        """True where a finite position was produced (OK or MAX_ITER)."""
        return (self.status == Status.OK) | (self.status == Status.MAX_ITER)


@dataclass(frozen=True)
class Links:
    """What targets receive from their anchors in one time step (checked on creation).

    Attributes
    ----------
    anchor_pos_m : (B, N, 3) broadcast anchor positions p°
    range_m : (B, N) measured ranges d°
    sigma_p_m : (B, N) broadcast position-error levels σ_p (standard deviation, m)
    mask : (B, N) bool, True for links that exist
    anchor_id : (B, N) int, global id of the anchor in each slot (-1 for empty slots)
    """

    anchor_pos_m: np.ndarray
    range_m: np.ndarray
    sigma_p_m: np.ndarray
    mask: np.ndarray
    anchor_id: np.ndarray

    @classmethod
    def create(cls, anchor_pos_m, range_m, sigma_p_m=None, mask=None, anchor_id=None,
               func: str = "Links.create") -> Links:
        """Check and normalise one step's links to batched shapes.

        ``anchor_pos_m`` may be (N, 3) for one target or (B, N, 3); the other arrays must
        broadcast to (B, N). Masked-out slots may hold anything finite.
        """
        a = as_float_array(anchor_pos_m, func, "anchor_pos_m", ndim_min=2, last=3)
        if a.ndim == 2:
            a = a[None]
        if a.ndim != 3:
            raise InputError(f"The 'anchor_pos_m' parameter of {func} must have shape (N, 3) "
                             f"or (B, N, 3). Got shape {a.shape} instead.")
        shape = a.shape[:2]

        def _bcast(x, name, **kw):
            arr = as_float_array(x, func, name, **kw)
            try:
                return np.broadcast_to(arr, shape).copy()
            except ValueError:
                raise InputError(f"The {name!r} parameter of {func} must broadcast to "
                                 f"{shape} to match 'anchor_pos_m' {a.shape}. Got shape "
                                 f"{arr.shape} instead.") from None

        r = _bcast(range_m, "range_m")
        s = np.zeros(shape) if sigma_p_m is None else _bcast(sigma_p_m, "sigma_p_m",
                                                               nonneg=True)
        m = np.array(as_mask(mask, shape, func))
        if anchor_id is None:
            ids = np.where(m, np.broadcast_to(np.arange(shape[1]), shape), -1)
        else:
            raw = np.asarray(anchor_id)
            if raw.dtype.kind not in "iub" and not (
                    raw.dtype.kind == "f" and np.all(np.isfinite(raw))
                    and np.all(raw == np.round(raw))):
                # a cast to int64 would silently truncate 1.5 to 1 (another anchor's id)
                raise InputError(f"The 'anchor_id' parameter of {func} must be integers "
                                 f"broadcastable to {shape}. Got values of dtype "
                                 f"{raw.dtype} that are not all integers instead.")
            try:
                ids = np.broadcast_to(np.asarray(anchor_id, dtype=np.int64), shape).copy()
            except (ValueError, TypeError):
                raise InputError(f"The 'anchor_id' parameter of {func} must be integers "
                                 f"broadcastable to {shape}. Got shape "
                                 f"{np.shape(anchor_id)} instead.") from None
        return cls(a, r, s, m, ids)

    @property
    def batch_size(self) -> int:
        return self.anchor_pos_m.shape[0]

    @property
    def n_slots(self) -> int:
        return self.anchor_pos_m.shape[1]
