"""The paper's claims about ``spatial-distribution`` (fig:errorsp)."""

from __future__ import annotations

import numpy as np

from ._claims import *  # the claims vocabulary (_claims.__all__)

EXP = "spatial-distribution"


def _ratios(ev, methods, n_boot: int = N_BOOT, seed: int = 0):
    """Error ratio R_z smallest / largest per method with 95 % bootstrap intervals (the runs
    of each R_z resampled on their own, the methods of a run kept together), and the
    bootstrap draws: ``({m: (est, lo, hi)}, {m: draws})``."""
    rz = sorted({r["r_z_m"] for r in ev.rows or () if r.get("kind") == "run"})
    if not rz:
        ev.series("error_m", method=methods[0])   # raises NoRuns
    mats = []
    for z in (rz[0], rz[-1]):
        per = ev.runs("error_m", by="method", r_z_m=z)
        keys = sorted(set.intersection(*(set(per[m]) for m in methods)), key=str)
        mats.append(np.array([[per[m][k] for m in methods] for k in keys], float))
    rng = np.random.default_rng(seed)

    def stat(a, b):
        return np.nanmean(a, axis=0) / np.nanmean(b, axis=0)

    est = stat(*mats)
    draws = np.array([stat(mats[0][rng.integers(0, len(mats[0]), len(mats[0]))],
                           mats[1][rng.integers(0, len(mats[1]), len(mats[1]))])
                      for _ in range(n_boot)])
    lo, hi = np.quantile(draws, 0.025, axis=0), np.quantile(draws, 0.975, axis=0)
    n = min(len(m) for m in mats)
    return ({m: (float(est[i]), float(lo[i]), float(hi[i])) for i, m in enumerate(methods)},
            {m: draws[:, i] for i, m in enumerate(methods)}, n)


@claim(EXP, "ls-wls-degrade-as-r-z-shrinks")
def _sd_ls(ev):
    r, _, n = _ratios(ev, ["ls", "wls"])
    st = all_or_none(interval_above(r[m][1], r[m][2], 1.5) for m in ("ls", "wls"))
    weak = min(("ls", "wls"), key=lambda m: r[m][1])
    return Verdict(st, "; ".join(f"{m.upper()} {r[m][0]:.2f} [{r[m][1]:.2f}, {r[m][2]:.2f}]"
                                 for m in ("ls", "wls")) + " (degrades: > 1.5)",
                   r[weak][0], None, (r[weak][1], r[weak][2]), n)


@claim(EXP, "ln1-degrades-less-than-ls-wls")
def _sd_l1(ev):
    r, d, n = _ratios(ev, ["l1", "ls", "wls"])
    parts, sts = [], []
    for m in ("ls", "wls"):
        diff = d[m] - d["l1"]
        lo, hi = np.quantile(diff, [0.025, 0.975])
        est = r[m][0] - r["l1"][0]
        sts.append(interval_above(lo, hi, 0))
        parts.append((m, est, lo, hi))
    st = all_or_none(sts)
    weak = min(parts, key=lambda p: p[2])
    return Verdict(st, f"ratio LN-1 {r['l1'][0]:.2f} against "
                   + ", ".join(f"{m.upper()} {r[m][0]:.2f} (difference {e:+.2f} [{lo:+.2f}, "
                               f"{hi:+.2f}])" for m, e, lo, hi in parts),
                   weak[1], None, (weak[2], weak[3]), n)


@claim(EXP, "gd-independent-of-spatial-distribution")
def _sd_gd(ev):
    r, _, n = _ratios(ev, ["gd"])
    est, lo, hi = r["gd"]
    status = decide(holds=hi < 1.25, fails=lo > 2.0)
    return Verdict(status, f"GD ratio {est:.2f} [{lo:.2f}, {hi:.2f}] (hardly: < 1.25)", est,
                   None, (lo, hi), n)


@claim(EXP, "scaled-crlb-follows-error-trend")
def _sd_crlb(ev):
    d = ev.get("degradation_ratio")
    c = d["crlb_scaled"]
    meth = [d[m] for m in ("ls", "wls", "l1", "gd", "gn") if m in d]
    same = sum((c > 1) == (v > 1) for v in meth)
    return share_verdict(same, len(meth), f"scaled √CRLB ratio {c:.2f}; methods "
                                          f"{min(meth):.2f}–{max(meth):.2f}: the same "
                                          f"direction for {same} of {len(meth)}", estimate=c)


@comparison_table(EXP)
def _sd_table(s):
    d = get(s, "degradation_ratio")
    rows = [Comparison(f"error ratio R_z = 3 m / 29 m, {m.upper() if m != 'l1' else 'LN-1'}",
                       "fig:errorsp", "curve only", d[m]) for m in ("ls", "wls", "l1", "gd", "gn")
            if m in d]
    rows.append(Comparison("scaled √CRLB ratio R_z = 3 m / 29 m", "fig:errorsp", "curve only",
                           d["crlb_scaled"]))
    return rows
