"""Benchmark of ``trustloc monitor`` (issue 21, item 6): ingest, API latency under load,
kill-and-restart.

Run: python benchmarks/bench_monitor.py [--messages N] [--load-s S] [--quick]

1. **Ingest** — a synthetic capture of >= 100,000 Open Drone ID messages (the demo swarm,
   20 honest drones and the spoofer, ``trustloc.monitor.demo.write_capture``) replayed at
   ``--speed 0`` with screening into a fresh store, in-process (the monitor's own ingest
   thread code): messages/s of wall time and of CPU time; and a capture of foreign traffic
   only (Beacons without Remote ID), frames/s through the same path.
2. **API under load** — ``trustloc monitor --replay CAPTURE --speed 0`` in a subprocess; while
   it ingests, 50 loopback HTTP clients and 10 WebSocket clients each make one request per
   second (HTTP: health, stats, drones, messages, a track in turn; WebSocket: ``ping`` ->
   ``pong``) for ``--load-s`` seconds: p50 / p99 / max latency, errors.
3. **Kill and restart** — the same replay killed with SIGKILL three times at different
   points and restarted on the same store; its final counts beside an uninterrupted run's.

The machine's load average is recorded beside the numbers: on a shared machine the wall
rates are lower bounds. The JSON record goes to ``benchmarks/records/``.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import os
import re
import signal
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RX = "48.137154,11.576124,520.0"


def _env():
    return {**os.environ, "PYTHONPATH": str(ROOT / "src") + os.pathsep +
            os.environ.get("PYTHONPATH", ""), "PYTHONUNBUFFERED": "1"}


def _counts(db) -> dict:
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=30)
    try:
        out = dict(con.execute("SELECT key, n FROM counts").fetchall())
        for t in ("messages", "flags", "evaluations", "senders"):
            out[f"rows:{t}"] = con.execute(f"SELECT count(*) FROM {t}").fetchone()[0]
        out["duplicates"] = con.execute(
            "SELECT count(*) FROM (SELECT 1 FROM messages GROUP BY source, frame, msg_index "
            "HAVING count(*) > 1)").fetchone()[0]
        row = con.execute("SELECT last_frame, done FROM sources").fetchone()
        out["last_frame"], out["done"] = (row or (0, 0))
        return out
    except sqlite3.OperationalError:
        return {"last_frame": 0, "done": 0}
    finally:
        con.close()


def ingest_rate(cap, db, receiver) -> dict:
    from trustloc.monitor import sources
    from trustloc.monitor.server import Monitor

    mon = Monitor(db, sources.ReplaySource(cap, speed=0), receiver=receiver)
    t0, c0 = time.perf_counter(), time.process_time()
    mon.ingestor.run()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    if mon.ingestor.error:
        raise mon.ingestor.error
    c = mon.store.counts()
    return {"messages": mon.ingestor.messages, "frames": c.get("frames_read", 0),
            "wall_s": round(wall, 3), "cpu_s": round(cpu, 3),
            "messages_per_s_wall": round(mon.ingestor.messages / wall),
            "messages_per_s_cpu": round(mon.ingestor.messages / cpu),
            "frames_per_s_wall": round(c.get("frames_read", 0) / wall),
            "frames_per_s_cpu": round(c.get("frames_read", 0) / cpu),
            "flagged_senders": sorted(s for s, v in mon.ingestor.senders.items()
                                      if "rssi_range" in v["flags"])}


def start_monitor(args, log):
    return subprocess.Popen([sys.executable, "-m", "trustloc", "monitor", *args, "--port",
                             "0"], stdout=log, stderr=subprocess.STDOUT, env=_env())


def wait_url(logfile, proc, timeout=120.0) -> str:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        m = re.search(r"http://127\.0\.0\.1:(\d+)/", Path(logfile).read_text())
        if m:
            return f"http://127.0.0.1:{m.group(1)}"
        if proc.poll() is not None:
            raise RuntimeError(Path(logfile).read_text())
        time.sleep(0.05)
    raise RuntimeError("the monitor printed no URL")


def stop(proc) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


class _Http:
    """A minimal keep-alive HTTP/1.1 GET client on one loopback connection (the load must
    cost the machine little besides the server's own work)."""

    def __init__(self, host: str, port: int):
        self.host, self.port = host, port
        self.reader = self.writer = None

    async def get(self, path: str) -> tuple[int, bytes]:
        if self.writer is None:
            self.reader, self.writer = await asyncio.open_connection(self.host, self.port)
        self.writer.write(f"GET {path} HTTP/1.1\r\nHost: {self.host}\r\n\r\n".encode())
        await self.writer.drain()
        head = await self.reader.readuntil(b"\r\n\r\n")
        lines = head.decode("latin-1").split("\r\n")
        status = int(lines[0].split()[1])
        n = next(int(x.split(":", 1)[1]) for x in lines if x.lower().startswith(
            "content-length:"))
        return status, await self.reader.readexactly(n)

    async def close(self):
        if self.writer is not None:
            self.writer.close()


async def _load(url: str, n_http: int, n_ws: int, seconds: float) -> dict:
    import websockets

    lat_http: list = []
    lat_ws: list = []
    errors: list = []
    host, port = url.split("//")[1].split(":")
    port = int(port)
    paths = ["/api/health", "/api/stats", "/api/drones", "/api/messages?limit=100",
             "/api/messages?msg_type=location&limit=50"]
    first = _Http(host, port)
    st, body = await first.get("/api/drones")
    drones = json.loads(body)
    await first.close()
    if drones:
        paths.append(f"/api/drones/{drones[0]['sender_id']}/track?limit=500")
    t_end = time.monotonic() + seconds
    t_done = [math.inf]                               # when the replay was first seen done

    async def watcher():
        c = _Http(host, port)
        while time.monotonic() < t_end and t_done[0] == math.inf:
            _, body = await c.get("/api/health")
            if json.loads(body).get("replay") == "done":
                t_done[0] = time.monotonic()
            await asyncio.sleep(0.1)
        await c.close()

    async def http_client(i: int):
        c = _Http(host, port)
        k = i
        await asyncio.sleep(i / n_http)               # spread the clients over the second
        nxt = time.monotonic()
        while time.monotonic() < t_end:
            t0 = time.perf_counter()
            started = time.monotonic()
            try:
                code, _ = await c.get(paths[k % len(paths)])
                if code != 200:
                    errors.append(f"{paths[k % len(paths)]}: {code}")
            except Exception as exc:                  # noqa: BLE001 (a benchmark counts it)
                errors.append(repr(exc))
                await c.close()
                c = _Http(host, port)
            lat_http.append((started, time.perf_counter() - t0))
            k += 1
            nxt += 1.0
            await asyncio.sleep(max(0.0, nxt - time.monotonic()))
        await c.close()

    async def ws_client(i: int):
        await asyncio.sleep(i / n_ws)
        try:
            async with websockets.connect(url.replace("http", "ws") + "/ws",
                                          max_size=2**24) as ws:
                await ws.recv()                       # hello
                nxt = time.monotonic()
                while time.monotonic() < t_end:
                    t0 = time.perf_counter()
                    started = time.monotonic()
                    await ws.send("ping")
                    while True:                       # events may come before the pong
                        msg = json.loads(await asyncio.wait_for(ws.recv(), 10.0))
                        if msg.get("type") == "pong":
                            break
                    lat_ws.append((started, time.perf_counter() - t0))
                    nxt += 1.0
                    await asyncio.sleep(max(0.0, nxt - time.monotonic()))
        except Exception as exc:                      # noqa: BLE001
            errors.append(repr(exc))

    await asyncio.gather(watcher(), *[http_client(i) for i in range(n_http)],
                         *[ws_client(i) for i in range(n_ws)])

    def during(v):                                    # requests started while it replayed
        return [lat for t, lat in v if t < t_done[0]]

    every = [lat for _, lat in lat_http + lat_ws]
    return {"http": _pct(during(lat_http)), "ws": _pct(during(lat_ws)),
            "all": _pct(during(lat_http) + during(lat_ws)),
            "all_including_after_replay": _pct(every),
            "replay_seconds_under_load": round(min(t_done[0], t_end) - (t_end - seconds), 2),
            "errors": len(errors), "error_examples": errors[:5]}


def _pct(v) -> dict:
    import numpy as np

    if not v:
        return {"n": 0}
    a = np.asarray(v) * 1000.0
    return {"n": int(a.size), "p50_ms": round(float(np.percentile(a, 50)), 2),
            "p99_ms": round(float(np.percentile(a, 99)), 2),
            "max_ms": round(float(a.max()), 2)}


def api_under_load(cap, tmp: Path, seconds: float, speed: str) -> dict:
    """Latency of the loopback clients; ``http``/``ws``/``all`` count only the requests
    started while the replay was still ingesting (the replay's end is seen by polling
    ``/api/health``), so a replay that ends early cannot flatter the numbers."""
    log = tmp / "load.log"
    with open(log, "w") as fh:
        p = start_monitor(["--replay", str(cap), "--speed", speed, "--db",
                           str(tmp / "load.sqlite"), "--receiver", RX], fh)
        try:
            url = wait_url(log, p)
            res = asyncio.run(_load(url, 50, 10, seconds))
            c = _counts(tmp / "load.sqlite")
            res["replay_done_at_end"] = bool(c.get("done"))
            res["messages_at_end"] = c.get("rows:messages", 0)
            res["load_s"] = seconds
            res["clients"] = {"http": 50, "websocket": 10, "rate_per_client_hz": 1}
        finally:
            stop(p)
    return res


def kill_restart(cap, tmp: Path, n_frames: int, n_kills: int = 3) -> dict:
    ref_db = tmp / "ref.sqlite"
    from trustloc.monitor import sources
    from trustloc.monitor.server import Monitor

    rx = tuple(float(v) for v in RX.split(","))
    Monitor(ref_db, sources.ReplaySource(cap, speed=0), receiver=rx).ingestor.run()
    want = _counts(ref_db)
    db = tmp / "kill.sqlite"
    kills = []
    for attempt in range(n_kills + 1):
        log = tmp / f"kill{attempt}.log"
        with open(log, "w") as fh:
            p = start_monitor(["--replay", str(cap), "--speed", "0", "--db", str(db),
                               "--receiver", RX], fh)
            try:
                wait_url(log, p)
                if attempt < n_kills:
                    target = n_frames * (attempt + 1) // (n_kills + 1)   # 25, 50, 75 %
                    t0 = time.monotonic()
                    while _counts(db)["last_frame"] < target and time.monotonic() - t0 < 120:
                        time.sleep(0.02)
                    os.kill(p.pid, signal.SIGKILL)
                    p.wait(10)
                    c = _counts(db)
                    kills.append({"after_frame": c["last_frame"], "messages": c.get(
                        "rows:messages", 0), "duplicates": c.get("duplicates", 0)})
                    continue
                t0 = time.monotonic()
                while not _counts(db)["done"] and time.monotonic() - t0 < 300:
                    time.sleep(0.2)
            finally:
                stop(p)
    got = _counts(db)
    keys = sorted(set(want) | set(got))
    diff = {k: (want.get(k), got.get(k)) for k in keys if want.get(k) != got.get(k)}
    return {"kills": kills, "uninterrupted": want, "killed_and_restarted": got,
            "differences": diff, "equal": not diff}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--messages", type=int, default=100_000)
    ap.add_argument("--load-s", type=float, default=20.0)
    ap.add_argument("--quick", action="store_true", help="20,000 messages, 8 s of load")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "records"))
    ap.add_argument("--only", nargs="+", choices=["ingest", "api", "kill"],
                    default=["ingest", "api", "kill"])
    a = ap.parse_args(argv)
    if a.quick:
        a.messages, a.load_s = 20_000, 8.0
    sys.path.insert(0, str(ROOT / "src"))
    from trustloc.monitor.demo import Swarm, write_capture

    rec: dict = {"benchmark": "monitor", "utc": time.strftime("%Y-%m-%dT%H:%M:%SZ",
                                                             time.gmtime()),
                 "cpus": os.cpu_count(), "load_average_start": os.getloadavg()}
    with tempfile.TemporaryDirectory(prefix="trustloc-bench-monitor-") as d:
        tmp = Path(d)
        cap = tmp / "swarm.pcap"
        rec["capture"] = write_capture(cap, a.messages, swarm=Swarm(0, n_honest=20))
        rec["capture"]["drones"] = 21
        rx = tuple(float(v) for v in RX.split(","))
        if "ingest" in a.only:
            rec["ingest"] = ingest_rate(cap, tmp / "ingest.sqlite", rx)
            print("ingest:", json.dumps(rec["ingest"]), flush=True)
            other = tmp / "other.pcap"
            _foreign_capture(other, a.messages)
            rec["foreign_traffic"] = ingest_rate(other, tmp / "other.sqlite", rx)
            print("foreign traffic:", json.dumps(rec["foreign_traffic"]), flush=True)
        if "api" in a.only:
            # a replay that outlasts the load: ingest runs at 10-20k messages/s here
            big = tmp / "load.pcap"
            n_load = max(a.messages, int(a.load_s * 25_000))
            rec["api_capture"] = write_capture(big, n_load, swarm=Swarm(2, n_honest=20))
            rec["api_under_load"] = api_under_load(big, tmp, a.load_s, "0")
            print("api:", json.dumps(rec["api_under_load"]), flush=True)
        if "kill" not in a.only:
            return _save(rec, a.out)
        small = tmp / "kill.pcap"
        rec["kill_restart"] = {"capture": write_capture(small, max(20_000, a.messages // 2),
                                                        swarm=Swarm(1, n_honest=20))}
        rec["kill_restart"].update(kill_restart(small, tmp,
                                                rec["kill_restart"]["capture"]["frames"]))
        print("kill/restart equal:", rec["kill_restart"]["equal"],
              rec["kill_restart"]["kills"], flush=True)
    return _save(rec, a.out)


def _save(rec: dict, out_dir) -> int:
    rec["load_average_end"] = os.getloadavg()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    f = out / f"bench-monitor-{time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())}.json"
    f.write_text(json.dumps(rec, indent=2) + "\n")
    print(f"-> {f}")
    return 0


def _foreign_capture(path, n_frames: int) -> None:
    """``n_frames`` Beacons without Remote ID (other Wi-Fi traffic), radiotap pcap."""
    import struct

    from trustloc.monitor.demo import _radiotap_beacon

    frames = [_radiotap_beacon(bytes([2, 0x11, 0, 0, i // 256, i % 256]),
                               f"net-{i}".encode(), -60 - i % 30, 0, None) for i in range(300)]
    with open(path, "wb") as fh:
        fh.write(struct.pack("<IHHiIII", 0xA1B2C3D4, 2, 4, 0, 0, 65535, 127))
        for k in range(n_frames):
            f = frames[k % len(frames)]
            fh.write(struct.pack("<IIII", 1_800_000_000 + k // 1000, (k % 1000) * 1000,
                                 len(f), len(f)) + f)


if __name__ == "__main__":
    sys.exit(main())
