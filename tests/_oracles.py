"""Plain-NumPy oracles of the library's compiled kernels (test code, not the library).

Same arguments and outputs as the kernels (flattened ``(B, N, ...)`` arrays, outputs
written into ``pos, status, iters, cost``), vectorised over trials with NumPy and looping
over iterations only; a trial that has stopped is frozen by an ``active`` mask. They are
slower but written independently of the kernels' loop structure: the LS oracle solves the
paper's 4x4 normal equations (Aᵀ W A) u = Aᵀ W b instead of the decoupled 3x3 system, and
the rank test uses exact eigenvalues.

* ``ls/admm/gd/gn_reference`` — of ``trustloc.estimators._kernels.<name>_kernel``; run the
  library's estimators on them with :func:`oracle_kernels` (the library's own argument
  checks and result assembly, the oracle in place of the kernel).
* :func:`gauss_newton_fit_oracle` — of ``estimators.fit.gauss_newton_fit`` (line search).
* :func:`magd_step_reference` — of ``estimators.magd._step_kernel``;
  :func:`oracle_kernels` swaps it in too.
* :func:`hypotheses_oracle` — of the RANSAC hypothesis kernel (``detectors.robust``).

They were ``backend="numpy"`` of the public functions until that switch was deprecated.
"""

from __future__ import annotations

import contextlib

import numpy as np
import pytest

from trustloc.estimators import _kernels, magd
from trustloc.estimators._kernels import DEGENERATE, MAX_ITER, NON_FINITE, OK, TOO_FEW

_MAX_ITER, _NON_FINITE, _OK, _TOO_FEW = MAX_ITER, NON_FINITE, OK, TOO_FEW


@contextlib.contextmanager
def oracle_kernels():
    """Within the block, the estimators and trackers run on the NumPy oracles."""
    with pytest.MonkeyPatch.context() as mp:
        for name in ("ls", "admm", "gd", "gn"):
            mp.setattr(_kernels, f"{name}_kernel", globals()[f"{name}_reference"])
        mp.setattr(magd, "_step_kernel", _magd_step_oracle_kernel)
        yield


def _magd_step_oracle_kernel(lo, hi, state, links, sc, out, est):
    """:func:`magd_step_reference` with the kernel's calling convention (rows lo..hi-1)."""
    st, e_pos, e_status, e_iter, e_cost = magd_step_reference(*state, *links, *sc)
    for o, v in zip(out, st):
        o[lo:hi] = v[lo:hi]
    for o, v in zip(est, (e_pos, e_status, e_iter, e_cost)):
        o[lo:hi] = v[lo:hi]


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


def gn_reference(a, d, m, w, has_w, x0, has_x0, rtol, max_iter, tol, damping, prior, pos,
                 status, iters, cost):
    """Damped (Gauss-)Newton ML (same damping, start, fallback and stopping as the kernel)."""
    assert not prior.active and not damping.line_search
    lambda0, lambda_up, lambda_down = damping.lambda0, damping.lambda_up, damping.lambda_down
    second_order = damping.second_order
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


