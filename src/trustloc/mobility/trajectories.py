"""Recorded flight trajectories: one container, file loaders, resampling and placement.

The security simulations of the paper (Sec. VII, ``tab:setup2``) drive the target UAV with
downsampled real flights (UZH-FPV, Mid-Air, VECTOR). This module reads such flights from the
layouts people actually have on disk and turns them into something a simulation can query at
any time: :class:`Trajectory` (time stamps and positions, immutable), :func:`load_trajectory`,
:meth:`Trajectory.resample` with explicit gap policies, and placement transforms
(:meth:`Trajectory.transformed`, :meth:`Trajectory.centered`, :meth:`Trajectory.looped`).

Only positions are read; orientations, velocities and biases in the files are ignored.

Supported layouts (``format``):

``"tum"``
    whitespace separated ``timestamp tx ty tz qx qy qz qw``, stamps in seconds, optional
    ``#`` comment lines (a ``# timestamp tx ...`` comment is read as the header).
``"euroc"``
    EuRoC ground-truth CSV, header ``#timestamp, p_RS_R_x [m], p_RS_R_y [m], ...``, stamps in
    nanoseconds.
``"rostopic"``
    ``rostopic echo -p`` CSV export, header ``%time,field.header.seq,field.header.stamp,...``
    with nanosecond stamps; positions from ``field.pose.position.*`` (PoseStamped),
    ``field.pose.pose.position.*`` (Odometry, PoseWithCovarianceStamped),
    ``field.transform.translation.*`` (TransformStamped) or ``field.point.*`` (PointStamped).
    The message stamp ``field.header.stamp`` is used when present, else ``%time``.
``"csv"``
    any delimited file. Header names are recognised (``timestamp,tx,ty,tz`` uses seconds, the
    TUM convention; a unit in the time column's name such as ``time_ns`` or ``t [ms]`` is
    used); anything else needs ``time_col``, ``pos_cols`` and ``time_unit``.

``"auto"`` picks one of these from the file content: header names first, then the column
count of a header-less whitespace file (8 columns: TUM). The time unit is taken only from
the format (or from a unit in the header name); the magnitude of the stamps is used to
*check* it (a "seconds" file whose stamps look like nanoseconds since 1970 is refused with
the option to give), never to silently pick another unit.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from .._docfill import docfiller
from .._validate import as_float_array, check_choice, check_positive
from ..errors import InputError, TrajectoryFormatError, bad_param
from ..io.timeunits import TIME_UNITS

__all__ = ["Trajectory", "load_trajectory", "find_shared_trajectory", "FORMATS", "TIME_UNITS",
           "GAP_POLICIES"]

#: docstring text shared by :meth:`Trajectory.gaps` and :meth:`Trajectory.segments`
_DOCS = {
    "max_gap_s": """
        max_gap_s : float, optional
            Gap threshold (s); default 5 median sample periods.""",
}
_fill_doc = docfiller(_DOCS)

#: Layouts understood by :func:`load_trajectory`.
FORMATS = ("auto", "tum", "euroc", "rostopic", "csv")
#: Seconds per unit of the time column.
#: Policies of :meth:`Trajectory.resample` for gaps longer than ``max_gap_s``.
GAP_POLICIES = ("split", "hold", "interpolate")
#: Default gap threshold, in median sample periods.
DEFAULT_GAP_PERIODS = 5.0


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A recorded or generated flight: positions at strictly increasing times.

    Parameters
    ----------
    t_s : array_like, shape (T,)
        Time stamps in seconds, strictly increasing, finite, ``T >= 2``.
    pos_m : array_like, shape (T, 3)
        Positions in metres (x, y, z), finite.
    name : str
        Short name (the file stem for loaded files).
    source : str
        Where it came from (a path, or a description of the transform that made it).
    meta : mapping, optional
        Read-only metadata: the loader records ``format``, ``time_unit``, ``time_col``,
        ``pos_cols``, ``delimiter``; :meth:`resample` records ``gap_policy``, ``max_gap_s``
        and the bridged, held or dropped gaps.

    Notes
    -----
    Both arrays are copied and made read-only: a Trajectory never changes, every transform
    returns a new one. Equality is identity (``eq=False``); compare arrays explicitly.

    Examples
    --------
    >>> import numpy as np
    >>> tr = Trajectory(np.array([0.0, 1.0, 2.0]), np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0.]]))
    >>> tr.position_at([0.5, 1.5])[:, 0]
    array([0.5, 1.5])
    """

    t_s: np.ndarray
    pos_m: np.ndarray
    name: str = ""
    source: str = ""
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        func = "Trajectory"
        t = as_float_array(self.t_s, func, "t_s")
        p = as_float_array(self.pos_m, func, "pos_m", last=3)
        if t.ndim != 1 or t.shape[0] < 2:
            raise bad_param(func, "t_s", "a 1-D array of at least 2 time stamps",
                            f"an array of shape {t.shape}")
        if p.shape != (t.shape[0], 3):
            raise bad_param(func, "pos_m", f"an array of shape {(t.shape[0], 3)} matching t_s",
                            f"an array of shape {p.shape}")
        dt = np.diff(t)
        if np.any(dt <= 0):
            i = int(np.flatnonzero(dt <= 0)[0])
            raise bad_param(func, "t_s", "strictly increasing",
                            f"t_s[{i + 1}] = {t[i + 1]!r} after t_s[{i}] = {t[i]!r}")
        object.__setattr__(self, "t_s", _frozen(t))
        object.__setattr__(self, "pos_m", _frozen(p))
        object.__setattr__(self, "meta", MappingProxyType(dict(self.meta)))

    # ------------------------------------------------------------------ basic properties
    def __len__(self) -> int:
        return int(self.t_s.shape[0])

    def __repr__(self) -> str:
        return (f"Trajectory(name={self.name!r}, samples={len(self)}, "
                f"t=[{self.t_start_s:.6g}, {self.t_end_s:.6g}] s)")

    @property
    def t_start_s(self) -> float:
        """First time stamp (s)."""
        return float(self.t_s[0])

    @property
    def t_end_s(self) -> float:
        """Last time stamp (s)."""
        return float(self.t_s[-1])

    @property
    def duration_s(self) -> float:
        """``t_end_s - t_start_s`` (s)."""
        return float(self.t_s[-1] - self.t_s[0])

    @property
    def median_dt_s(self) -> float:
        """Median sample period (s)."""
        return float(np.median(np.diff(self.t_s)))

    def _gap_limit(self, max_gap_s, func: str) -> float:
        if max_gap_s is None:
            return DEFAULT_GAP_PERIODS * self.median_dt_s
        check_positive(max_gap_s, func, "max_gap_s")
        return float(max_gap_s)

    @_fill_doc
    def gaps(self, max_gap_s: float | None = None) -> np.ndarray:
        """Indices ``i`` such that ``t_s[i+1] - t_s[i] > max_gap_s``.

        Parameters
        ----------
        %(max_gap_s)s

        Returns
        -------
        ndarray of int, shape (G,)
        """
        lim = self._gap_limit(max_gap_s, "Trajectory.gaps")
        return np.flatnonzero(np.diff(self.t_s) > lim)

    # ------------------------------------------------------------------ description
    def describe(self, max_gap_s: float | None = None) -> dict:
        """Summary statistics of the flight (what ``trustloc trajectory info`` prints).

        Parameters
        ----------
        max_gap_s : float, optional
            Steps longer than this (s) are reported as gaps and left out of the speed
            statistics. Default: 5 median sample periods.

        Returns
        -------
        dict
            ``name``, ``source``, ``format`` (when loaded from a file), ``samples``,
            ``t_start_s``, ``duration_s``, ``rate_hz`` (1 / median period), ``dt_min_s``,
            ``dt_max_s``, ``max_gap_s`` (the threshold used), ``gap_count``,
            ``longest_gap_s`` (0 without gaps), ``gaps`` (list of ``(start_s, length_s)``
            with ``start_s`` relative to the first stamp, rounded to 1 µs), ``extent_x_m``,
            ``extent_y_m``, ``extent_z_m`` (max − min per axis), ``path_length_m`` (sum of
            straight steps, gaps included), ``speed_mean_mps``, ``speed_median_mps``,
            ``speed_p95_mps``, ``speed_max_mps`` (finite differences of consecutive
            samples, steps longer than ``max_gap_s`` excluded).
        """
        lim = self._gap_limit(max_gap_s, "Trajectory.describe")
        t, p = self.t_s, self.pos_m
        dt = np.diff(t)
        step_m = np.linalg.norm(np.diff(p, axis=0), axis=1)
        gap = dt > lim
        gi = np.flatnonzero(gap)
        speed = step_m[~gap] / dt[~gap]
        ext = p.max(axis=0) - p.min(axis=0)
        out: dict[str, Any] = {"name": self.name, "source": self.source}
        if "format" in self.meta:
            out["format"] = self.meta["format"]
        if speed.size:
            sp = (float(speed.mean()), float(np.median(speed)), float(np.percentile(speed, 95)),
                  float(speed.max()))
        else:
            sp = (math.nan,) * 4
        out.update({
            "samples": len(self),
            "t_start_s": self.t_start_s,
            "duration_s": self.duration_s,
            "rate_hz": 1.0 / self.median_dt_s,
            "dt_min_s": float(dt.min()),
            "dt_max_s": float(dt.max()),
            "max_gap_s": lim,
            "gap_count": int(gi.size),
            "longest_gap_s": float(dt[gi].max()) if gi.size else 0.0,
            "gaps": [(round(float(t[i] - t[0]), 6), round(float(dt[i]), 6)) for i in gi],
            "extent_x_m": float(ext[0]),
            "extent_y_m": float(ext[1]),
            "extent_z_m": float(ext[2]),
            "path_length_m": float(step_m.sum()),
            "speed_mean_mps": sp[0],
            "speed_median_mps": sp[1],
            "speed_p95_mps": sp[2],
            "speed_max_mps": sp[3],
        })
        return out

    # ------------------------------------------------------------------ queries
    def position_at(self, t_s, *, outside: str = "raise") -> np.ndarray:
        """Linearly interpolated positions at arbitrary times (vectorised).

        Parameters
        ----------
        t_s : array_like, shape (...)
            Query times (s), any shape.
        outside : {"raise", "hold"}
            Times outside ``[t_start_s, t_end_s]``: raise :class:`InputError`, or hold the
            first/last position.

        Returns
        -------
        ndarray, shape (..., 3)

        Notes
        -----
        Interpolation is linear between neighbouring samples, also across gaps; use
        :meth:`resample` to decide explicitly what happens in gaps.
        """
        func = "Trajectory.position_at"
        check_choice(outside, ("raise", "hold"), func, "outside")
        q = as_float_array(t_s, func, "t_s")
        if outside == "raise" and q.size:
            lo, hi = float(q.min()), float(q.max())
            tol = 1e-9 * max(1.0, abs(self.t_end_s))
            if lo < self.t_start_s - tol or hi > self.t_end_s + tol:
                raise InputError(
                    f"The 't_s' parameter of {func} must lie in [{self.t_start_s!r}, "
                    f"{self.t_end_s!r}] (the trajectory's time span). Got [{lo!r}, {hi!r}] "
                    "instead; use looped(...) or outside='hold'.")
        flat = q.reshape(-1)
        t = self.t_s
        # searchsorted once, then one fused lerp for the three axes
        j = np.clip(np.searchsorted(t, flat, side="right") - 1, 0, len(t) - 2)
        w = np.clip((flat - t[j]) / (t[j + 1] - t[j]), 0.0, 1.0)[:, None]
        out = self.pos_m[j] * (1.0 - w) + self.pos_m[j + 1] * w
        return out.reshape(q.shape + (3,))

    # ------------------------------------------------------------------ gaps and resampling
    @_fill_doc
    def segments(self, max_gap_s: float | None = None) -> list[Trajectory]:
        """Split at gaps longer than ``max_gap_s`` (no resampling).

        Parameters
        ----------
        %(max_gap_s)s

        Returns
        -------
        list of Trajectory
            Pieces in time order. A piece of a single sample (isolated between two gaps)
            cannot form a trajectory and is dropped; each returned piece lists the dropped
            stamps in ``meta["dropped_samples_s"]`` and its index in ``meta["segment"]``.
        """
        lim = self._gap_limit(max_gap_s, "Trajectory.segments")
        gi = np.flatnonzero(np.diff(self.t_s) > lim)
        starts = np.concatenate(([0], gi + 1))
        stops = np.concatenate((gi + 1, [len(self)]))
        keep = (stops - starts) >= 2
        dropped = tuple(float(self.t_s[a]) for a, b in zip(starts[~keep], stops[~keep]))
        out = []
        for k, (a, b) in enumerate(zip(starts[keep], stops[keep])):
            meta = dict(self.meta, segment=k, max_gap_s=lim, dropped_samples_s=dropped)
            out.append(Trajectory(self.t_s[a:b], self.pos_m[a:b],
                                  name=f"{self.name}[{k}]", source=self.source, meta=meta))
        return out

    def resample(self, dt_s: float, *, gap_policy: str = "split",
                 max_gap_s: float | None = None):
        """Resample on a regular time grid, with an explicit policy for long gaps.

        Parameters
        ----------
        dt_s : float
            Output sample period (s), > 0.
        gap_policy : {"split", "hold", "interpolate"}
            What to do over gaps longer than ``max_gap_s`` (shorter gaps are always
            interpolated linearly):

            ``"split"``
                return a list of trajectories, one per gap-free segment, each on its own
                grid ``t0 + k dt_s`` starting at the segment's first stamp. Segments too
                short to give 2 grid samples are dropped and listed in
                ``meta["dropped_segments"]`` as ``(start_s, length_s)``.
            ``"hold"``
                one trajectory on the grid over the whole span; inside a long gap the
                position stays at the last sample before it (a step at the gap's end).
                The held gaps are listed in ``meta["held_gaps"]``.
            ``"interpolate"``
                one trajectory, linear across long gaps too; the bridged gaps are listed in
                ``meta["bridged_gaps"]`` so that nothing is bridged silently.
        max_gap_s : float, optional
            Gap threshold (s); default 5 median sample periods of the input.

        Returns
        -------
        Trajectory or list of Trajectory
            A list for ``"split"`` (even with no gap), a Trajectory otherwise. Gaps are given
            as ``(start_s, length_s)`` with absolute start times.

        Raises
        ------
        InputError
            ``dt_s`` too long to give 2 grid samples (for ``"split"``: in any segment).

        Notes
        -----
        The grid is ``t_start_s + k dt_s`` for ``k = 0, 1, …`` up to and including the last
        grid point not after ``t_end_s`` (the end stamp itself is not added).
        """
        func = "Trajectory.resample"
        check_positive(dt_s, func, "dt_s")
        check_choice(gap_policy, GAP_POLICIES, func, "gap_policy")
        lim = self._gap_limit(max_gap_s, func)
        dt_s = float(dt_s)
        gi = self.gaps(lim)
        gap_list = tuple((float(self.t_s[i]), float(self.t_s[i + 1] - self.t_s[i])) for i in gi)
        base = dict(self.meta, gap_policy=gap_policy, max_gap_s=lim, dt_s=dt_s)
        if gap_policy == "split":
            segs = self.segments(lim) if gi.size else [self]
            out, dropped = [], []
            for seg in segs:
                grid = _grid(seg.t_start_s, seg.t_end_s, dt_s)
                if grid.size < 2:
                    dropped.append((seg.t_start_s, seg.duration_s))
                    continue
                out.append((seg, grid))
            if not out:  # an empty list would hide where the samples went: say it
                longest = max(seg.duration_s for seg in segs)
                raise bad_param(func, "dt_s", "at most half the duration of the longest "
                                f"gap-free segment ({longest!r} s)", dt_s)
            res = []
            for k, (seg, grid) in enumerate(out):
                meta = dict(base, segment=k, gaps=gap_list, dropped_segments=tuple(dropped))
                res.append(Trajectory(grid, seg.position_at(grid), name=f"{self.name}[{k}]",
                                      source=self.source, meta=meta))
            return res
        grid = _grid(self.t_start_s, self.t_end_s, dt_s)
        if grid.size < 2:
            raise bad_param(func, "dt_s", f"at most half the duration ({self.duration_s!r} s)",
                            dt_s)
        pos = self.position_at(grid)
        if gap_policy == "hold" and gi.size:
            t = self.t_s
            j = np.searchsorted(t, grid, side="right") - 1  # sample at or before each grid t
            in_gap = np.isin(j, gi) & (grid > t[np.clip(j, 0, len(t) - 1)])
            pos[in_gap] = self.pos_m[j[in_gap]]
            base["held_gaps"] = gap_list
        elif gap_policy == "interpolate":
            base["bridged_gaps"] = gap_list
        return Trajectory(grid, pos, name=self.name, source=self.source, meta=base)

    # ------------------------------------------------------------------ placement
    def transformed(self, offset_m=(0.0, 0.0, 0.0), yaw_rad: float = 0.0,
                    time_shift_s: float = 0.0, *, rotate_about: str = "origin") -> Trajectory:
        """Rotate about the vertical axis, translate, and shift in time.

        ``p' = R_z(yaw) (p - c) + c + offset``, ``t' = t + time_shift_s``, with ``c`` the
        rotation centre.

        Parameters
        ----------
        offset_m : array_like, shape (3,)
            Translation (m), applied after the rotation.
        yaw_rad : float
            Rotation about +z (rad, counter-clockwise seen from above).
        time_shift_s : float
            Added to every stamp (s).
        rotate_about : {"origin", "start", "centre"}
            Rotation centre: the coordinate origin, the first position, or the centre of
            the bounding box.

        Returns
        -------
        Trajectory
        """
        func = "Trajectory.transformed"
        off = as_float_array(offset_m, func, "offset_m", last=3).reshape(3)
        for nm, v in (("yaw_rad", yaw_rad), ("time_shift_s", time_shift_s)):
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) \
                    or not np.isfinite(v):
                raise bad_param(func, nm, "a finite number", v)
        check_choice(rotate_about, ("origin", "start", "centre"), func, "rotate_about")
        c = {"origin": np.zeros(3), "start": self.pos_m[0],
             "centre": 0.5 * (self.pos_m.min(axis=0) + self.pos_m.max(axis=0))}[rotate_about]
        cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
        rot = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
        pos = (self.pos_m - c) @ rot.T + c + off
        meta = dict(self.meta)
        meta["transforms"] = tuple(meta.get("transforms", ())) + (
            {"offset_m": tuple(off.tolist()), "yaw_rad": float(yaw_rad),
             "time_shift_s": float(time_shift_s), "rotate_about": rotate_about},)
        return Trajectory(self.t_s + float(time_shift_s), pos, name=self.name,
                          source=self.source, meta=meta)

    def centered(self, at_m=(0.0, 0.0, 0.0), *, start_time_s: float | None = 0.0
                 ) -> Trajectory:
        """Translate so that the bounding-box centre sits at ``at_m``.

        Parameters
        ----------
        at_m : array_like, shape (3,)
            Where the centre of the bounding box goes (m), e.g. the centre of the map.
        start_time_s : float or None
            New first stamp (s); ``None`` keeps the stamps.

        Returns
        -------
        Trajectory
        """
        at = as_float_array(at_m, "Trajectory.centered", "at_m", last=3).reshape(3)
        c = 0.5 * (self.pos_m.min(axis=0) + self.pos_m.max(axis=0))
        shift = 0.0 if start_time_s is None else float(start_time_s) - self.t_start_s
        return self.transformed(offset_m=at - c, time_shift_s=shift)

    def looped(self, duration_s: float, *, mode: str = "pingpong") -> Trajectory:
        """Repeat the flight until it lasts ``duration_s``.

        Parameters
        ----------
        duration_s : float
            Length of the result (s), from the same first stamp; may be shorter than the
            flight (then it is cut).
        mode : {"pingpong", "wrap"}
            ``"pingpong"``: forward, then backward in time, then forward… — continuous in
            position (the velocity reverses at each end). ``"wrap"``: restart from the
            first sample one median period after the last — the position jumps from the
            end to the start; the jump lengths are in ``meta["wrap_jump_m"]``.

        Returns
        -------
        Trajectory
            Ends exactly at ``t_start_s + duration_s`` (the last sample is interpolated).
        """
        func = "Trajectory.looped"
        check_positive(duration_s, func, "duration_s")
        check_choice(mode, ("pingpong", "wrap"), func, "mode")
        tau = self.t_s - self.t_start_s
        d = self.duration_s
        if mode == "pingpong":
            t_cyc = np.concatenate((tau, 2 * d - tau[-2::-1]))[:-1]   # one period, 2T-2 samples
            p_cyc = np.concatenate((self.pos_m, self.pos_m[-2::-1]))[:-1]
            period = 2 * d
        else:
            t_cyc, p_cyc = tau, self.pos_m
            period = d + self.median_dt_s
        n_cyc = int(math.floor(duration_s / period)) + 1
        t_all = (t_cyc[None, :] + period * np.arange(n_cyc)[:, None]).reshape(-1)
        p_all = np.broadcast_to(p_cyc, (n_cyc,) + p_cyc.shape).reshape(-1, 3)
        # close the last cycle so that interpolation up to its end is defined
        t_all = np.append(t_all, n_cyc * period)
        p_all = np.vstack((p_all, p_cyc[:1]))
        keep = t_all < duration_s
        tq = np.append(t_all[keep], duration_s)
        tmp = Trajectory(t_all, p_all)
        pos = tmp.position_at(tq, outside="hold")
        pos[:-1] = p_all[keep]
        meta = dict(self.meta, looped={"mode": mode, "duration_s": float(duration_s),
                                       "period_s": float(period)})
        if mode == "wrap":
            meta["wrap_jump_m"] = float(np.linalg.norm(self.pos_m[-1] - self.pos_m[0]))
        return Trajectory(tq + self.t_start_s, pos, name=f"{self.name} (looped {mode})",
                          source=self.source, meta=meta)


