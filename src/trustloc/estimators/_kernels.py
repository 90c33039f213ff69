"""Compiled (numba) kernels of the static estimators.

Small helpers are inlined at numba-IR level (``inline="always"``): measured, a helper called
across a function boundary (tuple return) made the LS kernel 2x slower. Each piece the
kernels share (validated centroid, the LS sums, w v vᵀ, the rank test, Cholesky factor and
solve, the failure statuses) is written once as such a helper; only a successful result is
written in each kernel's own loop body (see :func:`_fail` for why).

Every kernel loops over trials inside the compiled code (``parallel=False``), makes one pass
over the anchors per iteration, allocates nothing per trial (per call: two scratch vectors
of length ``N`` for ADMM, one (32, 16) block for LS) and solves its fixed 3x3 systems by a
hand-written Cholesky factorisation. Plain-NumPy oracles of each kernel live with the tests
(``tests/_oracles.py``) and are checked against these in ``tests/test_estimators_kernels.py``.

Weighted Gauss–Newton / Levenberg–Marquardt has one home, :func:`gn_core` (damping rule and
step acceptance in a :class:`Damping` record, an optional Gaussian :class:`Prior` on the
position: a known height, a previous fix): the estimator :func:`gn_kernel`, the detectors'
and real-data fits (:func:`fit_kernel`, through
:func:`trustloc.estimators.fit.gauss_newton_fit`) and the RANSAC hypotheses of
:mod:`trustloc.detectors.robust` all run it.

All cores: the kernels are compiled with ``nogil=True`` and treat trials independently, so
:func:`trustloc._threads.run_sliced` runs one kernel per thread on contiguous slices of a
large batch, with results bit-identical to one call (``threads=`` of every estimator).

Conventions shared by all kernels
---------------------------------
``a`` (B, N, 3) anchor positions, ``d`` (B, N) ranges, ``m`` (B, N) bool mask, ``w`` (B, N)
per-link weights (only read when ``has_w``), outputs ``pos`` (B, 3), ``status`` (B,) int8,
``iters`` (B,) int64, ``cost`` (B,). Status codes are those of :class:`trustloc.types.Status`
(0 OK, 1 MAX_ITER, 2 TOO_FEW_ANCHORS, 3 DEGENERATE_GEOMETRY, 4 NON_FINITE).

All linear algebra runs in the *anchor-centred frame* q_n = p°_n − c (c the weighted
centroid). With rows [−2 q_n, 1] the weighted normal matrix of the paper's LS system
decouples (Σ w_n q_n = 0), so [x, y, z, ‖p‖²] reduces to one 3x3 solve with the weighted
scatter matrix S = Σ w_n q_n q_nᵀ — the same matrix whose rank decides degeneracy.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from .. import _numba_cache  # noqa: F401  (first: kernels cached by content)
from ..types import Status

# the status codes of trustloc.types.Status as plain ints for the compiled kernels (numba
# freezes module-level ints as constants); the one place they are derived from the enum
OK = int(Status.OK)
MAX_ITER = int(Status.MAX_ITER)
TOO_FEW = int(Status.TOO_FEW_ANCHORS)
DEGENERATE = int(Status.DEGENERATE_GEOMETRY)
NON_FINITE = int(Status.NON_FINITE)
# invalid input found by a kernel (NaN/inf, weight not finite and > 0, or
# an overflowing sum); never returned to users: the wrapper raises InputError
INVALID = -1
INVALID_BASE = 100   # status = INVALID_BASE - code


# ------------------------------------------------------------------------------------------
# small helpers (inlined at numba-IR level); each piece of the kernels is written once here
# ------------------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _row3(x, i):
    """Row ``i`` of a (B, 3) array as three numbers (a start point ``x0``)."""
    return x[i, 0], x[i, 1], x[i, 2]


@njit(cache=True, inline="always")
def _weight(w, has_w, i, n):
    """w_n of link ``n`` of trial ``i``: 1 without weights (``w`` then not read)."""
    return w[i, n] if has_w else 1.0


@njit(cache=True, inline="always")
def _centred(a, i, n, cx, cy, cz):
    """q_n = p°_n − c: anchor ``n`` of trial ``i`` in the frame centred at c."""
    return a[i, n, 0] - cx, a[i, n, 1] - cy, a[i, n, 2] - cz


@njit(cache=True, inline="always")
def _rhs(d, i, n, qx, qy, qz):
    """b'_n = d°_n² − ‖q_n‖², the right-hand side of the centred linear system."""
    return d[i, n] * d[i, n] - (qx * qx + qy * qy + qz * qz)


@njit(cache=True, inline="always")
def _offset(a, i, n, px, py, pz):
    """p − p°_n and its length ρ_n = ‖p − p°_n‖."""
    dx = px - a[i, n, 0]
    dy = py - a[i, n, 1]
    dz = pz - a[i, n, 2]
    return dx, dy, dz, math.sqrt(dx * dx + dy * dy + dz * dz)


@njit(cache=True, inline="always")
def _add_outer(s, wn, x, y, z):
    """s + w v vᵀ for the upper triangle s = (xx, xy, xz, yy, yz, zz), v = (x, y, z)."""
    wx = wn * x
    wy = wn * y
    return (s[0] + wx * x, s[1] + wx * y, s[2] + wx * z, s[3] + wy * y, s[4] + wy * z,
            s[5] + wn * z * z)


@njit(cache=True, inline="always")
def _finite3(x, y, z):
    return math.isfinite(x) and math.isfinite(y) and math.isfinite(z)


