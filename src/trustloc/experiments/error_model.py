"""``error-model``: the modelled distance error and σ_M against coverage (``fig:errconvert``).

Three panels, as in the paper:

* ``fig:FittedERRC``: PDF of the ranging error ε^d = d° − d of links uniform within
  d_max = 50 m (Monte-Carlo histogram) against the numerical PDF of a Gaussian with a
  uniformly distributed standard deviation, U(a, b) fitted to the histogram by maximum
  likelihood (:func:`~trustloc.models.combined.fit_uniform_sigma_binned`; the moment fit
  of E[x²], E[x⁴] is reported too; it hits the model's kurtosis limit a = 0 when the sample
  kurtosis reaches 5.4, as it did under the log10 reading of ``eq:pathloss``).
* ``fig:FittedG``: PDF of ε^M = d° − ‖p° − p_k‖ (position error σ_p per ``tab:setup1``
  plus ranging error) with its Gaussian fit N(μ, σ_M²).
* ``fig:coverteddist``: σ_M against coverage 5 … 100 m, deterministic quadrature
  (:func:`~trustloc.models.combined.sigma_m_vs_coverage`) and Monte Carlo.

Per-run rows. A Monte-Carlo *run* is a replicate of independent links, not one link (the
pooled PDFs rest on tens of thousands of links, one row each would say nothing a block does
not):

* pooled PDFs: a run is one PDF cell (``block``, ``pdf_samples`` links of its own draw);
  its ``kind = "run"`` rows, one per error (``quantity`` = ``"range"`` for ε^d,
  ``"combined"`` for ε^M, both of the same links: the run index pairs them), carry the
  block's moment sums and tail counts (the columns of the ``moments_*`` rows) and its own
  mean, standard deviation and kurtosis;
* σ_M against coverage: a coverage cell's links are split, in the order drawn, into
  ``coverage_runs`` groups of consecutive links, each a ``kind = "run"`` row
  (``quantity`` = ``"coverage"``) with the columns of the coverage row computed on the group
  alone. The index names the same group
  at every coverage, but each coverage draws its own links (no common random numbers).

The pooled moments of the summary and each coverage row's mean and standard deviation
follow exactly from the run rows' counts, sums, means and standard deviations (the
histograms stay per block, in the ``hist_*`` rows). There are 2 ``pdf_blocks`` run rows for
the PDFs and ``coverage_runs`` per coverage.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import param
from ..models.combined import (
    fit_uniform_sigma_binned,
    fit_uniform_sigma_moments,
    pooled_error_moments,
    pooled_range_error_moments,
    sample_pooled_errors,
    sigma_m_vs_coverage,
    uniform_sigma_bin_probabilities,
    uniform_sigma_gaussian_pdf,
)
from ._configs import LinkModelsConfig
from ._plot import finish_axes, save_figure
from .base import Experiment, Row
from .catalog import register

D_MAX_M = 50.0
COVERAGES_M = np.arange(5.0, 101.0, 5.0)
EDGES_M = np.linspace(-25.0, 25.0, 101)


@dataclass(frozen=True)
class ErrorModelConfig(LinkModelsConfig):
    """Settings of ``error-model``."""

    distance_law: str = param("ball", choices=("ball", "uniform"),
                              doc="law of link distances within the coverage")
    d_max_m: float = param(D_MAX_M, gt=0.0, unit="m",
                           doc="coverage of the pooled PDFs (fig:FittedERRC, fig:FittedG)")
    coverages_m: tuple[float, ...] = param(tuple(float(c) for c in COVERAGES_M), gt=0.0,
                                           unit="m", doc="coverages of fig:coverteddist")
    hist_range_m: float = param(25.0, gt=0.0, unit="m", doc="histograms span ± this")
    hist_bins: int = param(100, ge=2, doc="histogram bins")
    pdf_blocks: int = param(8, ge=1, doc="cells of the pooled PDFs")
    pdf_samples: int = param(50_000, ge=100, doc="links per PDF cell (no count in the paper)")
    coverage_samples: int = param(40_000, ge=100, doc="Monte-Carlo links per coverage value")
    coverage_runs: int = param(8, ge=1, doc="replicates a coverage cell's links are split "
                                            "into (its kind = \"run\" rows)")
    __relations__ = (("coverage_samples", ">=", "coverage_runs"),)

    @property
    def edges_m(self) -> np.ndarray:
        return np.linspace(-self.hist_range_m, self.hist_range_m, self.hist_bins + 1)


def _central_moments(s1, s2, s3, s4, n):
    m1 = s1 / n
    e2, e3, e4 = s2 / n, s3 / n, s4 / n
    c2 = e2 - m1**2
    c4 = e4 - 4 * m1 * e3 + 6 * m1**2 * e2 - 3 * m1**4
    return m1, c2, c4


@register
class ErrorModel(Experiment, id="error-model", config_class=ErrorModelConfig):
    """Pooled error PDFs at d_max = 50 m and σ_M against coverage."""

    def cells(self, config) -> list[dict]:
        n = config.pdf_samples
        cells = [{"kind": "pdf", "block": b, "n": n, "coverage_m": config.d_max_m}
                 for b in range(config.pdf_blocks)]
        nc = config.coverage_samples
        cells += [{"kind": "coverage", "coverage_m": float(c), "n": nc}
                  for c in config.coverages_m]
        return cells

    def run_cell(self, cell: dict, rng, config) -> list[Row]:
        EDGES_M = config.edges_m
        ed, em = sample_pooled_errors(float(cell["coverage_m"]), int(cell["n"]), rng,
                                      ranging=config.ranging, position=config.position,
                                      distance_law=config.distance_law)
        if cell["kind"] == "coverage":
            rows = [{"kind": "coverage", "coverage_m": float(cell["coverage_m"]),
                     "n": int(cell["n"]), "mc_mean_m": float(em.mean()),
                     "mc_std_m": float(em.std())}]
            # replicates: consecutive groups of the links (see the module docstring)
            groups = np.array_split(em, int(config.coverage_runs))
            rows += [{"kind": "run", "quantity": "coverage",
                      "coverage_m": float(cell["coverage_m"]), "run": j, "n": int(g.size),
                      "mc_mean_m": float(g.mean()), "mc_std_m": float(g.std())}
                     for j, g in enumerate(groups)]
            return rows
        rows: list[Row] = []
        for name, x in (("range", ed), ("combined", em)):
            counts, _ = np.histogram(x, EDGES_M)
            moments = {"block": int(cell["block"]), "n": x.size,
                       "s1": float(np.sum(x)), "s2": float(np.sum(x**2)),
                       "s3": float(np.sum(x**3)), "s4": float(np.sum(x**4)),
                       "below": int(np.sum(x < EDGES_M[0])),
                       "above": int(np.sum(x > EDGES_M[-1]))}
            rows.append({"kind": f"moments_{name}", **moments})
            # the block is one run: its moments, and the statistics they give
            m1, c2, c4 = _central_moments(moments["s1"], moments["s2"], moments["s3"],
                                          moments["s4"], moments["n"])
            rows.append({"kind": "run", "quantity": name, "run": int(cell["block"]),
                         "coverage_m": float(cell["coverage_m"]), **moments,
                         "mean_m": float(m1), "std_m": float(np.sqrt(c2)),
                         "kurtosis": float(c4 / c2**2)})
            rows += [{"kind": f"hist_{name}", "block": int(cell["block"]), "bin": i,
                      "lo_m": float(EDGES_M[i]), "hi_m": float(EDGES_M[i + 1]),
                      "count": int(c)} for i, c in enumerate(counts)]
        return rows

    @staticmethod
    def _pooled(rows, name):
        ms = [r for r in rows if r["kind"] == f"moments_{name}"]
        n = sum(r["n"] for r in ms)
        s = [sum(r[k] for r in ms) for k in ("s1", "s2", "s3", "s4")]
        return n, _central_moments(*s, n)

    @staticmethod
    def _hist(rows, name):
        counts = np.zeros(1 + max((r["bin"] for r in rows if r["kind"] == f"hist_{name}"),
                                  default=EDGES_M.size - 2))
        for r in rows:
            if r["kind"] == f"hist_{name}":
                counts[r["bin"]] += r["count"]
        return counts

    def summarize(self, rows: list[Row], config) -> dict:
        EDGES_M = config.edges_m
        models = {"ranging": config.ranging, "distance_law": config.distance_law}
        n, (mean_d, var_d, c4_d) = self._pooled(rows, "range")
        _, (mean_m, var_m, c4_m) = self._pooled(rows, "combined")
        a_mom, b_mom = fit_uniform_sigma_moments(var_d, c4_d)
        counts_d = self._hist(rows, "range")
        counts_m = self._hist(rows, "combined")
        tails = {k: sum(r[k] for r in rows if r["kind"] == "moments_range")
                 for k in ("below", "above")}
        a, b = fit_uniform_sigma_binned(EDGES_M, counts_d, mu_m=mean_d, **tails)
        cov_rows = sorted((r for r in rows if r["kind"] == "coverage"),
                          key=lambda r: r["coverage_m"])
        cov = np.array([r["coverage_m"] for r in cov_rows])
        q_mean, q_std = pooled_error_moments(config.d_max_m, position=config.position,
                                             **models)
        r_mean, r_std = pooled_range_error_moments(config.d_max_m, **models)
        # goodness of the two fits: largest gap between histogram and model bin probability
        from scipy import special

        prob_d = uniform_sigma_bin_probabilities(EDGES_M, a, b, mu_m=mean_d)[1:-1]
        sd_m = np.sqrt(var_m)
        prob_m = np.diff(special.ndtr((EDGES_M - mean_m) / sd_m))
        return {
            "sigma_m_at_50m": float(q_std),
            "sigma_m_at_50m_mc": float(sd_m),
            "mean_error_at_50m": float(q_mean),
            "mean_error_at_50m_mc": float(mean_m),
            "range_error_std_at_50m": float(r_std),
            "range_error_std_at_50m_mc": float(np.sqrt(var_d)),
            "range_error_mean_at_50m": float(r_mean),
            "range_error_mean_at_50m_mc": float(mean_d),
            "range_error_kurtosis_at_50m_mc": float(c4_d / var_d**2),
            "combined_error_kurtosis_at_50m_mc": float(c4_m / var_m**2),
            "uniform_sigma_fit_a_m": a,
            "uniform_sigma_fit_b_m": b,
            "uniform_sigma_moment_fit_a_m": a_mom,
            "uniform_sigma_moment_fit_b_m": b_mom,
            "max_bin_prob_gap_range_vs_uniform_sigma_pdf": float(np.max(np.abs(
                counts_d / n - prob_d))),
            "max_bin_prob_gap_combined_vs_gaussian": float(np.max(np.abs(counts_m / n - prob_m))),
            "n_samples_pdf": int(n),
            "coverage_m": cov.tolist(),
            "sigma_m_vs_coverage": sigma_m_vs_coverage(cov, position=config.position,
                                                       **models).tolist(),
            "sigma_m_vs_coverage_mc": [float(r["mc_std_m"]) for r in cov_rows],
            "hist_edges_m": EDGES_M.tolist(),
        }

    def plot(self, rows: list[Row], summary: dict, out_dir: Path) -> list[Path]:
        from .. import style

        edges = np.asarray(summary.get("hist_edges_m", EDGES_M))
        width = np.diff(edges)
        mid = 0.5 * (edges[:-1] + edges[1:])
        n = summary["n_samples_pdf"]
        x = np.linspace(edges[0], edges[-1], 801)
        fig, axs = style.subplots(3, 1, figsize=(6, 10))
        ax = axs[0]
        ax.bar(mid, self._hist(rows, "range") / (n * width), width=width, color="0.75",
               edgecolor="0.4", linewidth=0.3, label="simulated ε^d (d ≤ 50 m)")
        a, b = summary["uniform_sigma_fit_a_m"], summary["uniform_sigma_fit_b_m"]
        mu = summary["range_error_mean_at_50m_mc"]
        xs = x[np.abs(x - mu) > 1e-6]
        ax.plot(xs, uniform_sigma_gaussian_pdf(xs, a, b, mu_m=mu, method="e1"), "k-",
                lw=1.2, label=f"N(μ, σ²), σ ~ U({a:.2f}, {b:.2f}) m")
        ax.set_ylim(0, 1.3 * np.max(self._hist(rows, "range") / (n * width)))
        ax.set_title("fig:FittedERRC — ranging error within d_max = 50 m")
        ax.set_xlabel("range error ε^d (m)")
        ax.set_ylabel("probability density (1/m)")
        ax.legend(fontsize=8)
        ax = axs[1]
        ax.bar(mid, self._hist(rows, "combined") / (n * width), width=width, color="0.75",
               edgecolor="0.4", linewidth=0.3, label="simulated ε^M (σ_p² ~ U(0.1, 3) m²)")
        s = summary["sigma_m_at_50m"]
        gauss = np.exp(-0.5 * ((x - summary["mean_error_at_50m"]) / s) ** 2) / (
            s * np.sqrt(2 * np.pi))
        ax.plot(x, gauss, "k-", lw=1.2, label=f"Gaussian fit, σ_M = {s:.2f} m")
        finish_axes(ax, "distance error ε^M (m)", "probability density (1/m)",
                    "fig:FittedG — modelled distance error ε^M", legend=8)
        ax = axs[2]
        ax.plot(summary["coverage_m"], summary["sigma_m_vs_coverage"], label="quadrature",
                **{**style.series(0), "marker": "none"})
        ax.plot(summary["coverage_m"], summary["sigma_m_vs_coverage_mc"], ls="none", ms=4,
                marker=style.series(1)["marker"], color=style.series(1)["color"],
                label="Monte Carlo")
        finish_axes(ax, "coverage (maximum anchor distance) (m)", "σ_M (m)",
                    "fig:coverteddist — σ_M over coverage", legend=8)
        return save_figure(fig, out_dir, "error_model")
