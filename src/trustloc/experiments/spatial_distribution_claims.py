"""The paper's claims about ``spatial-distribution`` (fig:errorsp)."""

from __future__ import annotations

from ._claims import (
    HOLDS,
    NOT_HOLD,
    PARTLY,
    Comparison,
    Verdict,
    claim,
    comparison_table,
    get,
    share_status,
)

EXP = "spatial-distribution"
SUSCEPTIBLE = ("The simulation results revealed that both the WLS, LS and LN-1 techniques are "
               "susceptible to the non-uniform distribution of UAVs. In contrast, LN-1-based "
               "localization exhibited lower sensitivity to this non-uniformity.")


@claim(EXP, "ls-wls-degrade-as-r-z-shrinks", "fig:errorsp", "LS and WLS degrade as R_z shrinks",
       statistic="ratio",
       rule="error at R_z = 3 m over that at 29 m: a method degrades when the ratio exceeds "
            "1.5; holds when both LS and WLS do, partly when one does, does not hold when "
            "neither does", quote=SUSCEPTIBLE)
def _sd_ls(ev):
    d = ev.get("degradation_ratio")
    ok = [d[m] > 1.5 for m in ("ls", "wls")]
    return Verdict(share_status(sum(ok), 2),
                   f"error at R_z = 3 m over 29 m: LS {d['ls']:.2f}, WLS {d['wls']:.2f} "
                   f"(degrades: > 1.5)", min(d["ls"], d["wls"]), None, None, 2)


@claim(EXP, "ln1-degrades-less-than-ls-wls", "fig:errorsp", "LN-1 degrades less than LS and WLS",
       statistic="ratio",
       rule="the ratio error(R_z = 3 m) / error(29 m) of LN-1 below that of LS and of WLS: "
            "holds below both, partly below one, does not hold below neither",
       quote=SUSCEPTIBLE)
def _sd_l1(ev):
    d = ev.get("degradation_ratio")
    ok = [d["l1"] < d[m] for m in ("ls", "wls")]
    return Verdict(share_status(sum(ok), 2),
                   f"ratio LN-1 {d['l1']:.2f} against LS {d['ls']:.2f}, WLS {d['wls']:.2f}",
                   d["l1"], None, None, 2)


@claim(EXP, "gd-independent-of-spatial-distribution", "fig:errorsp", "GD hardly degrades",
       statistic="ratio",
       rule="GD's ratio error(R_z = 3 m) / error(29 m): holds below 1.25, partly below 2, "
            "does not hold otherwise",
       quote="The performance of GD-based localization appeared to be independent of the "
             "spatial distribution")
def _sd_gd(ev):
    d = ev.get("degradation_ratio")["gd"]
    status = HOLDS if d < 1.25 else (PARTLY if d < 2.0 else NOT_HOLD)
    return Verdict(status, f"GD ratio {d:.2f} (hardly: < 1.25)", d)


@claim(EXP, "scaled-crlb-follows-error-trend", "eq:scalemat",
       "the scaled CRLB follows the errors' trend", statistic="share",
       rule="the share of methods whose error ratio R_z = 3 m / 29 m lies on the same side of "
            "1 as the scaled √CRLB's: holds for all, does not hold for none, partly otherwise",
       quote="This suggests that conventional CRLB estimation approaches may not be suitable "
             "for multi-UAV cooperative localization problems.")
def _sd_crlb(ev):
    d = ev.get("degradation_ratio")
    c = d["crlb_scaled"]
    meth = [d[m] for m in ("ls", "wls", "l1", "gd", "gn") if m in d]
    same = sum((c > 1) == (v > 1) for v in meth)
    return Verdict(share_status(same, len(meth)),
                   f"scaled √CRLB ratio {c:.2f}; methods {min(meth):.2f}–{max(meth):.2f}: the "
                   f"same direction for {same} of {len(meth)}", c, None, None, len(meth))


@comparison_table(EXP)
def _sd_table(s):
    d = get(s, "degradation_ratio")
    rows = [Comparison(f"error ratio R_z = 3 m / 29 m, {m.upper() if m != 'l1' else 'LN-1'}",
                       "fig:errorsp", "curve only", d[m]) for m in ("ls", "wls", "l1", "gd", "gn")
            if m in d]
    rows.append(Comparison("scaled √CRLB ratio R_z = 3 m / 29 m", "fig:errorsp", "curve only",
                           d["crlb_scaled"]))
    return rows