@njit(cache=True, inline="always")
def _centroid(a, d, m, w, has_w, weighted, i):
    """Count, weight sum Σ w and centroid of trial ``i`` (one pass).

    The centroid is weighted by w (``weighted``; with ``has_w`` False every weight is 1) or
    plain (``weighted`` False, for the Gauss–Newton kernel, which still needs Σ w).

    The pass also validates the used links without branching: the sum of all values is
    finite only if every value is (or it overflowed), and the minimum weight must be > 0
    (ranges may be negative: see :mod:`trustloc.estimators` on measured ranges). On failure
    the count is INVALID and the Python wrapper reruns the NumPy checks to raise the precise
    InputError (a call to a diagnosing helper from here, even never taken, measured 3x
    slower: it blocks LLVM's optimisation of the loop).
    """
    N = a.shape[1]
    cnt = 0
    ws = cx = cy = cz = chk = 0.0
    wmin = 1.0
    for n in range(N):
        if m[i, n]:
            wn = _weight(w, has_w, i, n)
            a0 = a[i, n, 0]
            a1 = a[i, n, 1]
            a2 = a[i, n, 2]
            dn = d[i, n]
            chk += (a0 + a1) + (a2 + dn) + wn
            wmin = wn if wn < wmin else wmin  # noqa: FURB136
            cnt += 1
            ws += wn
            vn = wn if weighted else 1.0
            cx += vn * a0
            cy += vn * a1
            cz += vn * a2
    if not (math.isfinite(chk) and wmin > 0.0):
        return INVALID, 0.0, 0.0, 0.0, 0.0
    den = ws if weighted else float(cnt)
    if cnt == 0 or not (den > 0.0):
        return cnt, ws, 0.0, 0.0, 0.0
    return cnt, ws, cx / den, cy / den, cz / den


@njit(cache=True, inline="always")
def _ls_sums(a, d, m, w, has_w, i, cx, cy, cz):
    """One pass in the frame centred at c: the sums of the (weighted) LS of Sec. V-A.

    Returns S = Σ w q qᵀ (upper triangle: xx, xy, xz, yy, yz, zz), g = Σ w q b', Σ w b' and
    Σ w b'² with b' = d°² − ‖q‖² (:func:`_rhs`). A caller that needs only some of them gets
    the rest removed as dead code by LLVM.
    """
    N = d.shape[1]
    S = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    g0 = g1 = g2 = sb = sbb = 0.0
    for n in range(N):
        if m[i, n]:
            wn = _weight(w, has_w, i, n)
            qx, qy, qz = _centred(a, i, n, cx, cy, cz)
            S = _add_outer(S, wn, qx, qy, qz)
            bn = _rhs(d, i, n, qx, qy, qz)
            g0 += wn * qx * bn
            g1 += wn * qy * bn
            g2 += wn * qz * bn
            wb = wn * bn
            sb += wb
            sbb += wb * bn
    return S[0], S[1], S[2], S[3], S[4], S[5], g0, g1, g2, sb, sbb


@njit(cache=True, inline="always")
def _frame(a, d, m, w, has_w, i):
    """Centroid (validated, see :func:`_centroid`) and weighted scatter matrix (two passes)."""
    cnt, ws, cx, cy, cz = _centroid(a, d, m, w, has_w, True, i)
    if cnt < 4:
        return cnt, ws, cx, cy, cz, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    sxx, sxy, sxz, syy, syz, szz, _, _, _, _, _ = _ls_sums(a, d, m, w, has_w, i, cx, cy, cz)
    return cnt, ws, cx, cy, cz, sxx, sxy, sxz, syy, syz, szz


@njit(cache=True, inline="always")
def _rank_ok(sxx, sxy, sxz, syy, syz, szz, rtol):
    """Full rank test of the centred scatter matrix with relative tolerance ``rtol``.

    With S normalised to unit trace, c2 (sum of the principal 2x2 minors) ≈ λ1 λ2 and
    det/c2 ≈ λ3 when the smaller eigenvalues are small, so ``c2 <= rtol²`` flags collinear
    anchors and ``det <= rtol² c2`` coplanar ones; both approximate
    (σ_min/σ_max)² <= rtol² of the centred anchor matrix within a factor of about 3.
    """
    tr = sxx + syy + szz
    if not (tr > 0.0):
        return False
    it = 1.0 / tr
    a00 = sxx * it
    a01 = sxy * it
    a02 = sxz * it
    a11 = syy * it
    a12 = syz * it
    a22 = szz * it
    c2 = (a00 * a11 - a01 * a01) + (a00 * a22 - a02 * a02) + (a11 * a22 - a12 * a12)
    r2 = rtol * rtol
    if not (c2 > r2):
        return False
    det = (a00 * (a11 * a22 - a12 * a12) - a01 * (a01 * a22 - a12 * a02)
           + a02 * (a01 * a12 - a11 * a02))
    return det > r2 * c2


@njit(cache=True, inline="always")
def _chol3(s00, s01, s02, s11, s12, s22):
    """Cholesky factor of a symmetric 3x3 matrix; ok=False if not positive definite.

    Returns (ok, 1/l00, l10, 1/l11, l20, l21, 1/l22): the diagonal as reciprocals, so that
    :func:`_chol3_solve` multiplies instead of dividing (divisions in this short dependent
    chain were a measurable share of the closed-form LS kernel).
    """
    if not (s00 > 0.0):
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    i00 = 1.0 / math.sqrt(s00)
    l10 = s01 * i00
    l20 = s02 * i00
    t = s11 - l10 * l10
    if not (t > 0.0):
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    i11 = 1.0 / math.sqrt(t)
    l21 = (s12 - l20 * l10) * i11
    t = s22 - l20 * l20 - l21 * l21
    if not (t > 0.0):
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    i22 = 1.0 / math.sqrt(t)
    return True, i00, l10, i11, l20, l21, i22


@njit(cache=True, inline="always")
def _chol3_solve(i00, l10, i11, l20, l21, i22, b0, b1, b2):
    """Solve L Lᵀ x = b with the factor of :func:`_chol3` (reciprocal diagonal)."""
    y0 = b0 * i00
    y1 = (b1 - l10 * y0) * i11
    y2 = (b2 - l20 * y0 - l21 * y1) * i22
    x2 = y2 * i22
    x1 = (y1 - l21 * x2) * i11
    x0 = (y0 - l10 * x1 - l20 * x2) * i00
    return x0, x1, x2


@njit(cache=True, inline="always")
def _ls_step(l00, l10, l11, l20, l21, l22, g0, g1, g2):
    """r = p − c = −½ S⁻¹ g, the first three unknowns of the centred LS (Sec. V-A)."""
    x0, x1, x2 = _chol3_solve(l00, l10, l11, l20, l21, l22, g0, g1, g2)
    return -0.5 * x0, -0.5 * x1, -0.5 * x2


