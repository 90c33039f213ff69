"""``magd-step-size``: fixed step sizes against MAGD (``tab:simuMAGD``, ``fig:MAGDaccuracy``).

Sec. V-D: n_a = 5…40 anchors in a sphere around a moving target (``tab:setup1``), T = 50 s,
mean error of 50 estimates; the fixed-step GD tracker with α0 = 0.1, 0.2, …, 2.9 (reduced
by β = 0.8 on overshoot, Subsec. V-B) against MAGD. The paper reports 16.44 m at α0 = 0.1,
1.63–1.78 m for α0 ≥ 0.9 (1.63–1.73 m over 1.4–2.9; best 1.63 m at α0 = 1.5) and 1.47 m
for MAGD.

Cells: (driver, block). ``driver`` is ``"synthetic"`` (the ``tab:setup1`` target of
:mod:`trustloc.sim.tracking`) or ``"real"`` (a recorded UZH-FPV racing flight drives the
target; random yaw and start per run). A block holds ``runs`` runs for every n_a in
{5, 10, …, 40}; all methods of a cell track the same runs (common random numbers), each
through :class:`trustloc.localizer.Localizer`, step by step. Rows: ``kind="mean"`` (per
method, α0 and n_a of a cell), ``kind="run"`` (the same columns for one run, with its index
``run``, shared by every method tracking that run) and ``kind="curve"`` (error over time).

Besides the paper's baseline (the GD of Sec. V-B: unweighted l1 cost), the cell also runs
the fixed-step tracker on MAGD's own weighted cost at a few α0 (``gradient="l2"``), which
separates what MAGD gains from its step-size rule and from its weighting.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..config import Config, param
from ..estimators.magd import GDTrackerParams, MAGDParams
from ..sim.tracking import TrackingScenario, find_flight, load_flight, make_frames, run_tracking
from .base import Experiment, Row
from .catalog import register

#: fixed initial step sizes α0 of tab:simuMAGD (m)
ALPHAS = tuple(round(0.1 * i, 1) for i in range(1, 30))
#: anchors per run (tab:setup1: n_a = 5…40)
N_ANCHORS = tuple(range(5, 41, 5))
#: α0 of the same-cost ablation (fixed step on MAGD's weighted cost)
SAME_COST_ALPHAS = (0.5, 1.5, 2.5)
#: methods whose mean error over time is recorded (for the transient panel)
CURVE_ALPHAS = (0.1, 0.5, 1.5)
DRIVERS = ("synthetic", "real")


def _key(a: float) -> str:
    return f"{a:.1f}"


@dataclass(frozen=True)
class MAGDStepSizeConfig(Config):
    """Settings of ``magd-step-size`` (Sec. V-D, tab:setup1)."""

    scenario: TrackingScenario = param(default_factory=TrackingScenario,
                                       doc="the tracking scenario of tab:setup1")
    magd: MAGDParams = param(default_factory=MAGDParams, doc="MAGD (alg:MAGD, tab:setup1)")
    tracker: GDTrackerParams = param(
        default_factory=lambda: GDTrackerParams(gradient="l1"),
        doc="the fixed-step GD tracker of Sec. V-B (alpha0 is swept by 'alphas')")
    alphas: tuple[float, ...] = param(ALPHAS, gt=0.0, unit="m",
                                      doc="fixed initial step sizes α0 of tab:simuMAGD")
    n_anchors: tuple[int, ...] = param(N_ANCHORS, ge=3, doc="anchors per run, n_a")
    same_cost_alphas: tuple[float, ...] = param(
        SAME_COST_ALPHAS, gt=0.0, unit="m",
        doc="α0 of the ablation: fixed step on MAGD's own gradient reading ('l2')")
    curve_alphas: tuple[float, ...] = param(CURVE_ALPHAS, gt=0.0, unit="m",
                                            doc="α0 whose error over time is recorded")
    drivers: tuple[str, ...] = param(DRIVERS, item_choices=DRIVERS,
                                     doc="target motion: tab:setup1 synthetic, real flight")
    runs: int = param(25, ge=1, doc="runs per n_a and block")
    blocks: int = param(4, ge=1, doc="blocks (cells) per driver")


class _MemoTable:
    """The default error table with its look-ups memoised per (ranges, σ_p) content.

    All trackers of a cell see the same frames, so each step's table look-up is computed
    once and shared. ``Localizer.update`` still calls ``lookup`` (the same code path);
    the values are those of :func:`trustloc.models.combined.default_table`.
    """

    def __init__(self, ranging=None):
        from ..models.combined import default_table

        self._table = default_table(ranging) if ranging is not None else default_table()
        self._memo: dict = {}

    def lookup(self, range_m, sigma_p_m):
        r = np.ascontiguousarray(range_m, dtype=np.float64)
        s = np.ascontiguousarray(np.broadcast_to(sigma_p_m, r.shape), dtype=np.float64)
        key = (r.shape, r.tobytes(), s.tobytes())
        hit = self._memo.get(key)
        if hit is None:
            hit = self._table.lookup(r, s)
            self._memo[key] = hit
        return hit[0].copy(), hit[1].copy()


def _methods(config: MAGDStepSizeConfig):
    """(method label, alpha or None, Localizer kwargs) for every tracker of a cell."""
    out = [("magd", None, dict(method="magd", params=config.magd))]
    for a in config.alphas:
        out.append(("gd_fixed", a, dict(method="gd_fixed",
                                         params=replace(config.tracker, alpha0=a))))
    for a in config.same_cost_alphas:
        out.append(("gd_fixed_magd_cost", a, dict(
            method="gd_fixed", params=replace(config.tracker, alpha0=a, gradient="l2"))))
    return out


@register
class MAGDStepSize(Experiment, id="magd-step-size", config_class=MAGDStepSizeConfig):
    """Fixed step sizes α0 = 0.1…2.9 against MAGD, synthetic and real target motion.

    Full: 4 blocks x 25 runs = 100 runs per n_a. The recorded UZH-FPV flight drives the
    ``real`` driver when it is found; else the synthetic driver runs alone.
    """

    def cells(self, config) -> list[dict]:

        # the real-flight study needs the UZH-FPV file (see trustloc.sim.tracking.find_flight)
        flight = find_flight()
        drivers = [d for d in config.drivers
                   if d != "real" or (flight is not None and flight.is_file())]
        return [{"driver": d, "block": b} for d in drivers for b in range(config.blocks)]

    def run_cell(self, cell: dict, rng, config) -> list[Row]:
        from ..localizer import Localizer

        runs = int(config.runs)
        N_ANCHORS = tuple(config.n_anchors)
        CURVE_ALPHAS = tuple(config.curve_alphas)
        n_a = np.repeat(np.asarray(N_ANCHORS, dtype=np.int64), runs)
        flight = load_flight() if cell["driver"] == "real" else None
        frames = make_frames(config.scenario, n_a, rng, flight=flight)
        table = _MemoTable(config.scenario.ranging)
        rows: list[Row] = []
        for label, alpha, kw in _methods(config):
            res = run_tracking(frames, Localizer(**kw, error_table=table))
            err = res.error_m                                 # (T, B)
            failed = ~np.isfinite(err)
            with np.errstate(invalid="ignore"):
                per_run = np.nanmean(err, axis=0)            # (B,)
                last = np.nanmean(err[-10:], axis=0)
            for n in N_ANCHORS:
                sel = n_a == n
                rows.append({"kind": "mean", "driver": cell["driver"], "block": cell["block"],
                             "method": label, "alpha": -1.0 if alpha is None else alpha,
                             "n_anchors": int(n), "runs": int(sel.sum()),
                             "error_m": float(np.nanmean(per_run[sel])),
                             "error_last10_m": float(np.nanmean(last[sel])),
                             "error_t0_m": float(np.nanmean(err[0, sel])),
                             "failed_steps": int(failed[:, sel].sum())})
            # one row per run (world), the same index for every method of the cell
            base_run = int(cell["block"]) * n_a.size
            rows.extend({"kind": "run", "driver": cell["driver"], "block": cell["block"],
                         "method": label, "alpha": -1.0 if alpha is None else alpha,
                         "n_anchors": int(n_a[j]), "run": base_run + j, "runs": 1,
                         "error_m": float(per_run[j]), "error_last10_m": float(last[j]),
                         "error_t0_m": float(err[0, j]),
                         "failed_steps": int(failed[:, j].sum())} for j in range(n_a.size))
            if label == "magd" or (label == "gd_fixed" and alpha in CURVE_ALPHAS):
                with np.errstate(invalid="ignore"):
                    curve = np.nanmean(err, axis=1)
                for k, e in enumerate(curve):
                    rows.append({"kind": "curve", "driver": cell["driver"],
                                 "block": cell["block"], "method": label,
                                 "alpha": -1.0 if alpha is None else alpha,
                                 "t_s": float(frames.t_s[k]), "runs": int(err.shape[1]),
                                 "error_m": float(e)})
        return rows

    # ------------------------------------------------------------------ summary
    @staticmethod
    def _table(rows, driver):
        """{(method, alpha): {n_a: run-weighted mean error}}."""
        acc: dict = {}
        for r in rows:
            if r.get("kind") != "mean" or r["driver"] != driver:
                continue
            k = (r["method"], float(r["alpha"]))
            s = acc.setdefault(k, {}).setdefault(int(r["n_anchors"]), [0.0, 0])
            s[0] += float(r["error_m"]) * int(r["runs"])
            s[1] += int(r["runs"])
        return {k: {n: v[0] / v[1] for n, v in sorted(d.items())} for k, d in acc.items()}

    def _driver_summary(self, rows, driver, config) -> dict:
        ALPHAS, SAME_COST_ALPHAS = config.alphas, config.same_cost_alphas
        N_ANCHORS = config.n_anchors
        tab = self._table(rows, driver)
        if not tab:
            return {}

        def overall(k):  # mean over n_a: "across all instances of n_a"
            return float(np.mean(list(tab[k].values())))

        fixed = {_key(a): overall(("gd_fixed", a)) for a in ALPHAS}
        best = sorted(fixed.items(), key=lambda kv: kv[1])
        magd = overall(("magd", -1.0))
        flat = [v for k, v in fixed.items() if float(k) >= 1.4]
        out = {
            "fixed_step_error_m": fixed,
            "magd_error_m": magd,
            "best_fixed_step": {"alpha": float(best[0][0]), "error_m": best[0][1]},
            "best3_fixed_steps": [{"alpha": float(k), "error_m": v} for k, v in best[:3]],
            "magd_gain_over_best_fixed": 1.0 - magd / best[0][1],
            "alpha_0.1_over_best": fixed.get("0.1", float("nan")) / best[0][1],
            "flat_region_1.4_2.9_m": {"min": float(min(flat)), "max": float(max(flat)),
                                      "spread_over_best": float((max(flat) - min(flat))
                                                                / best[0][1])},
            "fixed_step_same_cost_error_m": {_key(a): overall(("gd_fixed_magd_cost", a))
                                             for a in SAME_COST_ALPHAS},
            "magd_error_by_n_anchors_m": {str(n): v for n, v in tab[("magd", -1.0)].items()},
            "best_fixed_error_by_n_anchors_m": {
                str(n): v for n, v in tab[("gd_fixed", float(best[0][0]))].items()},
            "runs_per_n_anchors": int(sum(r["runs"] for r in rows
                                          if r.get("kind") == "mean" and r["driver"] == driver
                                          and r["method"] == "magd"
                                          and r["n_anchors"] == N_ANCHORS[0])),
        }
        return out

    def summarize(self, rows: list[Row], config) -> dict:
        syn = self._driver_summary(rows, "synthetic", config)
        real = self._driver_summary(rows, "real", config)
        out = {"fixed_step_error_m": syn["fixed_step_error_m"],
               "magd_error_m": syn["magd_error_m"]}
        out.update({k: v for k, v in syn.items() if k not in out})
        out["n_anchors"] = list(config.n_anchors)
        out["real_trajectory"] = real or {
            "skipped": "flight file not found: pass --data DIR or set TRUSTLOC_DATA "
                       "(trustloc.data)"}
        return out

    # ------------------------------------------------------------------ figures
    def plot(self, rows: list[Row], summary: dict, out_dir: Path) -> list[Path]:
        from .. import paper, style

        out_dir = Path(out_dir)
        paths = []
        for driver, s, fname, label in (
                ("synthetic", summary, "magd_step_size", "tab:setup1 target"),
                ("real", summary.get("real_trajectory", {}), "magd_step_size_real",
                 "real flight (UZH-FPV indoor_forward_7)")):
            if not s or "fixed_step_error_m" not in s:
                continue
            fig, (ax, ax2) = style.subplots(1, 2, figsize=(11, 4.2),
                                            gridspec_kw={"width_ratios": [1.6, 1]})
            alphas = np.array([float(k) for k in s["fixed_step_error_m"]])
            errs = np.array(list(s["fixed_step_error_m"].values()))
            best3 = {b["alpha"] for b in s["best3_fixed_steps"]}
            colors = [style.COLORS[2] if a in best3 else "0.8" for a in alphas]
            ax.bar(alphas, errs, width=0.08, color=colors, edgecolor="0.3", linewidth=0.5,
                   label="fixed α0, ours (3 best darker)")
            ax.axhline(s["magd_error_m"], color="black", ls="--", lw=1.5,
                       label=f"MAGD, ours {s['magd_error_m']:.2f} m")
            sc = s.get("fixed_step_same_cost_error_m", {})
            if sc:
                ax.plot([float(k) for k in sc], list(sc.values()), ls="none", marker="s",
                        color=style.COLORS[1], ms=5, label="fixed α0, MAGD's weighted cost")
            if driver == "synthetic":
                pts = paper.SIMUMAGD_FIXED_STEP_ERROR_M
                style.mark_paper_points(ax, [float(k) for k in pts], list(pts.values()),
                                        label="paper, fixed α0 (tab:simuMAGD)")
                pm = paper.value("tab:simuMAGD.magd_error_m").value
                style.mark_paper(ax, pm, label=f"paper, MAGD {pm:.2f} m (tab:simuMAGD)")
                ax.set_ylim(0, 1.15 * max(float(np.max(errs)), max(pts.values())))
            ax.set_xlabel("fixed initial step size α0 (as tab:simuMAGD: no unit)")
            ax.set_ylabel("mean localization error (m)")
            ax.set_title(f"Fixed step sizes vs MAGD — {label}")
            ax.legend(fontsize=7)
            ax.grid(True, axis="y", alpha=0.3)
            ax.grid(False, axis="x")
            # error over time (transient of the cold start)
            curves = {}
            for r in rows:
                if r.get("kind") == "curve" and r["driver"] == driver:
                    k = (r["method"], float(r["alpha"]))
                    c = curves.setdefault(k, {})
                    acc = c.setdefault(float(r["t_s"]), [0.0, 0])
                    acc[0] += float(r["error_m"]) * int(r["runs"])
                    acc[1] += int(r["runs"])
            for i, ((m, a), c) in enumerate(sorted(curves.items(),
                                                   key=lambda kv: (kv[0][0], kv[0][1]))):
                t = np.array(sorted(c))
                e = np.array([c[x][0] / c[x][1] for x in t])
                lab = "MAGD" if m == "magd" else f"fixed α0 = {a:.1f}"
                st = style.series(0) if m == "magd" else style.series(i + 1)
                ax2.plot(t, e, color=st["color"], ls=st["ls"], marker=st["marker"],
                         markevery=max(1, len(t) // 8), lw=1.6 if m == "magd" else 1,
                         label=lab)
            ax2.set_ylim(bottom=0)
            ax2.set_xlabel("time (s)")
            ax2.set_ylabel("mean error over runs and n_a (m)")
            ax2.set_title("Error over time")
            ax2.legend(fontsize=7)
            fig.subplots_adjust(left=0.07, right=0.98, bottom=0.12, top=0.92, wspace=0.22)
            paths.append(style.save(fig, out_dir, fname))
        return paths
