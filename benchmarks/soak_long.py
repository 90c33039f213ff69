"""The long soak: ``trustloc.bench.soak.soak_run`` with every window written as it ends.

``python benchmarks/soak_long.py [--steps 100000] [--uav 1000] [--windows 50]
[--out benchmarks/records/soak_long.jsonl]`` — one JSON line per window (plus a first line
with the run's settings and the machine's load average), appended and flushed as each
window ends, so an interrupted run keeps every finished window. ``trustloc bench --only
soak`` gives the same figures as a table at the end of the run.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

from trustloc.bench.soak import soak_run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--uav", type=int, default=1000)
    ap.add_argument("--windows", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--reacquire", default=None,
                    help="the Localizer's lost-track policy (e.g. gn; default none)")
    ap.add_argument("--out", type=Path, default=Path("benchmarks/records/soak_long.jsonl"))
    a = ap.parse_args()
    a.out.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    with a.out.open("a", encoding="utf-8") as fh:
        def line(obj):
            fh.write(json.dumps(obj) + "\n")
            fh.flush()

        line({"start_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(t0)),
              "steps": a.steps, "n_uav": a.uav, "windows": a.windows, "seed": a.seed,
              "threads": a.threads, "reacquire": a.reacquire, "loadavg": os.getloadavg()})

        def progress(i, w):
            line({"window": i, "elapsed_s": round(time.time() - t0, 1),
                  "loadavg": os.getloadavg(), **w})

        soak_run(a.uav, a.steps, windows=a.windows, seed=a.seed, threads=a.threads,
                 progress=progress, reacquire=a.reacquire)
        line({"done_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
              "elapsed_s": round(time.time() - t0, 1)})


if __name__ == "__main__":
    main()