def _grid(t0: float, t1: float, dt: float) -> np.ndarray:
    n = int(math.floor((t1 - t0) / dt * (1 + 1e-12))) + 1
    return t0 + dt * np.arange(n)


# ====================================================================== file loading
_UNIT_RE = re.compile(r"^(?P<base>.*?)\s*(?:[\[(](?P<u1>[^\])]*)[\])]|[_ ](?P<u2>s|ms|us|ns))$")
_POS_TRIPLETS = (
    ("tx", "ty", "tz"), ("x", "y", "z"), ("px", "py", "pz"), ("pos_x", "pos_y", "pos_z"),
    ("p_x", "p_y", "p_z"), ("position_x", "position_y", "position_z"),
    ("pos.x", "pos.y", "pos.z"), ("position.x", "position.y", "position.z"),
    ("x_m", "y_m", "z_m"), ("p_rs_r_x", "p_rs_r_y", "p_rs_r_z"),
)
_ROS_PREFIXES = ("field.pose.position", "field.pose.pose.position",
                 "field.transform.translation", "field.point", "field.position", "field")
_TIME_NAMES = ("timestamp", "time", "t", "stamp", "time_stamp", "header.stamp")
_OPTIONS_HINT = ("give time_col, pos_cols (names or 0-based indices) and time_unit "
                 "(CLI: --time-col, --pos-cols x,y,z, --time-unit s|ms|us|ns)")