@njit(cache=True, inline="always")
def _fail(pos, status, iters, cost, i, code):
    """Trial ``i`` failed with status ``code``: NaN position and cost, no iterations.

    The kernels write a successful result in their own loop body (two lines of tuple
    assignments): a helper that writes the outputs on the success path, inlined or not, made
    numba keep reference-count calls on the output arrays in the trial loop (measured: +4 to
    +11 NRT_incref calls per kernel, the LS kernel about 8 % slower); on the failure path,
    followed by ``continue``, they are pruned.
    """
    pos[i, 0], pos[i, 1], pos[i, 2] = np.nan, np.nan, np.nan
    status[i], iters[i], cost[i] = code, 0, np.nan


@njit(cache=True, inline="always")
def _enough(pos, status, iters, cost, i, cnt):
    """False (status written) for invalid values (cnt < 0) or fewer than 4 anchors."""
    if cnt < 0:
        _fail(pos, status, iters, cost, i, INVALID_BASE - cnt)
        return False
    if cnt < 4:
        _fail(pos, status, iters, cost, i, TOO_FEW)
        return False
    return True


@njit(cache=True, inline="always")
def _full_rank(pos, status, iters, cost, i, rtol, sxx, sxy, sxz, syy, syz, szz):
    """:func:`_rank_ok`; False (status DEGENERATE written) for collinear/coplanar anchors."""
    if _rank_ok(sxx, sxy, sxz, syy, syz, szz, rtol):
        return True
    _fail(pos, status, iters, cost, i, DEGENERATE)
    return False


@njit(cache=True, inline="always")
def _factor(pos, status, iters, cost, i, sxx, sxy, sxz, syy, syz, szz):
    """:func:`_chol3` of S; status DEGENERATE written when it is not positive definite."""
    fac = _chol3(sxx, sxy, sxz, syy, syz, szz)
    if not fac[0]:
        _fail(pos, status, iters, cost, i, DEGENERATE)
    return fac


@njit(cache=True, inline="always")
def _prepare(a, d, m, w, has_w, rtol, pos, status, iters, cost, i):
    """Frame + geometry checks; on failure writes the status and returns ok=False."""
    fr = _frame(a, d, m, w, has_w, i)
    if not _enough(pos, status, iters, cost, i, fr[0]):
        return False, fr
    if not _full_rank(pos, status, iters, cost, i, rtol, fr[5], fr[6], fr[7], fr[8], fr[9],
                      fr[10]):
        return False, fr
    return True, fr


# ------------------------------------------------------------------------------------------
# LS / WLS
# ------------------------------------------------------------------------------------------
#: trials per block of :func:`_ls_loop` (sums of a block are kept in a (block, 16) scratch)
LS_BLOCK = 32


@njit(cache=True, nogil=True)
def ls_kernel(a, d, m, w, has_w, rtol, pos, status, iters, cost):
    """Closed-form (weighted) LS of Sec. V-A for every trial; cost = Σ w (A u − b)².

    Two passes per trial: the validated centroid, then S = Σ w q qᵀ, g = Σ w q b,
    Σ w b and Σ w b² together. The cost uses the normal-equation identity
    Σ w (A u − b)² = Σ w b² − (Σ w b)²/Σ w + 2 r·g (r = −½ S⁻¹ g), clamped at 0; its
    absolute rounding error is ~1e-16 Σ w b².

    Speed (same arithmetic, results bit-identical to a plain one-trial-at-a-time loop):

    * The trial loop is inlined twice, with ``has_w`` a constant True or False, so LLVM
      drops the per-link ``w if has_w else 1.0`` select (a runtime flag kept it in both
      passes).
    * Trials run in blocks of :data:`LS_BLOCK`: first the two passes of every trial of the
      block, then the rank test, Cholesky solve and cost of each. The solve is a short
      dependent chain of 3 square roots and divisions; with the solves of a block back to
      back the CPU overlaps them instead of waiting on each one between the passes.
    """
    if has_w:
        _ls_loop(a, d, m, w, True, rtol, pos, status, iters, cost)
    else:
        _ls_loop(a, d, m, w, False, rtol, pos, status, iters, cost)


@njit(cache=True, inline="always")
def _ls_loop(a, d, m, w, has_w, rtol, pos, status, iters, cost):
    """Trial loop of :func:`ls_kernel` (inlined there with a constant ``has_w``)."""
    B = d.shape[0]
    sc = np.empty((LS_BLOCK, 16))   # per trial: ok flag, Σw, c, S (6), g (3), Σwb, Σwb²
    for i0 in range(0, B, LS_BLOCK):
        i1 = min(i0 + LS_BLOCK, B)
        # (1) the two passes over the anchors of each trial in the block
        for i in range(i0, i1):
            j = i - i0
            sc[j, 0] = 0.0
            cnt, ws, cx, cy, cz = _centroid(a, d, m, w, has_w, True, i)
            if not _enough(pos, status, iters, cost, i, cnt):
                continue
            sums = _ls_sums(a, d, m, w, has_w, i, cx, cy, cz)
            sc[j, 0] = 1.0
            sc[j, 1] = ws
            sc[j, 2] = cx
            sc[j, 3] = cy
            sc[j, 4] = cz
            sc[j, 5], sc[j, 6], sc[j, 7], sc[j, 8], sc[j, 9], sc[j, 10] = sums[:6]
            sc[j, 11], sc[j, 12], sc[j, 13], sc[j, 14], sc[j, 15] = sums[6:]
        # (2) rank test, solve and cost of each trial that passed (1)
        for i in range(i0, i1):
            j = i - i0
            if sc[j, 0] == 0.0:
                continue
            sxx, sxy, sxz, syy, syz, szz = sc[j, 5], sc[j, 6], sc[j, 7], sc[j, 8], sc[j, 9], \
                sc[j, 10]
            g0, g1, g2, sb, sbb = sc[j, 11], sc[j, 12], sc[j, 13], sc[j, 14], sc[j, 15]
            if not _full_rank(pos, status, iters, cost, i, rtol, sxx, sxy, sxz, syy, syz, szz):
                continue
            okc, l00, l10, l11, l20, l21, l22 = _factor(pos, status, iters, cost, i, sxx, sxy,
                                                        sxz, syy, syz, szz)
            if not okc:
                continue
            rx, ry, rz = _ls_step(l00, l10, l11, l20, l21, l22, g0, g1, g2)
            c = sbb - sb * sb / sc[j, 1] + 2.0 * (rx * g0 + ry * g1 + rz * g2)
            px = sc[j, 2] + rx
            py = sc[j, 3] + ry
            pz = sc[j, 4] + rz
            if not _finite3(px, py, pz):
                _fail(pos, status, iters, cost, i, NON_FINITE)
                continue
            pos[i, 0], pos[i, 1], pos[i, 2] = px, py, pz
            status[i], iters[i], cost[i] = OK, 0, c if c > 0.0 else 0.0  # noqa: FURB136


