"""``detector-comparison``: anomaly detectors under attack (``tab:performAD``, ``fig:taddemo``).

The ``tab:setup2`` scenario (:mod:`trustloc.sim.security`): 100 anchors in a
[300, 300, 10] m map, 33 malicious, r_a = 0.7, B̃ = 6, σ̃²_M = 600, T = 15 s, a real flight
driving the target, MAGD per ``tab:setup1``. Rows: no attack, coordinated / random
manipulation, coordinated / random bias. Columns: no detection, the recursive approach, TAD,
WDOC, TWDOC (the paper's) and RAIM, Huber, RANSAC (robust baselines, included when their
module imports; :func:`trustloc.detectors.factory.available_detectors`).

Cells are blocks of runs; inside a cell every (row, column) sees the same world — swarm,
noise and attack draws (common random numbers) — so the differences are the detectors'.

Noise sensitivity (full run only): the same table for No AD, Recursive and TAD with
``eq:pathloss``'s unnamed "log" read as log10 instead of the package's natural-log reading
(:func:`trustloc.sim.security.log10_pathloss_ranging`: range noise ln 10 times larger),
reported beside the main table under ``error_m_log10_pathloss``, to show how much the
table depends on the noise level (docs/repro/security.md).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..attacks import TAB_SETUP2, AttackConfig
from ..config import Config, param
from ..errors import ConfigError
from ..plugins import failed_note
from ..sim.security import (
    NOISE_SCENARIOS,
    PERFORM_AD_ROWS,
    SecurityScenario,
    log10_pathloss_ranging,
    paper_attacks,
    reduce_curves,
    reduce_means,
    scenario_ranging,
    security_rows,
    simulate_security,
)
from ._configs import DetectorsConfig
from ._plot import save_figure
from .base import Row, SecurityStudy
from .catalog import register

#: the paper's columns (tab:performAD), then the robust baselines
PAPER_DETECTORS = ("none", "recursive", "tad", "wdoc", "twdoc")
EXTRA_DETECTORS = ("raim", "huber", "ransac")
#: columns run in the noise-sensitivity scenario (the cheap ones of the paper)
LOW_NOISE_DETECTORS = ("none", "recursive", "tad")


def detector_columns() -> list[str]:
    """The paper's columns plus the robust baselines whose module imports."""
    from ..detectors.factory import available_detectors

    avail = set(available_detectors())
    return [d for d in PAPER_DETECTORS + EXTRA_DETECTORS if d in avail]


def detector_factories(names, params: DetectorsConfig | None = None) -> dict:
    """Zero-argument factories of the detectors ``names`` with ``params``' parameters."""
    params = params if params is not None else DetectorsConfig()
    return {n: params.factory(n) for n in names}


@dataclass(frozen=True)
class DetectorComparisonConfig(Config):
    """Settings of ``detector-comparison`` (``tab:setup2``, ``tab:performAD``)."""

    scenario: SecurityScenario = param(default_factory=SecurityScenario,
                                       doc="the security scenario of tab:setup2")
    attack: AttackConfig = param(TAB_SETUP2, doc="attack parameters (tab:setup2); the "
                                                 "rows set mode and strategy")
    attack_rows: tuple[str, ...] = param(PERFORM_AD_ROWS, item_choices=PERFORM_AD_ROWS,
                                         doc="rows of tab:performAD")
    detectors: tuple[str, ...] = param(PAPER_DETECTORS + EXTRA_DETECTORS, unique=True,
                                       includes=("none",),
                                       doc="columns: detector names (plug-ins included)")
    detector_params: DetectorsConfig = param(default_factory=DetectorsConfig,
                                             doc="parameters of each detector")
    noise_scenarios: tuple[str, ...] = param(NOISE_SCENARIOS, item_choices=NOISE_SCENARIOS,
                                             doc="'paper' and the log10 noise-sensitivity "
                                                 "scenario")
    low_noise_detectors: tuple[str, ...] = param(
        LOW_NOISE_DETECTORS, unique=True, min_length=1,
        doc="columns run in the noise-sensitivity scenario")
    runs: int = param(16, ge=1, doc="runs per block (the paper gives no count)")
    blocks: int = param(4, ge=1, doc="blocks (cells) per noise scenario")