def _norm(name: str) -> tuple[str, str | None]:
    """Lower-case column name without comment marks, and the unit it carries if any."""
    s = name.strip().lstrip("#%").strip().strip('"').lower()
    m = _UNIT_RE.match(s)
    unit = None
    if m:
        u = (m.group("u1") or m.group("u2") or "").strip()
        u = {"µs": "us", "sec": "s", "nsec": "ns", "usec": "us", "msec": "ms"}.get(u, u)
        base = m.group("base").strip()
        if base:
            s = base
            unit = u
    return s, unit


def _is_number(tok: str) -> bool:
    try:
        float(tok)
    except ValueError:
        return False
    return True


def _split(line: str, delim: str | None) -> list[str]:
    return [x.strip() for x in (line.split(delim) if delim is not None else line.split())]


def _numeric_fraction(tokens: list[str]) -> float:
    return sum(_is_number(x) for x in tokens) / max(len(tokens), 1)


def _sniff_delimiter(line: str) -> str | None:
    for d in (",", ";", "\t", "|"):
        if d in line:
            return d
    return None


def _resolve_delimiter(delimiter) -> str | None:
    if delimiter is None:
        return None
    aliases = {"tab": "\t", "\\t": "\t", "space": None, "whitespace": None, " ": None,
               "comma": ",", "semicolon": ";"}
    if delimiter in aliases:
        return aliases[delimiter]
    if not isinstance(delimiter, str) or len(delimiter) != 1:
        raise bad_param("load_trajectory", "delimiter",
                        "a single character, 'tab' or 'whitespace'", delimiter)
    return delimiter


