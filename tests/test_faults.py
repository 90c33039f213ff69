"""Faults during a sweep (issue 14, item 4): a worker that dies mid-cell (os._exit or
SIGKILL), a full disk (ENOSPC injected on the write path; the real disk is never filled), an
unwritable output folder, two runs pointed at one folder, a Dask worker lost mid-sweep.

Each time the run reports it in one line, the finished cells survive, nothing half-written
is left, and a rerun completes with outputs byte-identical to an uninterrupted run.
"""

from __future__ import annotations

import errno
import os
import subprocess
import sys
import time
from pathlib import Path

import _robust_experiments as rx  # registers robust-fault-sweep (tests/_robust_experiments.py)
import pytest

from trustloc.cli import main
from trustloc.errors import StoreError, WorkerLostError
from trustloc.runner import run_experiment

EXP = "robust-fault-sweep"
N_CELLS = 8
FILES = ("results.csv", "summary.json")

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="SIGKILL, fcntl locks")


@pytest.fixture(autouse=True)
def _clean_fault_env(monkeypatch):
    for v in (rx.FAULT_ENV, rx.FAULT_ONCE_ENV, rx.SLEEP_ENV, rx.GATE_ENV):
        monkeypatch.setenv(v, "")
        monkeypatch.delenv(v)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """Outputs of an uninterrupted serial run."""
    out = tmp_path_factory.mktemp("ref")
    return run_experiment(EXP, out=out, workers=1, quiet=True, plot=False).out_dir


def _same(a: Path, b: Path) -> None:
    for name in FILES:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


def _stored(out: Path) -> int:
    d = out / EXP / "cells"
    return len(list(d.glob("*.json"))) if d.is_dir() else 0


def _debris(out: Path) -> list[Path]:
    return [p for p in (out / EXP).rglob(".*.tmp")]


def _cli(out: Path, *extra: str, env: dict | None = None, wait: bool = True):
    code = ("import sys, _robust_experiments; from trustloc.cli import main; "
            f"sys.exit(main(['run', {EXP!r}, '--out', {str(out)!r}, '--quiet', '--no-plot', "
            f"*{list(extra)!r}]))")
    full = dict(os.environ)
    full.update(env or {})
    p = subprocess.Popen([sys.executable, "-c", code], env=full, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    if not wait:
        return p
    out_s, err_s = p.communicate(timeout=120)
    return p.returncode, out_s, err_s


def _one_error_line(err: str) -> str:
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("trustloc: error: ") and "Traceback" not in err
    return lines[0]


# ------------------------------------------------------------------ a worker dies mid-cell
def _main(out: Path, *extra: str) -> int:
    return main(["run", EXP, "--out", str(out), "--quiet", "--no-plot", *extra])


@pytest.mark.slow
@pytest.mark.parametrize("how", ["exit", "kill"])
def test_worker_dying_mid_cell_is_reported_and_rerun_completes(tmp_path, reference, how,
                                                              monkeypatch, capsys):
    """A pool worker that calls os._exit or is SIGKILLed in the middle of a cell."""
    once = tmp_path / "fired"
    monkeypatch.setenv(rx.FAULT_ENV, f"{how}:5")
    monkeypatch.setenv(rx.FAULT_ONCE_ENV, str(once))
    monkeypatch.setenv(rx.SLEEP_ENV, "0.05")
    assert _main(tmp_path, "--workers", "2") == 1 and once.exists()
    line = _one_error_line(capsys.readouterr().err)
    assert "worker process died" in line and "rerun" in line
    n = _stored(tmp_path)
    assert 1 <= n < N_CELLS and f"{n} of {N_CELLS} cells" in line
    assert not (tmp_path / EXP / "results.csv").exists() and not _debris(tmp_path)
    assert _main(tmp_path, "--workers", "1") == 0   # the fault is spent: a clean rerun
    _same(tmp_path / EXP, reference)


# ------------------------------------------------------------------ full disk
def _enospc_after(monkeypatch, n_ok: int, only: str | None = None):
    """os.fsync raises ENOSPC after ``n_ok`` successful calls (where a full disk shows up:
    the data reach the disk at fsync), optionally only for files named ``only``."""
    real = os.fsync
    calls = {"n": 0}

    def fsync(fd):
        name = os.readlink(f"/proc/self/fd/{fd}") if sys.platform == "linux" else ""
        if only is None or only in os.path.basename(name):
            if os.path.isfile(name):
                calls["n"] += 1
                if calls["n"] > n_ok:
                    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(fd)

    monkeypatch.setattr(os, "fsync", fsync)


def test_full_disk_while_storing_cells(tmp_path, reference, monkeypatch):
    _enospc_after(monkeypatch, 3)
    with pytest.raises(StoreError) as ei:
        run_experiment(EXP, out=tmp_path, workers=1, quiet=True, plot=False)
    msg = str(ei.value)
    assert "No space left on device" in msg and "\n" not in msg
    assert f"3 of {N_CELLS} cells" in msg and "rerun" in msg
    assert _stored(tmp_path) == 3 and not _debris(tmp_path)
    assert not (tmp_path / EXP / "results.csv").exists()
    monkeypatch.undo()
    res = run_experiment(EXP, out=tmp_path, workers=1, quiet=True, plot=False)
    assert res.n_resumed == 3
    _same(res.out_dir, reference)


@pytest.mark.parametrize("victim", ["results.csv", "summary.json"])
def test_full_disk_while_writing_outputs_leaves_no_partial_outputs(tmp_path, reference,
                                                                   monkeypatch, victim):
    _enospc_after(monkeypatch, 0, only=f".{victim}.")
    with pytest.raises(StoreError, match="No space left on device"):
        run_experiment(EXP, out=tmp_path, workers=1, quiet=True, plot=False)
    # all outputs or none: neither file appeared, no temp file is left
    for name in FILES:
        assert not (tmp_path / EXP / name).exists(), name
    assert _stored(tmp_path) == N_CELLS and not _debris(tmp_path)
    monkeypatch.undo()
    res = run_experiment(EXP, out=tmp_path, workers=1, quiet=True, plot=False)
    assert res.n_resumed == N_CELLS
    _same(res.out_dir, reference)


def test_full_disk_cli_one_line(tmp_path, monkeypatch, capsys):
    _enospc_after(monkeypatch, 0)
    assert _main(tmp_path, "--workers", "1") == 1
    line = _one_error_line(capsys.readouterr().err)
    assert "No space left on device" in line and f"0 of {N_CELLS} cells" in line


# ------------------------------------------------------------------ unwritable output folder
@pytest.mark.parametrize("code", [errno.EACCES, errno.EROFS])
def test_unwritable_output_folder(tmp_path, reference, monkeypatch, code):
    """(Simulated: the tests may run as root, who may write anywhere.)"""
    import tempfile

    real = tempfile.mkstemp

    def mkstemp(*a, **k):
        if str(k.get("dir", "")).startswith(str(tmp_path)):
            raise OSError(code, os.strerror(code), str(k["dir"]))
        return real(*a, **k)

    monkeypatch.setattr(tempfile, "mkstemp", mkstemp)
    with pytest.raises(StoreError) as ei:
        run_experiment(EXP, out=tmp_path, workers=1, quiet=True, plot=False)
    msg = str(ei.value)
    assert os.strerror(code) in msg and str(tmp_path) in msg and "\n" not in msg
    assert _stored(tmp_path) == 0
    monkeypatch.undo()
    _same(run_experiment(EXP, out=tmp_path, workers=1, quiet=True, plot=False).out_dir,
          reference)


# ------------------------------------------------------------------ two runs, one folder
@pytest.mark.slow
def test_two_runs_into_one_folder(tmp_path, reference, capsys):
    gate = tmp_path / "gate"
    first = _cli(tmp_path, "--workers", "1", env={rx.GATE_ENV: str(gate)}, wait=False)
    try:
        t0 = time.monotonic()
        while _stored(tmp_path) < 1 and time.monotonic() - t0 < 90:
            assert first.poll() is None, first.communicate()[1]
            time.sleep(0.02)
        assert _stored(tmp_path) == 1, "the first run stored nothing"
        assert _main(tmp_path, "--workers", "1") == 1   # the second run, into the same folder
        line = _one_error_line(capsys.readouterr().err)
        assert "another trustloc run" in line and str(tmp_path / EXP) in line
        assert _stored(tmp_path) == 1 and not _debris(tmp_path)   # it touched nothing
        gate.touch()
        _, err1 = first.communicate(timeout=120)
        assert first.returncode == 0, err1
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    _same(tmp_path / EXP, reference)


# ------------------------------------------------------------------ a Dask worker is lost
distributed = pytest.importorskip("distributed")


@pytest.fixture(scope="module")
def dask_cluster(tmp_path_factory):
    """Two worker processes; the tests set their fault through a control file (the workers
    are started before the tests, so they do not see the tests' environment)."""
    ctl = tmp_path_factory.mktemp("ctl") / "fault"
    mp = pytest.MonkeyPatch()
    mp.setenv(rx.CONTROL_ENV, str(ctl))
    try:
        with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                      host="127.0.0.1", dashboard_address=None) as cluster:
            cluster.fault_control = ctl
            yield cluster
    finally:
        mp.undo()


