"""``real-uwb``: trustloc's methods on real outdoor UWB ranges, attacks replayed on them.

Data: the Hanyang outdoor UWB cases (``measurements/uwb-hanyang`` in the data folder,
:mod:`trustloc.data`): four anchors broadcasting their positions, a tag carried along a
~50 m trajectory, RTK truth, and the dataset authors' own LS and ESKF results. Three parts,
each a kind of cell:

* ``methods`` — per case, every method of :mod:`trustloc.real.pipeline` (3-D: LS, WLS,
  GN, MAGD, EKF; with the known tag height: LS-h, GN-h, EKF-h), without and with TAD,
  scored by the authors' protocol (:mod:`trustloc.real.evaluate`, ``hanyang``) beside
  the authors' LS and ESKF results scored the same way, and the fair baselines of
  :mod:`trustloc.real.baselines` (the authors' LS node re-run on the log, a windowed LM);
  every row also has its RMSE on the same epochs (``rmse_same_epochs_m``: where every
  method without a detector and both baselines have a fix);
* ``attack`` — per case, method, attack mode, strategy and seed: anchor
  ``malicious_anchor`` broadcasts falsified positions (:mod:`trustloc.real.replay`); the
  error without detection and with TAD under two policies — ``tad``: links weighted by
  their reputations as in ``alg:TDAD``/``eq:MAGDref``; ``tad-x``: links flagged at this
  step also excluded — and TAD's P_d/P_f. TAD keeps the paper's parameters
  (``tab:setup2``); its σ^f is the radio's ``range_sigma_m`` floored at σ_p,min = √0.1 m.
  Each draw is a row ``kind="run"`` (column ``run``: the draw, the same falsified log for
  no detection and both policies); each cell adds its aggregate rows ``kind="attack"``: the
  median RMSE over the draws and the share of draws whose RMSE exceeds twice the clean
  one (an attack's outcome is bimodal, the detector catches it or not: never a mean);
* ``rssi`` — per case, ranges inverted from the RSSI with the path-loss model fitted to the
  static data of the same environment (``trustloc calibrate``), beside the UWB ranges.

Not a reproduction of a paper figure: it tests the paper's models and its security claim
(Sec. VI-B, ``alg:TDAD``) on a real radio. Every setting is in :class:`RealUWBConfig`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..attacks import AttackConfig
from ..config import Config, param
from ..detectors.tad import TADDetector, TADParams
from ..errors import ConfigError
from ..models.ranging import LOG_BASES
from ..real.pipeline import METHODS, LocalizeConfig, localize_log, ranges_of
from .base import Experiment, Row
from .catalog import register

CASES = ("LOS_Trajectory_A_Case_1", "NLOS_Trajectory_A_Case_1")


@dataclass(frozen=True)
class RealUWBConfig(Config):
    """Settings of ``real-uwb``."""

    data: str = param("measurements/uwb-hanyang",
                      doc="dataset folder, relative to the data folder (or absolute)")
    cases: tuple[str, ...] = param(CASES, doc="case folders under dynamic/")
    localize: LocalizeConfig = param(
        default_factory=lambda: LocalizeConfig(height_m=1.0),
        doc="pipeline settings (height_m: the tag rides 1 m above the truth frame)")
    methods: tuple[str, ...] = param(("ls", "wls", "gn", "magd", "ekf", "ls-h", "gn-h",
                                      "ekf-h"), item_choices=METHODS,
                                     doc="methods scored on every case")
    tad_methods: tuple[str, ...] = param(("gn", "ekf", "gn-h", "ekf-h"),
                                         item_choices=METHODS,
                                         doc="methods also run with TAD (both policies)")
    attack: AttackConfig = param(
        default_factory=lambda: AttackConfig(mode="bias", strategy="random", rate=0.7,
                                             bias_m=6.0, sigma_m2=600.0),
        doc="attack parameters (tab:setup2: r_a 0.7, B 6 m per axis, σ_M² 600)")
    attack_methods: tuple[str, ...] = param(("gn-h", "ekf-h"), item_choices=METHODS,
                                            doc="methods under attack (3 anchors must "
                                                "suffice: height prior)")
    attack_modes: tuple[str, ...] = param(("bias", "manipulation"),
                                          item_choices=("bias", "manipulation"),
                                          doc="falsified broadcast-position modes")
    attack_strategies: tuple[str, ...] = param(("random", "coordinated"),
                                               item_choices=("random", "coordinated"),
                                               doc="when the malicious anchor lies")
    tad: TADParams = param(default_factory=TADParams,
                           doc="TAD (alg:TDAD, tab:setup2) on the real logs")
    malicious_anchor: str = param("12", doc="anchor id that falsifies its position")
    frame_s: float = param(1.0, gt=0.0, unit="s", doc="coordinated attack frame")
    attack_start_s: float = param(0.0, ge=0.0, unit="s",
                                  doc="no message falsified before this time into the log")
    seeds: int = param(10, ge=1, doc="attack draws per case/method/mode/strategy cell "
                                     "(the verdicts need 10 or more per attacked row)")
    rssi_methods: tuple[str, ...] = param(("gn-h", "ekf-h"), item_choices=METHODS,
                                          doc="methods run on RSSI-derived ranges")
    rssi_sigma_m: float = param(10.0, gt=0.0, unit="m",
                                doc="range-error std assumed for RSSI ranges")
    log_base: str = param("10", choices=LOG_BASES,
                          doc="log base of the path-loss fit to the real RSSI (not the paper's "
                              "reading: real dB data follow the textbook log10)")


def _root(config) -> Path:
    p = Path(config.data)
    if p.is_absolute():
        if not p.is_dir():
            raise ConfigError(f"real-uwb: data folder {str(p)!r} does not exist")
        return p
    from ..data import locate

    loc = locate(config.data)
    if loc.path is None:
        raise ConfigError(f"real-uwb needs the Hanyang UWB data: looked at {loc.searched} "
                          "(set --data DIR or TRUSTLOC_DATA)")
    return loc.path


_CACHE: dict = {}
_CLEAN: dict = {}


def _case(config, case: str):
    root = _root(config)
    key = (str(root), case)
    if key not in _CACHE:
        from ..io.readers import read_hanyang_uwb
        from ..real.evaluate import read_hanyang_truth

        folder = root / "dynamic" / case
        _CACHE[key] = (folder, read_hanyang_uwb(folder),
                       read_hanyang_truth(folder / "trajectory.csv"))
    return _CACHE[key]


def _kind(case: str) -> str:
    """The case's trajectory type (A/B) from its name; never assumed."""
    from ..real.evaluate import trajectory_type_of

    kind = trajectory_type_of(case)
    if kind is None:
        raise ConfigError(f"real-uwb: cannot tell the trajectory type (A or B) of case "
                          f"{case!r} from its name (Trajectory_A / Trajectory_B)")
    return kind