def magd_step_reference(pos, prev, alpha, lsum, lcnt, vsum, vcnt, lastl, win, wcnt, tt, init,
                    anchors, ranges, valid, rep, mu, sig,
                    mode, loss_code, grad_code, step_per_anchor, carry,
                    eps_max, eps_min, beta_in, beta2, momentum, tol, max_iter,
                    stable_ratio, rho_thr, alpha_max, v_floor, min_anchors, alpha_fixed,
                    init_code):
    """Plain-NumPy oracle of ``magd._step_kernel`` (vectorised over the batch).

    Returns ``(state_arrays (12-tuple), e_pos, e_status, e_iter, e_cost)``.
    """
    B, N = ranges.shape
    phi = win.shape[1]
    n = valid.sum(axis=1)
    nf = n.astype(float)
    ok = n >= min_anchors
    sig_v = np.where(valid, sig, 0.0)
    smax = sig_v.max(axis=1) if N else np.zeros(B)
    with np.errstate(divide="ignore", invalid="ignore"):
        c = np.where(valid, smax[:, None] / np.where(valid, sig, 1.0) * rep, 0.0)
    nsafe = np.where(ok, nf, 1.0)
    # start point
    finite0 = np.all(np.isfinite(pos), axis=1)
    cen = np.zeros((B, 3))
    for j in range(N):
        cen = cen + np.where(valid[:, j, None], anchors[:, j, :], 0.0)
    cen = cen / nsafe[:, None]
    if init_code != 0:
        key = np.where(valid, ranges if init_code == 2 else 0.0, np.inf)
        jb = np.argmin(key, axis=1) if N else np.zeros(B, dtype=np.int64)
        cen = anchors[np.arange(B), jb]
    p = np.where((init | finite0)[:, None], pos, cen)
    if mode == 1:
        a_t = np.full(B, float(alpha_fixed))
    else:
        a_t = np.where(init, alpha, np.maximum(eps_max / nsafe, eps_min))
    div = nsafe if step_per_anchor else np.ones(B)
    ah = a_t.copy()
    v = np.zeros((B, 3))
    d_prev = np.full(B, np.inf)
    conv = np.zeros(B, dtype=bool)
    active = ok.copy()
    it = np.zeros(B, dtype=np.int64)
    dk_final = np.zeros(B)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        for k in range(max_iter + 1):
            dk = np.zeros(B)
            g = np.zeros((B, 3))
            for j in range(N):
                cj = c[:, j]
                use = cj > 0.0
                d = p - anchors[:, j, :]
                dist = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2])
                e = dist - ranges[:, j] + mu[:, j]
                if loss_code == 0:
                    term = cj * np.abs(e)
                elif loss_code == 1:
                    term = cj * e
                else:
                    term = cj * e * e
                dk = np.where(use, dk + term, dk)
                if grad_code == 0:
                    f = cj * e / dist
                else:
                    f = np.where(e > 0.0, cj / dist, np.where(e < 0.0, -cj / dist, 0.0))
                gu = use & (dist > 0.0)
                g = np.where(gu[:, None], g + f[:, None] * d, g)
            dk = dk / nsafe
            dk_final = np.where(active, dk, dk_final)
            ah = np.where(active & (dk > d_prev), ah * beta_in, ah)
            c_tol = active & (np.abs(dk - d_prev) < tol)
            conv |= c_tol
            active &= ~c_tol
            if k == max_iter:
                break
            gn = np.sqrt(g[:, 0] * g[:, 0] + g[:, 1] * g[:, 1] + g[:, 2] * g[:, 2])
            bad_g = active & ~(gn > 0.0)
            conv |= bad_g & (gn == 0.0)
            active &= ~bad_g
            s = ah / div / gn
            v_new = -s[:, None] * g + momentum * v
            v = np.where(active[:, None], v_new, v)
            p = np.where(active[:, None], p + v, p)
            d_prev = np.where(active, dk, d_prev)
            it = it + active
            if not active.any():
                break
    finite = np.all(np.isfinite(p), axis=1) & np.isfinite(dk_final)
    commit = ok & finite
    e_pos = np.where(commit[:, None], p, np.nan)
    e_status = np.where(~ok, _TOO_FEW, np.where(~finite, _NON_FINITE, np.where(
        conv, _OK, _MAX_ITER))).astype(np.int8)
    e_iter = np.where(ok, it, 0)
    e_cost = np.where(commit, dk_final, np.nan)
    # commit
    a_next = ah if carry else a_t
    o_lsum, o_lcnt, o_vsum, o_vcnt = lsum.copy(), lcnt.copy(), vsum.copy(), vcnt.copy()
    o_win, o_wcnt = win.copy(), wcnt.copy()
    if mode == 0:
        upd = commit & init
        vd = p - pos
        v_t = np.sqrt(vd[:, 0] * vd[:, 0] + vd[:, 1] * vd[:, 1] + vd[:, 2] * vd[:, 2])
        ls = lsum + dk_final
        lc = lcnt + 1
        vs = vsum + v_t
        vc = vcnt + 1
        with np.errstate(invalid="ignore", divide="ignore"):
            dmean = ls / lc
            vmean = vs / vc
            den = np.abs(dmean) if loss_code == 1 else dmean
            pos_den = den > 0.0
            rel = np.where(pos_den, np.abs(dk_final - dmean) / den, 0.0)
            r_d = dk_final / dmean
            if loss_code == 1:
                r_d = np.abs(r_d)
            r_d = np.where(pos_den, r_d, 1.0)
            a3 = np.where(rel <= stable_ratio, np.maximum(a_next - beta2, eps_min / nsafe),
                          a_next)
            term = np.sqrt(r_d * (vmean / np.maximum(v_t, v_floor)))
        slot = wcnt % phi
        w_new = win.copy()
        w_new[np.arange(B), slot] = term
        wc = wcnt + 1
        m = np.minimum(wc, phi)
        rs = np.zeros(B)
        for j in range(phi):
            rs = np.where(j < m, rs + w_new[:, j], rs)
        rho = rs / m
        a4 = np.where(rho > rho_thr, a3 * rho, a3)
        cap = alpha_max if alpha_max > 0.0 else np.maximum(eps_max / nsafe, eps_min)
        a4 = np.minimum(a4, cap)
        a_next = np.where(upd, a4, a_next)
        o_lsum = np.where(upd, ls, lsum)
        o_lcnt = np.where(upd, lc, lcnt)
        o_vsum = np.where(upd, vs, vsum)
        o_vcnt = np.where(upd, vc, vcnt)
        o_win = np.where(upd[:, None], w_new, win)
        o_wcnt = np.where(upd, wc, wcnt)
    o_alpha = np.where(commit, a_next, alpha)
    o_lastl = np.where(commit, dk_final, lastl)
    o_prev = np.where((commit & init)[:, None], pos, prev)
    o_pos = np.where(commit[:, None], p, pos)
    o_tt = np.where(commit, tt + 1, tt)
    o_init = init | commit
    state = (o_pos, o_prev, o_alpha, o_lsum, o_lcnt, o_vsum, o_vcnt, o_lastl, o_win, o_wcnt,
             o_tt, o_init)
    return state, e_pos, e_status, e_iter, e_cost


