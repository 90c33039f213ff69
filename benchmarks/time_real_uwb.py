#!/usr/bin/env python
"""Time the full ``real-uwb`` study and save a record beside the ``trustloc bench`` ones.

Usage::

    python benchmarks/time_real_uwb.py [--workers 2] [--out benchmarks/records]

Runs ``trustloc run real-uwb --workers W --out TMP`` (the package defaults: 10 draws per
attacked row) once to warm numba's cache, then ``--repeats`` timed runs in fresh
processes, and writes ``bench-real-uwb-<UTC time>.json`` in the ``trustloc bench`` record
format: one row with the median wall time against the target (30 s on 2 cores, issue 19),
the CPU seconds of the run, the draws per attacked row read from the run's own
``summary.json``, and the machine with its load average at the start and at the end. The
generated block ``<!-- gen:bench bench-real-uwb-... real-uwb -->`` of docs/real-data.md
shows it.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from trustloc import bench  # noqa: E402

#: issue 19, item 8: the full study in 30 s or less on 2 cores
TARGET_S = 30.0


def _run(workers: int, out: Path) -> tuple[float, float]:
    """Wall and CPU seconds (children) of one ``trustloc run real-uwb``."""
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "trustloc", "run", "real-uwb", "--workers",
                    str(workers), "--out", str(out)], check=True, env=env,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--out", default=str(ROOT / "benchmarks" / "records"), metavar="DIR")
    args = p.parse_args(argv)
    meta = bench.machine_info()
    walls, cpus = [], []
    with tempfile.TemporaryDirectory() as tmp:
        _run(args.workers, Path(tmp) / "warm")            # numba's cache, the data read
        for k in range(max(1, args.repeats)):
            w, c = _run(args.workers, Path(tmp) / f"r{k}")
            walls.append(w)
            cpus.append(c)
        summary = json.loads((Path(tmp) / "r0" / "real-uwb" / "summary.json")
                             .read_text(encoding="utf-8"))
    draws = [v["runs"] for tab in summary.get("attack", {}).values() for v in tab.values()]
    # an attacked row is a case × method × mode × strategy; each has one entry per detector
    n_rows = len({(case, key.rsplit(":", 1)[0]) for case, tab in summary.get("attack",
                                                                            {}).items()
                  for key in tab})
    n_det = len({key.rsplit(":", 1)[1] for tab in summary.get("attack", {}).values()
                 for key in tab})
    meta["load_average_at_end"] = list(os.getloadavg())
    meta["date_utc"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    wall = statistics.median(walls)
    span = (f"{min(draws)}" if min(draws) == max(draws) else f"{min(draws)}–{max(draws)}") \
        if draws else "no"
    row = {"figure": f"real-uwb full study, --workers {args.workers}, {n_rows} attacked "
                     f"rows × {n_det} detector settings × {span} draws: wall time",
           "value": wall, "unit": "s", "baseline": None, "baseline_value": None,
           "ratio": None, "target": f"<= {TARGET_S:.0f} s on 2 cores",
           "meets_target": bool(wall <= TARGET_S), "wall_s_runs": walls,
           "cpu_s_median": statistics.median(cpus),
           "draws_per_attacked_row": [min(draws), max(draws)] if draws else None,
           "attacked_rows": n_rows, "detector_settings": n_det}
    report = {"quick": False, "config": {"workers": args.workers, "repeats": args.repeats},
              "meta": meta,
              "benchmarks": {"real-uwb": {
                  "name": "real-uwb", "title": "the full real-uwb study",
                  "available": True, "rows": [row],
                  "notes": [f"median of {len(walls)} runs after one warm-up run; "
                            f"{n_rows} attacked rows, each with {n_det} detector "
                            f"settings of {min(draws) if draws else 0} draws or more"]}}}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    path = out / f"bench-real-uwb-{stamp}.json"
    path.write_text(json.dumps(report, indent=2, default=bench._json_default) + "\n",
                    encoding="utf-8")
    print(f"{path}: {wall:.1f} s wall (runs {', '.join(f'{w:.1f}' for w in walls)}), "
          f"{row['cpu_s_median']:.1f} s CPU, draws per attacked row "
          f"{row['draws_per_attacked_row']}, load {meta['load_average_at_start'][0]:.2f} at "
          f"the start, {meta['load_average_at_end'][0]:.2f} at the end")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
