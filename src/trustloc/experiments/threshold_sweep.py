"""``threshold-sweep``: localization error against TAD's threshold ε^t (``fig:ERRinopt_ep``).

Sec. VII: "E_d initially decreases due to the reduction in false positive rate P_f, then
subsequently increases due to the decreased detection rate P_d. An optimal perturbation
threshold ε^t is found to exist within the range [0.89, 0.95]." Attacks: manipulation with
A_t = σ̃²_M = 800 and bias with A_t = B̃ = 8 (per axis, ``bias_reading``), both at
p_a = 0.14, with the no-attack and no-TAD baselines.

p_a is read as the share of falsified links: (malicious share) x r_a = 0.2 x 0.7 = 0.14,
i.e. 20 of the 100 anchors malicious at the ``tab:setup2`` attack rate (global random
strategy). Every threshold of a cell runs on the same world and attack draws.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..attacks import TAB_SETUP2, AttackConfig
from ..config import Config, param
from ..detectors.tad import TADDetector, TADParams
from ..sim.security import SecurityScenario, reduce_means, security_rows, simulate_security
from ._plot import finish_axes, save_figure
from .attack_effectiveness import attack_config, malicious_count
from .base import Row, SecurityStudy, block_cells
from .catalog import register

#: thresholds ε^t swept (the paper's figure spans about 0.8 … 0.99)
THRESHOLDS = tuple(round(0.80 + 0.01 * i, 2) for i in range(20))
#: p_a = malicious share x r_a
P_A = 0.14
RATE = 0.7
MANIPULATION_AT = 800.0
BIAS_AT = 8.0


def sweep_attacks(rate: float = RATE, sigma_m2: float = MANIPULATION_AT,
                  bias_m: float = BIAS_AT, base: AttackConfig | None = None) -> dict:
    """The attack rows: ``base``'s (``tab:setup2``'s) parameters with this sweep's A_t."""
    base = TAB_SETUP2 if base is None else base
    return {"no_attack": replace(base, mode="none"),
            "manipulation": attack_config("manipulation", sigma_m2, rate=rate, base=base),
            "bias": attack_config("bias", bias_m, rate=rate, base=base)}


def _tad_name(threshold: float) -> str:
    """The simulation's column name of TAD at ε^t (internal: the rows carry the settings as
    ``detector="tad"``, ``threshold=ε^t``, see :func:`tad_column_tags`)."""
    return f"tad_{float(threshold):.6g}"


def tad_columns(thresholds=THRESHOLDS, tad: TADParams | None = None, **tad_kw) -> dict:
    """Detector factories: ``"none"`` and TAD at every ε^t (``tad``'s other parameters)."""
    from ..detectors.base import NoDetector

    base = replace(tad if tad is not None else TADParams(), **tad_kw)
    out = {"none": NoDetector}
    for e in thresholds:
        out[_tad_name(e)] = (lambda e=e: TADDetector(replace(base, threshold=float(e))))
    return out


def tad_column_tags(thresholds=THRESHOLDS) -> dict:
    """The row columns of each TAD column of :func:`tad_columns`: detector and threshold."""
    return {_tad_name(e): {"detector": "tad", "threshold": float(e)} for e in thresholds}


@dataclass(frozen=True)
class TadSweepConfig(Config):
    """The settings the TAD threshold studies share (``threshold-sweep``,
    ``tad-sensitivity``): the security world and attacks, TAD swept over ε^t, blocks of runs.
    """

    scenario: SecurityScenario = param(default_factory=SecurityScenario,
                                       doc="security scenario (tab:setup2; n_malicious set "
                                           "from p_a)")
    attack: AttackConfig = param(TAB_SETUP2, doc="attack parameters (tab:setup2)")
    tad: TADParams = param(default_factory=TADParams, doc="TAD (ε^t swept by 'thresholds')")
    thresholds: tuple[float, ...] = param(THRESHOLDS, ge=0.0, le=1.0,
                                          doc="thresholds ε^t swept")
    runs: int = param(20, ge=1, doc="runs per block")
    blocks: int = param(4, ge=1, doc="blocks (cells)")

    def scenario_at(self, p_a: float) -> SecurityScenario:
        """The scenario with the malicious count giving the falsified-link rate ``p_a``."""
        return replace(self.scenario, n_malicious=malicious_count(
            float(p_a), self.attack.rate, self.scenario.n_anchors))


def tad_sweep_rows(config: TadSweepConfig, p_a: float, attacks: dict, block: int, rng, /, *,
                   no_detection: bool = True, **tags) -> list[Row]:
    """Mean rows of ``attacks`` x TAD at every ε^t of ``config`` (and, with
    ``no_detection``, no detector) on the scenario of ``p_a``, all on one world; ``tags``
    are columns of every row (and :func:`~trustloc.sim.security.security_rows`' options)."""

    scn = config.scenario_at(p_a)
    cols = tad_columns(config.thresholds, config.tad)
    if not no_detection:
        cols.pop("none")
    res = simulate_security(scn, attacks, cols, int(config.runs), rng)
    return security_rows(res, scn.dt_s, curves=False, block=int(block), **tags,
                         detector_tags=tad_column_tags(config.thresholds))