# ------------------------------------------------------------------------------------------
# the weighted fit of estimators.fit.gauss_newton_fit (line-search damping, no prior)
# ------------------------------------------------------------------------------------------
DIST_EPS_M = 1e-9
BACKTRACK = (1.0, 0.5, 0.25, 0.125, 0.0625)


def _normal_equations(w, jac, r):
    """``(JᵀWJ, JᵀWr)`` for batched ``w (..., N)``, ``jac (..., N, 3)``, ``r (..., N)``."""
    wj = jac * w[..., None]
    hess = np.matmul(np.swapaxes(wj, -1, -2), jac)
    grad = np.matmul(np.swapaxes(wj, -1, -2), r[..., None])[..., 0]
    return hess, grad


def _cost(p, anchor_pos_m, rho_m, w):
    diff = p[..., None, :] - anchor_pos_m
    r = np.sqrt(np.sum(diff * diff, -1)) - rho_m
    return np.sum(w * r * r, -1)


def gauss_newton_fit_oracle(anchor_pos_m, rho_m, weight, x0_m, *, n_iter=10, tol_m=1e-7):
    """Plain-NumPy oracle of ``gauss_newton_fit(damping="line_search")``: the same iteration
    (Gauss–Newton matrix, damping 1e-9 tr H + 1e-12, step fractions 1 … 1/16, stop at a step
    ≤ ``tol_m`` or when no fraction lowers the cost), vectorised over the moving rows."""
    x0 = np.asarray(x0_m, dtype=np.float64)
    shape = np.broadcast_shapes(x0.shape[:-1], np.shape(rho_m)[:-1])
    N = np.shape(rho_m)[-1]
    a = np.broadcast_to(anchor_pos_m, shape + (N, 3)).reshape(-1, N, 3).astype(float)
    rho = np.broadcast_to(rho_m, shape + (N,)).reshape(-1, N).astype(float)
    w = np.broadcast_to(np.asarray(weight, dtype=float), shape + (N,)).reshape(-1, N)
    x = np.broadcast_to(x0, shape + (3,)).reshape(-1, 3).copy()
    cost = np.full(x.shape[0], np.nan)
    act = np.flatnonzero(np.all(np.isfinite(x), -1))
    if act.size:
        cost[act] = _cost(x[act], a[act], rho[act], w[act])
    eye = np.eye(3)
    for _ in range(n_iter):
        if act.size == 0:
            break
        xa, aa, ra, wa = x[act], a[act], rho[act], w[act]
        diff = xa[:, None, :] - aa
        dist = np.maximum(np.sqrt(np.sum(diff * diff, -1)), DIST_EPS_M)
        jac = diff / dist[..., None]
        hess, grad = _normal_equations(wa, jac, dist - ra)
        damp = 1e-9 * np.trace(hess, axis1=-2, axis2=-1) + 1e-12
        step = -np.linalg.solve(hess + damp[:, None, None] * eye, grad[..., None])[..., 0]
        c_old = cost[act]
        new_x = xa.copy()
        new_c = c_old.copy()
        pending = np.ones(act.size, dtype=bool)
        for t in BACKTRACK:
            rows = np.flatnonzero(pending)
            if rows.size == 0:
                break
            cand = xa[rows] + t * step[rows]
            cc = _cost(cand, aa[rows], ra[rows], wa[rows])
            take = cc <= c_old[rows]
            new_x[rows[take]] = cand[take]
            new_c[rows[take]] = cc[take]
            pending[rows[take]] = False
        moved = ~pending
        step_len = np.where(moved, np.linalg.norm(new_x - xa, axis=-1), 0.0)
        x[act] = new_x
        cost[act] = new_c
        act = act[moved & (step_len > tol_m)]
    return x.reshape(shape + (3,)), cost.reshape(shape)


