"""Plain-NumPy references of the compiled kernels in :mod:`._kernels`.

Same arguments and outputs as the kernels (flattened ``(B, N, ...)`` arrays, outputs
written into ``pos, status, iters, cost``), vectorised over trials with NumPy and looping
over iterations only; a trial that has stopped is frozen by an ``active`` mask. They are
slower but written independently of the kernels' loop structure: the LS reference solves
the paper's 4x4 normal equations (Aᵀ W A) u = Aᵀ W b instead of the decoupled 3x3 system,
and the rank test uses exact eigenvalues. Used by the tests and by ``backend="numpy"``.
"""

from __future__ import annotations

import numpy as np

from ._kernels import DEGENERATE, MAX_ITER, NON_FINITE, OK, TOO_FEW


def _weights(m, w, has_w):
    return np.where(m, w if has_w else 1.0, 0.0)


def _frame(a, m, w, has_w):
    W = _weights(m, w, has_w)
    ws = W.sum(-1)
    c = np.einsum("bn,bnk->bk", W, np.where(m[..., None], a, 0.0)) / np.where(
        ws > 0, ws, 1.0)[:, None]
    q = np.where(m[..., None], a - c[:, None, :], 0.0)
    S = np.einsum("bn,bni,bnj->bij", W, q, q)
    return W, ws, c, q, S


def _geometry(m, S, rtol):
    """Status array (OK / TOO_FEW / DEGENERATE) from exact eigenvalues of S."""
    cnt = m.sum(-1)
    lam = np.linalg.eigvalsh(S)
    tr = np.trace(S, axis1=1, axis2=2)
    deg = ~(lam[:, 0] > rtol ** 2 * np.where(tr > 0, tr, np.inf))
    st = np.where(cnt < 4, TOO_FEW, np.where(deg, DEGENERATE, OK)).astype(np.int8)
    return st


def _write(pos, status, iters, cost, p, st, k, c):
    bad = (st == TOO_FEW) | (st == DEGENERATE)
    nonfin = ~bad & ~(np.isfinite(p).all(-1) & np.isfinite(c))
    st = np.where(nonfin, NON_FINITE, st).astype(np.int8)
    failed = bad | nonfin
    pos[...] = np.where(failed[:, None], np.nan, p)
    status[...] = st
    iters[...] = np.where(failed, 0, k)
    cost[...] = np.where(failed, np.nan, c)


def _solve_S(S, g, good):
    Ssafe = np.where(good[:, None, None], S, np.eye(3))
    return np.linalg.solve(Ssafe, g[..., None])[..., 0]


def ls_reference(a, d, m, w, has_w, rtol, pos, status, iters, cost):
    """(Aᵀ W A)⁻¹ Aᵀ W b of Sec. V-A on the centred, scaled 4x4 system."""
    W, ws, c, q, S = _frame(a, m, w, has_w)
    st = _geometry(m, S, rtol)
    good = st == OK
    L = np.sqrt(np.trace(S, axis1=1, axis2=2) / np.where(ws > 0, ws, 1.0))
    L = np.where(good & (L > 0), L, 1.0)
    qs = q / L[:, None, None]
    A = np.concatenate([-2.0 * qs, np.ones(m.shape + (1,))], axis=-1)   # rows [−2q/L, 1]
    b = np.where(m, (d ** 2 - (q ** 2).sum(-1)) / L[:, None] ** 2, 0.0)
    N4 = np.einsum("bn,bni,bnj->bij", W, A, A)
    N4 = np.where(good[:, None, None], N4, np.eye(4))
    u = np.linalg.solve(N4, np.einsum("bn,bni,bn->bi", W, A, b)[..., None])[..., 0]
    r = u[:, :3] * L[:, None]
    res = (np.einsum("bni,bi->bn", A, u) - b) * L[:, None] ** 2
    cst = (W * res ** 2).sum(-1)
    _write(pos, status, iters, cost, c + r, st, np.zeros(len(st), np.int64), cst)


