"""Add your own estimator and study it like the paper's: two plug-ins.

``trimmed_ls`` solves least squares, drops the link with the largest residual and solves
again; registered with ``trustloc.plugins.register_estimator`` it is
``trustloc.estimate(method="trimmed_ls")`` (and ``Localizer("trimmed_ls")``). The experiment
``my-trimmed-ls`` (``register_experiment``) compares it with LS and Gauss-Newton when one
link per trial carries a bias, over a grid of bias sizes, through the project's runner
(seeds, resume, results.csv, summary.json) and the report.

Run: python examples/custom_estimator.py
"""

import tempfile
from dataclasses import dataclass

import numpy as np

import trustloc
from trustloc.config import Config, param
from trustloc.experiments import Experiment
from trustloc.plugins import register_estimator, register_experiment
from trustloc.report import write_report
from trustloc.runner import run_experiment


@register_estimator("trimmed_ls")
def trimmed_ls(anchor_pos_m, range_m, *, mask=None, sigma_m=None, x0=None, params=None):
    """LS, then LS again without the link of the largest residual (an ``Estimate``)."""
    mask = np.ones(np.shape(range_m), dtype=bool) if mask is None else np.asarray(mask, bool)
    first = trustloc.estimate(anchor_pos_m, range_m, method="ls", mask=mask)
    res = np.abs(np.linalg.norm(anchor_pos_m - first.position_m[..., None, :], axis=-1)
                 - range_m)
    keep = mask.copy()
    np.put_along_axis(keep, np.where(mask, res, -np.inf).argmax(axis=-1)[..., None], False,
                      axis=-1)
    return trustloc.estimate(anchor_pos_m, range_m, method="ls", mask=keep)


@dataclass(frozen=True)
class TrimmedConfig(Config):
    biases_m: tuple = param((0.0, 5.0, 20.0), doc="bias added to one link (m)")
    n_anchors: int = param(10, ge=5, doc="anchors per trial")
    sigma_m: float = param(0.5, gt=0.0, doc="range-noise standard deviation (m)")
    repetitions: int = param(2000, ge=1, doc="trials per cell")


@register_experiment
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
        pos = {m: trustloc.estimate(anchors, ranges, method=m,
                                    sigma_m=config.sigma_m if m == "gn" else None).position_m
               for m in ("ls", "gn", "trimmed_ls")}
        return [{"bias_m": cell["bias_m"], "method": m,
                 "median_error_m": float(np.median(np.linalg.norm(p, axis=-1)))}
                for m, p in pos.items()]

    def summarize(self, rows, config):
        out = {}
        for r in rows:
            out.setdefault(r["method"], {})[f"{r['bias_m']:g}"] = r["median_error_m"]
        return {"median_error_m": out}

    def plot(self, rows, summary, out_dir):
        from trustloc import style

        fig, ax = style.subplots(figsize=(5, 3.5))
        for i, (method, by_bias) in enumerate(summary["median_error_m"].items()):
            ax.plot([float(b) for b in by_bias], list(by_bias.values()), label=method,
                    **style.series(i))
        ax.set_xlabel("bias on one link (m)")
        ax.set_ylabel("median localization error (m)")
        ax.legend()
        fig.tight_layout()
        return [style.save(fig, out_dir, "trimmed_ls")]


if __name__ == "__main__":
    out = tempfile.mkdtemp(prefix="trustloc-estimator-")
    res = run_experiment("my-trimmed-ls", quick=True, out=out, quiet=True, workers=1)
    for method, by_bias in res.summary["median_error_m"].items():
        print(f"{method:<11}" + "".join(f"  bias {b:>4} m: {e:5.2f} m" for b, e in by_bias.items()))
    print(f"report: {write_report(out, ['my-trimmed-ls'])}")
