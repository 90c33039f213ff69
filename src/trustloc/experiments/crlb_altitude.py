"""``crlb-altitude``: unscaled and scaled CRLB, limited altitude spread (``fig:CRLB2subfigures``).

Anchors are placed with :func:`~trustloc.geometry.sample_spherical_cap` (d_max = 50 m,
altitude range R_z = 3, 5, …, 29 m; reading ``r_z_reading``, default ``"box"``) and the
CRLB ``tr(I⁻¹)`` (``fig:crlbnoscale``) and the scaled ``tr(I_s⁻¹)`` with ``I_s = I ∘ S``
(``eq:scalemat``, ``fig:crlbscale``) are compared with the spherical benchmark: anchors
uniform in the ball of radius d_max (R_x = R_y = R_z). σ_M is the pooled
σ_M(50 m) of :func:`~trustloc.models.combined.sigma_m_vs_coverage` for every link, so only
the geometry changes. 100 repetitions per (R_z, N).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..bounds import SCALED_READINGS, crlb_from_fim, fim, fim_scaled, scale_matrix
from ..config import Config, param
from ..geometry import R_Z_READINGS, sample_sphere, sample_spherical_cap
from ..models.combined import sigma_m_vs_coverage
from ..models.position import PositionErrorModel
from ..models.ranging import RangingModel
from ._plot import save_figure
from .base import Experiment, Row
from .catalog import register

D_MAX_M = 50.0
R_Z_M = np.arange(3.0, 30.0, 2.0)
N_ANCHORS = np.arange(5, 41, 5)


@dataclass(frozen=True)
class CrlbAltitudeConfig(Config):
    """Settings of ``crlb-altitude``."""

    ranging: RangingModel = param(default_factory=RangingModel,
                                  doc="RSSI path-loss model (eq:pathloss), for σ_M(d_max)")
    position: PositionErrorModel = param(default_factory=PositionErrorModel,
                                         doc="broadcast position error, for σ_M(d_max)")
    d_max_m: float = param(D_MAX_M, gt=0.0, unit="m", doc="d_max of fig:altitudedemo")
    r_z_m: tuple[float, ...] = param(tuple(float(r) for r in R_Z_M), gt=0.0, unit="m",
                                     doc="altitude ranges R_z")
    n_anchors: tuple[int, ...] = param(tuple(int(n) for n in N_ANCHORS), ge=4,
                                       doc="anchor numbers N")
    n_rep: int = param(100, ge=1, doc="geometries per (R_z, N)")
    r_z_reading: str = param("box", choices=R_Z_READINGS, reading=True,
                             doc="meaning of R_z in the spherical cap (trustloc.geometry)")
    scaled_reading: str = param("printed", choices=SCALED_READINGS, reading=True,
                                doc="scaled FIM of Sec. IV-C: eq:scalemat as printed, or s "
                                    "applied to every altitude difference (stretched); "
                                    "both are reported, this one is the headline")


@register
class CrlbAltitude(Experiment, id="crlb-altitude", config_class=CrlbAltitudeConfig):
    """CRLB vs R_z and N, unscaled and scaled, against the spherical benchmark."""

    def cells(self, config) -> list[dict]:
        cells = [{"kind": "cap", "r_z_m": float(rz)} for rz in config.r_z_m]
        cells.append({"kind": "benchmark", "r_z_m": float(config.d_max_m / np.sqrt(3.0))})
        return cells

    def run_cell(self, cell: dict, rng, config) -> list[Row]:
        n_rep = int(config.n_rep)
        rz = float(cell["r_z_m"])
        d_max = float(config.d_max_m)
        sigma_m = float(sigma_m_vs_coverage(d_max, ranging=config.ranging,
                                            position=config.position))
        S = scale_matrix(rz, d_max)
        rows = []
        for n in config.n_anchors:
            if cell["kind"] == "cap":
                a = sample_spherical_cap(rz, int(n), rng, d_max_m=d_max,
                                         r_z_reading=config.r_z_reading, batch=n_rep)
            else:
                a = sample_sphere(d_max, int(n), rng, batch=n_rep)
            f = fim(a, np.zeros(3), sigma_m)
            c = crlb_from_fim(f)
            cs = crlb_from_fim(f * S)
            ct = crlb_from_fim(fim_scaled(a, np.zeros(3), sigma_m, rz, d_max,
                                          reading="stretched"))
            ok = np.isfinite(c)
            rows.append({"kind": cell["kind"], "r_z_m": rz, "n_anchors": int(n),
                         "n_rep": n_rep, "sigma_m": sigma_m,
                         "scale_s": float(np.sqrt(S[2, 2])),
                         "crlb_mean_m2": float(np.mean(c[ok])),
                         "crlb_median_m2": float(np.median(c[ok])),
                         "crlb_scaled_mean_m2": float(np.mean(cs[ok])),
                         "crlb_scaled_median_m2": float(np.median(cs[ok])),
                         "crlb_stretched_mean_m2": float(np.mean(ct[ok])),
                         "n_singular": int(np.sum(~ok))})
        return rows

    def summarize(self, rows: list[Row], config) -> dict:
        ns = sorted({r["n_anchors"] for r in rows})
        rzs = sorted({r["r_z_m"] for r in rows if r["kind"] == "cap"})
        bench = {r["n_anchors"]: r for r in rows if r["kind"] == "benchmark"}
        cap = {(r["r_z_m"], r["n_anchors"]): r for r in rows if r["kind"] == "cap"}

        def grid(key):
            return [[float(cap[(rz, n)][key] / bench[n]["crlb_mean_m2"]) for n in ns]
                    for rz in rzs]

        un, pr = grid("crlb_mean_m2"), grid("crlb_scaled_mean_m2")
        stt = grid("crlb_stretched_mean_m2")
        sc = pr if config.scaled_reading == "printed" else stt
        j30 = ns.index(30) if 30 in ns else len(ns) - 1
        # the floor 9σ²/N that every geometry of N links obeys, over the benchmark
        floor = [[9.0 * float(rows[0]["sigma_m"]) ** 2 / n / bench[n]["crlb_mean_m2"]
                  for n in ns] for _ in rzs]
        return {
            "r_z_m": rzs,
            "n_anchors": ns,
            "r_z_reading": config.r_z_reading,
            "sigma_m": float(rows[0]["sigma_m"]),
            "benchmark_crlb_mean_m2": [float(bench[n]["crlb_mean_m2"]) for n in ns],
            "crlb_unscaled_over_benchmark": un,
            "crlb_scaled_over_benchmark": sc,
            "unscaled_over_benchmark_rz3_n30": un[0][j30],
            "scaled_over_benchmark_rz3_n30": sc[0][j30],
            "unscaled_over_benchmark_rz29_n30": un[-1][j30],
            "scaled_over_benchmark_rz29_n30": sc[-1][j30],
            "max_abs_log_ratio_scaled": float(np.max(np.abs(np.log(sc)))),
            "max_abs_log_ratio_unscaled": float(np.max(np.abs(np.log(un)))),
            "scaled_reading": config.scaled_reading,
            "scaled_by_reading": {
                name: {"crlb_scaled_over_benchmark": g,
                       "range_over_benchmark": [float(np.min(g)), float(np.max(g))],
                       "range_over_benchmark_n30": [float(min(r[j30] for r in g)),
                                                    float(max(r[j30] for r in g))],
                       "below_9sigma2_over_n": int(np.sum(np.array(g) < np.array(floor)))}
                for name, g in (("printed", pr), ("stretched", stt))},
        }

    def plot(self, rows: list[Row], summary: dict, out_dir: Path) -> list[Path]:
        from .. import style

        rzs = summary["r_z_m"]
        fig, axs = style.subplots(1, 2, figsize=(11, 4.3), sharey=True)
        for ax, key, ttl in ((axs[0], "crlb_mean_m2", "fig:crlbnoscale — without scaling"),
                             (axs[1], "crlb_scaled_mean_m2", "fig:crlbscale — with scaling")):
            i = 0
            for j, n in enumerate(summary["n_anchors"]):
                if n not in (5, 10, 20, 30, 40):
                    continue
                sub = sorted((r for r in rows if r["kind"] == "cap" and r["n_anchors"] == n),
                             key=lambda r: r["r_z_m"])
                st = style.series(i + 1)
                ax.semilogy(rzs, [r[key] for r in sub], ms=3, lw=1, label=f"N = {n}", **st)
                style.draw_crlb(ax, [rzs[0], rzs[-1]], [summary["benchmark_crlb_mean_m2"][j]] * 2,
                                label="spherical benchmark CRLB" if i == 0 else None,
                                lw=0.9, color=st["color"])
                i += 1
            ax.set_xlabel("altitude range R_z (m)")
            ax.set_title(ttl)
            ax.grid(alpha=0.3, which="both")
        axs[0].set_ylabel("mean CRLB tr(I⁻¹) (m²)")
        axs[0].legend(fontsize=7)
        fig.suptitle(f"d_max = 50 m, σ_M = {summary['sigma_m']:.2f} m, R_z reading "
                     f"'{summary['r_z_reading']}'; dash-dot: spherical benchmark per N",
                     fontsize=9)
        return save_figure(fig, out_dir, "crlb_altitude")