def admm_reference(a, d, m, rtol, rho, max_iter, tol, tol_abs, stop_code, pos, status, iters,
                   cost):
    """LN-1 by scaled ADMM (same splitting and stopping rules as the kernel)."""
    _, ws, c, q, S = _frame(a, m, d, False)
    st = _geometry(m, S, rtol)
    good = st == OK
    cnt = np.where(ws > 0, ws, 1.0)
    b = np.where(m, d ** 2 - (q ** 2).sum(-1), 0.0)
    bnorm = np.sqrt((b ** 2).sum(-1))
    wv = np.zeros_like(b)
    yv = np.zeros_like(b)
    B = len(st)
    r = np.zeros((B, 3))
    t = np.zeros(B)
    k = np.zeros(B, np.int64)
    done = np.zeros(B, bool)
    active = good.copy()
    thr = 1.0 / rho
    for _ in range(max_iter):
        if not active.any():
            break
        v = np.where(m, b + wv - yv, 0.0)
        rn = -0.5 * _solve_S(S, np.einsum("bnk,bn->bk", q, v), good)
        tn = v.sum(-1) / cnt
        au = np.where(m, -2.0 * np.einsum("bnk,bk->bn", q, rn) + tn[:, None], 0.0)
        vv = au - b + yv
        wn = np.where(m, np.sign(vv) * np.maximum(np.abs(vv) - thr, 0.0), 0.0)
        dw = wn - wv
        pres = np.where(m, au - wn - b, 0.0)
        yn = yv + pres
        eps = tol * np.maximum(np.maximum(np.sqrt((au ** 2).sum(-1)),
                                          np.sqrt((wn ** 2).sum(-1))), bnorm)
        pr = np.sqrt((pres ** 2).sum(-1))
        if stop_code == 1:
            conv = (pr <= eps) & (np.sqrt((dw ** 2).sum(-1)) <= eps)
        else:
            def at(v):   # ρ Aᵀ v with the centred rows [−2q, 1]
                g = np.einsum("bnk,bn->bk", q, np.where(m, v, 0.0))
                return rho * np.sqrt(4.0 * (g ** 2).sum(-1) + np.where(m, v, 0.0).sum(-1) ** 2)
            nu = m.sum(-1)
            conv = (pr <= np.sqrt(nu) * tol_abs + eps) & \
                (at(dw) <= 2.0 * tol_abs + tol * at(yn))
        A1 = active[:, None]
        r = np.where(A1, rn, r)
        t = np.where(active, tn, t)
        wv = np.where(A1, wn, wv)
        yv = np.where(A1, yn, yv)
        k = k + active
        done |= active & conv
        active &= ~conv
    au = -2.0 * np.einsum("bnk,bk->bn", q, r) + t[:, None]
    cst = np.where(m, np.abs(au - b), 0.0).sum(-1)
    fin = np.where(done, OK, MAX_ITER)
    _write(pos, status, iters, cost, c + r, np.where(good, fin, st), k, cst)


def _l1_cost_grad(a, d, m, p):
    diff = p[:, None, :] - a
    rr = np.sqrt((diff ** 2).sum(-1))
    res = rr - d
    f = np.where(m, np.abs(res), 0.0).sum(-1)
    s = np.where(m & (rr > 0) & (res != 0), np.sign(res) / np.where(rr > 0, rr, 1.0), 0.0)
    g = np.einsum("bn,bnk->bk", s, np.where(m[..., None], diff, 0.0))
    return f, g


def gd_reference(a, d, m, x0, has_x0, rtol, alpha0, beta, max_iter, tol, reject_increase,
                 pos, status, iters, cost):
    """Normalised GD with step shrinking on overshoot (same rules as the kernel)."""
    _, _, c, _, S = _frame(a, m, d, False)
    st = _geometry(m, S, rtol)
    good = st == OK
    p = np.array(x0 if has_x0 else c, dtype=float)
    B = len(st)
    f, g = _l1_cost_grad(a, d, m, p)
    alpha = np.full(B, float(alpha0))
    k = np.zeros(B, np.int64)
    done = np.zeros(B, bool)
    active = good.copy()
    for _ in range(max_iter):
        gn = np.sqrt((g ** 2).sum(-1))
        zero = active & (gn == 0)
        done |= zero
        active &= ~zero
        if not active.any():
            break
        k = k + active
        cand = p - (alpha / np.where(gn > 0, gn, 1.0))[:, None] * g
        fc, gc = _l1_cost_grad(a, d, m, cand)
        better = fc < f
        acc = active & better
        stop_acc = acc & ((f - fc) < tol)
        rej = active & ~better
        alpha = np.where(rej, alpha * beta, alpha)
        move = acc | (rej & (not reject_increase))
        p = np.where(move[:, None], cand, p)
        f = np.where(move, fc, f)
        g = np.where(move[:, None], gc, g)
        stop = stop_acc | (rej & (alpha < tol))
        done |= stop
        active &= ~stop
    fin = np.where(done, OK, MAX_ITER)
    _write(pos, status, iters, cost, p, np.where(good, fin, st), k, f)