# ------------------------------------------------------------------------------------------
# LN-1 by ADMM
# ------------------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _fit(qx, qy, qz, rx, ry, rz, t):
    """(A u)_n = −2 q_n·r + t in the centred frame (r = p − c, t the 4th unknown)."""
    return -2.0 * (qx * rx + qy * ry + qz * rz) + t


@njit(cache=True, inline="always")
def _admm_link(bv, wv, yv, n, au, thr, au2, w2, pr2, dw2):
    """The w- and y-updates of link ``n`` given (A u)_n, in place, and the residual sums.

    w_n ← S_{1/ρ}((A u)_n − b_n + y_n) (soft threshold at ``thr`` = 1/ρ), Δw_n, the primal
    residual r_n = (A u)_n − w_n − b_n and y_n ← y_n + r_n. Returns the new w_n, Δw_n, y_n and
    the sums ‖A u‖², ‖w‖², ‖r‖², ‖Δw‖² with link ``n`` added. (Also inlined by the ADMM
    yardstick of ``benchmarks/yardsticks.py``.)
    """
    v = au - bv[n] + yv[n]
    wn = v - thr if v > thr else (v + thr if v < -thr else 0.0)
    dw = wn - wv[n]
    wv[n] = wn
    pres = au - wn - bv[n]
    yn = yv[n] + pres
    yv[n] = yn
    return (wn, dw, yn, au2 + au * au, w2 + wn * wn, pr2 + pres * pres, dw2 + dw * dw)


@njit(cache=True, nogil=True)
def admm_kernel(a, d, m, rtol, rho, max_iter, tol, tol_abs, stop_code, pos, status, iters,
                cost):
    """LN-1 (min ‖A u − b‖₁) by scaled ADMM on the splitting A u − w = b.

    u ← argmin_u ‖A u − w − b + y‖²           (the LS solve of Sec. V-A)
    w ← S_{1/ρ}(A u − b + y)                   (soft threshold)
    y ← y + A u − w − b
    stop_code 0 (Boyd et al. 2011, Sec. 3.3.1): ‖r‖ ≤ √n·tol_abs + tol·max(‖A u‖, ‖w‖, ‖b‖)
    and ‖s‖ ≤ √4·tol_abs + tol·‖ρ Aᵀ y‖ with r = A u − w − b, s = ρ Aᵀ(w − w_prev);
    stop_code 1 (the former rule): ‖r‖ ≤ tol·s0 and ‖w − w_prev‖ ≤ tol·s0,
    s0 = max(‖A u‖, ‖w‖, ‖b‖). All in the anchor-centred frame. Cost = ‖A u − b‖₁.
    """
    B, N = d.shape
    wv = np.zeros(N)
    yv = np.zeros(N)
    bv = np.zeros(N)
    thr = 1.0 / rho
    for i in range(B):
        ok, fr = _prepare(a, d, m, d, False, rtol, pos, status, iters, cost, i)
        if not ok:
            continue
        ws, cx, cy, cz = fr[1], fr[2], fr[3], fr[4]
        okc, l00, l10, l11, l20, l21, l22 = _factor(pos, status, iters, cost, i, fr[5], fr[6],
                                                    fr[7], fr[8], fr[9], fr[10])
        if not okc:
            continue
        # b, ‖b‖², and the first u-update with w = y = 0 (the LS solution): g = Σ q b, Σ b
        bnorm2 = g0 = g1 = g2 = sv = 0.0
        for n in range(N):
            wv[n] = 0.0
            yv[n] = 0.0
            bv[n] = 0.0
            if m[i, n]:
                qx, qy, qz = _centred(a, i, n, cx, cy, cz)
                bn = _rhs(d, i, n, qx, qy, qz)
                bv[n] = bn
                bnorm2 += bn * bn
                g0 += qx * bn
                g1 += qy * bn
                g2 += qz * bn
                sv += bn
        st = MAX_ITER
        k = 0
        rx = ry = rz = t = 0.0
        while k < max_iter:
            k += 1
            rx, ry, rz = _ls_step(l00, l10, l11, l20, l21, l22, g0, g1, g2)
            t = sv / ws
            # one pass: w-, y-updates, residual norms, and the sums of the next u-update
            g0 = g1 = g2 = sv = au2 = w2 = pr2 = dw2 = 0.0
            sx = sy = sz = ss = yx = yy = yz = ys = 0.0
            nu = 0
            for n in range(N):
                if m[i, n]:
                    qx, qy, qz = _centred(a, i, n, cx, cy, cz)
                    au = _fit(qx, qy, qz, rx, ry, rz, t)
                    wn, dw, yn, au2, w2, pr2, dw2 = _admm_link(bv, wv, yv, n, au, thr, au2, w2,
                                                               pr2, dw2)
                    sx += qx * dw
                    sy += qy * dw
                    sz += qz * dw
                    ss += dw
                    yx += qx * yn
                    yy += qy * yn
                    yz += qz * yn
                    ys += yn
                    nu += 1
                    vn = bv[n] + wn - yn
                    g0 += qx * vn
                    g1 += qy * vn
                    g2 += qz * vn
                    sv += vn
            eps = tol * math.sqrt(max(au2, w2, bnorm2))
            if stop_code == 1:
                if math.sqrt(pr2) <= eps and math.sqrt(dw2) <= eps:
                    st = OK
                    break
            else:
                # A row in the centred frame: [−2q, 1]; s = ρ Aᵀ Δw, dual scale ρ Aᵀ y
                s_n = rho * math.sqrt(4.0 * (sx * sx + sy * sy + sz * sz) + ss * ss)
                y_n = rho * math.sqrt(4.0 * (yx * yx + yy * yy + yz * yz) + ys * ys)
                if (math.sqrt(pr2) <= math.sqrt(nu) * tol_abs + eps
                        and s_n <= 2.0 * tol_abs + tol * y_n):
                    st = OK
                    break
        c = 0.0
        for n in range(N):
            if m[i, n]:
                qx, qy, qz = _centred(a, i, n, cx, cy, cz)
                c += abs(_fit(qx, qy, qz, rx, ry, rz, t) - bv[n])
        px = cx + rx
        py = cy + ry
        pz = cz + rz
        if not _finite3(px, py, pz):
            _fail(pos, status, iters, cost, i, NON_FINITE)
            continue
        pos[i, 0], pos[i, 1], pos[i, 2] = px, py, pz
        status[i], iters[i], cost[i] = st, k, c


