"""Detection and security metrics (Sec. VI-D, VII).

* detection rate P_d: flagged links among the falsified ones;
* false-alarm rate P_f: flagged links among the honest ones;
* localization error ‖p̂ − p‖;
* attack effectiveness E: the increase of the mean localization error over the no-attack run
  with the same seed (common random numbers), E_d the same with a detector in place, and the
  paper's model E_d = E (1 − P_d) (``eq:atkeffectivesness1``).

All counts are over (link, time step) pairs of the used slots (``mask``). This module is the
one place where P_d, P_f, E and E_d are computed: the simulations (:mod:`trustloc.sim`) and
the experiments keep :class:`ConfusionCounts` and call the functions here.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, fields

import numpy as np

from .._validate import as_float_array
from ..errors import InputError

#: the field names of :class:`ConfusionCounts`, in the order of the rows' columns
COUNT_FIELDS = ("tp", "fn", "fp", "tn")


def _ratio(num, den):
    """``num/den``, NaN where ``den == 0`` (a rate of an empty set is undefined, not 0)."""
    num, den = np.asarray(num), np.asarray(den)
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.where(den > 0, num / np.maximum(den, 1), np.nan)
    return float(r) if r.ndim == 0 else r


@dataclass(frozen=True)
class ConfusionCounts:
    """Confusion counts of a detector's flags against the falsification ground truth.

    Each field is an int or an integer array (all of one shape): counts of (link, time step)
    pairs. ``tp``: falsified and flagged; ``fn``: falsified, not flagged; ``fp``: honest and
    flagged (false alarm); ``tn``: honest, not flagged.
    """

    tp: object = 0
    fn: object = 0
    fp: object = 0
    tn: object = 0

    @property
    def detection_rate(self):
        """P_d = tp / (tp + fn), flagged among falsified (NaN where nothing was falsified)."""
        return _ratio(self.tp, np.asarray(self.tp) + self.fn)

    @property
    def false_alarm_rate(self):
        """P_f = fp / (fp + tn), flagged among honest (NaN where nothing was honest)."""
        return _ratio(self.fp, np.asarray(self.fp) + self.tn)

    def rates(self):
        """``(P_d, P_f)``."""
        return self.detection_rate, self.false_alarm_rate

    def __add__(self, other: ConfusionCounts) -> ConfusionCounts:
        if not isinstance(other, ConfusionCounts):
            return NotImplemented
        return ConfusionCounts(*(getattr(self, k) + getattr(other, k) for k in COUNT_FIELDS))

    def __getitem__(self, index) -> ConfusionCounts:
        """The counts at ``index`` of every field's array (e.g. one attack row)."""
        return ConfusionCounts(*(np.asarray(getattr(self, k))[index] for k in COUNT_FIELDS))

    def total(self, axis=None) -> ConfusionCounts:
        """Counts summed over ``axis`` (default all); Python ints when scalar."""
        out = [np.sum(getattr(self, k), axis=axis) for k in COUNT_FIELDS]
        return ConfusionCounts(*(int(v) if np.ndim(v) == 0 else v for v in out))

    def as_row(self, prefix: str = "") -> dict:
        """``{prefix + "tp": int, ...}`` for a result row (scalar counts only)."""
        return {prefix + k: int(getattr(self, k)) for k in COUNT_FIELDS}

    @classmethod
    def from_row(cls, row, prefix: str = "") -> ConfusionCounts:
        """The counts stored in a result row by :meth:`as_row`."""
        return cls(*(int(row[prefix + k]) for k in COUNT_FIELDS))

    @classmethod
    def sum_rows(cls, rows: Iterable, prefix: str = "") -> ConfusionCounts:
        """The pooled counts of several result rows."""
        total = cls()
        for r in rows:
            total = total + cls.from_row(r, prefix)
        return total

    @classmethod
    def concat(cls, parts: Sequence[ConfusionCounts], axis: int = 0) -> ConfusionCounts:
        """Array counts of several parts joined along ``axis``."""
        return cls(*(np.concatenate([np.atleast_1d(getattr(c, k)) for c in parts], axis=axis)
                     for k in COUNT_FIELDS))

    @classmethod
    def zeros(cls, shape) -> ConfusionCounts:
        """Integer zero arrays of ``shape`` (to be filled in place)."""
        return cls(*(np.zeros(shape, np.int64) for _ in fields(cls)))


