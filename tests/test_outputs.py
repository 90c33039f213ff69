"""Outputs are all or nothing, follow the umask, and a full disk is one line (issue 22).

``trustloc.io.outputs.output_folder`` stages every command's outputs in a temporary folder
beside ``--out`` and moves them into place only on success. Full-disk tests use a 100 kB
tmpfs where one can be mounted (root), and an injected ENOSPC everywhere.
"""

from __future__ import annotations

import errno
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from trustloc.cli import main
from trustloc.errors import OutputError
from trustloc.io.outputs import (
    MANIFEST,
    atomic_write_text,
    csv_cell,
    csv_uncell,
    output_folder,
)

HEADER = "t_s,target_id,anchor_id,anchor_x_m,anchor_y_m,anchor_z_m,range_m"
ANCHORS = [(0.0, 0.0, 0.0), (20.0, 0.0, 1.0), (0.0, 20.0, 2.0), (20.0, 20.0, 8.0),
           (10.0, -5.0, 5.0)]


def _log_text(n_steps: int = 60) -> str:
    """A clean log: one target flying through five anchors, 10 Hz, exact ranges."""
    rows = []
    for k in range(n_steps):
        t = 0.1 * k
        p = np.array([5.0 + 0.2 * k, 6.0, 3.0])
        for j, a in enumerate(ANCHORS):
            r = float(np.linalg.norm(p - np.array(a)))
            rows.append(f"{t + 0.001 * j:.3f},tag,A{j},{a[0]},{a[1]},{a[2]},{r!r}")
    return HEADER + "\n" + "\n".join(rows) + "\n"


def _truth_text(n_steps: int = 60) -> str:
    return "t_s,x,y,z\n" + "".join(f"{0.1 * k:.3f},{5.0 + 0.2 * k},6.0,3.0\n"
                                   for k in range(n_steps))


def _static_folder(root: Path, rssi=None) -> Path:
    """A folder of <d>m.csv files with RSSI following a path-loss law (plus a ripple)."""
    d = root / "static"
    d.mkdir()
    for i, dist in enumerate((2, 4, 8, 16)):
        vals = [-40.0 - 20.0 * np.log10(dist) + 0.5 * ((j % 5) - 2) for j in range(30)]
        if rssi is not None:
            vals = [rssi(dist, j) for j in range(30)]
        (d / f"{dist}m.csv").write_text("RSSI(dBm),Distance\n"
                                        + "".join(f"{float(v)!r},{dist + 0.1}\n" for v in vals))
    return d


def _err_line(capsys) -> str:
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1, cap.err
    assert lines[0].startswith("trustloc: error: "), lines[0]
    return lines[0]


def _no_temp_left(folder: Path) -> None:
    assert not [p for p in folder.iterdir() if p.name.endswith(".tmp")], list(folder.iterdir())


# ------------------------------------------------------------------ the helper itself
def test_output_folder_moves_into_place_and_replaces_a_previous_run(tmp_path):
    out = tmp_path / "a" / "b" / "out"
    with output_folder(out) as o:
        (o / "one.txt").write_text("1")
        (o / "two.txt").write_text("2")
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST, "one.txt", "two.txt"]
    (out / "mine.txt").write_text("the user's own file")
    with output_folder(out) as o:            # a rerun that writes only one.txt
        (o / "one.txt").write_text("1b")
    # two.txt belonged to the previous run (manifest) and goes; the user's file stays
    assert (out / "one.txt").read_text() == "1b" and not (out / "two.txt").exists()
    assert (out / "mine.txt").exists()
    _no_temp_left(out.parent)


def test_failed_run_leaves_previous_outputs_and_creates_no_folder(tmp_path):
    out = tmp_path / "out"
    with output_folder(out) as o:
        (o / "track.csv").write_text("old track")
        (o / "metrics.json").write_text("old metrics")
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    with pytest.raises(ValueError, match="late"):
        with output_folder(out) as o:
            (o / "track.csv").write_text("new track")
            raise ValueError("bad truth found late")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    _no_temp_left(tmp_path)
    fresh = tmp_path / "x" / "y" / "new"
    with pytest.raises(ValueError):
        with output_folder(fresh) as o:
            (o / "track.csv").write_text("t")
            raise ValueError("boom")
    assert not (tmp_path / "x").exists()             # no folder, not even the parents
    _no_temp_left(tmp_path)


