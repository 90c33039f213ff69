"""``trustloc simulate``: the SimulationConfig schema, the sweep, the statistics, the examples.

The examples of ``examples/*.toml`` are run (small: ``--quick`` and shortened worlds); the
bad configurations must fail in one line naming the key path, before the output folder
exists.
"""

from __future__ import annotations

import json
import pickle
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from trustloc import cli
from trustloc.config import from_dict, to_toml, with_overrides
from trustloc.experiments import all_experiments, get
from trustloc.experiments.scenario import SimulationConfig, point_statistics

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
#: (example, --set overrides that keep its smoke run small)
SMOKE = {
    "clean_swarm_magd.toml": ["scenario.duration_s=1.0"],
    "stalking_real_flight.toml": ["stalking.n_steps=10"],
    "sweep_rate_detector.toml": ["scenario.duration_s=1.0"],
}
#: 1 run x 2 blocks: two runs, so that every standard error exists
SMALL = ["runs=1", "blocks=2"]
TINY = {"scenario": {"n_anchors": 30, "n_malicious": 9, "duration_s": 1.0,
                     "target_motion": "synthetic"},
        "runs": 2, "blocks": 1}


def _main(argv, capsys):
    rc = cli.main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(SMOKE))
def test_example_runs(name, tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["simulate", "--config", str(EXAMPLES / name), "--out", str(out),
            "--workers", "1", "--quiet"]
    argv += [x for s in SMOKE[name] + SMALL for x in ("--set", s)]
    plot = name.startswith("sweep")
    if not plot:
        argv.append("--no-plot")
    rc, stdout, err = _main(argv, capsys)
    assert rc == 0, err
    assert "Traceback" not in err
    summary = json.loads((out / "summary.json").read_text())
    cfg = get("simulate").config(files=[EXAMPLES / name], sets=SMOKE[name] + SMALL)
    assert summary["n_points"] == len(cfg.points()) == len(summary["points"])
    # the effective configuration, sweep included, is embedded and rebuilds the same tree
    assert from_dict(SimulationConfig, summary["effective_config"]) == cfg
    for p in summary["points"]:
        for d, s in p["detectors"].items():
            for k in ("error_mean_m", "error_median_m", "error_p95_m"):
                assert s[k] is not None and s[k] > 0, (d, k)
                assert s[f"{k}_se"] is not None and s[f"{k}_se"] >= 0, (d, k)
            assert s["error_median_m"] <= s["error_p95_m"]
            assert s["runs"] == 2
            has_det = d not in ("none", "no_attack")
            assert ("P_f" in s) == has_det
            if has_det:
                assert 0.0 <= s["P_f"] <= 1.0 and s["P_f_se"] is not None
    rows = (out / "results.csv").read_text().splitlines()
    assert rows[0].startswith("kind,") and len(rows) > 10
    assert (out / "config.toml").is_file() and (out / "report.html").is_file()
    if name.startswith("stalking"):
        dets = summary["points"][0]["detectors"]
        assert list(dets) == ["no_attack", "none", "tad", "tad_rp",
                              "tad_rp_falsified_reputation"]
        assert dets["tad"]["P_d"] is not None and 0 < dets["tad"]["P_d"] <= 1
    if plot:
        assert {"error_over_time.png", "error_cdf.png"} <= {p.name for p in out.iterdir()}
        labels = [p["label"] for p in summary["points"]]
        assert labels[:2] == ["attack.rate=0.2, detectors=none",
                              "attack.rate=0.2, detectors=tad"]
    assert "mean" in stdout and str(out) in stdout


BAD = [
    ("runz = 3\n", "unknown config key 'runz' (did you mean 'runs'?)"),
    ('kind = "stalking"\n[scenario]\nn_anchors = 50\n',
     "line 3: config key 'scenario.n_anchors' is not read with kind = 'stalking'"),
    ('[sweep]\n"attack.rate" = [0.5, 2.0]\n',
     "config key 'sweep.attack.rate' must give valid configurations: at sweep point 1 "
     "(attack.rate=2), config key 'attack.rate' must be a number >= 0 and <= 1. Got 2.0"),
    ("[sweep]\nattack.rat = [0.5]\n", "'sweep.attack.rat' must name a key of the "
                                      "configuration (did you mean 'attack.rate'?)"),
    ('[sweep]\ndetectors = ["tad", "tadd"]\n', "Got 'tadd' at detectors[0] instead (did "
                                               "you mean 'tad'?)"),
    ("[sweep]\nblocks = [1, 2]\n", "config key 'sweep.blocks' must be a key other than"),
    ('[sweep]\n"attack.rate" = 0.5\n', "'sweep.attack.rate' must be a non-empty list"),
    ("[scenario]\ntrajectory_path = 'no/such/flight.csv'\n",
     "config key 'scenario.trajectory_path' must be a trajectory file"),
]


@pytest.mark.parametrize("text,expected", BAD, ids=[b[1][:30] for b in BAD])
def test_bad_config_one_line_nothing_written(text, expected, tmp_path, capsys):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    out = tmp_path / "out"
    rc, stdout, err = _main(["simulate", "--config", str(f), "--out", str(out), "--quiet"],
                            capsys)
    assert rc == 1
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert expected in err, err
    assert not out.exists()


def test_bad_set_and_missing_config(tmp_path, capsys):
    out = tmp_path / "out"
    rc, _, err = _main(["simulate", "--config", str(EXAMPLES / "clean_swarm_magd.toml"),
                        "--set", "attack.rate=1.5", "--out", str(out)], capsys)
    assert rc == 1 and "config key 'attack.rate' must be a number >= 0 and <= 1" in err
    assert not out.exists()
    rc, _, err = _main(["simulate", "--out", str(out)], capsys)
    assert rc == 1 and "needs '--config FILE.toml'" in err
    assert not out.exists()


def test_default_out_dir_and_resume(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    f = tmp_path / "my_scenario.toml"
    f.write_text(to_toml(from_dict(SimulationConfig, TINY)))
    argv = ["simulate", "--config", str(f), "--workers", "1", "--quiet", "--no-plot"]
    rc, out1, err = _main(argv, capsys)
    assert rc == 0, err
    d = tmp_path / "results" / "my_scenario"
    first = json.loads((d / "summary.json").read_text())
    rc, out2, err = _main(argv, capsys)
    assert rc == 0 and "(1 resumed)" in out2
    second = json.loads((d / "summary.json").read_text())
    assert first["points"] == second["points"]


def test_hidden_from_list_found_by_id(capsys):
    assert "simulate" not in all_experiments()
    assert "simulate" in all_experiments(include_hidden=True)
    assert get("simulate").hidden
    rc, out, _ = _main(["list"], capsys)
    assert rc == 0 and not any(line.startswith("simulate ") for line in out.splitlines())


# -- the sweep ------------------------------------------------------------------------------
def test_sweep_is_the_cartesian_product_in_order():
    cfg = from_dict(SimulationConfig, {"sweep": {"attack.rate": [0.1, 0.2],
                                                 "detectors": ["none", ["tad", "wdoc"]],
                                                 "attack": {"mode": ["bias", "jamming"]}}})
    pts = cfg.points()
    assert len(pts) == 8
    assert [tuple(s.values()) for s, _ in pts][:3] == [
        (0.1, ("none",), "bias"), (0.1, ("none",), "jamming"), (0.1, ("tad", "wdoc"), "bias")]
    for sets, p in pts:   # each point is a full configuration carrying its values
        assert p.attack.rate == sets["attack.rate"] and p.attack.mode == sets["attack.mode"]
        assert p.detectors == sets["detectors"] and not p.sweep
        assert p.scenario == cfg.scenario
    # nested tables and quoted dotted keys are the same sweep
    nested = from_dict(SimulationConfig, tomllib.loads(
        '[sweep.attack]\nrate = [0.1, 0.2]\nmode = ["bias", "jamming"]\n'
        '[sweep]\ndetectors = ["none", ["tad", "wdoc"]]\n'))
    assert {k: v for k, v in nested.sweep.items()} == dict(cfg.sweep)
    # the TOML round trip, pickling and hashing keep the sweep
    assert from_dict(SimulationConfig, tomllib.loads(to_toml(cfg))) == cfg
    assert pickle.loads(pickle.dumps(cfg)) == cfg and hash(cfg) == hash(replace(cfg))
    with pytest.raises(TypeError):
        cfg.sweep["runs"] = (1,)


def test_sweep_merges_files_key_by_key_and_set(tmp_path):
    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    a.write_text('runs = 5\n[sweep]\n"attack.rate" = [0.1, 0.2]\ndetectors = ["none"]\n')
    b.write_text('[sweep.attack]\nrate = [0.3]\n')
    exp = get("simulate")
    cfg = exp.config(files=[a, b], sets=["sweep.runs=[1, 3]"])
    assert dict(cfg.sweep) == {"attack.rate": (0.3,), "detectors": ("none",), "runs": (1, 3)}
    quick = exp.config(quick=True, files=[a, b], sets=["sweep.runs=[1, 3]"])
    assert quick.runs == 2 and quick.blocks == 2 and quick.sweep["runs"] == (1, 2)


def test_points_differing_in_detectors_share_the_worlds():
    """A swept detector sees exactly the worlds of the same detector listed together."""
    exp = get("simulate")
    base = {**TINY, "attack": {"mode": "bias"}}
    together = from_dict(SimulationConfig, {**base, "detectors": ["none", "tad"]})
    swept = from_dict(SimulationConfig, {**base, "sweep": {"detectors": ["none", "tad"]}})

    def errors(cfg, point_of):
        rows = exp.run_cell({"block": 0}, np.random.default_rng(7), cfg)
        return {d: [r["error_m"] for r in rows if r["kind"] == "step" and r["detector"] == d
                    and r["point"] == point_of[d]] for d in ("none", "tad")}

    a = errors(together, {"none": 0, "tad": 0})
    b = errors(swept, {"none": 0, "tad": 1})
    for d in a:   # NaN (a step without an estimate) equals NaN here
        np.testing.assert_array_equal(a[d], b[d])
    assert len(a["tad"]) == 20 and not np.array_equal(a["none"], a["tad"], equal_nan=True)
    # and a swept attack rate keeps the world: the clean column's errors do not change
    rate = from_dict(SimulationConfig, {**base, "sweep": {"attack.rate": [0.0, 0.9]},
                                        "detectors": ["none"]})
    rows = exp.run_cell({"block": 0}, np.random.default_rng(7), rate)
    e0 = [r["error_m"] for r in rows if r["kind"] == "step" and r["point"] == 0]
    clean = with_overrides(rate, overrides={"sweep": {}, "attack": {"mode": "none"}})
    rows_c = exp.run_cell({"block": 0}, np.random.default_rng(7), clean)
    np.testing.assert_array_equal(e0, [r["error_m"] for r in rows_c if r["kind"] == "step"])


# -- statistics -----------------------------------------------------------------------------
def test_point_statistics_against_direct_computation():
    rng = np.random.default_rng(3)
    err = rng.gamma(2.0, 1.0, (40, 30))
    err[5, 3] = np.nan                        # a failed step: counted, left out
    counts = rng.integers(0, 50, (40, 4))
    st = point_statistics(err, counts)
    v = err[np.isfinite(err)]
    assert st["error_mean_m"] == pytest.approx(v.mean(), rel=1e-12)
    assert st["error_median_m"] == pytest.approx(np.median(v), rel=1e-12)
    assert st["error_p95_m"] == pytest.approx(np.percentile(v, 95), rel=1e-12)
    tp, fn, fp, tn = counts.sum(axis=0)
    assert st["P_d"] == pytest.approx(tp / (tp + fn)) and st["P_f"] == pytest.approx(
        fp / (fp + tn))
    assert st["failed_steps"] == 1 and st["runs"] == 40 and st["steps"] == 1200
    # the bootstrap SE of the mean is the analytic SE over run means within 25 %
    # (200 resamples: ~5 % sampling error; the runs here are i.i.d.)
    analytic = np.nanmean(err, axis=1).std(ddof=1) / np.sqrt(40)
    assert 0.75 < st["error_mean_m_se"] / analytic < 1.25
    one = point_statistics(err[:1], None)
    assert one["error_mean_m_se"] is None and "P_d" not in one
    assert point_statistics(np.full((3, 4), np.nan), None)["error_mean_m"] is None


def test_run_counts_agree_with_step_counts():
    from trustloc.attacks import TAB_SETUP2
    from trustloc.experiments._configs import DetectorsConfig
    from trustloc.sim.security import (
        SecurityScenario,
        StalkingScenario,
        simulate_security,
        simulate_stalking,
    )

    scn = SecurityScenario(n_anchors=30, n_malicious=9, duration_s=1.0,
                           target_motion="synthetic")
    dp = DetectorsConfig()
    res = simulate_security(scn, {"a": TAB_SETUP2}, {"tad": dp.factory("tad")}, 3,
                            np.random.default_rng(1))
    for k in ("tp", "fn", "fp", "tn"):
        assert getattr(res.run_counts["tad"], k).sum() == getattr(res.counts["tad"], k).sum()
    st = StalkingScenario(base=replace(scn, n_malicious=0), n_steps=8)
    res = simulate_stalking(st, replace(TAB_SETUP2, mode="bias", strategy="stalking"), 2,
                            np.random.default_rng(2))
    falsified = {k: c.tp + c.fn for k, c in res.counts.items() if k != "no_attack"}
    first = next(iter(falsified.values()))
    assert first.sum() > 0 and all((v == first).all() for v in falsified.values())
    assert res.counts["no_detection"].tp.sum() == 0
    assert (res.counts["no_attack"].tp + res.counts["no_attack"].fn).sum() == 0


def test_plugin_detector_runs_as_a_column():
    """A detector registered by a plug-in is a valid name and gets its own rows."""
    from trustloc.detectors import Detector
    from trustloc.plugins import register_detector, registry

    @register_detector("sim_test_flag_all")
    class FlagAll(Detector):      # weights 1, flags every link: P_f = P_d = 1
        name = "sim_test_flag_all"

        def update(self, state, links, position_m, ctx):
            return links.mask.copy(), state

    try:
        cfg = from_dict(SimulationConfig, {**TINY, "attack": {"mode": "bias"},
                                           "detectors": ["none", "sim_test_flag_all"]})
        exp = get("simulate")
        rows = exp.run_cell({"block": 0}, np.random.default_rng(0), cfg)
        st = exp.summarize(rows, cfg)["points"][0]["detectors"]["sim_test_flag_all"]
        assert st["P_d"] == 1.0 and st["P_f"] == 1.0
    finally:
        registry("detector").remove("sim_test_flag_all")
    with pytest.raises(Exception, match="sim_test_flag_all"):
        from_dict(SimulationConfig, {"detectors": ["sim_test_flag_all"]})


def test_tracker_key_selects_the_localizer():
    """``tracker`` reaches the simulation: another localizer, other errors on the same
    world; its parameter table is read (a changed Gauss–Newton iteration cap changes them)."""
    exp = get("simulate")

    def mean_error(**over):
        cfg = from_dict(SimulationConfig, {**TINY, **over})
        rows = exp.run_cell({"block": 0}, np.random.default_rng(5), cfg)
        return exp.summarize(rows, cfg)["points"][0]["detectors"]["none"]["error_mean_m"]

    magd, gn = mean_error(), mean_error(tracker="gn")
    assert np.isfinite(magd) and np.isfinite(gn) and magd != gn
    assert mean_error(tracker="gn", tracker_params={"gn": {"max_iter": 1}}) != gn
    with pytest.raises(Exception, match="did you mean 'magd'"):
        from_dict(SimulationConfig, {"tracker": "mgad"})
