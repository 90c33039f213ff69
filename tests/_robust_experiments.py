"""Tiny experiments for the data-search and fault tests (tests/test_data_search.py,
tests/test_faults.py). Importing this module registers them; the runner passes the module
name to its workers, which find it because spawned processes inherit ``sys.path``.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

import numpy as np

from trustloc.config import Config, param
from trustloc.experiments.base import Experiment
from trustloc.experiments.catalog import register


@dataclass(frozen=True)
class CountConfig(Config):
    """The number of cells of a test experiment."""

    n_cells: int = param(2, ge=1, integer=True, doc="number of cells")

#: environment variables steering the fault experiment (read in run_cell only, so they never
#: change results or cell keys)
FAULT_ENV = "TRUSTLOC_TEST_FAULT"          # "exit:<index>", "kill:<index>", "raise:<index>"
FAULT_ONCE_ENV = "TRUSTLOC_TEST_FAULT_ONCE"  # a file: the fault fires only if it is absent
SLEEP_ENV = "TRUSTLOC_TEST_SLEEP_S"
GATE_ENV = "TRUSTLOC_TEST_GATE"            # a file: cells after the first wait until it exists
#: a file holding "<fault> [<once file>]", read at every cell: for workers started before the
#: test sets its fault (a Dask cluster shared by several tests)
CONTROL_ENV = "TRUSTLOC_TEST_FAULT_CONTROL"


@register
class DataProbe(Experiment):
    """``robust-data-probe``: records which target motion the security scenario would use."""

    id = "robust-data-probe"
    hidden = True     # not listed, not part of reproduce
    paper_label = "(test)"
    title = "data search probe"
    data_needs = ("euroc_flight",)
    config_class = CountConfig

    def cells(self, config) -> list[dict]:
        return [{"i": i} for i in range(config.n_cells)]

    def run_cell(self, cell, rng, config) -> list[dict]:
        from trustloc.sim.security import default_trajectory_path

        p = default_trajectory_path()
        return [{"i": cell["i"], "found": p is not None, "x": float(rng.normal())}]

    def summarize(self, rows, config) -> dict:
        return {"found": [r["found"] for r in rows]}


@register
class FaultSweep(Experiment):
    """``robust-fault-sweep``: 8 cells of random draws; one can be told to die."""

    id = "robust-fault-sweep"
    hidden = True
    paper_label = "(test)"
    title = "fault-injection sweep"
    config_class = CountConfig

    def default_config(self):
        return CountConfig(n_cells=8)

    def cells(self, config) -> list[dict]:
        return [{"i": i} for i in range(config.n_cells)]

    def run_cell(self, cell, rng, config) -> list[dict]:
        fault = os.environ.get(FAULT_ENV, "")
        once = os.environ.get(FAULT_ONCE_ENV)
        ctl = os.environ.get(CONTROL_ENV)
        if not fault and ctl and os.path.exists(ctl):
            parts = open(ctl).read().split()
            fault = parts[0] if parts else ""
            once = parts[1] if len(parts) > 1 else None
        if fault and (once is None or not os.path.exists(once)):
            kind, _, idx = fault.partition(":")
            if int(idx) == cell["i"]:
                if once is not None:
                    open(once, "w").close()
                if kind == "exit":
                    os._exit(3)
                if kind == "kill":
                    import signal

                    os.kill(os.getpid(), signal.SIGKILL)
                if kind == "raise":
                    raise RuntimeError(f"injected failure in cell {cell['i']}")
        gate = os.environ.get(GATE_ENV)
        if gate and cell["i"] >= 1:
            t0 = time.monotonic()
            while not os.path.exists(gate) and time.monotonic() - t0 < 120:
                time.sleep(0.02)
        time.sleep(float(os.environ.get(SLEEP_ENV, "0")))
        v = rng.normal(size=3)
        return [{"i": cell["i"], "k": k, "v": float(v[k])} for k in range(3)]

    def summarize(self, rows, config) -> dict:
        return {"n": len(rows), "sum": float(np.sum([r["v"] for r in rows]))}
