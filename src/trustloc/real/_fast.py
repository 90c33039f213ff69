"""Compiled loops of :func:`trustloc.real.pipeline.localize_log` (issue 19, item 8: speed).

A real log is long (8,400 ranges for a 4-minute Hanyang case, millions for a day of
flights), and a Python call per range or per epoch dominated ``localize``. Here the loops
run in numba, with the arithmetic of the per-range and per-epoch code they replace, so the
results are the same (to rounding where a library routine differs, e.g. ``erf``):

* :func:`jump_gate` — the range-jump outlier gate of ``localize_log``;
* :class:`TrackRun` — the per-range tracker of ``method="ekf"``/``"ekf-h"``
  (:class:`~trustloc.real.tracker.AsyncTracker` and its
  :class:`~trustloc.real.tracker.BiasRangeEKF`): predict, gate, Huber clip, update, the
  restart test, the window fix of a (re)start (:func:`~trustloc.real.tracker.window_fix`:
  the library's LS kernel or the height LS, then its one Gauss–Newton core), the epoch grid,
  and, optionally, the TAD detector (:class:`~trustloc.detectors.tad.TADDetector`,
  ``alg:TDAD``) per range with the pipeline's keep-a-fix policy;
* :func:`height_epochs` — the epoch solvers with a height prior (``ls-h``, ``gn-h``) and,
  optionally, TAD per epoch with the keep-a-fix policy of
  :class:`~trustloc.real.pipeline.KeepFix`; Gauss–Newton is the library's one core
  (:func:`trustloc.estimators._kernels.gn_core`, as in
  :func:`~trustloc.real.solvers.gn_height`);
* :func:`epoch_tad_epochs` — ``ls``, ``wls``, ``l1`` and ``gn`` with TAD per epoch and the
  keep-a-fix policy, one loop over the estimators' own kernels (``ls_kernel``,
  ``admm_kernel``, ``gn_kernel`` of :mod:`trustloc.estimators._kernels`);
* :func:`magd_tad_epochs` — ``magd`` with TAD per epoch and the keep-a-fix policy (MAGD's
  step is the tracker's own, :func:`trustloc.estimators.magd._track`, its state carried
  from epoch to epoch).

The per-range and per-epoch Python loops remain in :mod:`trustloc.real.pipeline` for
detectors other than TAD (a detector is a Python object); the tests compare both paths
(``tests/test_real_fast.py``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .. import _numba_cache  # noqa: F401  (first: kernels cached by content)
from ..estimators._kernels import Prior, _finite3, admm_kernel, gn_core, gn_kernel, ls_kernel
from ..estimators.ls import LSParams
from ..estimators.magd import _put, _track
from .tracker import _innov, _predict, _update

__all__ = ["jump_gate", "TrackRun", "height_epochs", "epoch_tad_epochs", "magd_tad_epochs",
           "tad_arrays", "epochs_latest", "gather_epochs", "window_fix"]

_SQRT1_2 = 0.7071067811865476


# ------------------------------------------------------------------------------------------
# the range-jump gate
# ------------------------------------------------------------------------------------------
@njit(cache=True)
def _jump_gate_kernel(aidx, r, t, use_t, gate_m, gate_max, speed, n_anchors, keep):
    prev = np.zeros(n_anchors)
    has_prev = np.zeros(n_anchors, np.bool_)
    last_t = np.zeros(n_anchors)
    has_t = np.zeros(n_anchors, np.bool_)
    run = np.zeros(n_anchors, np.int64)
    for i in range(r.size):
        if not keep[i]:
            continue
        a = aidx[i]
        gate = gate_m
        if use_t and has_t[a]:
            g2 = speed * (t[i] - last_t[a])
            if g2 > gate:
                gate = g2
        if has_prev[a] and abs(r[i] - prev[a]) > gate:
            run[a] += 1
            if run[a] < gate_max:
                keep[i] = False
                continue
        run[a] = 0
        prev[a] = r[i]
        has_prev[a] = True
        if use_t:
            last_t[a] = t[i]
            has_t[a] = True


def jump_gate(anchor_idx, r, cfg, t=None) -> np.ndarray:
    """Keep-mask of the range-jump gate (the rule of
    :func:`trustloc.real.pipeline._jump_gate`, compiled)."""
    r = np.ascontiguousarray(r, dtype=np.float64)
    keep = np.isfinite(r)
    if cfg.jump_gate_m is None:
        return keep
    a = np.ascontiguousarray(anchor_idx, dtype=np.int64)
    n = int(a.max()) + 1 if a.size else 0
    tt = np.zeros(1) if t is None else np.ascontiguousarray(t, dtype=np.float64)
    _jump_gate_kernel(a, r, tt, t is not None, float(cfg.jump_gate_m), int(cfg.jump_gate_max),
                      float(cfg.jump_speed_mps), n, keep)
    return keep


# ------------------------------------------------------------------------------------------
# TAD (alg:TDAD) on one link, as trustloc.detectors.tad does it for a (1, 1) batch
# ------------------------------------------------------------------------------------------
#: positions in the float parameter vector of :func:`tad_arrays`
_T_REWARD, _T_PENALTY, _T_FORGET, _T_THRESHOLD, _T_FLOOR = range(5)
#: positions in the int parameter vector of :func:`tad_arrays`
_TI_TWO_SIDED, _TI_FORGET_TO_TRUST, _TI_PENALISE_LARGE, _TI_BEFORE, _TI_EXCLUDE = range(5)


def tad_arrays(params):
    """The float and int parameter vectors of a :class:`~trustloc.detectors.tad.TADParams`
    for the compiled TAD of this module."""
    fp = np.array([params.reward, params.penalty, params.forget, params.threshold,
                   params.sigma_floor_m], dtype=np.float64)
    ip = np.array([params.cdf_reading == "two_sided",
                   params.update_reading == "forget_to_trust",
                   params.branch_reading == "penalise_large", params.order == "before",
                   bool(params.exclude_flagged)], dtype=np.int64)
    return fp, ip


def tad_buffers(tad, M: int, N: int):
    """What the compiled TAD of an epoch loop reads and fills, for ``M`` links and ``N``
    anchors: ``(fp, ip)`` (:func:`tad_arrays`; zeros without a detector), the per-anchor
    state (reputation at its initial value, evaluations, flag), the detector-row buffers
    ``rr`` (t, anchor, reputation, flagged, message; empty without a detector) and
    ``counts`` = [forced links, rows written]."""
    fp, ip = tad_arrays(tad) if tad is not None else (np.zeros(5), np.zeros(5, np.int64))
    M = M if tad is not None else 0
    rr = (np.empty(M), np.empty(M, np.int64), np.empty(M), np.empty(M, np.bool_),
          np.empty(M, np.int64))
    anchors = (np.full(N, tad.initial_reputation if tad is not None else 1.0),
               np.zeros(N, np.int64), np.zeros(N, np.bool_))
    return fp, ip, anchors, rr, np.zeros(2, np.int64)


def written_rows(rr, counts) -> dict:
    """The detector rows a loop wrote into :func:`tad_buffers`' ``rr``."""
    c = int(counts[1])
    return {"t_s": rr[0][:c], "anchor": rr[1][:c], "reputation": rr[2][:c],
            "flagged": rr[3][:c], "message": rr[4][:c]}


