"""A sweep SIGKILLed in the middle resumes to exactly the uninterrupted outputs."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import _exp_fixture as selftest  # registers "selftest-sweep" (tests/_exp_fixture.py)
import pytest

from trustloc.errors import StoreError
from trustloc.runner import run_experiment
from trustloc.runner.store import CellStore

EXP = "selftest-sweep"
N_CELLS = len(selftest.SelfTestSweep().cells(selftest.SelfTestSweep().config()))

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="uses /proc and SIGKILL")


@pytest.fixture
def no_sleep(monkeypatch):
    monkeypatch.setenv(selftest.SelfTestSweep.sleep_env, "0")


@pytest.fixture
def reference(tmp_path_factory):
    """An uninterrupted serial run (module-independent of the other tests)."""
    out = tmp_path_factory.mktemp("ref")
    old = os.environ.get(selftest.SelfTestSweep.sleep_env)
    os.environ[selftest.SelfTestSweep.sleep_env] = "0"
    try:
        res = run_experiment(EXP, out=out, workers=1, quiet=True, plot=False)
    finally:
        if old is None:
            del os.environ[selftest.SelfTestSweep.sleep_env]
        else:
            os.environ[selftest.SelfTestSweep.sleep_env] = old
    return res.out_dir


def _session_pids(sid: int) -> list[int]:
    """Live (non-zombie) processes of session ``sid`` (Linux /proc)."""
    pids = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2:].split()
        state, session = fields[0], int(fields[3])
        if session == sid and state != "Z":
            pids.append(int(d.name))
    return pids


def _start_sweep(out: Path, workers: int, sleep_s: float) -> subprocess.Popen:
    code = ("import sys, _exp_fixture; from trustloc.cli import main; "
            f"sys.exit(main(['run', {EXP!r}, '--out', {str(out)!r}, '--workers', "
            f"'{workers}', '--quiet', '--no-plot']))")
    env = dict(os.environ)
    env[selftest.SelfTestSweep.sleep_env] = str(sleep_s)
    return subprocess.Popen([sys.executable, "-c", code], env=env, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def _kill_after_cells(proc: subprocess.Popen, cells_dir: Path, n_min: int,
                      timeout_s: float = 30.0) -> int:
    """SIGKILL the sweep's main process once ``n_min`` cells are stored; return that count."""
    t0 = time.monotonic()
    try:
        while time.monotonic() - t0 < timeout_s:
            n = len(list(cells_dir.glob("*.json"))) if cells_dir.is_dir() else 0
            if n >= n_min:
                os.kill(proc.pid, signal.SIGKILL)
                proc.wait(10)
                return n
            if proc.poll() is not None:
                pytest.fail(f"sweep ended before it could be killed: "
                            f"{proc.stderr.read().decode()[-2000:]}")
            time.sleep(0.02)
        pytest.fail("the sweep stored no cells in time")
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait(10)


def _cleanup_session(sid: int, wait_s: float) -> list[int]:
    """Wait for the session's processes to end by themselves; kill and return stragglers."""
    t0 = time.monotonic()
    left = _session_pids(sid)
    while left and time.monotonic() - t0 < wait_s:
        time.sleep(0.1)
        left = _session_pids(sid)
    if left:
        os.killpg(sid, signal.SIGKILL)
    return left