def _score(res, truth, case, mask=None) -> dict:
    from ..real.evaluate import Track, hanyang_errors, metrics_from_errors

    ok = res.usable if mask is None else res.usable & mask
    tr = Track(res.t_s, "s", res.position_m, ok)
    _, e3, e2, info = hanyang_errors(tr, truth[0], truth[1], _kind(case))
    if e3.size == 0:
        return {"rmse_3d_m": float("nan"), "rmse_2d_m": float("nan"),
                "median_3d_m": float("nan"), "p95_3d_m": float("nan"), "n_epochs": 0,
                "rows_in_window": info["rows_in_window"]}
    m = metrics_from_errors(e3, e2)
    m["rows_in_window"] = info["rows_in_window"]
    return m


def attack_stats(draws: list) -> dict:
    """The statistics of one attacked row over its draws (rows ``kind="run"``).

    An attack's outcome is often bimodal (the detector catches the falsified anchor or
    not), so the row is the median over the draws and the share of draws whose RMSE exceeds
    twice the clean one, never a mean: ``runs``, ``rmse_attack_median_m`` (also as
    ``rmse_attack_m``), ``share_over_2x_clean``, ``rmse_attack_range_m``, and the medians of
    ``p_d``, ``p_f``, ``p_f_clean``, ``rmse_clean_m`` and ``median_attack_m``.
    """
    def med(k):
        v = np.array([x[k] for x in draws], float)
        return float(np.nanmedian(v)) if np.isfinite(v).any() else None

    att = np.array([x["rmse_attack_m"] for x in draws], float)
    clean = np.array([x["rmse_clean_m"] for x in draws], float)
    fin = np.isfinite(att)
    return {"runs": len(draws), "p_d": med("p_d"), "p_f": med("p_f"),
            "p_f_clean": med("p_f_clean"), "rmse_clean_m": med("rmse_clean_m"),
            "rmse_attack_median_m": med("rmse_attack_m"),
            "rmse_attack_m": med("rmse_attack_m"),
            # a draw without a fix counts as worse than twice the clean RMSE
            "share_over_2x_clean": float(np.mean(~fin | (att > 2 * clean))) if len(draws)
            else None,
            "rmse_attack_range_m": [float(np.nanmin(att)), float(np.nanmax(att))]
            if fin.any() else [None, None],
            "median_attack_m": med("median_attack_m")}