@njit(cache=True, inline="always")
def _ndtr(a):
    """Φ(a), the normal CDF, as scipy.special.ndtr computes it (erf near 0, erfc else)."""
    x = a * _SQRT1_2
    z = abs(x)
    if z < _SQRT1_2:
        return 0.5 + 0.5 * math.erf(x)
    y = 0.5 * math.erfc(z)
    return 1.0 - y if x > 0 else y


@njit(cache=True)
def _tad_link(px, py, pz, ax, ay, az, r, mu, sf, fp, ip, rep, seen, flagged, k):
    """Evaluate one link of anchor ``k`` from the estimate (px, py, pz) and update its
    reputation (``TADDetector._evaluate``); returns the flag (the penalised link). A
    non-finite estimate evaluates nothing and flags nothing."""
    if not (math.isfinite(px) and math.isfinite(py) and math.isfinite(pz)):
        return False
    dx = px - ax
    dy = py - ay
    dz = pz - az
    d_hat = math.sqrt(dx * dx + dy * dy + dz * dz)
    err = abs(d_hat - r + mu)
    sig = max(sf, fp[_T_FLOOR])
    if sig > 0:
        z = err / sig
    else:
        z = math.inf if err > 0 else err * 0.0
    xi = 2.0 * _ndtr(z) - 1.0 if ip[_TI_TWO_SIDED] else _ndtr(z)
    flag = xi > fp[_T_THRESHOLD]
    pen = flag if ip[_TI_PENALISE_LARGE] else not flag
    r_hat = fp[_T_PENALTY] if pen else fp[_T_REWARD]
    if ip[_TI_FORGET_TO_TRUST]:
        v = fp[_T_FORGET] * (rep[k] - 1.0) + 1.0 + r_hat
    else:
        v = fp[_T_FORGET] * (rep[k] + 1.0) - 1.0 + r_hat
    rep[k] = min(max(v, 0.0), 1.0)
    seen[k] += 1
    flagged[k] = pen
    return pen


# ------------------------------------------------------------------------------------------
# the window fix (trustloc.real.tracker.window_fix), compiled
# ------------------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _keepfix_weights(has, e, rep, flagged, pend, ip, policy_exclude, need, nm, wd, taken,
                     counts):
    """Epoch ``e``'s link weights ``wd`` from TAD's reputations (0 for links flagged at their
    latest evaluation under ``exclude_flagged``, and for this epoch's pending flags under
    the ``exclude`` policy); then KeepFix: never fewer than ``need`` weighted links of the
    ``nm`` present (highest weights, then slot), each one restored counted in ``counts[0]``."""
    N = wd.shape[0]
    npos = 0
    for n in range(N):
        v = 0.0
        if has[e, n]:
            v = rep[n]
            if ip[_TI_EXCLUDE] and flagged[n]:
                v = 0.0
            if policy_exclude and pend[n]:
                v = 0.0
        wd[n] = v
        if v > 0:
            npos += 1
    if npos < need <= nm:
        taken[:] = False
        for _ in range(need):
            best = -1
            bv = 0.0
            for n in range(N):
                if taken[n]:
                    continue
                v = wd[n] if has[e, n] else -1.0
                if best < 0 or v > bv:
                    best, bv = n, v
            taken[best] = True
            if wd[best] <= 0:
                counts[0] += 1
                wd[best] = 1.0


@njit(cache=True, inline="always")
def _n_held(has, e):
    """The number of links held at epoch ``e``."""
    nm = 0
    for n in range(has.shape[1]):
        if has[e, n]:
            nm += 1
    return nm


@njit(cache=True, inline="always")
def _tad_pending(px, py, pz, e, has, A, R, mu, sf, before, fp, ip, rep, seen, flagged, pend):
    """TAD's "before" order at epoch ``e``: every held link evaluated from the last usable
    estimate (px, py, pz), its reputation updated and its flag pending until the update;
    with "after" no flag is pending."""
    for n in range(has.shape[1]):
        pend[n] = False
        if has[e, n] and before:
            pend[n] = _tad_link(px, py, pz, A[e, n, 0], A[e, n, 1], A[e, n, 2], R[e, n], mu,
                                sf[n], fp, ip, rep, seen, flagged, n)


@njit(cache=True, inline="always")
def _tad_rows(qx, qy, qz, e, has, A, R, mu, sf, before, pend, wd, grid, held, fp, ip, rep,
              seen, flagged, rr_t, rr_a, rr_w, rr_f, rr_m, counts):
    """TAD's update after epoch ``e``: the pending flags ("before") or every held link
    evaluated from the estimate (qx, qy, qz) ("after"); one detector row per held link
    (time, slot, weight, flag, message), ``counts[1]`` rows so far."""
    for n in range(has.shape[1]):
        if not has[e, n]:
            continue
        if before:
            fl = pend[n]
        else:
            fl = _tad_link(qx, qy, qz, A[e, n, 0], A[e, n, 1], A[e, n, 2], R[e, n], mu,
                           sf[n], fp, ip, rep, seen, flagged, n)
        c = counts[1]
        rr_t[c], rr_a[c], rr_w[c], rr_f[c], rr_m[c] = grid[e], n, wd[n], fl, held[e, n]
        counts[1] = c + 1


