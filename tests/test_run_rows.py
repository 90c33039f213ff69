"""Per-run rows (``kind = "run"``, column ``run``) of optimal-attack, rp-gain-map,
ranging-error and error-model: present, loaded back by ``load_results``, and the aggregate
rows follow from them (tiny configurations, seconds)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from trustloc.runner.sweep import load_results, run_experiment

#: tiny overrides per experiment (a few cells, seconds)
TINY = {
    "ranging-error": {"distances_m": [5.0, 40.0, 90.0], "n_rep": 40, "draws_per_run": 10,
                      "n_blocks": 2},
    "error-model": {"pdf_blocks": 2, "pdf_samples": 600, "coverage_samples": 300,
                    "coverage_runs": 4, "coverages_m": [20.0, 60.0]},
    "rp-gain-map": {"runs": 3, "stalking.n_steps": 6, "malicious_shares": [0.3],
                    "cloud_delays": [1], "exponents": [2.0]},
    "optimal-attack": {"n_runs": 3, "rp_runs": 2, "rp_steps": 5, "p_a_values": [0.28],
                       "n_coarse": 3, "n_fine": 1, "duration_s": 1.0, "n_bootstrap": 5,
                       "rp_lying_uploaders": [3]},
}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Each experiment run once at its tiny configuration, loaded back from its folder."""
    out = tmp_path_factory.mktemp("run_rows")
    loaded = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")      # tiny grids: poorly conditioned fits etc.
        for exp_id, sets in TINY.items():
            res = run_experiment(exp_id, out=out, workers=1, quiet=True, plot=False,
                                 sets=sets)
            loaded[exp_id] = load_results(res.out_dir)
    return loaded


def _split(rows):
    """The run rows and the aggregate rows, each without the columns it leaves empty."""
    def own(r):
        return {k: v for k, v in r.items() if v is not None}
    return ([own(r) for r in rows if r.get("kind") == "run"],
            [own(r) for r in rows if r.get("kind") != "run"])


def _pooled(n, mean, std, ddof):
    """Mean and standard deviation of all values from groups' counts, means and stds (each
    with ``ddof``)."""
    n, mean, std = (np.asarray(x, dtype=float) for x in (n, mean, std))
    m = np.sum(n * mean) / np.sum(n)
    ss = np.sum((n - ddof) * std**2 + n * (mean - m) ** 2)
    return m, np.sqrt(ss / (np.sum(n) - ddof))


@pytest.mark.parametrize("exp_id", sorted(TINY))
def test_run_rows_are_loaded_with_an_integer_run_index(runs, exp_id):
    rows, _ = runs[exp_id]
    run_rows, agg = _split(rows)
    assert run_rows and agg
    assert all(isinstance(r["run"], int) and r["run"] >= 0 for r in run_rows)
    assert all("run" not in r for r in agg)


def test_ranging_error_aggregates_follow_from_the_replicates(runs):
    rows, summary = runs["ranging-error"]
    run_rows, agg = _split(rows)
    cfg = TINY["ranging-error"]
    n_groups = cfg["n_rep"] // cfg["draws_per_run"]
    assert len(agg) == len(cfg["distances_m"])
    assert len(run_rows) == n_groups * len(agg)
    for a in agg:
        mine = sorted((r for r in run_rows if r["distance_m"] == a["distance_m"]),
                      key=lambda r: r["run"])
        assert [r["run"] for r in mine] == list(range(n_groups))
        assert set(a) <= set(mine[0])                     # the aggregate's columns
        n = [r["n_rep"] for r in mine]
        assert sum(n) == a["n_rep"]
        m, s = _pooled(n, [r["error_mean_m"] for r in mine],
                       [r["error_std_m"] for r in mine], ddof=1)
        assert m == pytest.approx(a["error_mean_m"], rel=1e-9, abs=1e-12)
        assert s == pytest.approx(a["error_std_m"], rel=1e-9)
        m, s = _pooled(n, [r["rssi_mean_dbm"] for r in mine],
                       [r["rssi_std_dbm"] for r in mine], ddof=0)
        assert m == pytest.approx(a["rssi_mean_dbm"], rel=1e-12)
        assert s == pytest.approx(a["rssi_std_dbm"], rel=1e-7)
    assert summary["error_std_m"] == [a["error_std_m"] for a in
                                      sorted(agg, key=lambda r: r["distance_m"])]


