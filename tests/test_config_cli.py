"""Configuration on the command line: config show, --set, --config, stale cells, summaries."""

from __future__ import annotations

import json
import tomllib

import pytest

from trustloc.cli import main
from trustloc.commands.config import effective_configs
from trustloc.config import from_dict, to_dict
from trustloc.errors import ConfigError
from trustloc.experiments import get
from trustloc.runner.sweep import run_experiment

SMALL = ["n_rep=5", "distances_m=[10.0, 20.0, 30.0, 40.0]", "n_blocks=2"]


def test_config_show_prints_the_full_effective_tree_as_toml(capsys):
    assert main(["config", "show", "detector-comparison", "--set", "runs=3",
                 "--set", 'scenario.ranging.log_base="10"',
                 "--set", 'detector_params.tad.cdf_reading="two_sided"']) == 0
    text = capsys.readouterr().out
    data = tomllib.loads(text)
    exp = get("detector-comparison")
    cfg = from_dict(exp.config_class, data)       # the printed tree reads back, whole
    assert cfg.runs == 3
    assert cfg.scenario.ranging.log_base == "10"
    assert cfg.detector_params.tad.cdf_reading == "two_sided"
    assert to_dict(cfg) == to_dict(exp.config(sets={"runs": 3,
                                                   "scenario.ranging.log_base": "10",
                                                   "detector_params.tad.cdf_reading":
                                                       "two_sided"}))
    assert "[reading]" in text and "# grid (swept keys)" in text


def test_config_show_keys_lists_constraints(capsys):
    assert main(["config", "show", "ranging-error", "--keys"]) == 0
    out = capsys.readouterr().out
    assert "ranging.log_base = 'e' [reading]  (choices=('e', '10'))" in out
    assert "n_rep = 1000  (ge=2)" in out


@pytest.mark.parametrize("args, match", [
    (["--set", "ranging.log_bse=10"], "unknown config key 'ranging.log_bse' "
                                      r"\(did you mean 'log_base'\?\)"),
    (["--set", "ranging.n_p=-1"], "config key 'ranging.n_p' must be a number > 0. Got -1"),
    (["--set", "n_rep=2.5"], "config key 'n_rep' must be an integer >= 2. Got 2.5"),
    (["--set", "n_rep"], "'--set' takes KEY=VALUE"),
])
def test_bad_overrides_are_one_line_errors(args, match, capsys):
    import re

    assert main(["config", "show", "ranging-error", *args]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and re.search(match, err), err


def test_config_files_merge_in_order_then_sets(tmp_path):
    a = tmp_path / "a.toml"
    b = tmp_path / "b.toml"
    a.write_text("n_rep = 7\n[ranging]\nn_p = 2.0\n")
    b.write_text("[ranging]\nn_p = 2.5\n")
    cfg = effective_configs(["ranging-error"], quick=False, files=[a, b],
                            sets=["n_rep=9"])["ranging-error"]
    assert (cfg.n_rep, cfg.ranging.n_p) == (9, 2.5)


def test_reproduce_applies_a_key_to_every_experiment_that_has_it():
    ids = ["ranging-error", "error-model", "crlb-coverage"]
    cfgs = effective_configs(ids, quick=True, sets=['ranging.log_base="10"'], strict=False)
    assert {c.ranging.log_base for c in cfgs.values()} == {"10"}
    # an experiment-id table applies to that experiment only
    cfgs = effective_configs(ids, quick=True, strict=False,
                             files=[{"ranging-error": {"n_rep": 11}}])
    assert cfgs["ranging-error"].n_rep == 11
    with pytest.raises(ConfigError, match="exists in none of the experiments"):
        effective_configs(ids, quick=True, sets=["no_such_key=1"], strict=False)


def test_changed_settings_never_reuse_cells_and_old_ones_are_set_aside(tmp_path, capsys):
    r1 = run_experiment("ranging-error", out=tmp_path, quiet=True, plot=False, workers=1,
                        sets=SMALL)
    again = run_experiment("ranging-error", out=tmp_path, quiet=True, plot=False, workers=1,
                           sets=SMALL)
    assert again.n_resumed == again.n_cells == 2          # same settings: resumed
    capsys.readouterr()
    r2 = run_experiment("ranging-error", out=tmp_path, quiet=True, plot=False, workers=1,
                        sets=[*SMALL, "ranging.n_p=2.0"])
    err = capsys.readouterr().err
    assert r2.n_resumed == 0 and "2 stored cell(s)" in err and "set aside" in err
    assert err.count("\n") == 1
    aside = list((tmp_path / "ranging-error" / "set-aside").glob("*/*.json"))
    assert len(aside) == 2                                # never deleted, never mixed
    assert r1.summary["error_std_per_m"] != r2.summary["error_std_per_m"]
    s = json.loads((tmp_path / "ranging-error" / "summary.json").read_text())
    assert s["effective_config"]["ranging"]["n_p"] == 2.0
    assert s["_meta"]["config_fingerprint"]
    toml = tomllib.loads((tmp_path / "ranging-error" / "config.toml").read_text())
    assert toml["ranging"]["n_p"] == 2.0


def test_worker_processes_run_one_kernel_thread_each(monkeypatch):
    """N worker processes x every core would oversubscribe: workers get one thread each,
    unless the user chose TRUSTLOC_THREADS."""
    from trustloc.runner.sweep import _worker_env

    monkeypatch.delenv("TRUSTLOC_THREADS", raising=False)
    assert _worker_env() == {"TRUSTLOC_THREADS": "1"}
    monkeypatch.setenv("TRUSTLOC_THREADS", "3")
    assert _worker_env() == {"TRUSTLOC_THREADS": "3"}


def test_one_file_serves_run_and_reproduce():
    """Experiment-id tables: the run of one experiment takes its own table, ignores the
    others' (they name experiments, not unknown keys)."""
    table = {"ranging-error": {"n_rep": 13}, "crlb-coverage": {"n_rep": 7}}
    cfg = effective_configs(["ranging-error"], quick=False, files=[table])["ranging-error"]
    assert cfg.n_rep == 13
    with pytest.raises(ConfigError, match="unknown config key 'n_rpe'"):
        effective_configs(["ranging-error"], quick=False,
                          files=[{"ranging-error": {"n_rpe": 1}}])
