"""trustloc monitor as a process: SIGKILL and restart, and the page in a real Chromium."""

from __future__ import annotations

import os
import re
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("fastapi")
pytest.importorskip("uvicorn")

from trustloc.monitor import sources
from trustloc.monitor.demo import SPOOFER_SERIAL, write_capture
from trustloc.monitor.server import Monitor

SRC = str(Path(__file__).resolve().parents[1] / "src")
RX = "48.137154,11.576124,520.0"


def start(args, log):
    env = {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", ""),
           "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen([sys.executable, "-m", "trustloc", "monitor", *args,
                             "--port", "0"], stdout=log, stderr=subprocess.STDOUT, env=env)


def url_of(logfile, proc, timeout=60.0):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        m = re.search(r"http://127\.0\.0\.1:(\d+)/", Path(logfile).read_text())
        if m:
            return f"http://127.0.0.1:{m.group(1)}"
        if proc.poll() is not None:
            raise AssertionError(Path(logfile).read_text())
        time.sleep(0.1)
    raise AssertionError("no URL printed: " + Path(logfile).read_text())


def store_state(db):
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=10)
    try:
        row = con.execute("SELECT last_frame, done FROM sources").fetchone()
        counts = dict(con.execute("SELECT key, n FROM counts").fetchall())
        tables = {t: con.execute(f"SELECT count(*) FROM {t}").fetchone()[0]
                  for t in ("messages", "flags", "evaluations")}
        dup = con.execute("SELECT count(*) FROM (SELECT frame, msg_index FROM messages "
                          "GROUP BY source, frame, msg_index HAVING count(*) > 1)").fetchone()
        return (row or (0, 0)), counts, tables, dup[0]
    except sqlite3.OperationalError:
        return (0, 0), {}, {}, 0
    finally:
        con.close()


@pytest.mark.slow
def test_sigkill_and_restart_equal_an_uninterrupted_run(tmp_path):
    cap = tmp_path / "swarm.pcap"
    # large enough that a replay at --speed 0 outlasts the polling between the kill points
    # (the ingest runs at ~10^4 messages/s; the store commits in batches)
    frames = write_capture(cap, 120_000, other_frames_per_odid=1)["frames"]
    ref = Monitor(tmp_path / "ref.sqlite", sources.ReplaySource(cap, speed=0),
                  receiver=tuple(float(v) for v in RX.split(",")))
    ref.ingestor.run()
    want = store_state(tmp_path / "ref.sqlite")
    db = tmp_path / "k.sqlite"
    kills = 0
    for attempt in range(12):
        log = tmp_path / f"log{attempt}.txt"
        with open(log, "w") as fh:
            p = start(["--replay", str(cap), "--speed", "0", "--db", str(db),
                       "--receiver", RX], fh)
            try:
                url_of(log, p)
                if attempt < 3:                        # kill at 20, 40 and 60 % of the replay
                    target = frames * (attempt + 1) // 5
                    t0 = time.monotonic()
                    while store_state(db)[0][0] < target and time.monotonic() - t0 < 60:
                        time.sleep(0.02)
                    os.kill(p.pid, signal.SIGKILL)
                    p.wait(10)
                    kills += 1
                    (last, done), _, _, dup = store_state(db)
                    assert dup == 0 and not done
                    continue
                t0 = time.monotonic()
                while not store_state(db)[0][1] and time.monotonic() - t0 < 120:
                    time.sleep(0.2)
                assert p.poll() is None                # a finished replay keeps serving
            finally:
                if p.poll() is None:
                    p.send_signal(signal.SIGINT)
                    try:
                        p.wait(15)
                    except subprocess.TimeoutExpired:
                        p.kill()
                        p.wait(5)
        break
    got = store_state(db)
    assert kills == 3
    assert got[0][1] == 1 and got[3] == 0
    assert got[1] == want[1] and got[2] == want[2], (got, want)


def _chromium():
    chrome = Path("/usr/bin/chromium")
    driver = Path("/usr/bin/chromedriver")
    if not (chrome.exists() and driver.exists()):
        pytest.skip("Debian chromium and chromium-driver are not installed "
                    "(apt-get install chromium chromium-driver)")
    webdriver = pytest.importorskip("selenium.webdriver")
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = str(chrome)
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--window-size=1500,900",
              "--disable-dev-shm-usage"):
        opts.add_argument(a)
    return webdriver.Chrome(service=Service(str(driver)), options=opts)


