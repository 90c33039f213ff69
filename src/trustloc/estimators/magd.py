"""MAGD — mobility adaptive gradient descent — and the fixed-step GD tracker (Sec. V-C/V-D).

A *tracker* estimates a moving target's position once per time step, starting from its
previous estimate, with a learning rate that it keeps from step to step. Everything it keeps
lives in an explicit :class:`MAGDState` (batched over targets) that :func:`magd_step` takes
and returns, so the same code runs in a batch Monte-Carlo study and in a live
:class:`trustloc.localizer.Localizer` loop. The input state is never mutated.

One time step of MAGD for one target (``alg:MAGD`` with Steps 1–4 of Sec. V-C)::

    n      = number of usable links (mask and reputation > 0)
    w_n^f  = max_n(σ_n^f) / σ_n^f                      # alg:MAGD line 3
    c_n    = w_n^f r_n                                 # eq:MAGDref (reputation weight)
    α̂      = max(ε_max/n, ε_min) at t = 0 else α_t     # Step 1
    p̂      = previous estimate (t > 0) or the start point (t = 0, see ``init``)
    for k = 1..K:                                      # Step 2, alg:MAGD
        e_n  = ‖p̂ − p°_n‖ − d°_n + μ_n^f
        D̄_k  = (1/n) Σ c_n L(e_n)                      # L per ``loss``
        if D̄_k > D̄_{k−1}:  α̂ ← β1 α̂
        G    = Σ c_n (p̂ − p°_n)/‖p̂ − p°_n‖ e_n
        v    ← −α̂ G/‖G‖ + m v                         # descends; heavy-ball momentum
        p̂    ← p̂ + v                                   # (α̂/n as printed: step_per_anchor)
    D̄_t = D̄ at the final p̂; V_t = ‖p̂_t − p̂_{t−1}‖
    D̿, V̄ = running means of D̄_t, V_t over t ≥ 1
    if |D̄_t − D̿| / D̿ ≤ 0.3:  α ← max(α − β2, ε_min/n)   # Step 3
    ρ = mean over the last φ steps of sqrt(D̄_s V̄ / (D̿ V_s))
    if ρ > 1.3:  α ← min(α ρ, max(ε_max/n, ε_min))      # Step 4 (cap: alpha_max)

Readings of the doubtful passages are parameters of :class:`MAGDParams` (``loss``,
``step_per_anchor``, ``carry_inner_rate``, ``alpha_max``, ``window``, ``init``); the
choices and the measured effect of each are in ``docs/repro/magd.md``.

The inner loop (K iterations over the anchors) and the whole per-target bookkeeping run in
one fused numba kernel over the batch (:func:`_step_kernel`, its arguments the named records
:class:`StepArrays`, :class:`StepLinks`, :class:`KernelScalars` and :class:`StepEstimate`);
its plain-NumPy oracle lives with the tests (``tests/_oracles.py``).

The fixed-step GD tracker (:func:`gd_tracker_step`, the baseline of ``tab:simuMAGD``) is the
same loop with a fixed initial step α0 at every time step, reduced by β on overshoot
(the GD of Subsec. V-B: ``p ← p − α g/‖g‖``), and no Steps 1, 3, 4.

References
----------
Fang, Han, Schotten, "Trustworthy UAV Cooperative Localization", IEEE TVT 2025, Sec. V-C
(alg:MAGD, Steps 1–4), Sec. V-D (tab:setup1, tab:simuMAGD), eq:MAGDref.
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np
from numba import njit

from .. import _numba_cache, plugins  # noqa: F401  (_numba_cache: kernels cached by content)
from .._threads import run_rows
from .._validate import as_float_array, check_positive
from ..config import Config, param
from ..errors import InputError, bad_param
from ..types import Estimate, Links
from ._frontend import deprecated_backend
from ._kernels import MAX_ITER as _MAX_ITER
from ._kernels import NON_FINITE as _NON_FINITE
from ._kernels import OK as _OK
from ._kernels import TOO_FEW as _TOO_FEW
from .fit import ls_start

__all__ = ["MAGDParams", "GDTrackerParams", "MAGDState", "magd_init", "magd_step",
           "gd_tracker_step", "LOSS_READINGS", "INIT_READINGS", "GRADIENT_READINGS"]

#: readings of the loss D̄ of Step 2 (Sec. V-C)
LOSS_READINGS = ("mean_abs", "signed", "mean_sq")
#: where p̂ starts at t = 0 when no x0 is given
INIT_READINGS = ("centroid", "first_anchor", "nearest_anchor", "ls")
_INIT_CODE = {"centroid": 0, "first_anchor": 1, "nearest_anchor": 2, "ls": 0}
#: readings of the descent direction, shared by MAGD and the fixed-step GD tracker
GRADIENT_READINGS = ("l1", "l2")

_LOSS_CODE = {"mean_abs": 0, "signed": 1, "mean_sq": 2}
_MODE_MAGD, _MODE_FIXED = 0, 1
_GRAD_L2, _GRAD_L1 = 0, 1


@dataclass(frozen=True)
class MAGDParams(Config):
    """Parameters of MAGD (``tab:setup1``, "MGAD" block, and Steps 1–4 of Sec. V-C)."""

    eps_max: float = param(50.0, gt=0.0,
                           doc="step-size threshold ε_max (tab:setup1; Step 1: "
                               "α_0 = max(ε_max/n, ε_min))")
    eps_min: float = param(5.0, gt=0.0,
                           doc="step-size threshold ε_min (tab:setup1; Step 1, and the Step 3 "
                               "floor ε_min/n)")
    beta1: float = param(0.5, gt=0.0, lt=1.0,
                         doc="discount of α̂ within a time step when the loss rises (Step 2)")
    beta2: float = param(0.05, ge=0.0, doc="decrement of α after a stable time step (Step 3)")
    momentum: float = param(1e-5, ge=0.0,
                            doc="heavy-ball momentum m on the previous iteration's step "
                                "(alg:MAGD prints m*p̂), reset to zero at every time step")
    tol: float = param(1e-8, ge=0.0,
                       doc="convergence threshold θ on the change of D̄ between iterations")
    max_iter: int = param(30, gt=0, doc="K, iterations per time step (tab:setup1)")
    stable_ratio: float = param(0.3, ge=0.0, doc="Step 3 threshold on |D̄_t − D̿|/D̿")
    rho_threshold: float = param(1.3, gt=0.0, doc="Step 4 threshold on ρ")
    window: int = param(
        5, gt=0, reading=True,
        doc="smoothing window φ of Step 4 in time steps, not given by the paper (the default "
            "is half the 10-s speed period of the tab:setup1 scenario); the printed "
            "normalisation 1/(t − φ) is read as 1/φ, a mean over the window")
    loss: str = param(
        "mean_abs", choices=LOSS_READINGS, reading=True,
        doc="reading of the loss D̄ of Step 2: 'mean_abs' (Step 2 calls it \"the loss\") "
            "(1/n) Σ c_n |e_n|; 'signed' the printed (1/n) Σ c_n e_n (Steps 3 and 4 then use "
            "|D̿| and |D̄_t/D̿|); 'mean_sq' (1/n) Σ c_n e_n²")
    step_per_anchor: bool = param(
        False, reading=True,
        doc="move by α̂/n per iteration as printed in alg:MAGD (else by α̂): with /n MAGD "
            "cannot follow a 0.6–3.4 m/s target from a cold start (docs/repro/magd.md), "
            "without it the rates [0.125, 10] m bracket the fixed steps of tab:simuMAGD")
    carry_inner_rate: bool = param(
        False, reading=True,
        doc="α_{t+1} starts from the Step-2-reduced α̂_{t,K} (else the Step-2 reductions act "
            "within the time step only and Steps 3/4 update the time-level rate α_t)")
    alpha_max: float | None = param(
        None, gt=0.0, reading=True, unit="m",
        doc="cap on α after Step 4, which has none in the paper (a V_t near 0 makes ρ "
            "unbounded); none: the Step-1 rate max(ε_max/n, ε_min), since Step 1 sizes α for "
            "the largest loss and the text wants α \"monotonically decreasing\"")
    v_floor_m: float = param(1e-6, gt=0.0, unit="m", doc="floor on V_t in Step 4 (guards V_t = 0)")
    min_anchors: int = param(4, gt=0, doc="fewer usable links give status TOO_FEW_ANCHORS and "
                                          "leave the target's state unchanged")
    init: str = param(
        "first_anchor", choices=INIT_READINGS, reading=True,
        doc="start point at t = 0 when no x0 is given: 'first_anchor' the first usable link's "
            "broadcast position, a cold start as Step 1 assumes; 'nearest_anchor' the smallest "
            "range; 'centroid' the anchors' mean; 'ls' the linear LS of Sec. V-A")
    gradient: str = param(
        "l1", choices=GRADIENT_READINGS, reading=True,
        doc="descent direction of Step 2: 'l1' the sub-gradient Σ c_n (p̂ − p°_n)/d̂_n "
            "sign(e_n) of the loss the text states (eq:optimize, Sec. V-A, V-C), every link "
            "pulling with its weight only; 'l2' alg:MAGD line 4 / eq:MAGDref as printed, "
            "Σ c_n (p̂ − p°_n)/d̂_n e_n (measured: docs/repro/readings.md)")

@dataclass(frozen=True)
class GDTrackerParams(Config):
    """Fixed-step GD tracker, the baseline of ``tab:simuMAGD`` (Subsec. V-B and V-D).

    At every time step the iteration starts from the previous estimate with step α0 and
    multiplies the step by β whenever the loss rises ("α0 will be reduced by β, it is the
    same approach we used in Subsec. V-B"): ``p ← p − α g/‖g‖``.
    """

    alpha0: float = param(1.5, gt=0.0, unit="m",
                          doc="initial step α0 (Sec. V-B uses 1.5; tab:simuMAGD sweeps 0.1 … 2.9)")
    beta: float = param(0.8, gt=0.0, lt=1.0,
                        doc="discount factor β on a loss increase (Sec. V-B)")
    max_iter: int = param(30, gt=0,
                          doc="iterations per time step; the default is K of tab:setup1 (MAGD's "
                              "budget; Sec. V-B's static GD uses 50)")
    tol: float = param(1e-5, ge=0.0,
                       doc="convergence threshold θ_GD on the change of the loss (Sec. V-B)")
    gradient: str = param(
        "l1", choices=GRADIENT_READINGS, reading=True,
        doc="the key of MAGDParams.gradient: 'l1' the GD of Sec. V-B on f = Σ_n |‖p°_n − p‖ − "
            "d°_n| (eq:optimize; no σ^f weights, no μ^f); 'l2' MAGD's residual-weighted "
            "gradient of alg:MAGD with w^f and μ^f; reputation weights multiply the links in both")
    momentum: float = param(0.0, ge=0.0, doc="heavy-ball momentum (0: Sec. V-B has none)")
    min_anchors: int = param(4, gt=0, doc="fewer usable links leave the target unchanged "
                                          "(as in MAGDParams)")
    init: str = param("first_anchor", choices=INIT_READINGS, reading=True,
                      doc="start point at t = 0 when no x0 is given (as in MAGDParams)")

@dataclass(frozen=True)
class MAGDState:
    """Everything a tracker keeps between time steps, batched over B targets.

    Immutable by convention: :func:`magd_step` returns a new state and never writes into
    the arrays of the one it is given (do not write into them yourself either).

    Attributes
    ----------
    position_m : (B, 3)
        Last committed estimate p̂_t; before the first step an optional start point x0
        (NaN where none).
    prev_position_m : (B, 3)
        The estimate before that, p̂_{t−1} (NaN until two steps are committed).
    alpha : (B,)
        Time-level learning rate α_t to start the next step with (NaN before the first).
    loss_sum, loss_count : (B,), (B,) int
        Sum and count of D̄_t over t ≥ 1 (D̿ = loss_sum / loss_count).
    speed_sum, speed_count : (B,), (B,) int
        Sum and count of V_t = ‖p̂_t − p̂_{t−1}‖ over t ≥ 1 (V̄ = speed_sum/speed_count).
    last_loss : (B,)
        D̄ of the last committed step.
    window : (B, φ)
        Ring buffer of the Step-4 terms sqrt(D̄_s V̄_s / (D̿_s V_s)).
    window_count : (B,) int
        Number of terms written so far (the ring position is ``window_count % φ``).
    t : (B,) int
        Number of committed time steps.
    initialised : (B,) bool
        True once a first step was committed.
    """

    position_m: np.ndarray
    prev_position_m: np.ndarray
    alpha: np.ndarray
    loss_sum: np.ndarray
    loss_count: np.ndarray
    speed_sum: np.ndarray
    speed_count: np.ndarray
    last_loss: np.ndarray
    window: np.ndarray
    window_count: np.ndarray
    t: np.ndarray
    initialised: np.ndarray

    @property
    def batch_size(self) -> int:
        return self.position_m.shape[0]

    @property
    def loss_mean(self) -> np.ndarray:
        """D̿, the running mean of D̄_t (NaN before t = 1), shape (B,)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self.loss_count > 0, self.loss_sum / np.maximum(
                self.loss_count, 1), np.nan)

    @property
    def speed_mean(self) -> np.ndarray:
        """V̄, the running mean of V_t in m per step (NaN before t = 1), shape (B,)."""
        return np.where(self.speed_count > 0,
                        self.speed_sum / np.maximum(self.speed_count, 1), np.nan)

    def copy(self) -> MAGDState:
        """A deep copy (fresh arrays)."""
        return MAGDState(**{f.name: np.array(getattr(self, f.name), copy=True)
                            for f in fields(self)})

    def take(self, index) -> MAGDState:
        """The state of a subset of targets (``index`` into the batch axis)."""
        return MAGDState(**{f.name: np.array(getattr(self, f.name)[index], copy=True)
                            for f in fields(self)})