@pytest.mark.slow
def test_dask_worker_lost_mid_sweep_is_retried(tmp_path, reference, monkeypatch,
                                               dask_cluster, capsys):
    """A Dask worker SIGKILLed in the middle of a cell: the scheduler reruns the cell on
    another worker, and the sweep completes with the outputs of an uninterrupted run."""
    from trustloc.runner import Executor

    dask_cluster.fault_control.write_text(f"kill:3 {tmp_path / 'fired'}")
    try:
        with Executor(backend="dask", scheduler=dask_cluster.scheduler_address) as ex:
            res = run_experiment(EXP, out=tmp_path, quiet=True, plot=False, executor=ex)
    finally:
        dask_cluster.fault_control.unlink()
    assert (tmp_path / "fired").exists()
    _same(res.out_dir, reference)
    lines = [ln for ln in capsys.readouterr().err.splitlines() if "Dask worker" in ln]
    assert len(lines) == 1 and "were lost during the sweep" in lines[0]


@pytest.mark.slow
def test_dask_cell_that_kills_every_worker_is_reported(tmp_path, reference, monkeypatch,
                                                       dask_cluster):
    """A cell that takes down every worker it runs on (os._exit): after the scheduler's
    allowed failures, one WorkerLostError line; finished cells kept; a rerun completes."""
    from trustloc.runner import Executor

    dask_cluster.fault_control.write_text("exit:6")
    sched = dask_cluster.scheduler
    old = sched.allowed_failures
    sched.allowed_failures = 0
    try:
        with Executor(backend="dask", scheduler=dask_cluster.scheduler_address) as ex:
            with pytest.raises(WorkerLostError) as ei:
                run_experiment(EXP, out=tmp_path, quiet=True, plot=False, executor=ex)
    finally:
        sched.allowed_failures = old
        dask_cluster.fault_control.unlink()
    msg = str(ei.value)
    assert "Dask worker" in msg and "rerun" in msg and "\n" not in msg
    assert 1 <= _stored(tmp_path) < N_CELLS and f"{_stored(tmp_path)} of {N_CELLS}" in msg
    res = run_experiment(EXP, out=tmp_path, workers=1, quiet=True, plot=False)
    _same(res.out_dir, reference)