# ------------------------------------------------------------------------------------------
# GD on f(p) = Σ |‖p°_n − p‖ − d°_n|
# ------------------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _l1_cost_grad(a, d, m, i, px, py, pz):
    """f(p) = Σ |‖p − p°_n‖ − d°_n| (eq:optimize) and its (sub)gradient, one pass."""
    N = d.shape[1]
    f = gx = gy = gz = 0.0
    for n in range(N):
        if m[i, n]:
            dx, dy, dz, rr = _offset(a, i, n, px, py, pz)
            res = rr - d[i, n]
            f += abs(res)
            if rr > 0.0 and res != 0.0:
                s = (1.0 if res > 0.0 else -1.0) / rr
                gx += s * dx
                gy += s * dy
                gz += s * dz
    return f, gx, gy, gz


@njit(cache=True, nogil=True)
def gd_kernel(a, d, m, x0, has_x0, rtol, alpha0, beta, max_iter, tol, reject_increase,
              pos, status, iters, cost):
    """Normalised gradient descent of Sec. V-A on eq:optimize.

    p ← p + α g/‖g‖ with g = −∇f; when f increases (overshoot) α ← β α and, if
    ``reject_increase``, the step is undone. Stops (OK) when an accepted step lowers f by
    less than ``tol`` (m), when α < ``tol`` (m), or at a zero gradient.
    """
    for i in range(d.shape[0]):
        if has_x0:
            _gd_trial(a, d, m, rtol, alpha0, beta, max_iter, tol, reject_increase, pos,
                      status, iters, cost, i, True, x0[i, 0], x0[i, 1], x0[i, 2])
        else:
            _gd_trial(a, d, m, rtol, alpha0, beta, max_iter, tol, reject_increase, pos,
                      status, iters, cost, i, False, 0.0, 0.0, 0.0)


@njit(cache=True, inline="always")
def _gd_trial(a, d, m, rtol, alpha0, beta, max_iter, tol, reject_increase, pos, status,
              iters, cost, i, has_start, sx, sy, sz):
    """One trial of :func:`gd_kernel` (and of :func:`gd_chain_kernel`), started from
    ``(sx, sy, sz)`` where ``has_start`` (else the frame's start); the result written to
    row ``i``. Returns its status, or -1 where nothing usable was written."""
    ok, fr = _prepare(a, d, m, d, False, rtol, pos, status, iters, cost, i)
    if not ok:
        return -1
    if has_start:
        px, py, pz = sx, sy, sz
    else:
        px, py, pz = fr[2], fr[3], fr[4]
    f, gx, gy, gz = _l1_cost_grad(a, d, m, i, px, py, pz)
    alpha = alpha0
    st = MAX_ITER
    k = 0
    gn = -1.0
    while k < max_iter:
        if gn < 0.0:       # after a rejected step p and g are unchanged, and so is ‖g‖
            gn = math.sqrt(gx * gx + gy * gy + gz * gz)
        if gn == 0.0:
            st = OK
            break
        k += 1
        s = alpha / gn
        cx = px - s * gx
        cy = py - s * gy
        cz = pz - s * gz
        fc, hx, hy, hz = _l1_cost_grad(a, d, m, i, cx, cy, cz)
        if fc < f:
            dec = f - fc
            px, py, pz, f, gx, gy, gz = cx, cy, cz, fc, hx, hy, hz
            gn = -1.0
            if dec < tol:
                st = OK
                break
        else:
            alpha *= beta
            if not reject_increase:
                px, py, pz, f, gx, gy, gz = cx, cy, cz, fc, hx, hy, hz
                gn = -1.0
            if alpha < tol:
                st = OK
                break
    if not (_finite3(px, py, pz) and math.isfinite(f)):
        _fail(pos, status, iters, cost, i, NON_FINITE)
        return -1
    pos[i, 0], pos[i, 1], pos[i, 2] = px, py, pz
    status[i], iters[i], cost[i] = st, k, f
    return st


# ------------------------------------------------------------------------------------------
# Gauss-Newton / Levenberg-Marquardt: the one weighted core (estimator, detectors, real data)
# ------------------------------------------------------------------------------------------
class Damping(NamedTuple):
    """How :func:`gn_core` damps and accepts its steps (a record passed to the kernels).

    ``line_search`` False: Levenberg–Marquardt, δ = −(M + μ I)⁻¹ g with μ = λ·damp_scale,
    λ ← λ/``lambda_down`` after a step that lowers F, λ ← λ·``lambda_up`` after one that does
    not (undone); ``second_order``: M is the exact Hessian of F/2 (else the Gauss–Newton
    matrix Σ w u uᵀ). ``line_search`` True (the λ fields and ``second_order`` unused): the
    Gauss–Newton matrix with a fixed tiny damping 1e-9 tr H + 1e-12 and a backtracking line
    search over the step fractions 1, ½, …, 1/16 (the first that does not raise F is taken;
    none: the iteration stops), see :func:`_line_search`.
    """

    second_order: bool
    lambda0: float
    lambda_up: float
    lambda_down: float
    line_search: bool


class Prior(NamedTuple):
    """A Gaussian prior on the position: F gains Σ_k prec[i, k] (p_k − mean[i, k])².

    ``mean`` and ``prec`` are (B, 3) (an axis with precision 0 has no prior and its mean is
    not read); ``active`` False: no prior, the arrays are not read. A known height h with
    std σ_h: mean (·, ·, h), prec (0, 0, 1/σ_h²); a previous fix p′ with std σ: mean p′,
    prec 1/σ² on every axis.
    """

    mean: np.ndarray
    prec: np.ndarray
    active: bool


