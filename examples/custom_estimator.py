"""Add your own estimator and study it like the paper's: a registered experiment.

``trimmed_ls`` solves least squares, drops the link with the largest residual and solves
again. The experiment ``my-trimmed-ls`` compares it with LS and Gauss-Newton when one link
in ten trials carries a bias, over a grid of bias sizes, through the project's runner (seeds,
resume, results.csv, summary.json) and the report.

Run: python examples/custom_estimator.py
"""

import tempfile
from dataclasses import dataclass

import numpy as np

import trustloc
from trustloc.config import Config, param
from trustloc.experiments import Experiment
from trustloc.experiments.registry import register
from trustloc.report import write_report
from trustloc.runner import run_experiment


def trimmed_ls(anchor_pos_m, range_m, mask):
    """LS, then LS again without the link of the largest residual; positions (..., 3)."""
    first = trustloc.estimate(anchor_pos_m, range_m, method="ls", mask=mask)
    res = np.abs(np.linalg.norm(anchor_pos_m - first.position_m[..., None, :], axis=-1)
                 - range_m)
    res = np.where(mask, res, -np.inf)
    keep = mask.copy()
    np.put_along_axis(keep, res.argmax(axis=-1)[..., None], False, axis=-1)
    return trustloc.estimate(anchor_pos_m, range_m, method="ls", mask=keep).position_m


@dataclass(frozen=True)
class TrimmedConfig(Config):
    biases_m: tuple = param((0.0, 5.0, 20.0), doc="bias added to one link (m)")
    n_anchors: int = param(10, ge=5, doc="anchors per trial")
    sigma_m: float = param(0.5, gt=0.0, doc="range-noise standard deviation (m)")
    repetitions: int = param(2000, ge=1, doc="trials per cell")


@register
class TrimmedLS(Experiment):
    id = "my-trimmed-ls"
    paper_label = ""
    title = "A user estimator (trimmed LS) against LS and GN under one biased link"
    config_class = TrimmedConfig
    grid = ("biases_m",)
    quick = {"repetitions": 300}

    def cells(self, config):
        return [{"bias_m": b} for b in config.biases_m]

    def run_cell(self, cell, rng, config):
        n = config.repetitions
        anchors = rng.uniform(-30.0, 30.0, (n, config.n_anchors, 3))   # target at the origin
        ranges = np.linalg.norm(anchors, axis=-1) + rng.normal(0.0, config.sigma_m,
                                                               (n, config.n_anchors))
        ranges[:, 0] += cell["bias_m"]
        mask = np.ones(ranges.shape, dtype=bool)
        pos = {"ls": trustloc.estimate(anchors, ranges, method="ls").position_m,
               "gn": trustloc.estimate(anchors, ranges, method="gn",
                                       sigma_m=config.sigma_m).position_m,
               "trimmed_ls": trimmed_ls(anchors, ranges, mask)}
        return [{"bias_m": cell["bias_m"], "method": m,
                 "median_error_m": float(np.median(np.linalg.norm(p, axis=-1)))}
                for m, p in pos.items()]

    def summarize(self, rows, config):
        out = {}
        for r in rows:
            out.setdefault(r["method"], {})[f"{r['bias_m']:g}"] = r["median_error_m"]
        return {"median_error_m": out}


if __name__ == "__main__":
    out = tempfile.mkdtemp(prefix="trustloc-estimator-")
    res = run_experiment("my-trimmed-ls", quick=True, out=out, quiet=True, workers=1)
    for method, by_bias in res.summary["median_error_m"].items():
        print(f"{method:<11}" + "".join(f"  bias {b:>4} m: {e:5.2f} m" for b, e in by_bias.items()))
    print(f"report: {write_report(out, ['my-trimmed-ls'])}")