@pytest.mark.slow
def test_page_in_chromium_shows_the_spoofer_flagged(tmp_path):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait


    log = tmp_path / "demo.txt"
    with open(log, "w") as fh:
        p = start(["--demo", "--speed", "4", "--db", str(tmp_path / "d.sqlite")], fh)
        driver = None
        try:
            url = url_of(log, p)
            driver = _chromium()
            driver.get(url + "/")

            def ghost_flagged(d):
                rows = d.execute_script(       # read at once: the list is redrawn live
                    "return [...document.querySelectorAll('#senders tbody tr')]"
                    ".map(r => [r.className, r.innerText]);")
                bad = [t for c, t in rows if "bad" in c]
                return len(rows) == 7 and len(bad) == 1 and SPOOFER_SERIAL in bad[0] \
                    and "rssi_range" in bad[0]
            WebDriverWait(driver, 60).until(ghost_flagged)
            text = lambda d, i: d.execute_script(f"return document.getElementById('{i}')"
                                                 f".textContent;")
            assert text(driver, "ws") == "live"
            # the page keeps moving: the message count grows
            n0 = text(driver, "health")
            WebDriverWait(driver, 20).until(lambda d: text(d, "health") != n0)
            # the time slider replays the store: early on, the ghost has not been flagged
            # yet but the map still draws
            driver.execute_script("const s = document.getElementById('slider');"
                                  "s.value = 0; s.dispatchEvent(new Event('input'));")
            assert not driver.find_element(By.ID, "live").is_selected()
            logs = [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]
            assert logs == []
            driver.execute_script("document.getElementById('live').click()")
            time.sleep(1.0)
            shot = os.environ.get("TRUSTLOC_MONITOR_SCREENSHOT")
            driver.save_screenshot(shot or str(tmp_path / "monitor.png"))
        finally:
            if driver is not None:
                driver.quit()
            p.send_signal(signal.SIGINT)
            try:
                p.wait(15)
            except subprocess.TimeoutExpired:
                p.kill()


@pytest.mark.slow
def test_example_monitor_replay_runs():
    from test_monitor import SHARED, needs_shared  # noqa: F401

    if SHARED is None or not (SHARED / "odid_wifi_bcn_sample.pcap").exists():
        pytest.skip("shared Remote ID captures not present")
    ex = Path(__file__).resolve().parents[1] / "examples" / "monitor_replay.py"
    p = subprocess.run([sys.executable, str(ex), str(SHARED / "odid_wifi_bcn_sample.pcap")],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    out = p.stdout
    assert "105 messages, replay done" in out and "MFG1A0123456789" in out
    assert "flag rssi_range" in out and "limit above the cap: 422" in out


def _png() -> bytes:
    """A 1×1 grey PNG."""
    import struct
    import zlib

    def chunk(kind, data):
        c = struct.pack(">I", len(data)) + kind + data
        return c + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
    raw = b"\x00\x99\x99\x99"
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 1, 1, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))


@pytest.mark.slow
def test_page_draws_optional_tiles_from_the_users_url(tmp_path, monkeypatch):
    import http.server
    import threading

    png = _png()
    asked: list = []

    class Tiles(http.server.BaseHTTPRequestHandler):
        def do_GET(self):                              # any /{z}/{x}/{y}.png: one image
            asked.append(self.path)
            self.send_response(200)
            self.send_header("Content-Type", "image/png")
            self.send_header("Content-Length", str(len(png)))
            self.end_headers()
            self.wfile.write(png)

        def log_message(self, *a):
            pass

    srv = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Tiles)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    monkeypatch.setenv("TRUSTLOC_MONITOR_TILES",
                       f"http://127.0.0.1:{srv.server_address[1]}/{{z}}/{{x}}/{{y}}.png")
    log = tmp_path / "tiles.txt"
    with open(log, "w") as fh:
        p = start(["--demo", "--speed", "4", "--db", str(tmp_path / "t.sqlite")], fh)
        driver = None
        try:
            url = url_of(log, p)
            driver = _chromium()
            driver.get(url + "/")
            from selenium.webdriver.support.ui import WebDriverWait

            WebDriverWait(driver, 60).until(lambda d: d.execute_script(
                "return window.trustlocMonitor && window.trustlocMonitor.tilesDrawn > 0;"))
            assert asked and all(re.fullmatch(r"/\d+/\d+/\d+\.png", a) for a in asked)
        finally:
            if driver is not None:
                driver.quit()
            p.send_signal(signal.SIGINT)
            p.wait(15)
            srv.shutdown()
