"""``reputation-propagation``: TAD and RP against a stalking bias attack (``tab:performTP``).

Sec. VII: malicious UAVs follow the victim and keep attacking it (stalking, bias mode);
30 % of the UAVs are malicious; ten UAVs upload their local reputations, three of them
malicious and uploading falsified reputations; 100 runs of 100 time steps; MAGD and TAD per
``tab:setup1``/``tab:setup2``. Rows: no attack (the followers fly but do not lie), no
detection, TAD, TAD + RP, TAD + RP under falsified reputations. Paper: 1.60, 9.42, 2.12,
1.82, 1.78 m.

Our scenario (:class:`trustloc.sim.security.StalkingScenario`): 30 of the 100 anchors
follow the victim (the stalker model of :mod:`trustloc.mobility.motion`: stand-off points 20 m
away, aimed at its true position ± 1 m) and falsify their broadcast with probability
r_a = 0.7 per step; the ten uploaders (seven honest
followers and three of the malicious ones) run MAGD + TAD themselves on the same broadcasts
and upload every step; the victim uses the uploads of the previous step. A secondary
configuration with 10 % malicious UAVs is reported under ``error_m_by_share``, and the paper's
30 % setting with ``eq:pathloss``'s "log" read as log10 (the noise-sensitivity scenario of
``detector-comparison``) under ``error_m_log10_pathloss`` (full run only).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..attacks import REPUTATION_LIES
from ..config import param
from ..detectors.rp import RPParams
from ..sim.security import NOISE_SCENARIOS, StalkingScenario, scenario_ranging, simulate_stalking
from ._configs import StalkingAttackConfig
from ._plot import save_figure
from .base import Experiment, Row
from .catalog import register

CONFIGS = ("no_attack", "no_detection", "tad", "tad_rp", "tad_rp_falsified_reputation")
SHARES = (0.3, 0.1)
#: further lies of the malicious uploaders run beside the default ("invert")
EXTRA_LIES = ("all_zero", "all_one")
PAPER_SHARE = 0.3
#: the step after which fig:ERRinTP's text compares the curves ("after 40 time steps");
#: ``error_late_m`` of a row is its mean error from this step on
LATE_STEP = 40


@dataclass(frozen=True)
class ReputationPropagationConfig(StalkingAttackConfig):
    """Settings of ``reputation-propagation`` (``tab:performTP``)."""

    stalking: StalkingScenario = param(default_factory=StalkingScenario,
                                       doc="the stalking scenario (malicious_share is set "
                                           "from 'shares')")
    shares: tuple[float, ...] = param(SHARES, gt=0.0, lt=1.0,
                                      doc="malicious shares; the first is the paper's (30 %)")
    extra_lies: tuple[str, ...] = param(EXTRA_LIES, item_choices=REPUTATION_LIES,
                                        doc="further reputation lies run beside the "
                                            "scenario's own")
    noise_scenarios: tuple[str, ...] = param(NOISE_SCENARIOS, item_choices=NOISE_SCENARIOS,
                                             doc="'paper' and the log10 noise-sensitivity "
                                                 "scenario (at the first share)")
    rp: RPParams = param(default_factory=RPParams,
                         doc="reputation propagation and the TAD of every localizer")
    runs: int = param(25, ge=1, doc="runs per block (paper: 100 runs)")
    blocks: int = param(4, ge=1, doc="blocks (cells) per share")


@register
class ReputationPropagation(Experiment, id="reputation-propagation",
                            config_class=ReputationPropagationConfig):
    """tab:performTP / fig:ERRinTP: stalking bias attack, TAD with and without RP."""

    def cells(self, config) -> list[dict]:
        cells = []
        for noise in config.noise_scenarios:
            shares = config.shares if noise == "paper" else config.shares[:1]
            cells += [{"malicious_share": s, "block": b, "noise": noise}
                      for s in shares for b in range(config.blocks)]
        return cells

    def run_cell(self, cell: dict, rng, config) -> list[Row]:

        noise = cell.get("noise", "paper")
        st = replace(config.stalking, malicious_share=float(cell["malicious_share"]))
        st = replace(st, base=replace(st.base, ranging=scenario_ranging(noise,
                                                                        st.base.ranging)))
        res = simulate_stalking(st, config.attack, int(config.runs), rng,
                                extra_lies=config.extra_lies if noise == "paper" else (),
                                rp=config.rp)
        rows: list[Row] = []
        tag = dict(malicious_share=float(cell["malicious_share"]), block=int(cell["block"]),
                   noise=noise)
        for k in res.error_m:
            e = res.error_m[k]                                          # (B, T)
            with np.errstate(invalid="ignore"):
                run_mean = np.nanmean(e, axis=1)
                curve = np.nanmean(e, axis=0)
                # the error after LATE_STEP steps (fig:ERRinTP: "especially after 40 time
                # steps"), per run
                late = (np.nanmean(e[:, LATE_STEP:], axis=1) if e.shape[1] > LATE_STEP
                        else np.full(e.shape[0], np.nan))
            rows.append(dict(tag, kind="mean", config=k, runs=int(e.shape[0]),
                             error_m=float(np.nanmean(run_mean)),
                             error_sq_m2=float(np.nanmean(run_mean ** 2)),
                             error_late_m=(float(np.nanmean(late)) if np.isfinite(late).any()
                                           else float("nan")),
                             failed_steps=int((~np.isfinite(e)).sum()),
                             mean_links=float(res.n_links.mean()),
                             falsified_share=res.falsified_share, motion=res.motion))
            # one row per run: the same index for every configuration (the same world)
            rows.extend(dict(tag, kind="run", config=k, run=int(cell["block"]) * e.shape[0] + j,
                             runs=1, error_m=float(run_mean[j]),
                             error_sq_m2=float(run_mean[j] ** 2),
                             error_late_m=float(late[j]),
                             failed_steps=int((~np.isfinite(e[j])).sum()),
                             mean_links=float(res.n_links[j].mean()),
                             falsified_share=res.falsified_share, motion=res.motion)
                        for j in range(e.shape[0]))
            rows.extend(dict(tag, kind="curve", config=k, step=t, runs=int(e.shape[0]),
                             error_m=float(v)) for t, v in enumerate(curve))
        return rows

    def summarize(self, rows: list[Row], config) -> dict:
        PAPER_SHARE = config.shares[0]
        low = [r for r in rows if r.get("noise") == "log10_pathloss"]
        rows = [r for r in rows if r.get("noise", "paper") == "paper"]
        acc: dict = {}
        for r in rows:
            if r.get("kind") != "mean":
                continue
            a = acc.setdefault((r["malicious_share"], r["config"]), np.zeros(5))
            n = r["runs"]
            a += [n * r["error_m"], n * r["error_sq_m2"], n, n * r["mean_links"],
                  n * r["falsified_share"]]
        by_share: dict = {}
        se: dict = {}
        extra: dict = {}
        for (s, k), a in acc.items():
            m = a[0] / a[2]
            by_share.setdefault(f"{s:.1f}", {})[k] = float(m)
            se.setdefault(f"{s:.1f}", {})[k] = float(np.sqrt(max(a[1] / a[2] - m * m, 0)
                                                             / a[2]))
            extra[f"{s:.1f}"] = {"runs": int(a[2]), "mean_links": float(a[3] / a[2]),
                                 "falsified_share": float(a[4] / a[2])}
        main = by_share[f"{PAPER_SHARE:.1f}"]
        ln_extra = {}
        if low:
            la: dict = {}
            for r in low:
                if r.get("kind") == "mean":
                    a = la.setdefault(r["config"], np.zeros(2))
                    a += [r["runs"] * r["error_m"], r["runs"]]
            ln_extra = {"error_m_log10_pathloss": {k: float(la[k][0] / la[k][1])
                                                for k in CONFIGS if k in la}}
        lie0 = config.stalking.reputation_lie
        by_lie = {lie0: main["tad_rp_falsified_reputation"]}
        by_lie.update({k.split(":", 1)[1]: v for k, v in main.items() if ":" in k})
        return {**ln_extra, "error_m": {k: main[k] for k in CONFIGS},
                "error_m_falsified_by_lie": by_lie,
                "error_se_m": se[f"{PAPER_SHARE:.1f}"],
                "error_m_by_share": by_share,
                "error_se_m_by_share": se,
                "scenario": extra,
                "no_detection_over_no_attack": main["no_detection"] / main["no_attack"],
                "rp_gain_over_tad": 1.0 - main["tad_rp"] / main["tad"],
                "paper_share": PAPER_SHARE}

    def plot(self, rows: list[Row], summary: dict, out_dir: Path) -> list[Path]:
        from .. import paper, style

        curves: dict = {}
        for r in rows:
            if r.get("kind") != "curve" or not np.isfinite(r["error_m"]) or \
                    r.get("noise", "paper") != "paper":
                continue
            c = curves.setdefault((r["malicious_share"], r["config"]), {})
            v = c.setdefault(int(r["step"]), [0.0, 0])
            v[0] += r["error_m"] * r["runs"]
            v[1] += r["runs"]
        shares = sorted({s for s, _ in curves}, reverse=True)
        fig, axes = style.subplots(1, len(shares), figsize=(6 * len(shares), 4.3),
                                   squeeze=False)
        labels = {"no_attack": "no attacks", "no_detection": "without TAD", "tad": "TAD",
                  "tad_rp": "TAD + RP", "tad_rp_falsified_reputation":
                  "TAD + RP, falsified reputations"}
        for ax, s in zip(axes[0], shares):
            means = summary["error_m_by_share"].get(f"{s:.1f}", {})
            for i, k in enumerate(CONFIGS):
                if (s, k) not in curves:
                    continue
                c = curves[(s, k)]
                t = np.array(sorted(c))
                st = style.series(i)
                ax.plot(t, [c[j][0] / c[j][1] for j in t], color=st["color"], ls=st["ls"],
                        marker=st["marker"], markevery=max(1, len(t) // 8),
                        label=f"{labels[k]} ({means.get(k, np.nan):.2f} m)")
            if s == PAPER_SHARE and shares:
                t_all = sorted({j for (sh, _), c in curves.items() if sh == s for j in c})
                if t_all:
                    for k in ("no_detection", "tad", "tad_rp"):
                        pv = paper.PERFORMTP_ERROR_M[k]
                        style.mark_paper(ax, pv, span=(t_all[len(t_all) * 3 // 4], t_all[-1]),
                                         label=f"paper {labels[k]} {pv:.2f} m"
                                               + (" (tab:performTP)" if k == "tad" else ""))
            ax.set_xlabel("time step index (steps of the scenario's Δt)")
            ax.set_ylabel("mean localization error (m)")
            ax.set_title(f"stalking bias attack, {int(round(100 * s))} % malicious"
                         + (" (paper's setting)" if s == PAPER_SHARE else ""))
            ax.legend(fontsize=7, loc="upper right", framealpha=0.9)
        return save_figure(fig, out_dir, "reputation_propagation")