def magd_init(batch: int, x0_m=None, *, params: MAGDParams | None = None) -> MAGDState:
    """Fresh tracker state for ``batch`` targets.

    Parameters
    ----------
    batch : int
        Number of targets B.
    x0_m : array_like, shape (3,) or (B, 3), optional
        Start point of the first step (rows may be NaN: those start at the ``init`` point).
        Without it every target starts at the ``init`` point of the step's params (the
        first usable anchor by default).
    params : MAGDParams, optional
        Only ``params.window`` (φ, the size of the window buffer) is used.

    Returns
    -------
    MAGDState
    """
    func = "magd_init"
    check_positive(batch, func, "batch", integer=True)
    params = MAGDParams() if params is None else params
    if not isinstance(params, MAGDParams):
        raise bad_param(func, "params", "a MAGDParams", type(params).__name__)
    B = int(batch)
    pos = np.full((B, 3), np.nan)
    if x0_m is not None:
        x0 = as_float_array(x0_m, func, "x0_m", ndim_min=1, last=3, finite=False)
        if np.any(np.isinf(x0)):
            raise bad_param(func, "x0_m", "finite or NaN", "inf values")
        if x0.shape not in ((3,), (B, 3)):
            raise bad_param(func, "x0_m", f"an array of shape (3,) or ({B}, 3)",
                            f"an array of shape {x0.shape}")
        pos[:] = x0
    zf = np.zeros(B)
    zi = np.zeros(B, dtype=np.int64)
    return MAGDState(position_m=pos, prev_position_m=np.full((B, 3), np.nan),
                     alpha=np.full(B, np.nan), loss_sum=zf.copy(), loss_count=zi.copy(),
                     speed_sum=zf.copy(), speed_count=zi.copy(), last_loss=np.full(B, np.nan),
                     window=np.zeros((B, int(params.window))), window_count=zi.copy(),
                     t=zi.copy(), initialised=np.zeros(B, dtype=bool))


