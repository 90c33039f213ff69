"""The ``spatial-distribution`` experiment (fig:errorsp)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from trustloc.experiments import get
from trustloc.experiments.spatial_distribution import (
    METHODS,
    SpatialDistribution,
    SpatialDistributionConfig,
    simulate,
)


def test_registered_and_grid():
    exp = get("spatial-distribution")
    assert exp.paper_label == "fig:errorsp"
    full = exp.cells(exp.config())
    quick = exp.cells(exp.config(quick=True))
    assert [c["r_z_m"] for c in full] == [float(v) for v in range(3, 30, 2)]
    assert [c["r_z_m"] for c in quick] == [c["r_z_m"] for c in full]   # same curves
    assert exp.config().repetitions == 100
    assert exp.config(quick=True).repetitions == 25
    json.dumps(full)


def test_run_cell_is_pure_function_of_rng():
    exp = SpatialDistribution()
    cell = {"r_z_m": 7.0}
    cfg = SpatialDistributionConfig(repetitions=8)
    r1 = exp.run_cell(cell, np.random.default_rng(3), cfg)
    r2 = exp.run_cell(cell, np.random.default_rng(3), cfg)
    r3 = exp.run_cell(cell, np.random.default_rng(4), cfg)
    assert r1 == r2 and r1 != r3
    agg = [r for r in r1 if r.get("kind") != "run"]
    assert [r["method"] for r in agg] == list(METHODS)
    for r in agg:
        assert r["n_trials"] == 8 and 0 <= r["n_usable"] <= 8
        assert all(isinstance(v, (str, int, float, bool)) for v in r.values())
        # one row per repetition, the index shared by every method (one world each)
        runs = [q for q in r1 if q.get("kind") == "run" and q["method"] == r["method"]]
        assert [q["run"] for q in runs] == list(range(8))
        assert sum(q["sum_error_m"] for q in runs) == pytest.approx(r["sum_error_m"])
        assert sum(q["n_usable"] for q in runs) == r["n_usable"]


@pytest.fixture(scope="module")
def claim_runs():
    """Small-R_z and large-R_z runs (200 trials each) for the paper's qualitative claims."""
    cfg = SpatialDistributionConfig(r_z_min_m=3.0, r_z_max_m=29.0, r_z_step_m=26.0,
                                    repetitions=200)
    exp = SpatialDistribution()
    rows = []
    for k, cell in enumerate(exp.cells(cfg)):
        rows += exp.run_cell(cell, np.random.default_rng(100 + k), cfg)
    return exp, rows, exp.summarize(rows, cfg)


def test_summary_keys_and_consistency(claim_runs):
    _, _, s = claim_runs
    assert s["r_z_m"] == [3.0, 29.0]
    assert set(s["mean_error_m"]) == set(METHODS) == set(s["rmse_m"])
    for m in METHODS:
        # RMSE ≥ mean error (Jensen) and every trial usable in this well-posed setting
        assert np.all(np.array(s["rmse_m"][m]) >= np.array(s["mean_error_m"][m]))
        assert s["usable_fraction"][m] == 1.0
    json.dumps(s)


def test_paper_claims_qualitatively(claim_runs):
    """Sec. V-B: LS/WLS degrade as R_z shrinks, GD hardly; the unscaled CRLB grows."""
    _, _, s = claim_runs
    ratio = s["degradation_ratio"]
    assert ratio["ls"] > 2.0 and ratio["wls"] > 2.0
    assert ratio["gd"] < 1.3
    assert ratio["crlb"] > 1.8          # unscaled CRLB grows as R_z shrinks ...
    assert ratio["crlb_scaled"] < 1.2   # ... the scaled one does not
    # the ML estimator is the most accurate at the isotropic end
    errs = {m: s["rmse_m"][m][-1] for m in METHODS}
    assert min(errs, key=errs.get) == "gn"


def test_plot_writes_png(claim_runs, tmp_path):
    exp, rows, s = claim_runs
    paths = exp.plot(rows, s, tmp_path)
    assert len(paths) == 1 and paths[0].suffix == ".png" and paths[0].stat().st_size > 10_000


def test_simulate_shapes():
    out = simulate(5.0, 6, np.random.default_rng(0))
    for m in METHODS:
        assert out["errors_m"][m].shape == (6,)
    assert out["crlb_m2"].shape == (6,) and np.all(out["crlb_m2"] > 0)
