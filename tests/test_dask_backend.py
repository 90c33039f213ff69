"""Sweeps give byte-identical outputs on 1 or 2 local workers and on Dask clusters."""

from __future__ import annotations

import _exp_fixture as selftest  # registers "selftest-sweep" (tests/_exp_fixture.py)
import pytest

from trustloc.cli import main as cli_main
from trustloc.errors import ConfigError
from trustloc.runner import Executor, run_experiment

#: subprocesses, clusters, browsers or whole experiments: the full suite only
pytestmark = pytest.mark.slow

distributed = pytest.importorskip("distributed")

EXP = "selftest-sweep"
FILES = ("results.csv", "summary.json")


@pytest.fixture(scope="module", autouse=True)
def _no_sleep():
    mp = pytest.MonkeyPatch()
    mp.setenv(selftest.SelfTestSweep.sleep_env, "0.005")
    yield
    mp.undo()


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    return run_experiment(EXP, out=out, workers=1, quiet=True, plot=False).out_dir


@pytest.fixture(scope="module")
def tcp_cluster():
    """An in-process cluster reachable over TCP on 127.0.0.1 (fast to start)."""
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  protocol="tcp", host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        yield cluster


def _same(a, b):
    for name in FILES:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


def test_two_local_workers_equal_serial(serial, tmp_path):
    res = run_experiment(EXP, out=tmp_path, workers=2, quiet=True, plot=False)
    assert res.n_resumed == 0
    _same(serial, res.out_dir)


def test_dask_scheduler_address_equals_serial(serial, tcp_cluster, tmp_path):
    assert tcp_cluster.scheduler_address.startswith("tcp://127.0.0.1:")
    res = run_experiment(EXP, out=tmp_path, backend="dask",
                         scheduler=tcp_cluster.scheduler_address, quiet=True, plot=False)
    _same(serial, res.out_dir)


def test_dask_cli_with_scheduler_equals_serial(serial, tcp_cluster, tmp_path):
    rc = cli_main(["run", EXP, "--backend", "dask", "--scheduler",
                   tcp_cluster.scheduler_address, "--out", str(tmp_path), "--quiet",
                   "--no-plot"])
    assert rc == 0
    _same(serial, tmp_path / EXP)


def test_dask_resumes_a_partial_local_run(serial, tcp_cluster, tmp_path):
    """Cells stored by one backend are reused by another: the store is backend-free."""
    res = run_experiment(EXP, out=tmp_path, workers=1, quiet=True, plot=False)
    cells = sorted((res.out_dir / "cells").glob("*.json"))
    for p in cells[::2]:
        p.unlink()
    res = run_experiment(EXP, out=tmp_path, backend="dask",
                         scheduler=tcp_cluster.scheduler_address, quiet=True, plot=False)
    assert res.n_resumed == len(cells) - len(cells[::2])
    _same(serial, res.out_dir)


@pytest.mark.filterwarnings("ignore:Port .* is already in use")
def test_dask_own_local_process_cluster_equals_serial(serial, tmp_path):
    """No address: the executor starts a LocalCluster of worker processes on 127.0.0.1."""
    with Executor(backend="dask", workers=2) as ex:
        res = run_experiment(EXP, out=tmp_path, quiet=True, plot=False, executor=ex)
        assert ex._cluster is not None
        assert ex._cluster.scheduler_address.startswith("tcp://127.0.0.1:")
    _same(serial, res.out_dir)


def test_unreachable_scheduler_is_a_config_error(tmp_path):
    with Executor(backend="dask", scheduler="tcp://127.0.0.1:9", connect_timeout_s=0.5) as ex, \
            pytest.raises(ConfigError, match="address of a running Dask scheduler"):
        run_experiment(EXP, out=tmp_path, quiet=True, plot=False, executor=ex)
