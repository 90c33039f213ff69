"""Time units of real files: the one home of the unit table and the rules that use it.

The rule for every file trustloc reads beside a log (truth, tracks): times are seconds on
the recording's own clock. A time column's unit is taken from the format where the format
fixes it (``t_s`` and TUM: seconds; the rostopic/ROS convention: a ``timestamp`` or
``%time`` column whose first value exceeds 1e15 is nanoseconds since 1970), else it must be
given (``--time-unit``/``--truth-time-unit``). After reading, :func:`check_same_clock` asks
for the unit in CLI words when a track and its truth do not overlap in time.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError

__all__ = ["TIME_UNITS", "guess_time_unit", "check_same_clock"]

#: seconds per unit
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}


def guess_time_unit(column: str, first_value: float) -> str | None:
    """The unit a time column's name and first value fix, or None (the user must say)."""
    name = column.strip().lower()
    if name in ("t_s", "time_s"):
        return "s"
    if name in ("timestamp", "%time", "#timestamp", "field.stamp") and first_value > 1e15:
        return "ns"
    return None


def check_same_clock(track_t_s, truth_t_s, *, track_option: str = "--time-unit",
                     truth_option: str = "--truth-time-unit") -> None:
    """Raise an :class:`InputError` in CLI words when the track's times (s) and the truth's
    (s) overlap over less than 1 % of the track's span: one of the two units is wrong."""
    a = np.asarray(track_t_s, float)
    b = np.asarray(truth_t_s, float)
    a, b = a[np.isfinite(a)], b[np.isfinite(b)]
    if a.size == 0 or b.size == 0:
        return
    overlap = min(a.max(), b.max()) - max(a.min(), b.min())
    if overlap > 0.01 * max(a.max() - a.min(), 1e-9):
        return
    hint = _unit_hint(a, b)
    if hint is None:
        why = ("their spans agree, so the truth is probably of another recording (or the "
               "two clocks have different origins); give the truth of this recording")
    else:
        why = (f"the truth's span is about {hint} the track's, so a time unit is probably "
               f"wrong; give {truth_option} s|ms|us|ns (or {track_option} for the track)")
    raise InputError(
        f"the track's times ({a.min():.6g} to {a.max():.6g} s) do not overlap the "
        f"truth's ({b.min():.6g} to {b.max():.6g} s): {why}")


def _unit_hint(a, b) -> str | None:
    """How the truth's time span compares with the track's, as a unit ratio ("1000×",
    "1/1e+06×"), when the spans differ by a factor of 30 or more; None when they agree."""
    sa = max(float(a.max() - a.min()), 1e-9)
    sb = max(float(b.max() - b.min()), 1e-9)
    r = sb / sa
    if 1 / 30 < r < 30:
        return None
    k = 10 ** (3 * round(np.log10(r) / 3))
    return f"{k:g}×" if k >= 1 else f"1/{1 / k:g} of"
