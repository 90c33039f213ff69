"""``attack-effectiveness``: E and E_d against the attack parameter (``fig:attkeffi``).

Sec. VII: "we evaluate E_d with varying attack parameters, results are obtained from 2000
Monte Carlo iterations … attack performance consistently converges to a threshold under
anomaly detection as the attack parameters increase". The paper gives neither p_a nor the
grid of A_t; we use the sensitivity test's p_a = 0.14 (20 of 100 anchors malicious at
r_a = 0.7) and a doubling grid of A_t (the position bias B̃ per axis, the manipulation index
σ̃²_M).

What is simulated: the ``tab:setup2`` security scenario (:mod:`trustloc.sim.security`:
100 anchors, MAGD, random strategy) for each A_t, with no detection ("E") and with TAD
("E_d"). A Monte-Carlo iteration is one independent run of ``duration_s`` (5 s = 50 steps
by default instead of T = 15 s, to fit 2000 runs into the run-time budget; the parameter
restores 15 s). Every A_t row of one run shares the same world (common random numbers), so
E(A_t) = mean over runs of [mean error of the run under A_t − mean error of the same run
without attack, same localizer] (``effectiveness_reference="same_localizer"``; the other
reading, the no-attack error without detection for both curves, is reported as
``error_m`` — absolute errors — too), with standard errors from the paired per-run
differences. TAD's detection rate P_d and false-alarm rate P_f at each A_t come from the
ground-truth flags.

This module also holds the helpers the other attack-analysis experiments share.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..config import param
from ..detectors.metrics import ConfusionCounts, effectiveness_per_run
from ..errors import ConfigError
from ..sim.security import SecurityScenario, simulate_security
from ._configs import AttackStudyConfig
from ._plot import save_figure
from .base import Row, SecurityStudy, run_blocks
from .catalog import register

#: run-time budget readings shared by the attack-analysis experiments
DEFAULT_DURATION_S = 5.0


def malicious_count(p_a: float, rate: float, n_anchors: int) -> int:
    """Malicious anchors giving the falsified-link rate ``p_a = share x r_a``."""
    n = round(p_a / rate * n_anchors)
    if not 0 <= n <= n_anchors:
        raise ConfigError(f"The 'p_a' value {p_a} needs {n} malicious of {n_anchors} anchors "
                          f"at attack rate {rate}; it must be <= {rate}.")
    return n


def attack_config(mode: str, a_t: float, *, strategy: str = "random", rate: float = 0.7,
                  base=None):
    """AttackConfig of ``mode`` with attack parameter ``a_t`` (0 or mode "none": no attack).

    ``a_t`` is σ̃²_J (jamming), B̃ per axis (bias) or σ̃²_M (manipulation); the other
    parameters come from ``base`` (default :data:`trustloc.attacks.TAB_SETUP2`).
    """

    from ..attacks import TAB_SETUP2

    base = TAB_SETUP2 if base is None else base
    if mode == "none" or a_t == 0:
        return replace(base, mode="none", strategy=strategy, rate=rate)
    key = {"jamming": "sigma_j2", "bias": "bias_m", "manipulation": "sigma_m2"}[mode]
    return replace(base, mode=mode, strategy=strategy, rate=rate, **{key: float(a_t)})


def detector_factory(name: str):
    """A zero-argument factory building a fresh detector ``name`` (the registry's names)."""
    from ..detectors.factory import make_detector

    return lambda: make_detector(name)


def run_security_rows(scn, attacks: dict, detectors: list[str], n_runs: int, rng,
                      world=None, factories=None, *, evaluated: bool = False):
    """Simulate the attack rows x detector columns; per-run mean errors and flag counts.

    Returns
    -------
    err : dict detector -> (R, B) mean error over the steps of each run (m)
    rmse : dict detector -> (R, B) root-mean-square error over the steps of each run (m)
    counts : dict detector -> ConfusionCounts of (R,) arrays, summed over runs, steps and
        links
    share : (R,) realised falsified-link share
    counts_evaluated : dict detector -> ConfusionCounts of (R,) arrays over the steps
        t >= 1 only (those a detector holding a previous estimate can evaluate); returned
        only with ``evaluated=True``
    """

    factories = factories or {}
    res = simulate_security(scn, attacks,
                            {d: factories.get(d) or detector_factory(d) for d in detectors},
                            n_runs, rng, world=world)
    err = {d: np.nanmean(res.error_m[d], axis=-1) for d in detectors}
    rmse = {d: np.sqrt(np.nanmean(res.error_m[d] ** 2, axis=-1)) for d in detectors}
    counts = {d: res.counts[d].total(axis=1) for d in detectors}
    if evaluated:
        ev = {d: res.counts[d][:, 1:].total(axis=1) for d in detectors}
        return err, rmse, counts, res.falsified_share, ev
    return err, rmse, counts, res.falsified_share


def mean_se(n, s, s2):
    """Mean and standard error of the mean of ``n`` values from their sum ``s`` and sum of
    squares ``s2`` (sample variance with n − 1; NaN for n = 0)."""
    if n == 0:
        return float("nan"), float("nan")
    m = s / n
    var = max(s2 / n - m * m, 0.0) * n / max(n - 1, 1)
    return float(m), float(np.sqrt(var / n))


def pooled_mean_se(rows, key_sum, key_sq, key_n="n_runs"):
    """Mean and standard error from per-block sums ``Σx``, ``Σx²`` and counts."""
    return mean_se(sum(r[key_n] for r in rows), sum(r[key_sum] for r in rows),
                   sum(r[key_sq] for r in rows))


@dataclass(frozen=True)
class EffectivenessConfig(AttackStudyConfig):
    """Parameters of ``attack-effectiveness`` (``fig:attkeffi``; values not in the paper
    are marked).

    Of the shared ``attack``, the mode, strategy, rate and swept parameter are set per row;
    of the ``detectors``, TAD is compared with none.
    """

    p_a: float = param(0.14, ge=0.0, le=1.0, doc="falsified-link rate p_a (the default: the "
                                                  "sensitivity test's value)")
    rate: float = param(0.7, ge=0.0, le=1.0, doc="attack rate r_a (tab:setup2)")
    bias_grid_m: tuple[float, ...] = param((2.0, 4.0, 8.0, 16.0, 32.0, 64.0), gt=0.0,
                                           unit="m", doc="B̃ per axis, doubling grid (not given)")
    manipulation_grid_m2: tuple[float, ...] = param(
        (25.0, 100.0, 400.0, 1600.0, 6400.0, 25600.0), gt=0.0, unit="m²",
        doc="σ̃²_M, quadrupling grid (not given)")
    n_runs: int = param(2000, ge=1, doc="Monte-Carlo runs (Sec. VII)")
    block_runs: int = param(250, ge=1, doc="runs per cell")
    duration_s: float = param(DEFAULT_DURATION_S, gt=0.0, unit="s",
                              doc="run length (tab:setup2's T is 15 s)")
    scenario: SecurityScenario = param(default_factory=SecurityScenario,
                                       doc="the world (tab:setup2; duration and n_malicious "
                                           "set from duration_s and p_a)")


def scenario_for(p_a: float, rate: float, duration_s: float, *, base=None, **kw):
    """The ``tab:setup2`` scenario (or ``base``) with the malicious count giving ``p_a``."""
    base = (SecurityScenario(duration_s=duration_s, **kw) if base is None
            else replace(base, duration_s=duration_s, **kw))
    return replace(base, n_malicious=malicious_count(p_a, rate, base.n_anchors))


def effectiveness_rows(mode, grid, cfg_p_a, rate, strategy, duration_s, n_runs, rng,
                       detectors=("none", "tad"), extra=None, *, scenario=None,
                       base_attack=None, factories=None, run_offset=0):
    """Rows of E / E_d for one mode over ``grid`` (the A_t = 0 row is added) on one world.

    Each row: mode, a_t, detector, n_runs (runs kept), n_dropped_runs (runs without any
    finite estimate, dropped from every row), err_sum, err_sq_sum (per-run mean errors),
    diff_sum, diff_sq_sum (paired per-run differences to A_t = 0), tp, fn, fp, tn, share;
    ``kind`` is ``"mean"`` (the block's sums) or ``"run"`` (one kept run: the same columns
    for it alone, without the confusion counts, and its index ``run`` = ``run_offset`` + its
    place in the block, shared by every A_t and detector: common random numbers).
    """
    scn = scenario_for(cfg_p_a, rate, duration_s, base=scenario)
    values = [0.0] + [float(v) for v in grid]
    attacks = {f"{v:g}": attack_config(mode, v, strategy=strategy, rate=rate, base=base_attack)
               for v in values}
    err, _, counts, share, ev = run_security_rows(scn, attacks, list(detectors), n_runs, rng,
                                                  factories=factories, evaluated=True)
    # a run without any finite estimate (e.g. a target that never has 4 anchors in range)
    # is dropped from every row and detector of the block, keeping the differences paired
    valid = np.all([np.all(np.isfinite(err[d]), axis=0) for d in detectors], axis=0)
    out = []
    for d in detectors:
        e = err[d][:, valid]
        diff = effectiveness_per_run(e, e[0])
        for i, v in enumerate(values):
            row = {"kind": "mean", "mode": mode, "a_t": v, "detector": d,
                   "n_runs": int(e.shape[1]),
                   "n_dropped_runs": int(np.count_nonzero(~valid)),
                   "err_sum": float(np.sum(e[i])), "err_sq_sum": float(np.sum(e[i] ** 2)),
                   "diff_sum": float(np.sum(diff[i])),
                   "diff_sq_sum": float(np.sum(diff[i] ** 2)),
                   **counts[d][i].as_row(), **ev[d][i].as_row("eval_"),
                   "share": float(share[i])}
            if extra:
                row.update(extra)
            out.append(row)
            # one row per kept run: the same index for every A_t and detector (one world);
            # the confusion counts are kept per block only
            offset = int(run_offset)
            for jj, j in enumerate(np.flatnonzero(valid)):
                run = {"kind": "run", "mode": mode, "a_t": v, "detector": d, "run": offset + int(j),
                       "n_runs": 1, "n_dropped_runs": 0, "err_sum": float(e[i, jj]),
                       "err_sq_sum": float(e[i, jj] ** 2), "diff_sum": float(diff[i, jj]),
                       "diff_sq_sum": float(diff[i, jj] ** 2), "share": float(share[i])}
                out.append({**run, **(extra or {})})
    return out


def curve_summary(rows, mode, detector):
    """a_t list, mean error, E (paired) with SE, P_d, P_f for one mode and detector."""
    sel = [r for r in rows if r["mode"] == mode and r["detector"] == detector
           and r.get("kind", "mean") == "mean"]
    values = sorted({r["a_t"] for r in sel})
    out = {"a_t": values, "error_m": [], "effectiveness_m": [], "effectiveness_se_m": [],
           "p_d": [], "p_f": [], "p_d_evaluated": []}
    for v in values:
        rr = [r for r in sel if r["a_t"] == v]
        m, _ = pooled_mean_se(rr, "err_sum", "err_sq_sum")
        e, se = pooled_mean_se(rr, "diff_sum", "diff_sq_sum")
        p_d, p_f = ConfusionCounts.sum_rows(rr).rates()
        out["error_m"].append(m)
        out["effectiveness_m"].append(e)
        out["effectiveness_se_m"].append(se)
        out["p_d"].append(p_d)
        out["p_f"].append(p_f)
        ev = (ConfusionCounts.sum_rows(rr, prefix="eval_") if all("eval_tp" in r for r in rr)
              else None)
        out["p_d_evaluated"].append(ev.rates()[0] if ev is not None else float("nan"))
    return out


@register
class AttackEffectiveness(SecurityStudy, id="attack-effectiveness",
                          config_class=EffectivenessConfig):
    """E (no detection) and E_d (TAD) against the attack parameter, bias and manipulation."""

    def cells(self, config) -> list[dict]:
        blocks = run_blocks(config.n_runs, config.block_runs)
        return [{"mode": mode, "block": b, "n_runs": nb}
                for mode in ("bias", "manipulation") for b, nb in enumerate(blocks)]

    def run_cell(self, cell: dict, rng, config) -> list[Row]:
        c = config
        grid = c.bias_grid_m if cell["mode"] == "bias" else c.manipulation_grid_m2
        return effectiveness_rows(cell["mode"], grid, c.p_a, c.rate, c.strategy,
                                  c.duration_s, int(cell["n_runs"]), rng,
                                  extra={"block": cell["block"]}, scenario=c.scenario,
                                  base_attack=c.attack,
                                  factories={"tad": c.detectors.factory("tad")},
                                  run_offset=int(cell["block"]) * int(c.block_runs))

    def summarize(self, rows: list[Row], config) -> dict:
        c = config
        rows = [r for r in rows if r.get("kind", "mean") == "mean"]
        out: dict = {"p_a": c.p_a, "strategy": c.strategy, "duration_s": c.duration_s,
                     "n_runs": int(sum(r["n_runs"] for r in rows
                                       if r["mode"] == "bias" and r["detector"] == "none"
                                       and r["a_t"] == 0.0)),
                     "effectiveness_reference": "same_localizer",
                     "n_dropped_runs": int(sum(r.get("n_dropped_runs", 0) for r in rows
                                               if r["mode"] == "bias"
                                               and r["detector"] == "none"
                                               and r["a_t"] == 0.0)
                                           + sum(r.get("n_dropped_runs", 0) for r in rows
                                                 if r["mode"] == "manipulation"
                                                 and r["detector"] == "none"
                                                 and r["a_t"] == 0.0))}
        for mode in ("bias", "manipulation"):
            no_ad = curve_summary(rows, mode, "none")
            tad = curve_summary(rows, mode, "tad")
            e_d = np.asarray(tad["effectiveness_m"])
            e = np.asarray(no_ad["effectiveness_m"])
            # convergence: relative growth of E_d over the last grid step of A_t (vs E's)
            last = (e_d[-1] - e_d[-2]) / max(abs(e_d[-2]), 1e-12)
            last_e = (e[-1] - e[-2]) / max(abs(e[-2]), 1e-12)
            out[mode] = {
                "a_t": tad["a_t"],
                "e_no_detection_m": no_ad["effectiveness_m"],
                "e_no_detection_se_m": no_ad["effectiveness_se_m"],
                "e_d_tad_m": tad["effectiveness_m"],
                "e_d_tad_se_m": tad["effectiveness_se_m"],
                "error_no_detection_m": no_ad["error_m"],
                "error_tad_m": tad["error_m"],
                "p_d_tad": tad["p_d"], "p_f_tad": tad["p_f"],
                # P_d over the attacked steps TAD evaluates (t >= 1: at t = 0 no previous
                # estimate exists), and the paper's model E_d = E (1 − P_d)
                # (eq:atkeffectivesness1) from the measured E and that P_d
                "p_d_tad_evaluated": tad["p_d_evaluated"],
                "e_d_model_m": [float(a * (1.0 - b)) if np.isfinite(b) else float("nan")
                                for a, b in zip(no_ad["effectiveness_m"],
                                                tad["p_d_evaluated"])],
                "e_d_relative_growth_last_step": float(last),
                "e_relative_growth_last_step": float(last_e),
                "e_d_converging": bool(last < 0.1),
                # growth of E_d per grid step (A_t doubles/quadruples): a plateau where it
                # is smallest, a breakthrough where it takes off again
                "e_d_relative_growth_per_step": [
                    float((e_d[i + 1] - e_d[i]) / max(abs(e_d[i]), 1e-12))
                    for i in range(1, len(e_d) - 1)],
                "e_relative_growth_per_step": [
                    float((e[i + 1] - e[i]) / max(abs(e[i]), 1e-12))
                    for i in range(1, len(e) - 1)],
                "e_d_below_e_at_max": bool(e_d[-1] < e[-1]),
            }
        return out

    def plot(self, rows: list[Row], summary: dict, out_dir: Path) -> list[Path]:
        from .. import style

        fig, axes = style.subplots(1, 2, figsize=(10, 4))
        labels = {"bias": "bias B̃ per axis (m)", "manipulation": "manipulation index σ̃²_M (m²)"}
        for ax, mode in zip(axes, ("bias", "manipulation")):
            s = summary[mode]
            x = np.asarray(s["a_t"][1:])
            for i, (key, lab) in enumerate((("e_no_detection", "no AD (E)"),
                                            ("e_d_tad", "TAD (E_d)"))):
                y = np.asarray(s[f"{key}_m"][1:])
                se = np.asarray(s[f"{key}_se_m"][1:])
                ax.errorbar(x, y, yerr=2 * se, label=f"{lab} ± 2 SE", **style.series(i + 1))
            if "e_d_model_m" in s:
                ax.plot(x, s["e_d_model_m"][1:], color="0.35", ls="--", lw=1.2, marker="none",
                        label="paper's model E (1 − P_d)")
            ax.set_xscale("log")
            ax.set_xticks(x)
            ax.set_xticklabels([f"{v:g}" for v in x])
            ax.minorticks_off()
            ax.set_xlabel(labels[mode])
            ax.set_ylabel("attack effectiveness (m)")
            ax2 = ax.twinx()
            ax2.plot(x, s["p_d_tad"][1:], label="TAD P_d (right axis)", lw=1, **style.series(3))
            ax2.set_ylim(0, 1)
            ax2.set_ylabel("TAD detection rate P_d (share)")
            ax2.grid(False)
            ax.set_title(f"{mode}, p_a = {summary['p_a']}, {summary['n_runs']} runs")
            h1, l1 = ax.get_legend_handles_labels()
            h2, l2 = ax2.get_legend_handles_labels()
            ax.legend(h1 + h2, l1 + l2, loc="upper left")
        return save_figure(fig, out_dir, "attack_effectiveness")