def test_error_model_aggregates_follow_from_the_runs(runs):
    from trustloc.experiments.error_model import _central_moments

    rows, summary = runs["error-model"]
    run_rows, agg = _split(rows)
    cfg = TINY["error-model"]
    for name, key in (("range", "range_error"), ("combined", None)):
        mine = sorted((r for r in run_rows if r["quantity"] == name), key=lambda r: r["run"])
        assert [r["run"] for r in mine] == list(range(cfg["pdf_blocks"]))
        moments = {r["block"]: r for r in agg if r["kind"] == f"moments_{name}"}
        for r in mine:       # the block's moments, and its own statistics
            block = {k: v for k, v in moments[r["run"]].items()
                     if v is not None and k not in ("kind", "cell")}
            assert {k: r[k] for k in block} == block
            assert r["mean_m"] == pytest.approx(r["s1"] / r["n"])
        n = sum(r["n"] for r in mine)
        mean, var, c4 = _central_moments(*(sum(r[k] for r in mine)
                                           for k in ("s1", "s2", "s3", "s4")), n)
        if key:
            assert mean == pytest.approx(summary[f"{key}_mean_at_50m_mc"], rel=1e-12)
            assert np.sqrt(var) == pytest.approx(summary[f"{key}_std_at_50m_mc"], rel=1e-12)
            assert c4 / var**2 == pytest.approx(summary["range_error_kurtosis_at_50m_mc"],
                                                rel=1e-12)
        else:
            assert np.sqrt(var) == pytest.approx(summary["sigma_m_at_50m_mc"], rel=1e-12)
    cov = [r for r in run_rows if r["quantity"] == "coverage"]
    assert len(cov) == cfg["coverage_runs"] * len(cfg["coverages_m"])
    for a in (r for r in agg if r["kind"] == "coverage"):
        mine = [r for r in cov if r["coverage_m"] == a["coverage_m"]]
        assert sorted(r["run"] for r in mine) == list(range(cfg["coverage_runs"]))
        assert set(a) <= set(mine[0])
        m, s = _pooled([r["n"] for r in mine], [r["mc_mean_m"] for r in mine],
                       [r["mc_std_m"] for r in mine], ddof=0)
        assert sum(r["n"] for r in mine) == a["n"]
        assert m == pytest.approx(a["mc_mean_m"], rel=1e-9, abs=1e-12)
        assert s == pytest.approx(a["mc_std_m"], rel=1e-9)


def test_rp_gain_map_aggregates_follow_from_the_runs(runs):
    rows, _ = runs["rp-gain-map"]
    run_rows, agg = _split(rows)
    n = TINY["rp-gain-map"]["runs"]
    assert len(run_rows) == n * len(agg)
    for a in agg:
        mine = [r for r in run_rows if r["uploads"] == a["uploads"]]
        assert sorted(r["run"] for r in mine) == list(range(n))
        assert set(a) <= set(mine[0])
        ok = [r for r in mine if r["runs"] == 1]
        assert len(ok) == a["runs"]
        assert sum(r["n_dropped_runs"] for r in mine) == a["n_dropped_runs"]
        for k in ("gain_sum", "gain_sq_sum"):
            assert sum(r[k] for r in mine) == pytest.approx(a[k], rel=1e-9, abs=1e-12)
        for k in ("tad_error_m", "rp_error_m", "no_detection_error_m"):
            assert np.mean([r[k] for r in ok]) == pytest.approx(a[k], rel=1e-12)
        assert np.mean([r["mean_links"] for r in mine]) == pytest.approx(a["mean_links"])
    # common random numbers: every upload variant sees the same TAD error on run j
    for j in range(n):
        tad = {r["tad_error_m"] for r in run_rows if r["run"] == j and r["runs"] == 1}
        assert len(tad) <= 1


def test_optimal_attack_aggregates_follow_from_the_runs(runs):
    from trustloc.detectors.metrics import ConfusionCounts

    rows, summary = runs["optimal-attack"]
    run_rows, agg = _split(rows)
    n = TINY["optimal-attack"]["n_runs"]
    curve = [r for r in agg if r["kind"] == "curve"]
    assert curve
    for c in curve:
        mine = [r for r in run_rows if r.get("a_t") == c["a_t"] and r.get("mode") == c["mode"]
                and r.get("p_a") == c["p_a"]]
        assert sorted(r["run"] for r in mine) == list(range(n))
        ok = [r for r in mine if r["n_runs"] == 1]
        assert len(ok) == c["n_runs"]
        d = np.array([r["e_d_m"] for r in ok])
        assert d.mean() == pytest.approx(c["e_d_m"], rel=1e-9, abs=1e-12)
        if len(ok) > 1:
            assert d.std(ddof=1) / np.sqrt(len(ok)) == pytest.approx(c["e_d_se_m"], rel=1e-9)
        assert np.mean([r["e_m"] for r in ok]) == pytest.approx(c["e_m"], rel=1e-9, abs=1e-12)
        p_d, p_f = ConfusionCounts.sum_rows(mine).rates()
        assert p_d == pytest.approx(c["p_d"], nan_ok=True)
        assert p_f == pytest.approx(c["p_f"], nan_ok=True)
    for o in (r for r in agg if r["kind"] == "optimum"):
        base = {r["run"]: r["no_attack_error_tad_m"] for r in run_rows
                if r.get("mode") == o["mode"] and r["n_runs"] == 1}
        assert np.mean(list(base.values())) == pytest.approx(o["no_attack_error_tad_m"])
    rp_runs = [r for r in run_rows if "n_lying_uploaders" in r]
    for a in (r for r in agg if r["kind"] == "rp"):
        mine = [r for r in rp_runs if r["n_lying_uploaders"] == a["n_lying_uploaders"]]
        assert sorted(r["run"] for r in mine) == list(range(TINY["optimal-attack"]["rp_runs"]))
        assert set(a) - {"cell"} <= set(mine[0])
        assert sum(r["n_runs"] for r in mine) == a["n_runs"]
        for k in a:
            if k.endswith("_sum"):
                assert sum(r[k] for r in mine) == pytest.approx(a[k], rel=1e-9, abs=1e-12)
    assert summary["rp_attack"]["n_lying_uploaders"] == TINY["optimal-attack"][
        "rp_lying_uploaders"]
