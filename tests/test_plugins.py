"""Plug-ins: one registry for detectors, estimators, trackers, attacks and experiments.

In-process registrations (decorators), entry-point discovery (failures warned and named),
the conformance checks catching broken components, a plug-in detector's column and line in
``detector-comparison``, and the example package ``examples/plugin_detector`` installed into
a temporary directory and discovered through its entry point in fresh processes.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from trustloc import plugins
from trustloc.detectors import Detector, available_detectors, detector_names, make_detector
from trustloc.errors import ConfigError, InputError
from trustloc.testing import check_detector, check_estimator, check_experiment

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def clean_plugins(monkeypatch):
    """Registries and discovery state restored after the test."""
    from trustloc.experiments import all_experiments

    all_experiments()          # the built-ins registered before the snapshot
    saved = {k: dict(r._entries) for k, r in plugins._REGISTRIES.items()}
    state = (dict(plugins._STATE), dict(plugins._LOADED), dict(plugins._FAILED))
    yield monkeypatch
    for k, r in plugins._REGISTRIES.items():
        r._entries.clear()
        r._entries.update(saved[k])
    plugins._STATE.clear()
    plugins._STATE.update(state[0])
    for d, s in ((plugins._LOADED, state[1]), (plugins._FAILED, state[2])):
        d.clear()
        d.update(s)


class Halve(Detector):
    """Every used link weighted 0.5; the link with the longest range flagged."""

    name = "halve"

    def __init__(self, scale: float = 0.5):
        self.scale = scale

    def weights(self, state, links, ctx):
        return np.where(links.mask, self.scale, 0.0), state

    def update(self, state, links, position_m, ctx):
        r = np.where(links.mask, links.range_m, -np.inf)
        return links.mask & (r == r.max(axis=1, keepdims=True)), state


# ------------------------------------------------------------------------ registrations
def test_registered_detector_is_a_name_like_the_builtins(clean_plugins):
    plugins.register_detector("halve")(Halve)
    assert "halve" in detector_names() and "halve" in available_detectors()
    det = make_detector("halve", scale=0.25)
    assert isinstance(det, Halve) and det.scale == 0.25
    check_detector("halve")
    from trustloc.experiments._configs import DetectorsConfig

    assert isinstance(DetectorsConfig().make("halve"), Halve)
    with pytest.raises(ConfigError, match="halve"):
        make_detector("halve", bogus=1)


def test_builtin_names_and_double_registrations_are_refused(clean_plugins):
    with pytest.raises(ConfigError, match="built-in"):
        plugins.register_detector("tad")(Halve)
    with pytest.raises(ConfigError, match="built-in"):
        plugins.register_estimator("gn")(lambda *a, **k: None)
    with pytest.raises(ConfigError, match="built-in"):
        plugins.register_attack("bias")(type("A", (), {"falsify": lambda *a: a}))
    plugins.register_detector("halve")(Halve)
    plugins.register_detector("halve")(Halve)            # the same object again: fine
    with pytest.raises(ConfigError, match="registered twice"):
        plugins.register_detector("halve")(type("Other", (Halve,), {}))
    # a subclass inherits the base's name "none": the decorator wants its own
    with pytest.raises(ConfigError, match="give a name"):
        plugins.register_detector()(type("Nameless", (Detector,), {}))


def test_estimators_and_trackers_share_one_namespace(clean_plugins):
    plugins.register_estimator("shared_name")(lambda *a, **k: None)
    with pytest.raises(ConfigError, match="shared_name"):
        plugins.register_tracker("shared_name")(type("T", (), {"init": print, "step": print}))


def test_plugins_command_lists_registrations_and_failures(clean_plugins, capsys):
    from trustloc.cli import main

    plugins.register_detector("halve")(Halve)
    _fake_entry_points(clean_plugins, [importlib.metadata.EntryPoint(
        "broken", "tl_no_such_module_abc", plugins.ENTRY_POINT_GROUP)])
    assert main(["plugins"]) == 0
    out = capsys.readouterr().out
    assert "detectors: none, tad, tad_rp" in out and "+ halve  (" in out
    assert "FAILED plug-in broken: tl_no_such_module_abc: ModuleNotFoundError" in out
    assert main(["plugins", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert "halve" in info["kinds"]["detector"]["registered"]
    assert info["kinds"]["tracker"]["builtin"] == ["magd", "gd_fixed"]
    assert "detector-comparison" in info["kinds"]["experiment"]["builtin"]


def test_unknown_detector_lists_registered_ones(clean_plugins):
    plugins.register_detector("halve")(Halve)
    with pytest.raises(ConfigError, match="halve.*Got 'halvee'"):
        make_detector("halvee")


def test_plugin_estimator_in_estimate_localizer_and_conformance(clean_plugins):
    from trustloc import Localizer
    from trustloc.estimators import available_estimators, estimate, ls

    calls = []

    @plugins.register_estimator("my_ls", takes_x0=False)
    def my_ls(anchor_pos_m, range_m, *, mask=None, sigma_m=None, x0=None, params=None):
        calls.append(params)
        return ls(anchor_pos_m, range_m, mask=mask)

    assert "my_ls" in available_estimators()
    rng = np.random.default_rng(3)
    a = rng.uniform(-10, 10, size=(7, 3))
    d = np.linalg.norm(a - [1.0, 2.0, 3.0], axis=1)
    e = estimate(a, d, method="my_ls")
    np.testing.assert_allclose(e.position_m, [1.0, 2.0, 3.0], atol=1e-9)
    check_estimator("my_ls")
    loc = Localizer("my_ls")
    np.testing.assert_allclose(loc.update(a, d, np.full(7, 0.1)).position_m, [1, 2, 3],
                               atol=1e-9)
    with pytest.raises(InputError, match="my_ls"):
        estimate(a, d, method="my_lss")
    with pytest.raises(InputError, match="'method'"):
        Localizer("kalman")


def test_plugin_tracker_runs_in_the_localizer(clean_plugins):
    from trustloc import Localizer
    from trustloc.estimators import ls

    @plugins.register_tracker("count_ls")
    class CountLS:
        def init(self, batch, params):
            return {"steps": np.zeros(batch, int)}

        def step(self, state, links, params, *, reputation, mu_f_m, sigma_f_m):
            used = links.mask if reputation is None else links.mask & (reputation > 0)
            return (ls(links.anchor_pos_m, links.range_m, mask=used),
                    {"steps": state["steps"] + 1})

    rng = np.random.default_rng(4)
    a = rng.uniform(-10, 10, size=(7, 3))
    d = np.linalg.norm(a - [1.0, 2.0, 3.0], axis=1)
    loc = Localizer("count_ls", detector=make_detector("tad"))
    for _ in range(3):
        est = loc.update(a, d, np.full(7, 0.1))
    np.testing.assert_allclose(est.position_m, [1, 2, 3], atol=1e-9)
    assert loc.state["steps"].tolist() == [3]


def test_plugin_attack_mode(clean_plugins):
    from trustloc.attacks import AttackConfig, falsify, jam_ranges, parse_mode_strategy

    with pytest.raises(ConfigError, match="'mode'"):
        AttackConfig(mode="lift")

    @plugins.register_attack("lift")
    class Lift:
        """Claims a position 5 m higher and halves the ranges each receiver measures."""

        def falsify(self, config, pos, range_m, sig, active, rng):
            rng.random(np.shape(sig))                  # draws for every element
            return pos + np.where(active[..., None], [0.0, 0.0, 5.0], 0.0), range_m, sig

        def falsify_ranges(self, config, range_m, active, rng):
            return np.where(active, 0.5 * range_m, range_m)

    cfg = AttackConfig(mode="lift", strategy="coordinated")
    assert parse_mode_strategy("random_lift") == ("lift", "random")
    pos = np.zeros((2, 3))
    act = np.array([True, False])
    p2, r2, s2 = falsify(cfg, pos, None, np.ones(2), act, np.random.default_rng(0))
    assert p2.tolist() == [[0, 0, 5], [0, 0, 0]] and r2 is None and s2.tolist() == [1, 1]
    assert jam_ranges(cfg, np.array([4.0, 4.0]), act, None).tolist() == [2.0, 4.0]


class _Tiny:
    """A tiny experiment class, registered by the tests that need it."""

    @staticmethod
    def make(pure: bool = True):
        from dataclasses import dataclass

        from trustloc.config import Config, param
        from trustloc.experiments.base import Experiment

        @dataclass(frozen=True)
        class TinyConfig(Config):
            loc: tuple[float, ...] = param((0.0, 1.0), doc="means")
            n: int = param(3, ge=1, doc="draws per cell")

        class Tiny(Experiment):
            id = "tiny-plugin" if pure else "tiny-impure"
            title = "tiny"
            config_class = TinyConfig
            grid = ("loc",)

            def cells(self, config):
                return [{"loc": v} for v in config.loc]

            def run_cell(self, cell, rng, config):
                g = rng if pure else np.random          # the impure one uses global state
                return [{"loc": cell["loc"], "x": float(cell["loc"] + g.normal())}
                        for _ in range(config.n)]

            def summarize(self, rows, config):
                return {"mean": float(np.mean([r["x"] for r in rows]))}

        return Tiny


def test_plugin_experiment_is_listed_checked_and_run(clean_plugins, tmp_path):
    from trustloc.experiments import all_experiments, get
    from trustloc.runner.sweep import run_experiment

    Tiny = plugins.register_experiment(_Tiny.make())
    assert all_experiments()["tiny-plugin"] is Tiny and isinstance(get("tiny-plugin"), Tiny)
    assert check_experiment("tiny-plugin", max_cells=2) == {"cells": 2, "ran": 2,
                                                           "summarized": True}
    res = run_experiment("tiny-plugin", out=tmp_path, quiet=True, workers=1, plot=False,
                         sets=["n=2"])
    assert len(res.rows) == 4 and math.isfinite(res.summary["mean"])


# ------------------------------------------------------------------------ discovery
def _fake_entry_points(monkeypatch, eps):
    monkeypatch.setattr(plugins, "_entry_points", lambda: list(eps))
    plugins._STATE.update(loaded=False, loading=False)


def test_entry_points_load_once_and_failures_are_warned_and_named(clean_plugins, tmp_path):
    mod = tmp_path / "tl_fake_plugin.py"
    mod.write_text("import numpy as np\n"
                   "from trustloc.detectors import Detector\n"
                   "from trustloc.plugins import register_detector\n"
                   "N_IMPORTS = globals().get('N_IMPORTS', 0) + 1\n"
                   "@register_detector('fake_ep')\n"
                   "class Fake(Detector):\n"
                   "    name = 'fake_ep'\n"
                   "def register():\n"
                   "    register_detector('fake_ep2')(type('Fake2', (Fake,), {'name': "
                   "'fake_ep2'}))\n")
    clean_plugins.syspath_prepend(str(tmp_path))
    EP = importlib.metadata.EntryPoint
    g = plugins.ENTRY_POINT_GROUP
    _fake_entry_points(clean_plugins, [EP("fake", "tl_fake_plugin", g),
                                       EP("fake2", "tl_fake_plugin:register", g),
                                       EP("broken", "tl_no_such_module_xyz", g)])
    with pytest.warns(plugins.PluginWarning, match="'broken'.*tl_no_such_module_xyz"):
        names = available_detectors()
    assert {"fake_ep", "fake_ep2"} <= set(names)
    assert set(plugins.loaded_plugins()) == {"fake", "fake2"}
    assert "broken" in plugins.failed_plugins()
    # once per process: another lookup neither reloads nor warns again
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        make_detector("fake_ep")
    assert sys.modules["tl_fake_plugin"].N_IMPORTS == 1
    # an unknown name's error names the broken plug-in
    with pytest.raises(ConfigError, match="failed to load: broken"):
        make_detector("fake_ep3")
    # once fixed (installed), a reload tries it again
    (tmp_path / "tl_no_such_module_xyz.py").write_text("")
    importlib.invalidate_caches()
    assert "broken" in plugins.load_plugins(reload=True)
    assert "broken" not in plugins.failed_plugins()


def test_a_plugin_that_registers_a_builtin_name_is_warned(clean_plugins, tmp_path):
    (tmp_path / "tl_bad_plugin.py").write_text(
        "from trustloc.plugins import register_detector\n"
        "from trustloc.detectors import Detector\n"
        "register_detector('tad')(type('T', (Detector,), {}))\n")
    clean_plugins.syspath_prepend(str(tmp_path))
    _fake_entry_points(clean_plugins, [importlib.metadata.EntryPoint(
        "bad", "tl_bad_plugin", plugins.ENTRY_POINT_GROUP)])
    with pytest.warns(plugins.PluginWarning, match="'bad'.*built-in"):
        plugins.load_plugins()


# ------------------------------------------------------------------------ conformance catches
class _OutOfRange(Halve):
    name = "oor"

    def weights(self, state, links, ctx):
        return np.where(links.mask, 1.5, 0.0), state


class _ReadsEmptySlots(Halve):
    name = "peek"

    def weights(self, state, links, ctx):
        junk = np.abs(links.range_m).max(axis=1, keepdims=True)       # masked slots too
        return np.where(links.mask, np.minimum(1.0, 10.0 / junk), 0.0), state


class _HiddenState(Halve):
    name = "hidden"

    def __init__(self):
        self.t = 0

    def weights(self, state, links, ctx):
        self.t += 1
        return np.where(links.mask, 1.0 / self.t, 0.0), state


class _FlagsEmpty(Halve):
    name = "flags_empty"

    def update(self, state, links, position_m, ctx):
        return np.ones(links.mask.shape, bool), state


class _Pooled(Halve):
    name = "pooled"

    def weights(self, state, links, ctx):
        m = float(np.mean(links.range_m[links.mask]))                 # across the batch
        return np.where(links.mask & (links.range_m < m), 1.0, 0.5), state


class _BadReputation(Halve):
    name = "bad_rep"

    def init_state(self, batch, n_ids):
        return {"reputation": np.full((batch, n_ids), 1.0)}

    def update(self, state, links, position_m, ctx):
        return np.zeros(links.mask.shape, bool), {"reputation": state["reputation"] * 1.5}


@pytest.mark.parametrize("det, message", [
    (_OutOfRange(), r"in \[0, 1\]"),
    (_ReadsEmptySlots(), "reads empty"),
    (_HiddenState(), "keeps state in the object"),
    (_FlagsEmpty(), "empty \\(masked\\) slot"),
    (_Pooled(), "couples the targets"),
    (_BadReputation(), "reputation"),
])
def test_check_detector_catches(det, message):
    with pytest.raises(AssertionError, match=message):
        check_detector(det)


def test_check_estimator_catches():
    from trustloc.estimators import ls

    def biased(a, r, **kw):
        e = ls(a, r, mask=kw.get("mask"))
        return type(e)(e.position_m + 0.01, e.status, e.iterations, e.cost, "biased")

    with pytest.raises(AssertionError, match="exactly at zero noise"):
        check_estimator(biased)

    def nan_reader(a, r, *, mask=None, **kw):         # ignores the mask
        return ls(a, r)

    with pytest.raises(AssertionError, match="raised|NaN"):
        check_estimator(nan_reader)


def test_check_experiment_catches_an_impure_run_cell(clean_plugins):
    Tiny = _Tiny.make(pure=False)
    with pytest.raises(AssertionError, match="not pure"):
        check_experiment(Tiny)


# ------------------------------------------------------------------------ in the figures
def test_an_unknown_detector_column_is_refused_before_any_cell(clean_plugins, tmp_path):
    """(The column and line of a registered detector: the installed-package test below.)"""
    from trustloc.experiments import get

    plugins.register_detector("halve")(Halve)
    exp = get("detector-comparison")
    cells = exp.cells(exp.config(quick=True, sets=['detectors=["none", "halve"]']))
    assert cells[0]["detectors"] == ["none", "halve"]
    with pytest.raises(ConfigError, match="'detectors'.*halvee"):
        exp.cells(exp.config(quick=True, sets=['detectors=["none", "halvee"]']))


# ------------------------------------------------------------------------ an installed package
def test_example_package_own_tests_pass_in_process(clean_plugins):
    """The example's own tests (its module imported from source, registering itself)."""
    clean_plugins.syspath_prepend(str(ROOT / "examples" / "plugin_detector" / "src"))
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "_three_sigma_tests", ROOT / "examples" / "plugin_detector" / "tests" /
        "test_three_sigma.py")
    mod = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(mod)
        mod.test_conforms()
        mod.test_a_lying_link_is_excluded_and_flagged()
    finally:
        sys.modules.pop("trustloc_three_sigma", None)


