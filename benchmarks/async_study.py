"""Asynchronous ranging study (issue 19, item 2): trustloc's defaults on simulated TWR logs
built from real flights, against a windowed least squares and the epoch methods.

For every schedule of :data:`SCHEDULES` (round-robin or random TWR at 4.6–20 Hz, 4–12
anchors, random drops, NLOS outliers of +0.5–3 m in 5–20 % of the ranges, per-anchor biases
of 0.1–0.3 m) a log is simulated along a recorded flight
(:func:`trustloc.real.asynclog.simulate_async_log`: EuRoC V1_02 at its own speed, UZH-FPV
indoor_forward_7 at a quarter of its speed, so that both stay within 3 m/s) and localized by

* ``ekf`` — :func:`trustloc.real.pipeline.localize_log` with its defaults (no option);
* ``windowed-lm`` — :func:`trustloc.real.baselines.windowed_lm` (every range of the window);
* ``gn``, ``ls`` — the epoch methods with their defaults (``latest`` association,
  ``max_age_s`` 0.3 s);
* ``authors-ls`` — the Hanyang authors' LS node (3 anchors, 0.3 s).

Each track is scored against its flight interpolated at the epoch times: RMSE 3-D over the
epochs with a fix (``n`` of them), the share of epochs after the method's first fix that have
one, and, for ``ekf``, the RMSE on the epochs where the windowed LM has a fix too (the
same-epoch comparison behind the 25 % target). Seeds are fixed (``--seed``).

Outputs: ``benchmarks/results/async_study.json`` and, with ``--docs``, the block of
``docs/real-data.md`` between the ``async-study`` markers (generated: do not edit by hand).

Usage::

    python benchmarks/async_study.py [--seed 7] [--draws 3] [--docs]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
TRAJ = ROOT.parent / "shared" / "data" / "trajectories"
FLIGHTS = {"euroc": ("euroc_V1_02_medium_gt_200hz.csv", 1.0),
           "uzh": ("uzhfpv_indoor_forward_7_snapdragon_gt_10hz.csv", 4.0)}


def _schedules():
    from trustloc.real.asynclog import AsyncSchedule

    return [
        ("euroc", AsyncSchedule("euroc rr 5 Hz 4 anchors", 4, 5.0, "round-robin", 0.1, 0.05)),
        ("euroc", AsyncSchedule("euroc rr 10 Hz 8 anchors", 8, 10.0, "round-robin", 0.2,
                                0.10)),
        ("euroc", AsyncSchedule("euroc random 20 Hz 12 anchors", 12, 20.0, "random", 0.3,
                                0.20)),
        ("uzh", AsyncSchedule("uzh rr 4.6 Hz 6 anchors", 6, 4.6, "round-robin", 0.1, 0.10,
                              time_scale=4.0)),
        ("uzh", AsyncSchedule("uzh random 10 Hz 6 anchors", 6, 10.0, "random", 0.2, 0.15,
                              time_scale=4.0)),
        ("uzh", AsyncSchedule("uzh rr 20 Hz 12 anchors", 12, 20.0, "round-robin", 0.3, 0.20,
                              time_scale=4.0)),
    ]


METHODS = ("ekf", "windowed-lm", "gn", "ls", "authors-ls")


def _score(res, truth, mask=None):
    t_f, p_f = truth
    ok = res.usable if mask is None else mask
    inside = (res.t_s >= t_f[0]) & (res.t_s <= t_f[-1])
    sel = ok & inside
    ref = np.column_stack([np.interp(res.t_s[sel], t_f, p_f[:, j]) for j in range(3)])
    e = np.linalg.norm(res.position_m[sel] - ref, axis=1)
    first = np.flatnonzero(res.usable)
    after = res.usable[first[0]:].mean() if first.size else 0.0
    return {"rmse_m": float(np.sqrt(np.mean(e ** 2))) if e.size else None, "n": int(e.size),
            "fix_rate_after_start": float(after), "epochs": int(res.t_s.size)}


def _one(flight_traj, flight, sch, rng) -> dict:
    from trustloc.real.asynclog import simulate_async_log
    from trustloc.real.baselines import authors_ls, windowed_lm
    from trustloc.real.pipeline import LocalizeConfig, localize_log

    log, truth, info = simulate_async_log(flight_traj, sch, rng)
    cfg = LocalizeConfig()
    t0 = time.perf_counter()
    res = {"ekf": localize_log(log, cfg),
           "windowed-lm": windowed_lm(log, cfg),
           "gn": localize_log(log, cfg.replace(method="gn")),
           "ls": localize_log(log, cfg.replace(method="ls")),
           "authors-ls": authors_ls(log, cfg)}
    wall = time.perf_counter() - t0
    row = {"ranges": info["ranges"], "duration_s": log.duration_s, "bias_m": info["bias_m"],
           "nlos_ranges": info["nlos_ranges"], "wall_s": wall,
           "ekf_report": {k: v for k, v in res["ekf"].report.items()
                          if k in ("starts", "restarts", "ekf_gated", "auto")},
           "methods": {k: _score(r, truth) for k, r in res.items()}}
    same = res["ekf"].usable & res["windowed-lm"].usable
    a = _score(res["ekf"], truth, same)["rmse_m"]
    b = _score(res["windowed-lm"], truth, same)["rmse_m"]
    row["same_epochs"] = {"n": int(same.sum()), "ekf_rmse_m": a, "windowed_lm_rmse_m": b,
                          "ekf_below_wlm": None if not (a and b) else 1.0 - a / b}
    return row


def _median(vals):
    v = [x for x in vals if x is not None]
    return float(np.median(v)) if v else None


def run(seed: int, draws: int) -> dict:
    from trustloc.mobility.trajectories import load_trajectory

    flights = {k: load_trajectory(TRAJ / f) for k, (f, _) in FLIGHTS.items()}
    out = []
    for i, (flight, sch) in enumerate(_schedules()):
        runs = [_one(flights[flight], flight, sch,
                     np.random.default_rng([seed, i, d])) for d in range(draws)]
        row = {"schedule": sch.name, "flight": flight, "draws": runs,
               "ranges": int(np.median([r["ranges"] for r in runs])),
               "methods": {m: {"rmse_m": _median([r["methods"][m]["rmse_m"] for r in runs]),
                               "fix_rate_after_start": float(np.median(
                                   [r["methods"][m]["fix_rate_after_start"] for r in runs]))}
                           for m in METHODS},
               "same_epochs": {k: _median([r["same_epochs"][k] for r in runs])
                               for k in ("ekf_rmse_m", "windowed_lm_rmse_m")},
               "ekf_below_wlm_min": min((r["same_epochs"]["ekf_below_wlm"] for r in runs
                                         if r["same_epochs"]["ekf_below_wlm"] is not None),
                                        default=None),
               "ekf_below_wlm_draws": [r["same_epochs"]["ekf_below_wlm"] for r in runs]}
        a, b = row["same_epochs"]["ekf_rmse_m"], row["same_epochs"]["windowed_lm_rmse_m"]
        row["same_epochs"]["ekf_below_wlm"] = None if not (a and b) else 1.0 - a / b
        out.append(row)
        print(f"{sch.name}: same epochs ekf {a:.3f} vs wlm {b:.3f}; per draw "
              + ", ".join(f"{100 * x:.0f} %" for x in row["ekf_below_wlm_draws"]
                          if x is not None))
    return {"seed": seed, "draws": draws, "rows": out}


def _fmt(v):
    return "—" if v is None else f"{v:.3f}"


def table(result: dict) -> str:
    head = ("| schedule | ranges | " + " | ".join(f"{m} RMSE (fix %)" for m in METHODS)
            + " | same epochs: ekf / windowed-lm (ekf below) | ekf below, worst draw |")
    lines = [head, "|" + "---|" * (len(METHODS) + 4)]
    for r in result["rows"]:
        cells = [f"{_fmt(r['methods'][m]['rmse_m'])} "
                 f"({100 * r['methods'][m]['fix_rate_after_start']:.0f} %)" for m in METHODS]
        s = r["same_epochs"]
        below = "—" if s["ekf_below_wlm"] is None else f"{100 * s['ekf_below_wlm']:.0f} %"
        worst = "—" if r["ekf_below_wlm_min"] is None else \
            f"{100 * r['ekf_below_wlm_min']:.0f} %"
        lines.append(f"| {r['schedule']} | {r['ranges']} | " + " | ".join(cells)
                     + f" | {_fmt(s['ekf_rmse_m'])} / {_fmt(s['windowed_lm_rmse_m'])} "
                       f"({below}) | {worst} |")
    lines.append("")
    lines.append(f"(Generated by `benchmarks/async_study.py --docs`, seed {result['seed']}, "
                 f"{result['draws']} draws per schedule; medians over the draws of the RMSE "
                 "3-D in m over each method's epochs with a fix; fix % = share of the epochs "
                 "after the method's first fix that have one; 'same epochs': the epochs where "
                 "both ekf and the windowed LM have a fix; every number in "
                 "`benchmarks/results/async_study.json`.)")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--draws", type=int, default=3, help="logs simulated per schedule")
    ap.add_argument("--docs", action="store_true")
    args = ap.parse_args(argv)
    res = run(args.seed, args.draws)
    dest = ROOT / "benchmarks" / "results"
    dest.mkdir(parents=True, exist_ok=True)
    (dest / "async_study.json").write_text(json.dumps(res, indent=2) + "\n")
    if args.docs:
        from trustloc.report.docblocks import replace_marked

        doc = ROOT / "docs" / "real-data.md"
        doc.write_text(replace_marked(doc.read_text(), "async-study", table(res), where=str(doc)))
    print(table(res))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
