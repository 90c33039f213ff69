"""The paper's claims about ``tad-sensitivity`` (fig:sensi_test), decided on the per-run rows
(see :mod:`trustloc.experiments._claims`)."""

from __future__ import annotations

import math

from ._claims import *  # the claims vocabulary (_claims.__all__)

EXP = "tad-sensitivity"
MODES = ("bias", "manipulation")


def _rate(pos, neg):
    def f(r):
        a, b = r.get(pos), r.get(neg)
        if a is None or b is None or a + b == 0:
            return None
        return a / (a + b)
    return f


P_D = _rate("tp", "fn")
P_F = _rate("fp", "tn")


def _series(ev, q, mode, p_a, a_t, th):
    return ev.series(q, attack=mode, p_a=float(p_a), a_t=float(a_t), threshold=float(th),
                     detector="tad")


def _axes(ev):
    s = get(ev.summary, "P_d.bias")
    pas = sorted(float(k) for k in s)
    ats = sorted(float(k) for k in s[next(iter(s))])
    ths = sorted(float(k) for k in s[next(iter(s))][next(iter(s[next(iter(s))]))])
    return pas, ats, ths


def _above_2se(parts) -> int:
    """How many of the differences ``(estimate, se, n)`` exceed 2 SE."""
    return sum(difference_status(e, s) == HOLDS for e, s, _ in parts)


def _count_verdict(parts, what, sign_text):
    """Many (paired) differences: holds when every one holds by 2 SE, does not hold when
    none is positive, partly otherwise (in words: ``count_rule`` of claims.toml's
    ``[tad-sensitivity.words]``)."""
    k = _above_2se(parts)
    k_neg = sum(difference_status(e, s) == NOT_HOLD for e, s, _ in parts)
    n = len(parts)
    st = decide(holds=k == n, fails=k == 0 and k_neg > 0)
    z = min((e / s if s else math.inf) for e, s, _ in parts)
    weakest = min(parts, key=lambda p: p[0] / p[1] if p[1] else math.inf)
    return Verdict(st, f"{sign_text} by more than 2 SE at {k} of {n} {what}, the other way "
                       f"at {k_neg} (weakest: {weakest[0]:+.3f} ± {weakest[1]:.3f}, "
                       f"z = {z:.1f})", weakest[0], weakest[1], None,
                   min(p[2] for p in parts))


@claim(EXP, "p-d-rises-with-attack-parameter")
def _ts_at(ev):
    pas, ats, ths = _axes(ev)
    parts = [paired(_series(ev, P_D, m, p, ats[-1], t), _series(ev, P_D, m, p, ats[0], t))
             for m in MODES for p in pas for t in ths]
    return _count_verdict(parts, "points", "P_d higher at the larger A_t")


@claim(EXP, "p-d-falls-with-p-a")
def _ts_pa(ev):
    pas, ats, ths = _axes(ev)
    parts = [_unpaired(_series(ev, P_D, m, pas[0], a, t), _series(ev, P_D, m, pas[-1], a, t))
             for m in MODES for a in ats for t in ths]
    v = _count_verdict(parts, "points", "P_d lower at the larger p_a")
    return Verdict(v.status, v.reason, _above_2se(parts) / len(parts), None, None, v.n)


def _unpaired(a, b):
    ma, sa, na = mean_se(a)
    mb, sb, nb = mean_se(b)
    return ma - mb, math.hypot(sa, sb), min(na, nb)


@claim(EXP, "p-f-rises-as-threshold-falls")
def _ts_pf(ev):
    pas, ats, ths = _axes(ev)
    parts = [paired(_series(ev, P_F, m, p, a, ths[0]), _series(ev, P_F, m, p, a, ths[-1]))
             for m in MODES for p in pas for a in ats]
    return _count_verdict(parts, "curves", "P_f higher at the smallest ε^t")


@claim(EXP, "p-f-depends-on-p-a-under-bias")
def _ts_pf_pa(ev):
    pas, ats, ths = _axes(ev)
    parts = []
    for a in ats:
        for t in ths:
            d, se, n = _unpaired(_series(ev, P_F, "bias", pas[-1], a, t),
                                 _series(ev, P_F, "bias", pas[0], a, t))
            parts.append((abs(d), se, n))
    k = _above_2se(parts)
    d, se, n = min(parts, key=lambda p: p[0] / p[1] if p[1] else math.inf)
    return Verdict(share_status(k, len(parts)),
                   f"P_f differs between p_a = {pas[0]:g} and {pas[-1]:g} by more than 2 SE at "
                   f"{k} of {len(parts)} points (weakest |difference| {d:.4f} ± {se:.4f})",
                   k / len(parts), None, None, n)


@claim(EXP, "p-f-independent-of-attack-parameter")
def _ts_pf_at(ev):
    pas, ats, ths = _axes(ev)
    k_in = k_out = 0
    parts = []
    for m in MODES:
        for p in pas:
            for t in ths:
                lo = _series(ev, P_F, m, p, ats[0], t)
                d, se, n = paired(_series(ev, P_F, m, p, ats[-1], t), lo)
                tol = 0.1 * abs(sum(lo.values()) / len(lo))
                k_in += abs(d) + 2 * se <= tol
                k_out += abs(d) - 2 * se > tol
                parts.append((d, se, n, tol))
    N = len(parts)
    st = decide(holds=k_in == N, fails=k_out == N)
    d, se, n, tol = max(parts, key=lambda q: abs(q[0]) / q[3] if q[3] else math.inf)
    return Verdict(st, f"equivalent within 10 % at {k_in} of {N} points, different by more "
                       f"than 10 % at {k_out} (largest relative difference {d:+.4f} ± "
                       f"{se:.4f} against a tolerance of {tol:.4f})", d, se, None, n)


@comparison_table(EXP)
def _ts_table(s):
    rows = []
    for mode in MODES:
        d = get(s, f"P_d.{mode}")
        pk = sorted(d, key=float)[-1]
        ak = sorted(d[pk], key=float)[-1]
        th = sorted(d[pk][ak], key=float)
        mid = th[len(th) // 2]
        rows.append(Comparison(f"P_d, {mode}, p_a = {pk}, A_t = {ak}, ε^t = {mid}",
                               "fig:sensi_test", "curve only", d[pk][ak][mid]))
        f = get(s, f"P_f.{mode}")[pk][ak]
        rows.append(Comparison(f"P_f, {mode}, p_a = {pk}, A_t = {ak}, ε^t = {mid}",
                               "fig:sensi_test", "curve only", f[mid]))
    return rows