# ------------------------------------------------------------------------------------------
# the RANSAC hypotheses of detectors.robust
# ------------------------------------------------------------------------------------------
_PIVOT_RTOL = 1e-9


def _solve3(m, v):
    """Batched 3x3 solve by the adjugate (the same arithmetic as the numba kernel)."""
    a, b, c = m[..., 0, 0], m[..., 0, 1], m[..., 0, 2]
    d, e, f = m[..., 1, 0], m[..., 1, 1], m[..., 1, 2]
    g, h, i = m[..., 2, 0], m[..., 2, 1], m[..., 2, 2]
    A, B_, C = e * i - f * h, -(d * i - f * g), d * h - e * g
    D, E, F = -(b * i - c * h), a * i - c * g, -(a * h - b * g)
    G, H, I_ = b * f - c * e, -(a * f - c * d), a * e - b * d
    det = a * A + b * B_ + c * C
    x0 = (A * v[..., 0] + D * v[..., 1] + G * v[..., 2]) / det
    x1 = (B_ * v[..., 0] + E * v[..., 1] + H * v[..., 2]) / det
    x2 = (C * v[..., 0] + F * v[..., 1] + I_ * v[..., 2]) / det
    return np.stack([x0, x1, x2], -1)


def hypotheses_oracle(a, rho, sig, mask, idx, inlier_z, n_hyp_iter, mode):
    """Plain-NumPy oracle of the RANSAC hypothesis kernel (``detectors.robust._hypotheses_nb``).

    For every target ``b`` and subset ``k``: solve the 4 lifted range equations of
    ``idx[b, k]`` exactly (Gaussian elimination with partial pivoting on anchors centred on
    their mean; degenerate if a pivot is below ``1e-9`` times the largest entry), refine by
    ``n_hyp_iter`` weighted Gauss-Newton steps on the 4 links (halving a step up to 4 times
    until the cost does not increase), and score the hypothesis on every used link:
    ``mode=0`` MSAC ``Σ min(z², t²)``, ``mode=1`` LTS (sum of the ``⌈(N_used+4)/2⌉``
    smallest ``z²``). Returns the best hypothesis per target.

    Parameters
    ----------
    a : (B, N, 3), rho : (B, N), sig : (B, N), mask : (B, N) bool
    idx : (B, K, 4) int slot indices
    inlier_z : float, n_hyp_iter : int, mode : int

    Returns
    -------
    best_x : (B, 3) (NaN where no hypothesis was valid)
    best_score : (B,) (+inf where no hypothesis was valid)
    """
    B = mask.shape[0]
    bi = np.arange(B)[:, None, None]
    a_s = a[bi, idx]                      # (B, K, 4, 3)
    rho_s = rho[bi, idx]
    w_s = 1.0 / sig[bi, idx] ** 2
    c = a_s.mean(-2)
    ac = a_s - c[..., None, :]
    h = np.concatenate([-2.0 * ac, np.ones(ac.shape[:-1] + (1,)),
                        (rho_s ** 2 - np.sum(ac * ac, -1))[..., None]], -1)  # (B,K,4,5)
    tol = _PIVOT_RTOL * np.max(np.abs(h[..., :4]), axis=(-2, -1))
    good = np.ones(h.shape[:2], dtype=bool)
    kk = np.arange(h.shape[1])[None, :]
    bb = np.arange(B)[:, None]
    for col in range(4):
        piv = col + np.argmax(np.abs(h[..., col:, col]), axis=-1)       # (B, K)
        row_c = h[bb, kk, col].copy()
        row_p = h[bb, kk, piv].copy()
        h[bb, kk, col] = row_p
        h[bb, kk, piv] = row_c
        pv = h[..., col, col]
        good &= np.abs(pv) > tol
        pv_safe = np.where(good, pv, 1.0)
        for r in range(col + 1, 4):
            fac = h[..., r, col] / pv_safe
            h[..., r, :] -= fac[..., None] * h[..., col, :]
    sol = np.zeros(h.shape[:2] + (4,))
    for r in range(3, -1, -1):
        acc = h[..., r, 4].copy()
        for j in range(r + 1, 4):
            acc -= h[..., r, j] * sol[..., j]
        sol[..., r] = acc / np.where(good, h[..., r, r], 1.0)
    x = sol[..., :3] + c

    def cost4(p):
        r = np.sqrt(np.sum((p[..., None, :] - a_s) ** 2, -1)) - rho_s
        return np.sum(w_s * r * r, -1)

    live = good.copy()
    for _ in range(n_hyp_iter):
        diff = x[..., None, :] - a_s
        dist = np.maximum(np.sqrt(np.sum(diff * diff, -1)), DIST_EPS_M)
        r = dist - rho_s
        jac = diff / dist[..., None]
        hm = np.einsum("...n,...ni,...nj->...ij", w_s, jac, jac)
        g = np.einsum("...n,...ni,...n->...i", w_s, jac, r)
        damp = 1e-9 * (hm[..., 0, 0] + hm[..., 1, 1] + hm[..., 2, 2]) + 1e-12
        hm = hm + damp[..., None, None] * np.eye(3)
        step = -_solve3(hm, g)
        c0 = cost4(x)
        acc = np.zeros(live.shape, dtype=bool)
        newx = x.copy()
        for t in BACKTRACK:
            cand = x + t * step
            take = live & ~acc & (cost4(cand) <= c0)
            newx = np.where(take[..., None], cand, newx)
            acc |= take
        x = newx
        live &= acc
    good &= np.all(np.isfinite(x), -1)
    z = (np.sqrt(np.sum((np.nan_to_num(x)[..., None, :] - a[:, None]) ** 2, -1))
         - rho[:, None]) / sig[:, None]
    z2 = z * z
    m3 = mask[:, None, :]
    if mode == 0:
        sc = np.sum(np.where(m3, np.minimum(z2, inlier_z ** 2), 0.0), -1)
    else:
        n_used = mask.sum(-1)
        hh = np.clip(np.ceil((n_used + 4) / 2).astype(np.int64), 1, np.maximum(n_used, 1))
        srt = np.sort(np.where(m3, z2, np.inf), axis=-1)
        cs = np.cumsum(np.where(np.isfinite(srt), srt, 0.0), axis=-1)
        sc = np.take_along_axis(cs, (hh - 1)[:, None, None], axis=-1)[..., 0]
    sc = np.where(good, sc, np.inf)
    kb = np.argmin(sc, axis=-1)
    best = sc[np.arange(B), kb]
    bx = np.where(np.isfinite(best)[:, None], x[np.arange(B), kb], np.nan)
    return bx, best
