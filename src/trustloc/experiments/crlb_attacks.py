"""``crlb-attacks``: CRLB-1/CRLB-2 under attack and the simulated effectiveness
(``fig:CRLB4mode``: ``fig:crlb_eva``, ``fig:bias_eva``, ``fig:mani_eva``, ``fig:jam_eva``).

Bounds (Sec. VI-C). :func:`trustloc.bounds.crlb_under_attack` with σ̃²_J = 8, σ̃²_M = 400,
B̃ = [3, 3, 3] and p_a = 0.15 … 0.75, averaged over random geometries with "20 anchors on
average": N ~ Poisson(20) (at least 5) anchors uniform in the 50 m ball around the target,
σ_p ~ ``tab:setup1``, and per-link σ_M = σ^f of the error-model table at the link's distance.
CRLB-1 is the attack-free bound; CRLB-2 the mixture FIM ``eq:fimofattk`` (plus the linear
bias term for the bias mode). Reported as RMSE bounds sqrt(mean tr(CRLB)) in m.

Simulated effectiveness. The paper's curves compare "random and coordinated strategies",
which are temporal (coordinated = synchronised time frames), so the honest reading is the
security engine (:mod:`trustloc.sim.security`, MAGD without detection, since CRLB-2 is the
no-detection bound), not a static batch. The map is ``tab:setup2``'s with the anchor count
raised to 133 so that about 20 anchors are in range (the bound's "20 on average"); the
malicious share is p_a / r_a at r_a = 0.7, so p_a ≤ 0.7 and the simulated grid is
0.15 … 0.65. Each cell is a block of runs simulating every p_a on one world with nested
malicious sets (the first k anchors of one random order), so the curves over p_a share
their swarm, noise and flights (common random numbers). The attacks use the bound's
parameters (σ̃²_J = 8, B̃ = 3 per axis, σ̃²_M = 400). The bounds are recomputed on the
simulated geometry itself (every
``bound_every`` steps: the anchors in range, their σ_M), so simulated RMSE and CRLB-2 are
compared on the same geometry — the flat 10 m high map has a much worse vertical geometry
than the ball of the analytic curves.

Claims checked (summary ``claims``): the bias bound is linear in p_a (R² of a line);
manipulation steepens beyond ≈ 55 % (slope above 0.55 over slope below); coordinated is
more effective than random (share of p_a values, per mode); jamming is simulated below
CRLB-2 (simulated RMSE / sqrt(CRLB-2) on the same geometry).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..attacks import SEC_VI_C, AttackConfig
from ..config import Config, param
from ..sim.security import SecurityScenario, make_world, simulate_security
from ._plot import finish_axes, save_figure
from .attack_effectiveness import (
    DEFAULT_DURATION_S,
    attack_config,
    detector_factory,
    malicious_count,
)
from .base import Row, SecurityStudy, run_blocks
from .catalog import register

MODES = ("jamming", "bias", "manipulation")
STRATEGIES = ("random", "coordinated")


@dataclass(frozen=True)
class CrlbAttackConfig(Config):
    """Parameters of ``crlb-attacks`` (Sec. VI-C; values not in the paper are marked)."""

    attack: AttackConfig = param(SEC_VI_C, doc="attack parameters of the bounds and of the "
                                 "simulated attacks (Sec. VI-C; mode and strategy are swept)")
    p_a_bound: tuple[float, ...] = param(
        tuple(np.round(np.arange(0.15, 0.751, 0.05), 2).tolist()), ge=0.0, le=1.0,
        doc="p_a grid of the bounds")
    p_a_sim: tuple[float, ...] = param((0.15, 0.25, 0.35, 0.45, 0.55, 0.65), ge=0.0, le=1.0,
                                       doc="p_a grid of the simulation (p_a <= r_a)")
    mean_anchors: float = param(20.0, gt=0.0, doc="mean anchor count of the bound geometries")
    radius_m: float = param(50.0, gt=0.0, unit="m",
                            doc="anchor ball radius of the bound geometries")
    n_geometries: int = param(4000, ge=1, doc="geometries averaged for the bounds (not given)")
    scenario: SecurityScenario = param(
        default_factory=lambda: SecurityScenario(n_anchors=133, duration_s=DEFAULT_DURATION_S,
                                                 n_malicious=0),
        doc="security scenario of the simulation: tab:setup2's map with 133 anchors, ~20 in "
            "range (not given), 5 s runs; n_malicious is set from p_a")
    n_runs: int = param(120, ge=1, doc="simulated runs per p_a (not given)")
    block_runs: int = param(40, ge=1,
                            doc="runs per cell (each cell simulates every p_a on one world)")
    bound_every: int = param(10, ge=1,
                             doc="steps between bound evaluations on the simulated geometry")

    @property
    def rate(self) -> float:
        return self.attack.rate

    def a_t(self, mode: str) -> float:
        return {"jamming": self.attack.sigma_j2, "bias": self.attack.bias_m,
                "manipulation": self.attack.sigma_m2}[mode]


def _bound_params(cfg: CrlbAttackConfig):
    """The bounds' attack parameters: this experiment's Sec. VI-C values."""
    return cfg.attack


def bound_curves(cfg: CrlbAttackConfig, anchors_m, target_m, sigma_m, mask, p_a):
    """Mean CRLB-1 and CRLB-2 (m², per mode) over a batch of geometries.

    Parameters
    ----------
    anchors_m : (G, N, 3), target_m : (G, 3), sigma_m : (G, N), mask : (G, N)
    p_a : (P,)

    Returns
    -------
    dict mode -> (crlb1 (P,), crlb2 (P,)) means over the geometries with a finite bound.
    """
    from ..bounds import crlb_under_attack

    params = _bound_params(cfg)
    p = np.asarray(p_a, dtype=float)[:, None]
    out = {}
    for mode in MODES:
        b = crlb_under_attack(mode, p, anchors_m, target_m, np.where(mask, sigma_m, 1.0),
                              params=params, mask=mask)
        c1 = np.broadcast_to(b.crlb1_m2, b.crlb2_m2.shape)
        ok = np.isfinite(c1) & np.isfinite(b.crlb2_m2)
        out[mode] = (np.array([c1[i][ok[i]].mean() for i in range(len(p))]),
                     np.array([b.crlb2_m2[i][ok[i]].mean() for i in range(len(p))]))
    return out


def sample_bound_geometries(cfg: CrlbAttackConfig, n_geom: int, rng):
    """Targets at the origin, N ~ Poisson(mean) ≥ 5 anchors uniform in the ball, σ_M = σ^f."""
    from ..geometry import sample_sphere
    from ..models.combined import default_table
    from ..models.position import PositionErrorModel

    n = np.maximum(rng.poisson(cfg.mean_anchors, n_geom), 5)
    n_max = int(n.max())
    anchors = sample_sphere(cfg.radius_m, n_max, rng, batch=n_geom)
    mask = np.arange(n_max)[None, :] < n[:, None]
    dist = np.linalg.norm(anchors, axis=-1)
    sig_p = PositionErrorModel().sample_sigma((n_geom, n_max), rng)
    _, sig = default_table().lookup(np.maximum(dist, 0.5), sig_p)
    return anchors, np.zeros((n_geom, 3)), np.asarray(sig), mask


def _sim_geometry_bounds(cfg, world, scn, p_a, steps):
    """CRLB-1/2 (per mode, means) on the anchors in range of the simulated target."""
    from ..models.combined import default_table

    anchors, targets, sigs, masks = [], [], [], []
    n = world.anchor_true_m.shape[2]
    for t in steps:
        tgt = world.target_m[t][:, 0]                                  # (B, 3)
        a = world.anchor_true_m[t]                                     # (B, n, 3)
        d = np.linalg.norm(a - tgt[:, None], axis=-1)
        inr = d <= scn.radius_m
        _, sig = default_table().lookup(np.maximum(d, 0.5),
                                        np.broadcast_to(world.sigma_p_m, d.shape))
        anchors.append(a)
        targets.append(tgt)
        sigs.append(np.where(inr, sig, 1.0))
        masks.append(inr & (inr.sum(-1, keepdims=True) >= 4))
    A = np.concatenate(anchors)
    M = np.concatenate(masks)
    keep = M.sum(-1) >= 4
    return bound_curves(cfg, A[keep], np.concatenate(targets)[keep],
                        np.concatenate(sigs)[keep], M[keep], list(np.atleast_1d(p_a))), n


@register
class CrlbAttacks(SecurityStudy, id="crlb-attacks", config_class=CrlbAttackConfig):
    """CRLB-1/2 of the three attack modes and the simulated effectiveness of two strategies."""

    def cells(self, config) -> list[dict]:
        cells = [{"kind": "bound", "n_geometries": config.n_geometries}]
        cells += [{"kind": "sim", "block": b, "n_runs": nb}
                  for b, nb in enumerate(run_blocks(config.n_runs, config.block_runs))]
        return cells

    def run_cell(self, cell: dict, rng, config) -> list[Row]:
        c = config
        if cell["kind"] == "bound":
            geo = sample_bound_geometries(c, int(cell["n_geometries"]), rng)
            curves = bound_curves(c, *geo, c.p_a_bound)
            rows = []
            for mode, (c1, c2) in curves.items():
                for p, v1, v2 in zip(c.p_a_bound, c1, c2):
                    rows.append({"kind": "bound", "mode": mode, "p_a": float(p),
                                 "crlb1_m2": float(v1), "crlb2_m2": float(v2),
                                 "mean_anchors": float(geo[3].sum(-1).mean())})
            return rows
        return self._sim_block(int(cell["n_runs"]), int(cell.get("block", 0)), rng, c)

    def _sim_block(self, n_runs: int, block: int, rng, c) -> list[Row]:
        """All p_a of the simulated grid on one world (nested malicious sets)."""

        scn = replace(c.scenario, n_malicious=0)
        world_rng, perm_rng, sim_rng = rng.spawn(3)
        world = make_world(scn, n_runs, world_rng)
        # malicious sets nested across p_a: the first k anchors of one random order per run
        rank = np.argsort(perm_rng.random((n_runs, scn.n_anchors)), axis=1).argsort(axis=1)
        steps = range(0, scn.n_steps, c.bound_every)
        bounds, _ = _sim_geometry_bounds(c, world, scn, list(c.p_a_sim), steps)
        base = _bound_params(c)     # the simulated attacks use the bounds' Sec. VI-C values
        attacks = {"no_attack": attack_config("none", 0.0, rate=c.rate, base=base)}
        for mode in MODES:
            for s in STRATEGIES:
                attacks[f"{s}_{mode}"] = attack_config(mode, c.a_t(mode), strategy=s,
                                                       rate=c.rate, base=base)
        rows = []
        for j, p_a in enumerate(c.p_a_sim):
            k = malicious_count(float(p_a), c.rate, scn.n_anchors)
            w = replace(world, malicious=rank < k)
            res = simulate_security(replace(scn, n_malicious=k), attacks,
                                    {"none": detector_factory("none")}, n_runs,
                                    sim_rng.spawn(1)[0], world=w)
            err = res.error_m["none"]                                 # (R, B, T)
            for i, name in enumerate(res.attacks):
                mode = "none" if name == "no_attack" else name.split("_", 1)[1]
                strat = "none" if name == "no_attack" else name.split("_", 1)[0]
                e = err[i]
                row = {"kind": "sim", "block": block, "p_a": float(p_a), "mode": mode,
                       "strategy": strat, "n_runs": n_runs,
                       "mean_error_m": float(np.nanmean(e)),
                       "mse_m2": float(np.nanmean(e ** 2)),
                       "share": float(res.falsified_share[i]),
                       "mean_links": float(res.n_links.mean())}
                if mode in MODES:
                    row["crlb1_sim_geometry_m2"] = float(bounds[mode][0][j])
                    row["crlb2_sim_geometry_m2"] = float(bounds[mode][1][j])
                rows.append(row)
        return rows

    def summarize(self, rows: list[Row], config) -> dict:
        c = config
        out: dict = {"p_a_bound": list(c.p_a_bound), "p_a_sim": list(c.p_a_sim),
                     "bounds_rmse_m": {}, "simulated": {}, "claims": {}}
        b_rows = [r for r in rows if r["kind"] == "bound"]
        out["mean_anchors_bound"] = float(b_rows[0]["mean_anchors"]) if b_rows else None
        for mode in MODES:
            rr = sorted((r for r in b_rows if r["mode"] == mode), key=lambda r: r["p_a"])
            out["bounds_rmse_m"][mode] = {
                "crlb1": [float(np.sqrt(r["crlb1_m2"])) for r in rr],
                "crlb2": [float(np.sqrt(r["crlb2_m2"])) for r in rr]}
        s_rows = [r for r in rows if r["kind"] == "sim"]

        def agg(mode, strat, key):
            """Run-weighted mean of ``key`` over blocks, per p_a of the simulated grid."""
            vals = []
            for p in c.p_a_sim:
                rr = [r for r in s_rows if r["mode"] == mode and r["strategy"] == strat
                      and r["p_a"] == float(p)]
                n = sum(r["n_runs"] for r in rr)
                vals.append(sum(r[key] * r["n_runs"] for r in rr) / n if n else float("nan"))
            return vals

        for mode in MODES:
            d: dict = {}
            for s_ in STRATEGIES:
                d[s_] = {"rmse_m": [float(np.sqrt(v)) for v in agg(mode, s_, "mse_m2")],
                         "mean_error_m": agg(mode, s_, "mean_error_m"),
                         "falsified_share": agg(mode, s_, "share")}
            d["crlb1_sim_geometry_rmse_m"] = [float(np.sqrt(v)) for v in
                                              agg(mode, "random", "crlb1_sim_geometry_m2")]
            d["crlb2_sim_geometry_rmse_m"] = [float(np.sqrt(v)) for v in
                                              agg(mode, "random", "crlb2_sim_geometry_m2")]
            out["simulated"][mode] = d
        out["simulated"]["no_attack_rmse_m"] = [float(np.sqrt(v)) for v in
                                                agg("none", "none", "mse_m2")]
        out["simulated"]["mean_links"] = float(np.mean([r["mean_links"] for r in s_rows])) \
            if s_rows else None
        out["simulated"]["n_runs"] = int(sum(r["n_runs"] for r in s_rows
                                             if r["mode"] == "none"
                                             and r["p_a"] == float(c.p_a_sim[0])))
        # --- claims ------------------------------------------------------------------------
        p = np.asarray(c.p_a_bound)
        bias2 = np.asarray(out["bounds_rmse_m"]["bias"]["crlb2"]) ** 2
        if bias2.size >= 3:
            coef = np.polyfit(p, bias2, 1)
            fit = np.polyval(coef, p)
            r2 = 1 - np.sum((bias2 - fit) ** 2) / max(np.sum((bias2 - bias2.mean()) ** 2),
                                                      1e-300)
            out["claims"]["bias_crlb2_linear_r2"] = float(r2)
            out["claims"]["bias_crlb2_linear"] = bool(r2 > 0.99)
        man2 = np.asarray(out["bounds_rmse_m"]["manipulation"]["crlb2"]) ** 2
        if man2.size >= 3:
            slope = np.diff(man2) / np.diff(p)
            mid = 0.5 * (p[1:] + p[:-1])
            ratio = float(slope[mid > 0.55].mean() / slope[mid < 0.55].mean())
            out["claims"]["manipulation_slope_ratio_above_below_0.55"] = ratio
            out["claims"]["manipulation_crlb2_growth_0.15_to_0.75"] = float(man2[-1] / man2[0])
            # knee: the p_a farthest below the chord between the ends of the curve, on the
            # CRLB itself (m², eq:CRLB: σ_p² ≥ tr I⁻¹) and on its square root (m)
            for suffix, v in (("", man2), ("_rmse", np.sqrt(man2))):
                chord = v[0] + (v[-1] - v[0]) * (p - p[0]) / (p[-1] - p[0])
                out["claims"][f"manipulation_knee_p_a{suffix}"] = float(p[np.argmax(chord - v)])
        coord = {}
        for mode in MODES:
            r_ = np.asarray(out["simulated"][mode]["random"]["rmse_m"])
            c_ = np.asarray(out["simulated"][mode]["coordinated"]["rmse_m"])
            coord[mode] = float(np.mean(c_ > r_)) if r_.size else None
        out["claims"]["coordinated_more_effective_share"] = coord
        # excess over the no-attack run (the attack's effectiveness) against the bound's
        # excess CRLB-2 − CRLB-1, both on the simulated geometry
        base = np.asarray(out["simulated"]["no_attack_rmse_m"])
        for mode in MODES:
            sm = out["simulated"][mode]
            if not sm["random"]["rmse_m"]:
                continue
            for s_ in STRATEGIES:
                sm[s_]["excess_rmse_m"] = [float(v) for v in
                                           np.asarray(sm[s_]["rmse_m"]) - base]
            sm["crlb_excess_sim_geometry_m"] = [float(v) for v in
                                                np.asarray(sm["crlb2_sim_geometry_rmse_m"])
                                                - np.asarray(sm["crlb1_sim_geometry_rmse_m"])]
            out["claims"][f"{mode}_sim_excess_below_crlb_excess_share"] = float(np.mean(
                np.asarray(sm["random"]["excess_rmse_m"])
                < np.asarray(sm["crlb_excess_sim_geometry_m"])))
        jam = out["simulated"]["jamming"]
        if jam["random"]["rmse_m"]:
            ratio = np.asarray(jam["random"]["rmse_m"]) / np.asarray(
                jam["crlb2_sim_geometry_rmse_m"])
            out["claims"]["jamming_sim_over_crlb2"] = [float(v) for v in ratio]
            out["claims"]["jamming_sim_below_crlb2"] = bool(np.all(ratio < 1))
        for mode in ("bias", "manipulation"):
            sm = out["simulated"][mode]
            if sm["random"]["rmse_m"]:
                out["claims"][f"{mode}_sim_over_crlb2"] = [
                    float(v) for v in np.asarray(sm["random"]["rmse_m"])
                    / np.asarray(sm["crlb2_sim_geometry_rmse_m"])]
        return out

    def plot(self, rows: list[Row], summary: dict, out_dir: Path) -> list[Path]:
        from .. import paper, style

        fig, axes = style.subplots(2, 2, figsize=(10, 8))
        ax = axes[0, 0]
        p = summary["p_a_bound"]
        for i, mode in enumerate(MODES):
            b = summary["bounds_rmse_m"][mode]
            style.draw_crlb(ax, p, b["crlb2"], label=f"√CRLB-2, {mode}",
                            **style.series(i + 1), ms=3)
        style.draw_crlb(ax, p, summary["bounds_rmse_m"]["bias"]["crlb1"], label="√CRLB-1")
        knee = paper.value("fig:crlb_eva.manipulation_knee_p_a").value
        style.mark_paper(ax, knee, axis="x", label=f"paper: steep rise beyond p_a = {knee:g}")
        finish_axes(ax, "falsified-link rate p_a (share)", "RMSE bound (m)",
                    "fig:crlb_eva (ball, ~20 anchors)")
        ps = summary["p_a_sim"]
        for ax, mode in zip((axes[0, 1], axes[1, 0], axes[1, 1]),
                            ("bias", "manipulation", "jamming")):
            sm = summary["simulated"][mode]
            for i, s in enumerate(("random", "coordinated")):
                ax.plot(ps[:len(sm[s]["rmse_m"])], sm[s]["rmse_m"], label=f"simulated {s}",
                        **style.series(i + 1))
            style.draw_crlb(ax, ps[:len(sm["crlb2_sim_geometry_rmse_m"])],
                            sm["crlb2_sim_geometry_rmse_m"], label="√CRLB-2 (sim geometry)")
            style.draw_crlb(ax, ps[:len(sm["crlb1_sim_geometry_rmse_m"])],
                            sm["crlb1_sim_geometry_rmse_m"], label="√CRLB-1 (sim geometry)",
                            ls="--", lw=1.2)
            finish_axes(ax, "falsified-link rate p_a (share)", "RMSE (m)",
                        f"{mode} (MAGD, no detection)")
        return save_figure(fig, out_dir, "crlb_attacks")