@pytest.mark.slow
def test_example_package_installs_and_is_found_through_its_entry_point(tmp_path):
    """pip-installs examples/plugin_detector into a temporary target, then, in a fresh
    process with that target on PYTHONPATH (and a spawned worker running the cell), finds
    ``three_sigma`` through its entry point and gets its column in detector-comparison's
    results and its line in the figure. (Its conformance: the test above.)"""
    target = tmp_path / "site"
    pip = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps",
                          "--no-build-isolation", "--no-index", "--quiet", "--target",
                          str(target), str(ROOT / "examples" / "plugin_detector")],
                         capture_output=True, text=True, timeout=180)
    assert pip.returncode == 0, pip.stderr[-2000:]
    assert list(target.glob("trustloc_three_sigma-*.dist-info/entry_points.txt"))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(target)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])}
    out = tmp_path / "out"
    code = (
        "import sys, trustloc.plugins as P\n"
        "from trustloc.detectors import available_detectors\n"
        "assert 'three_sigma' in available_detectors(), available_detectors()\n"
        "assert P.loaded_plugins().get('three_sigma') == 'trustloc_three_sigma'\n"
        "from trustloc.cli import main\n"
        "sys.exit(main(sys.argv[1:]))\n")
    p = subprocess.run([sys.executable, "-c", code, "run", "detector-comparison", "--quick",
                        "--set", 'detectors=["none","tad","three_sigma"]', "--set", "runs=1",
                        "--set", "scenario.duration_s=1.0", "--workers", "2", "--quiet",
                        "--out", str(out)], capture_output=True, text=True, timeout=300,
                       env=env, cwd=tmp_path)
    assert p.returncode == 0, p.stderr[-3000:]
    assert "PluginWarning" not in p.stderr
    summary = json.loads((out / "detector-comparison" / "summary.json").read_text())
    err = summary["all_error_m"]["random_bias"]
    assert list(err) == ["none", "tad", "three_sigma"] and math.isfinite(err["three_sigma"])
    csv = (out / "detector-comparison" / "results.csv").read_text()
    assert ",three_sigma," in csv
    svg = (out / "detector-comparison" / "detector_comparison.svg").read_text()
    assert f"three_sigma ({err['three_sigma']:.2f} m)" in svg
    # not installed in this environment: the name is unknown here
    assert "three_sigma" not in available_detectors()


def test_every_builtin_is_a_registry_entry_of_the_module_that_defines_it():
    homes = {"detector": "trustloc.detectors.", "estimator": "trustloc.estimators.",
             "tracker": "trustloc.estimators.magd", "attack": "trustloc.attacks",
             "experiment": "trustloc.experiments."}
    for kind, home in homes.items():
        entries = plugins.registry(kind).entries(builtin=True)
        assert entries, kind
        for e in entries:
            obj = e.obj if kind in ("detector", "estimator", "experiment") else type(e.obj)
            assert obj.__module__.startswith(home), (kind, e.name, obj.__module__)
    assert plugins.registry("estimator").names(builtin=True) == ["ls", "wls", "l1", "gd", "gn"]
    assert plugins.registry("tracker").names(builtin=True) == ["magd", "gd_fixed"]
    assert plugins.registry("attack").names(builtin=True) == ["none", "jamming", "bias",
                                                              "manipulation"]