@njit(cache=True, inline="always")
def _pairwise_sum(x, n):
    """``np.sum`` of ``x[:n]`` as numpy adds a short vector (its pairwise sum, n ≤ 128:
    a plain loop below 8, else 8 partial sums)."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += x[i]
        return res
    r0, r1, r2, r3 = x[0], x[1], x[2], x[3]
    r4, r5, r6, r7 = x[4], x[5], x[6], x[7]
    i = 8
    while i < n - (n % 8):
        r0 += x[i]
        r1 += x[i + 1]
        r2 += x[i + 2]
        r3 += x[i + 3]
        r4 += x[i + 4]
        r5 += x[i + 5]
        r6 += x[i + 6]
        r7 += x[i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += x[i]
        i += 1
    return res


@njit(cache=True)
def _window_fix_kernel(A, R, need, sigma, has_h, h, hs, max_resid, ls_rtol, prior3, prior_h,
                       lm, ls_damp):
    """:func:`trustloc.real.tracker.window_fix` on the bias-corrected ranges ``R``:
    (ok, x, y, z). ``prior_h``: the height prior record (1 row); ``prior3``: none."""
    n_all = R.size
    use = np.ones(n_all, np.bool_)
    res = np.empty(n_all)
    sq = np.empty(n_all)
    while True:
        n = 0
        for i in range(n_all):
            if use[i]:
                n += 1
        if n < need:
            return False, 0.0, 0.0, 0.0
        a = np.empty((1, n, 3))
        r = np.empty((1, n))
        c = 0
        for i in range(n_all):
            if use[i]:
                a[0, c, 0], a[0, c, 1], a[0, c, 2] = A[i, 0], A[i, 1], A[i, 2]
                r[0, c] = R[i]
                c += 1
        m = np.ones((1, n), np.bool_)
        ok = False
        px = py = pz = np.nan
        if has_h:
            okh, sx, sy = _ls_height(a[0], r[0], h, np.ones(n), m[0])
            if okh:
                w = np.full((1, n), 1.0 / (sigma * sigma))
                ws = 0.0
                for k in range(n):
                    ws += w[0, k]
                ws += prior_h.prec[0, 0] + prior_h.prec[0, 1] + prior_h.prec[0, 2]
                px, py, pz, _, _, _ = gn_core(a, r, m, w, True, 0, sx, sy, h, 200, 1e-6,
                                              ws / 3.0, lm, prior_h)
                ok = True
        else:
            pos = np.empty((1, 3))
            stt = np.empty(1, np.int8)
            its = np.zeros(1, np.int64)
            cst = np.empty(1)
            ls_kernel(a, r, m, np.empty((1, 1)), False, ls_rtol, pos, stt, its, cst)
            if stt[0] == 0 or stt[0] == 1:
                sx, sy, sz = pos[0, 0], pos[0, 1], pos[0, 2]
                if math.isfinite(sx) and math.isfinite(sy) and math.isfinite(sz):
                    w = np.ones((1, n))
                    px, py, pz, _, _, _ = gn_core(a, r, m, w, True, 0, sx, sy, sz, 10, 1e-7,
                                                  n / 3.0, ls_damp, prior3)
                else:
                    px, py, pz = sx, sy, sz
                ok = True
        if not ok or not (math.isfinite(px) and math.isfinite(py) and math.isfinite(pz)):
            return False, 0.0, 0.0, 0.0
        for i in range(n_all):
            dx = A[i, 0] - px
            dy = A[i, 1] - py
            dz = A[i, 2] - pz
            res[i] = math.sqrt(dx * dx + dy * dy + dz * dz) - R[i]
        c = 0
        for i in range(n_all):
            if use[i]:
                sq[c] = res[i] * res[i]
                c += 1
        if math.sqrt(_pairwise_sum(sq, n) / n) <= max_resid:
            return True, px, py, pz
        if n == need:
            return False, 0.0, 0.0, 0.0
        worst = -1
        wv = -1.0
        for i in range(n_all):
            if use[i] and (worst < 0 or abs(res[i]) > wv):
                worst, wv = i, abs(res[i])
        use[worst] = False


def window_fix(anchors, ranges, *, need: int, sigma_m: float, height_m=None,
               height_sigma_m: float = 0.05, bias_m=0.0, max_resid_m: float = 1.5):
    """:func:`trustloc.real.tracker.window_fix` by the compiled kernel the tracker runs
    (same arguments; None when it fails)."""
    from ..estimators._kernels import NO_PRIOR
    from ..estimators.fit import LINE_SEARCH, LM_DAMPING

    A = np.ascontiguousarray(anchors, np.float64).reshape(-1, 3)
    R = np.ascontiguousarray(np.asarray(ranges, np.float64) - np.asarray(bias_m, np.float64))
    hs = float(height_sigma_m)
    prior_h = Prior(np.array([[0.0, 0.0, 0.0 if height_m is None else float(height_m)]]),
                    np.array([[0.0, 0.0, 1.0 / hs ** 2]]), True)
    ok, x, y, z = _window_fix_kernel(A, R, int(need), float(sigma_m), height_m is not None,
                                     0.0 if height_m is None else float(height_m), hs,
                                     float(max_resid_m), LSParams().geometry_rtol, NO_PRIOR,
                                     prior_h, LM_DAMPING, LINE_SEARCH)
    return np.array([x, y, z]) if ok else None


# ------------------------------------------------------------------------------------------
# the per-range tracker
# ------------------------------------------------------------------------------------------
# integer state slots
(_S_STARTED, _S_LOST, _S_G, _S_WAIT, _S_GATED_TOT, _S_FORCED_TOT, _S_GATED, _S_FORCED,
 _S_REC_N, _S_REC_HEAD, _S_STARTS, _S_RESTARTS, _S_RR, _S_DET_FORCED, _S_LEN) = range(15)
# float state slots
_F_T, _F_LEN = range(2)
# float parameters
(_P_WINDOW, _P_RESTART_NIS, _P_SIGMA, _P_H, _P_HS2, _P_Q, _P_QB, _P_GATE, _P_LONG_GATE,
 _P_CLIP, _P_MU, _P_HS, _P_BIAS_SIGMA, _P_INIT_VEL, _P_LS_RTOL, _P_MAX_RESID,
 _P_LEN) = range(17)
# int parameters
(_I_NEED, _I_RESTART_N, _I_NB, _I_HAS_H, _I_GATE_MAX, _I_HAS_CLIP, _I_HAS_DET,
 _I_POLICY_EXCLUDE, _I_ONLINE, _I_LEN) = range(10)


@njit(cache=True)
def _try_start(ti, x, P, fs, st, bias0, bias_fixed, rejects, latest_t, latest_a, latest_r,
               prm, ipm, prior3, prior_h, lm, ls_damp):
    """``AsyncTracker._try_start`` at time ``ti`` (the caller checked the anchor count):
    the window fix of the anchors heard within the window, then a fresh EKF."""
    N = latest_t.size
    nb = ipm[_I_NB]
    started = st[_S_STARTED] != 0
    nf = 0
    for n in range(N):
        if ti - latest_t[n] <= prm[_P_WINDOW]:
            nf += 1
    A = np.empty((nf, 3))
    R = np.empty(nf)
    c = 0
    for n in range(N):
        if ti - latest_t[n] <= prm[_P_WINDOW]:
            cur = (x[6 + n] if nb else bias_fixed[n])
            b = bias0[n] if not started or ipm[_I_ONLINE] == 0 else cur
            A[c, 0], A[c, 1], A[c, 2] = latest_a[n, 0], latest_a[n, 1], latest_a[n, 2]
            R[c] = latest_r[n] - b
            c += 1
    ok, px, py, pz = _window_fix_kernel(A, R, ipm[_I_NEED], prm[_P_SIGMA],
                                        ipm[_I_HAS_H] != 0, prm[_P_H], prm[_P_HS],
                                        prm[_P_MAX_RESID], prm[_P_LS_RTOL], prior3, prior_h,
                                        lm, ls_damp)
    if not ok:
        if not started:
            st[_S_WAIT] += 1
        return
    b0 = np.empty(N)
    for n in range(N):
        b0[n] = bias0[n] if not started else (x[6 + n] if nb else bias_fixed[n])
    if started:
        st[_S_GATED_TOT] += st[_S_GATED]
        st[_S_FORCED_TOT] += st[_S_FORCED]
        st[_S_RESTARTS] += 1
    ps = max(0.5, 1.0 * prm[_P_WINDOW])
    x[:] = 0.0
    x[0], x[1], x[2] = px, py, pz
    for n in range(N):
        if nb:
            x[6 + n] = b0[n]
        bias_fixed[n] = b0[n]
    P[:, :] = 0.0
    for i in range(3):
        P[i, i] = ps * ps
        P[3 + i, 3 + i] = prm[_P_INIT_VEL] * prm[_P_INIT_VEL]
    for i in range(nb):
        P[6 + i, 6 + i] = prm[_P_BIAS_SIGMA] * prm[_P_BIAS_SIGMA]
    fs[_F_T] = ti
    rejects[:] = 0
    st[_S_GATED] = 0
    st[_S_FORCED] = 0
    st[_S_STARTS] += 1
    st[_S_STARTED] = 1
    st[_S_LOST] = 0
    st[_S_REC_N] = 0
    st[_S_REC_HEAD] = 0


@njit(cache=True)
def _track_kernel(j0, j1, t, anc, r, k, sp, msg, grid, pos, status, x, P, fs, st, bias_fixed,
                  rejects, recent, latest_t, latest_a, latest_r, prm, ipm, rep, seen,
                  flagged, last_w, has_last_w, tfp, tip, rr_t, rr_a, rr_w, rr_f, rr_m,
                  bias0, prior3, prior_h, lm, ls_damp):
    """Rows ``j0 … j1-1`` of the tracker (a (re)start by :func:`_try_start`)."""
    nb = ipm[_I_NB]
    need = ipm[_I_NEED]
    has_det = ipm[_I_HAS_DET] != 0
    before = tip[_TI_BEFORE] != 0
    sig2 = prm[_P_SIGMA] * prm[_P_SIGMA]
    j = j0
    while j < j1:
        ti = t[j]
        kk = k[j]
        ax, ay, az = anc[j, 0], anc[j, 1], anc[j, 2]
        started = st[_S_STARTED] != 0
        g = st[_S_G]
        if started:
            g = _predict_epochs(g, ti, grid, pos, status, x, P, fs, prm, nb)
        else:
            g = np.searchsorted(grid, ti)
        st[_S_G] = g
        w = 1.0
        det_active = False
        pend = False
        if has_det and started:
            dt = ti - fs[_F_T]
            if dt > 0:
                _predict(x, P, dt, prm[_P_Q], prm[_P_QB], nb)
                fs[_F_T] = ti
            sf = math.sqrt(sig2 + sp[j] * sp[j])
            if before:
                pend = _tad_link(x[0], x[1], x[2], ax, ay, az, r[j], prm[_P_MU], sf, tfp,
                                 tip, rep, seen, flagged, kk)
            w = rep[kk]
            if tip[_TI_EXCLUDE] and flagged[kk]:
                w = 0.0
            if ipm[_I_POLICY_EXCLUDE] and before and pend:
                w = 0.0
            last_w[kk] = w
            has_last_w[kk] = True
            if w <= 0:
                cnt = 0
                for n in range(last_w.size):
                    if has_last_w[n] and last_w[n] > 0:
                        cnt += 1
                if cnt < need:
                    w = 1.0
                    st[_S_DET_FORCED] += 1
            det_active = True
        # AsyncTracker.add
        if started:
            dt = ti - fs[_F_T]
            if dt > 0:
                _predict(x, P, dt, prm[_P_Q], prm[_P_QB], nb)
                fs[_F_T] = ti
            R = sig2 + sp[j] * sp[j]
            bfix = bias_fixed[kk] if nb == 0 else 0.0
            nu, S, h0, h1, h2 = _innov(x, P, ax, ay, az, r[j], kk, bfix, nb, R)
            nis = nu * nu / S
            if w > 0:
                take = True
                gate = prm[_P_LONG_GATE] if nu > 0 else prm[_P_GATE]
                if nis > gate:
                    nrej = rejects[kk] + 1
                    if nrej <= ipm[_I_GATE_MAX]:
                        rejects[kk] = nrej
                        st[_S_GATED] += 1
                        take = False
                    else:
                        st[_S_FORCED] += 1
                if take:
                    rejects[kk] = 0
                    Rw = R / w
                    if ipm[_I_HAS_CLIP]:
                        lim = prm[_P_CLIP] * math.sqrt(S - R + Rw)
                        nu = max(-lim, min(lim, nu))
                    _update(x, P, h0, h1, h2, kk, nb, nu, Rw, prm[_P_H], prm[_P_HS2],
                            ipm[_I_HAS_H] != 0)
                rn = ipm[_I_RESTART_N]
                recent[st[_S_REC_HEAD]] = nis
                st[_S_REC_HEAD] = (st[_S_REC_HEAD] + 1) % rn
                if st[_S_REC_N] < rn:
                    st[_S_REC_N] += 1
                if st[_S_REC_N] == rn and np.median(recent) > prm[_P_RESTART_NIS]:
                    st[_S_LOST] = 1
        if w > 0:
            latest_t[kk] = ti
            latest_a[kk, 0], latest_a[kk, 1], latest_a[kk, 2] = ax, ay, az
            latest_r[kk] = r[j]
        if not started or st[_S_LOST]:
            cnt = 0
            for n in range(latest_t.size):
                if ti - latest_t[n] <= prm[_P_WINDOW]:
                    cnt += 1
            if cnt >= need:
                _try_start(ti, x, P, fs, st, bias0, bias_fixed, rejects, latest_t,
                           latest_a, latest_r, prm, ipm, prior3, prior_h, lm, ls_damp)
            elif not started:
                st[_S_WAIT] += 1
        if det_active:
            if before:
                fl = pend
            else:
                fl = _tad_link(x[0], x[1], x[2], ax, ay, az, r[j], prm[_P_MU],
                               math.sqrt(sig2 + sp[j] * sp[j]), tfp, tip, rep, seen,
                               flagged, kk)
            c = st[_S_RR]
            rr_t[c], rr_a[c], rr_w[c], rr_f[c], rr_m[c] = ti, kk, w, fl, msg[j]
            st[_S_RR] = c + 1
        j += 1


@njit(cache=True, inline="always")
def _predict_epochs(g, t_stop, grid, pos, status, x, P, fs, prm, nb):
    """The tracker's predicted fix at each epoch from ``g`` before ``t_stop``; the next
    epoch."""
    while g < grid.size and grid[g] < t_stop:
        dt = grid[g] - fs[_F_T]
        if dt > 0:
            _predict(x, P, dt, prm[_P_Q], prm[_P_QB], nb)
            fs[_F_T] = grid[g]
        pos[g, 0], pos[g, 1], pos[g, 2] = x[0], x[1], x[2]
        status[g] = 0
        g += 1
    return g


@njit(cache=True)
def _track_tail(grid, pos, status, x, P, fs, st, prm, nb):
    """The epochs after the last range (the tracker's prediction)."""
    if st[_S_STARTED] != 0:
        st[_S_G] = _predict_epochs(st[_S_G], np.inf, grid, pos, status, x, P, fs, prm, nb)


class TrackRun:
    """One run of the per-range tracker over a log's kept ranges, compiled.

    Parameters
    ----------
    t, anchor_m, range_m, anchor_idx, sigma_p_m, message : arrays of the kept ranges, in
        time order (``message``: their log rows, for the detector's rows)
    grid : (G,) epoch times
    n_anchors, need, window_s, restart_n, restart_nis, bias0, bias_sigma_m, online, sigma_m,
    height_m, height_sigma_m, accel_sigma, gate_chi2, gate_max_reject, clip_sigma,
    long_gate_chi2 : the :class:`~trustloc.real.tracker.AsyncTracker` settings (the EKF's
        bias walk and initial velocity std are the tracker's defaults)
    tad : TADParams or None ; policy_exclude : bool ; range_bias_m : float
        The detector (None: none), the pipeline's ``detector_policy == "exclude"`` and the
        error table's mean (σ^f from ``sigma_m`` and σ_p, as
        :class:`~trustloc.real.solvers.ConstantErrorTable`).
    """

    BIAS_WALK = 0.005
    INIT_VEL_SIGMA = 2.0
    #: ``window_fix``'s default ``max_resid_m``
    MAX_RESID_M = 1.5

    def __init__(self, t, anchor_m, range_m, anchor_idx, sigma_p_m, message, grid, *,
                 n_anchors, need, window_s, restart_n, restart_nis, bias0, bias_sigma_m,
                 online, sigma_m, height_m, height_sigma_m, accel_sigma, gate_chi2,
                 gate_max_reject, clip_sigma, long_gate_chi2, tad=None,
                 policy_exclude=False, range_bias_m=0.0):
        f64 = np.float64
        self.t = np.ascontiguousarray(t, f64)
        self.anc = np.ascontiguousarray(anchor_m, f64)
        self.r = np.ascontiguousarray(range_m, f64)
        self.k = np.ascontiguousarray(anchor_idx, np.int64)
        self.sp = np.ascontiguousarray(sigma_p_m, f64)
        self.msg = np.ascontiguousarray(message, np.int64)
        self.grid = np.ascontiguousarray(grid, f64)
        N = int(n_anchors)
        self.N, self.need, self.window_s = N, int(need), float(window_s)
        self.online, self.sigma_m = bool(online), float(sigma_m)
        self.h, self.hs = height_m, float(height_sigma_m)
        self.bias0 = np.asarray(bias0, f64).reshape(-1).copy()
        self.bias_sigma_m = float(bias_sigma_m)
        nb = N if online else 0
        self.nb = nb
        n = 6 + nb
        self.x = np.zeros(n)
        self.P = np.zeros((n, n))
        self.fs = np.zeros(_F_LEN)
        self.st = np.zeros(_S_LEN, np.int64)
        self.bias_fixed = self.bias0.copy()
        self.rejects = np.zeros(N, np.int64)
        self.recent = np.zeros(int(restart_n))
        self.latest_t = np.full(N, -np.inf)
        self.latest_a = np.zeros((N, 3))
        self.latest_r = np.zeros(N)
        long_gate = gate_chi2 if long_gate_chi2 is None else long_gate_chi2
        self.prm = np.array([window_s, restart_nis, sigma_m,
                             0.0 if height_m is None else float(height_m),
                             float(height_sigma_m) ** 2, float(accel_sigma) ** 2,
                             self.BIAS_WALK ** 2, gate_chi2, long_gate,
                             0.0 if clip_sigma is None else float(clip_sigma),
                             float(range_bias_m), float(height_sigma_m), bias_sigma_m,
                             self.INIT_VEL_SIGMA, LSParams().geometry_rtol,
                             self.MAX_RESID_M], dtype=f64)
        self.ipm = np.array([need, restart_n, nb, height_m is not None, gate_max_reject,
                             clip_sigma is not None, tad is not None, bool(policy_exclude),
                             bool(online)], dtype=np.int64)
        hs = float(height_sigma_m)
        self.prior_h = Prior(np.array([[0.0, 0.0, 0.0 if height_m is None
                                        else float(height_m)]]),
                             np.array([[0.0, 0.0, 1.0 / hs ** 2]]), True)
        self.tfp, self.tip, (self.rep, self.seen, self.flagged), self.rr, _ = \
            tad_buffers(tad, self.r.size, N)
        self.last_w = np.zeros(N)
        self.has_last_w = np.zeros(N, np.bool_)
        G = self.grid.size
        self.pos = np.full((G, 3), np.nan)
        self.status = np.full(G, 2, dtype=np.int8)        # Status.TOO_FEW_ANCHORS

    def run(self, progress=None) -> None:
        """Feed every range (``progress``: a tqdm bar updated per chunk, or None)."""
        from ..estimators._kernels import NO_PRIOR
        from ..estimators.fit import LINE_SEARCH, LM_DAMPING

        M = self.r.size
        chunk = M if progress is None else max(1, min(M, 50_000))
        for j in range(0, M, chunk):
            j1 = min(M, j + chunk)
            _track_kernel(j, j1, self.t, self.anc, self.r, self.k, self.sp, self.msg,
                          self.grid, self.pos, self.status, self.x, self.P, self.fs, self.st,
                          self.bias_fixed, self.rejects, self.recent, self.latest_t,
                          self.latest_a, self.latest_r, self.prm, self.ipm, self.rep,
                          self.seen, self.flagged, self.last_w, self.has_last_w, self.tfp,
                          self.tip, *self.rr, self.bias0, NO_PRIOR, self.prior_h,
                          LM_DAMPING, LINE_SEARCH)
            if progress is not None:
                progress.update(j1 - j)
        _track_tail(self.grid, self.pos, self.status, self.x, self.P, self.fs, self.st,
                    self.prm, self.nb)

    def report(self) -> dict:
        """``AsyncTracker.report()``."""
        st = self.st
        started = bool(st[_S_STARTED])
        out = {"init_wait_ranges": int(st[_S_WAIT]),
               "ekf_gated": int(st[_S_GATED_TOT] + (st[_S_GATED] if started else 0)),
               "ekf_forced": int(st[_S_FORCED_TOT] + (st[_S_FORCED] if started else 0)),
               "starts": int(st[_S_STARTS]), "restarts": int(st[_S_RESTARTS]),
               "window_s": self.window_s}
        if started:
            out["anchor_bias_m"] = (self.x[6:] if self.nb else self.bias_fixed).tolist()
        return out

    @property
    def forced_links(self) -> int:
        return int(self.st[_S_DET_FORCED])

    def rep_rows(self) -> dict:
        """The detector's rows (``LocalizeResult.rep_rows``)."""
        c = int(self.st[_S_RR])
        t, a, w, f, m = self.rr
        return {"t_s": t[:c].copy(), "anchor": a[:c].copy(), "reputation": w[:c].copy(),
                "flagged": f[:c].copy(), "message": m[:c].copy()}


# ------------------------------------------------------------------------------------------
# epoch solvers with a known height
# ------------------------------------------------------------------------------------------
@njit(cache=True)
def _ls_height(a, r, h, w, use):
    """:func:`trustloc.real.solvers.ls_height` on the links ``use``; (ok, x, y)."""
    n = 0
    for i in range(r.size):
        if use[i]:
            n += 1
    if n < 3:
        return False, 0.0, 0.0
    Aw = np.empty((n, 3))
    bw = np.empty(n)
    c = 0
    for i in range(r.size):
        if use[i]:
            s = math.sqrt(w[i])
            Aw[c, 0] = -2 * a[i, 0] * s
            Aw[c, 1] = -2 * a[i, 1] * s
            Aw[c, 2] = s
            b = r[i] ** 2 - (a[i, 0] ** 2 + a[i, 1] ** 2 + a[i, 2] ** 2) \
                + 2 * a[i, 2] * h - h ** 2
            bw[c] = b * s
            c += 1
    sv = np.linalg.svd(Aw)[1]
    if sv[sv.size - 1] <= 1e-9 * sv[0]:
        return False, 0.0, 0.0
    sol = np.linalg.lstsq(Aw, bw)[0]
    return True, sol[0], sol[1]


@njit(cache=True)
def _height_kernel(A, R, S, has, grid, held, gn, h, sigma, bias, max_iter, tol, damping,
                   prior, rho, mk, w, pos, status, has_det, fp, ip, policy_exclude, need,
                   rep, seen, flagged, rr_t, rr_a, rr_w, rr_f, rr_m, counts):
    """The height-prior epoch loop of ``localize_log`` (``_run_epochs``), compiled.

    ``rho`` (E, N): the ranges less the bias; ``mk``, ``w`` (E, N): scratch (the links and
    weights of each epoch's Gauss–Newton fit); ``counts``: [forced links, detector rows].
    """
    E, N = R.shape
    before = ip[_TI_BEFORE] != 0
    px, py, pz = np.nan, np.nan, np.nan
    sf = np.empty(N)
    wd = np.empty(N)
    pend = np.zeros(N, np.bool_)
    taken = np.zeros(N, np.bool_)
    for e in range(E):
        nm = _n_held(has, e)
        if nm == 0:
            continue
        for n in range(N):
            sf[n] = math.sqrt(sigma * sigma + S[e, n] * S[e, n])
            wd[n] = 1.0 if has[e, n] else 0.0
        if has_det:
            _tad_pending(px, py, pz, e, has, A, R, bias, sf, before, fp, ip, rep, seen,
                         flagged, pend)
            _keepfix_weights(has, e, rep, flagged, pend, ip, policy_exclude, need, nm, wd,
                             taken, counts)
        nu = 0
        for n in range(N):
            mk[e, n] = wd[n] > 0
            if mk[e, n]:
                nu += 1
        fix = False
        qx, qy, qz = np.nan, np.nan, np.nan
        if not gn:
            fix, qx, qy = _ls_height(A[e], rho[e], h, wd, mk[e])
            qz = h
        elif nu >= 3:
            if math.isfinite(px) and math.isfinite(py) and math.isfinite(pz):
                ok, sx, sy, sz = True, px, py, pz
            else:
                ok, sx, sy = _ls_height(A[e], rho[e], h, wd, mk[e])
                sz = h
            if ok:
                ws = 0.0
                for n in range(N):
                    w[e, n] = wd[n] / (sf[n] * sf[n]) if mk[e, n] else 0.0
                    if mk[e, n]:
                        ws += w[e, n]
                ws += prior.prec[e, 0] + prior.prec[e, 1] + prior.prec[e, 2]
                qx, qy, qz, _, _, _ = gn_core(A, rho, mk, w, True, e, sx, sy, sz, max_iter,
                                              tol, ws / 3.0, damping, prior)
                fix = True
        if fix:
            pos[e, 0], pos[e, 1], pos[e, 2] = qx, qy, qz
            status[e] = 0
            px, py, pz = qx, qy, qz
        if has_det:
            _tad_rows(px, py, pz, e, has, A, R, bias, sf, before, pend, wd, grid, held, fp, ip,
                      rep, seen, flagged, rr_t, rr_a, rr_w, rr_f, rr_m, counts)


def height_epochs(A, R, S, has, grid, held, cfg, tad=None):
    """The epochs of ``ls-h``/``gn-h`` (and TAD with the keep-a-fix policy), compiled.

    Parameters
    ----------
    A : (E, N, 3) ; R, S : (E, N) ; has : (E, N) bool  each epoch's held links
    grid : (E,) ; held : (E, N) their log rows
    cfg : LocalizeConfig ; tad : TADParams or None

    Returns
    -------
    pos (E, 3), status (E,) int8, rep_rows dict or None, forced links int
    """
    from ..estimators.fit import LM_DAMPING

    E, N = R.shape
    f64 = np.float64
    A = np.ascontiguousarray(A, f64)
    R = np.ascontiguousarray(R, f64)
    rho = np.ascontiguousarray(R - cfg.range_bias_m)
    prior = Prior(np.ascontiguousarray(np.broadcast_to([0.0, 0.0, float(cfg.height_m)],
                                                       (E, 3))),
                  np.ascontiguousarray(np.broadcast_to([0.0, 0.0,
                                                        1.0 / cfg.height_sigma_m ** 2],
                                                       (E, 3))), True)
    pos = np.full((E, 3), np.nan)
    status = np.full(E, 2, dtype=np.int8)          # Status.TOO_FEW_ANCHORS
    fp, ip, anchors, rr, counts = tad_buffers(tad, int(has.sum()), N)
    _height_kernel(A, R, np.ascontiguousarray(S, f64), np.ascontiguousarray(has, np.bool_),
                   np.ascontiguousarray(grid, f64), np.ascontiguousarray(held, np.int64),
                   cfg.method == "gn-h", float(cfg.height_m), float(cfg.range_sigma_m),
                   float(cfg.range_bias_m), 200, 1e-6, LM_DAMPING, prior, rho,
                   np.zeros((E, N), np.bool_), np.zeros((E, N)), pos, status, tad is not None,
                   fp, ip, cfg.detector_policy == "exclude", 3, *anchors, *rr, counts)
    rows = written_rows(rr, counts) if tad is not None else None
    return pos, status, rows, int(counts[0])


# ------------------------------------------------------------------------------------------
# epoch association and the per-epoch arrays
# ------------------------------------------------------------------------------------------
@njit(cache=True)
def _latest_kernel(t, aidx, grid, max_age, held):
    """``held[g, a]``: the last row of anchor ``a`` at or before ``grid[g]`` if at most
    ``max_age`` old, else -1 (``t`` sorted)."""
    N = held.shape[1]
    last = np.full(N, -1, np.int64)
    p = 0
    M = t.size
    for g in range(grid.size):
        while p < M and t[p] <= grid[g]:
            last[aidx[p]] = p
            p += 1
        for a in range(N):
            j = last[a]
            held[g, a] = j if j >= 0 and grid[g] - t[j] <= max_age else -1


def epochs_latest(t, aidx, n_anchors, max_age_s, grid):
    """The ``association="latest"`` epochs of ``localize_log`` (``_epochs_latest``) in one
    pass over the sorted times; None when ``t`` is not sorted (the caller's searchsorted
    form then applies)."""
    t = np.ascontiguousarray(t, np.float64)
    if t.size > 1 and not np.all(t[1:] >= t[:-1]):
        return None
    held = np.empty((grid.size, int(n_anchors)), np.int64)
    _latest_kernel(t, np.ascontiguousarray(aidx, np.int64),
                   np.ascontiguousarray(grid, np.float64), float(max_age_s) + 1e-12, held)
    return held


@njit(cache=True)
def _gather_kernel(held, sel, anchor_pos, r_all, sig_p, sigma, A, R, S, m, sig):
    N = held.shape[1]
    for i in range(sel.size):
        e = sel[i]
        for n in range(N):
            j = held[e, n]
            if j >= 0:
                A[i, n, 0], A[i, n, 1], A[i, n, 2] = anchor_pos[j, 0], anchor_pos[j, 1], \
                    anchor_pos[j, 2]
                R[i, n] = r_all[j]
                S[i, n] = sig_p[j]
                m[i, n] = True
                sig[i, n] = math.sqrt(sigma * sigma + sig_p[j] * sig_p[j])
            else:
                A[i, n, 0] = A[i, n, 1] = A[i, n, 2] = 0.0
                R[i, n] = 0.0
                S[i, n] = 0.0
                m[i, n] = False
                sig[i, n] = 1.0


def gather_epochs(held, anchor_pos_m, r_all, sig_p, sigma_m, sel=None):
    """Per-epoch arrays of the held messages (empty slots 0, σ^f 1; ``sel``: only these
    epochs): ``A (E, N, 3), R, S, has, sigma_f (E, N)``."""
    held = np.ascontiguousarray(held, np.int64)
    E, N = held.shape
    sel = np.arange(E, dtype=np.int64) if sel is None else np.ascontiguousarray(sel,
                                                                               np.int64)
    B = sel.size
    A, R, S = np.empty((B, N, 3)), np.empty((B, N)), np.empty((B, N))
    m, sig = np.empty((B, N), np.bool_), np.empty((B, N))
    _gather_kernel(held, sel, np.ascontiguousarray(anchor_pos_m, np.float64),
                   np.ascontiguousarray(r_all, np.float64),
                   np.ascontiguousarray(sig_p, np.float64), float(sigma_m), A, R, S, m, sig)
    return A, R, S, m, sig


# ------------------------------------------------------------------------------------------
# the static estimators and GN per epoch with TAD (``Localizer(m, detector=KeepFix(TAD))``)
# ------------------------------------------------------------------------------------------
#: the estimators of :func:`_epoch_tad_kernel` (its ``kind``)
EPOCH_TAD_METHODS = ("ls", "wls", "l1", "gn")
_K_LS, _K_WLS, _K_L1, _K_GN = range(4)


@njit(cache=True)
def _epoch_tad_kernel(kind, A, R, has, grid, held, sf_msg, w_msg, mu, rtol, max_iter, tol,
                      tol_abs, rho, stop_code, damping, prior, pos, status, fp, ip,
                      policy_exclude, need, rep, seen, flagged, rr_t, rr_a, rr_w, rr_f, rr_m,
                      counts, out_pos, out_st, out_it, out_cost):
    """Per epoch: TAD's weights from the last usable estimate, the keep-a-fix rule, then the
    estimator's kernel on the epoch's links of weight > 0 (``kind``, the index in
    :data:`EPOCH_TAD_METHODS`): :func:`~trustloc.estimators._kernels.ls_kernel` unweighted
    (``ls``) or with the weights ``w_msg`` (``wls``),
    :func:`~trustloc.estimators._kernels.admm_kernel` (``l1``), or
    :func:`~trustloc.estimators._kernels.gn_kernel` with the weights ``w_msg``, warm-started
    from the last usable estimate as ``Localizer`` does (``gn``); then TAD's update from the
    epoch's estimate. σ^f (``sf_msg``) and the estimator's weights (``w_msg``) are per
    message (``held`` indexes them), μ^f the table's constant ``mu``; ``A`` holds 0 on
    empty slots."""
    E, N = R.shape
    before = ip[_TI_BEFORE] != 0
    px, py, pz = np.nan, np.nan, np.nan       # the Localizer's last usable estimate
    sf = np.empty(N)
    wd = np.empty(N)
    pend = np.zeros(N, np.bool_)
    taken = np.zeros(N, np.bool_)
    used = np.zeros((1, N), np.bool_)
    w = np.empty((1, N))
    x0 = np.empty((1, 3))
    for e in range(E):
        nm = _n_held(has, e)
        if nm == 0:
            continue
        for n in range(N):
            j = held[e, n]
            sf[n], w[0, n] = (sf_msg[j], w_msg[j]) if has[e, n] else (1.0, 1.0)
        _tad_pending(px, py, pz, e, has, A, R, mu, sf, before, fp, ip, rep, seen, flagged,
                     pend)
        _keepfix_weights(has, e, rep, flagged, pend, ip, policy_exclude, need, nm, wd, taken,
                         counts)
        for n in range(N):
            used[0, n] = has[e, n] and wd[n] > 0
        if kind == _K_GN:
            x0[0, 0], x0[0, 1], x0[0, 2] = px, py, pz
            gn_kernel(A[e:e + 1], R[e:e + 1], used, w, True, x0, _finite3(px, py, pz), rtol,
                      max_iter, tol, damping, prior, out_pos, out_st, out_it, out_cost)
        elif kind == _K_L1:
            admm_kernel(A[e:e + 1], R[e:e + 1], used, rtol, rho, max_iter, tol, tol_abs,
                        stop_code, out_pos, out_st, out_it, out_cost)
        else:
            ls_kernel(A[e:e + 1], R[e:e + 1], used, w, kind == _K_WLS, rtol, out_pos, out_st,
                      out_it, out_cost)
        st = out_st[0]
        status[e] = st
        qx, qy, qz = out_pos[0, 0], out_pos[0, 1], out_pos[0, 2]
        if st == 0 or st == 1:
            pos[e, 0], pos[e, 1], pos[e, 2] = qx, qy, qz
        _tad_rows(qx, qy, qz, e, has, A, R, mu, sf, before, pend, wd, grid, held, fp, ip, rep,
                  seen, flagged, rr_t, rr_a, rr_w, rr_f, rr_m, counts)
        if st == 0 or st == 1:
            px, py, pz = qx, qy, qz


def epoch_tad_epochs(method, A, R, has, grid, held, sf_msg, cfg, tad):
    """The epochs of ``ls``, ``wls``, ``l1`` or ``gn`` (:data:`EPOCH_TAD_METHODS`, default
    parameters) with a plain TAD (the pipeline's keep-a-fix policy, 4 links), compiled: what
    ``Localizer(method, detector=KeepFix(TADDetector(tad)))`` gives epoch by epoch. ``A``,
    ``R``, ``has``: :func:`gather_epochs` (0 on empty slots); ``sf_msg``: the error table's
    σ^f of every message (``held`` indexes it; the weights of ``wls``/``gn`` are the
    estimators' own of it), μ^f the table's constant ``cfg.range_bias_m``.

    Returns
    -------
    pos (E, 3), status (E,) int8, rep_rows dict, forced links int; None where an epoch
    held invalid values (the Python loop then raises the estimator's error)
    """
    from ..estimators import ADMMParams, GNParams, WLSParams
    from ..estimators._frontend import weights
    from ..estimators._kernels import INVALID_BASE, NO_PRIOR, Damping
    from ..estimators.l1 import STOPPING_RULES

    kind = EPOCH_TAD_METHODS.index(method)
    p = {"ls": LSParams, "wls": WLSParams, "l1": ADMMParams, "gn": GNParams}[method]()
    sf_msg = np.ascontiguousarray(sf_msg, np.float64)
    power = {"wls": getattr(p, "weight_power", 1.0), "gn": 2.0}.get(method)
    w_msg = weights(sf_msg, power) if power is not None else np.ones(sf_msg.size)
    it = getattr(p, "max_iter", 0)
    tol = getattr(p, "tol", 0.0)
    g = GNParams()                                 # the damping of gn (read by gn only)
    damping = Damping(bool(g.second_order), float(g.lambda0), float(g.lambda_up),
                      float(g.lambda_down), False)
    stop = STOPPING_RULES.index(p.stopping) if method == "l1" else 0
    E, N = R.shape
    pos = np.full((E, 3), np.nan)
    status = np.full(E, 2, dtype=np.int8)          # Status.TOO_FEW_ANCHORS
    fp, ip, anchors, rr, counts = tad_buffers(tad, int(has.sum()), N)
    _epoch_tad_kernel(kind, np.ascontiguousarray(A, np.float64),
                      np.ascontiguousarray(R, np.float64), np.ascontiguousarray(has, np.bool_),
                      np.ascontiguousarray(grid, np.float64),
                      np.ascontiguousarray(held, np.int64), sf_msg, w_msg,
                      float(cfg.range_bias_m), float(p.geometry_rtol), int(it), float(tol),
                      float(getattr(p, "tol_abs", 0.0)), float(getattr(p, "rho", 1.0)), stop,
                      damping, NO_PRIOR, pos, status, fp, ip, cfg.detector_policy == "exclude",
                      4, *anchors, *rr, counts, np.empty((1, 3)), np.empty(1, np.int8),
                      np.empty(1, np.int64), np.empty(1))
    if status.size and status.max() >= INVALID_BASE:
        return None
    return pos, status, written_rows(rr, counts), int(counts[0])


# ------------------------------------------------------------------------------------------
# MAGD epochs with TAD (``Localizer("magd", detector=KeepFix(TAD))``)
# ------------------------------------------------------------------------------------------
@njit(cache=True)
def _magd_tad_kernel(A, R, has, grid, held, sf_msg, mu, sc, state, est, fp, ip,
                     policy_exclude, need, rep, seen, flagged, rr_t, rr_a, rr_w, rr_f, rr_m,
                     counts):
    """Per epoch: TAD's weights from the last usable estimate, the keep-a-fix rule, then
    one MAGD step (:func:`trustloc.estimators.magd._track`, the tracker's state ``state``
    carried in place) with the weights as reputations, then TAD's update from the step's
    estimate. σ^f of each held link is ``sf_msg`` of its message (the error table's),
    μ^f the table's constant ``mu``."""
    E, N = R.shape
    before = ip[_TI_BEFORE] != 0
    pos, prev, alpha, lsum, lcnt, vsum, vcnt, lastl, win, wcnt, tt, init = state
    e_pos, e_status, e_iter, e_cost = est
    px, py, pz = np.nan, np.nan, np.nan       # the Localizer's last usable estimate
    sf = np.empty(N)
    wd = np.empty(N)
    pend = np.zeros(N, np.bool_)
    taken = np.zeros(N, np.bool_)
    wk = np.empty((6, N))                     # MAGD's link buffer
    for e in range(E):
        nm = _n_held(has, e)
        if nm == 0:
            continue
        for n in range(N):
            sf[n] = sf_msg[held[e, n]] if has[e, n] else 1.0
        _tad_pending(px, py, pz, e, has, A, R, mu, sf, before, fp, ip, rep, seen, flagged,
                     pend)
        _keepfix_weights(has, e, rep, flagged, pend, ip, policy_exclude, need, nm, wd, taken,
                         counts)
        # magd_step's links: held with weight (reputation) > 0, c_n = max(σ^f)/σ^f r_n
        k = 0
        smax = 0.0
        for n in range(N):
            if has[e, n] and wd[n] > 0.0:
                k += 1
                if sf[n] > smax:
                    smax = sf[n]
        j = 0
        for n in range(N):
            if has[e, n] and wd[n] > 0.0:
                _put(wk, j, A[e, n, 0], A[e, n, 1], A[e, n, 2], R[e, n], mu,
                     smax / sf[n] * wd[n])
                j += 1
        _track(e, 0, k, wk, sc, pos, alpha, lsum, lcnt, vsum, vcnt, wcnt, tt, init, pos, prev,
               alpha, lsum, lcnt, vsum, vcnt, lastl, win, wcnt, tt, init, e_pos, e_status,
               e_iter, e_cost)
        qx, qy, qz = e_pos[e, 0], e_pos[e, 1], e_pos[e, 2]
        _tad_rows(qx, qy, qz, e, has, A, R, mu, sf, before, pend, wd, grid, held, fp, ip, rep,
                  seen, flagged, rr_t, rr_a, rr_w, rr_f, rr_m, counts)
        st = e_status[e]
        if st == 0 or st == 1:
            px, py, pz = qx, qy, qz


def magd_tad_epochs(A, R, has, grid, held, sf_msg, cfg, tad):
    """The epochs of ``magd`` with a plain TAD (the pipeline's keep-a-fix policy, 4 links),
    compiled: what ``Localizer("magd", detector=KeepFix(TADDetector(tad)))`` gives epoch by
    epoch (default :class:`~trustloc.estimators.magd.MAGDParams`). ``A``, ``R``, ``has``:
    :func:`gather_epochs`; ``sf_msg``: the error table's σ^f of every message (``held``
    indexes it), μ^f the table's constant ``cfg.range_bias_m``.

    Returns
    -------
    pos (E, 3), status (E,) int8, rep_rows dict, forced links int
    """
    from ..estimators.magd import (
        _MODE_MAGD,
        _STATE_DTYPES,
        MAGDParams,
        StepArrays,
        StepEstimate,
        _scalars,
        magd_init,
    )

    E, N = R.shape
    p = MAGDParams()
    st0 = magd_init(1, params=p)
    state = StepArrays(*(np.array(getattr(st0, f), dtype=dt)
                         for f, dt in zip(StepArrays._fields, _STATE_DTYPES)))
    est = StepEstimate(np.full((E, 3), np.nan), np.full(E, 2, dtype=np.int8),  # TOO_FEW
                       np.zeros(E, dtype=np.int64), np.full(E, np.nan))
    fp, ip, anchors, rr, counts = tad_buffers(tad, int(has.sum()), N)
    _magd_tad_kernel(np.ascontiguousarray(A, np.float64), np.ascontiguousarray(R, np.float64),
                     np.ascontiguousarray(has, np.bool_), np.ascontiguousarray(grid, np.float64),
                     np.ascontiguousarray(held, np.int64),
                     np.ascontiguousarray(sf_msg, np.float64), float(cfg.range_bias_m),
                     _scalars(p, _MODE_MAGD), state, est, fp, ip,
                     cfg.detector_policy == "exclude", 4, *anchors, *rr, counts)
    rows = written_rows(rr, counts)
    usable = (est.status == 0) | (est.status == 1)
    pos = np.where(usable[:, None], est.position_m, np.nan)
    return pos, est.status, rows, int(counts[0])