def _assert_same_outputs(a: Path, b: Path) -> None:
    for name in ("results.csv", "summary.json"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


@pytest.mark.slow
@pytest.mark.parametrize("workers", [1, 2])
def test_sigkill_mid_sweep_then_resume_equals_uninterrupted(tmp_path, reference, no_sleep,
                                                            workers):
    out = tmp_path / "run"
    cells_dir = out / EXP / "cells"
    proc = _start_sweep(out, workers=workers, sleep_s=0.1)
    n_at_kill = _kill_after_cells(proc, cells_dir, n_min=4)
    stragglers = _cleanup_session(proc.pid, wait_s=5.0)
    # the pool's workers notice their parent is gone and exit by themselves
    assert stragglers == []
    stored = sorted(p.name for p in cells_dir.glob("*.json"))
    assert n_at_kill <= len(stored) < N_CELLS
    assert not (out / EXP / "results.csv").exists()
    # debris a kill in the middle of a write could leave: a half-written temp file
    (cells_dir / f".{stored[0]}.deadbeef.tmp").write_text('{"rows": [{"val')

    res = run_experiment(EXP, out=out, workers=1, quiet=True, plot=False)
    assert res.n_resumed == len(stored)
    assert res.n_cells == N_CELLS
    _assert_same_outputs(reference, res.out_dir)
    final = sorted(p.name for p in cells_dir.glob("*.json"))
    assert len(final) == N_CELLS == len(set(final))
    assert set(stored) <= set(final)
    assert CellStore(out / EXP).temp_files() == []


def test_rerun_of_finished_sweep_runs_nothing(tmp_path, reference, no_sleep):
    res1 = run_experiment(EXP, out=tmp_path, workers=1, quiet=True, plot=False)
    res2 = run_experiment(EXP, out=tmp_path, workers=1, quiet=True, plot=False)
    assert (res1.n_resumed, res2.n_resumed) == (0, N_CELLS)
    _assert_same_outputs(reference, res2.out_dir)


def test_other_settings_never_reuse_stored_cells(tmp_path, no_sleep):
    run_experiment(EXP, out=tmp_path, workers=1, quiet=True, plot=False)
    assert run_experiment(EXP, out=tmp_path, seed=1, workers=1, quiet=True,
                          plot=False).n_resumed == 0
    assert run_experiment(EXP, out=tmp_path, quick=True, workers=1, quiet=True,
                          plot=False).n_resumed == 0


def test_concurrent_run_into_same_folder_is_refused(tmp_path, no_sleep):
    with CellStore(tmp_path / EXP).lock(), \
            pytest.raises(StoreError, match="another trustloc run is writing"):
        run_experiment(EXP, out=tmp_path, workers=1, quiet=True, plot=False)
    # the lock is released: the same run now goes through
    assert run_experiment(EXP, out=tmp_path, workers=1, quiet=True, plot=False).n_cells \
        == N_CELLS


def test_unreadable_cell_raises_store_error(tmp_path, no_sleep):
    res = run_experiment(EXP, out=tmp_path, workers=1, quiet=True, plot=False)
    victim = sorted((res.out_dir / "cells").glob("*.json"))[3]
    victim.write_text("{not json")
    with pytest.raises(StoreError, match="Delete it and rerun"):
        run_experiment(EXP, out=tmp_path, workers=1, quiet=True, plot=False)


@pytest.mark.parametrize("content", [
    b"", b"\xff\xfe not utf-8", b"{}", b"[1, 2]", b'{"rows": 5}', b'{"rows": [1, 2]}',
    b"null",
], ids=["empty", "not-utf8", "no-rows", "a-list", "rows-not-list", "rows-not-dicts", "null"])
def test_corrupt_cell_of_any_kind_raises_store_error(tmp_path, no_sleep, content, capsys):
    # valid JSON that is not a cell record, or bytes that are not UTF-8, used to escape as
    # KeyError / TypeError / UnicodeDecodeError tracebacks instead of the StoreError
    res = run_experiment(EXP, out=tmp_path, workers=1, quiet=True, plot=False)
    victim = sorted((res.out_dir / "cells").glob("*.json"))[2]
    victim.write_bytes(content)
    with pytest.raises(StoreError, match="Delete it and rerun") as exc:
        run_experiment(EXP, out=tmp_path, workers=1, quiet=True, plot=False)
    assert victim.name in str(exc.value)
    # the CLI: one line naming the file, exit status 1
    from trustloc.cli import main

    capsys.readouterr()
    assert main(["run", EXP, "--out", str(tmp_path), "--workers", "1", "--quiet",
                 "--no-plot"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("trustloc: error:") and victim.name in err[0]
    # deleting it, as the message says, resumes the other cells and reruns that one only
    victim.unlink()
    again = run_experiment(EXP, out=tmp_path, workers=1, quiet=True, plot=False)
    assert again.n_resumed == N_CELLS - 1


def test_tampered_cell_is_rerun_and_reported(tmp_path, reference, no_sleep, capsys):
    """A stored cell that is still a valid cell record but whose content no longer matches
    its checksum (edited, bit-flipped) is set aside, computed again and reported; the
    outputs are those of an uninterrupted run."""
    import json

    res = run_experiment(EXP, out=tmp_path, workers=1, quiet=True, plot=False)
    victim = sorted((res.out_dir / "cells").glob("*.json"))[1]
    rec = json.loads(victim.read_text())
    assert len(rec["sha256"]) == 64
    rec["rows"][0] = {k: (v + 1 if isinstance(v, (int, float)) and not isinstance(v, bool)
                          else v) for k, v in rec["rows"][0].items()}
    victim.write_text(json.dumps(rec))
    capsys.readouterr()
    again = run_experiment(EXP, out=tmp_path, workers=1, quiet=True, plot=False)
    err = capsys.readouterr().err
    assert again.n_resumed == N_CELLS - 1
    assert "1 stored cell(s)" in err and "checksum" in err
    assert list((res.out_dir / "set-aside").glob(f"*-mismatch/{victim.name}"))
    _assert_same_outputs(reference, again.out_dir)
    # a cell without a checksum is not trusted either
    rec = json.loads(victim.read_text())
    del rec["sha256"]
    victim.write_text(json.dumps(rec))
    assert run_experiment(EXP, out=tmp_path, workers=1, quiet=True,
                          plot=False).n_resumed == N_CELLS - 1
