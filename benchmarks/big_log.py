"""Memory and speed of ``trustloc localize`` on a large measurement log (issue 22, item 7).

Writes a ~50 MB log (773,000 rows: one target flying for 2.15 h among 12 anchors at
100 ranges/s, exact ranges plus noise) with the project's own writer
(:func:`trustloc.io.log.write_log`), then runs ``trustloc localize`` on it in a child
process under ``/usr/bin/time -v`` and reports wall time, peak resident memory, its ratio to
the file size, and the read rate (``meta.json``'s ``read_s``).

Run::

    python benchmarks/big_log.py [--rows 773000] [--src SRC] [--record]

``--src`` runs another checkout's ``src`` (the "before" numbers, e.g. ``/work/main/src``);
``--record`` appends the result to ``benchmarks/records/big_log-<UTC>.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def make_log(path: Path, rows: int, seed: int = 0) -> Path:
    """A synthetic log of ``rows`` messages written by trustloc's own writer."""
    from trustloc.io.log import MeasurementLog, write_log

    rng = np.random.default_rng(seed)
    anchors = rng.uniform([-50, -50, 0], [50, 50, 10], size=(12, 3)).round(3)
    t = np.arange(rows) * 0.01 + 1.7e9          # Unix time, 100 messages/s
    k = np.arange(rows) % 12
    tgt = np.column_stack([20 * np.cos(t / 60), 20 * np.sin(t / 60), 1.5 + 0 * t])
    rng_m = np.linalg.norm(tgt - anchors[k], axis=1) + rng.normal(0, 0.1, rows)
    rssi = -40 - 20 * np.log10(np.maximum(rng_m, 0.5)) + rng.normal(0, 2, rows)
    log = MeasurementLog(t, np.full(rows, "tag"), np.array([f"A{i}" for i in k]),
                         anchors[k], rng_m.round(6), rssi.round(2), np.full(rows, 0.05))
    return write_log(log, path)


def run_localize(log: Path, out: Path, src: str | None) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = src or str(HERE.parent / "src")
    cmd = ["/usr/bin/time", "-v", sys.executable, "-m", "trustloc", "localize", str(log),
           "--out", str(out), "--no-plot", "--quiet"]
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(f"localize failed ({r.returncode}): {r.stderr[-2000:]}")
    peak_kb = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", r.stderr).group(1))
    meta = json.loads((out / "meta.json").read_text())
    return {"wall_s": round(wall, 2), "peak_rss_mb": round(peak_kb / 1024, 1),
            "read_s": round(meta["read_s"], 3), "rows": meta["log"]["rows"],
            "reader": meta["log"].get("reader", "csv")}


_READ = """
import json, resource, sys, time
t = time.perf_counter(); c = time.process_time()
from trustloc.io.log import read_log
lg = read_log(sys.argv[1])
print(json.dumps({"read_wall_s": time.perf_counter() - t, "read_cpu_s": time.process_time() - c,
                  "read_peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "reader": lg.report.get("reader", "csv")}))
"""


def measure_read(log: Path, src: str | None, repeat: int = 3) -> dict:
    """``read_log`` alone in a fresh process (imports included), best of ``repeat``."""
    env = dict(os.environ)
    env["PYTHONPATH"] = src or str(HERE.parent / "src")
    runs = []
    for _ in range(repeat):
        r = subprocess.run([sys.executable, "-c", _READ, str(log)], capture_output=True,
                           text=True, env=env, check=True)
        runs.append(json.loads(r.stdout))
    best = min(runs, key=lambda x: x["read_wall_s"])
    return {k: (round(v, 3) if isinstance(v, float) else v) for k, v in best.items()}


def tiny_baseline(src: str | None) -> float:
    """Peak RSS (MB) of the same ``localize`` on a 400-row log: the command's fixed cost."""
    with tempfile.TemporaryDirectory() as d:
        log = make_log(Path(d) / "tiny.csv", 400)
        return run_localize(log, Path(d) / "out", src)["peak_rss_mb"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--label", default="", help="a name for the record (before/after)")
    ap.add_argument("--rows", type=int, default=773_000)
    ap.add_argument("--src", default=None, help="the src folder of the checkout to run")
    ap.add_argument("--log", default=None, help="reuse this log instead of writing one")
    ap.add_argument("--record", action="store_true")
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as d:
        log = Path(a.log) if a.log else make_log(Path(d) / "big.csv", a.rows)
        size_mb = log.stat().st_size / 2 ** 20
        res = run_localize(log, Path(d) / "out", a.src)
        res.update(measure_read(log, a.src))
        res["tiny_log_peak_rss_mb"] = tiny_baseline(a.src)
    try:
        import pyarrow
        pa = pyarrow.__version__
    except ImportError:
        pa = None
    res.update({"file_mb": round(size_mb, 1),
                "peak_over_file": round(res["peak_rss_mb"] / size_mb, 2),
                "read_mb_per_s": round(size_mb / max(res["read_s"], 1e-9), 1),
                "read_alone_mb_per_s_wall": round(size_mb / res["read_wall_s"], 1),
                "read_alone_mb_per_s_cpu": round(size_mb / res["read_cpu_s"], 1),
                "read_alone_peak_over_file": round(res["read_peak_rss_mb"] / size_mb, 2),
                "peak_above_tiny_over_file": round(
                    (res["peak_rss_mb"] - res["tiny_log_peak_rss_mb"]) / size_mb, 2),
                "src": a.src or "this checkout", "label": a.label, "pyarrow": pa,
                "load_average_1min": round(os.getloadavg()[0], 2),
                "cpus": os.cpu_count()})
    print(json.dumps(res, indent=2))
    if a.record:
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        p = HERE / "records" / f"big_log-{a.label or 'run'}-{stamp}.json"
        p.write_text(json.dumps(res, indent=2) + "\n")
        print(f"-> {p}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
