"""Attack-analysis experiments: crlb-attacks, attack-effectiveness, optimal-attack.

Small configurations (a few runs, short flights) so the file runs in seconds; the properties
tested hold for any seed (bounds are deterministic functions of the geometry, paired
differences are exactly zero at A_t = 0, ...).
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from trustloc.errors import ConfigError
from trustloc.experiments import get
from trustloc.experiments.attack_effectiveness import (
    attack_config,
    curve_summary,
    effectiveness_rows,
    malicious_count,
    pooled_mean_se,
)
from trustloc.experiments.crlb_attacks import (
    CrlbAttackConfig,
    bound_curves,
    sample_bound_geometries,
)
from trustloc.experiments.optimal_attack import (
    bootstrap_argmax,
    refine_grid,
    rp_attack_rows,
    search_optimum,
)

IDS = ("crlb-attacks", "attack-effectiveness", "optimal-attack")


@pytest.mark.parametrize("exp_id", IDS)
def test_registered_cells_deterministic_and_json(exp_id):
    exp = get(exp_id)
    cfg = exp.config(quick=True)
    q1, q2, full = exp.cells(cfg), exp.cells(cfg), exp.cells(exp.config())
    assert q1 == q2 and len(q1) >= 1
    json.dumps(q1)
    json.dumps(full)
    n_q = sum(c.get("n_runs", 0) for c in q1)
    n_f = sum(c.get("n_runs", 0) for c in full)
    assert n_q < n_f


def test_malicious_count_and_attack_config():
    assert malicious_count(0.14, 0.7, 100) == 20
    assert malicious_count(0.28, 0.7, 100) == 40
    with pytest.raises(ConfigError, match="p_a"):
        malicious_count(0.75, 0.7, 100)
    assert attack_config("bias", 0.0).mode == "none"
    assert attack_config("bias", 5.0).bias_m == 5.0
    assert attack_config("manipulation", 300.0).sigma_m2 == 300.0
    assert attack_config("jamming", 8.0).sigma_j2 == 8.0


def test_pooled_se():
    x = np.random.default_rng(0).normal(size=400)
    rows = [{"n_runs": 200, "s": x[:200].sum(), "q": (x[:200] ** 2).sum()},
            {"n_runs": 200, "s": x[200:].sum(), "q": (x[200:] ** 2).sum()}]
    m, se = pooled_mean_se(rows, "s", "q")
    assert m == pytest.approx(x.mean(), abs=1e-12)
    assert se == pytest.approx(x.std(ddof=1) / 20.0, rel=1e-9)


def test_bounds_claims_hold_analytically():
    """CRLB-2 >= CRLB-1; the bias bound is a line in p_a; manipulation's grows convexly."""
    cfg = CrlbAttackConfig()
    geo = sample_bound_geometries(cfg, 300, np.random.default_rng(3))
    assert abs(geo[3].sum(-1).mean() - 20.0) < 1.5          # Poisson(20) anchors
    p = np.asarray(cfg.p_a_bound)
    curves = bound_curves(cfg, *geo, p)
    for mode, (c1, c2) in curves.items():
        assert np.all(c2 >= c1 - 1e-12), mode
        assert np.all(np.diff(c2) > 0), mode
        assert np.allclose(c1, c1[0], rtol=1e-12)              # CRLB-1 does not depend on p_a
    b2 = curves["bias"][1]
    resid = b2 - np.polyval(np.polyfit(p, b2, 1), p)
    assert np.max(np.abs(resid)) < 1e-9 * b2.max()
    m2 = curves["manipulation"][1]
    assert np.all(np.diff(m2, 2) > 0)                          # steepening with p_a
    j2 = curves["jamming"][1]
    assert np.all(j2 < m2)                                     # σ̃_J² = 8 << σ̃_M² = 400


def test_crlb_attacks_sim_cell_and_summary():
    exp = get("crlb-attacks")
    cfg = exp.config(quick=True, sets={"scenario.duration_s": 1.0, "p_a_sim": (0.15, 0.35),
                                       "n_runs": 2, "n_geometries": 50,
                                       "p_a_bound": (0.15, 0.45, 0.75), "bound_every": 5})
    rows = []
    for i, cell in enumerate(exp.cells(cfg)):
        rows += exp.run_cell(cell, np.random.default_rng(i), cfg)
    sim = [r for r in rows if r["kind"] == "sim"]
    assert {(r["mode"], r["strategy"]) for r in sim} == {
        ("none", "none")} | {(m, s) for m in ("jamming", "bias", "manipulation")
                             for s in ("random", "coordinated")}
    for r in sim:
        assert np.isfinite(r["mse_m2"]) and r["mse_m2"] > 0
        if r["mode"] != "none":
            assert r["crlb2_sim_geometry_m2"] >= r["crlb1_sim_geometry_m2"]
            assert 0.0 <= r["share"] <= 1.0
    s = exp.summarize(rows, cfg)
    json.dumps(s)
    assert s["claims"]["bias_crlb2_linear"] is True
    assert set(s["simulated"]) >= {"jamming", "bias", "manipulation", "no_attack_rmse_m"}
    # one world for every p_a: the no-attack runs are identical across p_a
    na = [r["mse_m2"] for r in sim if r["mode"] == "none"]
    assert na[0] == na[1]
    assert len(s["simulated"]["bias"]["random"]["rmse_m"]) == 2