# --------------------------------------------------------------------------------------
# the fused kernel
# --------------------------------------------------------------------------------------
class StepLinks(NamedTuple):
    """This step's link arrays as the kernel reads them (``(B, N)``, anchors ``(B, N, 3)``;
    ``valid`` = mask and reputation > 0, unused slots hold the defaults)."""

    anchor_pos_m: np.ndarray
    range_m: np.ndarray
    valid: np.ndarray
    reputation: np.ndarray
    mu_f_m: np.ndarray
    sigma_f_m: np.ndarray


class StepEstimate(NamedTuple):
    """The estimate's columns the kernel writes (``(B, 3)``, ``(B,)`` int8, int64, float)."""

    position_m: np.ndarray
    status: np.ndarray
    iterations: np.ndarray
    cost: np.ndarray


#: the rows of a target's link buffer ``wk`` (6, N) (:func:`_gather`): its usable links in
#: link order, the first ``n`` columns
_WX, _WY, _WZ, _WR, _WMU, _WC = 0, 1, 2, 3, 4, 5


@njit(cache=True, nogil=True)
def _step_kernel(lo, hi, state, links, sc, out, est):
    """One tracker time step for targets ``lo..hi-1`` (MAGD if ``sc.mode`` == 0, the
    fixed-step GD tracker if 1).

    ``state`` (read) and ``out`` (written; it arrives holding a copy of ``state``, so a
    target that fails keeps its state) are :class:`StepArrays`, ``links`` a
    :class:`StepLinks`, ``sc`` the :class:`KernelScalars`, ``est`` a :class:`StepEstimate`
    (written; it arrives with iterations 0 and cost NaN). The records are unpacked once
    here: taking an array out of a record inside the loop costs a reference-count update
    each time (measured: 3x the increfs, the step 10 % slower). Must stay
    operation-for-operation equal to the NumPy oracle of ``tests/_oracles.py``.
    """
    pos, _, alpha, lsum, lcnt, vsum, vcnt, _, _, wcnt, tt, init = state
    anchors, ranges, valid, rep, mu, sig = links
    o_pos, o_prev, o_alpha, o_lsum, o_lcnt, o_vsum, o_vcnt, o_lastl, o_win, o_wcnt, o_tt, \
        o_init = out
    e_pos, e_status, e_iter, e_cost = est
    wk = np.empty((6, ranges.shape[1]))          # the link buffer, once per call
    for b in range(lo, hi):
        n = _gather(valid, sig, rep, anchors, ranges, mu, b, wk)
        _track(b, b, n, wk, sc, pos, alpha, lsum, lcnt, vsum, vcnt, wcnt, tt, init, o_pos,
               o_prev, o_alpha, o_lsum, o_lcnt, o_vsum, o_vcnt, o_lastl, o_win, o_wcnt, o_tt,
               o_init, e_pos, e_status, e_iter, e_cost)


