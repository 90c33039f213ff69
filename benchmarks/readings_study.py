"""Readings study (issue 10): every experiment under the package defaults and under each
alternative reading of an ambiguous passage, with the paper's claims re-judged.

For each reading (a set of field values of the parameter classes that declare it, e.g.
``MAGDParams.gradient = "l2"``) the script finds, in every registered experiment's
configuration tree, the fields of those classes and runs the experiment with the dotted-key
overrides (``run_experiment(id, sets=...)``). An experiment none of whose fields the reading
changes is not rerun: its configuration is the defaults', so the defaults' run is its
result (recorded under ``unaffected``); every experiment whose configuration a reading
changes is run under it — no value is carried over from another reading. Every run is
judged by the claims declared beside each experiment (its ``claims.json``), and the
paper-vs-ours tables
(``tab:simuMAGD``, ``tab:performAD``, ``tab:performTP``) are built from the summaries, with the
mean absolute deviation from the paper per reading.

Outputs: ``--json`` (every number; default ``benchmarks/results/readings_study.json``) and,
with ``--docs``, ``docs/repro/readings.md`` (the tables, generated — do not edit by hand) and
the blocks of ``docs/reproduction.md`` between the ``readings-study`` and ``readings-items``
markers. The study the docs are generated from is recorded in :data:`RECORD`
(``benchmarks/records/readings-study-20261224.json``: pass it as ``--json`` to rerun or
extend it; runs already in it with the same overrides are not rerun, and each run's cells
resume from ``--out``); ``benchmarks/refresh_docs.py`` rewrites the pages from it without
running anything, and ``tests/test_docblocks.py`` checks them against it.

Usage::

    python benchmarks/readings_study.py [--quick] [--readings a,b] [--experiments x,y]
                                        [--workers 1] [--out results/readings] [--docs]
                                        [--json benchmarks/records/readings-study-*.json]

Cost (full, one worker on the project's 2-core machine): see the header of the generated
page (each run's wall time is recorded).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from readings_report import TABLES, write_docs  # noqa: E402  (sibling module, one way)

#: per-experiment overrides that keep the study affordable (documented in the output)
BASE_SETS = {
    # the paper's five columns only (the robust baselines do not depend on any reading here
    # and dominate the cost), no log10 noise scenario
    "detector-comparison": {"detectors": ["none", "recursive", "tad", "wdoc", "twdoc"],
                            "noise_scenarios": ["paper"]},
}
BASE_SETS.update({
    # fewer Monte-Carlo runs than the experiments' defaults (2000 / 300): the study runs
    # every reading, and these two dominate its cost
    "attack-effectiveness": {"n_runs": 500},
    "optimal-attack": {"n_runs": 100, "rp_runs": 20},
    # the paper's setting only (30 % malicious, natural-log noise): the 10 % share and the
    # log10 scenario are reported by the experiment itself, not by a claim
    "reputation-propagation": {"shares": [0.3], "noise_scenarios": ["paper"]},
    "tad-sensitivity": {"runs": 10},
    "threshold-sweep": {"runs": 10},
})
QUICK_SETS: dict = {}
#: extra overrides of an experiment under the alternative readings (not the defaults): fewer
#: runs, and only the columns a TAD-only reading can change (the others are shown as "–")
_DC_HALF = {"blocks": 2}
_DC_TAD = {"blocks": 2, "detectors": ["none", "recursive", "tad"]}
READING_SETS = {
    ("detector-comparison", "before"): _DC_HALF,
    ("detector-comparison", "gradient=l2"): _DC_HALF,
    ("detector-comparison", "manipulation_hold=per_frame"): _DC_HALF,
    ("detector-comparison", "cdf=one_sided"): _DC_TAD,
    ("detector-comparison", "exclusion"): _DC_TAD,
    ("detector-comparison", "attack_start=1"): _DC_TAD,
    ("detector-comparison", "exclusion+gradient=l2"): _DC_TAD,
    ("optimal-attack", "before"): {"n_runs": 50, "rp_runs": 10},
}
#: experiments whose configuration a reading changes in a field their simulation never
#: reads, so the reading cannot move them (their result is the defaults'): jamming is
#: simulated by crlb-attacks alone, manipulation by none of the stalking studies (bias mode)
_NO_JAMMING = ("attack-effectiveness", "detector-comparison", "optimal-attack",
               "reputation-propagation", "tad-sensitivity", "threshold-sweep", "rp-gain-map")
CANNOT_MOVE = {"jamming=zero_mean": _NO_JAMMING,
               "manipulation_hold=per_frame": ("reputation-propagation", "rp-gain-map")}
#: experiments outside the study: they test no claim of the paper (real measurements)
EXCLUDED = ("real-uwb",)
#: experiments run under the defaults only
DEFAULTS_ONLY = ("rp-gain-map", "real-uwb")
#: the recorded study the generated pages come from (``--json`` to write another)
RECORD = ROOT / "benchmarks" / "records" / "readings-study-20261224.json"


@dataclasses.dataclass(frozen=True)
class Reading:
    """A named alternative: ``{(class name, field): value}``."""

    name: str
    doc: str
    values: dict
    item: str   # issue-10 item ("1".."6", or "before")


def readings() -> list[Reading]:
    return [
        Reading("before", "the defaults before this study: MAGD gradient l2 (alg:MAGD as "
                "printed), TAD one-sided CDF, ADMM slack-change stopping",
                {("MAGDParams", "gradient"): "l2", ("TADParams", "cdf_reading"): "one_sided",
                 ("ADMMParams", "stopping"): "slack_change"}, "before"),
        Reading("gradient=l2", "MAGD's descent direction as printed in alg:MAGD / eq:MAGDref "
                "(residual-weighted, an L2 loss)", {("MAGDParams", "gradient"): "l2"}, "1"),
        Reading("gradient=l1", "MAGD's descent direction: sub-gradient of the L1 loss of "
                "eq:optimize / Sec. V-C", {("MAGDParams", "gradient"): "l1"}, "1"),
        Reading("cdf=one_sided", "TAD's ξ = Φ(Ê/σ^f)", {("TADParams", "cdf_reading"):
                                                        "one_sided"}, "2"),
        Reading("cdf=two_sided", "TAD's ξ = 2Φ(Ê/σ^f) − 1 (CDF of the folded error Ê)",
                {("TADParams", "cdf_reading"): "two_sided"}, "2"),
        Reading("exclusion", "TAD excludes links flagged at their latest evaluation and "
                "attacks start after the first estimate (detection live from the first "
                "attacked step)", {("TADParams", "exclude_flagged"): True,
                                   ("SecurityScenario", "attack_start_step"): 1}, "3"),
        Reading("exclusion+gradient=l2", "the exclusion reading with MAGD's printed L2 "
                "gradient", {("TADParams", "exclude_flagged"): True,
                             ("SecurityScenario", "attack_start_step"): 1,
                             ("MAGDParams", "gradient"): "l2"}, "3"),
        Reading("attack_start=1", "attacks start after the first estimate only",
                {("SecurityScenario", "attack_start_step"): 1}, "3"),
        Reading("exclude_flagged", "TAD excludes links flagged at their latest evaluation "
                "only (attacks from the first step, as by default)",
                {("TADParams", "exclude_flagged"): True}, "3"),
        Reading("manipulation_hold=per_frame", "each attacker's manipulation offset held for a "
                "frame of 10 steps", {("AttackConfig", "manipulation_hold"): "per_frame"}, "4"),
        Reading("jamming=zero_mean", "jamming range offset zero-mean, same variance as the "
                "printed U(0, σ̃_J²)", {("AttackConfig", "jamming_reading"): "zero_mean"}, "4"),
        Reading("scaled=stretched", "scaled CRLB: s applied to every altitude difference "
                "(the FIM of the stretched geometry)",
                {("CrlbAltitudeConfig", "scaled_reading"): "stretched",
                 ("SpatialDistributionConfig", "scaled_reading"): "stretched"}, "5"),
        Reading("admm=slack_change", "LN-1's ADMM stops on the former slack-change rule",
                {("ADMMParams", "stopping"): "slack_change"}, "6"),
    ]


# ------------------------------------------------------------------------------------------
# configuration trees
# ------------------------------------------------------------------------------------------
def _walk(cfg, prefix=""):
    """(dotted path, owner object, field name) of every field of a Config tree."""
    for f in dataclasses.fields(cfg):
        v = getattr(cfg, f.name)
        path = f"{prefix}{f.name}"
        yield path, cfg, f.name
        if dataclasses.is_dataclass(v) and not isinstance(v, type):
            yield from _walk(v, path + ".")


def reading_sets(cfg, reading: Reading) -> dict:
    """The dotted-key overrides of ``reading`` that change ``cfg`` (empty: unaffected)."""
    out = {}
    for path, owner, name in _walk(cfg):
        key = (type(owner).__name__, name)
        if key in reading.values and getattr(owner, name) != reading.values[key]:
            out[path] = reading.values[key]
    return out


def _exp_config(exp, sets):
    return exp.config(sets=sets or None)


# ------------------------------------------------------------------------------------------
# running
# ------------------------------------------------------------------------------------------
def run_one(exp_id: str, sets: dict, out: Path, workers: int, quick: bool) -> tuple[dict, float]:
    from trustloc.runner.sweep import run_experiment

    t0 = time.time()
    run_experiment(exp_id, quick=quick, out=str(out), quiet=True, plot=False,
                   workers=workers, sets=sets or None)
    s = json.loads((out / exp_id / "summary.json").read_text())
    return s, time.time() - t0


def assess(exp_id: str, summary: dict, folder: Path | None = None) -> dict:
    """The claims of one run: its ``claims.json`` (decided on its per-run rows), else
    evaluated on the folder's results (:func:`trustloc.report.text.run_claims`)."""
    from trustloc.experiments import overall
    from trustloc.report.text import run_claims

    entries = run_claims(exp_id, summary, folder)
    return {"claims": [{"id": c["id"], "label": c["label"], "text": c["text"],
                        "status": c["verdict"], "estimate": c["estimate"], "se": c["se"],
                        "reason": c["reason"]} for c in entries],
            "overall": overall(entries)[0]}