def test_effectiveness_rows_paired_and_growing():
    rows = effectiveness_rows("bias", (4.0, 64.0), 0.28, 0.7, "random", 1.5, 3,
                              np.random.default_rng(5))
    none = curve_summary(rows, "bias", "none")
    tad = curve_summary(rows, "bias", "tad")
    assert none["a_t"] == [0.0, 4.0, 64.0]
    assert none["effectiveness_m"][0] == 0.0 and tad["effectiveness_m"][0] == 0.0
    assert none["effectiveness_se_m"][0] == 0.0
    # a 64 m-per-axis bias on 28 % of the links must hurt an undefended MAGD by metres
    assert none["effectiveness_m"][2] > 2.0
    assert none["effectiveness_m"][2] > none["effectiveness_m"][1]
    assert np.isnan(tad["p_d"][0]) and 0.0 <= tad["p_d"][2] <= 1.0


def test_attack_effectiveness_summary_keys():
    exp = get("attack-effectiveness")
    cfg = exp.config(quick=True, sets={"duration_s": 1.0, "n_runs": 2,
                                       "bias_grid_m": (8.0, 32.0),
                                       "manipulation_grid_m2": (400.0, 6400.0)})
    rows = []
    for i, cell in enumerate(exp.cells(cfg)):
        rows += exp.run_cell(cell, np.random.default_rng(i), cfg)
    s = exp.summarize(rows, cfg)
    json.dumps(s)
    for mode in ("bias", "manipulation"):
        d = s[mode]
        assert len(d["a_t"]) == 3 and d["e_d_tad_m"][0] == 0.0
        assert isinstance(d["e_d_converging"], bool)


def test_refine_grid_and_bootstrap():
    coarse = list(np.geomspace(1.0, 64.0, 7))
    fine = refine_grid(coarse, 3, 4)
    assert len(fine) == 4 and coarse[2] < min(fine) and max(fine) < coarse[4]
    edge = refine_grid(coarse, 6, 3)
    assert coarse[5] < min(edge) and max(edge) < coarse[6]
    rng = np.random.default_rng(0)
    values = np.array([1.0, 2.0, 4.0, 8.0])
    diff = np.array([0.0, 1.0, 5.0, 1.0])[:, None] + 0.01 * rng.normal(size=(4, 50))
    sd, sd_log = bootstrap_argmax(diff, values, 100, rng)
    assert sd == 0.0 and sd_log == 0.0
    flat = 0.5 * rng.normal(size=(4, 50))
    assert bootstrap_argmax(flat, values, 100, rng)[0] > 0.0


def test_search_optimum_small_and_deterministic():
    exp = get("optimal-attack")
    cfg = replace(exp.default_config(), n_coarse=4, n_fine=2, duration_s=1.0, n_bootstrap=20,
                  bias_domain_m=(1.0, 27.0))
    r1 = search_optimum("bias", 0.28, cfg, 3, np.random.default_rng(11))
    r2 = search_optimum("bias", 0.28, cfg, 3, np.random.default_rng(11))
    assert r1 == r2
    curve = [r for r in r1 if r["kind"] == "curve"]
    opt = next(r for r in r1 if r["kind"] == "optimum")
    a = [r["a_t"] for r in curve]
    assert a == sorted(a) and len(a) == 4 + 2 and a[0] == 1.0 and a[-1] == pytest.approx(27.0)
    best = max(curve, key=lambda r: r["e_d_m"])
    assert opt["optimal_attack_parameter"] == best["a_t"]
    assert opt["max_effectiveness_m"] == best["e_d_m"]
    assert 0.0 <= opt["p_d_at_optimum"] <= 1.0


def test_rp_attack_without_liars_equals_honest_rp():
    exp = get("optimal-attack")
    row = rp_attack_rows(0, exp.default_config(), 1, np.random.default_rng(2), n_steps=6)[0]
    assert row["tad_rp_falsified_reputation_m"] == row["tad_rp_m"]
    assert row["loss_vs_honest_sum"] == 0.0
    row3 = rp_attack_rows(3, exp.default_config(), 1, np.random.default_rng(2), n_steps=6)[0]
    assert np.isfinite(row3["tad_rp_falsified_reputation_m"])


def test_optimal_attack_summary_has_the_issue_keys():
    exp = get("optimal-attack")
    rows = []
    for mode in ("bias", "manipulation"):
        for p in (0.14, 0.28):
            rows.append({"kind": "curve", "mode": mode, "p_a": p, "a_t": 1.0, "e_d_m": 0.5,
                         "e_d_se_m": 0.1, "p_d": 0.4, "p_f": 0.05, "n_runs": 3})
            rows.append({"kind": "optimum", "mode": mode, "p_a": p,
                         "optimal_attack_parameter": 1.0, "max_effectiveness_m": 0.5,
                         "p_d_at_optimum": 0.4, "cell": 0})
    for k in (0, 3):
        r = {"kind": "rp", "n_lying_uploaders": k, "n_runs": 2, "n_steps": 5}
        for name in ("no_attack", "no_detection", "tad", "tad_rp",
                     "tad_rp_falsified_reputation"):
            r[f"{name}_m"] = 1.0
        for name in ("loss_vs_honest", "gain_over_tad"):
            r[f"{name}_sum"] = 0.0
            r[f"{name}_sq_sum"] = 0.0
        rows.append(r)
    s = exp.summarize(rows, exp.default_config())
    assert set(s) == {"bias", "manipulation", "rp_attack"}
    for mode in ("bias", "manipulation"):
        assert set(s[mode]) == {"0.14", "0.28"}
        assert {"optimal_attack_parameter", "max_effectiveness_m",
                "p_d_at_optimum"} <= set(s[mode]["0.14"])
        assert "cell" not in s[mode]["0.14"]
    assert s["rp_attack"]["n_lying_uploaders"] == [0, 3]
