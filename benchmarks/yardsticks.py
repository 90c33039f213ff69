"""Hand-fused reference kernels: the "machine limit" yardsticks of ``trustloc bench``.

They live with the benchmarks, not in the library, and import nothing from it: ``trustloc
bench`` loads this file from the checkout's ``benchmarks/`` folder (or the folder named by
``TRUSTLOC_BENCHMARKS``; see :func:`trustloc.bench._timing.yardsticks`) and reports the
yardstick rows as unavailable where it is absent (an installed package without a checkout).

Each kernel does the arithmetic of one estimator in a single compiled loop over trials and
anchors, with nothing else: no input checks, no masks (every one of the ``N`` anchor slots
is used), no status codes, no geometry test, no cost evaluation that the algorithm does not
need, 3x3 systems solved by the explicit adjugate. They are what a specialist would write by
hand for one fixed problem shape, so ``library time / fused time`` measures the price of the
library's generality (validation, masks, statuses, damping, restarts).

All kernels run serially (``parallel=False``) like the library kernels, so a ratio compares
one thread with one thread; :func:`gn_fused_parallel` is the all-cores yardstick (a numba
``prange`` over trials) for the library's multi-threaded calls. Shapes: ``a`` (B, N, 3)
anchor positions p°_n (m), ``d`` (B, N) ranges d°_n (m), ``pos`` (B, 3) output positions
(m), ``iters`` (B,) iterations used.

Every kernel has a plain-NumPy reference (``*_numpy``, vectorised over trials, looping over
iterations only) written independently of the loop structure; ``tests/test_bench.py`` checks
each kernel against it.

The few arithmetic helpers below (the anchor offset, the centred anchor, the right-hand side
b'_n, the outer-product update, the link weight, ADMM's (A u)_n and its w-/y-update of a
link) are written as the library writes them, flop for flop, so that a ratio measures what
the library's generality costs and not a different order of the same few operations.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange


# ------------------------------------------------------------------------------------------
# the smallest arithmetic pieces (the library's flops, written here independently)
# ------------------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _weight(w, has_w, i, n):
    """w_n of link ``n`` of trial ``i``: 1 without weights (``w`` then not read)."""
    return w[i, n] if has_w else 1.0


@njit(cache=True, inline="always")
def _centred(a, i, n, cx, cy, cz):
    """q_n = p°_n − c."""
    return a[i, n, 0] - cx, a[i, n, 1] - cy, a[i, n, 2] - cz


@njit(cache=True, inline="always")
def _rhs(d, i, n, qx, qy, qz):
    """b'_n = d°_n² − ‖q_n‖²."""
    return d[i, n] * d[i, n] - (qx * qx + qy * qy + qz * qz)


@njit(cache=True, inline="always")
def _offset(a, i, n, px, py, pz):
    """p − p°_n and its length."""
    dx = px - a[i, n, 0]
    dy = py - a[i, n, 1]
    dz = pz - a[i, n, 2]
    return dx, dy, dz, math.sqrt(dx * dx + dy * dy + dz * dz)


@njit(cache=True, inline="always")
def _add_outer(s, wn, x, y, z):
    """s + w v vᵀ for the upper triangle s = (xx, xy, xz, yy, yz, zz)."""
    wx = wn * x
    wy = wn * y
    return (s[0] + wx * x, s[1] + wx * y, s[2] + wx * z, s[3] + wy * y, s[4] + wy * z,
            s[5] + wn * z * z)


@njit(cache=True, inline="always")
def _fit(qx, qy, qz, rx, ry, rz, t):
    """(A u)_n = −2 q_n·r + t in the centred frame."""
    return -2.0 * (qx * rx + qy * ry + qz * rz) + t


@njit(cache=True, inline="always")
def _admm_link(bv, wv, yv, n, au, thr, au2, w2, pr2, dw2):
    """ADMM's w- and y-updates of link ``n`` given (A u)_n, in place, and the residual sums."""
    v = au - bv[n] + yv[n]
    wn = v - thr if v > thr else (v + thr if v < -thr else 0.0)
    dw = wn - wv[n]
    wv[n] = wn
    pres = au - wn - bv[n]
    yn = yv[n] + pres
    yv[n] = yn
    return (wn, dw, yn, au2 + au * au, w2 + wn * wn, pr2 + pres * pres, dw2 + dw * dw)


