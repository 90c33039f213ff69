"""Runner: per-cell seeds, the store, the executor's options, outputs and progress."""

from __future__ import annotations

import _exp_fixture as selftest  # registers "selftest-sweep" (tests/_exp_fixture.py)
import numpy as np
import pytest

from trustloc.errors import ConfigError
from trustloc.experiments import all_experiments, get
from trustloc.runner import Executor, RunResult, load_results, run_experiment
from trustloc.runner.seeds import cell_rng, cell_seed_sequence, experiment_key
from trustloc.runner.store import CellStore, atomic_write_text, cell_key, dumps
from trustloc.runner.sweep import _rows_to_csv, _run_cell_task

EXP = "selftest-sweep"


@pytest.fixture(autouse=True)
def _no_sleep(monkeypatch):
    monkeypatch.setenv(selftest.SelfTestSweep.sleep_env, "0")


# -- seeds --------------------------------------------------------------------------------
@pytest.mark.slow
def test_experiment_key_is_stable_across_processes():
    """crc32, not Python's salted hash(): the same key under any PYTHONHASHSEED."""
    import os
    import subprocess
    import sys

    code = "from trustloc.runner.seeds import experiment_key as k; print(k('selftest-sweep'))"
    keys = {subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           env=dict(os.environ, PYTHONHASHSEED=h), check=True).stdout.strip()
            for h in ("1", "2")}
    assert keys == {str(experiment_key(EXP))}


def test_cell_streams_differ_between_cells_seeds_and_experiments():
    draws = {}
    for seed in (0, 1):
        for exp in ("a", "b"):
            for i in range(3):
                draws[(seed, exp, i)] = cell_rng(seed, exp, i).integers(0, 2**63, size=4)
    values = [tuple(v) for v in draws.values()]
    assert len(set(values)) == len(values)


def test_cell_stream_is_a_pure_function_of_seed_experiment_and_index():
    a = cell_rng(7, EXP, 5).normal(size=8)
    _ = cell_rng(7, EXP, 4).normal(size=100)  # another cell in between changes nothing
    b = cell_rng(7, EXP, 5).normal(size=8)
    np.testing.assert_array_equal(a, b)
    ss = cell_seed_sequence(7, EXP, 5)
    assert ss.entropy == 7 and ss.spawn_key == (experiment_key(EXP), 5)


# -- store ---------------------------------------------------------------------------------
def test_cell_key_depends_on_every_setting():
    base = cell_key(EXP, 3, {"a": 1}, 0, False)
    assert base.startswith("00003-") and len(base) == 6 + 16
    others = {cell_key(EXP, 4, {"a": 1}, 0, False), cell_key(EXP, 3, {"a": 2}, 0, False),
              cell_key(EXP, 3, {"a": 1}, 1, False), cell_key(EXP, 3, {"a": 1}, 0, True),
              cell_key("other", 3, {"a": 1}, 0, False)}
    assert base not in others and len(others) == 5
    assert cell_key(EXP, 3, {"a": 1, "b": 2}, 0, False) == cell_key(EXP, 3, {"b": 2, "a": 1},
                                                                   0, False)


def test_atomic_write_leaves_no_temp_file_and_replaces(tmp_path):
    p = tmp_path / "sub" / "x.json"
    atomic_write_text(p, "one")
    atomic_write_text(p, "two")
    assert p.read_text() == "two"
    assert sorted(q.name for q in p.parent.iterdir()) == ["x.json"]


def test_atomic_write_failure_keeps_old_file_and_cleans_temp(tmp_path, monkeypatch):
    import os

    p = tmp_path / "x.json"
    atomic_write_text(p, "old")

    def boom(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError, match="disk full"):
        atomic_write_text(p, "new")
    assert p.read_text() == "old"
    assert [q.name for q in tmp_path.iterdir()] == ["x.json"]


def test_store_round_trip_keeps_key_order_and_numpy_scalars(tmp_path):
    store = CellStore(tmp_path)
    rec = {"rows": [{"z": np.float64(0.1), "a": np.int64(3), "m": np.bool_(True),
                     "nan": float("nan")}]}
    back = store.put("00000-k", rec)
    got = store.get("00000-k")
    assert list(got["rows"][0]) == ["z", "a", "m", "nan"] == list(back["rows"][0])
    assert got["rows"][0]["z"] == 0.1 and got["rows"][0]["a"] == 3
    assert got["rows"][0]["m"] is True and np.isnan(got["rows"][0]["nan"])
    # sorted form used for hashing (the old check, json.loads(...) of a non-empty dict, was
    # always true)
    assert dumps({"b": 1, "a": 2}) == '{"a": 2, "b": 1}'
    assert dumps({"b": 1, "a": 2}, sort_keys=False) == '{"b": 1, "a": 2}'
    assert dumps({"x": np.float64(0.5), "n": np.int64(3)}) == '{"n": 3, "x": 0.5}'


