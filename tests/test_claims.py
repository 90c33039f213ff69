"""The paper's claims as statistical statements: rules, per-run statistics, claims.json."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from trustloc.experiments import _claims as claims
from trustloc.experiments import all_experiments, claims_of, evaluate_claims, overall


def _magd_rows(gap: float, noise: float, n_runs: int = 30, seed: int = 0,
               driver: str = "synthetic") -> list[dict]:
    """Per-run rows of MAGD and the best fixed step (α0 = 1.5) over two n_a: the fixed step
    is worse by ``gap`` m on average, with per-run noise ``noise`` on the difference."""
    rng = np.random.default_rng(seed)
    rows = []
    for n_a in (5, 10):
        for j in range(n_runs):
            world = 2.0 + rng.normal(0, 0.5)          # common to both methods of the run
            rows.append({"kind": "run", "driver": driver, "method": "magd", "alpha": -1.0,
                         "n_anchors": n_a, "run": j + 100 * n_a, "error_m": world})
            rows.append({"kind": "run", "driver": driver, "method": "gd_fixed", "alpha": 1.5,
                         "n_anchors": n_a, "run": j + 100 * n_a,
                         "error_m": world + gap + rng.normal(0, noise)})
    return rows


def _magd_summary():
    return {"magd_error_m": 2.0, "best_fixed_step": {"alpha": 1.5, "error_m": 2.1}}


def _entry(exp_id, cid, summary, rows):
    (e,) = [e for e in evaluate_claims(exp_id, summary, rows) if e["id"] == cid]
    return e


@pytest.mark.parametrize("gap, expected", [(0.2, claims.HOLDS), (0.0, claims.PARTLY),
                                            (-0.2, claims.NOT_HOLD)])
def test_paired_difference_rule(gap, expected):
    e = _entry("magd-step-size", "magd-beats-best-fixed-step", _magd_summary(),
               _magd_rows(gap, 0.1))
    assert e["verdict"] == expected
    assert e["statistic"] == "paired_difference" and e["unit"] == "m" and e["n"] == 60
    assert e["estimate"] == pytest.approx(gap, abs=0.06)
    assert 0 < e["se"] < 0.05          # paired: the world's own spread (0.5 m) cancels
    assert "2 SE" in e["rule"] and "1.47 m" in e["text"]
    assert not e["few_runs"]


def test_holds_needs_two_standard_errors():
    # a lead of 0.01 m with a noise of 0.3 m per run is no evidence
    e = _entry("magd-step-size", "magd-beats-best-fixed-step", _magd_summary(),
               _magd_rows(0.01, 0.3))
    assert e["verdict"] == claims.PARTLY and abs(e["estimate"]) < 2 * e["se"]


def test_few_runs_are_flagged():
    e = _entry("magd-step-size", "magd-beats-best-fixed-step", _magd_summary(),
               _magd_rows(0.2, 0.01, n_runs=3))
    assert e["few_runs"] and "too few runs" in e["reason"]
    status, text = overall([e])
    assert "too few runs" in text


def test_without_run_rows_a_paired_claim_is_not_evaluated():
    e = _entry("magd-step-size", "magd-beats-best-fixed-step", _magd_summary(), [])
    assert e["verdict"] == claims.NOT_EVALUATED and "per-run rows" in e["reason"]
    assert e["estimate"] is None and e["se"] is None


def test_rows_claim_combines_per_row_verdicts():
    rows = _magd_rows(0.2, 0.05)
    # at n_a = 10 the fixed step wins instead
    for r in rows:
        if r["n_anchors"] == 10 and r["method"] == "gd_fixed":
            r["error_m"] -= 0.4
    e = _entry("magd-step-size", "magd-better-at-every-n-anchors", _magd_summary(), rows)
    assert e["verdict"] == claims.PARTLY and "1 of 2" in e["reason"]


def test_verdict_line_counts_each_verdict():
    es = [{"verdict": claims.PARTLY}, {"verdict": claims.PARTLY},
          {"verdict": claims.NOT_EVALUATED}]
    status, text = overall(es)
    assert status == claims.PARTLY and text == "of 2 claims: 2 partly; 1 not evaluated"
    assert overall([{"verdict": claims.HOLDS}])[0] == claims.HOLDS
    assert overall([])[0] == claims.NOT_EVALUATED


def test_bootstrap_interval_covers_the_optimum():
    rng = np.random.default_rng(1)
    th = np.array([0.8, 0.85, 0.9, 0.95])
    m = (th - 0.9) ** 2 * 40 + rng.normal(0, 0.05, size=(200, 4))
    est, lo, hi = claims.bootstrap(m, lambda x: th[int(np.argmin(x.mean(axis=0)))])
    assert est == 0.9 and lo <= 0.9 <= hi
    assert claims.interval_status(lo, hi, 0.89, 0.95) in (claims.HOLDS, claims.PARTLY)
    assert claims.interval_status(0.96, 0.98, 0.89, 0.95) == claims.NOT_HOLD


def test_verdict_and_claim_reject_unknown_names():
    with pytest.raises(ValueError, match="status"):
        claims.Verdict("maybe", "")
    with pytest.raises(ValueError, match="statistic"):
        claims.Claim("x", "x", "x", "x", "mean", "r", lambda ev: None)
    assert claims.Comparison("x", "tab:x", 2.0, 2.5, "m").deviation == "+25 %"
    assert claims.Comparison("x", "tab:x", (0.89, 0.95), 0.99).deviation.startswith(
        "outside by +0.04")


def test_every_claim_is_declared_completely():
    exps = all_experiments()
    ids = set()
    for eid in exps:
        for c in claims_of(eid):
            assert re.fullmatch(r"[a-z0-9]+(-[a-z0-9.]+)*", c.id), c.id
            assert c.id not in ids, c.id
            ids.add(c.id)
            assert c.statistic in claims.STATISTICS
            assert c.rule and c.quote and c.label, c.id
    assert set(claims.CLAIMS) <= set(exps)
    # the claims the issue names, registered under their slugs
    for cid in ("magd-beats-best-fixed-step",
                "twdoc-exclusion-counterproductive-under-manipulation",
                "doc-increases-error-under-bias", "p-f-depends-on-p-a-under-bias",
                "p-f-independent-of-attack-parameter", "e-grows-without-detection",
                "e-d-converges-under-tad"):
        assert cid in ids


def test_claims_json_is_a_list_with_every_field():
    from trustloc.runner.sweep import claims_json

    text = claims_json("magd-step-size", _magd_summary(), _magd_rows(0.2, 0.1))
    data = json.loads(text)
    assert isinstance(data, list) and data
    for e in data:
        assert set(e) == set(claims.FIELDS)
        assert e["verdict"] in claims.STATUSES


def test_paired_holds_never_with_small_estimate():
    """The property the reproduction must show, on many random worlds."""
    for seed in range(20):
        rows = _magd_rows(0.03 * (seed % 5 - 2), 0.2, n_runs=25, seed=seed)
        for e in evaluate_claims("magd-step-size", _magd_summary(), rows):
            if e["statistic"] == "paired_difference" and e["verdict"] == claims.HOLDS:
                assert abs(e["estimate"]) >= 2 * e["se"]


@pytest.mark.slow
def test_a_run_writes_claims_json(tmp_path):
    from trustloc.runner.sweep import load_results, run_experiment

    res = run_experiment("ranging-error", quick=True, out=tmp_path, workers=1, quiet=True,
                         plot=False)
    data = json.loads((res.out_dir / "claims.json").read_text())
    assert [c["id"] for c in data] == [c.id for c in claims_of("ranging-error")]
    assert all(c["verdict"] in claims.STATUSES and c["rule"] for c in data)
    rows, summary = load_results(res.out_dir)     # the CSV loads back
    assert evaluate_claims("ranging-error", summary, rows) == data


def test_security_rows_hold_one_row_per_run():
    """kind = "run" rows: the same columns as the aggregate, one per run, the run index
    shared by every detector and attack of the world; their mean is the aggregate's."""
    from trustloc.experiments._configs import DetectorsConfig
    from trustloc.experiments.detector_comparison import detector_factories
    from trustloc.sim.security import (
        SecurityScenario,
        paper_attacks,
        security_rows,
        simulate_security,
    )

    scn = SecurityScenario(duration_s=0.5)
    res = simulate_security(scn, paper_attacks(names=("no_attack", "random_bias")),
                            detector_factories(["none", "tad"], DetectorsConfig()), 3,
                            np.random.default_rng(0))
    rows = security_rows(res, scn.dt_s, curves=False, block=2)
    runs = [r for r in rows if r["kind"] == "run"]
    means = [r for r in rows if r["kind"] == "mean"]
    assert len(runs) == 3 * len(means)
    assert {r["run"] for r in runs} == {6, 7, 8}
    assert set(means[0]) <= set(runs[0]) | {"tp_eval", "fn_eval"}
    for m in means:
        mine = [r["error_m"] for r in runs if r["attack"] == m["attack"]
                and r["detector"] == m["detector"]]
        assert np.mean(mine) == pytest.approx(m["error_m"])