@njit(cache=True, inline="always")
def _track(b, s, n, wk, sc, pos, alpha, lsum, lcnt, vsum, vcnt, wcnt, tt, init, o_pos, o_prev,
           o_alpha, o_lsum, o_lcnt, o_vsum, o_vcnt, o_lastl, o_win, o_wcnt, o_tt, o_init,
           e_pos, e_status, e_iter, e_cost):
    """The time step of one target from its link buffer (``n`` usable links in ``wk``):
    estimate row ``b``, state row ``s`` (read from the state arrays, written to the ``o_``
    ones). The ``o_`` arrays may be the state arrays themselves (:func:`_chain_kernel`):
    every state field is read before it is written."""
    if n < sc.min_anchors:
        _no_fix(e_pos, e_status, b, _TOO_FEW)
        return
    nf = float(n)
    px, py, pz = _start_point(pos, init, s, wk, n, sc.init_code, nf)
    a_t = _start_rate(alpha, init, sc, s, nf)
    px, py, pz, dk, it, conv, ah = _descend(wk, n, sc, nf, px, py, pz, a_t)
    e_iter[b] = it
    if not (math.isfinite(px) and math.isfinite(py) and math.isfinite(pz)
            and math.isfinite(dk)):
        _no_fix(e_pos, e_status, b, _NON_FINITE)
        return
    e_pos[b, 0] = px
    e_pos[b, 1] = py
    e_pos[b, 2] = pz
    e_cost[b] = dk
    e_status[b] = _OK if conv else _MAX_ITER
    # commit (Steps 3 and 4 for MAGD after its first step)
    a_next = ah if sc.carry else a_t
    if sc.mode == 0 and init[s]:
        vdx = px - pos[s, 0]
        vdy = py - pos[s, 1]
        vdz = pz - pos[s, 2]
        v_t = math.sqrt(vdx * vdx + vdy * vdy + vdz * vdz)
        ls = lsum[s] + dk
        lc = lcnt[s] + 1
        vs = vsum[s] + v_t
        vc = vcnt[s] + 1
        a_next, r_d = _step3(sc, nf, dk, ls / lc, a_next)
        term = math.sqrt(r_d * ((vs / vc) / max(v_t, sc.v_floor)))
        wc0 = wcnt[s]
        a_next = _step4(o_win, s, wc0, term, sc, nf, a_next)
        o_lsum[s] = ls
        o_lcnt[s] = lc
        o_vsum[s] = vs
        o_vcnt[s] = vc
        o_wcnt[s] = wc0 + 1
    o_alpha[s] = a_next
    o_lastl[s] = dk
    if init[s]:
        for a in range(3):
            o_prev[s, a] = pos[s, a]
    o_pos[s, 0] = px
    o_pos[s, 1] = py
    o_pos[s, 2] = pz
    o_tt[s] = tt[s] + 1
    o_init[s] = True


@njit(cache=True, inline="always")
def _no_fix(e_pos, e_status, b, code):
    """Target ``b`` gets no estimate (NaN position, status ``code``); its state is kept."""
    for a in range(3):
        e_pos[b, a] = np.nan
    e_status[b] = code


@njit(cache=True, inline="always")
def _gather(valid, sig, rep, anchors, ranges, mu, b, wk):
    """The usable links of target ``b`` into the buffer ``wk``, in link order: positions,
    ranges, μ^f and c_n = w^f_n r_n with w^f = max(σ^f)/σ^f (alg:MAGD line 3,
    eq:MAGDref). Returns their number n."""
    n = 0
    smax = 0.0
    for j in range(valid.shape[1]):
        if valid[b, j]:
            n += 1
            if sig[b, j] > smax:
                smax = sig[b, j]
    k = 0
    for j in range(valid.shape[1]):
        if valid[b, j]:
            _put(wk, k, anchors[b, j, 0], anchors[b, j, 1], anchors[b, j, 2], ranges[b, j],
                 mu[b, j], smax / sig[b, j] * rep[b, j])
            k += 1
    return n


@njit(cache=True, inline="always")
def _put(wk, k, x, y, z, r, m, c):
    """Column ``k`` of the link buffer."""
    wk[_WX, k] = x
    wk[_WY, k] = y
    wk[_WZ, k] = z
    wk[_WR, k] = r
    wk[_WMU, k] = m
    wk[_WC, k] = c


@njit(cache=True, inline="always")
def _start_point(pos, init, s, wk, n, init_code, nf):
    """p̂ at the start of the step: the last estimate (or x0), else the ``init`` point of
    the ``n`` usable links in ``wk``."""
    if init[s]:
        return pos[s, 0], pos[s, 1], pos[s, 2]
    if math.isfinite(pos[s, 0]) and math.isfinite(pos[s, 1]) and math.isfinite(pos[s, 2]):
        return pos[s, 0], pos[s, 1], pos[s, 2]
    if init_code == 0:
        px = 0.0
        py = 0.0
        pz = 0.0
        for j in range(n):
            px += wk[_WX, j]
            py += wk[_WY, j]
            pz += wk[_WZ, j]
        return px / nf, py / nf, pz / nf
    jb = 0
    if init_code == 2:
        for j in range(1, n):
            if wk[_WR, j] < wk[_WR, jb]:
                jb = j
    return wk[_WX, jb], wk[_WY, jb], wk[_WZ, jb]


@njit(cache=True, inline="always")
def _start_rate(alpha, init, sc, s, nf):
    """α at the start of the step: α0 (fixed tracker), α_t, or Step 1 at the first step."""
    if sc.mode == 1:
        return sc.alpha_fixed
    if init[s]:
        return alpha[s]
    return max(sc.eps_max / nf, sc.eps_min)  # Step 1