# ------------------------------------------------------------------------------------------
# helpers
# ------------------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _solve3_sym(s00, s01, s02, s11, s12, s22, b0, b1, b2):
    """x = S⁻¹ b for a symmetric 3x3 S by the adjugate (Cramer's rule)."""
    c00 = s11 * s22 - s12 * s12
    c01 = s02 * s12 - s01 * s22
    c02 = s01 * s12 - s02 * s11
    c11 = s00 * s22 - s02 * s02
    c12 = s01 * s02 - s00 * s12
    c22 = s00 * s11 - s01 * s01
    inv = 1.0 / (s00 * c00 + s01 * c01 + s02 * c02)
    return ((c00 * b0 + c01 * b1 + c02 * b2) * inv,
            (c01 * b0 + c11 * b1 + c12 * b2) * inv,
            (c02 * b0 + c12 * b1 + c22 * b2) * inv)


@njit(cache=True, inline="always")
def _ls_sums(a, d, w, weighted, i):
    """Centroid, scatter matrix and right-hand side of the LS of Sec. V-A (two passes).

    Sec. V-A: u = (Aᵀ W A)⁻¹ Aᵀ W b with rows [−2 q_n, 1], b_n = d°_n² − ‖q_n‖²; in the
    (weighted) centroid frame, Σ w_n q_n = 0, the position part decouples:
    r = −½ S⁻¹ Σ w_n q_n b_n with S = Σ w_n q_n q_nᵀ. ``weighted`` False: all weights 1,
    ``w`` not read. Returns c, the six entries of S, the three of Σ w_n q_n b_n and Σ w_n.
    """
    N = d.shape[1]
    ws = cx = cy = cz = 0.0
    for n in range(N):
        wn = _weight(w, weighted, i, n)
        ws += wn
        cx += wn * a[i, n, 0]
        cy += wn * a[i, n, 1]
        cz += wn * a[i, n, 2]
    cx /= ws
    cy /= ws
    cz /= ws
    S = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    g0 = g1 = g2 = 0.0
    for n in range(N):
        wn = _weight(w, weighted, i, n)
        qx, qy, qz = _centred(a, i, n, cx, cy, cz)
        bn = wn * _rhs(d, i, n, qx, qy, qz)
        S = _add_outer(S, wn, qx, qy, qz)
        g0 += qx * bn
        g1 += qy * bn
        g2 += qz * bn
    return cx, cy, cz, S[0], S[1], S[2], S[3], S[4], S[5], g0, g1, g2, ws


@njit(cache=True, inline="always")
def _ls_start(a, d, w, weighted, i):
    """The LS position p = c + r of :func:`_ls_sums`: returns c, p and the weight sum."""
    cx, cy, cz, s00, s01, s02, s11, s12, s22, g0, g1, g2, ws = _ls_sums(a, d, w, weighted,
                                                                         i)
    x0, x1, x2 = _solve3_sym(s00, s01, s02, s11, s12, s22, g0, g1, g2)
    return cx, cy, cz, cx - 0.5 * x0, cy - 0.5 * x1, cz - 0.5 * x2, ws


# ------------------------------------------------------------------------------------------
# LS / WLS
# ------------------------------------------------------------------------------------------
@njit(cache=True)
def ls_fused(a, d, w, pos):
    """Closed-form weighted LS (Sec. V-A) for every trial; ``w`` (B, N) link weights."""
    for i in range(d.shape[0]):
        _, _, _, px, py, pz, _ = _ls_start(a, d, w, True, i)
        pos[i, 0] = px
        pos[i, 1] = py
        pos[i, 2] = pz


def ls_numpy(a, d, w):
    """NumPy reference of :func:`ls_fused`: the paper's 4x4 normal equations, solved."""
    # rows [−2 p°_n, 1], b_n = d°² − ‖p°_n‖², written for anchors shifted to the weighted
    # centroid c (an affine reparametrisation: same position, better conditioned 4x4 system)
    c = (w[..., None] * a).sum(1) / w.sum(1)[:, None]
    q = a - c[:, None, :]
    A = np.concatenate([-2.0 * q, np.ones(d.shape + (1,))], axis=-1)
    b = d ** 2 - (q ** 2).sum(-1)
    M = np.einsum("bn,bni,bnj->bij", w, A, A)
    u = np.linalg.solve(M, np.einsum("bn,bni,bn->bi", w, A, b)[..., None])[..., 0]
    return c + u[:, :3]


