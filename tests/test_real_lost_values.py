"""Lost and invalid values in real logs (issue 19, item 1): corrupted copies of the shared
Hanyang files with a lost-signal RSSI (-inf) are read, the value dropped and counted per file
and column, the summary line names the count, and meta.json / fit.json hold it."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from trustloc.cli import main

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "measurements" / "uwb-hanyang"
needs_data = pytest.mark.skipif(not DATA.is_dir(), reason="Hanyang UWB data not present")
CASE = "LOS_Trajectory_A_Case_1"


def _inject(path: Path, column: str, lines, value: str = "-inf") -> None:
    text = path.read_text().splitlines()
    j = text[0].split(",").index(column)
    for k in lines:                     # 1-based data line numbers of the file (header = 1)
        parts = text[k - 1].split(",")
        parts[j] = value
        text[k - 1] = ",".join(parts)
    path.write_text("\n".join(text) + "\n")


@needs_data
def test_case_with_inf_rssi_localizes_and_counts(tmp_path, capsys):
    from trustloc.io.readers import read_hanyang_uwb

    case = tmp_path / CASE
    shutil.copytree(DATA / "dynamic" / CASE, case)
    _inject(case / "A5.csv", "field.rssi", (12, 300, 1158))
    _inject(case / "A3.csv", "field.distanceFromTag", (40,), "nan")
    clean = read_hanyang_uwb(DATA / "dynamic" / CASE)
    log = read_hanyang_uwb(case)
    assert len(log) == len(clean)              # every row keeps its other valid field
    assert np.isnan(log.range_m).sum() == 1 and np.isnan(log.rssi_dbm).sum() == 3
    assert log.report["dropped"] == {"non-finite rssi_dbm": 3, "non-finite range_m": 1}
    assert log.report["anchor_files"]["A5.csv"]["dropped"] == {"non-finite rssi_dbm": 3}
    assert log.report["anchor_files"]["A3.csv"]["dropped"] == {"non-finite range_m": 1}
    out = tmp_path / "out"
    assert main(["localize", str(case), "--format", "hanyang-uwb", "--out", str(out),
                 "--no-plot"]) == 0
    text = capsys.readouterr().out
    assert "dropped 1 non-finite range_m, 3 non-finite rssi_dbm" in text
    meta = json.loads((out / "meta.json").read_text())
    assert meta["log"]["dropped"]["non-finite rssi_dbm"] == 3
    assert meta["log"]["anchor_files"]["A5.csv"]["dropped"]["non-finite rssi_dbm"] == 3


@needs_data
def test_static_set_with_inf_rssi_calibrates_and_counts(tmp_path, capsys):
    static = tmp_path / "static"
    shutil.copytree(DATA / "static" / "LOS_height_100.0cm", static)
    _inject(static / "30m.csv", "RSSI(dBm)", (45,))
    out = tmp_path / "out"
    assert main(["calibrate", str(static), "--out", str(out), "--no-plot"]) == 0
    assert "dropped 1 non-finite RSSI(dBm)" in capsys.readouterr().out
    fit = json.loads((out / "fit.json").read_text())
    assert fit["reader"]["dropped"] == {"non-finite RSSI(dBm)": 1}
    assert fit["reader"]["files"]["30m.csv"]["dropped"] == {"non-finite RSSI(dBm)": 1}
    assert fit["n_skipped"] == 1


def test_truth_and_track_lost_rows(tmp_path):
    """A track row with a lost position is a row without a fix (counted); a truth row with
    a lost value is dropped."""
    from trustloc.real.evaluate import read_hanyang_truth, read_track

    f = tmp_path / "track.csv"
    f.write_text("t_s,x_m,y_m,z_m\n0,1,2,3\n1,nan,2,3\n2,1,2,3\n")
    tr = read_track(f)
    assert tr.fix.tolist() == [True, False, True]
    assert tr.report["dropped"] == {"non-finite position": 1}
    g = tmp_path / "trajectory.csv"
    g.write_text("timestamp,x,y,z\n1e18,0,0,0\n1.1e18,nan,0,0\n1.2e18,1,0,0\n")
    t, xyz = read_hanyang_truth(g)
    assert t.size == 2 and np.all(np.isfinite(xyz))