@njit(cache=True, inline="always")
def _loss_grad(wk, n, sc, px, py, pz):
    """Σ c_n L(e_n) and the descent direction G of Step 2 at p̂, one pass over the ``n``
    links of the buffer.

    The l1 direction's sign(e_n) is ``copysign``, not a branch (e_n = 0 or NaN: 0, tested
    after it): the residuals' signs change from iteration to iteration and a branch on them
    was mispredicted about half the time (measured: the step 1.5x slower); the values are
    the same bit for bit."""
    dk = 0.0
    gx = 0.0
    gy = 0.0
    gz = 0.0
    for j in range(n):
        cj = wk[_WC, j]
        if cj > 0.0:
            dx = px - wk[_WX, j]
            dy = py - wk[_WY, j]
            dz = pz - wk[_WZ, j]
            dist = math.sqrt(dx * dx + dy * dy + dz * dz)
            e = dist - wk[_WR, j] + wk[_WMU, j]
            if sc.loss_code == 0:
                dk += cj * abs(e)
            elif sc.loss_code == 1:
                dk += cj * e
            else:
                dk += cj * e * e
            if dist > 0.0:
                if sc.grad_code == 0:
                    f = cj * e / dist
                else:
                    f = math.copysign(cj / dist, e)
                    if e == 0.0 or e != e:   # e = 0 or NaN: 0, as sign(e) gave
                        f = 0.0
                gx += f * dx
                gy += f * dy
                gz += f * dz
    return dk, gx, gy, gz


@njit(cache=True, inline="always")
def _descend(wk, n, sc, nf, px, py, pz, a_t):
    """Step 2 / alg:MAGD: K normalised descent iterations, α̂ ← β α̂ on a rising loss.

    Returns p̂, D̄ at p̂, the iterations taken, whether the loss change fell below θ (or the
    gradient vanished) and the final α̂.
    """
    ah = a_t
    vx = 0.0
    vy = 0.0
    vz = 0.0
    d_prev = np.inf
    conv = False
    it = 0
    dk = 0.0
    for k in range(sc.max_iter + 1):
        dk, gx, gy, gz = _loss_grad(wk, n, sc, px, py, pz)
        dk = dk / nf
        if dk > d_prev:
            ah = ah * sc.beta_in
        if abs(dk - d_prev) < sc.tol:
            conv = True
            break
        if k == sc.max_iter:
            break
        gn = math.sqrt(gx * gx + gy * gy + gz * gz)
        if not gn > 0.0:
            conv = gn == 0.0
            break
        # α̂/n/‖G‖ as printed, else α̂/‖G‖ (α̂/1 is α̂: no division by one)
        s = (ah / nf if sc.step_per_anchor else ah) / gn
        vx = -s * gx + sc.momentum * vx
        vy = -s * gy + sc.momentum * vy
        vz = -s * gz + sc.momentum * vz
        px = px + vx
        py = py + vy
        pz = pz + vz
        d_prev = dk
        it += 1
    return px, py, pz, dk, it, conv, ah


@njit(cache=True, inline="always")
def _step3(sc, nf, dk, dmean, a_next):
    """Step 3: a stable loss (|D̄_t − D̿|/D̿ ≤ stable_ratio) lowers α, floored at ε_min/n.

    Returns the new α and the ratio D̄_t/D̿ of Step 4 (|·| for the signed loss, 1 when
    D̿ ≤ 0)."""
    den = abs(dmean) if sc.loss_code == 1 else dmean
    if den > 0.0:
        rel = abs(dk - dmean) / den
        r_d = dk / dmean
        if sc.loss_code == 1:
            r_d = abs(r_d)
    else:
        rel = 0.0
        r_d = 1.0
    if rel <= sc.stable_ratio:
        a_next = max(a_next - sc.beta2, sc.eps_min / nf)
    return a_next, r_d


@njit(cache=True, inline="always")
def _step4(o_win, b, wc0, term, sc, nf, a_next):
    """Step 4: ``term`` into the ring buffer, ρ = its mean; ρ > ρ_thr raises α, capped."""
    phi = o_win.shape[1]
    o_win[b, wc0 % phi] = term
    m = min(wc0 + 1, phi)
    rs = 0.0
    for j in range(m):
        rs += o_win[b, j]
    rho = rs / m
    if rho > sc.rho_thr:
        a_next = a_next * rho
    if sc.alpha_max > 0.0:
        return min(a_next, sc.alpha_max)
    return min(a_next, max(sc.eps_max / nf, sc.eps_min))


# --------------------------------------------------------------------------------------
# public step functions
# --------------------------------------------------------------------------------------
def _check_state(state, links: Links, func: str) -> None:
    if not isinstance(state, MAGDState):
        raise bad_param(func, "state", "a MAGDState (see magd_init)", type(state).__name__)
    if not isinstance(links, Links):
        raise bad_param(func, "links", "a trustloc.types.Links", type(links).__name__)
    if state.batch_size != links.batch_size:
        raise bad_param(func, "state", f"a state for {links.batch_size} targets (the batch "
                        "size of 'links')", f"a state for {state.batch_size} targets")


def _link_array(x, links: Links, func: str, name: str, default: float, *, positive=False):
    shape = links.range_m.shape
    if x is None:
        return np.full(shape, default)
    a = as_float_array(x, func, name, finite=False)
    try:
        a = np.broadcast_to(a, shape)
    except ValueError:
        raise bad_param(func, name, f"an array broadcastable to {shape}",
                        f"an array of shape {a.shape}") from None
    used = links.mask
    if not np.all(np.isfinite(a[used])):
        raise InputError(f"The {name!r} parameter of {func} must be finite on the used "
                         f"links. Got NaN/inf values instead.")
    if positive and np.any(a[used] <= 0):
        raise InputError(f"The {name!r} parameter of {func} must be > 0 on the used links. "
                         f"Got minimum {float(np.min(a[used]))!r} instead.")
    if name == "reputation" and (np.any(a[used] < 0) or np.any(a[used] > 1)):
        raise InputError(f"The 'reputation' parameter of {func} must be in [0, 1]. Got "
                         f"values in [{float(np.min(a[used]))}, {float(np.max(a[used]))}] "
                         f"instead.")
    return np.ascontiguousarray(np.where(used, a, default), dtype=np.float64)