# ------------------------------------------------------------------------------------------
# Gauss-Newton ML with a fixed iteration count
# ------------------------------------------------------------------------------------------
@njit(cache=True)
def gn_fused(a, d, w, n_iter, pos):
    """Gauss–Newton on Σ w_n (‖p − p°_n‖ − d°_n)² from the unweighted LS start.

    Exactly ``n_iter`` undamped steps p ← p − H⁻¹ g, H = Σ w u uᵀ, g = Σ w r u, one pass over
    the anchors each (u the unit vector from anchor to p, r = ‖p − p°_n‖ − d°_n).
    """
    for i in range(d.shape[0]):
        _gn_trial(a, d, w, n_iter, pos, i)


@njit(cache=True, parallel=True)
def gn_fused_parallel(a, d, w, n_iter, pos):
    """:func:`gn_fused` on every core: the trial loop is a numba ``prange``.

    The all-cores yardstick (numba's own threading layer and thread count,
    ``numba.set_num_threads``); each trial is the same arithmetic as :func:`gn_fused`.
    """
    for i in prange(d.shape[0]):
        _gn_trial(a, d, w, n_iter, pos, i)


@njit(cache=True, inline="always")
def _gn_trial(a, d, w, n_iter, pos, i):
    """One trial of :func:`gn_fused` (inlined into the serial and the parallel loop)."""
    N = d.shape[1]
    _, _, _, px, py, pz, _ = _ls_start(a, d, w, False, i)   # unweighted LS start
    for _k in range(n_iter):
        h00 = h01 = h02 = h11 = h12 = h22 = g0 = g1 = g2 = 0.0
        for n in range(N):
            dx, dy, dz, rr = _offset(a, i, n, px, py, pz)
            inv = 1.0 / rr
            s = w[i, n] * inv * inv          # w u uᵀ = (w/r²) δ δᵀ
            h00 += s * dx * dx
            h01 += s * dx * dy
            h02 += s * dx * dz
            h11 += s * dy * dy
            h12 += s * dy * dz
            h22 += s * dz * dz
            wr = s * rr * (rr - d[i, n])     # w r u = (w r/‖δ‖) δ
            g0 += wr * dx
            g1 += wr * dy
            g2 += wr * dz
        s0, s1, s2 = _solve3_sym(h00, h01, h02, h11, h12, h22, g0, g1, g2)
        px -= s0
        py -= s1
        pz -= s2
    pos[i, 0] = px
    pos[i, 1] = py
    pos[i, 2] = pz


def gn_numpy(a, d, w, n_iter):
    """NumPy reference of :func:`gn_fused` (``np.linalg.solve`` on H δ = g)."""
    p = ls_numpy(a, d, np.ones_like(d))
    for _ in range(n_iter):
        diff = p[:, None, :] - a
        rr = np.linalg.norm(diff, axis=-1)
        u = diff / rr[..., None]
        H = np.einsum("bn,bni,bnj->bij", w, u, u)
        g = np.einsum("bn,bni->bi", w * (rr - d), u)
        p = p - np.linalg.solve(H, g[..., None])[..., 0]
    return p


# ------------------------------------------------------------------------------------------
# LN-1 by scaled ADMM (same splitting, start and stopping rule as trustloc.estimators.l1)
# ------------------------------------------------------------------------------------------
@njit(cache=True)
def admm_fused(a, d, rho, max_iter, tol, pos, iters):
    """min ‖A u − b‖₁ by scaled ADMM on A u − w = b, in the anchor-centred frame.

    u ← (AᵀA)⁻¹Aᵀ(b + w − y);  w ← S_{1/ρ}(A u − b + y);  y ← y + A u − w − b, from
    w = y = 0; stops when ‖A u − w − b‖ ≤ tol·s and ‖w − w_prev‖ ≤ tol·s with
    s = max(‖A u‖, ‖w‖, ‖b‖) (the rule of :mod:`trustloc.estimators.l1`).
    """
    B, N = d.shape
    bv = np.empty(N)
    wv = np.empty(N)
    yv = np.empty(N)
    thr = 1.0 / rho
    for i in range(B):
        cx, cy, cz, s00, s01, s02, s11, s12, s22, g0, g1, g2, _ = _ls_sums(a, d, d, False, i)
        sv = 0.0
        b2 = 0.0
        for n in range(N):
            qx, qy, qz = _centred(a, i, n, cx, cy, cz)
            bn = _rhs(d, i, n, qx, qy, qz)
            bv[n] = bn
            wv[n] = 0.0
            yv[n] = 0.0
            b2 += bn * bn
            sv += bn
        rx = ry = rz = 0.0
        k = 0
        while k < max_iter:
            k += 1
            x0, x1, x2 = _solve3_sym(s00, s01, s02, s11, s12, s22, g0, g1, g2)
            rx = -0.5 * x0
            ry = -0.5 * x1
            rz = -0.5 * x2
            t = sv / N
            g0 = g1 = g2 = sv = au2 = w2 = pr2 = dw2 = 0.0
            for n in range(N):
                qx, qy, qz = _centred(a, i, n, cx, cy, cz)
                au = _fit(qx, qy, qz, rx, ry, rz, t)
                wn, dw, yn, au2, w2, pr2, dw2 = _admm_link(bv, wv, yv, n, au, thr, au2, w2, pr2,
                                                           dw2)
                vn = bv[n] + wn - yn
                g0 += qx * vn
                g1 += qy * vn
                g2 += qz * vn
                sv += vn
            eps2 = tol * tol * max(au2, w2, b2)
            if pr2 <= eps2 and dw2 <= eps2:
                break
        pos[i, 0] = cx + rx
        pos[i, 1] = cy + ry
        pos[i, 2] = cz + rz
        iters[i] = k