# ------------------------------------------------------------------------------------------
# main
# ------------------------------------------------------------------------------------------
def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--readings", default="")
    ap.add_argument("--experiments", default="")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", default=str(ROOT / "results" / "readings"))
    ap.add_argument("--json", default=str(ROOT / "benchmarks" / "results" /
                                          "readings_study.json"))
    ap.add_argument("--docs", action="store_true", help="rewrite the generated docs")
    ap.add_argument("--collect", action="store_true",
                    help="run nothing: record the summaries already in --out")
    ap.add_argument("--reverse", action="store_true", help="readings in reverse order")
    ap.add_argument("--skip-defaults", action="store_true")
    ap.add_argument("--strength", action="store_true",
                    help="also the manipulation law x strength study (no detection)")
    args = ap.parse_args(argv)

    from trustloc.config import fingerprint
    from trustloc.experiments.catalog import all_experiments, get

    exps = [e for e, cls in all_experiments().items() if cls.config_class is not None
            and e not in EXCLUDED]
    if args.experiments:
        exps = [e for e in exps if e in args.experiments.split(",")]
    rds = readings()
    if args.readings:            # in the order given (the first ones first)
        by_name = {r.name: r for r in rds}
        rds = [by_name[n] for n in args.readings.split(",") if n in by_name]
    out = Path(args.out) / ("quick" if args.quick else "full")
    jpath = Path(args.json)
    data = json.loads(jpath.read_text()) if jpath.is_file() else {}
    key = "quick" if args.quick else "full"
    store = data.setdefault(key, {"runs": {}})

    def save():
        jpath.parent.mkdir(parents=True, exist_ok=True)
        jpath.write_text(json.dumps(data, indent=1, default=float))

    order = ([] if args.skip_defaults else [("defaults", None)]) + \
        [(r.name, r) for r in (reversed(rds) if args.reverse else rds)]
    for name, reading in order:
        for exp_id in exps:
            exp = get(exp_id)
            base = dict(BASE_SETS.get(exp_id, {}))
            if args.quick:
                base.update(QUICK_SETS.get(exp_id, {}))
            rs = reading_sets(_exp_config(exp, base), reading) if reading else {}
            if reading and (not rs or exp_id in DEFAULTS_ONLY
                            or exp_id in CANNOT_MOVE.get(name, ())):
                # the reading leaves this experiment's configuration as it is: its result
                # is the defaults' run itself (recorded as such, never another reading's)
                store.setdefault("unaffected", {}).setdefault(name, [])
                if exp_id not in store["unaffected"][name]:
                    store["unaffected"][name].append(exp_id)
                continue
            sets = {**base, **rs, **READING_SETS.get((exp_id, name), {})}
            rec_key = f"{exp_id}|{name}"
            if rec_key in store["runs"] and store["runs"][rec_key]["sets"] == \
                    json.loads(json.dumps(sets)):
                continue
            print(f"{exp_id:24s} {name:28s} ...", end=" ", flush=True)
            # one folder per effective configuration: readings that leave an experiment's
            # configuration identical (e.g. "before" and "gradient=l2" for MAGD alone)
            # resume the same cells
            fp = fingerprint(_exp_config(exp, sets))[:12]
            if args.collect:
                path = out / exp_id / fp / exp_id / "summary.json"
                if not path.is_file():
                    continue
                s, dt = json.loads(path.read_text()), float("nan")
            else:
                s, dt = run_one(exp_id, sets, out / exp_id / fp, args.workers, args.quick)
            rec = {"sets": sets, "seconds": round(dt, 1), "config_fp": fp,
                   **assess(exp_id, s, out / exp_id / fp / exp_id)}
            for table, (tid, fn) in TABLES.items():
                if tid == exp_id:
                    rec["table"] = {"id": table, "cells": fn(s)}
            rec["summary_keys"] = extract(exp_id, s)
            store["runs"][rec_key] = rec
            print(f"{dt:6.1f} s  {rec.get('overall', '')}", flush=True)
            save()
    if args.strength:
        strength_study(store, out, args, save)
    if args.docs:
        refresh(store, out)
        save()

        try:
            source = jpath.resolve().relative_to(ROOT).as_posix()
        except ValueError:
            source = str(jpath)
        write_docs(data[key], rds, quick=args.quick, source=source)