def _ls_start(links: Links, valid: np.ndarray) -> np.ndarray:
    """Linear LS start point (Sec. V-A) per target: :func:`trustloc.estimators.fit.ls_start`
    on the valid links (the package's well-conditioned LS and its one degeneracy test); NaN
    where fewer than 4 links or degenerate geometry."""
    return ls_start(links.anchor_pos_m, links.range_m, valid.astype(np.float64))[0]


def _prepare(state: MAGDState, links: Links, params, reputation, mu_f_m, sigma_f_m,
             func: str, window: int | None):
    _check_state(state, links, func)
    if window is not None and state.window.shape[1] != window:
        raise bad_param(func, "state", f"a state with a window of {window} steps "
                        "(params.window; build it with magd_init(..., params=params))",
                        f"a window of {state.window.shape[1]}")
    rep = _link_array(reputation, links, func, "reputation", 1.0)
    mu = _link_array(mu_f_m, links, func, "mu_f_m", 0.0)
    sig = _link_array(sigma_f_m, links, func, "sigma_f_m", 1.0, positive=True)
    valid = np.ascontiguousarray(links.mask & (rep > 0.0))
    pos = np.ascontiguousarray(state.position_m, dtype=np.float64)
    if params.init == "ls":
        need = ~state.initialised & ~np.all(np.isfinite(pos), axis=1)
        if need.any():
            pos = pos.copy()
            pos[need] = _ls_start(links, valid)[need]
    arrays = StepArrays(pos, *(np.ascontiguousarray(getattr(state, f))
                               for f in StepArrays._fields[1:]))
    return arrays, StepLinks(np.ascontiguousarray(links.anchor_pos_m, dtype=np.float64),
                             np.ascontiguousarray(links.range_m, dtype=np.float64), valid,
                             rep, mu, sig)


class KernelScalars(NamedTuple):
    """The scalar arguments of the tracker kernel, by name (passed positionally, in this
    order, after the state and link arrays)."""

    mode: int                  #: _MODE_MAGD or _MODE_FIXED
    loss_code: int             #: _LOSS_CODE of MAGDParams.loss (0 for the fixed tracker)
    grad_code: int             #: _GRAD_L1 or _GRAD_L2
    step_per_anchor: bool
    carry: bool                #: MAGDParams.carry_inner_rate
    eps_max: float
    eps_min: float
    beta_in: float             #: β1 (MAGD) or the step factor β (fixed tracker)
    beta2: float
    momentum: float
    tol: float
    max_iter: int
    stable_ratio: float
    rho_thr: float
    alpha_max: float           #: −1 for none
    v_floor: float
    min_anchors: int
    alpha_fixed: float         #: α0 of the fixed tracker (0 for MAGD)
    init_code: int


#: the tracker state as kernel arrays: a record with the fields of :class:`MAGDState`, in
#: order (the kernel's positional state arguments and outputs)
StepArrays = namedtuple("StepArrays", [f.name for f in fields(MAGDState)])


#: the kernel's dtypes of the state arrays
_STATE_DTYPES = StepArrays(np.float64, np.float64, np.float64, np.float64, np.int64,
                           np.float64, np.int64, np.float64, np.float64, np.int64, np.int64,
                           np.bool_)


class StepOutputs(NamedTuple):
    """What one kernel call returns: the new state and the estimate's columns."""

    state: StepArrays
    position_m: np.ndarray
    status: np.ndarray
    iterations: np.ndarray
    cost: np.ndarray


def _scalars(params, mode: int) -> KernelScalars:
    if mode == _MODE_MAGD:
        p: MAGDParams = params
        return KernelScalars(
            mode=_MODE_MAGD, loss_code=_LOSS_CODE[p.loss],
            grad_code=_GRAD_L1 if p.gradient == "l1" else _GRAD_L2,
            step_per_anchor=bool(p.step_per_anchor), carry=bool(p.carry_inner_rate),
            eps_max=float(p.eps_max), eps_min=float(p.eps_min), beta_in=float(p.beta1),
            beta2=float(p.beta2), momentum=float(p.momentum), tol=float(p.tol),
            max_iter=int(p.max_iter), stable_ratio=float(p.stable_ratio),
            rho_thr=float(p.rho_threshold),
            alpha_max=-1.0 if p.alpha_max is None else float(p.alpha_max),
            v_floor=float(p.v_floor_m), min_anchors=int(p.min_anchors), alpha_fixed=0.0,
            init_code=_INIT_CODE[p.init])
    g: GDTrackerParams = params
    return KernelScalars(
        mode=_MODE_FIXED, loss_code=0, grad_code=_GRAD_L1 if g.gradient == "l1" else _GRAD_L2,
        step_per_anchor=False, carry=False, eps_max=1.0, eps_min=1.0, beta_in=float(g.beta),
        beta2=0.0, momentum=float(g.momentum), tol=float(g.tol), max_iter=int(g.max_iter),
        stable_ratio=0.0, rho_thr=1.0, alpha_max=1.0, v_floor=1.0,
        min_anchors=int(g.min_anchors), alpha_fixed=float(g.alpha0),
        init_code=_INIT_CODE[g.init])


def _run(state: StepArrays, links: StepLinks, scalars: KernelScalars, *, threads=None,
         func: str = "magd_step") -> StepOutputs:
    """One kernel call on the state and link records (:func:`_prepare`)."""
    B = state.position_m.shape[0]
    # the kernel writes only what a committed step changes: start from a copy of the state
    out = StepArrays(*(np.array(a, dtype=dt) for a, dt in zip(state, _STATE_DTYPES)))
    est = StepEstimate(np.empty((B, 3)), np.empty(B, np.int8), np.zeros(B, np.int64),
                       np.full(B, np.nan))
    # rows are independent: a large batch runs in row ranges, one thread each (bit-identical)
    run_rows(_step_kernel, (state, links, scalars, out, est), B, threads, func,
             work_per_row=links.range_m.shape[1])
    return StepOutputs(out, *est)