@dataclass
class _Table:
    path: Path
    header: list[str] | None      # raw header tokens
    header_line: int | None        # 1-based
    rows: list[str]                # raw data lines
    line_no: np.ndarray            # 1-based file line of each data row
    delim: str | None              # None: whitespace
    sniffed: bool


def _read_table(path: Path, delimiter) -> _Table:
    raw = path.read_bytes()
    if b"\x00" in raw[:4096]:
        line = raw[:raw.index(b"\x00")].count(b"\n") + 1
        raise TrajectoryFormatError(f"{path}: line {line}: not a text file (binary data)")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise TrajectoryFormatError(f"{path}: line {line}: not a UTF-8 text file "
                                    f"({exc.reason} at byte {exc.start})") from None
    lines = text.splitlines()
    first = next((i for i, s in enumerate(lines) if s.strip() and s.lstrip()[0] not in "#%"),
                 None)
    if first is None:
        raise TrajectoryFormatError(f"{path}: empty file (no data rows; {len(lines)} line(s) "
                                    "of comments or blanks)")
    delim = _resolve_delimiter(delimiter)
    sniffed = delimiter is None
    if sniffed:
        delim = _sniff_delimiter(lines[first])
    header, header_line = None, None
    tok = _split(lines[first], delim)
    if _numeric_fraction(tok) < 0.5:          # a plain header line, e.g. "timestamp,tx,..."
        header, header_line = tok, first + 1
        start = first + 1
    else:
        start = first
        ncol = len(tok)
        for i in range(first - 1, -1, -1):    # a commented header: "#timestamp, p_RS..."
            s = lines[i].strip()
            if not s:
                continue
            htok = _split(s, delim)
            if htok[0] in ("#", "%") and len(htok) > 1:   # "# timestamp tx ..." -> "#timestamp"
                htok = [htok[0] + htok[1]] + htok[2:]
            if len(htok) == ncol and _numeric_fraction(htok) < 0.5:
                header, header_line = htok, i + 1
            break
    idx = [i for i in range(start, len(lines))
           if lines[i].strip() and lines[i].lstrip()[0] not in "#%"]
    rows = [lines[i] for i in idx]
    if not rows:
        raise TrajectoryFormatError(f"{path}: line {header_line}: header only, no data rows")
    return _Table(path, header, header_line, rows, np.asarray(idx, dtype=np.int64) + 1, delim,
                  sniffed)


