"""The paper's claims about ``reputation-propagation`` (tab:performTP, fig:ERRinTP), decided
on the per-run rows (see :mod:`trustloc.experiments._claims`)."""

from __future__ import annotations

from .. import paper
from ._claims import *  # the claims vocabulary (_claims.__all__)

EXP = "reputation-propagation"
RULE = ("holds when the paired difference ({a} − {b}, over the runs of the paper's 30 % "
        "setting) exceeds 2 SE in the paper's direction; does not hold when it exceeds 2 SE "
        "the other way; partly otherwise")


def _runs(ev, config, value="error_m"):
    share = ev.get("paper_share")
    return ev.series(value, config=config, malicious_share=share, noise="paper")


@claim(EXP, "tad-cuts-stalking-error", "tab:performTP", "TAD cuts the stalking error",
       statistic="paired_difference", unit="m", rule=RULE.format(a="no detection", b="TAD"),
       quote="Our simulation results demonstrated the effectiveness of TAD in mitigating "
             "stalking attack strategies at the specified attack density, resulting in a "
             "significant reduction in localization errors compared to scenarios without TAD.")
def _rp_tad(ev):
    e = ev.get("error_m")
    return difference_verdict(_runs(ev, "no_detection"), _runs(ev, "tad"),
                              f"no detection ({e['no_detection']:.2f} m) − TAD "
                              f"({e['tad']:.2f} m)")


@claim(EXP, "rp-improves-on-tad", "tab:performTP", "TAD + RP is better than TAD alone",
       statistic="paired_difference", unit="m", rule=RULE.format(a="TAD", b="TAD + RP"),
       quote="Moreover, the incorporation of RP improved localization performance")
def _rp_rp(ev):
    e = ev.get("error_m")
    return difference_verdict(_runs(ev, "tad"), _runs(ev, "tad_rp"),
                              f"TAD ({e['tad']:.2f} m) − TAD + RP ({e['tad_rp']:.2f} m)")


@claim(EXP, "rp-faster-convergence-after-40-steps", "fig:ERRinTP",
       "RP brings the error down faster than TAD alone, especially after 40 time steps",
       statistic="paired_difference", unit="m",
       rule=RULE.format(a="TAD", b="TAD + RP").replace("the paired difference",
                                                      "the paired difference of the mean "
                                                      "error from step 40 on"),
       quote="accelerating error convergence more than TAD alone, especially after 40 time "
             "steps")
def _rp_late(ev):
    return difference_verdict(_runs(ev, "tad", "error_late_m"),
                              _runs(ev, "tad_rp", "error_late_m"),
                              "TAD − TAD + RP, mean error from step 40 on")


@claim(EXP, "rp-resists-falsified-reputations", "tab:performTP",
       "RP resists falsified reputations: TAD + RP under falsified reputations is still "
       "better than TAD alone", statistic="paired_difference", unit="m",
       rule=RULE.format(a="TAD", b="TAD + RP under falsified reputations"),
       quote="Notably, RP also showed resilience against falsified reputation information.")
def _rp_false(ev):
    e = ev.get("error_m")
    return difference_verdict(_runs(ev, "tad"), _runs(ev, "tad_rp_falsified_reputation"),
                              f"TAD ({e['tad']:.2f} m) − falsified "
                              f"({e['tad_rp_falsified_reputation']:.2f} m)")


@claim(EXP, "stalking-multiplies-the-error", "tab:performTP",
       "without detection the stalking attack makes the error several times the attack-free "
       "error", statistic="ratio",
       rule=ratio_rule("no detection / no attack", 2),
       quote="tab:performTP: no attacks 1.60 m, without TAD under attacks 9.42 m")
def _rp_ratio(ev):
    p = paper.PERFORMTP_ERROR_M["no_detection"] / paper.PERFORMTP_ERROR_M["no_attack"]
    return ratio_verdict(_runs(ev, "no_detection"), _runs(ev, "no_attack"), 2,
                         lambda est, lo, hi: f"no detection / no attack = {est:.1f}, 95 % "
                                             f"interval [{lo:.1f}, {hi:.1f}] (paper {p:.1f}; "
                                             f"several: > 2)")


@comparison_table(EXP)
def _rp_table(s):
    e = get(s, "error_m")
    rows = [Comparison(paper.PERFORMTP_ROW_LABELS[k], "tab:performTP", p, e[k], "m")
            for k, p in paper.PERFORMTP_ERROR_M.items() if k in e]
    rows.append(Comparison("no detection / no attack", "tab:performTP",
                           paper.PERFORMTP_ERROR_M["no_detection"]
                           / paper.PERFORMTP_ERROR_M["no_attack"],
                           get(s, "no_detection_over_no_attack")))
    return rows