#: floor on the anchor distance in the line-search rule's Jacobian (m)
DIST_EPS_M = 1e-9

#: the prior of a problem that has none (arrays never read)
NO_PRIOR = Prior(np.zeros((1, 3)), np.zeros((1, 3)), False)


@njit(cache=True, inline="always")
def _prior_term(prior, i, k, p):
    """prec_k (p_k − mean_k) and prec_k of axis ``k`` of trial ``i`` (0, 0 without a prior)."""
    q = prior.prec[i, k]
    if q > 0.0:
        return q * (p - prior.mean[i, k]), q
    return 0.0, 0.0


@njit(cache=True, inline="always")
def _prior_cost(prior, i, px, py, pz):
    """Σ_k prec_k (p_k − mean_k)² of trial ``i``."""
    f = 0.0
    for k, p in ((0, px), (1, py), (2, pz)):
        e, q = _prior_term(prior, i, k, p)
        if q > 0.0:
            f += e * (p - prior.mean[i, k])
    return f


@njit(cache=True, inline="always")
def _l2_system(a, d, m, w, has_w, i, px, py, pz, second_order, prior):
    """One pass: F = Σ w r² (+ prior), g = Σ w r u (+ prior) and the curvature matrix M.

    r = ρ − d°_n, ρ = ‖p − p°_n‖, u = (p − p°_n)/ρ, κ = r/ρ. Gauss–Newton:
    M = Σ w u uᵀ. ``second_order``: the exact Hessian of F/2,
    M = Σ w (1 − κ) u uᵀ + c I with c = Σ w κ (returned separately). A :class:`Prior` adds
    its precision to the diagonal of M.
    """
    N = d.shape[1]
    H = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    f = g0 = g1 = g2 = c = 0.0
    for n in range(N):
        if m[i, n]:
            wn = _weight(w, has_w, i, n)
            dx, dy, dz, rr = _offset(a, i, n, px, py, pz)
            res = rr - d[i, n]
            wr = wn * res
            f += wr * res
            # an estimate exactly on an anchor contributes no direction (u = 0)
            inv = 1.0 / rr if rr > 0.0 else 0.0
            ux = dx * inv
            uy = dy * inv
            uz = dz * inv
            g0 += wr * ux
            g1 += wr * uy
            g2 += wr * uz
            k = wr * inv if second_order else 0.0
            c += k
            H = _add_outer(H, wn - k, ux, uy, uz)
    if not prior.active:
        return f, H[0] + c, H[1], H[2], H[3] + c, H[4], H[5] + c, g0, g1, g2
    f += _prior_cost(prior, i, px, py, pz)
    h00, h11, h22, g0, g1, g2 = _prior_system(prior, i, px, py, pz, H[0] + c, H[3] + c,
                                              H[5] + c, g0, g1, g2)
    return f, h00, H[1], H[2], h11, H[4], h22, g0, g1, g2


@njit(cache=True, inline="always")
def _l2_cost(a, d, m, w, has_w, i, px, py, pz, prior):
    """F = Σ w (‖p − p°_n‖ − d°_n)² (+ prior) only (one light pass)."""
    N = d.shape[1]
    f = 0.0
    for n in range(N):
        if m[i, n]:
            wn = _weight(w, has_w, i, n)
            res = _offset(a, i, n, px, py, pz)[3] - d[i, n]
            f += wn * res * res
    if prior.active:
        f += _prior_cost(prior, i, px, py, pz)
    return f


@njit(cache=True, inline="always")
def _damp_up(lam, lambda_up):
    """λ after a rejected step (or a matrix that is not positive definite)."""
    return lam * lambda_up if lam > 0.0 else 1e-12


@njit(cache=True, inline="always")
def _prior_system(prior, i, px, py, pz, h00, h11, h22, g0, g1, g2):
    """The :class:`Prior`'s precision added to the diagonal of M, its gradient to g."""
    e0, q0 = _prior_term(prior, i, 0, px)
    e1, q1 = _prior_term(prior, i, 1, py)
    e2, q2 = _prior_term(prior, i, 2, pz)
    return h00 + q0, h11 + q1, h22 + q2, g0 + e0, g1 + e1, g2 + e2


@njit(cache=True, inline="always")
def _gn_system(a, d, m, w, has_w, i, px, py, pz, prior):
    """The line-search rule's linearisation: H = Σ w j jᵀ and g = Σ w r j (+ prior), with
    the distance floored at :data:`DIST_EPS_M` (ρ = max(‖p − p°_n‖, floor), r = ρ − d°_n,
    j = (p − p°_n)/ρ): the arithmetic of the detectors' fit, kept operation for operation."""
    N = d.shape[1]
    H = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    g0 = g1 = g2 = 0.0
    for n in range(N):
        if m[i, n]:
            wn = _weight(w, has_w, i, n)
            dx, dy, dz, rr = _offset(a, i, n, px, py, pz)
            dist = max(rr, DIST_EPS_M)
            r = dist - d[i, n]
            jx = dx / dist
            jy = dy / dist
            jz = dz / dist
            H = _add_outer(H, wn, jx, jy, jz)
            g0 += wn * jx * r
            g1 += wn * jy * r
            g2 += wn * jz * r
    if not prior.active:
        return H[0], H[1], H[2], H[3], H[4], H[5], g0, g1, g2
    h00, h11, h22, g0, g1, g2 = _prior_system(prior, i, px, py, pz, H[0], H[3], H[5],
                                              g0, g1, g2)
    return h00, H[1], H[2], h11, H[4], h22, g0, g1, g2


@njit(cache=True, inline="always")
def _adjugate_step(m00, m01, m02, m11, m12, m22, g0, g1, g2):
    """s = −(M + δI)⁻¹ g of the symmetric 3x3 M (upper triangle), δ = 1e-9 tr M + 1e-12,
    solved by the adjugate (the line-search rule's solve)."""
    damp = 1e-9 * (m00 + m11 + m22) + 1e-12
    m00 += damp
    m11 += damp
    m22 += damp
    A = m11 * m22 - m12 * m12
    Bc = -(m01 * m22 - m12 * m02)
    C = m01 * m12 - m11 * m02
    E = m00 * m22 - m02 * m02
    F = -(m00 * m12 - m01 * m02)
    I_ = m00 * m11 - m01 * m01
    det = m00 * A + m01 * Bc + m02 * C
    return (-(A * g0 + Bc * g1 + C * g2) / det, -(Bc * g0 + E * g1 + F * g2) / det,
            -(C * g0 + F * g1 + I_ * g2) / det)


