"""``spatial-distribution``: localization error against the altitude range R_z (fig:errorsp).

Sec. V-B of the paper: a target at the origin, N = 30 anchors in a spherical cap of altitude
range R_z and maximum distance d_max = 50 m (fig:altitudedemo), R_z = 3 … 29 m, RSSI ranges
(tab:pathpara), broadcast positions with σ_p per the position-error model, 100 repetitions;
LS, WLS, LN-1 (ADMM) and GD compared with the scaled CRLB (eq:scalemat). We add GN (the
maximum-likelihood estimator) and the unscaled CRLB.

Per trial: true anchor positions from :func:`trustloc.geometry.sample_spherical_cap`, σ_p,n
from :class:`trustloc.models.position.PositionErrorModel`, broadcast positions
p°_n = p_n + e, ranges from :func:`trustloc.models.ranging.measure_range` on the true
distances. WLS and GN weight each link by σ_M,n = σ^f looked up in the reference table
(:func:`trustloc.models.combined.default_table`) with what the target knows: the measured
range d°_n and the broadcast σ_p,n. The bounds use σ^f at the true distance and the true
anchor geometry: CRLB = tr(I⁻¹) (eq:fim3D, eq:CRLB) and scaled CRLB = tr(I_s⁻¹),
I_s = I ∘ S (eq:scalemat).

Error metric: the mean Euclidean error ‖p̂ − p‖ over repetitions (what fig:errorsp plots as
"average error"); the RMSE sqrt(mean ‖p̂ − p‖²) is stored too, to compare with
sqrt(mean CRLB), since the CRLB bounds the mean *squared* error.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import param, to_dict
from ..geometry import R_Z_READINGS
from ..models.position import PositionErrorModel, perturb_position
from ..types import Status
from ._configs import EstimatorsConfig, LinkModelsConfig
from ._plot import save_figure
from .base import Experiment, Row
from .catalog import register

METHODS = ("ls", "wls", "l1", "gd", "gn")
LABELS = {"ls": "LS", "wls": "WLS", "l1": "LN-1 (ADMM)", "gd": "GD", "gn": "GN (ML)"}


@dataclass(frozen=True)
class SpatialDistributionConfig(LinkModelsConfig):
    """Setting of Sec. V-B (fig:errorsp)."""

    r_z_min_m: float = param(3.0, gt=0.0, unit="m",
                             doc="smallest R_z (Sec. V-B: \"The R_z varied from 3 to 29\")")
    r_z_max_m: float = param(29.0, gt=0.0, unit="m", doc="largest R_z (Sec. V-B)")
    r_z_step_m: float = param(2.0, gt=0.0, unit="m", doc="R_z step (not given in the paper)")
    n_anchors: int = param(30, ge=4, doc="anchors N (Sec. V-B)")
    d_max_m: float = param(50.0, gt=0.0, unit="m",
                           doc="maximum target–anchor distance d_R (Sec. V-B)")
    repetitions: int = param(100, ge=1, doc="Monte-Carlo repetitions per R_z (the paper's 100; "
                                            "the quick run of the catalogue uses fewer)")
    r_z_reading: str = param("box", choices=R_Z_READINGS, reading=True,
                             doc="meaning of R_z in the spherical cap, see "
                                 "trustloc.geometry.sample_spherical_cap")
    methods: tuple[str, ...] = param(METHODS, item_choices=METHODS,
                                     doc="estimators compared")
    position: PositionErrorModel = param(default_factory=PositionErrorModel,
                                         doc="broadcast position error")
    estimators: EstimatorsConfig = param(default_factory=EstimatorsConfig,
                                         doc="parameters of each estimator")
    scaled_reading: str = param("printed", choices=("printed", "stretched"), reading=True,
                                doc="scaled CRLB of Sec. IV-C in crlb_scaled_rmse_m: "
                                    "eq:scalemat as printed or stretched (both reported)")
    __relations__ = (("r_z_max_m", ">=", "r_z_min_m"),)

    def r_z_values(self) -> list[float]:
        n = round((self.r_z_max_m - self.r_z_min_m) / self.r_z_step_m) + 1
        return [float(self.r_z_min_m + k * self.r_z_step_m) for k in range(n)]


def simulate(r_z_m: float, repetitions: int, rng: np.random.Generator,
             config: SpatialDistributionConfig = SpatialDistributionConfig()) -> dict:
    """Run all estimators on ``repetitions`` trials at one R_z (batched, no trial loop).

    Returns
    -------
    dict
        ``errors_m[method]`` (repetitions,) Euclidean errors (NaN for unusable trials),
        ``status[method]``, ``crlb_m2`` and ``crlb_scaled_m2`` (repetitions,).
    """
    from .. import bounds, geometry
    from ..estimators import estimate
    from ..models.combined import default_table
    from ..models.ranging import measure_range

    n = config.n_anchors
    target = np.zeros(3)
    true_pos = geometry.sample_spherical_cap(r_z_m, n, rng, d_max_m=config.d_max_m,
                                             r_z_reading=config.r_z_reading,
                                             batch=repetitions)
    sigma_p = config.position.sample_sigma((repetitions, n), rng)
    broadcast = perturb_position(true_pos, sigma_p, rng)
    true_d = np.linalg.norm(true_pos - target, axis=-1)
    range_m = measure_range(true_d, rng, config.ranging)
    table = default_table(config.ranging)
    _, sigma_m = table.lookup(range_m, sigma_p)          # what the target knows
    _, sigma_true = table.lookup(true_d, sigma_p)        # the model's σ_M for the bound
    out = {"errors_m": {}, "status": {}}
    for method in config.methods:
        kw = {"sigma_m": sigma_m} if method in ("wls", "gn") else {}
        est = estimate(broadcast, range_m, method=method,
                       params=getattr(config.estimators, method), **kw)
        err = np.linalg.norm(est.position_m - target, axis=-1)
        out["errors_m"][method] = np.where(est.usable, err, np.nan)
        out["status"][method] = est.status
    out["crlb_m2"] = bounds.crlb(true_pos, target, sigma_true)
    out["crlb_scaled_m2"] = bounds.crlb_scaled(true_pos, target, sigma_true, r_z_m,
                                               config.d_max_m)
    out["crlb_stretched_m2"] = bounds.crlb_scaled(true_pos, target, sigma_true, r_z_m,
                                                  config.d_max_m, reading="stretched")
    return out


@register
class SpatialDistribution(Experiment, id="spatial-distribution",
                          config_class=SpatialDistributionConfig):
    """fig:errorsp — LS, WLS, LN-1, GD (and GN) error against R_z, with (scaled) CRLB."""

    def cells(self, config) -> list[dict]:
        return [{"r_z_m": rz} for rz in config.r_z_values()]

    def run_cell(self, cell: dict, rng, config) -> list[Row]:
        res = simulate(float(cell["r_z_m"]), int(config.repetitions), rng, config)
        METHODS = config.methods
        crlb = res["crlb_m2"]
        crlb_s = res["crlb_scaled_m2"]
        crlb_t = res["crlb_stretched_m2"]
        rows = []
        for method in METHODS:
            e = res["errors_m"][method]
            ok = np.isfinite(e)
            rows.append({
                "r_z_m": float(cell["r_z_m"]),
                "method": method,
                "n_trials": int(e.size),
                "n_usable": int(ok.sum()),
                "n_converged": int(np.sum(res["status"][method] == Status.OK)),
                "sum_error_m": float(np.sum(e[ok])),
                "sum_sq_error_m2": float(np.sum(e[ok] ** 2)),
                "median_error_m": float(np.median(e[ok])) if ok.any() else float("nan"),
                "sum_crlb_m2": float(np.sum(crlb[np.isfinite(crlb)])),
                "sum_crlb_scaled_m2": float(np.sum(crlb_s[np.isfinite(crlb_s)])),
                "sum_crlb_stretched_m2": float(np.sum(crlb_t[np.isfinite(crlb_t)])),
                "n_crlb": int(np.isfinite(crlb).sum()),
            })
            # one row per repetition (world), the same index for every method of the cell
            rows.extend({"kind": "run", "r_z_m": float(cell["r_z_m"]), "method": method,
                         "run": j, "n_trials": 1, "n_usable": int(ok[j]),
                         "sum_error_m": float(e[j]) if ok[j] else 0.0,
                         "sum_sq_error_m2": float(e[j] ** 2) if ok[j] else 0.0,
                         "error_m": float(e[j])} for j in range(e.size))
        return rows

    def summarize(self, rows: list[Row], config) -> dict:
        METHODS = config.methods
        rows = [r for r in rows if r.get("kind") != "run"]    # the per-cell aggregates
        r_z = sorted({float(r["r_z_m"]) for r in rows})
        mean_err = {m: [] for m in METHODS}
        rmse = {m: [] for m in METHODS}
        crlb_rmse = []
        crlb_s_rmse = []
        crlb_t_rmse = []
        n_usable = {m: 0 for m in METHODS}
        for rz in r_z:
            sub = [r for r in rows if float(r["r_z_m"]) == rz]
            for m in METHODS:
                rs = [r for r in sub if r["method"] == m]
                nu = sum(r["n_usable"] for r in rs)
                n_usable[m] += nu
                mean_err[m].append(sum(r["sum_error_m"] for r in rs) / max(nu, 1))
                rmse[m].append(float(np.sqrt(sum(r["sum_sq_error_m2"] for r in rs)
                                             / max(nu, 1))))
            rs = [r for r in sub if r["method"] == METHODS[0]]
            nc = max(sum(r["n_crlb"] for r in rs), 1)
            crlb_rmse.append(float(np.sqrt(sum(r["sum_crlb_m2"] for r in rs) / nc)))
            crlb_s_rmse.append(float(np.sqrt(sum(r["sum_crlb_scaled_m2"] for r in rs) / nc)))
            crlb_t_rmse.append(float(np.sqrt(sum(r.get("sum_crlb_stretched_m2", np.nan)
                                                 for r in rs) / nc)))
        # degradation ratio: value at the smallest R_z over the value at the largest R_z
        ratio = {m: mean_err[m][0] / mean_err[m][-1] for m in METHODS}
        ratio_rmse = {m: rmse[m][0] / rmse[m][-1] for m in METHODS}
        n_trials = sum(r["n_trials"] for r in rows if r["method"] == METHODS[0])
        return {
            "metric": "mean Euclidean error (m); rmse and sqrt(mean CRLB) in m",
            "r_z_m": r_z,
            "mean_error_m": mean_err,
            "rmse_m": rmse,
            "crlb_rmse_m": crlb_rmse,
            "scaled_reading": config.scaled_reading,
            "crlb_scaled_rmse_m": (crlb_s_rmse if config.scaled_reading == "printed"
                                   else crlb_t_rmse),
            "crlb_printed_rmse_m": crlb_s_rmse,
            # the stretched reading of the scaled FIM (s on every altitude difference)
            "crlb_stretched_rmse_m": crlb_t_rmse,
            "degradation_ratio": {**ratio,
                                  "crlb": crlb_rmse[0] / crlb_rmse[-1],
                                  "crlb_scaled": (crlb_s_rmse[0] / crlb_s_rmse[-1]
                                                  if config.scaled_reading == "printed"
                                                  else crlb_t_rmse[0] / crlb_t_rmse[-1]),
                                  "crlb_printed": crlb_s_rmse[0] / crlb_s_rmse[-1],
                                  "crlb_stretched": crlb_t_rmse[0] / crlb_t_rmse[-1]},
            # R_z values at which each scaled bound lies below every method's RMSE
            "scaled_below_every_method": {
                name: [rz for k, rz in enumerate(r_z)
                       if all(c[k] < rmse[m][k] for m in METHODS)]
                for name, c in (("printed", crlb_s_rmse), ("stretched", crlb_t_rmse))},
            "degradation_ratio_rmse": ratio_rmse,
            "usable_fraction": {m: n_usable[m] / max(n_trials, 1) for m in METHODS},
            "repetitions_per_r_z": n_trials // max(len(r_z), 1),
            "config": to_dict(config),
        }

    def plot(self, rows: list[Row], summary: dict, out_dir: Path) -> list[Path]:
        from .. import style

        r_z = summary["r_z_m"]
        fig, axes = style.subplots(1, 2, figsize=(11, 4.2))
        for i, m in enumerate(summary["mean_error_m"]):
            axes[0].plot(r_z, summary["mean_error_m"][m], label=LABELS[m], **style.series(i + 1))
            axes[1].plot(r_z, summary["rmse_m"][m], label=LABELS[m], **style.series(i + 1))
        for ax in axes:
            ax.set_xlabel("altitude range $R_z$ (m)")
        axes[0].set_ylabel("mean Euclidean error (m)")
        axes[0].set_title("fig:errorsp — mean Euclidean error")
        style.draw_crlb(axes[1], r_z, summary["crlb_scaled_rmse_m"],
                        label="√CRLB, scaled (eq:scalemat as printed)")
        if "crlb_stretched_rmse_m" in summary:
            style.draw_crlb(axes[1], r_z, summary["crlb_stretched_rmse_m"],
                            label="√CRLB, scaled (stretched reading)", ls="-.", lw=1.2)
        style.draw_crlb(axes[1], r_z, summary["crlb_rmse_m"], label="√CRLB, unscaled",
                        ls=":", lw=1.6)
        axes[1].set_ylabel("RMSE (m)")
        axes[1].set_title("RMSE against √CRLB (as in fig:errorsp)")
        axes[0].legend(fontsize=7)
        axes[1].legend(fontsize=7)
        return save_figure(fig, out_dir, "spatial_distribution")