def test_dumps_rejects_unknown_objects():
    with pytest.raises(TypeError, match="not JSON serialisable"):
        dumps({"x": object()})


# -- executor options -------------------------------------------------------------------------
@pytest.mark.parametrize("kw, match", [
    ({"backend": "spark"}, "'backend' parameter of Executor must be one of"),
    ({"workers": 0}, "'workers' parameter of Executor must be an integer >= 1"),
    ({"workers": 1.5}, "'workers' parameter of Executor must be an integer >= 1"),
    ({"scheduler": "tcp://127.0.0.1:8786"}, "needs backend='dask'"),
])
def test_executor_rejects_bad_options(kw, match):
    with pytest.raises(ConfigError, match=match):
        Executor(**kw)


def test_executor_defaults_to_all_usable_cores():
    import os

    ex = Executor()
    assert ex.workers == len(os.sched_getaffinity(0))


@pytest.mark.parametrize("seed", [-1, 1.5, True, "0"])
def test_run_experiment_rejects_bad_seed(seed, tmp_path):
    # a library error in library words (no CLI option names)
    with pytest.raises(ConfigError, match="'seed' parameter of run_experiment must be a "
                                          "non-negative integer"):
        run_experiment(EXP, seed=seed, out=tmp_path, quiet=True)


def test_private_experiment_is_not_discovered_but_registered_on_import():
    # tests/_exp_fixture.py is not in the package; importing it (done above) registers it
    assert EXP in all_experiments()
    assert get(EXP).id == EXP


def test_worker_task_imports_the_experiment_module():
    exp = get(EXP)
    idx, rows = _run_cell_task(EXP, 2, {"loc": 0.0, "block": 2, "n": 2}, 0,
                               "_exp_fixture", exp.config())
    assert idx == 2 and len(rows) == 2
    expect = exp.run_cell({"loc": 0.0, "block": 2, "n": 2}, cell_rng(0, EXP, 2), exp.config())
    assert rows == expect


# -- outputs -----------------------------------------------------------------------------------
def test_run_writes_layout_and_load_results_round_trips(tmp_path):
    res = run_experiment(EXP, out=tmp_path, quick=True, seed=3, workers=1, quiet=True)
    assert isinstance(res, RunResult)
    assert res.out_dir == tmp_path / EXP
    n_cells = len(get(EXP).cells(get(EXP).config(quick=True)))
    assert res.n_cells == n_cells == len(list((res.out_dir / "cells").glob("*.json")))
    rows, summary = load_results(res.out_dir)
    assert len(rows) == len(res.rows) == summary["n_rows"]
    assert summary["_meta"]["seed"] == 3 and summary["_meta"]["quick"] is True
    assert summary["_meta"]["n_cells"] == n_cells
    # cell order, not completion order; floats survive the CSV exactly (repr)
    assert [r["cell"] for r in rows] == sorted(r["cell"] for r in rows)
    assert [r["value"] for r in rows] == [r["value"] for r in res.rows]
    # column types come from results.schema.json: booleans read back as booleans
    assert {type(r["ok"]) for r in rows} == {bool}
    assert [r["ok"] for r in rows] == [r["ok"] for r in res.rows]
    assert all(type(r["tag"]) is int and type(r["value"]) is float for r in rows)


def test_load_results_types_come_from_the_schema(tmp_path):
    """A text column of digits stays text, a missing cell is None, and a folder without a
    schema (an older run) is read by guessing."""
    import json

    from trustloc.runner.sweep import SCHEMA_NAME, _rows_to_csv, _schema_json, column_types

    rows = [{"label": "007", "x": 1, "y": 0.5, "flag": True},
            {"label": "abc", "x": 2.5, "flag": False, "extra": "e"}]
    assert column_types(rows) == {"label": "str", "x": "float", "y": "float",
                                  "flag": "bool", "extra": "str"}
    d = tmp_path / "run"
    d.mkdir()
    (d / "results.csv").write_text(_rows_to_csv(rows), encoding="utf-8")
    (d / "summary.json").write_text("{}", encoding="utf-8")
    (d / SCHEMA_NAME).write_text(_schema_json(rows), encoding="utf-8")
    back, _ = load_results(d)
    assert back[0] == {"label": "007", "x": 1.0, "y": 0.5, "flag": True, "extra": None}
    assert back[1] == {"label": "abc", "x": 2.5, "y": None, "flag": False, "extra": "e"}
    (d / SCHEMA_NAME).unlink()
    legacy, _ = load_results(d)
    assert legacy[0]["label"] == 7 and legacy[0]["flag"] == "True"      # the old guessing
    (d / SCHEMA_NAME).write_text(json.dumps({"columns": {"x": "complex"}}), encoding="utf-8")
    with pytest.raises(ConfigError, match="results schema"):
        load_results(d)