def _col_index(tab: _Table, spec, what: str, names: list[str] | None) -> int:
    """Resolve a column given by name or 0-based index (int or digit string)."""
    if isinstance(spec, (int, np.integer)) and not isinstance(spec, bool):
        if spec < 0:
            raise bad_param("load_trajectory", what, "a column name or a 0-based index >= 0",
                            spec, cls=TrajectoryFormatError)
        return int(spec)
    if isinstance(spec, str):
        s = spec.strip()
        if names is not None:
            for raw in ([h.strip() for h in tab.header or []],
                        [h.strip().lstrip("#%").strip() for h in tab.header or []]):
                if s in raw:
                    return raw.index(s)
            key = _norm(s)[0]
            if key in names:
                return names.index(key)
        if s.isdigit():
            return int(s)
        cols = ", ".join(tab.header) if tab.header else "none: the file has no header"
        raise TrajectoryFormatError(
            f"{tab.path}: line {tab.header_line or 1}: no column {s!r} for {what} "
            f"(columns: {cols}); give a header name or a 0-based index")
    raise bad_param("load_trajectory", what, "a column name or a 0-based index", spec)


def _detect(tab: _Table, fmt: str):
    """Return (format, time index, pos indices, fixed unit or None, unit origin)."""
    names = [_norm(h)[0] for h in tab.header] if tab.header else None
    units = [_norm(h)[1] for h in tab.header] if tab.header else None

    def find(cands):
        for c in cands:
            if names and c in names:
                return names.index(c)
        return None

    def find_triplet():
        for tr in _POS_TRIPLETS:
            if names and all(c in names for c in tr):
                return [names.index(c) for c in tr]
        return None

    hint = f"{tab.path}: cannot tell the layout"
    if fmt == "tum" or (fmt == "auto" and tab.delim is None and names is not None
                        and names[:4] == ["timestamp", "tx", "ty", "tz"]):
        return "tum", 0, [1, 2, 3], "s", "format"
    if names is not None:
        is_ros = (tab.header[0].strip().startswith("%time")
                  or any(n.startswith("field.") for n in names))
        if fmt in ("auto", "rostopic") and is_ros:
            ti = find(("field.header.stamp",)) if "field.header.stamp" in names else find(("time",))
            pos = None
            for pre in _ROS_PREFIXES:
                tr = [f"{pre}.{a}" for a in "xyz"]
                if all(c in names for c in tr):
                    pos = [names.index(c) for c in tr]
                    break
            if ti is None or pos is None:
                raise TrajectoryFormatError(
                    f"{hint}: line {tab.header_line}: rostopic header without a "
                    f"{'stamp' if ti is None else 'position'} field (looked for "
                    "field.header.stamp / %time and "
                    f"{', '.join(p + '.x' for p in _ROS_PREFIXES)}); "
                    + _OPTIONS_HINT)
            return "rostopic", ti, pos, "ns", "format"
        if fmt in ("auto", "euroc") and "p_rs_r_x" in names:
            ti = find(("timestamp", "time"))
            pos = [names.index(f"p_rs_r_{a}") if f"p_rs_r_{a}" in names else None for a in "xyz"]
            if ti is None or None in pos:
                raise TrajectoryFormatError(
                    f"{hint}: line {tab.header_line}: EuRoC header without "
                    "#timestamp / p_RS_R_x,y,z; " + _OPTIONS_HINT)
            return "euroc", ti, pos, units[ti] or "ns", "format"
        ti = find(_TIME_NAMES)
        pos = find_triplet()
        if ti is not None and pos is not None:
            if units[ti] in TIME_UNITS:
                return "csv", ti, pos, units[ti], "header"
            if names[ti] == "timestamp" and [names[i] for i in pos] == ["tx", "ty", "tz"]:
                return "csv", ti, pos, "s", "format"      # TUM columns with a header line
            return "csv", ti, pos, None, None
        return "csv", ti, pos, None, None
    # no header
    ncol = len(_split(tab.rows[0], tab.delim))
    if fmt == "auto" and tab.delim is None and ncol == 8:
        return "tum", 0, [1, 2, 3], "s", "format"
    return "csv", None, None, None, None