#: manipulation law x strength, no detection (item 4a): which reproduces 2.76 / 3.06 m
STRENGTH_SIGMA_M2 = (25.0, 100.0, 200.0, 600.0)
STRENGTH_READINGS = (("zero_mean", "per_step"), ("zero_mean", "per_frame"))


def strength_study(store, out, args, save):
    from trustloc.config import fingerprint
    from trustloc.experiments.catalog import get

    exp = get("detector-comparison")
    st = store.setdefault("strength", {})
    for law, hold in STRENGTH_READINGS:
        for s2 in STRENGTH_SIGMA_M2:
            k = f"{law}|{hold}|{s2:g}"
            if k in st:
                continue
            sets = {"detectors": ["none"], "noise_scenarios": ["paper"],
                    "attack_rows": ["no_attack", "coordinated_manipulation",
                                    "random_manipulation"],
                    "attack.manipulation_reading": law, "attack.manipulation_hold": hold,
                    "attack.sigma_m2": s2, "blocks": 2}
            fp = fingerprint(exp.config(sets=sets))[:12]
            s, dt = run_one("detector-comparison", sets, out / "strength" / fp, args.workers,
                            args.quick)
            e = s["error_m"]
            st[k] = {"law": law, "hold": hold, "sigma_m2": s2, "seconds": round(dt, 1),
                     "coordinated_manipulation": e["coordinated_manipulation"]["none"],
                     "random_manipulation": e["random_manipulation"]["none"],
                     "no_attack": e["no_attack"]["none"]}
            print(f"strength {k:40s} {dt:6.1f} s  coord {st[k]['coordinated_manipulation']:.2f}"
                  f" rand {st[k]['random_manipulation']:.2f}", flush=True)
            save()


