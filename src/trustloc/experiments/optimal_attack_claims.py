"""The paper's claims about ``optimal-attack`` (Sec. VI-D; the experiment itself goes beyond
the paper's figures)."""

from __future__ import annotations

from .. import paper
from ._claims import *  # the claims vocabulary (_claims.__all__)

EXP = "optimal-attack"
MODES = ("bias", "manipulation")


def _at_half(ev, p_d_of, describe) -> Verdict:
    """The share of the cases (mode, p_a) whose P_d, ``p_d_of(case)``, lies within
    0.5 ± 0.15; ``describe(case, P_d)`` tells each in the reason."""
    k = n = 0
    parts = []
    for mode in MODES:
        for pk, d in ev.get(mode).items():
            n += 1
            pd = p_d_of(d)
            k += abs(pd - 0.5) <= 0.15
            parts.append(f"{mode} p_a = {pk}: " + describe(d, pd))
    return share_verdict(k, n, "; ".join(parts))


@claim(EXP, "attacker-optimum-at-half-detection")
def _oa_half(ev):
    return _at_half(ev, lambda d: d["p_d_at_optimum"], lambda d, pd: (
        f"P_d = {pd:.2f}" + (" (edge of the search)" if d.get("at_domain_edge") else "")))


@claim(EXP, "paper-model-peaks-at-half-detection")
def _oa_model(ev):
    return _at_half(ev, lambda d: get(d, "model_p_d_at_optimum"), lambda d, pd: (
        f"model argmax A_t = {get(d, 'model_optimal_attack_parameter'):.3g}, P_d = {pd:.2f}"))


@comparison_table(EXP)
def _oa_table(s):
    rows = []
    for mode in MODES:
        for pk, d in get(s, mode).items():
            rows.append(Comparison(f"P_d at the optimum, {mode}, p_a = {pk}", "Sec. VI-D",
                                   paper.value("fig:concave.optimal_p_d").value,
                                   d["p_d_at_optimum"]))
    return rows