def test_injected_enospc_is_one_line_naming_the_file(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(OutputError) as ei:
        with output_folder(out) as o:
            with open(o / "track.csv", "w") as fh:
                fh.write("t_s,x\n")
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    msg = str(ei.value)
    assert "\n" not in msg and str(out / "track.csv") in msg and "No space left" in msg
    assert not out.exists()
    _no_temp_left(tmp_path)


def test_out_that_is_a_file_is_refused(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    log = tmp_path / "log.csv"
    log.write_text(_log_text())
    assert main(["localize", str(log), "--out", str(f), "--no-plot", "--quiet"]) == 1
    assert "'--out' option must be a folder" in _err_line(capsys)
    assert f.read_text() == "x"


@pytest.mark.parametrize("mask", [0o022, 0o077])
def test_outputs_follow_the_umask(tmp_path, mask):
    old = os.umask(mask)
    try:
        atomic_write_text(tmp_path / "report.html", "<html>")
        with output_folder(tmp_path / "out") as o:
            (o / "meta.json").write_text("{}")
            (o / "demo").mkdir()
            (o / "demo" / "s.csv").write_text("a")
    finally:
        os.umask(old)
    f = 0o666 & ~mask
    d = 0o777 & ~mask
    assert stat.S_IMODE((tmp_path / "report.html").stat().st_mode) == f
    assert stat.S_IMODE((tmp_path / "out").stat().st_mode) == d
    assert stat.S_IMODE((tmp_path / "out" / "meta.json").stat().st_mode) == f
    assert stat.S_IMODE((tmp_path / "out" / "demo").stat().st_mode) == d
    assert stat.S_IMODE((tmp_path / "out" / "demo" / "s.csv").stat().st_mode) == f


@pytest.mark.slow
def test_sweep_outputs_follow_the_umask(tmp_path, monkeypatch):
    import _exp_fixture as selftest

    from trustloc.runner import run_experiment

    monkeypatch.setenv(selftest.SelfTestSweep.sleep_env, "0")
    old = os.umask(0o022)
    try:
        res = run_experiment("selftest-sweep", out=tmp_path, workers=1, quiet=True,
                             plot=False, quick=True)
    finally:
        os.umask(old)
    for name in ("results.csv", "summary.json"):
        assert stat.S_IMODE((res.out_dir / name).stat().st_mode) == 0o644
    cell = next((res.out_dir / "cells").glob("*.json"))
    assert stat.S_IMODE(cell.stat().st_mode) == 0o644


@pytest.mark.parametrize("value, cell", [
    ("=HYPERLINK(\"http://x\",\"y\")", "'=HYPERLINK(\"http://x\",\"y\")"),
    ("+cmd", "'+cmd"), ("-A1", "'-A1"), ("@SUM(A1)", "'@SUM(A1)"), ("\tx", "'\tx"),
    ("-3.5", "-3.5"), ("+1e3", "+1e3"), ("-inf", "-inf"), ("A-1", "A-1"), ("", ""),
    (12, "12"),
])
def test_csv_cell_is_spreadsheet_safe_and_reversible(value, cell):
    assert csv_cell(value) == cell
    assert csv_uncell(csv_cell(value)) == str(value)


def test_log_ids_that_look_like_formulas_round_trip(tmp_path):
    from trustloc.io.log import read_log, write_log

    text = _log_text(20).replace(",A0,", ",=HYPERLINK(1),").replace(",tag,", ",@t,")
    src = tmp_path / "in.csv"
    src.write_text(text.replace("=HYPERLINK(1)", "'=HYPERLINK(1)").replace(",@t,", ",'@t,"))
    log = read_log(src)
    assert "=HYPERLINK(1)" in log.anchors() and log.targets() == ["@t"]
    write_log(log, tmp_path / "out.csv")
    body = (tmp_path / "out.csv").read_text()
    assert ",'=HYPERLINK(1)," in body and "\n'@t," not in body
    assert all(not line.split(",")[1].startswith(("=", "+", "@"))
               for line in body.splitlines()[2:])
    again = read_log(tmp_path / "out.csv")
    assert again.anchors() == log.anchors() and again.targets() == ["@t"]


# ------------------------------------------------------------------ the commands
def test_localize_with_bad_truth_leaves_the_previous_run(tmp_path, capsys):
    log = tmp_path / "log.csv"
    log.write_text(_log_text())
    truth = tmp_path / "truth.csv"
    truth.write_text(_truth_text())
    out = tmp_path / "out"
    assert main(["localize", str(log), "--truth", str(truth), "--out", str(out),
                 "--no-plot", "--quiet"]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert {"track.csv", "track.tum", "metrics.json", "meta.json"} <= set(before)
    for bad in (b"", b"\x00\x01\xff binary", _truth_text().replace("0.500", "0.400").encode()):
        truth.write_bytes(bad)
        capsys.readouterr()
        assert main(["localize", str(log), "--truth", str(truth), "--out", str(out),
                     "--no-plot", "--quiet"]) == 1
        assert str(truth) in _err_line(capsys)
        assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    _no_temp_left(tmp_path)


def test_calibrate_checks_the_model_before_writing(tmp_path, capsys):
    # RSSI that grows with distance fits n_p < 0: no valid RangingModel (an RSSI of 1.86e305
    # is no longer a case: it is dropped as implausible and counted, issue 19)
    folder = _static_folder(tmp_path, rssi=lambda d, j: -60.0 + 0.5 * d)
    out = tmp_path / "cal"
    assert main(["calibrate", str(folder), "--out", str(out), "--no-plot"]) == 1
    line = _err_line(capsys)
    assert "no valid path-loss model" in line and str(folder) in line
    assert not out.exists()


def test_calibrate_constant_rssi_one_line(tmp_path, capsys):
    folder = _static_folder(tmp_path, rssi=lambda d, j: -60.0)
    assert main(["calibrate", str(folder), "--out", str(tmp_path / "c"), "--no-plot"]) == 1
    assert "must vary" in _err_line(capsys)
    assert not (tmp_path / "c").exists()


def test_remoteid_does_not_create_out_before_reading(tmp_path, capsys):
    pytest.importorskip("scapy")
    bad = tmp_path / "bad.pcap"
    bad.write_bytes(b"not a capture at all\n")
    out = tmp_path / "rid"
    rc = main(["remoteid", str(bad), "--out", str(out), "--quiet"])
    if rc == 1:
        assert str(bad) in _err_line(capsys)
        assert not out.exists()


# ------------------------------------------------------------------ a full disk (tmpfs)
@pytest.fixture
def small_disk(tmp_path):
    """A 100 kB tmpfs (root only); skipped where it cannot be mounted."""
    if not sys.platform.startswith("linux") or os.geteuid() != 0 or not shutil.which("mount"):
        pytest.skip("mounting a tmpfs needs root on Linux")
    mnt = tmp_path / "small"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=100k", "tmpfs", str(mnt)],
                       capture_output=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.decode().strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", str(mnt)], capture_output=True)


def _assert_full_disk(mnt, out, capsys, rc):
    assert rc == 1
    line = _err_line(capsys)
    assert "No space left on device" in line and str(out) in line
    assert list(mnt.iterdir()) == []                     # no folder, no partial file


def test_full_disk_localize(small_disk, tmp_path, capsys):
    log = tmp_path / "log.csv"
    log.write_text(_log_text(3000))        # track.csv and track.tum outgrow 100 kB
    out = small_disk / "loc"
    _assert_full_disk(small_disk, out, capsys,
                      main(["localize", str(log), "--out", str(out), "--quiet"]))


def test_full_disk_calibrate(small_disk, tmp_path, capsys):
    out = small_disk / "cal"
    _assert_full_disk(small_disk, out, capsys,
                      main(["calibrate", str(_static_folder(tmp_path)), "--out", str(out),
                            "--quiet"]))      # the residual figure (PNG + SVG) outgrows it


def test_full_disk_keeps_a_previous_calibration(small_disk, tmp_path, capsys):
    out = small_disk / "cal"
    folder = _static_folder(tmp_path)
    assert main(["calibrate", str(folder), "--out", str(out), "--quiet", "--no-plot"]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert main(["calibrate", str(folder), "--out", str(out), "--quiet"]) == 1
    line = _err_line(capsys)
    assert "No space left" in line and "previous outputs" in line
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in small_disk.iterdir()) == ["cal"]


@pytest.mark.slow
def test_full_disk_remoteid(small_disk, tmp_path, capsys):
    pytest.importorskip("scapy")
    from trustloc.data import find

    caps = [find(f"remoteid/{n}") for n in ("odid_wifi_sample.pcap",
                                             "odid_wifi_bcn_sample.pcap",
                                             "odid_bt5_lr_sample.pcapng")]
    if any(c is None for c in caps):
        pytest.skip("the Remote ID sample captures are not in the data folder")
    out = small_disk / "rid"
    # many copies of the captures: messages.csv outgrows 100 kB
    _assert_full_disk(small_disk, out, capsys,
                      main(["remoteid", *[str(c) for c in caps] * 12, "--out", str(out),
                            "--quiet"]))


# ------------------------------------------------------------------ the CLI's one rule
def test_internal_error_one_line_and_debug_traceback(tmp_path, capsys, monkeypatch):
    import trustloc.commands.localize as loc

    def broken(args, fmt):
        raise KeyError("a bug")

    monkeypatch.setattr(loc, "build_config", broken)
    log = tmp_path / "log.csv"
    log.write_text(_log_text(10))
    assert main(["localize", str(log), "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("trustloc: internal error: KeyError")
    assert "--debug" in err[0]
    with pytest.raises(KeyError):
        main(["localize", str(log), "--out", str(tmp_path / "o"), "--debug"])
    assert not (tmp_path / "o").exists()


def test_usage_error_keeps_exit_status_2(capsys):
    with pytest.raises(SystemExit) as e:
        main(["localize"])
    assert e.value.code == 2
    line = capsys.readouterr().err.strip()
    assert "\n" not in line and "error:" in line


@pytest.mark.slow
def test_broken_pipe_ends_quietly():
    """``trustloc config show ... | head -1``: no 'Broken pipe' message, status 0."""
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1] / "src"))
    p = subprocess.Popen([sys.executable, "-m", "trustloc", "config", "show",
                          "detector-comparison"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, env=env)
    p.stdout.read(10)
    p.stdout.close()                       # the reader goes away, as `head` does
    err = p.stderr.read().decode()
    assert p.wait(timeout=120) == 0, err
    assert "Broken pipe" not in err and "Traceback" not in err


def test_output_folder_dot_and_an_unwritable_parent(tmp_path, monkeypatch):
    """``--out .`` writes into the working folder itself; where the parent of --out cannot
    be written but --out can, the staging folder goes inside --out."""
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    with output_folder(".") as o:
        (o / "a.txt").write_text("1")
    assert (work / "a.txt").read_text() == "1"
    _no_temp_left(work)
    real_mkdtemp = __import__("tempfile").mkdtemp

    def no_parent(dir=None, **kw):
        if Path(dir) == tmp_path:
            raise PermissionError(errno.EACCES, "Permission denied", str(dir))
        return real_mkdtemp(dir=dir, **kw)

    monkeypatch.setattr("trustloc.io.outputs.tempfile.mkdtemp", no_parent)
    with output_folder(work) as o:
        (o / "b.txt").write_text("2")
    assert (work / "b.txt").read_text() == "2" and not (work / "a.txt").exists()
    _no_temp_left(work)
