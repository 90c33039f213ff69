"""``rp-gain-map``: where reputation propagation helps TAD, and by how much (``tab:performTP``).

Sec. VII reports TAD + RP below TAD alone (1.82 against 2.12 m) and robust to falsified
reputations (1.78 m) in one stalking setting. The paper leaves open several choices that
decide whether RP can help (docs/repro/security.md); a one-factor-at-a-time study found two
that matter — the cloud's latency and the convexity of F_p — besides the attack itself. This
experiment crosses them: the malicious share (the stalkers, who outnumber the uploaders
around the victim) × the cloud delay (the victim reads the uploads of the previous step, or
of the same step) × the exponent κ of F_p(r) = r^κ, and, inside each cell on the same world,
the uploads: honest, or three lying uploaders with each lie of
:func:`trustloc.attacks.falsify_reputations`.

Measured per cell and upload variant: RP's gain over TAD alone, the paired per-run
difference error(TAD) − error(TAD + RP) on the same worlds (positive: RP helps), with its
standard error. The map is a description of where RP helps, not a fit: no default is
chosen from it.

Per-run rows: one ``kind = "run"`` row per cell, upload variant and stalking run, with the
columns of the variant's aggregate row for that run alone and its index ``run`` (its place
in the cell's batch: the same world for every upload variant of the cell, common random
numbers; cells draw worlds of their own). A run without a finite error in some configuration
is kept with ``runs = 0``, ``n_dropped_runs = 1``, zero sums and NaN errors, so that the
aggregate's sums, errors and ``mean_links`` follow from the run rows.

Runs are shorter than ``tab:performTP``'s 100 steps (``stalking.n_steps`` = 60 by default)
to keep the map affordable; the full ``reputation-propagation`` experiment keeps the
paper's length.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..attacks import REPUTATION_LIES
from ..config import param
from ..detectors.rp import RPParams
from ..sim.security import StalkingScenario, simulate_stalking
from ._configs import StalkingAttackConfig
from .attack_effectiveness import mean_se
from .base import Experiment, Row
from .catalog import register

#: upload variants of a cell: honest uploads, then one per lie
HONEST = "honest"


@dataclass(frozen=True)
class RpGainMapConfig(StalkingAttackConfig):
    """Settings of ``rp-gain-map`` (none of the crossed values is given by the paper)."""

    stalking: StalkingScenario = param(
        default_factory=lambda: StalkingScenario(n_steps=60),
        doc="stalking scenario (malicious_share and cloud_delay_steps are crossed)")
    rp: RPParams = param(default_factory=RPParams,
                         doc="reputation propagation (exponent is crossed) and its TAD")
    malicious_shares: tuple[float, ...] = param((0.1, 0.2, 0.3), gt=0.0, lt=1.0,
                                                doc="malicious shares crossed")
    cloud_delays: tuple[int, ...] = param((1, 0), item_choices=(0, 1),
                                          doc="cloud delays crossed (steps)")
    exponents: tuple[float, ...] = param((2.0, 8.0), gt=0.0,
                                         doc="exponents κ of F_p(r) = r^κ crossed")
    lies: tuple[str, ...] = param(REPUTATION_LIES, item_choices=REPUTATION_LIES,
                                  doc="lies of the three malicious uploaders")
    runs: int = param(12, ge=2, doc="runs per cell")


@register
class RpGainMap(Experiment, id="rp-gain-map", config_class=RpGainMapConfig):
    """RP's gain over TAD across malicious share, reputation lie, cloud delay and F_p."""

    def cells(self, config) -> list[dict]:
        return [{"malicious_share": float(s), "cloud_delay_steps": int(d),
                 "exponent": float(e)}
                for s in config.malicious_shares for d in config.cloud_delays
                for e in config.exponents]

    def run_cell(self, cell: dict, rng, config) -> list[Row]:

        lies = tuple(config.lies)
        st = replace(config.stalking, malicious_share=cell["malicious_share"],
                     cloud_delay_steps=cell["cloud_delay_steps"],
                     reputation_lie=lies[0] if lies else config.stalking.reputation_lie)
        rp = replace(config.rp, exponent=cell["exponent"])
        res = simulate_stalking(st, config.attack, int(config.runs), rng, rp=rp,
                                extra_lies=lies[1:])
        per = {k: np.nanmean(e, axis=1) for k, e in res.error_m.items()}
        variants = {HONEST: "tad_rp"}
        if lies:
            variants[lies[0]] = "tad_rp_falsified_reputation"
        for lie in lies[1:]:
            variants[lie] = f"tad_rp_falsified_reputation:{lie}"
        ok = np.all([np.isfinite(v) for v in per.values()], axis=0)
        tad = per["tad"][ok]
        links = res.n_links.mean(axis=-1)                   # (runs,) per stalking run
        nan = float("nan")
        rows = []
        for name, key in variants.items():
            g = tad - per[key][ok]
            rows.append({**cell, "uploads": name, "runs": int(ok.sum()),
                         "n_dropped_runs": int((~ok).sum()),
                         "gain_sum": float(g.sum()), "gain_sq_sum": float((g ** 2).sum()),
                         "tad_error_m": float(tad.mean()),
                         "rp_error_m": float(per[key][ok].mean()),
                         "no_detection_error_m": float(per["no_detection"][ok].mean()),
                         "mean_links": float(res.n_links.mean())})
            # one row per run of the cell's world, the same index for every upload variant
            for j in range(ok.size):
                gj = float(per["tad"][j] - per[key][j]) if ok[j] else 0.0
                rows.append({**cell, "kind": "run", "uploads": name, "run": j,
                             "runs": int(ok[j]), "n_dropped_runs": int(not ok[j]),
                             "gain_sum": gj, "gain_sq_sum": gj ** 2,
                             "gain_m": gj if ok[j] else nan,
                             "tad_error_m": float(per["tad"][j]) if ok[j] else nan,
                             "rp_error_m": float(per[key][j]) if ok[j] else nan,
                             "no_detection_error_m": (float(per["no_detection"][j]) if ok[j]
                                                      else nan),
                             "mean_links": float(links[j])})
        return rows

    def summarize(self, rows: list[Row], config) -> dict:
        variants = [HONEST] + list(config.lies)
        rows = [r for r in rows if r.get("kind") != "run"]    # the per-cell aggregates
        table = []
        for r in rows:
            m, se = mean_se(r["runs"], r["gain_sum"], r["gain_sq_sum"])
            table.append({"malicious_share": r["malicious_share"],
                          "cloud_delay_steps": r["cloud_delay_steps"],
                          "exponent": r["exponent"], "uploads": r["uploads"],
                          "gain_m": m, "gain_se_m": se,
                          "tad_error_m": r["tad_error_m"], "rp_error_m": r["rp_error_m"],
                          "runs": r["runs"]})
        table.sort(key=lambda t: (t["uploads"] != HONEST, t["uploads"], t["malicious_share"],
                                  t["cloud_delay_steps"], t["exponent"]))
        helps = [t for t in table if t["gain_m"] > 2 * t["gain_se_m"]]
        hurts = [t for t in table if t["gain_m"] < -2 * t["gain_se_m"]]

        def best(v):
            sel = [t for t in table if t["uploads"] == v]
            return max(sel, key=lambda t: t["gain_m"]) if sel else None

        return {
            "table": table,
            "variants": variants,
            "n_cells": len({(t["malicious_share"], t["cloud_delay_steps"], t["exponent"])
                            for t in table}),
            "helps": [{k: t[k] for k in ("malicious_share", "cloud_delay_steps", "exponent",
                                         "uploads", "gain_m", "gain_se_m")} for t in helps],
            "n_helps": len(helps), "n_hurts": len(hurts), "n_entries": len(table),
            "best_gain_m": {v: (best(v) or {}).get("gain_m") for v in variants},
            "best_gain_at": {v: {k: (best(v) or {}).get(k) for k in
                                 ("malicious_share", "cloud_delay_steps", "exponent")}
                             for v in variants},
            "runs_per_cell": int(config.runs), "n_steps": int(config.stalking.n_steps),
        }

    def plot(self, rows: list[Row], summary: dict, out_dir: Path) -> list[Path]:
        from .. import style

        variants = summary["variants"]
        tab = summary["table"]
        cols = sorted({t["malicious_share"] for t in tab})
        combos = sorted({(t["cloud_delay_steps"], t["exponent"]) for t in tab},
                        key=lambda c: (-c[0], c[1]))
        fig, axes = style.subplots(1, len(variants), figsize=(3.4 * len(variants) + 1, 3.6),
                                   squeeze=False)
        lim = max([abs(t["gain_m"]) for t in tab] + [0.1])
        im = None
        for ax, v in zip(axes[0], variants):
            g = np.full((len(combos), len(cols)), np.nan)
            for t in tab:
                if t["uploads"] == v:
                    g[combos.index((t["cloud_delay_steps"], t["exponent"])),
                      cols.index(t["malicious_share"])] = t["gain_m"]
            im = ax.imshow(g, cmap="RdBu", vmin=-lim, vmax=lim, aspect="auto")
            for (i, j), val in np.ndenumerate(g):
                if np.isfinite(val):
                    se = next(t["gain_se_m"] for t in tab if t["uploads"] == v
                              and t["malicious_share"] == cols[j]
                              and (t["cloud_delay_steps"], t["exponent"]) == combos[i])
                    ax.text(j, i, f"{val:+.2f}\n±{se:.2f}", ha="center", va="center",
                            fontsize=7)
            ax.set_xticks(range(len(cols)))
            ax.set_xticklabels([f"{c:.0%}" for c in cols])
            ax.set_yticks(range(len(combos)))
            ax.set_yticklabels([f"delay {d}, κ = {e:g}" for d, e in combos], fontsize=7)
            ax.set_xlabel("malicious share")
            ax.set_title(f"uploads: {v}", fontsize=9)
            ax.grid(False)
        if im is not None:
            fig.colorbar(im, ax=list(axes[0]), label="RP gain over TAD (m), + helps")
        fig.suptitle(f"RP gain over TAD alone (stalking bias attack, {summary['runs_per_cell']}"
                     f" runs x {summary['n_steps']} steps per cell, ± 1 SE)", fontsize=10)
        return [style.save(fig, out_dir, "rp_gain_map")]