@njit(cache=True, inline="always")
def _line_search(a, d, m, w, has_w, i, px, py, pz, max_iter, thr, prior):
    """Gauss–Newton with a backtracking line search (``Damping.line_search``).

    Each iteration: s = −(H + δI)⁻¹ g (:func:`_gn_system`, :func:`_adjugate_step`), then the
    first of p + s, p + s/2, …, p + s/16 whose F does not exceed the current F; none: stop
    (OK). Stops (OK) after a step of length ≤ ``thr``.
    """
    f = _l2_cost(a, d, m, w, has_w, i, px, py, pz, prior)
    st = MAX_ITER
    k = 0
    while k < max_iter:
        k += 1
        h00, h01, h02, h11, h12, h22, g0, g1, g2 = _gn_system(a, d, m, w, has_w, i, px, py,
                                                              pz, prior)
        s0, s1, s2 = _adjugate_step(h00, h01, h02, h11, h12, h22, g0, g1, g2)
        acc = False
        qx, qy, qz = px, py, pz
        t = 1.0
        for _ in range(5):   # fractions 1, 1/2, 1/4, 1/8, 1/16
            qx = px + t * s0
            qy = py + t * s1
            qz = pz + t * s2
            fc = _l2_cost(a, d, m, w, has_w, i, qx, qy, qz, prior)
            if fc <= f:
                acc = True
                f = fc
                break
            t *= 0.5
        if not acc:
            st = OK
            break
        step = math.sqrt((qx - px) ** 2 + (qy - py) ** 2 + (qz - pz) ** 2)
        px, py, pz = qx, qy, qz
        if not step > thr:
            st = OK
            break
    return px, py, pz, f, st, k


@njit(cache=True)
def gn_core(a, d, m, w, has_w, i, px, py, pz, max_iter, thr, damp_scale, damping, prior):
    """The weighted Gauss–Newton / Levenberg–Marquardt core: iterations from (px, py, pz).

    Minimises F(p) = Σ w_n (‖p − p°_n‖ − d°_n)² (+ the :class:`Prior`) over the links of
    trial ``i`` where ``m`` is True, with the step rule of ``damping`` (a :class:`Damping`);
    at most ``max_iter`` iterations. Returns p, F, status (OK / MAX_ITER) and the
    iterations.

    * Levenberg–Marquardt (``line_search`` False): δ = −(M + μ I)⁻¹ g by Cholesky,
      μ = λ·``damp_scale`` (tr(Σ w u uᵀ)/3 = Σ w/3 makes it rotation invariant), M the exact
      Hessian of F/2 (``second_order``) or Σ w u uᵀ (:func:`_l2_system`). Stops (OK) after
      taking a step ≤ ``thr``, without the cost test (at that scale the change of F is at
      rounding level, so comparing costs would decide by rounding noise). A matrix that is
      not positive definite (possible for the exact Hessian far from the optimum) is handled
      like a rejected step (λ ← λ·λ_up) until the damping makes it so.
    * Line search (``line_search`` True): :func:`_line_search` (``damp_scale`` unused).
    """
    if damping.line_search:
        return _line_search(a, d, m, w, has_w, i, px, py, pz, max_iter, thr, prior)
    so = damping.second_order
    f, h00, h01, h02, h11, h12, h22, g0, g1, g2 = _l2_system(a, d, m, w, has_w, i,
                                                            px, py, pz, so, prior)
    lam = damping.lambda0
    st = MAX_ITER
    k = 0
    while k < max_iter:
        k += 1
        mu = lam * damp_scale
        okc, l00, l10, l11, l20, l21, l22 = _chol3(h00 + mu, h01, h02, h11 + mu, h12,
                                                   h22 + mu)
        if not okc:
            lam = _damp_up(lam, damping.lambda_up)
            if lam > 1e30:
                break
            continue
        s0, s1, s2 = _chol3_solve(l00, l10, l11, l20, l21, l22, g0, g1, g2)
        step = math.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
        qx = px - s0
        qy = py - s1
        qz = pz - s2
        if step <= thr:
            px, py, pz = qx, qy, qz
            f = _l2_cost(a, d, m, w, has_w, i, px, py, pz, prior)
            st = OK
            break
        nsys = _l2_system(a, d, m, w, has_w, i, qx, qy, qz, so, prior)
        if nsys[0] < f:
            px, py, pz = qx, qy, qz
            f, h00, h01, h02, h11, h12, h22, g0, g1, g2 = nsys
            lam /= damping.lambda_down
        else:
            lam = _damp_up(lam, damping.lambda_up)
    return px, py, pz, f, st, k


@njit(cache=True, nogil=True)
def gn_kernel(a, d, m, w, has_w, x0, has_x0, rtol, max_iter, tol, damping, prior, pos,
              status, iters, cost):
    """Damped Gauss–Newton / Newton on F(p) = Σ w_n (‖p − p°_n‖ − d°_n)², w_n = 1/σ_n².

    The estimator :func:`~trustloc.estimators.gn`: the core :func:`gn_core` in LM mode with
    μ = λ Σw/3 (= λ tr(H)/3, rotation invariant damping) and M the exact Hessian of F/2
    (``damping.second_order``) or the Gauss–Newton matrix H = Σ w u uᵀ. Stops (OK) after
    taking a step ‖δ‖ ≤ tol·L, L the RMS anchor distance from the centroid. Start: ``x0``
    if given, else the unweighted LS solution (computed in the pass that builds the scatter
    matrix); fallback: if that start is not finite or the iteration ends at ``max_iter``, a
    second run from the anchor centroid, keeping the run with the lower F. ``prior`` is
    :data:`NO_PRIOR` (the estimator has none; a real one would not be sliced by the
    threaded runner).
    """
    for i in range(d.shape[0]):
        if has_x0:
            _gn_trial(a, d, m, w, has_w, rtol, max_iter, tol, damping, prior, pos, status,
                      iters, cost, i, True, x0[i, 0], x0[i, 1], x0[i, 2])
        else:
            _gn_trial(a, d, m, w, has_w, rtol, max_iter, tol, damping, prior, pos, status,
                      iters, cost, i, False, 0.0, 0.0, 0.0)