@register
class RealUWB(Experiment, id="real-uwb", config_class=RealUWBConfig):
    """Real UWB: methods vs the dataset authors' LS/ESKF, attack replay, RSSI ranging.

    Quick: the LOS case and the random strategy only (each real log is minutes long).
    """

    def cells(self, config) -> list[dict]:
        # the grid needs no data; run_cell says in one line when the data are missing
        out = []
        for case in config.cases:
            out.append({"kind": "methods", "case": case})
            out.append({"kind": "rssi", "case": case})
            for m in config.attack_methods:
                for mode in config.attack_modes:
                    for strat in config.attack_strategies:
                        out.append({"kind": "attack", "case": case, "method": m,
                                    "mode": mode, "strategy": strat})
        return out

    def run_cell(self, cell: dict, rng, config) -> list[Row]:
        from ..real.evaluate import read_track

        folder, log, truth = _case(config, cell["case"])
        case = cell["case"]
        base = config.localize
        rows: list[Row] = []
        if cell["kind"] == "methods":
            for who in ("LS", "ESKF"):
                f = folder / f"{who}.csv"
                if f.is_file():
                    tr = read_track(f)
                    from ..real.evaluate import hanyang_errors, metrics_from_errors

                    _, e3, e2, _ = hanyang_errors(tr, truth[0], truth[1], _kind(case))
                    rows.append({"kind": "methods", "case": case, "method": f"authors-{who}",
                                 "detector": "none", **metrics_from_errors(e3, e2),
                                 "epochs_no_fix": 0})
            from ..real.baselines import authors_ls, windowed_lm

            runs = []
            for m in config.methods:
                for det in (("none", "tad", "tad-x") if m in config.tad_methods
                            else ("none",)):
                    cfg = replace(base, method=m, detector_policy="exclude" if det == "tad-x"
                                  else "reputation")
                    d = TADDetector(config.tad) if det != "none" else None
                    runs.append((m, det, localize_log(log, cfg, detector=d)))
            bcfg = replace(base, method="gn")
            runs += [("baseline-authors-ls", "none", authors_ls(log, bcfg)),
                     ("baseline-windowed-lm", "none", windowed_lm(log, bcfg))]
            # the same-epoch comparison: the epochs where every method without a detector
            # and both baselines have a fix
            same = np.ones(runs[0][2].t_s.size, bool)
            for _, det, res in runs:
                if det == "none" and res.t_s.size == same.size:
                    same &= res.usable
            for m, det, res in runs:
                sc = _score(res, truth, case)
                ss = _score(res, truth, case, same) if res.t_s.size == same.size else {}
                n_used = res.report.get("with_range", 0) - res.report.get("jump_gated", 0)
                rows.append({"kind": "methods", "case": case, "method": m,
                             "detector": det, **sc,
                             "rmse_same_epochs_m": ss.get("rmse_3d_m", float("nan")),
                             "n_same_epochs": ss.get("n_epochs", 0),
                             # throughput is timed by benchmarks/real_localize_throughput.py:
                             # a row holds only what the cell and its rng determine
                             "realtime_ranges_per_s": n_used / log.duration_s,
                             "epochs_no_fix": res.report["epochs_no_fix"],
                             "forced_links": int(res.report.get("forced_links", 0))})
            return rows
        if cell["kind"] == "rssi":
            return self._rssi(cell, config, folder, log, truth)
        # attack replay: the same falsified logs for no detection and both TAD policies
        from ..real.replay import detection_rates_of, replay_attack

        cfg = replace(base, method=cell["method"])
        pol = {"tad": replace(cfg, detector_policy="reputation"),
               "tad-x": replace(cfg, detector_policy="exclude")}
        ckey = (str(folder), cell["method"], cfg)
        if ckey not in _CLEAN:       # shared by the mode/strategy cells of this process
            clean = {"none": _score(localize_log(log, cfg), truth, case)}
            p_f_clean = {}
            for k, c in pol.items():
                rc = localize_log(log, c, detector=TADDetector(config.tad))
                clean[k] = _score(rc, truth, case)
                p_f_clean[k] = detection_rates_of(rc.rep_rows,
                                                  np.zeros(len(log), bool))["p_f"]
            _CLEAN[ckey] = (clean, p_f_clean)
        clean, p_f_clean = _CLEAN[ckey]
        ac = replace(config.attack, mode=cell["mode"], strategy=cell["strategy"])
        rows = []
        for seed in range(config.seeds):
            att, active = replay_attack(log, ac, config.malicious_anchor, rng,
                                        frame_s=config.frame_s,
                                        start_s=config.attack_start_s)
            for k, c in (("none", cfg), *pol.items()):
                res = localize_log(att, c, detector=None if k == "none"
                                   else TADDetector(config.tad))
                sc = _score(res, truth, case)
                rates = detection_rates_of(res.rep_rows, active) if k != "none" else \
                    {"p_d": float("nan"), "p_f": float("nan")}
                rows.append({"kind": "run", "case": case, "method": cell["method"],
                             "mode": cell["mode"], "strategy": cell["strategy"],
                             "run": seed, "seed": seed, "detector": k,
                             "rmse_clean_m": clean[k]["rmse_3d_m"],
                             "p_f_clean": p_f_clean.get(k, float("nan")),
                             "rmse_attack_m": sc["rmse_3d_m"],
                             "median_attack_m": sc["median_3d_m"],
                             "n_epochs": sc["n_epochs"],
                             "p_d": rates["p_d"], "p_f": rates["p_f"],
                             "falsified_messages": int(active.sum()),
                             "forced_links": int(res.report.get("forced_links", 0))})
        for k in ("none", *pol):
            agg = attack_stats([r for r in rows if r["detector"] == k])
            lo, hi = agg.pop("rmse_attack_range_m")
            rows.append({"kind": "attack", "case": case, "method": cell["method"],
                         "mode": cell["mode"], "strategy": cell["strategy"], "detector": k,
                         **agg, "rmse_attack_min_m": lo, "rmse_attack_max_m": hi})
        return rows

    def _rssi(self, cell, config, folder, log, truth) -> list[Row]:
        from ..io.readers import read_hanyang_static
        from ..real.calibrate import fit_path_loss

        env = cell["case"].split("_")[0]          # LOS / NLOS
        static = _root(config) / "static" / f"{env}_height_100.0cm"
        if not static.is_dir():
            return []
        s = read_hanyang_static(static, columns=("RSSI(dBm)",))
        fit = fit_path_loss(s.distance_m, s.values["RSSI(dBm)"], log_base=config.log_base)
        model = fit.ranging_model()
        cfg_r = replace(config.localize, ranges="rssi", range_sigma_m=config.rssi_sigma_m,
                        jump_gate_m=None)
        rows = []
        # ranging error of the two sources against the truth distance at each message
        from ..real.evaluate import Track  # noqa: F401  (documented pairing)

        t_truth = truth[0] * 1e-9
        tz = truth[1] + np.array([0.0, 0.0, 1.0])
        inside = (log.t_s >= t_truth[0]) & (log.t_s <= t_truth[-1])
        ptrue = np.column_stack([np.interp(log.t_s[inside], t_truth, tz[:, k])
                                 for k in range(3)])
        dtrue = np.linalg.norm(ptrue - log.anchor_pos_m[inside], axis=1)
        r_rssi = ranges_of(log, cfg_r, model)[inside]
        r_uwb = log.range_m[inside]
        for src, rr in (("uwb", r_uwb), ("rssi", r_rssi)):
            e = rr - dtrue
            rows.append({"kind": "ranging", "case": cell["case"], "source": src,
                         "median_abs_range_err_m": float(np.median(np.abs(e))),
                         "rms_range_err_m": float(np.sqrt(np.mean(e ** 2))),
                         "p0_dbm": fit.p0_dbm, "n_p": fit.n_p, "sigma_db": fit.sigma_db})
        for m in config.rssi_methods:
            for src in ("uwb", "rssi"):
                cfg = replace(cfg_r if src == "rssi" else config.localize, method=m)
                res = localize_log(log, cfg, ranging=model if src == "rssi" else None)
                rows.append({"kind": "rssi", "case": cell["case"], "method": m,
                             "source": src, **_score(res, truth, cell["case"])})
        return rows

    # ------------------------------------------------------------------ summary
    def summarize(self, rows: list[Row], config) -> dict:
        out: dict = {"methods": {}, "attack": {}, "rssi": {}, "ranging": {}}
        for r in rows:
            if r["kind"] == "methods":
                key = r["method"] if r["detector"] == "none" else \
                    f"{r['method']}+{r['detector']}"
                out["methods"].setdefault(r["case"], {})[key] = {
                    k: r[k] for k in ("rmse_3d_m", "rmse_2d_m", "median_3d_m", "p95_3d_m",
                                      "n_epochs", "rmse_same_epochs_m", "n_same_epochs")
                    if k in r}
            elif r["kind"] == "rssi":
                out["rssi"].setdefault(r["case"], {})[f"{r['method']}:{r['source']}"] = {
                    "rmse_3d_m": r["rmse_3d_m"], "rmse_2d_m": r["rmse_2d_m"],
                    "n_epochs": r["n_epochs"]}
            elif r["kind"] == "ranging":
                out["ranging"].setdefault(r["case"], {})[r["source"]] = {
                    k: r[k] for k in ("median_abs_range_err_m", "rms_range_err_m", "p0_dbm",
                                      "n_p", "sigma_db")}
        groups: dict = {}
        for r in rows:
            if r["kind"] == "run":
                groups.setdefault((r["case"], r["method"], r["mode"], r["strategy"],
                                   r["detector"]), []).append(r)
        for (case, m, mode, strat, det), rs in sorted(groups.items()):
            out["attack"].setdefault(case, {})[f"{m}:{mode}:{strat}:{det}"] = \
                attack_stats(rs)
        return out

    def plot(self, rows: list[Row], summary: dict, out_dir: Path) -> list[Path]:
        from .. import style

        cases = list(summary.get("methods", {}))
        if not cases:
            return []
        fig, axes = style.subplots(1, len(cases), figsize=(6 * len(cases), 4), squeeze=False)
        for ax, case in zip(axes[0], cases):
            tab = summary["methods"][case]
            names = [k for k in tab if not k.startswith("authors")]
            vals = [tab[k]["rmse_3d_m"] for k in names]
            ax.bar(range(len(names)), vals, color=style.COLORS[2])
            for i, who in enumerate(("authors-LS", "authors-ESKF")):
                if who in tab:
                    ax.axhline(tab[who]["rmse_3d_m"], color=style.COLORS[1 + 2 * i],
                               ls=style.LINESTYLES[1 + i], label=f"{who}")
            ax.set_xticks(range(len(names)))
            ax.set_xticklabels(names, rotation=60, ha="right")
            ax.set_ylabel("RMSE 3-D (m), authors' protocol")
            ax.set_title(case)
            ax.set_ylim(0, min(4.0, max(vals) * 1.1))
            ax.legend()
        return [style.save(fig, out_dir, "real_uwb_methods")]