def _l2_system(a, d, m, w, has_w, p, second_order):
    """F, curvature matrix M and gradient g (see the kernel's _l2_system)."""
    W = _weights(m, w, has_w)
    diff = p[:, None, :] - a
    rr = np.sqrt((diff ** 2).sum(-1))
    res = np.where(m, rr - d, 0.0)
    f = (W * res ** 2).sum(-1)
    pos = m & (rr > 0)
    u = np.where(pos[..., None], diff / np.where(rr > 0, rr, 1.0)[..., None], 0.0)
    g = np.einsum("bn,bni->bi", W * res, u)
    H = np.einsum("bn,bni,bnj->bij", W, u, u)
    if second_order:
        kappa = np.where(pos, W * res / np.where(rr > 0, rr, 1.0), 0.0)     # w r/ρ
        # exact Hessian of F/2: Σ w u uᵀ + Σ w (r/ρ)(I − u uᵀ)
        H = H + kappa.sum(-1)[:, None, None] * np.eye(3) \
            - np.einsum("bn,bni,bnj->bij", kappa, u, u)
    return f, H, g


def _posdef(M):
    try:
        np.linalg.cholesky(M)
        return True
    except np.linalg.LinAlgError:
        return False


def _lm_reference(a, d, m, w, has_w, p, active, thr, damp, max_iter, lambda0, lambda_up,
                  lambda_down, second_order):
    """Damped (Gauss-)Newton from p for the ``active`` trials: returns p, F, done, k."""
    B = len(p)
    f, H, g = _l2_system(a, d, m, w, has_w, p, second_order)
    lam = np.full(B, float(lambda0))
    k = np.zeros(B, np.int64)
    done = np.zeros(B, bool)
    active = active.copy()
    eye = np.eye(3)
    for _ in range(max_iter):
        if not active.any():
            break
        k = k + active
        M = H + (lam * damp)[:, None, None] * eye
        pd = np.array([bool(a_) and _posdef(Mi) for a_, Mi in zip(active, M)], dtype=bool)
        M = np.where((active & pd)[:, None, None], M, eye)
        s = np.linalg.solve(M, g[..., None])[..., 0]
        step = np.sqrt((s ** 2).sum(-1))
        cand = p - s
        fc, Hc, gc = _l2_system(a, d, m, w, has_w, cand, second_order)
        ok = active & pd
        small = step <= thr
        acc = ok & ((fc < f) | small)
        rej = ok & ~acc
        p = np.where(acc[:, None], cand, p)
        f = np.where(acc, fc, f)
        H = np.where(acc[:, None, None], Hc, H)
        g = np.where(acc[:, None], gc, g)
        stop = ok & small
        lam = np.where(acc, lam / lambda_down, lam)
        up = np.where(lam > 0, lam * lambda_up, 1e-12)
        lam = np.where(rej | (active & ~pd), up, lam)
        done |= stop
        active &= ~stop
        active &= ~(lam > 1e30)
    return p, f, done, k


def gn_reference(a, d, m, w, has_w, x0, has_x0, rtol, max_iter, tol, lambda0, lambda_up,
                 lambda_down, second_order, pos, status, iters, cost):
    """Damped (Gauss-)Newton ML (same damping, start, fallback and stopping as the kernel)."""
    _, ws, c, q, S = _frame(a, m, d, False)
    st = _geometry(m, S, rtol)
    good = st == OK
    spread = np.sqrt(np.trace(S, axis1=1, axis2=2) / np.where(ws > 0, ws, 1.0))
    thr = tol * spread
    damp = _weights(m, w, has_w).sum(-1) / 3.0
    args = (damp, max_iter, lambda0, lambda_up, lambda_down, second_order)
    if has_x0:
        p0 = np.array(x0, dtype=float)
    else:
        b = np.where(m, d ** 2 - (q ** 2).sum(-1), 0.0)
        p0 = c - 0.5 * _solve_S(S, np.einsum("bnk,bn->bk", q, b), good)
        p0 = np.where(np.isfinite(p0).all(-1)[:, None], p0, c)
    p, f, done, k = _lm_reference(a, d, m, w, has_w, p0, good, thr, *args)
    if not has_x0:
        retry = good & ~done
        p2, f2, done2, k2 = _lm_reference(a, d, m, w, has_w, c, retry, thr, *args)
        k = k + np.where(retry, k2, 0)
        take = retry & ((f2 < f) | ~np.isfinite(f))
        p = np.where(take[:, None], p2, p)
        f = np.where(take, f2, f)
        done = np.where(take, done2, done)
    fin = np.where(done, OK, MAX_ITER)
    _write(pos, status, iters, cost, p, np.where(good, fin, st), k, f)