def refresh(store: dict, out: Path) -> None:
    """Re-judge every recorded run from its summary.json with the current claims registry
    and tables (the verdicts never come from a stored state)."""
    for rec_key, rec in store["runs"].items():
        exp_id = rec_key.split("|")[0]
        path = out / exp_id / rec["config_fp"] / exp_id / "summary.json"
        if not path.is_file():
            continue
        s = json.loads(path.read_text())
        rec.update(assess(exp_id, s, path.parent))
        for table, (tid, fn) in TABLES.items():
            if tid == exp_id:
                rec["table"] = {"id": table, "cells": fn(s)}
        rec["summary_keys"] = extract(exp_id, s)


def extract(exp_id: str, s: dict) -> dict:
    """The few numbers of a summary that the study reports beside the claims."""
    pick = {
        "detector-comparison": ("detection", "falsified_share"),
        "threshold-sweep": ("optimal_threshold", "baseline_error_m"),
        "attack-effectiveness": ("bias", "manipulation"),
        "optimal-attack": ("bias", "manipulation"),
        "crlb-attacks": ("claims",),
        "crlb-altitude": ("scaled_by_reading", "scaled_reading"),
        "spatial-distribution": ("degradation_ratio", "mean_error_m",
                                 "scaled_below_every_method"),
        "magd-step-size": ("best_fixed_step", "magd_error_m", "magd_gain_over_best_fixed",
                           "magd_error_by_n_anchors_m", "best_fixed_error_by_n_anchors_m"),
        "reputation-propagation": ("error_se_m",),
        "tad-sensitivity": (),
    }.get(exp_id, ())
    return {k: s[k] for k in pick if k in s}


if __name__ == "__main__":
    main()
