"""The error-model and bound experiments: grid, purity, summaries and figures (small runs)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from trustloc.experiments import all_experiments, get
from trustloc.models.combined import sigma_m_vs_coverage
from trustloc.models.ranging import range_error_moments
from trustloc.runner.sweep import run_experiment

IDS = {"ranging-error": "fig:RSSI100", "error-model": "fig:errconvert",
       "crlb-coverage": "fig:CRLB3d", "crlb-altitude": "fig:CRLB2subfigures"}

SMALL = {"ranging-error": {"n_rep": 60},
         "error-model": {"pdf_blocks": 1, "pdf_samples": 8000, "coverage_samples": 2000},
         "crlb-coverage": {"n_rep": 6},
         "crlb-altitude": {"n_rep": 6}}


@pytest.mark.parametrize("exp_id", sorted(IDS))
def test_registered_with_label_and_grid(exp_id):
    assert exp_id in all_experiments()
    exp = get(exp_id)
    assert IDS[exp_id] in exp.paper_label
    quick, full = exp.cells(exp.config(quick=True)), exp.cells(exp.config())
    json.dumps(quick)
    json.dumps(full)
    assert len(quick) >= 1 and len(full) >= len(quick)
    # --quick keeps the grid of configurations (same curves), only repetitions shrink
    conf = lambda cells: sorted({json.dumps({k: v for k, v in c.items()
                                             if k not in ("n_rep", "n", "block")},
                                            sort_keys=True) for c in cells})
    assert conf(quick) == conf(full)


@pytest.mark.parametrize("exp_id", sorted(IDS))
def test_run_cell_pure_function_of_cell_and_rng(exp_id):
    exp = get(exp_id)
    cfg = exp.config(quick=True, sets=SMALL[exp_id])
    cell = exp.cells(cfg)[-1]
    r1 = exp.run_cell(cell, np.random.default_rng(4), cfg)
    r2 = exp.run_cell(cell, np.random.default_rng(4), cfg)
    r3 = exp.run_cell(cell, np.random.default_rng(5), cfg)
    assert r1 == r2 and r1 != r3
    for row in r1:
        assert all(isinstance(v, (str, int, float, bool)) for v in row.values())


def _run(exp_id, tmp_path, monkeypatch):
    res = run_experiment(exp_id, quick=True, out=tmp_path, workers=1, quiet=True,
                         sets=SMALL[exp_id])
    assert res.figures and all(p.exists() and p.suffix == ".png" for p in res.figures)
    return res.summary


def test_ranging_error_summary(tmp_path, monkeypatch):
    s = _run("ranging-error", tmp_path, monkeypatch)
    _, cf = range_error_moments(1.0)
    np.testing.assert_allclose(s["closed_form_std_per_m"], cf, rtol=1e-12)
    np.testing.assert_allclose(s["error_std_per_m"], cf, rtol=0.1)
    assert s["error_std_at_100m"] > s["error_std_at_50m"] > s["error_std_at_10m"]


def test_error_model_summary(tmp_path, monkeypatch):
    s = _run("error-model", tmp_path, monkeypatch)
    np.testing.assert_allclose(s["sigma_m_at_50m"], sigma_m_vs_coverage(50.0), rtol=1e-12)
    np.testing.assert_allclose(s["sigma_m_at_50m_mc"], s["sigma_m_at_50m"], rtol=0.06)
    assert len(s["coverage_m"]) == len(s["sigma_m_vs_coverage"]) == 20
    np.testing.assert_allclose(s["sigma_m_vs_coverage_mc"], s["sigma_m_vs_coverage"],
                               rtol=0.12)
    assert 0 <= s["uniform_sigma_fit_a_m"] < s["uniform_sigma_fit_b_m"]


def test_crlb_coverage_summary(tmp_path, monkeypatch):
    s = _run("crlb-coverage", tmp_path, monkeypatch)
    assert s["min_ratio_crlb_to_tight"] >= 1.0 - 1e-12
    np.testing.assert_allclose(np.array(s["ratio_mean_crlb_to_paper"]),
                               1.5 * np.array(s["ratio_mean_crlb_to_tight"]), rtol=1e-12)
    assert s["ratio_mean_crlb_to_tight_n40"] < 1.15


def test_crlb_altitude_summary(tmp_path, monkeypatch):
    s = _run("crlb-altitude", tmp_path, monkeypatch)
    assert s["r_z_m"][0] == 3.0 and s["r_z_m"][-1] == 29.0
    un = np.array(s["crlb_unscaled_over_benchmark"])
    # flat anchors: the unscaled bound far above the benchmark; at R_z ≈ d_max/√3 close to it
    assert np.all(un[0] > 3.0)
    np.testing.assert_allclose(un[-1, 1:], 1.0, rtol=0.35)
    sc = np.array(s["crlb_scaled_over_benchmark"])
    assert np.all(sc[0] < un[0])
