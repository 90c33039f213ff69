"""``optimal-attack``: the attacker's optimum under TAD, and an attack on RP (beyond the paper).

Optimal attack parameter. Sec. VI-D derives that an attacker with a fixed budget p_a
maximises E_d = E (1 − P_d) where P_d = 1/2, and Sec. VII says the optimum could not be
searched "due to computational constraints". Here, for bias and manipulation at
p_a ∈ {0.14, 0.28} (random strategy, ``tab:setup2`` scenario, MAGD + TAD), one cell per
(mode, p_a) evaluates E_d on a coarse geometric grid of A_t, then on a finer geometric grid
around the best coarse point (local refinement), all on one world (common random numbers:
every A_t sees the same swarm, noise and target flight), so the curve is smooth and the
differences between A_t values are precise. E_d(A_t) is the mean over runs of the paired
per-run difference of the run's mean error under attack and without attack (same TAD
localizer), with its standard error; the location of the maximum gets a bootstrap standard
error (runs resampled). Reported beside it: TAD's P_d at the optimum (the paper's claim:
1/2), the A_t where P_d crosses 1/2 and E_d there, and whether the maximum lies at the edge
of the searched domain (then E_d still grows: no interior optimum within the domain).

The domain is bounded on purpose: B̃ ≤ 64 m per axis and σ̃²_M ≤ 25 600 m² put falsified
positions far beyond the 50 m broadcast range, where the paper notes attacks "are easily
identifiable and can be countered by simply discarding the aberrant data".

Attack on RP. The paper's future work: colluders that attack a victim *and* upload
falsified reputations. With the stalking scenario of ``tab:performTP`` (30 % malicious,
bias mode, 10 uploaders), ``k`` of the uploaders are malicious attackers that upload
inverted reputations (honest anchors 0, colluders 1; ``reputation_lie="invert"``), for
k = 0, 3, 6, 9. Measured per k: the victim's mean error with TAD alone, TAD + RP with honest
uploads, and TAD + RP with the k falsified uploads — what RP loses to the lie
(``rp_loss_vs_honest_m``) and whether it still beats TAD alone (``rp_gain_over_tad_m``).

Per-run rows (``kind = "run"``, index ``run``: the run's place in the batch of its world).

* Search: one row per (mode, p_a, A_t, run) with the columns of the ``curve`` row for that
  run alone: its E_d and E (the run's paired differences), its confusion counts ``tp``,
  ``fn``, ``fp``, ``tn`` over every step with their P_d and P_f, and TAD's error without
  attack. Every A_t of a (mode, p_a), coarse or fine, is evaluated on the same world, so
  the index pairs them (common random numbers). A run the search drops (no finite estimate
  somewhere) is kept with ``n_runs = 0`` and NaN errors: the curve's E_d (with its SE)
  and E follow from the rows with ``n_runs = 1``, its P_d and P_f from the pooled counts
  of every row. The counts over the steps TAD evaluates (``p_d_evaluated``, and the model
  ``e_d_model_m`` built from them) are pooled only, not kept per run.
* Attack on RP: one row per (number of liars, stalking run) with the columns of the ``rp``
  row for that run (``n_runs = 1``, or 0 with NaN errors for a dropped run): every
  configuration's error and the paired differences' sums, the same world for every
  configuration of the row.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..config import param
from ..detectors.metrics import ConfusionCounts, effectiveness_per_run
from ..sim.security import (
    SecurityScenario,
    StalkingScenario,
    make_world,
    simulate_security,
    simulate_stalking,
)
from ._configs import AttackStudyConfig
from ._plot import finish_axes, save_figure
from .attack_effectiveness import (
    DEFAULT_DURATION_S,
    attack_config,
    mean_se,
    scenario_for,
)
from .base import Row, SecurityStudy
from .catalog import register


@dataclass(frozen=True)
class OptimalAttackConfig(AttackStudyConfig):
    """Parameters of ``optimal-attack`` (none are given by the paper)."""

    p_a_values: tuple[float, ...] = param((0.14, 0.28), ge=0.0, le=1.0,
                                          doc="falsified-link rates p_a (the default: the "
                                              "sensitivity test's values)")
    rate: float = param(0.7, ge=0.0, le=1.0, doc="attack rate r_a")
    bias_domain_m: tuple[float, ...] = param((0.5, 64.0), gt=0.0, length=2, unit="m",
                                             doc="(low, high) of the searched A_t = B̃")
    manipulation_domain_m2: tuple[float, ...] = param(
        (10.0, 25600.0), gt=0.0, length=2, unit="m²",
        doc="(low, high) of the searched A_t = σ̃²_M")
    n_coarse: int = param(10, ge=2, doc="coarse geometric grid points")
    n_fine: int = param(6, ge=0, doc="refinement points between the best coarse neighbours")
    n_runs: int = param(300, ge=1, doc="runs per (mode, p_a)")
    duration_s: float = param(DEFAULT_DURATION_S, gt=0.0, unit="s", doc="run length")
    n_bootstrap: int = param(400, ge=1, doc="bootstrap resamples for the standard error "
                                                 "of the optimum's location")
    rp_lying_uploaders: tuple[int, ...] = param((0, 3, 6, 9), ge=0,
                                                doc="numbers of falsifying uploaders (of 10)")
    rp_runs: int = param(50, ge=1, doc="stalking runs per number of liars")
    rp_steps: int = param(100, ge=1, doc="stalking time steps (tab:performTP)")
    scenario: SecurityScenario = param(default_factory=SecurityScenario,
                                       doc="the world of the search (tab:setup2); its duration "
                                           "and n_malicious are set from duration_s and p_a")
    stalking: StalkingScenario = param(default_factory=StalkingScenario,
                                       doc="the stalking scenario of the attack on RP")


def refine_grid(coarse, best: int, n_fine: int):
    """Geometric points strictly between the neighbours of ``coarse[best]`` (not in coarse)."""
    lo = coarse[max(best - 1, 0)]
    hi = coarse[min(best + 1, len(coarse) - 1)]
    pts = np.geomspace(lo, hi, n_fine + 2)[1:-1]
    return [float(v) for v in pts if not np.any(np.isclose(v, coarse))]


def bootstrap_argmax(diff, values, n_boot: int, rng):
    """Standard deviation of ``values[argmax(mean over resampled runs)]``.

    ``diff`` (n_values, n_runs) per-run effectiveness; returned in the units of ``values``
    and of log(values) (the grid is geometric).
    """
    n = diff.shape[1]
    idx = rng.integers(0, n, (n_boot, n))
    means = diff[:, idx].mean(-1)                          # (n_values, n_boot)
    am = np.asarray(values)[np.argmax(means, axis=0)]
    return float(np.std(am)), float(np.std(np.log(am)))


def search_optimum(mode: str, p_a: float, cfg: OptimalAttackConfig, n_runs: int, rng):
    """Coarse grid + local refinement of E_d(A_t) under TAD on one world.

    Returns a list of rows: one per A_t (kind "curve") with the per-run mean and SE of E_d,
    P_d, P_f, plus one row (kind "optimum").
    """

    scn = scenario_for(p_a, cfg.rate, cfg.duration_s, base=cfg.scenario)
    world_rng, rng_coarse, rng_fine, rng_boot = rng.spawn(4)
    world = make_world(scn, n_runs, world_rng)
    dom = cfg.bias_domain_m if mode == "bias" else cfg.manipulation_domain_m2
    coarse = [float(v) for v in np.geomspace(dom[0], dom[1], cfg.n_coarse)]

    def evaluate(values, r):
        attacks = {"0": attack_config("none", 0.0, rate=cfg.rate, base=cfg.attack)}
        for v in values:
            attacks[f"{v:.6g}"] = attack_config(mode, v, strategy=cfg.strategy, rate=cfg.rate,
                                                base=cfg.attack)
        res = simulate_security(scn, attacks, {"tad": cfg.detectors.factory("tad"),
                                               "none": cfg.detectors.factory("none")},
                                n_runs, r, world=world)
        e = np.nanmean(res.error_m["tad"], axis=-1)                  # (R, B)
        e0 = np.nanmean(res.error_m["none"], axis=-1)
        # counts over every step, and over the steps TAD can evaluate (t >= 1)
        cnt = res.counts["tad"]
        return (effectiveness_per_run(e[1:], e[0]), cnt.total(axis=1)[1:], e[0],
                effectiveness_per_run(e0[1:], e0[0]), cnt[:, 1:].total(axis=1)[1:],
                res.run_counts["tad"][1:])

    d_c, c_c, base, en_c, ce_c, rc_c = evaluate(coarse, rng_coarse)
    # runs without any finite estimate are dropped (from the coarse and the fine grid)
    valid = np.all(np.isfinite(d_c), axis=0) & np.isfinite(base)
    best = int(np.argmax(d_c[:, valid].mean(-1)))
    fine = refine_grid(coarse, best, cfg.n_fine)
    d_f, c_f, _, en_f, ce_f, rc_f = evaluate(fine, rng_fine) if fine else (
        np.zeros((0, n_runs)), ConfusionCounts.zeros((0,)), None, np.zeros((0, n_runs)),
        ConfusionCounts.zeros((0,)), ConfusionCounts.zeros((0, n_runs)))
    values = np.array(coarse + fine)
    valid &= np.all(np.isfinite(d_f), axis=0)
    # every run of the world, before the invalid ones are dropped (the kind = "run" rows)
    diff_all = np.concatenate([d_c, d_f])
    e_none_all = np.concatenate([en_c, en_f])
    run_counts = ConfusionCounts.concat([rc_c, rc_f])
    base_all = base
    diff = np.concatenate([d_c, d_f])[:, valid]
    e_none = np.concatenate([en_c, en_f])[:, valid]
    base = base[valid]
    n_runs = int(np.count_nonzero(valid))
    counts = ConfusionCounts.concat([c_c, c_f])
    counts_ev = ConfusionCounts.concat([ce_c, ce_f])
    order = np.argsort(values)
    values, diff, counts = values[order], diff[order], counts[order]
    e_none, counts_ev = e_none[order], counts_ev[order]
    diff_all, e_none_all, run_counts = diff_all[order], e_none_all[order], run_counts[order]
    mean = diff.mean(-1)
    se = diff.std(-1, ddof=1) / np.sqrt(n_runs) if n_runs > 1 else np.full(len(values), np.nan)
    rows = []
    pd_pf = list(zip(*counts.rates()))
    p_d_ev = np.asarray(counts_ev.detection_rate, dtype=float)
    e_nd = e_none.mean(-1)
    # the paper's model eq:atkeffectivesness1, E_d = E (1 − P_d), from the measured E (no
    # detection) and TAD's P_d over the steps it evaluates
    e_model = e_nd * (1.0 - p_d_ev)
    for v, m, s, (pd, pf), pe, en, em in zip(values, mean, se, pd_pf, p_d_ev, e_nd, e_model):
        rows.append({"kind": "curve", "mode": mode, "p_a": p_a, "a_t": float(v),
                     "e_d_m": float(m), "e_d_se_m": float(s), "p_d": float(pd),
                     "p_f": float(pf), "p_d_evaluated": float(pe), "e_m": float(en),
                     "e_d_model_m": float(em), "n_runs": n_runs})
    rows += _search_run_rows(mode, p_a, values, diff_all, e_none_all, run_counts, base_all,
                             valid)
    k = int(np.argmax(mean))
    km = int(np.nanargmax(e_model)) if np.any(np.isfinite(e_model)) else k
    sd_lin, sd_log = bootstrap_argmax(diff, values, cfg.n_bootstrap, rng_boot)
    p_d = np.array([p for p, _ in pd_pf])
    # A_t where P_d first crosses 1/2 (log-linear interpolation), and E_d there
    a_half = e_half = float("nan")
    above = np.flatnonzero(p_d >= 0.5)
    if above.size and above[0] > 0:
        j = above[0]
        t = (0.5 - p_d[j - 1]) / (p_d[j] - p_d[j - 1])
        la = np.log(values[j - 1]) + t * (np.log(values[j]) - np.log(values[j - 1]))
        a_half = float(np.exp(la))
        e_half = float(mean[j - 1] + t * (mean[j] - mean[j - 1]))
    rows.append({"kind": "optimum", "mode": mode, "p_a": p_a,
                 "optimal_attack_parameter": float(values[k]),
                 "optimal_attack_parameter_se": sd_lin,
                 "optimal_attack_parameter_log_se": sd_log,
                 "max_effectiveness_m": float(mean[k]),
                 "max_effectiveness_se_m": float(se[k]),
                 "p_d_at_optimum": float(p_d[k]), "p_f_at_optimum": float(pd_pf[k][1]),
                 "at_domain_edge": bool(k in (0, len(values) - 1)),
                 "model_optimal_attack_parameter": float(values[km]),
                 "model_max_effectiveness_m": float(e_model[km]),
                 "model_p_d_at_optimum": float(p_d_ev[km]),
                 "model_at_domain_edge": bool(km in (0, len(values) - 1)),
                 "p_d_evaluated_at_optimum": float(p_d_ev[k]),
                 "p_d_half_attack_parameter": a_half, "e_d_at_p_d_half_m": e_half,
                 "no_attack_error_tad_m": float(np.mean(base)), "n_runs": n_runs})
    return rows


def _search_run_rows(mode, p_a, values, diff, e_none, run_counts, base, valid) -> list[Row]:
    """The ``kind = "run"`` rows of one search: one per (A_t, run of the world).

    Parameters
    ----------
    mode : str
        Attack mode of the search.
    p_a : float
        Falsified-link rate of the search.
    values : array of shape (n_values,)
        The searched A_t, sorted.
    diff, e_none : arrays of shape (n_values, n_runs)
        Per-run E_d under TAD and E without detection, for every run of the world.
    run_counts : ConfusionCounts of (n_values, n_runs) arrays
        TAD's confusion counts per run over every step.
    base : array of shape (n_runs,)
        TAD's per-run error without attack.
    valid : bool array of shape (n_runs,)
        The runs the search keeps (``n_runs = 1`` in their rows).

    Returns
    -------
    list of dict
    """
    nan = float("nan")
    p_d_run, p_f_run = (np.asarray(x, dtype=float) for x in run_counts.rates())
    rows = []
    for i, v in enumerate(values):
        for j, ok in enumerate(valid):
            rows.append({"kind": "run", "mode": mode, "p_a": p_a, "a_t": float(v), "run": j,
                         "e_d_m": float(diff[i, j]) if ok else nan,
                         "p_d": float(p_d_run[i, j]), "p_f": float(p_f_run[i, j]),
                         **run_counts[i, j].as_row(),
                         "e_m": float(e_none[i, j]) if ok else nan,
                         "no_attack_error_tad_m": float(base[j]) if ok else nan,
                         "n_runs": int(ok)})
    return rows


def rp_attack_rows(n_lying: int, cfg: OptimalAttackConfig, n_runs: int, rng, *,
                   n_steps: int | None = None):
    """Victim errors of the stalking scenario with ``n_lying`` falsifying uploaders."""

    st = replace(cfg.stalking, n_lying_uploaders=int(n_lying),
                 n_steps=int(n_steps or cfg.rp_steps))
    # the victim's and the uploaders' TAD + RP: the configuration's tad_rp table
    res = simulate_stalking(st, replace(cfg.attack, mode="bias", strategy="stalking"), n_runs,
                            rng, rp=cfg.detectors.tad_rp)
    per = {k: np.nanmean(e, axis=-1) for k, e in res.error_m.items()}
    valid = np.all([np.isfinite(v) for v in per.values()], axis=0)
    n_ok = int(np.count_nonzero(valid))
    row = {"kind": "rp", "n_lying_uploaders": int(n_lying), "n_runs": n_ok,
           "n_dropped_runs": n_runs - n_ok, "n_steps": st.n_steps,
           "falsified_share": float(res.falsified_share)}
    for k in res.error_m:
        per_run = per[k][valid]
        row[f"{k}_m"] = float(per_run.mean())
        row[f"{k}_sq_sum"] = float(np.sum(per_run ** 2))
        row[f"{k}_sum"] = float(np.sum(per_run))
    # paired per-run differences (same world for every configuration)
    f = per["tad_rp_falsified_reputation"][valid]
    h = per["tad_rp"][valid]
    t = per["tad"][valid]
    for name, d in (("loss_vs_honest", f - h), ("gain_over_tad", t - f)):
        row[f"{name}_sum"] = float(np.sum(d))
        row[f"{name}_sq_sum"] = float(np.sum(d ** 2))
    # one row per stalking run, the same world for every configuration
    rows = [row]
    nan = float("nan")
    for j, ok in enumerate(valid):
        r = {"kind": "run", "n_lying_uploaders": int(n_lying), "run": j, "n_runs": int(ok),
             "n_dropped_runs": int(not ok), "n_steps": st.n_steps,
             "falsified_share": float(res.falsified_share)}
        for k in res.error_m:
            x = float(per[k][j]) if ok else nan
            r[f"{k}_m"] = x
            r[f"{k}_sum"] = x if ok else 0.0
            r[f"{k}_sq_sum"] = x ** 2 if ok else 0.0
        for name, (a, b) in (("loss_vs_honest", ("tad_rp_falsified_reputation", "tad_rp")),
                             ("gain_over_tad", ("tad", "tad_rp_falsified_reputation"))):
            d = float(per[a][j] - per[b][j]) if ok else 0.0
            r[f"{name}_sum"] = d
            r[f"{name}_sq_sum"] = d ** 2
        rows.append(r)
    return rows


@register
class OptimalAttack(SecurityStudy, id="optimal-attack", config_class=OptimalAttackConfig):
    """Search of the attacker's optimal A_t under TAD; falsified reputations against RP."""

    def cells(self, config) -> list[dict]:
        c = config
        n = c.n_runs
        cells = [{"kind": "search", "mode": m, "p_a": float(p), "n_runs": n}
                 for m in ("bias", "manipulation") for p in c.p_a_values]
        cells += [{"kind": "rp", "n_lying_uploaders": int(k), "n_runs": c.rp_runs,
                   "n_steps": c.rp_steps} for k in c.rp_lying_uploaders]
        return cells

    def run_cell(self, cell: dict, rng, config) -> list[Row]:
        c = config
        if cell["kind"] == "search":
            return search_optimum(cell["mode"], float(cell["p_a"]), c, int(cell["n_runs"]),
                                  rng)
        return rp_attack_rows(int(cell["n_lying_uploaders"]), c, int(cell["n_runs"]), rng,
                              n_steps=int(cell.get("n_steps", c.rp_steps)))

    def summarize(self, rows: list[Row], config) -> dict:
        out: dict = {}
        for mode in ("bias", "manipulation"):
            out[mode] = {}
            for r in rows:
                if r["kind"] == "optimum" and r["mode"] == mode:
                    key = f"{r['p_a']:g}"
                    d = {k: v for k, v in r.items()
                         if k not in ("kind", "mode", "p_a", "cell")}
                    curve = sorted((q for q in rows if q["kind"] == "curve"
                                    and q["mode"] == mode and q["p_a"] == r["p_a"]),
                                   key=lambda q: q["a_t"])
                    d["curve"] = {"a_t": [q["a_t"] for q in curve],
                                  "e_d_m": [q["e_d_m"] for q in curve],
                                  "e_m": [q.get("e_m") for q in curve],
                                  "e_d_model_m": [q.get("e_d_model_m") for q in curve],
                                  "p_d_evaluated": [q.get("p_d_evaluated") for q in curve],
                                  "e_d_se_m": [q["e_d_se_m"] for q in curve],
                                  "p_d": [q["p_d"] for q in curve],
                                  "p_f": [q["p_f"] for q in curve]}
                    out[mode][key] = d
        rp = sorted((r for r in rows if r["kind"] == "rp"), key=lambda r: r["n_lying_uploaders"])
        rpo: dict = {"n_lying_uploaders": [r["n_lying_uploaders"] for r in rp],
                     "lie": "invert", "mode": "bias", "strategy": "stalking",
                     "n_runs": rp[0]["n_runs"] if rp else 0,
                     "n_steps": rp[0]["n_steps"] if rp else 0}
        for k in ("no_attack", "no_detection", "tad", "tad_rp", "tad_rp_falsified_reputation"):
            rpo[f"{k}_m"] = [r[f"{k}_m"] for r in rp]
        for name in ("loss_vs_honest", "gain_over_tad"):
            ms = [mean_se(r["n_runs"], r[f"{name}_sum"], r[f"{name}_sq_sum"]) for r in rp]
            rpo[f"rp_{name}_m"] = [m for m, _ in ms]
            rpo[f"rp_{name}_se_m"] = [se for _, se in ms]
        out["rp_attack"] = rpo
        return out

    def plot(self, rows: list[Row], summary: dict, out_dir: Path) -> list[Path]:
        from .. import style

        fig, axes = style.subplots(1, 3, figsize=(15, 4.2))
        for ax, mode in zip(axes[:2], ("bias", "manipulation")):
            ax2 = ax.twinx()
            ax2.grid(False)
            for i, (key, d) in enumerate(summary[mode].items()):
                cv = d["curve"]
                st = style.series(i + 1)
                ax.errorbar(cv["a_t"], cv["e_d_m"], yerr=2 * np.asarray(cv["e_d_se_m"]), ms=3,
                            label=f"E_d ± 2 SE, p_a = {key}", **st)
                ax.axvline(d["optimal_attack_parameter"], color=st["color"], ls=":", lw=1)
                ax2.plot(cv["a_t"], cv["p_d"], color=st["color"], ls="--", lw=1,
                         marker="none", label=f"P_d, p_a = {key}")
            ax2.set_ylim(0, 1)
            ax2.axhline(0.5, color="0.45", ls=":", lw=1.2, label="paper's optimum P_d = 1/2")
            ax2.set_yticks([0, 0.5, 1])
            ax2.set_ylabel("TAD detection rate P_d (share)")
            ax.set_xscale("log")
            h1, l1 = ax.get_legend_handles_labels()
            h2, l2 = ax2.get_legend_handles_labels()
            finish_axes(ax, "B̃ per axis (m)" if mode == "bias" else "σ̃²_M (m²)",
                        "E_d under TAD (m)", f"{mode}: E_d(A_t) under TAD; dotted: our optimum",
                        handles=h1 + h2, labels=l1 + l2, loc="upper left")
        ax = axes[2]
        rp = summary["rp_attack"]
        k = rp["n_lying_uploaders"]
        for i, (key, lab) in enumerate((("tad_m", "TAD"),
                                        ("tad_rp_m", "TAD + RP (honest uploads)"),
                                        ("tad_rp_falsified_reputation_m",
                                         "TAD + RP (k lying uploads)"),
                                        ("no_attack_m", "no attack"))):
            ax.plot(k, rp[key], label=lab, **style.series(i + 1))
        finish_axes(ax, "malicious uploaders lying (of 10)", "victim mean error (m)",
                    "attack on RP (stalking, bias)")
        return save_figure(fig, out_dir, "optimal_attack")