def _parse_columns(tab: _Table, cols: list[int], col_names: list[str]) -> np.ndarray:
    """Numeric values of the given columns, (R, len(cols)); precise errors on failure."""
    try:
        with np.errstate(all="ignore"):
            arr = np.loadtxt(tab.rows, delimiter=tab.delim, usecols=cols, ndmin=2,
                             comments=None, dtype=np.float64, quotechar='"')
        if arr.shape[0] == len(tab.rows):
            return arr
    except (ValueError, IndexError):
        pass
    # slow path, only to say exactly where the file is wrong
    need = max(cols)
    for r, line in enumerate(tab.rows):
        tok = _split(line, tab.delim)
        ln = int(tab.line_no[r])
        if len(tok) <= need:
            missing = [n for c, n in zip(cols, col_names) if c >= len(tok)]
            raise TrajectoryFormatError(
                f"{tab.path}: line {ln}: missing column(s) {', '.join(missing)}: expected at "
                f"least {need + 1} columns, found {len(tok)}")
        for c, n in zip(cols, col_names):
            t = tok[c].strip('"')
            # Python's float() also takes "1_0" and non-ASCII digits, which loadtxt refuses
            if "_" in t or not t.isascii() or not _is_number(t):
                raise TrajectoryFormatError(
                    f"{tab.path}: line {ln}, column {c + 1} ({n}): cannot read {tok[c]!r} as a "
                    "number")
    # anything else loadtxt refuses (e.g. an unbalanced quote): find the row it stops at
    for r, line in enumerate(tab.rows):
        try:
            np.loadtxt([line], delimiter=tab.delim, usecols=cols, ndmin=2, comments=None,
                       dtype=np.float64, quotechar='"')
        except (ValueError, IndexError) as exc:
            raise TrajectoryFormatError(
                f"{tab.path}: line {int(tab.line_no[r])}: cannot parse the row "
                f"{line.strip()[:80]!r} ({exc})") from None
    raise TrajectoryFormatError(f"{tab.path}: cannot parse the data rows")  # pragma: no cover