def admm_numpy(a, d, rho, max_iter, tol):
    """NumPy reference of :func:`admm_fused` (4x4 normal equations, active-trial masks)."""
    B, N = d.shape
    c = a.mean(1)
    q = a - c[:, None, :]
    A = np.concatenate([-2.0 * q, np.ones((B, N, 1))], axis=-1)
    b = d ** 2 - (q ** 2).sum(-1)
    pinv = np.linalg.solve(np.einsum("bni,bnj->bij", A, A), np.transpose(A, (0, 2, 1)))
    w = np.zeros((B, N))
    y = np.zeros((B, N))
    u = np.zeros((B, 4))
    k = np.zeros(B, np.int64)
    active = np.ones(B, bool)
    for _ in range(max_iter):
        un = np.einsum("bij,bj->bi", pinv, b + w - y)
        au = np.einsum("bni,bi->bn", A, un)
        v = au - b + y
        wn = np.sign(v) * np.maximum(np.abs(v) - 1.0 / rho, 0.0)
        pres = au - wn - b
        yn = y + pres
        eps = tol * np.maximum.reduce([np.linalg.norm(au, axis=-1),
                                       np.linalg.norm(wn, axis=-1), np.linalg.norm(b, axis=-1)])
        conv = (np.linalg.norm(pres, axis=-1) <= eps) & (np.linalg.norm(wn - w, axis=-1) <= eps)
        u = np.where(active[:, None], un, u)
        w = np.where(active[:, None], wn, w)
        y = np.where(active[:, None], yn, y)
        k = k + active
        active &= ~conv
        if not active.any():
            break
    return c + u[:, :3], k


# ------------------------------------------------------------------------------------------
# normalised GD on f(p) = Σ |‖p°_n − p‖ − d°_n| (same rules as trustloc.estimators.gd)
# ------------------------------------------------------------------------------------------
@njit(cache=True)
def _l1_fg(a, d, i, px, py, pz):
    """f(p) = Σ |‖p − p°_n‖ − d°_n| (eq:optimize) and its sub-gradient, one pass."""
    N = d.shape[1]
    f = gx = gy = gz = 0.0
    for n in range(N):
        dx, dy, dz, rr = _offset(a, i, n, px, py, pz)
        res = rr - d[i, n]
        f += abs(res)
        if rr > 0.0 and res != 0.0:   # a branch is cheaper than sign(res)/rr here
            s = (1.0 if res > 0.0 else -1.0) / rr
            gx += s * dx
            gy += s * dy
            gz += s * dz
    return f, gx, gy, gz


