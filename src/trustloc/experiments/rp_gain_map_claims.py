"""Claims about ``rp-gain-map`` (where RP helps over the settings tab:performTP leaves open;
beyond the paper)."""

from __future__ import annotations

from ._claims import *  # the claims vocabulary (_claims.__all__)

EXP = "rp-gain-map"


@claim(EXP, "rp-improves-on-tad-over-open-settings")
def _rg_helps(ev):
    k, h, n = ev.get("n_helps"), ev.get("n_hurts"), ev.get("n_entries")
    return share_verdict(k, n, f"RP helps (gain > 2 SE) in {k} of {n} settings and hurts "
                               f"(< −2 SE) in {h}")


@comparison_table(EXP)
def _rg_table(s):
    rows = []
    for v, g in get(s, "best_gain_m").items():
        if is_num(g):
            at = get(s, "best_gain_at").get(v, {})
            where = ", ".join(f"{k} {x:g}" for k, x in at.items() if is_num(x))
            rows.append(Comparison(f"largest RP gain over TAD, uploads {v} ({where})",
                                   "beyond the paper", "not in the paper", g, "m"))
    return rows
