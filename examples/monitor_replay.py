"""Start a replay monitor on a shared Remote ID capture and query its API from Python.

Run: python examples/monitor_replay.py [CAPTURE]   (default: the shared
odid_wifi_bcn_sample.pcap). It starts ``trustloc monitor --replay CAPTURE --speed 0`` on a
free loopback port with a fresh store in a temporary folder, waits until the replay is done,
prints the message counts, each sender with its flags and reasons and a few Location claims,
then stops the monitor. Needs the ``monitor`` extra (FastAPI, uvicorn) and httpx.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]


def main(capture: str | None = None) -> int:
    cap = capture or str(ROOT.parent / "shared" / "data" / "remoteid" /
                         "odid_wifi_bcn_sample.pcap")
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "monitor.log"
        env = {**os.environ, "PYTHONPATH": str(ROOT / "src") + os.pathsep +
               os.environ.get("PYTHONPATH", "")}
        with open(log, "w") as fh:
            proc = subprocess.Popen(
                [sys.executable, "-m", "trustloc", "monitor", "--replay", cap, "--speed", "0",
                 "--db", str(Path(tmp) / "m.sqlite"), "--port", "0",
                 "--receiver", "45.5450,-122.9720,230.0"],
                stdout=fh, stderr=subprocess.STDOUT, env=env)
        try:
            url = None
            for _ in range(600):                      # the monitor prints its URL
                m = re.search(r"(http://127\.0\.0\.1:\d+)/", log.read_text())
                if m:
                    url = m.group(1)
                    break
                if proc.poll() is not None:
                    print(log.read_text(), file=sys.stderr)
                    return 1
                time.sleep(0.1)
            if url is None:
                print("the monitor did not start", file=sys.stderr)
                return 1
            with httpx.Client(base_url=url, timeout=10) as api:
                while api.get("/api/health").json()["replay"] != "done":
                    time.sleep(0.2)
                health = api.get("/api/health").json()
                stats = api.get("/api/stats").json()
                print(f"{health['source']}: {health['messages']} messages, replay "
                      f"{health['replay']}")
                print("by type:", {k: v for k, v in stats["messages"].items() if v})
                print(f"frames: {stats['frames']['read']} read, {stats['frames']['non_odid']} "
                      f"without Remote ID, {stats['frames']['malformed']} malformed")
                for d in api.get("/api/drones").json():
                    print(f"sender {d['sender_id']} ({d['uas_id']}): {d['messages']} messages,"
                          f" reputation {d['reputation']}, at {d['lat_deg']}, {d['lon_deg']}")
                    for check, f in d["flags"].items():
                        print(f"  flag {check} x{f['count']}: {f['reason']}")
                    track = api.get(f"/api/drones/{d['sender_id']}/track",
                                    params={"limit": 3}).json()
                    for p in track["points"]:
                        print(f"  claim t={p['t_s']:.1f} lat={p['lat_deg']} lon={p['lon_deg']}"
                              f" alt={p['alt_m']} m")
                bad = api.get("/api/messages", params={"limit": 5000})
                print("limit above the cap:", bad.status_code, bad.json()["detail"][0]["msg"])
        finally:
            proc.send_signal(signal.SIGINT)
            proc.wait(15)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else None))