@njit(cache=True, inline="always")
def _gn_trial(a, d, m, w, has_w, rtol, max_iter, tol, damping, prior, pos, status, iters,
              cost, i, has_start, sx, sy, sz):
    """One trial of :func:`gn_kernel` (and of :func:`gn_chain_kernel`): validation, the
    geometry test, the start (``(sx, sy, sz)`` where ``has_start``, else the LS start with
    the centroid fallback) and the core; the result written to row ``i``. True when the
    row has a result (whatever its status)."""
    # pass 1: validation (weights included), plain centroid and Σ w (damping scale)
    cnt, wsum, cx, cy, cz = _centroid(a, d, m, w, has_w, False, i)
    if not _enough(pos, status, iters, cost, i, cnt):
        return False
    ws = float(cnt)
    damp = wsum / 3.0
    # pass 2: unweighted scatter matrix and LS right-hand side (the LS start)
    sxx, sxy, sxz, syy, syz, szz, b0, b1, b2, _, _ = _ls_sums(a, d, m, w, False, i,
                                                             cx, cy, cz)
    if not _full_rank(pos, status, iters, cost, i, rtol, sxx, sxy, sxz, syy, syz, szz):
        return False
    okc, l00, l10, l11, l20, l21, l22 = _factor(pos, status, iters, cost, i, sxx, sxy,
                                                sxz, syy, syz, szz)
    if not okc:
        return False
    thr = tol * math.sqrt((sxx + syy + szz) / ws)
    if has_start:
        px, py, pz = sx, sy, sz
    else:
        rx, ry, rz = _ls_step(l00, l10, l11, l20, l21, l22, b0, b1, b2)
        px = cx + rx
        py = cy + ry
        pz = cz + rz
        if not _finite3(px, py, pz):
            px, py, pz = cx, cy, cz
    px, py, pz, f, st, k = gn_core(a, d, m, w, has_w, i, px, py, pz, max_iter, thr, damp,
                                  damping, prior)
    if st != OK and not has_start:
        qx, qy, qz, f2, st2, k2 = gn_core(a, d, m, w, has_w, i, cx, cy, cz, max_iter, thr,
                                         damp, damping, prior)
        k += k2
        if f2 < f or not math.isfinite(f):
            px, py, pz, f, st = qx, qy, qz, f2, st2
    if not (_finite3(px, py, pz) and math.isfinite(f)):
        _fail(pos, status, iters, cost, i, NON_FINITE)
        return False
    pos[i, 0], pos[i, 1], pos[i, 2] = px, py, pz
    status[i], iters[i], cost[i] = st, k, f
    return True


@njit(cache=True, nogil=True)
def fit_kernel(a, d, m, w, x, max_iter, thr, damping, prior, cost, status, iters):
    """The core :func:`gn_core` from ``x`` (B, 3), updated in place: the weighted fit of
    :func:`trustloc.estimators.fit.gauss_newton_fit` (no geometry test, no restart; a row
    whose start is not finite keeps it, with NaN cost and status NON_FINITE)."""
    for i in range(d.shape[0]):
        if not _finite3(x[i, 0], x[i, 1], x[i, 2]):
            cost[i], status[i], iters[i] = np.nan, NON_FINITE, 0
            continue
        ws = 0.0
        for n in range(d.shape[1]):
            if m[i, n]:
                ws += w[i, n]
        if prior.active:
            ws += prior.prec[i, 0] + prior.prec[i, 1] + prior.prec[i, 2]
        px, py, pz, f, st, k = gn_core(a, d, m, w, True, i, x[i, 0], x[i, 1], x[i, 2],
                                      max_iter, thr, ws / 3.0, damping, prior)
        x[i, 0], x[i, 1], x[i, 2] = px, py, pz
        cost[i], status[i], iters[i] = f, st, k


@njit(cache=True, nogil=True)
def gn_chain_kernel(a, d, m, w, has_w, rtol, max_iter, tol, damping, prior, pos, status,
                    iters, cost):
    """:func:`gn_kernel` on the trials in order, each started from the last usable
    (OK / MAX_ITER) estimate before it; the first (and every trial before a usable one)
    from the LS start with the centroid fallback: ``Localizer("gn")`` fed one trial per
    step, without a Python call per step. The loop body is :func:`gn_kernel`'s with that
    start (the same helpers and core, so each trial's result is that of
    :func:`gn_kernel` on the trial alone with that ``x0``)."""
    have = False
    sx = sy = sz = 0.0
    for i in range(d.shape[0]):
        if _gn_trial(a, d, m, w, has_w, rtol, max_iter, tol, damping, prior, pos, status,
                     iters, cost, i, have, sx, sy, sz):
            sx, sy, sz = pos[i, 0], pos[i, 1], pos[i, 2]
            have = True


@njit(cache=True, nogil=True)
def gd_chain_kernel(a, d, m, x0, has_x0, rtol, alpha0, beta, max_iter, tol, reject_increase,
                    pos, status, iters, cost):
    """:func:`gd_kernel` on the trials in order, each started from the last usable
    (OK / MAX_ITER) estimate before it; a trial before any usable one starts from its row of
    ``x0`` (where ``has_x0``) or the kernel's own start: ``Localizer("gd")`` fed one trial
    per step. Each trial is :func:`gd_kernel`'s on that row (the same arithmetic, without a
slice of the arrays per trial)."""
    have = False
    sx = sy = sz = 0.0
    for i in range(d.shape[0]):
        if have:
            st = _gd_trial(a, d, m, rtol, alpha0, beta, max_iter, tol, reject_increase, pos,
                           status, iters, cost, i, True, sx, sy, sz)
        elif has_x0:
            st = _gd_trial(a, d, m, rtol, alpha0, beta, max_iter, tol, reject_increase, pos,
                           status, iters, cost, i, True, x0[i, 0], x0[i, 1], x0[i, 2])
        else:
            st = _gd_trial(a, d, m, rtol, alpha0, beta, max_iter, tol, reject_increase, pos,
                           status, iters, cost, i, False, 0.0, 0.0, 0.0)
        if st == OK or st == MAX_ITER:
            sx, sy, sz = pos[i, 0], pos[i, 1], pos[i, 2]
            have = True