def _check_unit_magnitude(tab: _Table, t_raw: np.ndarray, unit: str, origin: str,
                          fmt: str) -> None:
    i_max = int(np.argmax(np.abs(t_raw)))
    t0 = float(abs(t_raw[i_max]))
    if unit == "s" and t0 > 1e11:
        guess = "ns" if t0 > 1e17 else "us" if t0 > 1e14 else "ms"
        raise TrajectoryFormatError(
            f"{tab.path}: line {int(tab.line_no[i_max])}: the {fmt} layout gives stamps in "
            f"seconds, but they reach {t0:.4g} "
            f"(year > 5000 as seconds; they look like {guess} since 1970); give "
            f"time_unit='{guess}' (CLI: --time-unit {guess})")
    if unit == "ns" and origin == "format" and np.any(t_raw != np.round(t_raw)):
        raise TrajectoryFormatError(
            f"{tab.path}: the {fmt} layout gives integer nanosecond stamps, but the time "
            f"column has fractions (first {t_raw[0]!r}); give time_unit (CLI: --time-unit)")


def _magnitude_hint(t_raw: np.ndarray) -> str:
    t0 = float(np.abs(t_raw[0]))
    for u, lo in (("ns", 9.4e17), ("us", 9.4e14), ("ms", 9.4e11), ("s", 9.4e8)):
        if lo <= t0 <= lo * 4.5:
            return f" (the first stamp {t0:.6g} looks like unix time in {u})"
    return ""


