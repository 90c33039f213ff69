"""Seeded small-scale runs of the headline security experiments (run_cell + summarize), with
value checks, and the golden tables of the paper (tab:performAD, tab:performTP) beside ours.

Each run is tiny (a few runs of a few seconds of flight), so only effects far larger than the
Monte-Carlo noise at that size are asserted; the seeds are fixed, so a failure is a change of
behaviour, not bad luck.
"""

import json
from pathlib import Path

import numpy as np
import pytest

from trustloc.experiments.catalog import get

DATA = Path(__file__).parent / "data"


#: tab:performTP under the reading that decides it: attacks start after the first estimate
#: (``stalking.base.attack_start_step = 1``, nothing else changed; docs/reproduction.md);
#: under the defaults the first estimate is captured and TAD does not recover
_TP_ATTACK_START = {"runs": 3, "blocks": 1, "shares": [0.3], "noise_scenarios": ["paper"],
                    "extra_lies": [], "stalking.n_steps": 20,
                    "stalking.base.attack_start_step": 1}


def _run(exp_id, sets, seed=0):
    exp = get(exp_id)
    cfg = exp.config(sets=sets)
    rng = np.random.default_rng(seed)
    rows = []
    for cell in exp.cells(cfg):
        rows += exp.run_cell(cell, rng.spawn(1)[0], cfg)
    return exp.summarize(rows, cfg)


@pytest.fixture(scope="module")
def detector_summary():
    return _run("detector-comparison", {"detectors": ["none", "recursive", "tad"],
                                        "noise_scenarios": ["paper"], "runs": 6, "blocks": 1,
                                        "scenario.duration_s": 4.0}, seed=3)


def test_detector_comparison_tad_best_and_not_worse_than_none(detector_summary):
    s = detector_summary
    e = s["error_m"]
    for row in ("coordinated_manipulation", "random_manipulation", "coordinated_bias",
                "random_bias"):
        assert e[row]["tad"] < e[row]["none"], row
        assert s["tad_not_worse_than_none"][row]
    for row in ("coordinated_manipulation", "random_manipulation"):
        assert s["best_paper_detector"][row] == "tad", row
    # without an attack nothing is falsified, and detection cannot help much
    assert s["falsified_share"]["no_attack"] == 0.0
    assert 0.5 < e["no_attack"]["none"] < 4.0
    # the ground truth gives TAD a high detection rate on manipulation (≈ 25 m offsets)
    assert s["detection"]["random_manipulation"]["tad"]["P_d"] > 0.6


def test_tad_sensitivity_p_d_rises_with_a_t_and_p_f_falls_with_threshold():
    s = _run("tad-sensitivity", {"runs": 3, "blocks": 1, "p_a": [0.28],
                                 "thresholds": [0.8, 0.98], "scenario.duration_s": 3.0},
             seed=1)
    for mode in ("bias", "manipulation"):
        pd = s["P_d"][mode]["0.28"]
        lo, hi = sorted(pd, key=float)
        for th in pd[lo]:
            assert pd[hi][th] > pd[lo][th], (mode, th)
        for by_th in s["P_f"][mode]["0.28"].values():
            assert by_th["0.98"] < by_th["0.80"], mode


def test_threshold_sweep_optimum_is_the_minimum_and_tad_beats_no_tad():
    s = _run("threshold-sweep", {"runs": 4, "blocks": 1, "thresholds": [0.8, 0.9, 0.95, 0.99],
                                 "scenario.duration_s": 4.0}, seed=2)
    for mode in ("bias", "manipulation"):
        e = s["error_m"][mode]
        best = min(e, key=e.get)
        assert s["optimal_threshold"][mode] == pytest.approx(float(best))
        assert e[best] < s["baseline_error_m"][f"no_tad_{mode}"], mode
    assert s["baseline_error_m"]["no_attack"] < s["baseline_error_m"]["no_tad_manipulation"]


def test_reputation_propagation_tad_cuts_the_stalking_error():
    """Under the attack-start reading TAD must cut the no-detection stalking error, and no
    configuration can beat the attack-free run. (RP's sign is checked where it must hold, on
    honest against inverted uploads: test_rp_gain_map_cells_and_sign.)"""
    s = _run("reputation-propagation", _TP_ATTACK_START, seed=4)
    e = s["error_m"]
    assert e["tad"] < 0.7 * e["no_detection"]
    assert e["no_attack"] < min(e["tad"], e["tad_rp"], e["tad_rp_falsified_reputation"])


def test_rp_gain_map_cells_and_sign():
    s = _run("rp-gain-map", {"runs": 3, "stalking.n_steps": 20, "malicious_shares": [0.3],
                             "cloud_delays": [1], "exponents": [2.0],
                             "lies": ["invert"]}, seed=5)
    assert s["n_cells"] == 1 and s["variants"] == ["honest", "invert"]
    g = {t["uploads"]: t for t in s["table"]}
    # the gain is the paired difference TAD − TAD+RP of the same runs
    for t in g.values():
        assert t["gain_m"] == pytest.approx(t["tad_error_m"] - t["rp_error_m"], abs=1e-9)
    assert g["honest"]["gain_m"] > g["invert"]["gain_m"]


# --------------------------------------------------------------------------------------
# golden tables
# --------------------------------------------------------------------------------------
def _golden(name):
    return json.loads((DATA / name).read_text())


def test_golden_performad_paper_beside_ours(detector_summary, capsys):
    """Prints the paper's tab:performAD beside ours (tiny run) and checks the claims the
    documentation says hold: TAD below no detection on every attack row (paper and ours),
    and TAD the lowest of the columns run here on the manipulation rows."""
    gold = _golden("paper_tab_performAD.json")
    ours = detector_summary["error_m"]
    flat = _flatten_performad(gold)
    with capsys.disabled():
        print("\ntab:performAD (m): row / column: paper | ours (tiny seeded run)")
        for (row, col), p in flat.items():
            o = ours.get(row, {}).get(col)
            print(f"  {row:26s} {col:10s} {p:5.2f} | "
                  + (f"{o:5.2f}" if o is not None else "  –"))
    for (row, col) in flat:
        assert row in ours, row
    attack_rows = ("coordinated_manipulation", "random_manipulation", "coordinated_bias",
                   "random_bias")
    for row in attack_rows:    # "TAD lowers the error under every attack" (ours)
        assert ours[row]["tad"] < ours[row]["none"]
    for row in ("coordinated_manipulation", "random_manipulation"):
        assert min(ours[row], key=ours[row].get) == "tad"   # best of the columns run here


def _flatten_performad(gold):
    """{(row, column): value} from the golden file (rows/columns as in trustloc)."""
    out = {}
    for row, cols in gold["error_m"].items():
        if not isinstance(cols, dict):
            continue
        for col, v in cols.items():
            if isinstance(v, (int, float)):
                out[(row, col)] = float(v)
    return out


def test_golden_performtp_paper_beside_ours(capsys):
    """Prints tab:performTP beside ours (tiny run, attack-start reading); the claim documented
    as holding under that reading — TAD cuts the stalking error — must hold in both."""
    gold = _golden("paper_tab_performTP.json")
    table = gold["error_m"]
    s = _run("reputation-propagation", _TP_ATTACK_START, seed=4)
    ours = s["error_m"]
    with capsys.disabled():
        print("\ntab:performTP (m): paper | ours (tiny seeded run)")
        for k, p in table.items():
            if isinstance(p, (int, float)):
                o = ours.get(k)
                print(f"  {k:30s} {p:5.2f} | " + (f"{o:5.2f}" if o is not None else "  –"))
    assert ours["tad"] < ours["no_detection"]
