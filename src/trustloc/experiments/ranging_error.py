"""``ranging-error``: RSSI and range error against distance (``fig:RSSImean2``, ``fig:RSSI100``).

For each distance on a 1-m grid (1 … 100 m) the RSSI of ``eq:pathloss`` (``tab:pathpara``,
σ_r ~ U(0.5, 2) dB redrawn per draw) is simulated ``n_rep`` times, inverted to a range, and the
range error ``d° − d`` is summarised (mean, standard deviation, 5 %/95 % quantiles). The
closed-form log-normal moments (:func:`trustloc.models.ranging.range_error_moments`) are
overlaid.

Per-run rows. A Monte-Carlo *run* here is a replicate: the ``n_rep`` draws of a distance are
split, in the order drawn, into ``n_rep // draws_per_run`` groups of consecutive draws (at
least ``draws_per_run`` each, at most as many groups as that allows, one when ``n_rep`` is
smaller). The draws are independent, so the groups are independent replicates. Each group
gives one ``kind = "run"`` row per distance with the same columns as the distance's
aggregate row, computed on the group's draws alone (``n_rep``: the group's draw count), and
its index ``run``; the index names the same group of draws at every distance, but distances
draw their own noise (no common random numbers across distances). The aggregate's mean and
standard deviations follow exactly from the groups' counts, means and standard deviations;
its quantiles do not (they are the quantiles of all draws). The row count is bounded by the
grid size times ``n_rep // draws_per_run``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import param
from ..models.ranging import (
    mean_rssi_dbm,
    range_error_moments,
    range_from_rssi,
    rssi_dbm,
)
from ._configs import RangingConfig
from .base import Experiment, Row
from .catalog import register


@dataclass(frozen=True)
class RangingErrorConfig(RangingConfig):
    """Settings of ``ranging-error``."""

    distances_m: tuple[float, ...] = param(tuple(float(d) for d in range(1, 101)), gt=0.0,
                                           unit="m", doc="distances of the grid")
    n_rep: int = param(1000, ge=2, doc="draws per distance (the paper gives no count)")
    n_blocks: int = param(4, ge=1, doc="cells: blocks of the distance grid")
    draws_per_run: int = param(100, ge=2,
                               doc="least draws of one replicate (one kind = \"run\" row per "
                                   "distance and replicate; see the module docstring)")


def _stats_row(d: float, p: np.ndarray, err: np.ndarray) -> Row:
    """The columns of one distance's row from its draws.

    Parameters
    ----------
    d : float
        Distance (m).
    p, err : arrays of shape (n,)
        The RSSI draws (dBm) and their range errors d° − d (m).

    Returns
    -------
    dict
        The columns of an aggregate row of ``ranging-error`` for these draws alone.
    """
    q = np.quantile(p, [0.05, 0.95])
    qe = np.quantile(err, [0.05, 0.95])
    return {"distance_m": float(d), "n_rep": int(p.size),
            "rssi_mean_dbm": float(p.mean()), "rssi_std_dbm": float(p.std()),
            "rssi_p05_dbm": float(q[0]), "rssi_p95_dbm": float(q[1]),
            "error_mean_m": float(err.mean()), "error_std_m": float(err.std(ddof=1)),
            "error_p05_m": float(qe[0]), "error_p95_m": float(qe[1])}


@register
class RangingError(Experiment, id="ranging-error", config_class=RangingErrorConfig):
    """RSSI and range error over distance; cells are blocks of the distance grid."""

    def cells(self, config) -> list[dict]:
        idx = np.array_split(np.arange(len(config.distances_m)), config.n_blocks)
        return [{"block": b, "first": int(i[0]), "stop": int(i[-1]) + 1}
                for b, i in enumerate(idx) if len(i)]

    def run_cell(self, cell: dict, rng, config) -> list[Row]:
        d = np.asarray(config.distances_m[cell["first"]:cell["stop"]], dtype=float)
        n = int(config.n_rep)
        model = config.ranging
        p = rssi_dbm(np.repeat(d[:, None], n, axis=1), rng, model)   # (nd, n)
        err = range_from_rssi(p, model) - d[:, None]
        q = np.quantile(p, [0.05, 0.95], axis=1)
        qe = np.quantile(err, [0.05, 0.95], axis=1)
        rows = []
        for i, di in enumerate(d):
            rows.append({"distance_m": float(di), "n_rep": n,
                         "rssi_mean_dbm": float(p[i].mean()), "rssi_std_dbm": float(p[i].std()),
                         "rssi_p05_dbm": float(q[0, i]), "rssi_p95_dbm": float(q[1, i]),
                         "error_mean_m": float(err[i].mean()),
                         "error_std_m": float(err[i].std(ddof=1)),
                         "error_p05_m": float(qe[0, i]), "error_p95_m": float(qe[1, i])})
        # replicates: consecutive groups of the draws, the same groups at every distance
        groups = np.array_split(np.arange(n), max(n // int(config.draws_per_run), 1))
        for i, di in enumerate(d):
            rows.extend({"kind": "run", "run": j, **_stats_row(di, p[i, g], err[i, g])}
                        for j, g in enumerate(groups))
        return rows

    def summarize(self, rows: list[Row], config) -> dict:
        rows = sorted((r for r in rows if r.get("kind") != "run"),    # the aggregates
                      key=lambda r: r["distance_m"])
        d = np.array([r["distance_m"] for r in rows])
        mean = np.array([r["error_mean_m"] for r in rows])
        std = np.array([r["error_std_m"] for r in rows])
        cf_mean, cf_std = range_error_moments(d, config.ranging)
        slope = float(np.sum(std * d) / np.sum(d * d))          # least squares through 0
        mean_slope = float(np.sum(mean * d) / np.sum(d * d))
        at = {int(x): int(np.argmin(np.abs(d - x))) for x in (10, 50, 100)}
        return {
            "distance_m": d.tolist(),
            "error_mean_m": mean.tolist(),
            "error_std_m": std.tolist(),
            "closed_form_mean_m": cf_mean.tolist(),
            "closed_form_std_m": cf_std.tolist(),
            "error_std_per_m": slope,
            "closed_form_std_per_m": float(cf_std[-1] / d[-1]),
            "error_mean_per_m": mean_slope,
            "closed_form_mean_per_m": float(cf_mean[-1] / d[-1]),
            "error_std_at_10m": float(std[at[10]]),
            "error_std_at_50m": float(std[at[50]]),
            "error_std_at_100m": float(std[at[100]]),
            "max_rel_dev_std_vs_closed_form": float(np.max(np.abs(std / cf_std - 1))),
            "rssi_mean_at_50m_dbm": float(rows[at[50]]["rssi_mean_dbm"]),
            "path_loss_mean_dbm": mean_rssi_dbm(d, config.ranging).tolist(),
        }

    def plot(self, rows: list[Row], summary: dict, out_dir: Path) -> list[Path]:
        from .. import style

        rows = sorted((r for r in rows if r.get("kind") != "run"), key=lambda r: r["distance_m"])
        d = np.array([r["distance_m"] for r in rows])
        out_dir = Path(out_dir)
        paths = []
        fig, ax = style.subplots(figsize=(6, 4))
        ax.fill_between(d, [r["rssi_p05_dbm"] for r in rows],
                        [r["rssi_p95_dbm"] for r in rows], color="0.85",
                        label="5–95 % of simulated RSSI")
        ax.plot(d, [r["rssi_mean_dbm"] for r in rows], ls="none", ms=2.5,
                marker=style.series(1)["marker"], color=style.series(1)["color"],
                label="mean simulated")
        ax.plot(d, mean_rssi_dbm(d), "k-", lw=1, label="path loss (tab:pathpara)")
        ax.set_xlabel("distance d (m)")
        ax.set_ylabel("RSSI (dBm)")
        ax.set_title("fig:RSSImean2 — simulated RSSI over distance")
        ax.legend()
        fig.tight_layout()
        paths.append(style.save(fig, out_dir, "ranging_rssi"))

        fig, ax = style.subplots(figsize=(6, 4))
        ax.fill_between(d, [r["error_p05_m"] for r in rows],
                        [r["error_p95_m"] for r in rows], color="0.87",
                        label="5–95 % of d° − d")
        for i, (key, lab) in enumerate((("error_mean_m", "mean (simulated)"),
                                        ("error_std_m", "std (simulated)"))):
            st = style.series(i + 1)
            ax.plot(d, summary[key], ls="none", ms=2.5, marker=st["marker"],
                    color=st["color"], label=lab)
        ax.plot(d, summary["closed_form_mean_m"], "k--", lw=1, label="mean (log-normal)")
        ax.plot(d, summary["closed_form_std_m"], "k-", lw=1, label="std (log-normal)")
        ax.set_xlabel("distance d (m)")
        ax.set_ylabel("range error (m)")
        ax.set_title("fig:RSSI100 — RSSI range error over distance")
        ax.legend(fontsize=8)
        fig.tight_layout()
        paths.append(style.save(fig, out_dir, "ranging_error"))
        return paths
