"""``crlb-coverage``: CRLB against coverage and anchor number (``fig:CRLB3d``, ``theorem:crlb``).

For each coverage R (5 … 100 m) and anchor number N (5 … 40), ``n_rep`` (paper: 100)
geometries with N anchors uniform in the ball of radius R around the target are drawn, and
the CRLB ``tr(I⁻¹)`` (``eq:CRLB``–``eq:fim3D``) is computed with the pooled σ_M(R) of
:func:`~trustloc.models.combined.sigma_m_vs_coverage` (the paper's single σ_M). It is
compared with the paper's closed form ``6σ_M²/N`` and the attainable ``9σ_M²/N``. A second
column uses per-link σ^f(d_n, σ_p,n) from the reference table instead of the pooled σ_M.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..bounds import crlb, crlb_paper_closed_form, crlb_tight
from ..config import param
from ..geometry import sample_sphere
from ..models.combined import link_stats, sigma_m_vs_coverage
from ._configs import LinkModelsConfig
from ._plot import save_figure
from .base import Experiment, Row
from .catalog import register

COVERAGES_M = np.arange(5.0, 101.0, 5.0)
N_ANCHORS = np.arange(5, 41)


@dataclass(frozen=True)
class CrlbCoverageConfig(LinkModelsConfig):
    """Settings of ``crlb-coverage``."""

    coverages_m: tuple[float, ...] = param(tuple(float(c) for c in COVERAGES_M), gt=0.0,
                                           unit="m", doc="coverages R of fig:CRLB3d")
    n_anchors: tuple[int, ...] = param(tuple(int(n) for n in N_ANCHORS), ge=4,
                                       doc="anchor numbers N of fig:CRLB3d")
    n_rep: int = param(100, ge=1, doc="geometries per (R, N): 'simulated 100 times'")


@register
class CrlbCoverage(Experiment, id="crlb-coverage", config_class=CrlbCoverageConfig):
    """CRLB over (coverage, N); one cell per coverage holding all N and repetitions."""

    def cells(self, config) -> list[dict]:
        return [{"coverage_m": float(c)} for c in config.coverages_m]

    def run_cell(self, cell: dict, rng, config) -> list[Row]:
        R = float(cell["coverage_m"])
        n_rep = int(config.n_rep)
        N_ANCHORS = np.asarray(config.n_anchors, dtype=int)
        sigma_m = float(sigma_m_vs_coverage(R, ranging=config.ranging,
                                            position=config.position))
        # all N at once: N_max anchor slots per geometry, the first N of them used (mask)
        n_max = int(N_ANCHORS.max())
        a = sample_sphere(R, n_max, rng, batch=(N_ANCHORS.size, n_rep))     # (nN, rep, Nmax, 3)
        mask = np.arange(n_max) < N_ANCHORS[:, None, None]                  # (nN, 1, Nmax)
        mask = np.broadcast_to(mask, a.shape[:-1])
        sp = config.position.sample_sigma(a.shape[:-1], rng)
        _, sig_f = link_stats(np.linalg.norm(a, axis=-1), sp, config.ranging)
        c_pool = crlb(a, np.zeros(3), sigma_m, mask=mask)                   # (nN, rep)
        c_link = crlb(a, np.zeros(3), sig_f, mask=mask)
        rows = []
        for i, n in enumerate(N_ANCHORS):
            rows.append({"coverage_m": R, "n_anchors": int(n), "n_rep": n_rep,
                         "sigma_m": sigma_m,
                         "crlb_mean_m2": float(np.mean(c_pool[i])),
                         "crlb_median_m2": float(np.median(c_pool[i])),
                         "crlb_min_m2": float(np.min(c_pool[i])),
                         "crlb_per_link_mean_m2": float(np.mean(c_link[i])),
                         "crlb_tight_m2": float(crlb_tight(sigma_m, n)),
                         "crlb_paper_m2": float(crlb_paper_closed_form(sigma_m, n))})
        return rows

    def summarize(self, rows: list[Row], config) -> dict:
        ns = sorted({r["n_anchors"] for r in rows})
        covs = sorted({r["coverage_m"] for r in rows})

        def ratio(key, ref):
            return [float(np.mean([r[key] / r[ref] for r in rows if r["n_anchors"] == n]))
                    for n in ns]

        at50 = {r["n_anchors"]: r for r in rows if r["coverage_m"] == 50.0}
        r_tight = ratio("crlb_mean_m2", "crlb_tight_m2")
        r_paper = ratio("crlb_mean_m2", "crlb_paper_m2")
        min_ratio = float(min(r["crlb_min_m2"] / r["crlb_tight_m2"] for r in rows))
        return {
            "n_anchors": ns,
            "coverage_m": covs,
            "ratio_mean_crlb_to_tight": r_tight,
            "ratio_mean_crlb_to_paper": r_paper,
            "ratio_median_crlb_to_tight": ratio("crlb_median_m2", "crlb_tight_m2"),
            "ratio_per_link_mean_crlb_to_tight": ratio("crlb_per_link_mean_m2",
                                                       "crlb_tight_m2"),
            "min_ratio_crlb_to_tight": min_ratio,
            "ratio_mean_crlb_to_tight_n20": r_tight[ns.index(20)] if 20 in ns else None,
            "ratio_mean_crlb_to_paper_n20": r_paper[ns.index(20)] if 20 in ns else None,
            "ratio_mean_crlb_to_tight_n40": r_tight[-1],
            "ratio_mean_crlb_to_paper_n40": r_paper[-1],
            "sigma_m_vs_coverage": [float(next(r["sigma_m"] for r in rows
                                               if r["coverage_m"] == c)) for c in covs],
            "crlb_mean_at_50m_m2": [float(at50[n]["crlb_mean_m2"]) for n in ns] if at50
            else [],
        }

    def plot(self, rows: list[Row], summary: dict, out_dir: Path) -> list[Path]:
        from .. import style

        ns = summary["n_anchors"]
        covs = summary["coverage_m"]
        grid = np.full((len(covs), len(ns)), np.nan)
        for r in rows:
            grid[covs.index(r["coverage_m"]), ns.index(r["n_anchors"])] = r["crlb_mean_m2"]
        fig, axs = style.subplots(1, 2, figsize=(11, 4.3))
        ax = axs[0]
        im = ax.pcolormesh(ns, covs, np.log10(grid), shading="nearest", cmap="cividis")
        fig.colorbar(im, ax=ax, label="log10 of mean CRLB (m²)")
        ax.set_xlabel("number of anchors N")
        ax.set_ylabel("coverage (m)")
        ax.set_title("fig:CRLB3d — mean CRLB tr(I⁻¹)")
        ax.grid(False)
        ax = axs[1]
        for i, c in enumerate(c for c in (10.0, 50.0, 100.0) if c in covs):
            sub = sorted((r for r in rows if r["coverage_m"] == c),
                         key=lambda r: r["n_anchors"])
            n = np.array([r["n_anchors"] for r in sub])
            st = style.series(i + 1)
            ax.semilogy(n, [r["crlb_mean_m2"] for r in sub], ls="none", marker=st["marker"],
                        color=st["color"], ms=3, label=f"mean CRLB, R = {c:.0f} m")
            style.draw_crlb(ax, n, [r["crlb_tight_m2"] for r in sub], color=st["color"], lw=1,
                            label="9σ²/N (tight)" if i == 0 else None)
            style.draw_crlb(ax, n, [r["crlb_paper_m2"] for r in sub], color=st["color"], lw=1,
                            ls=":", label="6σ²/N (paper, theorem:crlb)" if i == 0 else None)
        ax.set_xlabel("number of anchors N")
        ax.set_ylabel("CRLB (m²)")
        ax.set_title("CRLB vs closed forms")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7, ncol=1)
        return save_figure(fig, out_dir, "crlb_coverage")
