"""Claims about ``real-uwb`` (the paper's TAD claim, tab:performAD, replayed on real UWB data;
beyond the paper's own data). Kept beside :mod:`trustloc.experiments.real_uwb`.

An attack replayed on a real log has a bimodal outcome (TAD catches the falsified anchor or
not), so every attacked row is read through the statistics of
:func:`trustloc.experiments.real_uwb.attack_stats` over its draws (10 by default): the
median RMSE and the share of draws whose RMSE exceeds twice the clean one — never a mean.
"""

from __future__ import annotations

import numpy as np

from ._claims import *  # the claims vocabulary (_claims.__all__)

EXP = "real-uwb"


def _value(v):
    """The median RMSE of a replayed attack where the summary gives one."""
    if isinstance(v, dict):
        for k in ("rmse_attack_median_m", "median_m", "rmse_attack_m"):
            if is_num(v.get(k)):
                return v[k]
        return None
    return v


def _share(v):
    """The share of draws over twice the clean RMSE (None where not given)."""
    if isinstance(v, dict) and is_num(v.get("share_over_2x_clean")):
        return float(v["share_over_2x_clean"])
    return None


def real_attack_pairs(s):
    """``[(case, "method:mode:strategy", none_rmse, {detector: rmse})]`` of the replay (the
    medians over the draws)."""
    return [(case, g, base[0], {d: e[0] for d, e in others.items()})
            for case, g, base, others in real_attack_stats(s)]


def _compared(case, g, dets) -> list:
    """``[(case, g, no detection's statistics, {detector: statistics})]`` of one attacked
    row; empty where no detection, or every detector, lacks a number."""
    base = dets.get("none")
    others = {d: e for d, e in dets.items() if d != "none" and is_num(e[0])}
    return [(case, g, base, others)] if base is not None and is_num(base[0]) and others else []


def real_attack_stats(s):
    """``[(case, "method:mode:strategy", (median, share, runs) of no detection,
    {detector: (median, share, runs)})]`` from the summary's attack rows."""
    out = []
    for case, tab in get(s, "attack").items():
        groups: dict = {}
        for key, v in tab.items():
            parts = key.split(":")
            runs = v.get("runs") if isinstance(v, dict) else None
            if len(parts) == 4:   # one entry per detector: method:mode:strategy:detector
                groups.setdefault(":".join(parts[:3]), {})[parts[3]] = (_value(v), _share(v),
                                                                        runs)
            else:                 # method:mode:strategy with the TAD numbers beside
                g = groups.setdefault(key, {})
                g["none"] = (_value(v), _share(v), runs)
                for k, x in v.items():
                    if k.startswith("rmse_attack_") and k.endswith("_m") and \
                            k != "rmse_attack_range_m" and "range" not in k \
                            and "median" not in k:
                        g[k[len("rmse_attack_"):-2]] = (x, None, runs)
        for g, dets in groups.items():
            out += _compared(case, g, dets)
    return out


def _from_runs(ev):
    """The same statistics recomputed from the per-run rows (``kind = "run"``) where the
    results hold them, else None (a summary alone)."""
    if not ev.rows or not any(r.get("kind") == "run" for r in ev.rows):
        return None
    from .real_uwb import attack_stats

    ev.used_runs = True
    groups: dict = {}
    for r in ev.rows:
        if r.get("kind") == "run":
            groups.setdefault((r["case"], f"{r['method']}:{r['mode']}:{r['strategy']}"),
                              {}).setdefault(r["detector"], []).append(r)
    out = []
    for (case, g), dets in sorted(groups.items()):
        st = {d: attack_stats(rs) for d, rs in dets.items()}
        out += _compared(case, g, {d: (x["rmse_attack_median_m"], x["share_over_2x_clean"],
                                       x["runs"]) for d, x in st.items()})
    return out


def _stats(ev):
    """The attacked rows' statistics: from the per-run rows where the results hold them, else
    from the summary."""
    stats = _from_runs(ev)
    return real_attack_stats(ev.summary) if stats is None else stats


@claim(EXP, "tad-lowers-error-real-uwb")
def _ru_tad(ev):
    n = k = 0
    worst = []
    draws = []
    for case, g, base, others in _stats(ev):
        for d, e in others.items():
            if not d.startswith("tad"):
                continue
            n += 1
            better = e[0] < base[0] and (e[1] is None or base[1] is None or e[1] <= base[1])
            k += better
            if e[2] is not None:
                draws.append(int(e[2]))
            if not better:
                sh = "" if e[1] is None or base[1] is None else \
                    f", share over 2× clean {e[1]:.0%} vs {base[1]:.0%}"
                worst.append(f"{case} {g} {d}: median {e[0]:.2f} vs {base[0]:.2f} m{sh}")
    span = "" if not draws else (f"{min(draws)}" if min(draws) == max(draws)
                                 else f"{min(draws)}–{max(draws)}")
    runs = f" ({span} draws per row)" if draws else ""
    return share_verdict(k, n, f"TAD lowers the error in {k} of {n} replayed attack rows{runs}"
                         + (f" (not: {'; '.join(worst[:3])})" if worst else ""))


@claim(EXP, "tad-fewer-failed-draws-real-uwb")
def _ru_failed(ev):
    kt = nt = kn = nn = 0
    for _, _, base, others in _stats(ev):
        for d, e in others.items():
            if not d.startswith("tad") or e[1] is None or base[1] is None or not e[2] \
                    or not base[2]:
                continue
            kt += e[1] * e[2]
            nt += e[2]
            kn += base[1] * base[2]
            nn += base[2]
    if not nt or not nn:
        return Verdict(NOT_EVALUATED, "no attacked row with its share of failed draws")
    pt, pn = kt / nt, kn / nn
    se = float(np.sqrt(pt * (1 - pt) / nt + pn * (1 - pn) / nn))
    est = pt - pn
    st = difference_status(-est, se) if se > 0 else decide(holds=est < 0, fails=est > 0)
    return Verdict(st, f"draws over twice the clean RMSE: TAD {pt:.0%} of {nt:.0f}, no "
                       f"detection {pn:.0%} of {nn:.0f} (difference {est:+.2f} ± {se:.2f})",
                   est, se, None, int(nt))


@comparison_table(EXP)
def _ru_table(s):
    """The paper has no real-data number; the dataset authors' own result is named in the
    quantity instead (never put in the paper column)."""
    rows = []
    for case, tab in get(s, "methods").items():
        ours = {k: v["rmse_3d_m"] for k, v in tab.items()
                if not k.startswith("authors") and is_num(v.get("rmse_3d_m"))}
        ref = {k: tab[k]["rmse_3d_m"] for k in ("authors-LS", "authors-ESKF")
               if k in tab and is_num(tab[k].get("rmse_3d_m"))}
        if ours:
            best = min(ours, key=ours.get)
            note = ", ".join(f"{k} {v:.2f} m" for k, v in ref.items()) or "none given"
            rows.append(Comparison(f"RMSE 3-D, {case}, best of ours ({best}); dataset "
                                   f"authors: {note}", "real data", "not in the paper",
                                   ours[best], "m"))
    return rows