def _finish(res: StepOutputs, method) -> tuple[Estimate, MAGDState]:
    state = MAGDState(**res.state._asdict())
    est = Estimate(position_m=res.position_m, status=np.asarray(res.status, dtype=np.int8),
                   iterations=np.asarray(res.iterations), cost=res.cost, method=method)
    return est, state


def magd_step(state: MAGDState, links: Links, params: MAGDParams | None = None, *,
              reputation=None, mu_f_m=None, sigma_f_m=None, backend: str | None = None,
              threads: int | None = None) -> tuple[Estimate, MAGDState]:
    """One MAGD time step (``alg:MAGD``, Steps 1–4) for a batch of targets.

    Parameters
    ----------
    state : MAGDState
        State before this step (from :func:`magd_init` or a previous call); not modified.
    links : Links
        This step's links, ``anchor_pos_m (B, N, 3)``, ``range_m (B, N)``, ``mask (B, N)``.
    params : MAGDParams, optional
        Defaults to ``tab:setup1``.
    reputation : array_like (B, N) in [0, 1], optional
        Reputation weights r_n (``eq:MAGDref``); 0 drops a link exactly (it counts neither
        in n nor in max σ^f). Default all ones.
    mu_f_m, sigma_f_m : array_like (B, N), optional
        Fitted per-link error mean μ^f and spread σ^f (m) from the error-model table; the
        residual is d̂ − d° + μ^f and the weight max(σ^f)/σ^f. Defaults: 0 and 1 (no bias
        correction, equal weights).
    backend : None
        Deprecated and ignored, as for every estimator: the compiled kernel runs (its
        plain-NumPy oracle lives with the tests, ``tests/_oracles.py``).
    threads : int, optional
        Threads for a large batch (default ``TRUSTLOC_THREADS`` or every core); the
        results are bit-identical whatever the number (:mod:`trustloc._threads`).

    Returns
    -------
    estimate : Estimate
        ``position_m (B, 3)``; status OK when the loss change fell below θ, MAX_ITER after
        K iterations, TOO_FEW_ANCHORS (fewer than ``min_anchors`` usable links) or
        NON_FINITE (positions NaN; the state of those targets is left unchanged);
        ``cost`` = D̄ at the estimate.
    state : MAGDState
        The new state.

    Examples
    --------
    >>> import numpy as np
    >>> from trustloc.types import Links
    >>> from trustloc.estimators.magd import MAGDParams, magd_init, magd_step
    >>> rng = np.random.default_rng(0)
    >>> anchors = rng.uniform(-30, 30, (1, 8, 3))
    >>> truth = np.zeros(3)
    >>> links = Links.create(anchors, np.linalg.norm(anchors - truth, axis=-1))
    >>> state = magd_init(1)
    >>> for _ in range(5):
    ...     est, state = magd_step(state, links, MAGDParams())
    >>> bool(np.linalg.norm(est.position_m[0] - truth) < 1e-3)
    True
    """
    params = MAGDParams() if params is None else params
    if not isinstance(params, MAGDParams):
        raise bad_param("magd_step", "params", "a MAGDParams", type(params).__name__)
    arrays, link_arrays = _prepare(state, links, params, reputation, mu_f_m, sigma_f_m,
                                   "magd_step", params.window)
    deprecated_backend(backend, "magd_step")
    return _finish(_run(arrays, link_arrays, _scalars(params, _MODE_MAGD), threads=threads),
                   method="magd")


@njit(cache=True, nogil=True)
def _chain_kernel(index, anchors, ranges, mu, sig, sc, state, est):
    """:func:`_step_kernel` for one target over the rows (time steps) in order, the state
    carried from each row to the next.

    Row ``e``'s links are the columns ``j`` with ``index[e, j] >= 0``, in column order, at
    ``anchors[index[e, j]]`` with ``ranges``, ``mu``, ``sig`` of that index; reputation 1
    (c_n = max(σ^f)/σ^f, the product with r_n = 1 being the same number). A row without
    any link is not a step (the state is kept, as the caller that does not call the step
    does). ``state`` is the :class:`StepArrays` of one target, updated in place (the
    kernel writes what a committed step changes, every field after reading it); the
    estimate columns ``est`` are written row by row."""
    pos, prev, alpha, lsum, lcnt, vsum, vcnt, lastl, win, wcnt, tt, init = state
    e_pos, e_status, e_iter, e_cost = est
    wk = np.empty((6, index.shape[1]))          # the link buffer, once per call
    for e in range(index.shape[0]):
        n = 0
        smax = 0.0
        for j in range(index.shape[1]):
            m = index[e, j]
            if m >= 0:
                n += 1
                if sig[m] > smax:
                    smax = sig[m]
        if n == 0:
            continue
        k = 0
        for j in range(index.shape[1]):
            m = index[e, j]
            if m >= 0:
                _put(wk, k, anchors[m, 0], anchors[m, 1], anchors[m, 2], ranges[m], mu[m],
                     smax / sig[m])
                k += 1
        _track(e, 0, n, wk, sc, pos, alpha, lsum, lcnt, vsum, vcnt, wcnt, tt, init, pos, prev,
               alpha, lsum, lcnt, vsum, vcnt, lastl, win, wcnt, tt, init, e_pos, e_status,
               e_iter, e_cost)


