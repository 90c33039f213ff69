"""``trustloc trajectory info`` on real, synthetic and broken files."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from trustloc.cli import main

FIX = Path(__file__).resolve().parent / "data" / "trajectories"
REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "trajectories"
UZH = REAL / "uzhfpv_indoor_forward_7_snapdragon_gt_10hz.csv"
EUROC = REAL / "euroc_V1_02_medium_gt_200hz.csv"


@pytest.mark.skipif(not UZH.exists(), reason="shared UZH-FPV file not present")
def test_info_real_file_table(capsys):
    assert main(["trajectory", "info", str(UZH)]) == 0
    out = capsys.readouterr().out
    rows = dict(line.split(None, 1) for line in out.strip().splitlines())
    assert rows["samples"].strip() == "668"
    assert float(rows["rate_hz"]) == pytest.approx(10.0, rel=0.01)
    assert float(rows["speed_mean_mps"]) == pytest.approx(4.7, rel=0.03)


@pytest.mark.skipif(not EUROC.exists(), reason="shared EuRoC file not present")
def test_info_real_file_json(capsys):
    assert main(["trajectory", "info", str(EUROC), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["samples"] == 16702 and info["format"] == "euroc"
    assert info["gap_count"] == 0


def test_info_gaps_and_max_gap(capsys):
    assert main(["trajectory", "info", str(FIX / "tum_gaps.txt"), "--json",
                 "--max-gap", "2.0"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["gap_count"] == 1 and info["gaps"] == [[3.8, 2.5]]


def test_info_generic_file_with_options(capsys):
    f = str(FIX / "generic_semicolon_ms.csv")
    assert main(["trajectory", "info", f, "--time-col", "t_rel", "--pos-cols",
                 "east,north,up", "--time-unit", "ms", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["duration_s"] == pytest.approx(0.96, abs=1e-12)


@pytest.mark.parametrize("text, fragment", [
    ("", "empty file"),
    ("timestamp,tx,ty,tz\n0,0,0,0\n0,1,0,0\n", "line 3: duplicate"),
    ("timestamp,tx,ty,tz\n0,0,0,0\n1,x,0,0\n", "line 3, column 2"),
    ("frame;east;north;up\n1;0;0;0\n2;1;0;0\n", "--time-col"),
])
def test_info_bad_file_one_line_exit_1(tmp_path, capsys, text, fragment):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    assert main(["trajectory", "info", str(p)]) == 1
    cap = capsys.readouterr()
    assert cap.out == ""
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("trustloc: error: ")
    assert fragment in lines[0]
    assert "Traceback" not in cap.err


def test_info_missing_file(tmp_path, capsys):
    assert main(["trajectory", "info", str(tmp_path / "nope.csv")]) == 1
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "nope.csv" in err


@pytest.mark.slow
def test_info_subprocess_no_traceback(tmp_path):
    p = tmp_path / "garbage.txt"
    p.write_text("# timestamp tx ty tz qx qy qz qw\n0 0 0 0 0 0 0 1\n1 0 0\n")
    r = subprocess.run([sys.executable, "-m", "trustloc", "trajectory", "info", str(p)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 1
    assert "Traceback" not in r.stderr
    assert r.stderr.strip().splitlines() == [r.stderr.strip()]
    assert "line 3" in r.stderr and "missing column" in r.stderr


def test_info_json_is_strict_json_when_every_step_is_a_gap(tmp_path, capsys):
    # speeds are NaN when every step is longer than --max-gap; "NaN" is not JSON
    p = tmp_path / "three.csv"
    p.write_text("timestamp,tx,ty,tz\n0,0,0,0\n1,1,1,1\n2,2,2,2\n")
    assert main(["trajectory", "info", str(p), "--json", "--max-gap", "0.5"]) == 0

    def refuse(c):
        raise ValueError(f"non-standard JSON constant {c}")

    info = json.loads(capsys.readouterr().out, parse_constant=refuse)
    assert info["gap_count"] == 2
    assert info["speed_mean_mps"] is None and info["speed_max_mps"] is None
    assert main(["trajectory", "info", str(p), "--json"]) == 0
    info = json.loads(capsys.readouterr().out, parse_constant=refuse)
    assert info["speed_mean_mps"] == pytest.approx(3 ** 0.5, rel=1e-12)


@pytest.mark.parametrize("make, extra, fragment", [
    (lambda d: d, [], "Is a directory"),
    (lambda d: _w(d, "timestamp,tx,ty,tz\n0,0,0,0\n1,1_0,0,0\n"), [], "line 3, column 2"),
    (lambda d: _w(d, "timestamp,tx,ty,tz\n0,0,0,0\n1,nan,0,0\n"), [], "non-finite value nan"),
    (lambda d: _w(d, "\ufefftimestamp,tx,ty,tz\r\n0,0,0,0\r\n0,1,0,0\r\n"), [],
     "line 3: duplicate"),
    (lambda d: _w(d, "t\n0\n1\n"), [], "--pos-cols"),
    (lambda d: _w(d, "timestamp,tx,ty,tz\n0,0,0,0\n1,1,0,0\n"), ["--max-gap", "0"],
     "'--max-gap' option"),
    (lambda d: _w(d, "timestamp,tx,ty,tz\n0,0,0,0\n1,1,0,0\n"), ["--pos-cols", "tx,ty"],
     "'--pos-cols' option"),
    (lambda d: _w(d, "timestamp,tx,ty,tz\n0,0,0,0\n1,1,0,0\n"), ["--time-col", "9"],
     "column index 9"),
    (lambda d: _w(d, "timestamp,tx,ty,tz\n0,0,0,0\n1,1,0,0\n"), ["--delimiter", "ab"],
     "'--delimiter' option"),
])
def test_info_more_bad_inputs_one_line_exit_1(tmp_path, capsys, make, extra, fragment):
    assert main(["trajectory", "info", str(make(tmp_path))] + extra) == 1
    cap = capsys.readouterr()
    assert cap.out == ""
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("trustloc: error: ")
    assert fragment in lines[0]


def _w(d, text):
    p = d / "f.csv"
    p.write_bytes(text.encode("utf-8"))
    return p