@njit(cache=True)
def gd_fused(a, d, alpha0, beta, max_iter, tol, pos, iters):
    """Normalised GD from the anchor centroid: p ← p − α ∇f/‖∇f‖ (Sec. V-A).

    A step that does not lower f is undone and α ← β α; stops when an accepted step lowers f
    by less than ``tol`` (m), when α < ``tol`` or at a zero gradient.
    """
    B, N = d.shape
    for i in range(B):
        px = py = pz = 0.0
        for n in range(N):
            px += a[i, n, 0]
            py += a[i, n, 1]
            pz += a[i, n, 2]
        px /= N
        py /= N
        pz /= N
        f, gx, gy, gz = _l1_fg(a, d, i, px, py, pz)
        alpha = alpha0
        k = 0
        while k < max_iter:
            gn = math.sqrt(gx * gx + gy * gy + gz * gz)
            if gn == 0.0:
                break
            k += 1
            s = alpha / gn
            cx = px - s * gx
            cy = py - s * gy
            cz = pz - s * gz
            fc, hx, hy, hz = _l1_fg(a, d, i, cx, cy, cz)
            if fc < f:
                dec = f - fc
                px, py, pz, f, gx, gy, gz = cx, cy, cz, fc, hx, hy, hz
                if dec < tol:
                    break
            else:
                alpha *= beta
                if alpha < tol:
                    break
        pos[i, 0] = px
        pos[i, 1] = py
        pos[i, 2] = pz
        iters[i] = k


def gd_numpy(a, d, alpha0, beta, max_iter, tol):
    """NumPy reference of :func:`gd_fused` (vectorised over trials, active masks)."""
    def fg(p):
        diff = p[:, None, :] - a
        rr = np.linalg.norm(diff, axis=-1)
        res = rr - d
        return np.abs(res).sum(-1), np.einsum("bn,bnk->bk", np.sign(res) / rr, diff)

    B = d.shape[0]
    p = a.mean(1)
    f, g = fg(p)
    alpha = np.full(B, float(alpha0))
    k = np.zeros(B, np.int64)
    active = np.ones(B, bool)
    for _ in range(max_iter):
        gn = np.linalg.norm(g, axis=-1)
        active &= gn != 0
        if not active.any():
            break
        k = k + active
        cand = p - (alpha / np.where(gn > 0, gn, 1.0))[:, None] * g
        fc, gc = fg(cand)
        acc = active & (fc < f)
        rej = active & ~(fc < f)
        stop = (acc & (f - fc < tol)) | (rej & (alpha * beta < tol))
        alpha = np.where(rej, alpha * beta, alpha)
        p = np.where(acc[:, None], cand, p)
        f = np.where(acc, fc, f)
        g = np.where(acc[:, None], gc, g)
        active &= ~stop
    return p, k


# ------------------------------------------------------------------------------------------
# one MAGD time step (Sec. V-C, alg:MAGD, Steps 2-4), all links used, reputation 1
# ------------------------------------------------------------------------------------------
@njit(cache=True)
def magd_step_fused(a, d, mu, sig, pos, alpha, lsum, lcnt, vsum, vcnt, win, wcnt,
                    eps_min, beta1, beta2, momentum, tol, K, stable_ratio, rho_thr,
                    alpha_cap, v_floor, step_per_anchor, out_pos, out_alpha, out_iters,
                    out_cost):
    """One MAGD time step for targets that already have an estimate (t ≥ 1).

    The reading of :class:`trustloc.estimators.magd.MAGDParams` (``loss="mean_abs"``,
    ``carry_inner_rate=False``): D̄ the weighted mean absolute residual, step α̂ (α̂/n if
    ``step_per_anchor``) along −G/‖G‖ plus heavy-ball momentum, α̂ ← β1 α̂ when D̄ rises,
    stop when |D̄_k − D̄_{k−1}| < tol or after K steps; then Step 3 (stable loss:
    α ← max(α − β2, ε_min/n)), Step 4 (ρ over the window, α ← αρ if ρ > 1.3), then
    α ← min(α, ``alpha_cap``). The running sums (``lsum`` …, ``win``, ``wcnt``) are
    updated in place.
    """
    B, N = d.shape
    phi = win.shape[1]
    nf = float(N)
    div = nf if step_per_anchor else 1.0
    c = np.empty(N)
    for b in range(B):
        smax = 0.0
        for j in range(N):
            smax = max(smax, sig[b, j])
        for j in range(N):
            c[j] = smax / sig[b, j]                  # alg:MAGD line 3: w^f = max σ^f / σ^f
        px = pos[b, 0]
        py = pos[b, 1]
        pz = pos[b, 2]
        a_t = alpha[b]
        ah = a_t
        vx = vy = vz = 0.0
        d_prev = np.inf
        it = 0
        dk = 0.0
        for k in range(K + 1):
            dk = gx = gy = gz = 0.0
            for j in range(N):
                dx, dy, dz, dist = _offset(a, b, j, px, py, pz)
                e = dist - d[b, j] + mu[b, j]
                dk += c[j] * abs(e)
                f = c[j] * e / dist
                gx += f * dx
                gy += f * dy
                gz += f * dz
            dk /= nf
            if dk > d_prev:                          # Step 2: over-descended
                ah *= beta1
            if abs(dk - d_prev) < tol or k == K:
                break
            gn = math.sqrt(gx * gx + gy * gy + gz * gz)
            s = ah / div / gn
            vx = -s * gx + momentum * vx
            vy = -s * gy + momentum * vy
            vz = -s * gz + momentum * vz
            px += vx
            py += vy
            pz += vz
            d_prev = dk
            it += 1
        # Step 3: stable loss -> smaller rate
        vdx = px - pos[b, 0]
        vdy = py - pos[b, 1]
        vdz = pz - pos[b, 2]
        v_t = math.sqrt(vdx * vdx + vdy * vdy + vdz * vdz)
        lsum[b] += dk
        lcnt[b] += 1
        vsum[b] += v_t
        vcnt[b] += 1
        dmean = lsum[b] / lcnt[b]
        vmean = vsum[b] / vcnt[b]
        a_next = a_t
        if abs(dk - dmean) / dmean <= stable_ratio:
            a_next = max(a_next - beta2, eps_min / nf)
        # Step 4: speed-adapted increase over the window φ
        win[b, wcnt[b] % phi] = math.sqrt(dk / dmean * (vmean / max(v_t, v_floor)))
        wcnt[b] += 1
        m = min(wcnt[b], phi)
        rs = 0.0
        for j in range(m):
            rs += win[b, j]
        rho = rs / m
        if rho > rho_thr:
            a_next *= rho
        out_alpha[b] = min(a_next, alpha_cap)
        out_pos[b, 0] = px
        out_pos[b, 1] = py
        out_pos[b, 2] = pz
        out_iters[b] = it
        out_cost[b] = dk


