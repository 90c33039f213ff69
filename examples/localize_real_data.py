"""Localize a target from a measurement log with the Python API, score it, save it.

Writes a small log (a target circling among six UWB anchors, 0.1 m range noise) and its
ground truth in the trustloc log format, runs :func:`trustloc.real.localize` on it (the
defaults of ``trustloc localize``), scores the track with :func:`trustloc.real.evaluate`
(SE(3) alignment, APE/RPE), and writes ``OUT/`` with the track, metrics, figures and
``OUT/report.html``. Replace the two files with a recording of your own (docs/real-data.md
describes the format and the readers for other layouts).

Run: python examples/localize_real_data.py [OUT]
"""

import sys
import tempfile
from pathlib import Path

import numpy as np

import trustloc.real as real
from trustloc.report import write_output_page

work = Path(tempfile.mkdtemp(prefix="trustloc-real-"))
out = Path(sys.argv[1]) if len(sys.argv) > 1 else work / "out"
rng = np.random.default_rng(1)
anchors = rng.uniform(-20.0, 20.0, (6, 3))
t = np.arange(0.0, 20.0, 0.5)
truth = np.c_[5 * np.cos(t / 5), 5 * np.sin(t / 5), np.full_like(t, 2.0)]
with open(work / "log.csv", "w") as f:
    f.write("t_s,target_id,anchor_id,anchor_x_m,anchor_y_m,anchor_z_m,range_m\n")
    for k, tk in enumerate(t):
        for i, a in enumerate(anchors):
            r = np.linalg.norm(truth[k] - a) + rng.normal(0.0, 0.1)
            f.write(f"{tk + 0.01 * i:.3f},tag,a{i},{a[0]:.3f},{a[1]:.3f},{a[2]:.3f},{r:.3f}\n")
with open(work / "truth.csv", "w") as f:
    f.write("t,x,y,z\n")
    for tk, (x, y, z) in zip(t, truth):
        f.write(f"{tk},{x:.4f},{y:.4f},{z:.4f}\n")

run = real.localize(work / "log.csv", truth=work / "truth.csv",
                    truth_options={"time_unit": "s"})
run.save(out)
ev = real.evaluate(out / "track.csv", work / "truth.csv", align="se3",
                   truth_options={"time_unit": "s"})
ev.save(out / "evaluate")
print(f"RMSE 3-D {run.metrics['rmse_3d_m']:.2f} m over {run.metrics['n_epochs']} epochs; "
      f"APE (se3) {ev.metrics['ape_rmse_m']:.2f} m, RPE {ev.metrics['rpe_rmse_m']:.2f} m")
for name, m in run.same_epochs.items():
    if m:
        print(f"  same {m['n_epochs']} epochs: {name} {m['rmse_3d_m']:.2f} m")
print(f"page: {write_output_page(out, title='localize: synthetic circle')}")