def magd_sequential(anchor_pos_m, range_m, *, mask, mu_f_m, sigma_f_m,
                    params: MAGDParams | None = None) -> Estimate:
    """:func:`magd_step` on one target's sequence of time steps, in one compiled loop.

    What ``Localizer("magd")`` gives when fed row ``e`` at step ``e`` without a detector (a
    row without any link is skipped, the state kept), without a Python call per step; each
    row's estimate is that of :func:`magd_step` from the state the rows before it left.

    Parameters
    ----------
    anchor_pos_m : ndarray, shape (E, N, 3)
    range_m : ndarray, shape (E, N)
    mask : ndarray of bool, shape (E, N)
    mu_f_m, sigma_f_m : ndarray, shape (E, N)
        The error-model table's μ^f and σ^f of each used link (0 and 1 elsewhere).
    params : MAGDParams, optional
        ``init = "ls"`` is not compiled here (use the Localizer).

    Returns
    -------
    Estimate
        Of shape (E,), the rows in order (status TOO_FEW_ANCHORS on skipped rows).
    """
    m = np.ascontiguousarray(mask, dtype=bool)
    E, N = m.shape
    index = np.where(m, np.arange(E * N).reshape(E, N), -1)
    return _sequential(index, np.reshape(anchor_pos_m, (E * N, 3)), np.reshape(range_m, -1),
                       np.reshape(mu_f_m, -1), np.reshape(sigma_f_m, -1), params,
                       "magd_sequential")


def magd_indexed(index, anchor_pos_m, range_m, *, mu_f_m, sigma_f_m,
                 params: MAGDParams | None = None) -> Estimate:
    """:func:`magd_sequential` with the links of each row given by index into per-link
    arrays (a log's messages), not copied into (E, N) arrays.

    Parameters
    ----------
    index : ndarray of int, shape (E, N)
        Row ``e``'s links: the entries ``index[e, j] >= 0`` (column order), -1 none.
    anchor_pos_m : ndarray, shape (M, 3)
    range_m, mu_f_m, sigma_f_m : ndarray, shape (M,)
        Anchor position, range, and the error-model table's μ^f and σ^f of each link
        (read only where indexed).
    params : MAGDParams, optional

    Returns
    -------
    Estimate
        Of shape (E,), as :func:`magd_sequential` of the rows gathered.
    """
    return _sequential(index, anchor_pos_m, range_m, mu_f_m, sigma_f_m, params,
                       "magd_indexed")


def _sequential(index, anchors, ranges, mu, sig, params, func) -> Estimate:
    params = MAGDParams() if params is None else params
    if not isinstance(params, MAGDParams):
        raise bad_param(func, "params", "a MAGDParams", type(params).__name__)
    if params.init == "ls":
        raise bad_param(func, "params", "a MAGDParams with init other than 'ls' (the LS "
                        "start is the Localizer's)", "init='ls'")
    index = np.ascontiguousarray(index, dtype=np.int64)
    E = index.shape[0]
    st0 = magd_init(1, params=params)
    state = StepArrays(*(np.array(getattr(st0, f), dtype=dt)
                         for f, dt in zip(StepArrays._fields, _STATE_DTYPES)))
    est = StepEstimate(np.full((E, 3), np.nan), np.full(E, _TOO_FEW, dtype=np.int8),
                       np.zeros(E, dtype=np.int64), np.full(E, np.nan))
    if E:
        _chain_kernel(index, np.ascontiguousarray(anchors, dtype=np.float64),
                      np.ascontiguousarray(ranges, dtype=np.float64),
                      np.ascontiguousarray(mu, dtype=np.float64),
                      np.ascontiguousarray(sig, dtype=np.float64),
                      _scalars(params, _MODE_MAGD), state, est)
    return Estimate(position_m=est.position_m, status=est.status, iterations=est.iterations,
                    cost=est.cost, method="magd")


def gd_tracker_step(state: MAGDState, links: Links, params: GDTrackerParams | None = None,
                    *, reputation=None, mu_f_m=None, sigma_f_m=None,
                    backend: str | None = None) -> tuple[Estimate, MAGDState]:
    """One time step of the fixed-step GD tracker (baseline of ``tab:simuMAGD``).

    Starts from the previous estimate (the anchor centroid, LS point or x0 at the first
    step) with step ``params.alpha0`` and multiplies the step by ``params.beta`` whenever
    the loss rises; ``p ← p − α g/‖g‖`` (Subsec. V-B). Same inputs and outputs as
    :func:`magd_step`; the state's ``alpha`` stays at α0 and Steps 3/4 bookkeeping (running
    means, window) is not used. ``mu_f_m``/``sigma_f_m`` are used only with
    ``gradient="l2"``.
    """
    params = GDTrackerParams() if params is None else params
    if not isinstance(params, GDTrackerParams):
        raise bad_param("gd_tracker_step", "params", "a GDTrackerParams",
                        type(params).__name__)
    if params.gradient == "l1":
        mu_f_m = None
        sigma_f_m = None
    arrays, link_arrays = _prepare(state, links, params, reputation, mu_f_m, sigma_f_m,
                                   "gd_tracker_step", None)
    deprecated_backend(backend, "gd_tracker_step")
    return _finish(_run(arrays, link_arrays, _scalars(params, _MODE_FIXED),
                        func="gd_tracker_step"), method="gd_fixed")


class BuiltinTracker:
    """A tracker of this module as a registry entry: ``init`` and ``step`` (the protocol of
    :func:`trustloc.plugins.register_tracker`), with the fresh-state start point
    ``x0_m`` that the built-ins also take (the Localizer's ``reacquire`` policy)."""

    def __init__(self, step, params_class):
        self._step = step
        self._params_class = params_class

    def init(self, batch: int, params=None, x0_m=None) -> MAGDState:
        """Fresh state (:func:`magd_init`; only MAGD's own params size the window)."""
        return magd_init(batch, x0_m, params=params if isinstance(params, MAGDParams)
                         else None)

    def step(self, state, links, params, *, reputation=None, mu_f_m=None, sigma_f_m=None):
        """One step of the tracker (:func:`magd_step` / :func:`gd_tracker_step`)."""
        return self._step(state, links, params, reputation=reputation, mu_f_m=mu_f_m,
                          sigma_f_m=sigma_f_m)

    def __repr__(self) -> str:
        return f"BuiltinTracker({self._step.__name__})"


plugins.builtin("tracker", "magd", params=MAGDParams)(BuiltinTracker(magd_step, MAGDParams))
#: the fixed-step GD tracker (baseline of tab:simuMAGD) takes ``Localizer(alpha=)``
plugins.builtin("tracker", "gd_fixed", params=GDTrackerParams, fixed_step=True)(
    BuiltinTracker(gd_tracker_step, GDTrackerParams))