@register
class DetectorComparison(SecurityStudy, id="detector-comparison",
                         config_class=DetectorComparisonConfig):
    """tab:performAD / fig:taddemo: mean error of each detector under each attack.

    Full: 4 blocks x 16 runs = 64 runs (the DOC baselines dominate the cost); the quick run
    keeps the paper's columns (the robust ones are slower).
    """

    def cells(self, config) -> list[dict]:
        from ..detectors.factory import available_detectors, detector_names

        avail = set(available_detectors())
        unknown = [d for d in config.detectors if d not in detector_names()]
        if unknown:   # a misspelt or unloaded plug-in is an error, never a missing column
            raise ConfigError(f"The 'detectors' key must name registered detectors "
                              f"{detector_names()}. Got unknown {unknown} instead."
                              f"{failed_note()}")
        # a built-in whose module does not import is left out (and named in the summary)
        dets = [d for d in config.detectors
                if d in avail or d not in PAPER_DETECTORS + EXTRA_DETECTORS]
        cells = []
        for noise in config.noise_scenarios:
            cols = dets if noise == "paper" else list(config.low_noise_detectors)
            cells += [{"block": b, "detectors": cols, "noise": noise}
                      for b in range(config.blocks)]
        return cells

    def run_cell(self, cell: dict, rng, config) -> list[Row]:


        noise = cell.get("noise", "paper")
        scn = config.scenario
        scn = replace(scn, ranging=scenario_ranging(noise, scn.ranging))
        res = simulate_security(scn, paper_attacks(config.attack, config.attack_rows),
                                detector_factories(cell["detectors"], config.detector_params),
                                int(config.runs), rng)
        return security_rows(res, scn.dt_s, curves=noise == "paper", block=int(cell["block"]),
                             motion=res.motion, noise=noise)

    def summarize(self, rows: list[Row], config) -> dict:

        PERFORM_AD_ROWS = config.attack_rows
        LOW_NOISE_DETECTORS = config.low_noise_detectors

        low = [r for r in rows if r.get("noise") == "log10_pathloss"]
        rows = [r for r in rows if r.get("noise", "paper") == "paper"]
        red = reduce_means(rows)
        # the paper's columns, the robust baselines, then any other (plug-in) detector
        order = list(dict.fromkeys(PAPER_DETECTORS + EXTRA_DETECTORS + config.detectors))
        dets = [d for d in order if any(k[1] == d for k in red)]
        # error_m holds exactly the paper's table; every column is in all_error_m
        all_error = {a: {d: red[(a, d)]["error_m"] for d in dets if (a, d) in red}
                     for a in PERFORM_AD_ROWS}
        error = {"no_attack": {"none": all_error["no_attack"]["none"]}}
        for a in PERFORM_AD_ROWS[1:]:
            error[a] = {d: v for d, v in all_error[a].items() if d in PAPER_DETECTORS}
        det = {a: {d: {"P_d": red[(a, d)]["P_d"], "P_f": red[(a, d)]["P_f"]}
                   for d in dets if (a, d) in red} for a in PERFORM_AD_ROWS}
        se = {a: {d: red[(a, d)]["error_se_m"] for d in dets if (a, d) in red}
              for a in PERFORM_AD_ROWS}
        best = {a: min(all_error[a], key=all_error[a].get) for a in PERFORM_AD_ROWS[1:]}
        best_paper = {a: min(error[a], key=error[a].get) for a in PERFORM_AD_ROWS[1:]}
        # attack effectiveness E (no detection) and E_d (with detection): error increase
        # over the no-attack, no-detection run of the same seeds; and the paper's model
        # E_d = E (1 − P_d) (eq:atkeffectivesness1) with each detector's P_d
        from ..detectors.metrics import attack_effectiveness, effectiveness_under_detection

        e0 = error["no_attack"]["none"]
        eff = {a: {d: attack_effectiveness(all_error[a][d], e0) for d in all_error[a]}
               for a in PERFORM_AD_ROWS[1:]}
        eff_model = {a: {d: effectiveness_under_detection(eff[a]["none"], det[a][d]["P_d"])
                         for d in all_error[a] if d != "none"} for a in PERFORM_AD_ROWS[1:]}
        any_key = next(iter(red))
        motions = sorted({r.get("motion", "") for r in rows if r.get("kind") == "mean"})
        extra = {}
        if low:
            rl = reduce_means(low)
            extra = {
                "error_m_log10_pathloss": {a: {d: rl[(a, d)]["error_m"] for d in
                                             LOW_NOISE_DETECTORS if (a, d) in rl}
                                         for a in PERFORM_AD_ROWS},
                "detection_log10_pathloss": {a: {d: {"P_d": rl[(a, d)]["P_d"],
                                                   "P_f": rl[(a, d)]["P_f"]}
                                               for d in LOW_NOISE_DETECTORS if (a, d) in rl}
                                           for a in PERFORM_AD_ROWS},
                "log10_pathloss_kappa": log10_pathloss_ranging(config.scenario.ranging).kappa,
            }
        return {
            "error_m": error,
            "all_error_m": all_error,
            "error_se_m": se,
            "detection": det,
            "falsified_share": {a: red[(a, "none")]["p_a"] for a in PERFORM_AD_ROWS},
            "effectiveness_m": eff,
            "effectiveness_model_m": eff_model,
            "best_detector": best,
            "best_paper_detector": best_paper,
            "tad_not_worse_than_none": {a: bool(error[a]["tad"] <= error[a]["none"])
                                        for a in PERFORM_AD_ROWS[1:] if "tad" in error[a]},
            "runs": red[any_key]["runs"],
            "mean_links": red[any_key]["mean_links"],
            "target_motion": motions,
            **extra,
        }

    def plot(self, rows: list[Row], summary: dict, out_dir: Path) -> list[Path]:
        from .. import paper, style

        cur = reduce_curves(rows)
        known = ("none", "tad", "recursive", "wdoc", "twdoc", "raim", "huber", "ransac")
        # every column that ran is drawn: the built-ins in their fixed styles, then any other
        # (a plug-in's) detector with the next style of the cycle, labelled by its name
        order = list(known) + sorted({d for (_, d) in cur} - set(known))
        labels = {d: paper.DETECTOR_LABELS.get(d, d) for d in order}
        titles = {"coordinated_manipulation": "(a) coordinated manipulation",
                  "random_manipulation": "(b) random manipulation",
                  "coordinated_bias": "(c) coordinated bias", "random_bias": "(d) random bias"}
        fig, axes = style.subplots(2, 2, figsize=(11, 7.5), sharex=True)
        base = cur.get(("no_attack", "none"))
        for ax, a in zip(axes.ravel(), PERFORM_AD_ROWS[1:]):
            if base is not None:
                ax.plot(base[0], base[1], color="0.6", lw=1.2, ls="--", marker="none",
                        label=f"no attack ({summary['error_m']['no_attack']['none']:.2f} m)")
            for i, d in enumerate(order):
                if (a, d) not in cur:
                    continue
                t, e = cur[(a, d)]
                m = summary["all_error_m"][a].get(d, np.nan)
                st = style.series(i)
                ax.plot(t, e, color=st["color"], ls=st["ls"], marker=st["marker"],
                        markevery=max(1, len(t) // 8), lw=2.0 if d == "tad" else 1.2,
                        label=f"{labels[d]} ({m:.2f} m)")
            printed = paper.PERFORMAD_ERROR_M.get(a, {})
            if base is not None and "tad" in printed:
                span = (base[0][len(base[0]) // 2], base[0][-1])
                style.mark_paper(ax, printed["tad"], span=span,
                                 label=f"paper TAD {printed['tad']:.2f} m (tab:performAD)")
            ax.set_title(titles[a])
            ax.set_ylabel("mean localization error (m)")
            ax.legend(fontsize=7, ncol=2)
        for ax in axes[1]:
            ax.set_xlabel("time (s)")
        fig.suptitle(f"Error development under attack (tab:setup2, {summary['runs']} runs, "
                     f"{summary['mean_links']:.1f} anchors in range)")
        return save_figure(fig, out_dir, "detector_comparison")
