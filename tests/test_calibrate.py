"""Path-loss calibration: OLS fit with intervals, fit.json/ranging.toml, RSSI ranges."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from trustloc.cli import main
from trustloc.errors import InputError
from trustloc.io.log import MeasurementLog
from trustloc.io.models import load_ranging
from trustloc.models.ranging import RangingModel, range_from_rssi
from trustloc.real.calibrate import fit_path_loss
from trustloc.real.pipeline import LocalizeConfig, localize_log

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "measurements" / "uwb-hanyang"
needs_data = pytest.mark.skipif(not DATA.is_dir(), reason="Hanyang UWB data not present")


@pytest.mark.parametrize("base", ["10", "e"])
def test_exact_recovery_without_noise(base):
    d = np.repeat([2.0, 5.0, 10.0, 20.0, 40.0], 3)
    lf = math.log(10) if base == "10" else 1.0
    y = -45.0 - 10 * 2.2 * np.log(d) / lf
    fit = fit_path_loss(d, y, log_base=base)
    assert fit.p0_dbm == pytest.approx(-45.0, abs=1e-9)
    assert fit.n_p == pytest.approx(2.2, abs=1e-12)
    assert fit.sigma_db < 1e-9 and fit.n_samples == d.size and fit.n_skipped == 0


def test_against_linregress_and_intervals():
    rng = np.random.default_rng(7)
    d = np.repeat(np.arange(2.0, 62.0, 2.0), 20)
    y = -40.0 - 10 * 1.8 * np.log10(d) + rng.normal(0, 2.0, d.size)
    y[[3, 50]] = np.nan                                     # missing samples: counted
    fit = fit_path_loss(d, y, log_base="10")
    ok = np.isfinite(y)
    lr = stats.linregress(-10 * np.log10(d[ok]), y[ok])     # independent computation
    assert fit.n_p == pytest.approx(lr.slope, rel=1e-10)
    assert fit.p0_dbm == pytest.approx(lr.intercept, rel=1e-10)
    tq = stats.t.ppf(0.975, ok.sum() - 2)
    assert fit.n_p_ci[1] - fit.n_p == pytest.approx(tq * lr.stderr, rel=1e-8)
    assert fit.p0_ci[1] - fit.p0_dbm == pytest.approx(tq * lr.intercept_stderr, rel=1e-8)
    assert fit.n_skipped == 2 and fit.n_samples == d.size - 2
    # the true values lie within the intervals (a fixed draw; 4-SE margin on σ)
    assert fit.n_p_ci[0] < 1.8 < fit.n_p_ci[1] and fit.p0_ci[0] < -40 < fit.p0_ci[1]
    assert fit.sigma_ci[0] < fit.sigma_db < fit.sigma_ci[1]
    assert abs(fit.sigma_db - 2.0) < 4 * 2.0 / math.sqrt(2 * ok.sum())
    means = {r["distance_m"]: r["mean_rssi_dbm"] for r in fit.per_distance}
    assert means[10.0] == pytest.approx(np.nanmean(y[d == 10.0]))


def test_fit_errors():
    with pytest.raises(InputError, match="2 or more distances"):
        fit_path_loss([5.0, 5.0, 5.0], [-60.0, -61.0, -59.0])
    with pytest.raises(InputError, match="log_base"):
        fit_path_loss([1.0, 2.0, 3.0], [-1.0, -2.0, -3.0], log_base="2")
    with pytest.raises(InputError, match="distance_m"):
        fit_path_loss([0.0, 2.0, 3.0], [-1.0, -2.0, -3.0])


@needs_data
def test_cli_on_static_slice(tmp_path, capsys):
    src = DATA / "static" / "LOS_height_100.0cm"
    folder = tmp_path / "static"
    folder.mkdir()
    for name in ("2m.csv", "10m.csv", "30m.csv", "58m.csv"):
        shutil.copy(src / name, folder / name)
    # a blank RSSI cell is a skipped sample
    lines = (folder / "10m.csv").read_text().splitlines()
    head = lines[0].split(",")
    k = head.index("RSSI(dBm)")
    cells = lines[5].split(",")
    cells[k] = ""
    lines[5] = ",".join(cells)
    (folder / "10m.csv").write_text("\n".join(lines) + "\n")
    out = tmp_path / "cal"
    assert main(["calibrate", str(folder), "--format", "hanyang-static", "--out", str(out),
                 "--no-plot"]) == 0
    fit = json.loads((out / "fit.json").read_text())
    for key in ("p0_dbm", "n_p", "sigma_db", "p0_dbm_ci", "n_p_ci", "sigma_db_ci", "d0_m",
                "log_base", "n_samples", "n_skipped"):
        assert key in fit
    assert fit["n_skipped"] == 1 and fit["log_base"] == "10" and fit["d0_m"] == 1.0
    assert fit["reader"]["skipped_short"] == 4 * 6                 # summary lines
    # ranging.toml is a RangingModel with the fitted values
    assert "[scenario.ranging]" in (out / "ranging.toml").read_text()   # simulate merges it
    model = load_ranging(out / "ranging.toml")
    assert isinstance(model, RangingModel)
    assert model.n_p == pytest.approx(fit["n_p"]) and model.p0_dbm == pytest.approx(
        fit["p0_dbm"])
    assert model.sigma_r_min_db == model.sigma_r_max_db == pytest.approx(fit["sigma_db"])
    assert "n_p" in capsys.readouterr().out


@needs_data
def test_full_los_fit_matches_dataset_description():
    """The dataset README: a plain log10 fit gives n_p ≈ 0.7-0.8, σ ≈ 2-3 dB."""
    from trustloc.io.readers import read_hanyang_static

    s = read_hanyang_static(DATA / "static" / "LOS_height_100.0cm", columns=("RSSI(dBm)",))
    fit = fit_path_loss(s.distance_m, s.values["RSSI(dBm)"])
    assert 0.6 < fit.n_p < 0.9 and 2.0 < fit.sigma_db < 3.0


def test_rssi_ranges_localize_exactly_without_noise():
    model = RangingModel(n_p=2.0, p0_dbm=-40.0, sigma_r_min_db=1.0, sigma_r_max_db=1.0,
                         log_base="10")
    anchors = np.array([[2.5775, 0.87, 1.97], [2.5775, -0.87, 1.97], [2.5775, -0.87, 0.5],
                        [0.69, 0.87, 0.5]])
    target = np.array([-8.0, 4.0, 1.0])
    rows = []
    for k in range(40):
        a = anchors[k % 4]
        d = np.linalg.norm(target - a)
        rows.append((1000.0 + 0.025 * k, str(k % 4), a, -40.0 - 20.0 * np.log10(d)))
    n = len(rows)
    lg = MeasurementLog(np.array([r[0] for r in rows]), np.full(n, "t"),
                        np.array([r[1] for r in rows]), np.array([r[2] for r in rows]),
                        np.full(n, np.nan), np.array([r[3] for r in rows]), np.full(n, np.nan),
                        None, {}, "")
    assert np.allclose(range_from_rssi(lg.rssi_dbm[:4], model),
                       np.linalg.norm(target - anchors, axis=1))
    res = localize_log(lg, LocalizeConfig(method="gn-h", height_m=1.0, ranges="rssi"),
                       ranging=model)
    assert np.allclose(res.position_m[res.usable], target, atol=1e-6)
    with pytest.raises(InputError, match="no range_m"):
        localize_log(lg, LocalizeConfig(method="gn-h", height_m=1.0))
