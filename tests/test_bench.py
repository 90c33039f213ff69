"""``trustloc bench``: report structure (never timings) and the fused kernels' correctness."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from trustloc import bench
from trustloc.bench._timing import BenchConfig, yardsticks, yardsticks_path
from trustloc.cli import main as cli_main
from trustloc.errors import ConfigError

F = yardsticks()   # benchmarks/yardsticks.py of this checkout

ROW_KEYS = {"figure", "value", "unit", "baseline", "baseline_value", "ratio", "target",
            "meets_target"}


def _problems(rng, B=64, N=12, noise=1.0):
    truth = rng.uniform(-20, 20, (B, 3))
    a = truth[:, None, :] + rng.uniform(-40, 40, (B, N, 3))
    sig = rng.uniform(0.5, 2.0, (B, N))
    d = np.abs(np.linalg.norm(a - truth[:, None, :], axis=-1)
               + noise * sig * rng.standard_normal((B, N)))
    return truth, np.ascontiguousarray(a), d, sig


# -- the report ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def quick_report():
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = bench.main(quick=True, as_json=True)
    assert rc == 0
    return json.loads(buf.getvalue())


@pytest.mark.slow
def test_quick_json_has_every_benchmark_and_the_machine(quick_report):
    r = quick_report
    assert r["quick"] is True
    assert list(r["benchmarks"]) == list(bench.NAMES)
    for key in ("numba", "numpy", "scipy", "python", "numba_threads", "cpu_count", "kernels",
                "load_average_at_start"):
        assert key in r["meta"]
    assert r["config"]["repeats"] == bench.BenchConfig.quick().repeats
    for b in r["benchmarks"].values():
        assert {"name", "title", "available", "rows", "notes", "wall_s"} <= set(b)
        if not b["available"]:
            # "not available" (a part not written yet) is allowed; a crash is not
            assert b["reason"] and not b["reason"].startswith("failed"), b.get("traceback")
        for row in b["rows"]:
            assert ROW_KEYS <= set(row)
            assert isinstance(row["value"], float) and math.isfinite(row["value"])
            assert row["meets_target"] in (None, True, False)


def test_reproduce_entry_points_to_the_script(quick_report):
    b = quick_report["benchmarks"]["reproduce"]
    assert b["available"] is False and "time_reproduce.sh" in b["reason"]


def test_gn_rows_compare_with_fused_and_scipy_at_equal_accuracy(quick_report):
    b = quick_report["benchmarks"]["gn"]
    # every part exists now: an unavailable benchmark is a broken import, not a skip
    assert b["available"], b["reason"]
    figs = [row["figure"] for row in b["rows"]]
    assert figs[0] == "estimate(method='gn') per trial, 1 thread"
    assert sum("speed-up over scipy" in f for f in figs) == 4   # {default, tuned} x {1, all}
    multi = b["rows"][1]
    assert multi["figure"].endswith(f"{multi['threads']} threads")
    assert multi["identical_to_1_thread"] is True
    mse = [row for row in b["rows"] if row["figure"].startswith("MSE")]
    assert len(mse) == 3
    for row in b["rows"]:
        assert row["ratio"] > 0 and row["baseline_value"] > 0
    # equal accuracy: the library and both baselines reach the same ML estimate
    for row in mse:
        assert row["ratio"] == pytest.approx(1.0, rel=0.01)


def test_estimator_rows_do_the_same_arithmetic_as_the_library(quick_report):
    b = quick_report["benchmarks"]["estimators"]
    # every part exists now: an unavailable benchmark is a broken import, not a skip
    assert b["available"], b["reason"]
    rows = {row["figure"].split(" ")[0]: row for row in b["rows"]}
    assert {"ls", "wls", "l1", "gd"} <= set(rows)
    assert not any("failed" in note for note in b["notes"]), b["notes"]
    for m in ("ls", "wls"):
        assert rows[m]["max_abs_diff_m"] < 1e-8
    for m in ("l1", "gd", "magd_step"):
        if m not in rows:
            continue
        # identical iterates: a fused kernel that drifted from the library would show here
        assert rows[m]["same_iterations_fraction"] >= 0.99
        assert rows[m]["max_abs_diff_m"] < 1e-3


def test_swarm_rows_report_cost_growth_and_memory(quick_report):
    b = quick_report["benchmarks"]["swarm"]
    # every part exists now: an unavailable benchmark is a broken import, not a skip
    assert b["available"], b["reason"]
    sizes = sorted(bench.BenchConfig.quick().swarm_sizes)
    steps = [row for row in b["rows"] if "time per step" in row["figure"]]
    series = b["per_size"][0]["series"]             # gn on all threads, gn on 1, magd
    assert {"gn", "magd"} <= set(series)
    assert len(steps) == len(series) * len(sizes)
    for row in steps:
        assert row["extra_per_uav_us"] > 0 and row["peak_rss_mb"] > 0
        assert row["neighbors_s"] + row["links_s"] + row["solve_s"] == pytest.approx(
            row["value"], rel=0.5)
        assert 5.0 < row["mean_neighbors"] < 25.0
    slopes = [row for row in b["rows"] if row["figure"].startswith("growth exponent")]
    assert len(slopes) == len(series)
    assert all(row["target"] == "<= 1.1" for row in slopes)


def test_table_prints_a_line_per_benchmark(capsys):
    assert bench.main(quick=True, only=["reproduce"]) == 0
    out = capsys.readouterr().out
    assert "== reproduce" in out and "not available" in out


def test_a_failing_benchmark_is_reported_and_the_others_run(monkeypatch, capsys):
    def broken(*args, **kwargs):
        raise RuntimeError("estimator exploded (test)")

    monkeypatch.setattr(bench.static, "estimate", broken)
    report = bench.run(quick=True, only=["gn", "estimators", "reproduce"])
    for name in ("gn", "estimators"):
        res = report["benchmarks"][name]
        assert res["available"] is False
        assert "failed: RuntimeError: estimator exploded (test)" in res["reason"]
        assert "RuntimeError" in res["traceback"]
    assert "reproduce" in report["benchmarks"]
    print(bench.format_table(report))
    assert capsys.readouterr().out.count("   not available: ") >= 2


def test_unknown_benchmark_name_is_a_config_error(capsys):
    with pytest.raises(ConfigError, match="'--only' option must name benchmarks"):
        bench.run(only=["nope"])
    assert cli_main(["bench", "--only", "nope"]) == 1
    assert "--only" in capsys.readouterr().err


def test_growth_exponent_of_a_power_law():
    x = np.array([1e3, 1e4, 1e5])
    assert bench._slope(x, 3e-6 * x ** 1.1) == pytest.approx(1.1, abs=1e-12)


def test_swarm_step_localizes_every_uav():
    rng = np.random.default_rng(3)
    n = 400
    pos = rng.uniform(0, 1, (n, 3)) * np.array(bench._swarm_box(n, 15.0))
    t: dict = {}
    est, _, n_links = bench.swarm_step(pos, rng, solver="gn", timings=t)
    assert est.position_m.shape == (n, 3) and set(t) == {"neighbors", "links", "solve"}
    assert 5 * n < n_links < 25 * n
    err = np.linalg.norm(est.position_m - pos, axis=1)[est.usable]
    assert np.median(err) < 10.0   # RSSI ranges, ~15 neighbours: metres, not tens
    est2, state, _ = bench.swarm_step(pos, rng, solver="magd")
    assert state is not None and est2.position_m.shape == (n, 3)


# -- fused kernels vs their NumPy references ------------------------------------------------
def test_ls_fused_matches_reference_and_is_exact_without_noise(rng):
    truth, a, d, sig = _problems(rng)
    pos = np.empty((len(d), 3))
    for w in (np.ones_like(d), 1.0 / sig):
        F.ls_fused(a, d, w, pos)
        np.testing.assert_allclose(pos, F.ls_numpy(a, d, w), rtol=0, atol=1e-9)
    d0 = np.linalg.norm(a - truth[:, None, :], axis=-1)
    F.ls_fused(a, d0, np.ones_like(d0), pos)
    np.testing.assert_allclose(pos, truth, rtol=0, atol=1e-8)


def test_gn_fused_matches_reference_and_is_exact_without_noise(rng):
    truth, a, d, sig = _problems(rng)
    pos = np.empty((len(d), 3))
    w = 1.0 / sig ** 2
    F.gn_fused(a, d, w, 6, pos)
    np.testing.assert_allclose(pos, F.gn_numpy(a, d, w, 6), rtol=0, atol=1e-8)
    d0 = np.linalg.norm(a - truth[:, None, :], axis=-1)
    F.gn_fused(a, d0, w, 6, pos)
    np.testing.assert_allclose(pos, truth, rtol=0, atol=1e-8)


def test_gn_fused_reaches_the_weighted_ml_stationary_point(rng):
    _, a, d, sig = _problems(rng)
    pos = np.empty((len(d), 3))
    w = 1.0 / sig ** 2
    F.gn_fused(a, d, w, 15, pos)   # undamped GN: linear rate on large-residual trials
    diff = pos[:, None, :] - a
    rr = np.linalg.norm(diff, axis=-1)
    grad = np.einsum("bn,bnk->bk", w * (rr - d) / rr, diff)
    assert np.max(np.abs(grad)) < 1e-6


def test_admm_fused_matches_reference(rng):
    _, a, d, _ = _problems(rng)
    pos = np.empty((len(d), 3))
    it = np.empty(len(d), np.int64)
    F.admm_fused(a, d, 0.3, 300, 1e-3, pos, it)
    p_ref, k_ref = F.admm_numpy(a, d, 0.3, 300, 1e-3)
    np.testing.assert_array_equal(it, k_ref)
    np.testing.assert_allclose(pos, p_ref, rtol=0, atol=1e-7)
    assert 1 < it.mean() < 300


def test_gd_fused_matches_reference_and_descends(rng):
    _, a, d, _ = _problems(rng)
    pos = np.empty((len(d), 3))
    it = np.empty(len(d), np.int64)
    F.gd_fused(a, d, 1.5, 0.8, 50, 1e-5, pos, it)
    p_ref, k_ref = F.gd_numpy(a, d, 1.5, 0.8, 50, 1e-5)
    np.testing.assert_array_equal(it, k_ref)
    np.testing.assert_allclose(pos, p_ref, rtol=0, atol=1e-9)

    def f(p):
        return np.abs(np.linalg.norm(p[:, None, :] - a, axis=-1) - d).sum(-1)

    assert np.all(f(pos) <= f(a.mean(1)) + 1e-12)


@pytest.mark.parametrize("step_per_anchor", [False, True])
def test_magd_step_fused_matches_reference_and_leaves_no_trace_in_reference_inputs(
        rng, step_per_anchor):
    truth, a, d, sig = _problems(rng)
    B = len(d)
    mu = 0.1 * rng.standard_normal(d.shape)
    phi = 5
    state = {"pos": truth + rng.normal(0, 2, (B, 3)), "alpha": rng.uniform(1, 10, B),
             "lsum": rng.uniform(1, 3, B), "lcnt": np.full(B, 2, np.int64),
             "vsum": rng.uniform(0.5, 2, B), "vcnt": np.full(B, 2, np.int64),
             "win": rng.uniform(0.8, 1.2, (B, phi)), "wcnt": np.full(B, 2, np.int64)}
    sc = (5.0, 0.5, 0.05, 1e-5, 1e-8, 30, 0.3, 1.3, 50.0, 1e-6, step_per_anchor)
    before = {k: v.copy() for k, v in state.items()}
    ref = F.magd_step_numpy(a, d, mu, sig, *state.values(), *sc)
    for k, v in state.items():
        np.testing.assert_array_equal(v, before[k])
    out = (np.empty((B, 3)), np.empty(B), np.empty(B, np.int64), np.empty(B))
    st = {k: v.copy() for k, v in state.items()}
    F.magd_step_fused(a, d, mu, sig, *st.values(), *sc, *out)
    np.testing.assert_allclose(out[0], ref[0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(out[1], ref[1], rtol=1e-12, atol=0)
    np.testing.assert_array_equal(out[2], ref[2])
    np.testing.assert_allclose(out[3], ref[3], rtol=1e-12, atol=0)
    for got, want in zip((st["lsum"], st["lcnt"], st["vsum"], st["vcnt"], st["win"],
                          st["wcnt"]), ref[4:]):
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=0)
    # the step moves the estimates towards the truth
    assert np.mean(np.linalg.norm(out[0] - truth, axis=1)) < np.mean(
        np.linalg.norm(state["pos"] - truth, axis=1))


def test_yardsticks_live_with_the_benchmarks_and_import_nothing_of_the_library():
    path = yardsticks_path()
    assert path.parts[-2:] == ("benchmarks", "yardsticks.py")
    src = path.read_text()
    assert "trustloc" not in "".join(line for line in src.splitlines()
                                     if line.startswith(("import", "from")))
    assert "from ." not in src


def test_without_the_yardsticks_their_benchmarks_are_reported_unavailable(monkeypatch,
                                                                          tmp_path):
    """An installed package without a checkout: the yardstick rows are absent, the bench
    says why and goes on with the others."""
    import sys

    monkeypatch.setenv("TRUSTLOC_BENCHMARKS", str(tmp_path))
    monkeypatch.delitem(sys.modules, "trustloc_yardsticks", raising=False)
    cfg = BenchConfig.quick()
    rep = bench.run(only=["gn", "reproduce"], config=cfg)
    gn = rep["benchmarks"]["gn"]
    assert gn["available"] is False and "yardsticks" in gn["reason"]
    assert str(tmp_path) in gn["reason"]
    assert "time_reproduce.sh" in rep["benchmarks"]["reproduce"]["reason"]   # still ran