@dataclass(frozen=True)
class ThresholdSweepConfig(TadSweepConfig):
    """Settings of ``threshold-sweep`` (``fig:ERRinopt_ep``)."""

    p_a: float = param(P_A, gt=0.0, le=1.0, doc="falsified-link rate p_a")
    manipulation_at: float = param(MANIPULATION_AT, gt=0.0, unit="m²",
                                   doc="manipulation A_t = σ̃²_M")
    bias_at: float = param(BIAS_AT, gt=0.0, unit="m", doc="bias A_t = B̃ per axis")


@register
class ThresholdSweep(SecurityStudy, id="threshold-sweep", config_class=ThresholdSweepConfig):
    """fig:ERRinopt_ep: mean error vs ε^t under manipulation and bias, p_a = 0.14 (quick:
    the same curve, coarser)."""

    def cells(self, config) -> list[dict]:
        return block_cells(config.blocks)

    def run_cell(self, cell: dict, rng, config) -> list[Row]:
        attacks = sweep_attacks(config.attack.rate, config.manipulation_at, config.bias_at,
                                config.attack)
        return tad_sweep_rows(config, config.p_a, attacks, cell["block"], rng)

    def summarize(self, rows: list[Row], config) -> dict:

        red = reduce_means(rows, keys=("attack", "detector", "threshold"))
        ths = sorted({r["threshold"] for r in rows
                      if r.get("kind") == "mean" and r["detector"] == "tad"})
        out = {"optimal_threshold": {}, "error_m": {}, "P_d": {}, "P_f": {},
               "optimal_threshold_fit": {}}
        for mode in ("bias", "manipulation"):
            e = {f"{t:.2f}": red[(mode, "tad", t)]["error_m"] for t in ths}
            out["error_m"][mode] = e
            out["P_d"][mode] = {f"{t:.2f}": red[(mode, "tad", t)]["P_d"]
                                for t in ths}
            out["P_f"][mode] = {f"{t:.2f}": red[(mode, "tad", t)]["P_f"]
                                for t in ths}
            th = np.array(ths)
            ev = np.array(list(e.values()))
            i = int(np.argmin(ev))
            out["optimal_threshold"][mode] = float(th[i])
            # smoother location: vertex of a parabola through the 7 points around the minimum
            lo, hi = max(0, i - 3), min(len(th), i + 4)
            c = np.polyfit(th[lo:hi], ev[lo:hi], 2)
            v = -c[1] / (2 * c[0]) if c[0] > 0 else th[i]
            out["optimal_threshold_fit"][mode] = float(np.clip(v, th[0], th[-1]))
        out["baseline_error_m"] = {
            "no_attack": red[("no_attack", "none", None)]["error_m"],
            "no_tad_bias": red[("bias", "none", None)]["error_m"],
            "no_tad_manipulation": red[("manipulation", "none", None)]["error_m"]}
        out["no_attack_tad_error_m"] = {f"{t:.2f}": red[("no_attack", "tad", t)]
                                        ["error_m"] for t in ths}
        out["falsified_share"] = {m: red[(m, "none", None)]["p_a"]
                                  for m in ("bias", "manipulation")}
        out["runs"] = red[("no_attack", "none", None)]["runs"]
        out["a_t"] = {"manipulation": config.manipulation_at, "bias": config.bias_at}
        out["p_a"] = config.p_a
        return out

    def plot(self, rows: list[Row], summary: dict, out_dir: Path) -> list[Path]:
        from .. import paper, style

        lo, hi = paper.value("fig:ERRinopt_ep.optimal_threshold").value
        fig, axes = style.subplots(1, 2, figsize=(11, 4.2))
        base = summary["baseline_error_m"]
        a_t = summary.get("a_t", {"manipulation": MANIPULATION_AT, "bias": BIAS_AT})
        for ax, mode, at in ((axes[0], "manipulation", f"A_t = {a_t['manipulation']:g}"),
                             (axes[1], "bias", f"A_t = {a_t['bias']:g}")):
            e = summary["error_m"][mode]
            th = [float(k) for k in e]
            ax.plot(th, list(e.values()), label="TAD", **style.series(1))
            ax.axhline(base["no_attack"], color="0.5", ls="--",
                       label=f"no attack ({base['no_attack']:.2f} m)")
            nt = base[f"no_tad_{mode}"]
            ax.axhline(nt, color="k", ls="-.", label=f"no TAD ({nt:.2f} m)")
            opt = summary["optimal_threshold"][mode]
            ax.axvline(opt, color=style.COLORS[1], lw=2, alpha=0.6,
                       label=f"our optimum ε^t = {opt:.2f}")
            ax.axvspan(lo, hi, facecolor="none", edgecolor="0.45", hatch="///", lw=0.8,
                       label=f"paper's optimum range [{lo:g}, {hi:g}] (fig:ERRinopt_ep)")
            finish_axes(ax, "confidence threshold ε^t (probability)",
                        "mean localization error (m)",
                        f"{mode}, {at}, p_a = {summary.get('p_a', P_A)}")
        return save_figure(fig, out_dir, "threshold_sweep")
