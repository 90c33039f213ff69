"""The paper's claims about ``reputation-propagation`` (tab:performTP, fig:ERRinTP), decided
on the per-run rows (see :mod:`trustloc.experiments._claims`)."""

from __future__ import annotations

from .. import paper
from ._claims import *  # the claims vocabulary (_claims.__all__)

EXP = "reputation-propagation"


def _runs(ev, config, value="error_m"):
    share = ev.get("paper_share")
    return ev.series(value, config=config, malicious_share=share, noise="paper")


def _config_difference(ev, a: str, b: str, name_a: str, name_b: str):
    """The paired difference of the mean errors of configurations ``a`` − ``b``, the
    reason naming both means."""
    e = ev.get("error_m")
    return difference_verdict(_runs(ev, a), _runs(ev, b),
                              f"{name_a} ({e[a]:.2f} m) − {name_b} ({e[b]:.2f} m)")


@claim(EXP, "tad-cuts-stalking-error")
def _rp_tad(ev):
    return _config_difference(ev, "no_detection", "tad", "no detection", "TAD")


@claim(EXP, "rp-improves-on-tad")
def _rp_rp(ev):
    return _config_difference(ev, "tad", "tad_rp", "TAD", "TAD + RP")


@claim(EXP, "rp-faster-convergence-after-40-steps")
def _rp_late(ev):
    return difference_verdict(_runs(ev, "tad", "error_late_m"),
                              _runs(ev, "tad_rp", "error_late_m"),
                              "TAD − TAD + RP, mean error from step 40 on")


@claim(EXP, "rp-resists-falsified-reputations")
def _rp_false(ev):
    return _config_difference(ev, "tad", "tad_rp_falsified_reputation", "TAD", "falsified")


@claim(EXP, "stalking-multiplies-the-error")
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