def load_trajectory(path, format: str = "auto", time_col=None, pos_cols=None,
                    time_unit: str | None = None, delimiter: str | None = None) -> Trajectory:
    """Read a flight (time stamps and positions) from a delimited text file.

    Parameters
    ----------
    path : str or Path
        The file.
    format : {"auto", "tum", "euroc", "rostopic", "csv"}
        Layout (see the module docstring); ``"auto"`` detects it from the content.
    time_col : str or int, optional
        Time column, by header name or 0-based index (digit strings count as indices when
        no header column has that name). Overrides the detected one.
    pos_cols : sequence of 3 str or int, optional
        x, y, z position columns, by name or 0-based index. Overrides the detected ones.
    time_unit : {"s", "ms", "us", "ns"}, optional
        Unit of the time column. Required when neither the format nor the header name fixes
        it.
    delimiter : str, optional
        Column delimiter (one character, ``"tab"`` or ``"whitespace"``); default: sniffed
        from the first data row (``,`` ``;`` tab ``|``, else whitespace).

    Returns
    -------
    Trajectory
        ``t_s`` in seconds (absolute, as in the file), ``pos_m`` in metres; ``name`` the
        file stem, ``source`` the path; ``meta`` records ``format``, ``time_unit``,
        ``time_col``, ``pos_cols`` (names when the file has a header), ``delimiter``,
        ``rows`` and ``first_line``.

    Raises
    ------
    TrajectoryFormatError
        Empty file, header without data, missing columns, text that is not a number,
        non-finite values, fewer than 2 samples, duplicate or decreasing stamps (each names
        the 1-based line of the file), or a layout that needs options (the message says
        which).
    FileNotFoundError
        The file does not exist.

    Examples
    --------
    >>> tr = load_trajectory("flight.csv", time_col="t", pos_cols=["x", "y", "z"],
    ...                      time_unit="ms")  # doctest: +SKIP
    """
    func = "load_trajectory"
    check_choice(format, FORMATS, func, "format")
    if time_unit is not None:
        check_choice(time_unit, tuple(TIME_UNITS), func, "time_unit")
    if pos_cols is not None:
        if isinstance(pos_cols, (str, bytes)) or len(pos_cols) != 3:
            raise bad_param(func, "pos_cols", "a sequence of 3 column names or indices",
                            pos_cols)
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"No such trajectory file: '{p}'")
    tab = _read_table(p, delimiter)
    fmt, ti, pos, unit, origin = _detect(tab, format)
    if format not in ("auto", "csv") and fmt != format and time_col is None:
        raise TrajectoryFormatError(
            f"{p}: format={format!r} was asked for, but the file does not look like it "
            f"(header: {', '.join(tab.header) if tab.header else 'none'}); "
            "use format='auto' or " + _OPTIONS_HINT)
    names = [_norm(h)[0] for h in tab.header] if tab.header else None
    if time_col is not None:
        ti = _col_index(tab, time_col, "time_col", names)
        if fmt == "csv":                         # another column than the layout's: the
            origin, unit = None, None            # header convention no longer fixes its unit
    if pos_cols is not None:
        pos = [_col_index(tab, c, "pos_cols", names) for c in pos_cols]
    if time_unit is not None:
        unit, origin = time_unit, "option"
    if ti is None or pos is None:
        cols = f"header: {', '.join(tab.header)}" if tab.header else "no header"
        what = [w for w, v in (("time", ti), ("position", pos)) if v is None]
        raise TrajectoryFormatError(
            f"{p}: cannot tell the layout ({cols}; found no {' or '.join(what)} column"
            f"{'s' if pos is None else ''}); " + _OPTIONS_HINT)
    cols = [ti] + list(pos)
    if tab.header is not None:
        for c in cols:
            if c >= len(tab.header):
                raise TrajectoryFormatError(
                    f"{p}: line {tab.header_line}: column index {c} is beyond the header's "
                    f"{len(tab.header)} columns")
        col_names = [tab.header[c].strip().strip('"').strip() for c in cols]
    else:
        col_names = [f"index {c}" for c in cols]
    arr = _parse_columns(tab, cols, col_names)
    t_raw, xyz = arr[:, 0], arr[:, 1:]
    if unit is None:
        raise TrajectoryFormatError(
            f"{p}: the time unit of column {col_names[0]!r} is not fixed by the layout"
            f"{_magnitude_hint(t_raw)}; give time_unit='s'|'ms'|'us'|'ns' "
            "(CLI: --time-unit)")
    bad = ~np.isfinite(arr)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise TrajectoryFormatError(
            f"{p}: line {int(tab.line_no[r])}, column {cols[c] + 1} ({col_names[c]}): "
            f"non-finite value {float(arr[r, c])!r}")
    if arr.shape[0] < 2:
        raise TrajectoryFormatError(
            f"{p}: line {int(tab.line_no[0])}: only 1 data row; a trajectory needs at least 2")
    if origin in ("format", "header"):
        _check_unit_magnitude(tab, t_raw, unit, origin, fmt)
    dt = np.diff(t_raw)
    if np.any(dt <= 0):
        i = int(np.flatnonzero(dt <= 0)[0])
        what = "duplicate time stamp" if dt[i] == 0 else "time stamp goes backwards"
        raise TrajectoryFormatError(
            f"{p}: line {int(tab.line_no[i + 1])}: {what} ({float(t_raw[i + 1])!r} after "
            f"{float(t_raw[i])!r} on line {int(tab.line_no[i])}); stamps must strictly "
            "increase")
    t_s = t_raw * TIME_UNITS[unit]
    meta = {"format": fmt, "time_unit": unit, "time_col": col_names[0],
            "pos_cols": tuple(col_names[1:]),
            "delimiter": "whitespace" if tab.delim is None else tab.delim,
            "rows": int(arr.shape[0]), "first_line": int(tab.line_no[0])}
    try:
        return Trajectory(t_s, xyz, name=p.stem, source=str(p), meta=meta)
    except InputError as exc:  # e.g. stamps equal after the unit conversion
        raise TrajectoryFormatError(f"{p}: {exc}") from None


def find_shared_trajectory(name: str, env_var: str | None = None) -> Path | None:
    """Locate ``trajectories/<name>`` through the data search of :mod:`trustloc.data`, or None.

    Kept for compatibility; new code calls :func:`trustloc.data.find`. ``env_var`` (a
    variable naming the file directly) is a deprecated alias: honoured, with a
    :class:`DeprecationWarning`. The experiments that use real flights fall back to
    synthetic motion, and say so, when this returns None.
    """
    import os
    import warnings

    from ..data import find

    if env_var and os.environ.get(env_var):
        warnings.warn(f"{env_var} is deprecated; use --data DIR or TRUSTLOC_DATA=DIR with the "
                      f"file at DIR/trajectories/{name}", DeprecationWarning, stacklevel=2)
        p = Path(os.environ[env_var]).expanduser()
        return p if p.is_file() else None
    p = find(f"trajectories/{name}")
    return p if p is not None and p.is_file() else None
