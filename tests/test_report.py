"""The report: paper values, claims computed from numbers, the HTML page, the figure style."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from trustloc import paper
from trustloc.report import claims, write_output_page, write_report

DATA = Path(__file__).resolve().parent / "data"


# --- the paper's values: two independent transcriptions agree ----------------------------
def test_paper_values_match_golden_files():
    ad = json.loads((DATA / "paper_tab_performAD.json").read_text())
    assert paper.PERFORMAD_ERROR_M == ad["error_m"]
    assert list(paper.PERFORMAD_CLAIMED_RANKING) == ad["claimed_ranking"]
    tp = json.loads((DATA / "paper_tab_performTP.json").read_text())
    assert paper.PERFORMTP_ERROR_M == tp["error_m"]
    mg = json.loads((DATA / "paper_tab_simuMAGD.json").read_text())
    assert paper.SIMUMAGD_FIXED_STEP_ERROR_M == pytest.approx(mg["fixed_step_error_m"])
    assert paper.value("tab:simuMAGD.magd_error_m").value == mg["magd_error_m"]
    assert paper.value("tab:simuMAGD.reliable_range").value == tuple(mg["reliable_range_text"])
    best = min(mg["fixed_step_error_m"], key=mg["fixed_step_error_m"].get)
    assert paper.value("tab:simuMAGD.best_fixed_alpha").value == float(best)
    assert paper.value("tab:simuMAGD.best_fixed_error_m").value == mg["fixed_step_error_m"][best]
    mb = json.loads((DATA / "paper_models_bounds.json").read_text())
    assert paper.value("theorem:crlb.factor").value == mb["closed_form"]["factor"]
    with pytest.raises(KeyError, match="close"):
        paper.value("tab:simuMAGD.magd_eror_m")


# --- claims: verdicts follow the numbers --------------------------------------------------
def _magd(magd, best, alpha01=10.0, spread=0.05):
    return {"magd_error_m": magd, "best_fixed_step": {"alpha": 1.5, "error_m": best},
            "alpha_0.1_over_best": alpha01,
            "flat_region_1.4_2.9_m": {"spread_over_best": spread},
            "fixed_step_error_m": {"0.1": 16.0, "1.5": best},
            "magd_error_by_n_anchors_m": {"5": 2.0, "10": 1.0},
            "best_fixed_error_by_n_anchors_m": {"5": 2.5, "10": 0.9}}


def _verdicts(exp_id, s):
    return {c.text: v.status for c, v in claims.assess(exp_id, s).results}


def test_magd_claims_follow_the_numbers():
    v = _verdicts("magd-step-size", _magd(1.47, 1.63))
    assert v["MAGD is more accurate than the best fixed step"] == claims.HOLDS
    assert v["MAGD is better at every number of anchors"] == claims.PARTLY  # 1 of 2
    assert v["MAGD's absolute error matches the paper's 1.47 m"] == claims.HOLDS
    v = _verdicts("magd-step-size", _magd(2.0, 1.63, alpha01=1.5, spread=0.5))
    assert v["MAGD is more accurate than the best fixed step"] == claims.NOT_HOLD
    assert v["a small fixed step (α0 = 0.1) is far worse"] == claims.NOT_HOLD
    assert v["fixed steps are reliable (flat) over α0 ∈ [1.4, 3]"] == claims.NOT_HOLD
    assert v["MAGD's absolute error matches the paper's 1.47 m"] == claims.PARTLY  # +36 %
    # the real-flight claim needs numbers this summary does not have
    a = claims.assess("magd-step-size", _magd(1.5, 1.6))
    real = [v for c, v in a.results if "real flight" in c.text][0]
    assert real.status == claims.NOT_EVALUATED and "real_trajectory" in real.reason


def test_threshold_claim_and_range_deviation():
    s = {"optimal_threshold": {"bias": 0.92, "manipulation": 0.99},
         "error_m": {"bias": {"0.90": 2.0, "0.99": 2.1}, "manipulation": {"0.90": 3.0}},
         "baseline_error_m": {"no_attack": 1.0, "no_tad_bias": 3.0, "no_tad_manipulation": 2.0}}
    a = claims.assess("threshold-sweep", s)
    v = {c.text: v for c, v in a.results}
    assert v["the optimal ε^t lies in [0.89, 0.95]"].status == claims.PARTLY
    assert "manipulation" in v["the optimal ε^t lies in [0.89, 0.95]"].reason
    assert v["TAD at its optimum beats no TAD"].status == claims.PARTLY  # 3.0 > 2.0
    dev = {c.quantity: c.deviation for c in a.comparisons}
    assert dev["optimal ε^t, bias"] == "inside"
    assert dev["optimal ε^t, manipulation"].startswith("outside by +0.04")
    assert a.overall.status == claims.PARTLY


def test_detector_ranking_counts_pairs():
    rows = ("coordinated_manipulation", "random_manipulation", "coordinated_bias", "random_bias")
    good = {r: {"none": 5.0, "tad": 1.0, "recursive": 2.0, "wdoc": 3.0, "twdoc": 4.0}
            for r in rows}
    good["no_attack"] = {"none": 1.99}
    v = _verdicts("detector-comparison", {"error_m": good})
    assert set(v.values()) == {claims.HOLDS}
    bad = {r: {"none": 0.5, "tad": 4.0, "recursive": 3.0, "wdoc": 2.0, "twdoc": 1.0}
           for r in rows}
    bad["no_attack"] = {"none": 9.0}
    v = _verdicts("detector-comparison", {"error_m": bad})
    assert set(v.values()) == {claims.NOT_HOLD}


def test_reputation_claims_use_standard_errors():
    e = {"no_attack": 1.6, "no_detection": 9.4, "tad": 2.1, "tad_rp": 1.8,
         "tad_rp_falsified_reputation": 1.78}
    tight = {k: 0.01 for k in e}
    loose = {k: 1.0 for k in e}
    assert set(_verdicts("reputation-propagation",
                         {"error_m": e, "error_se_m": tight,
                          "no_detection_over_no_attack": 5.9}).values()) == {claims.HOLDS}
    v = _verdicts("reputation-propagation", {"error_m": e, "error_se_m": loose})
    assert v["TAD + RP is better than TAD alone"] == claims.PARTLY  # 0.3 m < 2 SE


def test_comparison_deviation_and_verdict_status():
    assert claims.Comparison("x", "tab:x", 2.0, 2.5, "m").deviation == "+25 %"
    assert claims.Comparison("x", "tab:x", 0.0, 0.5, "m").deviation == "+0.5 m"
    assert claims.Comparison("x", "tab:x", "curve only", 0.5).deviation == "–"
    with pytest.raises(ValueError, match="status"):
        claims.Verdict("maybe", "")
    assert claims.assess("no-such-experiment", {}).overall.status == claims.NOT_EVALUATED


def test_every_registered_claim_names_a_registered_experiment():
    from trustloc.experiments import all_experiments

    assert set(claims.CLAIMS) <= set(all_experiments())


# --- the HTML page ------------------------------------------------------------------------
def _run_folder(tmp_path: Path, quick: bool) -> Path:
    from trustloc import style

    fig, ax = style.subplots(figsize=(3, 2))
    ax.plot([0, 1], [1, 2], **style.series(0))
    png = style.save(fig, tmp_path / "fig", "f", svg=False)
    run = tmp_path / "run"
    d = run / "magd-step-size"
    d.mkdir(parents=True)
    s = _magd(1.5, 1.6)
    s["p_d"] = float("nan")
    s["_meta"] = {"paper_label": "tab:simuMAGD", "title": "MAGD", "seed": 3, "quick": quick}
    (d / "summary.json").write_text(json.dumps(s))
    (d / "magd.png").write_bytes(png.read_bytes())
    return run


def test_write_report(tmp_path):
    run = _run_folder(tmp_path, quick=True)
    page = write_report(run, timings={"magd-step-size": {"wall_s": 1.5, "n_cells": 2,
                                                         "n_resumed": 0}})
    text = page.read_text()
    assert "quick-banner" in text and "data:image/png;base64," in text
    assert 'id="magd-step-size"' in text and 'id="ranging-error"' in text  # run / not run
    assert "Not in this run" in text
    assert "<script" not in text and "http://" not in text and "https://" not in text
    assert "1.47" in text and "1.50" in text  # paper beside ours
    agg = json.loads((run / "summary.json").read_text())  # strict JSON: NaN became null
    assert agg["experiments"]["magd-step-size"]["p_d"] is None
    assert agg["_run"]["seeds"] == [3] and agg["_run"]["timings"]["magd-step-size"]["n_cells"] == 2
    # a rebuild keeps the timings of the run
    write_report(run)
    agg = json.loads((run / "summary.json").read_text())
    assert agg["_run"]["timings"]["magd-step-size"]["wall_s"] == 1.5
    full = _run_folder(tmp_path / "b", quick=False)
    assert "quick-banner" not in write_report(full).read_text()


def test_write_report_rejects_empty_folder(tmp_path):
    from trustloc.errors import InputError

    with pytest.raises(InputError, match="DIR"):
        write_report(tmp_path)


def test_output_page(tmp_path):
    from trustloc.errors import InputError

    run = _run_folder(tmp_path, quick=False) / "magd-step-size"
    page = write_output_page(run, title="my simulation", description="a & b")
    text = page.read_text()
    assert "<h1>my simulation</h1>" in text and "a &amp; b" in text
    assert text.count("data:image/png;base64,") == 1
    assert "magd_error_m" in text
    with pytest.raises(InputError, match="summary.json"):
        write_output_page(tmp_path)
    (tmp_path / "summary.json").write_text("[1, 2]")
    with pytest.raises(InputError, match="JSON object"):
        write_output_page(tmp_path)


def test_report_command(tmp_path, capsys):
    from trustloc.cli import main

    run = _run_folder(tmp_path, quick=True)
    assert main(["report", str(run)]) == 0
    assert "report.html" in capsys.readouterr().out
    assert main(["report", str(run / "magd-step-size")]) == 0  # an output folder
    assert main(["report", str(tmp_path / "missing")]) == 1
    assert "DIR" in capsys.readouterr().err
    assert main(["report", str(run), "--only", "nope"]) == 1


def test_summary_lines_show_the_paper_value():
    lines = claims.summary_lines("magd-step-size", _magd(1.5, 1.6))
    assert lines[0].startswith("MAGD mean error: paper 1.47, ours 1.50 m")
    assert lines[-1].startswith("verdict: ")
    assert claims.summary_lines("unknown", {"a": 1.0, "b": "x"}) == ["a: 1.00"]


# --- the figure style ---------------------------------------------------------------------
def test_style_saves_png_and_svg_and_restores_rc(tmp_path):
    import matplotlib

    from trustloc import style
    from trustloc.errors import InputError

    before = matplotlib.rcParams["axes.prop_cycle"]
    fig, ax = style.subplots()
    assert matplotlib.rcParams["font.size"] == style.RC["font.size"]
    style.draw_crlb(ax, [0, 1], [1, 1])
    style.mark_paper(ax, 0.5, label="paper")
    style.mark_paper(ax, 0.3, axis="x", span=(0, 1))
    with pytest.raises(InputError, match="axis"):
        style.mark_paper(ax, 0.5, axis="z")
    png = style.save(fig, tmp_path, "x")
    assert png.exists() and (tmp_path / "x.svg").exists()
    assert matplotlib.rcParams["axes.prop_cycle"] == before
    # neighbouring series differ in line style and marker, not only in colour
    a, b = style.series(0), style.series(1)
    assert a["ls"] != b["ls"] and a["marker"] != b["marker"]
    lum = [_luminance(c) for c in style.COLORS[:4]]
    assert min(abs(x - y) for x, y in zip(lum, lum[1:])) > 0.05


def _luminance(hexcolor: str) -> float:
    r, g, b = (int(hexcolor[i:i + 2], 16) / 255 for i in (1, 3, 5))
    return 0.2126 * r + 0.7152 * g + 0.0722 * b


def test_fmt_numbers():
    from trustloc.report.html import _fmt

    assert _fmt(1.4712) == "1.47" and _fmt(0.0441) == "0.044" and _fmt(12345.4) == "12345"
    assert _fmt(1.5e7) == "1.5e+07" and _fmt(2.5e-4) == "0.00025"
    assert _fmt(math.nan) == "nan" and _fmt(True) == "yes" and _fmt((0.89, 0.95)) == "[0.89, 0.95]"


def test_real_uwb_claim_counts_replayed_attacks():
    att = {"caseA": {"ekf:bias:random:none": {"rmse_attack_m": 3.0},
                     "ekf:bias:random:tad": {"rmse_attack_m": 1.0},
                     "ekf:manipulation:random:none": {"rmse_attack_m": 2.0},
                     "ekf:manipulation:random:tad": {"rmse_attack_m": 2.5}}}
    methods = {"caseA": {"ekf": {"rmse_3d_m": 0.4}, "authors-LS": {"rmse_3d_m": 0.5}}}
    a = claims.assess("real-uwb", {"attack": att, "methods": methods})
    (c, v), = a.results
    assert v.status == claims.PARTLY and "1 of 2" in v.reason
    row, = a.comparisons
    assert row.ours == 0.4 and "authors-LS 0.50 m" in row.quantity and row.deviation == "–"


def test_real_uwb_claim_reads_tad_numbers_beside_the_attack():
    att = {"c": {"gn-h:bias:random": {"rmse_attack_m": 9.0, "rmse_attack_tad_m": 3.0,
                                      "rmse_attack_tad_range_m": [3.0, 3.0]},
                 "gn-h:manipulation:random": {"rmse_attack_m": 9.0, "rmse_attack_tad_m": 3.0}}}
    (c, v), = claims.assess("real-uwb", {"attack": att, "methods": {}}).results
    assert v.status == claims.HOLDS and "2 of 2" in v.reason
