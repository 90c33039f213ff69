"""The paper's claims about ``optimal-attack`` (Sec. VI-D; the experiment itself goes beyond
the paper's figures)."""

from __future__ import annotations

from .. import paper
from ._claims import *  # the claims vocabulary (_claims.__all__)

EXP = "optimal-attack"
SENTENCE = "Sec. VI-D: the attacker's optimal A_t is where P_d(A_t) = 1/2 (eq:atkeffectivesness2)"


@claim(EXP, "attacker-optimum-at-half-detection", "Sec. VI-D",
       "the attacker's optimum lies where P_d = 1/2", statistic="optimum",
       rule="per (mode, p_a): P_d at the searched optimum within 0.5 ± 0.15; holds for every "
            "case, does not hold for none, partly otherwise", quote=SENTENCE)
def _oa_half(ev):
    k = n = 0
    parts = []
    for mode in ("bias", "manipulation"):
        for pk, d in ev.get(mode).items():
            n += 1
            pd = d["p_d_at_optimum"]
            k += abs(pd - 0.5) <= 0.15
            parts.append(f"{mode} p_a = {pk}: P_d = {pd:.2f}"
                         + (" (edge of the search)" if d.get("at_domain_edge") else ""))
    return Verdict(share_status(k, n), "; ".join(parts), k / n if n else None, None, None, n)


@claim(EXP, "paper-model-peaks-at-half-detection", "eq:atkeffectivesness1",
       "the paper's own model E (1 − P_d) peaks where P_d = 1/2", statistic="optimum",
       rule="per (mode, p_a): P_d at the argmax of the model E (1 − P_d) (measured E and P_d) "
            "within 0.5 ± 0.15; holds for every case, does not hold for none, partly otherwise",
       quote=SENTENCE)
def _oa_model(ev):
    k = n = 0
    parts = []
    for mode in ("bias", "manipulation"):
        for pk, d in ev.get(mode).items():
            n += 1
            pd = get(d, "model_p_d_at_optimum")
            k += abs(pd - 0.5) <= 0.15
            parts.append(f"{mode} p_a = {pk}: model argmax A_t = "
                         f"{get(d, 'model_optimal_attack_parameter'):.3g}, P_d = {pd:.2f}")
    return Verdict(share_status(k, n), "; ".join(parts), k / n if n else None, None, None, n)


@comparison_table(EXP)
def _oa_table(s):
    rows = []
    for mode in ("bias", "manipulation"):
        for pk, d in get(s, mode).items():
            rows.append(Comparison(f"P_d at the optimum, {mode}, p_a = {pk}", "Sec. VI-D",
                                   paper.value("fig:concave.optimal_p_d").value,
                                   d["p_d_at_optimum"]))
    return rows
