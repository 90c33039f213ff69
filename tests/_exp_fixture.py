"""A tiny experiment used by the runner tests (``selftest-sweep``); not shipped.

It lives in ``tests/`` (which ``tests/conftest.py`` puts on ``sys.path`` and on
``PYTHONPATH`` for subprocesses), so it is registered only when a test imports it
(``import _exp_fixture``). The runner passes the module of an experiment's class to its
workers (``"_exp_fixture"``), so worker processes and Dask workers find it as well.

Each cell draws a few random numbers from the cell's own generator and (optionally) sleeps,
which is all the runner tests need: results that depend on the seed of every cell, and cells
slow enough to kill a sweep in the middle.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from trustloc.config import Config, param
from trustloc.experiments.base import Experiment, Row
from trustloc.experiments.catalog import register


@dataclass(frozen=True)
class SelfTestConfig(Config):
    """The self-test sweep's grid: repetition blocks per location."""

    n_blocks: int = param(8, ge=1, integer=True, doc="repetition blocks per location")


@register
class SelfTestSweep(Experiment):
    """``selftest-sweep``: 3 configurations x blocks of repetitions of a random draw.

    Cell ``{"loc": μ, "block": b, "n": n}`` draws ``n`` values of
    ``N(μ, 1)`` and a 64-bit integer from the cell's rng and returns one row per value
    (``value`` is the sum of the draw and a per-cell integer, so any seed mix-up shows).
    """

    id = "selftest-sweep"
    paper_label = "(runner self-test)"
    title = "Runner self-test: random draws per cell"
    config_class = SelfTestConfig
    quick = {"n_blocks": 4}

    #: environment variable giving the per-cell sleep in seconds (default 0.01); it is read
    #: in ``run_cell`` and is not part of the cell, so it never changes results or cell keys
    sleep_env = "TRUSTLOC_SELFTEST_SLEEP_S"

    def cells(self, config) -> list[dict]:
        return [{"loc": float(loc), "block": b, "n": 3}
                for loc in (-1.0, 0.0, 2.5) for b in range(config.n_blocks)]

    def run_cell(self, cell: dict, rng, config) -> list[Row]:
        values = rng.normal(cell["loc"], 1.0, size=int(cell["n"]))
        tag = int(rng.integers(0, 2**62))
        sleep_s = float(os.environ.get(self.sleep_env, "0.01"))
        if sleep_s > 0:
            time.sleep(sleep_s)
        return [{"loc": cell["loc"], "block": cell["block"], "rep": i, "value": float(v),
                 "tag": tag, "ok": bool(v > cell["loc"])} for i, v in enumerate(values)]

    def summarize(self, rows: list[Row], config) -> dict:
        out: dict = {"n_rows": len(rows)}
        for loc in sorted({r["loc"] for r in rows}):
            vals = np.array([r["value"] for r in rows if r["loc"] == loc])
            out[f"mean_{loc:g}"] = float(vals.mean())
        out["tag_xor"] = int(np.bitwise_xor.reduce(np.array([r["tag"] for r in rows],
                                                            dtype=np.int64)))
        return out

    def plot(self, rows: list[Row], summary: dict, out_dir: Path, config=None) -> list[Path]:
        return []