def test_results_depend_on_the_root_seed(tmp_path):
    a = run_experiment(EXP, out=tmp_path / "a", seed=0, quick=True, workers=1, quiet=True)
    b = run_experiment(EXP, out=tmp_path / "b", seed=1, quick=True, workers=1, quiet=True)
    assert a.summary["tag_xor"] != b.summary["tag_xor"]


def test_rows_to_csv_unions_columns_in_first_seen_order():
    text = _rows_to_csv([{"b": 1, "a": 0.1}, {"b": 2, "c": "x"}])
    assert text == "b,a,c\n1,0.1,\n2,,x\n"


def test_failing_cell_raises_and_keeps_finished_cells(tmp_path, monkeypatch):
    calls = {"n": 0}
    original = selftest.SelfTestSweep.run_cell

    def flaky(self, cell, rng, config):
        calls["n"] += 1
        if calls["n"] == 5:
            raise RuntimeError("cell exploded")
        return original(self, cell, rng, config)

    monkeypatch.setattr(selftest.SelfTestSweep, "run_cell", flaky)
    with pytest.raises(RuntimeError, match="cell exploded"):
        run_experiment(EXP, out=tmp_path, quick=True, workers=1, quiet=True)
    assert len(list((tmp_path / EXP / "cells").glob("*.json"))) == 4
    monkeypatch.setattr(selftest.SelfTestSweep, "run_cell", original)
    res = run_experiment(EXP, out=tmp_path, quick=True, workers=1, quiet=True)
    assert res.n_resumed == 4


# -- progress -------------------------------------------------------------------------------
def test_progress_bar_shows_cells_and_quiet_hides_it(tmp_path, capsys):
    run_experiment(EXP, out=tmp_path / "a", quick=True, workers=1, quiet=False)
    err = capsys.readouterr().err
    n = len(get(EXP).cells(get(EXP).config(quick=True)))
    assert f"{n}/{n}" in err and "cell" in err
    run_experiment(EXP, out=tmp_path / "b", quick=True, workers=1, quiet=True)
    assert capsys.readouterr().err == ""


def test_progress_bar_counts_resumed_cells(tmp_path, capsys):
    run_experiment(EXP, out=tmp_path, quick=True, workers=1, quiet=True)
    run_experiment(EXP, out=tmp_path, quick=True, workers=1, quiet=False)
    n = len(get(EXP).cells(get(EXP).config(quick=True)))
    assert f"{n}/{n}" in capsys.readouterr().err


@pytest.mark.slow
def test_worker_imports_only_the_experiment_module():
    """A fresh worker runs a cell without the registry importing every experiment module."""
    import os
    import subprocess
    import sys

    code = ("from trustloc.runner.sweep import _run_cell_task; "
            "from trustloc.experiments import registry; "
            "from _exp_fixture import SelfTestConfig; "
            "i, rows = _run_cell_task('selftest-sweep', 1, {'loc': 0.0, 'block': 1, 'n': 2}, "
            "0, '_exp_fixture', SelfTestConfig()); "
            "print(registry._LOADED, i, len(rows))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env={**os.environ, selftest.SelfTestSweep.sleep_env: "0"})
    assert out.stdout.split() == ["False", "1", "2"]


@pytest.mark.slow
@pytest.mark.parametrize("when", ["while the workers start", "after a stored cell"])
def test_ctrl_c_of_a_multi_worker_run_stops_at_once_and_keeps_its_cells(tmp_path, when):
    """SIGINT to the whole process group (a terminal's Ctrl-C) during a 2-worker
    reproduction: the parent alone handles it (the workers ignore it, so none prints a
    KeyboardInterrupt traceback, even while still importing), stops the workers at once,
    keeps the finished cells, prints its one line and exits 130."""
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "out"
    env = dict(os.environ, MPLBACKEND="Agg")
    p = subprocess.Popen([sys.executable, "-m", "trustloc", "reproduce", "--workers", "2",
                          "--out", str(out)], stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, text=True, env=env, start_new_session=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    cells = out / "attack-effectiveness" / "cells"
    if when == "after a stored cell":
        deadline = time.time() + 240
        while time.time() < deadline and not (cells.is_dir() and any(cells.iterdir())):
            time.sleep(0.2)
        assert cells.is_dir() and any(cells.iterdir()), "no cell was stored in time"
    else:
        time.sleep(2.0)
    os.killpg(p.pid, signal.SIGINT)
    t0 = time.time()
    try:
        _, err = p.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        raise AssertionError("the run did not stop within 60 s of Ctrl-C") from None
    assert p.returncode == 130, err
    assert time.time() - t0 < 30
    assert "Traceback" not in err, err
    assert err.strip().splitlines()[-1] == ("trustloc: interrupted; finished cells are "
                                            "kept, rerun to resume")
    if when == "after a stored cell":
        assert any(cells.iterdir())
