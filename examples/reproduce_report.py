"""Reproduce two of the paper's experiments (quick) and open-ready report, from Python.

The same as ``trustloc reproduce --quick --only ranging-error crlb-coverage --out DIR``:
runs the experiments, prints a few key numbers beside the paper's, and writes
``DIR/report.html`` (self-contained) and ``DIR/summary.json``.

Run: python examples/reproduce_report.py [DIR]      (default: a temporary folder)
"""

import sys
import tempfile
from pathlib import Path

from trustloc.report import write_report
from trustloc.report.text import summary_lines
from trustloc.runner import run_experiment

out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="trustloc-"))
timings = {}
for exp_id in ("ranging-error", "crlb-coverage"):
    res = run_experiment(exp_id, quick=True, out=out, quiet=True, workers=1)
    timings[exp_id] = {"wall_s": res.wall_s, "n_cells": res.n_cells,
                       "n_resumed": res.n_resumed}
    print(f"[{exp_id}]")
    for line in summary_lines(exp_id, res.summary, res.out_dir):
        print("  " + line)
page = write_report(out, ["ranging-error", "crlb-coverage"], timings=timings)
print(f"report: {page}")
