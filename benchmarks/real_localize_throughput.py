"""Throughput of ``localize`` on the real Hanyang UWB cases: ranges per second of solve time,
and its ratio to the rate at which the log delivered them (its real time).

Run: python benchmarks/real_localize_throughput.py [DATA_DIR] [--json FILE]  (default: the
checkout's shared data). Each method is run twice; the second (warm) run is reported.
``--json FILE`` also writes the numbers (the record ``docs/real-data.md``'s table is
generated from, ``benchmarks/records/real-localize-throughput-*.json``). The machine's
1-minute load average is printed beside the numbers: on a shared machine they are lower
bounds.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

from trustloc.data import find
from trustloc.detectors import make_detector
from trustloc.io.readers import read_hanyang_uwb
from trustloc.real.pipeline import LocalizeConfig, localize_log

METHODS = ("ls", "gn", "magd", "ls-h", "gn-h", "ekf", "ekf-h")


def main(argv):
    out = None
    if "--json" in argv:
        i = argv.index("--json")
        out, argv = Path(argv[i + 1]), argv[:i] + argv[i + 2:]
    root = Path(argv[1]) if len(argv) > 1 else find("measurements/uwb-hanyang")
    if root is None:
        print("no Hanyang data (give DATA_DIR)")
        return 1
    case = root / "dynamic" / "LOS_Trajectory_A_Case_1"
    log = read_hanyang_uwb(case)
    print(f"{case.name}: {len(log)} messages over {log.duration_s:.1f} s "
          f"({len(log) / log.duration_s:.1f} ranges/s real time); load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    print(f"{'method':<12}{'solve s':>9}{'ranges/s':>11}{'x real time':>13}")
    rec = {"benchmark": "real-localize-throughput", "case": case.name, "messages": len(log),
           "duration_s": log.duration_s, "cpus": os.cpu_count(),
           "load_average_start": list(os.getloadavg()),
           "utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "methods": {}}
    for m in METHODS:
        for det in (None, "tad"):
            cfg = LocalizeConfig(method=m, height_m=1.0)
            for _ in range(2):
                t0 = time.perf_counter()
                res = localize_log(log, cfg, detector=make_detector(det) if det else None)
                wall = time.perf_counter() - t0
            n = res.report["with_range"] - res.report["jump_gated"]
            rate = n / res.report["solve_s"]
            name = m + ("+tad" if det else "")
            print(f"{name:<12}{wall:>9.2f}{rate:>11.0f}{rate / (n / log.duration_s):>13.0f}")
            rec["methods"][name] = {"solve_s": res.report["solve_s"], "wall_s": wall,
                                    "ranges": n, "ranges_per_s": rate,
                                    "times_real_time": rate / (n / log.duration_s)}
    rec["load_average_end"] = list(os.getloadavg())
    if out is not None:
        out.write_text(json.dumps(rec, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
