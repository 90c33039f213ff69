"""``tad-sensitivity``: TAD's detection and false-alarm rates against ε^t (``fig:sensi_test``).

Sec. VII: ε^t from 0.80 to 0.98, p_a ∈ {0.14, 0.28}, A_t ∈ {200, 800}; "as ε decreases,
TAD becomes more sensitive to attacks, though this comes at the cost of a drastically
increased false alarm rate"; ∂P_d/∂p_a < 0, ∂P_d/∂A_t > 0; "P_f exhibits strong dependency
on p_a while under bias attacks but remaining independent of A_t".

Readings (docs/repro/security.md):

* p_a = (malicious share) x r_a: 20 or 40 of the 100 anchors malicious at r_a = 0.7 give
  p_a = 0.14 and 0.28 (global random strategy).
* manipulation: A_t = σ̃²_M (m²), as in ``fig:ERRinopt_ep`` (A_t = 800).
* bias: A_t = 200 or 800 cannot be a bias in metres in a 300 m map; ``fig:ERRinopt_ep``
  pairs manipulation A_t = 800 with bias A_t = 8, so we map A_t to the bias by
  B̃ = A_t x ``BIAS_PER_AT`` = A_t / 100 m per axis: 2 m and 8 m.

P_d and P_f are counted per (link, time step) over all runs of the batch, TAD in the loop
(the estimate it detects with depends on its own weights).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from ..attacks import TAB_SETUP2, AttackConfig
from ..config import param
from ._plot import save_figure
from .attack_effectiveness import attack_config
from .base import Row, SecurityStudy, block_cells
from .catalog import register
from .threshold_sweep import TadSweepConfig, tad_sweep_rows

THRESHOLDS = tuple(round(0.80 + 0.02 * i, 2) for i in range(10))
P_AS = (0.14, 0.28)
ATTACK_PARAMS = (200.0, 800.0)
RATE = 0.7
#: bias B̃ (m, per axis) per unit of the attack parameter A_t
BIAS_PER_AT = 0.01


def sensitivity_attacks(rate: float = RATE, *, attack_params=ATTACK_PARAMS,
                        bias_per_at: float = BIAS_PER_AT,
                        base: AttackConfig | None = None) -> dict:
    """The attack rows: ``base``'s (``tab:setup2``'s) parameters with the swept A_t."""
    base = TAB_SETUP2 if base is None else base
    out = {"no_attack": replace(base, mode="none")}
    for a in attack_params:
        out[_attack_name("manipulation", a)] = attack_config("manipulation", a, rate=rate,
                                                             base=base)
        out[_attack_name("bias", a)] = attack_config("bias", a * bias_per_at, rate=rate,
                                                     base=base)
    return out


def _attack_name(mode: str, a_t: float) -> str:
    """The simulation's row name of ``mode`` at A_t (internal: the rows carry the settings as
    ``attack=mode``, ``a_t=A_t``, see :func:`sensitivity_attack_tags`)."""
    return f"{mode}_{float(a_t):.6g}"


def sensitivity_attack_tags(attack_params=ATTACK_PARAMS) -> dict:
    """The row columns of each attack row of :func:`sensitivity_attacks`: attack and a_t."""
    return {_attack_name(m, a): {"attack": m, "a_t": float(a)}
            for a in attack_params for m in ("manipulation", "bias")}


@dataclass(frozen=True)
class TADSensitivityConfig(TadSweepConfig):
    """Settings of ``tad-sensitivity`` (``fig:sensi_test``)."""

    p_a: tuple[float, ...] = param(P_AS, gt=0.0, le=1.0, doc="falsified-link rates p_a")
    attack_params: tuple[float, ...] = param(ATTACK_PARAMS, gt=0.0,
                                             doc="attack parameters A_t")
    bias_per_at: float = param(BIAS_PER_AT, gt=0.0, unit="m", reading=True,
                               doc="bias B̃ per axis per unit of A_t (A_t = 200, 800 "
                                   "cannot be metres in a 300 m map)")
    thresholds: tuple[float, ...] = param(THRESHOLDS, ge=0.0, le=1.0,
                                          doc="thresholds ε^t swept")
    blocks: int = param(2, ge=1, doc="blocks (cells) per p_a")


@register
class TADSensitivity(SecurityStudy, id="tad-sensitivity", config_class=TADSensitivityConfig):
    """fig:sensi_test: P_d and P_f of TAD vs ε^t for two p_a and two A_t (quick: the same
    curves, coarser)."""

    def cells(self, config) -> list[dict]:
        return block_cells(config.blocks, p_a=config.p_a)

    def run_cell(self, cell: dict, rng, config) -> list[Row]:
        attacks = sensitivity_attacks(config.attack.rate, attack_params=config.attack_params,
                                      bias_per_at=config.bias_per_at, base=config.attack)
        return tad_sweep_rows(config, cell["p_a"], attacks, cell["block"], rng,
                              no_detection=False, p_a=float(cell["p_a"]),
                              attack_tags=sensitivity_attack_tags(config.attack_params))

    def summarize(self, rows: list[Row], config) -> dict:
        from ..sim.security import reduce_means

        P_AS, ATTACK_PARAMS = config.p_a, config.attack_params

        red = reduce_means(rows, keys=("p_a", "attack", "a_t", "detector", "threshold"))
        ths = sorted({r["threshold"] for r in rows if r.get("kind") == "mean"})
        out: dict = {"P_d": {}, "P_f": {}, "error_m": {}, "falsified_share": {}}
        for mode in ("manipulation", "bias"):
            for q in ("P_d", "P_f", "error_m"):
                out[q][mode] = {}
            out["falsified_share"][mode] = {}
            for p in P_AS:
                pk = f"{p:.2f}"
                for q in ("P_d", "P_f", "error_m"):
                    out[q][mode][pk] = {}
                for a in ATTACK_PARAMS:
                    ak = f"{a:g}"
                    for q in ("P_d", "P_f", "error_m"):
                        out[q][mode][pk][ak] = {
                            f"{t:.2f}": red[(p, mode, a, "tad", t)][q]
                            for t in ths}
                    out["falsified_share"][mode].setdefault(pk, {})[ak] = \
                        red[(p, mode, a, "tad", ths[0])]["p_a"]
        out["P_f_no_attack"] = {f"{p:.2f}": {f"{t:.2f}": red[(p, "no_attack", None, "tad", t)]
                                              ["P_f"] for t in ths} for p in P_AS}
        out["bias_m_per_attack_parameter"] = config.bias_per_at
        out["runs"] = red[(P_AS[0], "no_attack", None, "tad", ths[0])]["runs"]
        return out

    def plot(self, rows: list[Row], summary: dict, out_dir: Path) -> list[Path]:
        from .. import style

        fig, axes = style.subplots(2, 2, figsize=(11, 7.5), sharex=True)
        panels = (("P_d", "bias", "(a) detection rate, bias"),
                  ("P_d", "manipulation", "(b) detection rate, manipulation"),
                  ("P_f", "bias", "(c) false-alarm rate, bias"),
                  ("P_f", "manipulation", "(d) false-alarm rate, manipulation"))
        for ax, (q, mode, title) in zip(axes.ravel(), panels):
            i = 0
            for pk, byat in summary[q][mode].items():
                for ak, curve in byat.items():
                    th = [float(k) for k in curve]
                    per_at = summary.get("bias_m_per_attack_parameter", BIAS_PER_AT)
                    lab = (f"p_a={pk}, A_t={ak}" + (f" (B̃={float(ak) * per_at:g} m)"
                                                    if mode == "bias" else ""))
                    ax.plot(th, list(curve.values()), ms=3, label=lab, **style.series(i + 1))
                    i += 1
            if q == "P_f":
                for pk, curve in summary["P_f_no_attack"].items():
                    ax.plot([float(k) for k in curve], list(curve.values()), color="0.5",
                            lw=1, ls=":", marker="none",
                            label="no attack" if pk == "0.14" else None)
            ax.set_title(title)
            ax.set_ylabel(("detection rate P_d" if q == "P_d" else "false-alarm rate P_f")
                          + " (share)")
            ax.legend(fontsize=7)
        for ax in axes[1]:
            ax.set_xlabel("confidence threshold ε^t (probability)")
        return save_figure(fig, out_dir, "tad_sensitivity")
