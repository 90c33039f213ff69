"""Fair baselines on real logs, on the library's one weighted Gauss–Newton core.

* :func:`authors_ls` — the Hanyang dataset authors' real-time LS node
  (``authors-scripts/least_square.py``): a tick every ``epoch_s`` (0.1 s) of the log's
  clock; each anchor's latest range that passed their jump rule (a range more than 0.5 m
  — ``jump_gate_m``, fixed, not grown with the time gap — from the anchor's previous one
  is dropped unless 5 came in a row) and is at most
  ``max_age_s`` (0.3 s) old; with 3 or more such anchors, unweighted least squares on the
  ranges started at the previous fix (the first start: the origin, as theirs);
* :func:`windowed_lm` — a windowed nonlinear least squares: at every epoch, every range of
  the last ``window_s`` seconds (several per anchor), unweighted, started at the previous
  fix (else the linear LS of the latest range per anchor); a fix once ``need`` distinct
  anchors are in the window. It ignores the motion inside the window: the naive way to use
  asynchronous ranges.

Both solve with :func:`trustloc.estimators.fit.gauss_newton_fit` (its step control is a
backtracking line search with a small Levenberg damping of the normal equations), and both
return a :class:`~trustloc.real.pipeline.LocalizeResult` on the epoch grid that
:func:`~trustloc.real.pipeline.localize_log` uses for the same log and ``epoch_s``, so that
they are scored on the same epochs as trustloc.
"""

from __future__ import annotations

import math

import numpy as np

from .._validate import check_choice
from ..errors import InputError
from ..estimators.fit import gauss_newton_fit
from ..types import Status
from .pipeline import LocalizeConfig, LocalizeResult, _jump_gate

__all__ = ["BASELINES", "authors_ls", "windowed_lm", "run_baseline"]

BASELINES = ("authors-ls", "windowed-lm")


def _prepare(log, cfg, target_id=None, fixed_gate=False):
    targets = log.targets()
    tid = target_id or targets[0]
    lg = log.for_target(tid)
    if not lg.has_range:
        raise InputError("The log has no range_m values for the baselines")
    ids = lg.anchors()
    amap = {a: k for k, a in enumerate(ids)}
    aidx = np.array([amap[a] for a in lg.anchor_id.tolist()], dtype=np.int64)
    r = np.asarray(lg.range_m, float)
    keep = _jump_gate(aidx, r, cfg, None if fixed_gate else lg.t_s)
    rows = np.flatnonzero(keep)
    if rows.size == 0:
        raise InputError(f"The log has no usable ranges for target {tid!r}")
    t = lg.t_s
    t0, t1 = float(t[rows[0]]), float(t[rows[-1]])
    grid = t0 + cfg.epoch_s * np.arange(int(math.floor((t1 - t0) / cfg.epoch_s + 1e-9)) + 1)
    return lg, ids, aidx, r, rows, grid


def authors_ls(log, config: LocalizeConfig | None = None, *, target_id=None,
               min_anchors: int = 3) -> LocalizeResult:
    """The dataset authors' LS node (module docstring), on ``config``'s epoch grid, jump
    gate and ``max_age_s``."""
    cfg = config or LocalizeConfig()
    lg, ids, aidx, r, rows, grid = _prepare(log, cfg, target_id, fixed_gate=True)
    N = len(ids)
    E = grid.size
    held = np.full((E, N), -1, dtype=np.int64)
    for a in range(N):
        ra = rows[aidx[rows] == a]
        if ra.size == 0:
            continue
        j = np.searchsorted(lg.t_s[ra], grid, side="right") - 1
        ok = j >= 0
        msg = np.where(ok, ra[np.maximum(j, 0)], -1)
        fresh = ok & (grid - lg.t_s[np.maximum(msg, 0)] <= cfg.max_age_s + 1e-12)
        held[:, a] = np.where(fresh, msg, -1)
    pos = np.full((E, 3), np.nan)
    status = np.full(E, int(Status.TOO_FEW_ANCHORS), dtype=np.int8)
    x = np.zeros(3)                     # their initial_guess, then the previous fix
    for k in range(E):
        m = held[k] >= 0
        if m.sum() < min_anchors:
            continue
        h = held[k][m]
        p, _ = gauss_newton_fit(lg.anchor_pos_m[h], r[h] - cfg.range_bias_m,
                                np.ones(h.size), x, n_iter=50)
        if np.all(np.isfinite(p)):
            x = np.asarray(p, float)
            pos[k], status[k] = x, int(Status.OK)
    return LocalizeResult(grid, pos, status, ids, {},
                          {"method": "authors-ls", "epochs": int(E),
                           "epochs_no_fix": int((status != Status.OK).sum())})


def windowed_lm(log, config: LocalizeConfig | None = None, *, target_id=None,
                window_s: float | None = None, need: int = 4) -> LocalizeResult:
    """The windowed nonlinear least squares of the module docstring; ``window_s`` defaults
    to the per-range tracker's start window for this log
    (:func:`trustloc.real.tracker.auto_settings`)."""
    from ..estimators import estimate
    from .tracker import auto_settings

    cfg = config or LocalizeConfig()
    lg, ids, aidx, r, rows, grid = _prepare(log, cfg, target_id)
    N = len(ids)
    if window_s is None:
        window_s = cfg.init_window_s or auto_settings(lg.t_s[rows], aidx[rows], N,
                                                      min_window_s=cfg.max_age_s)["window_s"]
    t = lg.t_s[rows]
    A = lg.anchor_pos_m[rows]
    R = r[rows] - cfg.range_bias_m
    ak = aidx[rows]
    hi = np.searchsorted(t, grid, side="right")
    lo = np.searchsorted(t, grid - window_s, side="left")
    E = grid.size
    pos = np.full((E, 3), np.nan)
    status = np.full(E, int(Status.TOO_FEW_ANCHORS), dtype=np.int8)
    x = None
    for k in range(E):
        sl = slice(lo[k], hi[k])
        if np.unique(ak[sl]).size < need:
            continue
        a, rr = A[sl], R[sl]
        if x is None:
            last = {}
            for j in range(lo[k], hi[k]):
                last[ak[j]] = j
            jj = np.fromiter(last.values(), dtype=np.int64)
            e = estimate(A[jj][None], R[jj][None], method="ls")
            if not e.usable[0]:
                continue
            x0 = e.position_m[0]
        else:
            x0 = x
        p, _ = gauss_newton_fit(a, rr, np.ones(rr.size), x0, n_iter=20)
        if np.all(np.isfinite(p)):
            x = np.asarray(p, float)
            pos[k], status[k] = x, int(Status.OK)
    return LocalizeResult(grid, pos, status, ids, {},
                          {"method": "windowed-lm", "window_s": float(window_s),
                           "epochs": int(E),
                           "epochs_no_fix": int((status != Status.OK).sum())})


def run_baseline(name: str, log, config: LocalizeConfig | None = None, **kw) -> LocalizeResult:
    """One of :data:`BASELINES` by name."""

    check_choice(name, BASELINES, "run_baseline", "name")
    return authors_ls(log, config, **kw) if name == "authors-ls" else \
        windowed_lm(log, config, **kw)
