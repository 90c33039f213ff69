"""Claims about ``real-uwb`` (the paper's TAD claim, tab:performAD, replayed on real UWB data;
beyond the paper's own data). Kept beside :mod:`trustloc.experiments.real_uwb`."""

from __future__ import annotations

from ._claims import *  # the claims vocabulary (_claims.__all__)

EXP = "real-uwb"


def _value(v):
    """The number of a replayed attack: its median where the summary gives one."""
    if isinstance(v, dict):
        for k in ("rmse_attack_median_m", "median_m", "rmse_attack_m"):
            if is_num(v.get(k)):
                return v[k]
        return None
    return v


def real_attack_pairs(s):
    """``[(case, "method:mode:strategy", none_rmse, {detector: rmse})]`` of the replay."""
    out = []
    for case, tab in get(s, "attack").items():
        groups: dict = {}
        for key, v in tab.items():
            parts = key.split(":")
            if len(parts) == 4:   # one entry per detector: method:mode:strategy:detector
                groups.setdefault(":".join(parts[:3]), {})[parts[3]] = _value(v)
            else:                 # method:mode:strategy with the TAD numbers beside
                g = groups.setdefault(key, {})
                g["none"] = _value(v)
                for k, x in v.items():
                    if k.startswith("rmse_attack_") and k.endswith("_m") and \
                            k != "rmse_attack_range_m" and "range" not in k \
                            and "median" not in k:
                        g[k[len("rmse_attack_"):-2]] = x
        for g, dets in groups.items():
            base = dets.get("none")
            others = {d: e for d, e in dets.items() if d != "none" and is_num(e)}
            if is_num(base) and others:
                out.append((case, g, base, others))
    return out


@claim(EXP, "tad-lowers-error-real-uwb", "tab:performAD (real data)",
       "TAD lowers the error under attacks replayed on real UWB data", statistic="share",
       rule="the share of replayed attacks (case × method × mode × strategy × TAD variant) in "
            "which TAD's RMSE is below no detection's: holds in all, does not hold in none, "
            "partly otherwise",
       quote="tab:performAD: TAD below No AD in every attack row (here on replayed real data)")
def _ru_tad(ev):
    pairs = real_attack_pairs(ev.summary)
    n = k = 0
    worst = []
    for case, g, base, others in pairs:
        for d, e in others.items():
            if not d.startswith("tad"):
                continue
            n += 1
            k += e < base
            if e >= base:
                worst.append(f"{case} {g} {d}: {e:.2f} vs {base:.2f} m")
    return Verdict(share_status(k, n), f"TAD below no detection in {k} of {n} replayed "
                                       f"attacks" + (f" (not: {'; '.join(worst[:3])})"
                                                     if worst else ""),
                   k / n if n else None, None, None, n)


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
