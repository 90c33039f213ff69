"""Headline numbers: the recorded full run (docs/repro/full-run) against the paper, by the
claims' own rules, and a reduced rerun against the recorded run within its uncertainty.

The fast tests read the recorded ``claims.json``/``summary.json`` and re-apply each claim's
rule to its estimate (so an edited file, a broken rule or a changed paper value fails), then
state which of the paper's headline claims the defaults reproduce and which they do not (the
deviations documented in docs/reproduction.md), so that a change either way is noticed. The
slow test reruns the headline experiments with fewer runs (another seed) and checks that each
headline estimate agrees with the recorded one within 3 combined standard errors.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from trustloc import paper
from trustloc.experiments import _claims as claims
from trustloc.report import docblocks

ROOT = Path(__file__).resolve().parents[1]
RECORDED = ROOT / docblocks.RECORDED
pytestmark = pytest.mark.skipif(not RECORDED.is_dir(), reason="no recorded full run")


def _rec():
    return docblocks.Recorded(RECORDED)


def _claim(exp, cid):
    (c,) = [c for c in _rec().claims(exp) if c["id"] == cid]
    return c


#: single-row paired claims: their verdict is the 2-SE rule applied to estimate and SE
PAIRED = [("magd-step-size", "magd-beats-best-fixed-step"),
          ("reputation-propagation", "tad-cuts-stalking-error"),
          ("reputation-propagation", "rp-improves-on-tad"),
          ("reputation-propagation", "rp-resists-falsified-reputations")]


@pytest.mark.parametrize("exp, cid", PAIRED)
def test_paired_verdict_is_the_two_se_rule(exp, cid):
    c = _claim(exp, cid)
    assert c["statistic"] == "paired_difference" and c["n"] >= claims.MIN_RUNS
    assert c["verdict"] == claims.difference_status(c["estimate"], c["se"])


def test_summary_claims_rejudge_to_their_recorded_entries():
    """Every claim decided on the summary alone, re-judged by this version on the recorded
    summary.json, gives its recorded claims.json entry to the letter (verdict, estimate, SE,
    interval, n, reason, and the declaration's text and rule): a refactoring of the claims'
    code that changes a verdict fails here. The claims that need the per-run rows are
    skipped (results.csv is not recorded)."""
    from trustloc.experiments import evaluate_claims

    rec = _rec()
    checked = 0
    for exp in rec.experiments():
        recorded = {e["id"]: e for e in rec.claims(exp)}
        for e in evaluate_claims(exp, rec.summary(exp)):
            if e["reason"].startswith("results.csv has no per-run rows"):
                continue
            assert e == recorded[e["id"]], (exp, e["id"])
            checked += 1
    assert checked >= 20    # 22 of the recorded run's claims read the summary alone


@pytest.mark.parametrize("exp, cid, key", [
    ("magd-step-size", "magd-error-level-matches-paper", "tab:simuMAGD.magd_error_m"),
    ("detector-comparison", "no-attack-error-level-matches-paper", "tab:performAD.no_attack_m"),
])
def test_level_against_the_paper_by_the_claims_rule(exp, cid, key):
    """Ours against the value the paper prints: within 15 % by more than 2 SE holds,
    outside 50 % by more than 2 SE does not (the rule the claim states)."""
    c = _claim(exp, cid)
    p = paper.value(key).value
    d, s = abs(c["estimate"] / p - 1), c["se"] / p
    expected = (claims.HOLDS if d + 2 * s <= 0.15
                else claims.NOT_HOLD if d - 2 * s > 0.5 else claims.PARTLY)
    assert c["verdict"] == expected


@pytest.mark.parametrize("exp, cid", [
    ("detector-comparison", "tad-lowers-error-every-attack"),
    ("detector-comparison", "tad-best-detector"),
    ("attack-effectiveness", "tad-lowers-attack-effectiveness"),
    ("attack-effectiveness", "e-grows-without-detection"),
    ("crlb-coverage", "crlb-bounded-below-by-6-sigma2-over-n"),
    ("ranging-error", "range-error-zero-mean"),
    ("magd-step-size", "small-fixed-step-far-worse"),
    ("detector-comparison", "no-attack-error-level-matches-paper"),
])
def test_headline_claims_the_defaults_reproduce(exp, cid):
    c = _claim(exp, cid)
    assert c["verdict"] == claims.HOLDS, c["reason"]


NOT_REPRODUCED = [
    ("magd-step-size", "magd-beats-best-fixed-step",
     "MAGD's lead over the best fixed step is within noise under the text's L1 loss"),
    ("magd-step-size", "magd-error-level-matches-paper",
     "MAGD's error is above the paper's by more than 15 % under the L1 loss"),
    ("reputation-propagation", "tad-cuts-stalking-error",
     "under the defaults the attacks start at step 0 and the first estimate is captured; "
     "attack_start_step = 1 decides tab:performTP"),
    ("reputation-propagation", "rp-resists-falsified-reputations",
     "under the inverted lie TAD + RP is worse than TAD alone"),
    ("threshold-sweep", "optimal-threshold-in-range",
     "the error curves are flat within noise: the optimum's interval leaves [0.89, 0.95]"),
]


@pytest.mark.parametrize("exp, cid, why", NOT_REPRODUCED)
def test_headline_claims_the_defaults_do_not_reproduce(exp, cid, why):
    """Documented deviations (docs/reproduction.md): each must stay a deviation, and a
    change that makes one hold shows up here (then move it to the list above)."""
    c = _claim(exp, cid)
    assert c["verdict"] in (claims.PARTLY, claims.NOT_HOLD), (why, c["reason"])


# --------------------------------------------------------------------------------------
# a reduced rerun agrees with the recorded run
RERUN = [
    ("magd-step-size", {"runs": 10, "blocks": 2, "drivers": ["synthetic"]},
     "magd-beats-best-fixed-step"),
    ("reputation-propagation", {"runs": 10, "blocks": 2, "shares": [0.3],
                                "noise_scenarios": ["paper"], "extra_lies": []},
     "tad-cuts-stalking-error"),
    ("detector-comparison", {"runs": 10, "blocks": 2, "noise_scenarios": ["paper"],
                             "detectors": ["none", "recursive", "tad", "wdoc", "twdoc"]},
     "no-attack-error-level-matches-paper"),
]


@pytest.mark.slow
@pytest.mark.parametrize("exp, sets, cid", RERUN)
def test_reduced_rerun_agrees_with_the_recorded_run(tmp_path, exp, sets, cid):
    from trustloc.runner.sweep import run_experiment

    res = run_experiment(exp, out=tmp_path, seed=1, workers=1, quiet=True, plot=False,
                         sets=sets)
    from trustloc.experiments import evaluate_claims

    (new,) = [c for c in evaluate_claims(exp, res.summary, res.rows) if c["id"] == cid]
    old = _claim(exp, cid)
    assert new["n"] >= claims.MIN_RUNS
    se = math.hypot(new["se"], old["se"])
    assert abs(new["estimate"] - old["estimate"]) <= 3 * se, (new["reason"], old["reason"])