def _bool(x, name, func):
    a = np.asarray(x)
    if a.dtype != bool:
        raise InputError(f"The {name!r} parameter of {func} must be a boolean array. "
                         f"Got dtype {a.dtype} instead.")
    return a


def detection_counts(flags, truth, mask=None, axis=None) -> ConfusionCounts:
    """Confusion counts of per-link flags against the ground truth.

    Parameters
    ----------
    flags, truth : (..., N) bool, flagged links and falsified links
    mask : (..., N) bool, optional, used slots (default all)
    axis : int or tuple, optional, axes to sum over (default all)

    Returns
    -------
    ConfusionCounts
        ``tp, fn, fp, tn`` (int arrays, or ints when summed over all axes).
    """
    f = "detection_counts"
    fl = _bool(flags, "flags", f)
    tr = _bool(truth, "truth", f)
    if fl.shape != tr.shape:
        raise InputError(f"The 'flags' and 'truth' parameters of {f} must have the same "
                         f"shape. Got {fl.shape} and {tr.shape} instead.")
    m = np.ones_like(fl) if mask is None else np.broadcast_to(_bool(mask, "mask", f), fl.shape)
    c = ConfusionCounts(np.sum(fl & tr & m, axis=axis), np.sum(~fl & tr & m, axis=axis),
                        np.sum(fl & ~tr & m, axis=axis), np.sum(~fl & ~tr & m, axis=axis))
    return c.total(()) if axis is None else c


def detection_rates(flags, truth, mask=None, axis=None):
    """(P_d, P_f): flagged among falsified, flagged among honest (NaN where undefined)."""
    return detection_counts(flags, truth, mask, axis).rates()


def localization_error(position_m, true_position_m) -> np.ndarray:
    """‖p̂ − p‖ (m), shape (...,); NaN where the estimate is NaN."""
    p = as_float_array(position_m, "localization_error", "position_m", last=3, finite=False)
    q = as_float_array(true_position_m, "localization_error", "true_position_m", last=3)
    return np.linalg.norm(p - q, axis=-1)


def effectiveness_per_run(error_attacked_m, error_clean_m) -> np.ndarray:
    """Per-run samples of E (E_d with a detector): attacked minus clean error of each run (m).

    The runs are paired (same seed, common random numbers); the mean of the samples is
    :func:`attack_effectiveness` when no run is missing, and their spread gives its
    standard error. ``error_clean_m`` broadcasts against ``error_attacked_m`` (e.g. one clean
    row against many attack rows).
    """
    a = as_float_array(error_attacked_m, "effectiveness_per_run", "error_attacked_m",
                       finite=False)
    c = as_float_array(error_clean_m, "effectiveness_per_run", "error_clean_m", finite=False)
    return a - c


def attack_effectiveness(error_attacked_m, error_clean_m) -> float:
    """E (or E_d with a detector): mean error under attack minus mean error without (m).

    Both arrays come from runs with the same seed (same swarm, noise and attack draws), so
    the difference is the attack's.
    """
    a = as_float_array(error_attacked_m, "attack_effectiveness", "error_attacked_m",
                       finite=False)
    c = as_float_array(error_clean_m, "attack_effectiveness", "error_clean_m", finite=False)
    return float(np.nanmean(a) - np.nanmean(c))


def effectiveness_under_detection(effectiveness_m, detection_rate) -> float:
    """The paper's model E_d = E (1 − P_d) (``eq:atkeffectivesness1``)."""
    return float(effectiveness_m) * (1.0 - float(detection_rate))
