"""Every built-in detector, estimator and experiment passes :mod:`trustloc.testing`.

The experiments run with tiny ``--set`` overrides (one or two small cells each, seconds);
an experiment registered after this table was written is checked without running a cell
(configuration and ``cells`` only) and named in a warning until it gets an entry here.
"""

from __future__ import annotations

import warnings

import pytest

from trustloc.detectors import available_detectors
from trustloc.plugins import registry

METHODS = tuple(registry("estimator").names(builtin=True))
from trustloc.experiments import all_experiments
from trustloc.testing import check_detector, check_estimator, check_experiment

#: the paper's normalised GD (step schedule of Sec. V-B) stops at its iteration limit up to
#: ~1.5 cm from the optimum on these geometries; the closed forms, LN-1 and GN are exact to
#: 1e-4 m
EXACT_TOL_M = {"gd": 5e-2}

#: tiny overrides per experiment: (sets, how many cells to run)
EXPERIMENT_SETS: dict[str, tuple[dict, int]] = {
    "attack-effectiveness": ({"n_runs": 1, "bias_grid_m": [4.0],
                              "manipulation_grid_m2": [400.0], "duration_s": 1.0}, 2),
    "crlb-altitude": ({"n_rep": 2, "r_z_m": [5.0], "n_anchors": [10]}, 2),
    "crlb-attacks": ({"n_geometries": 5, "n_runs": 1, "p_a_bound": [0.2],
                      "p_a_sim": [0.25]}, 2),
    "crlb-coverage": ({"n_rep": 2, "coverages_m": [20.0], "n_anchors": [10]}, 1),
    "detector-comparison": ({"runs": 1, "detectors": ["none", "tad"],
                             "attack_rows": ["no_attack", "random_bias"],
                             "scenario.duration_s": 1.0}, 1),
    "error-model": ({"pdf_blocks": 1, "pdf_samples": 500, "coverage_samples": 200,
                     "coverages_m": [20.0]}, 2),
    "magd-step-size": ({"runs": 1, "drivers": ["synthetic"], "scenario.duration_s": 2.0,
                        "alphas": [0.5, 1.5], "same_cost_alphas": [0.5],
                        "curve_alphas": [0.5], "n_anchors": [10]}, 1),
    # 6 cells (search, RP): the first (a coarse-to-fine search) runs; summarize needs all
    "optimal-attack": ({"n_runs": 1, "rp_runs": 1, "rp_steps": 5, "p_a_values": [0.14],
                        "n_coarse": 3, "n_fine": 2, "duration_s": 1.0}, 1),
    "ranging-error": ({"n_rep": 10, "n_blocks": 1}, 1),
    "simulate": ({"runs": 1, "blocks": 1, "scenario.duration_s": 1.0,
                  "detectors": ["none", "tad"]}, 1),
    "reputation-propagation": ({"runs": 1, "stalking.n_steps": 5}, 1),
    "rp-gain-map": ({"runs": 2, "stalking.n_steps": 5, "malicious_shares": [0.3],
                     "cloud_delays": [1], "exponents": [2.0]}, 1),
    "spatial-distribution": ({"repetitions": 2, "r_z_min_m": 3.0, "r_z_max_m": 5.0}, 2),
    "tad-sensitivity": ({"runs": 1, "p_a": [0.14], "thresholds": [0.9],
                         "scenario.duration_s": 1.0}, 1),
    "threshold-sweep": ({"runs": 1, "thresholds": [0.9], "scenario.duration_s": 1.0}, 1),
}


@pytest.mark.parametrize("name", available_detectors())
def test_builtin_detector_conforms(name):
    check_detector(name)


@pytest.mark.parametrize("method", METHODS)
def test_builtin_estimator_conforms(method):
    check_estimator(method, exact_tol_m=EXACT_TOL_M.get(method, 1e-4))


def _every_experiment() -> list[str]:
    """Every registered experiment, the hidden ones (``simulate``) included."""
    try:
        return sorted(all_experiments(include_hidden=True))
    except TypeError:            # a registry without hidden experiments
        return sorted(all_experiments())


@pytest.mark.parametrize("exp_id", _every_experiment())
def test_builtin_experiment_conforms(exp_id):
    if exp_id not in EXPERIMENT_SETS:
        warnings.warn(f"{exp_id}: no tiny overrides in tests/test_conformance.py; checked "
                      f"without running a cell", stacklevel=1)
        rep = check_experiment(exp_id, run=False)
        assert rep["ran"] == 0 and rep["cells"] >= 1
        return
    sets, n = EXPERIMENT_SETS[exp_id]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")      # tiny grids: poorly conditioned fits etc.
        rep = check_experiment(exp_id, sets=sets, max_cells=n)
    assert rep["ran"] == min(n, rep["cells"])
    if rep["cells"] <= n:
        assert rep["summarized"]
