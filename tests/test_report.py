"""The report: paper values, claims computed from numbers, the HTML page, the figure style."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from trustloc import paper
from trustloc.experiments import _claims as claims
from trustloc.report import write_output_page, write_report
from trustloc.report.text import summary_lines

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


# --- the summary of a magd-step-size run (the claims' own tests: tests/test_claims.py) ----
def _magd(magd, best, alpha01=10.0, spread=0.05):
    return {"magd_error_m": magd, "best_fixed_step": {"alpha": 1.5, "error_m": best},
            "alpha_0.1_over_best": alpha01,
            "flat_region_1.4_2.9_m": {"spread_over_best": spread},
            "fixed_step_error_m": {"0.1": 16.0, "1.5": best},
            "magd_error_by_n_anchors_m": {"5": 2.0, "10": 1.0},
            "best_fixed_error_by_n_anchors_m": {"5": 2.5, "10": 0.9}}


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
    lines = summary_lines("magd-step-size", _magd(1.5, 1.6))
    assert lines[0].startswith("MAGD mean error: paper 1.47, ours 1.50 m")
    # without per-run rows no claim of magd-step-size can be decided
    assert any(line.startswith("verdict: not evaluated") for line in lines)
    assert summary_lines("unknown", {"a": 1.0, "b": "x"}) == ["a: 1.00"]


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


def _entries(exp_id, summary):
    return {c["id"]: c for c in claims.evaluate_claims(exp_id, summary)}


def test_real_uwb_claim_counts_replayed_attacks():
    att = {"caseA": {"ekf:bias:random:none": {"rmse_attack_m": 3.0},
                     "ekf:bias:random:tad": {"rmse_attack_m": 1.0},
                     "ekf:manipulation:random:none": {"rmse_attack_m": 2.0},
                     "ekf:manipulation:random:tad": {"rmse_attack_m": 2.5}}}
    methods = {"caseA": {"ekf": {"rmse_3d_m": 0.4}, "authors-LS": {"rmse_3d_m": 0.5}}}
    v = _entries("real-uwb", {"attack": att, "methods": methods})["tad-lowers-error-real-uwb"]
    assert v["verdict"] == claims.PARTLY and "1 of 2" in v["reason"]
    row, = claims.comparisons("real-uwb", {"attack": att, "methods": methods})
    assert row.ours == 0.4 and "authors-LS 0.50 m" in row.quantity and row.deviation == "–"


def test_real_uwb_claim_reads_tad_numbers_beside_the_attack():
    att = {"c": {"gn-h:bias:random": {"rmse_attack_m": 9.0, "rmse_attack_tad_m": 3.0,
                                      "rmse_attack_tad_range_m": [3.0, 3.0]},
                 "gn-h:manipulation:random": {"rmse_attack_m": 9.0, "rmse_attack_tad_m": 3.0}}}
    v = _entries("real-uwb", {"attack": att, "methods": {}})["tad-lowers-error-real-uwb"]
    assert v["verdict"] == claims.HOLDS and "2 of 2" in v["reason"]


def test_report_page_layout_from_the_recorded_run(tmp_path):
    """Contents, configuration and readings collapsed, no paper column beyond the paper,
    estimate ± SE and the rule beside each claim, α0 without a unit, the natural-log note."""
    import re
    import shutil

    rec = Path(__file__).resolve().parents[1] / "docs" / "repro" / "full-run"
    if not rec.is_dir():
        pytest.skip("no recorded full run")
    for eid in ("magd-step-size", "optimal-attack", "ranging-error"):
        shutil.copytree(rec / eid, tmp_path / eid)
    text = write_report(tmp_path).read_text()
    assert "<nav id='toc'>" in text and "<details open" not in text
    assert "<summary>readings in force</summary>" in text
    sec = text[text.index('id="optimal-attack"'):]
    sec = sec[:sec.index("</section>")]
    assert "Beyond the paper" in sec and "<th>deviation</th>" not in sec
    magd = text[text.index('id="magd-step-size"'):]
    magd = magd[:magd.index("</section>")]
    assert "magd-beats-best-fixed-step" in magd and " ± " in magd and "2 SE" in magd
    assert re.search(r"best fixed step α0</td><td class='mono'>tab:simuMAGD</td>"
                     r"<td class='num'>1\.50</td>", magd)
    assert "read as ln" in text
    # the verdict line counts the claims' verdicts, never "0 of 1 claims hold"
    assert re.search(r"Verdict:</strong> .*?— of \d+ claims: ", magd)


def _ru_runs(none, tad, clean=1.0, case="c", g=("ekf-h", "bias", "random")):
    """Per-draw rows of one attacked row (kind = "run")."""
    rows = []
    for det, vals in (("none", none), ("tad", tad)):
        rows += [{"kind": "run", "case": case, "method": g[0], "mode": g[1], "strategy": g[2],
                  "detector": det, "run": k, "rmse_attack_m": v, "rmse_clean_m": clean,
                  "median_attack_m": v, "p_d": 0.5, "p_f": 0.1, "p_f_clean": 0.1}
                 for k, v in enumerate(vals)]
    return rows


def test_real_uwb_claims_read_medians_and_shares_of_the_draws():
    """Bimodal draws: a mean would call TAD worse (one 90 m draw), the median and the share
    of draws over twice the clean RMSE do not."""
    from trustloc.experiments.real_uwb import attack_stats

    none = [9.0, 8.0, 10.0, 9.5, 8.5, 9.0, 11.0, 10.0, 9.0, 8.0]
    tad = [1.1, 1.0, 90.0, 1.2, 1.0, 0.9, 1.1, 1.0, 1.3, 1.0]
    assert np.mean(tad) > np.mean(none)
    rows = _ru_runs(none, tad)
    st = attack_stats([r for r in rows if r["detector"] == "tad"])
    assert st["runs"] == 10 and st["rmse_attack_median_m"] == pytest.approx(1.05)
    assert st["share_over_2x_clean"] == pytest.approx(0.1)
    summary = {"attack": {}, "methods": {}}
    ent = {c["id"]: c for c in claims.evaluate_claims("real-uwb", summary, rows)}
    v = ent["tad-lowers-error-real-uwb"]
    assert v["verdict"] == claims.HOLDS and "10–10 draws" not in v["reason"]
    assert "1 of 1" in v["reason"] and "10 draws" in v["reason"]
    f = ent["tad-fewer-failed-draws-real-uwb"]
    assert f["statistic"] == "share" and f["estimate"] == pytest.approx(0.1 - 1.0)
    assert f["n"] == 10 and f["few_runs"]                 # 10 < MIN_RUNS draws in all
    # a TAD whose median is lower but that fails more draws does not count
    tad2 = [1.0] * 6 + [30.0] * 4            # median 1.0, 40 % of draws over 2 m
    none2 = [1.5] * 8 + [2.5] * 2            # median 1.5, 20 %
    v2 = {c["id"]: c for c in claims.evaluate_claims("real-uwb", summary,
                                                     _ru_runs(none2, tad2))}
    assert v2["tad-lowers-error-real-uwb"]["verdict"] == claims.NOT_HOLD


def test_real_uwb_summary_is_the_median_never_the_mean(tmp_path):
    from trustloc.experiments.real_uwb import RealUWB, RealUWBConfig

    rows = _ru_runs([9.0, 8.0, 10.0], [1.0, 50.0, 1.2])
    s = RealUWB().summarize(rows, RealUWBConfig())
    e = s["attack"]["c"]["ekf-h:bias:random:tad"]
    assert e["rmse_attack_m"] == e["rmse_attack_median_m"] == 1.2
    assert e["share_over_2x_clean"] == pytest.approx(1 / 3) and e["runs"] == 3


def test_report_rebuilds_the_page_of_a_command_output_folder(tmp_path, capsys):
    """``trustloc report DIR`` on a localize / evaluate / calibrate folder (meta.json,
    metrics.json, fit.json without a summary.json) rebuilds its page."""
    import json

    from trustloc.cli import main

    for name in ("meta.json", "metrics.json", "fit.json"):
        d = tmp_path / name.split(".")[0]
        d.mkdir()
        (d / name).write_text(json.dumps({"rmse_3d_m": 0.5}))
        assert main(["report", str(d)]) == 0
        assert (d / "report.html").is_file()
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["report", str(empty)]) == 1
    assert "fit.json" in capsys.readouterr().err


def test_index_md_gives_key_numbers_verdicts_and_links(tmp_path):
    """index.md: a link to report.html, per experiment its summary lines (the terminal's)
    and its figures; no raw JSON dump."""
    import json

    from trustloc.report import write_index

    d = tmp_path / "magd-step-size"
    d.mkdir()
    (d / "summary.json").write_text(json.dumps({
        "_meta": {"paper_label": "tab:simuMAGD", "title": "MAGD", "seed": 0, "quick": True},
        "magd_error_m": 1.7}))
    (d / "fig.png").write_bytes(b"\x89PNG")
    text = write_index(tmp_path, ["magd-step-size", "missing"]).read_text()
    assert "[report.html](report.html)" in text and "## magd-step-size (tab:simuMAGD)" in text
    assert "quick run" in text and "![fig.png](magd-step-size/fig.png)" in text
    assert "```json" not in text and "## missing" not in text