def magd_step_numpy(a, d, mu, sig, pos, alpha, lsum, lcnt, vsum, vcnt, win, wcnt,
                    eps_min, beta1, beta2, momentum, tol, K, stable_ratio, rho_thr,
                    alpha_cap, v_floor, step_per_anchor):
    """NumPy reference of :func:`magd_step_fused`; returns new arrays, inputs untouched.

    Returns ``(pos, alpha, iters, cost, lsum, lcnt, vsum, vcnt, win, wcnt)``.
    """
    B, N = d.shape
    phi = win.shape[1]
    c = sig.max(1, keepdims=True) / sig
    p = pos.copy()
    ah = alpha.astype(float).copy()
    v = np.zeros((B, 3))
    d_prev = np.full(B, np.inf)
    it = np.zeros(B, np.int64)
    dk_out = np.zeros(B)
    active = np.ones(B, bool)
    for k in range(K + 1):
        diff = p[:, None, :] - a
        dist = np.linalg.norm(diff, axis=-1)
        e = dist - d + mu
        dk = (c * np.abs(e)).sum(1) / N
        G = np.einsum("bn,bnk->bk", c * e / dist, diff)
        dk_out = np.where(active, dk, dk_out)
        ah = np.where(active & (dk > d_prev), ah * beta1, ah)
        active &= ~((np.abs(dk - d_prev) < tol) | (k == K))
        if not active.any():
            break
        s = ah / (N if step_per_anchor else 1.0) / np.linalg.norm(G, axis=-1)
        v = np.where(active[:, None], -s[:, None] * G + momentum * v, v)
        p = np.where(active[:, None], p + v, p)
        d_prev = np.where(active, dk, d_prev)
        it = it + active
    v_t = np.linalg.norm(p - pos, axis=-1)
    lsum = lsum + dk_out
    lcnt = lcnt + 1
    vsum = vsum + v_t
    vcnt = vcnt + 1
    dmean = lsum / lcnt
    a_next = np.where(np.abs(dk_out - dmean) / dmean <= stable_ratio,
                      np.maximum(alpha - beta2, eps_min / N), alpha)
    win = win.copy()
    win[np.arange(B), wcnt % phi] = np.sqrt(dk_out / dmean * (vsum / vcnt)
                                            / np.maximum(v_t, v_floor))
    wcnt = wcnt + 1
    m = np.minimum(wcnt, phi)
    rho = np.where(np.arange(phi)[None, :] < m[:, None], win, 0.0).sum(1) / m
    a_next = np.minimum(np.where(rho > rho_thr, a_next * rho, a_next), alpha_cap)
    return p, a_next, it, dk_out, lsum, lcnt, vsum, vcnt, win, wcnt
