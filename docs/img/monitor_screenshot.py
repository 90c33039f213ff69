"""Screenshot of ``trustloc monitor`` on a replayed shared capture (docs/monitor.md).

Run: python docs/img/monitor_screenshot.py [OUT.png]. Needs Debian's chromium and
chromium-driver and selenium. The demo screenshot (monitor_demo.png) is taken by
tests/test_monitor_slow.py with TRUSTLOC_MONITOR_SCREENSHOT=docs/img/monitor_demo.png.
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

ROOT = Path(__file__).resolve().parents[2]


def main(out: str) -> int:
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    cap = ROOT.parent / "shared" / "data" / "remoteid" / "odid_wifi_bcn_sample.pcap"
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "log"
        env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
        with open(log, "w") as fh:
            p = subprocess.Popen([sys.executable, "-m", "trustloc", "monitor", "--replay",
                                  str(cap), "--speed", "0", "--db", str(Path(tmp) / "m.sqlite"),
                                  "--port", "0", "--receiver", "45.5450,-122.9720,230.0"],
                                 stdout=fh, stderr=subprocess.STDOUT, env=env)
        try:
            url = None
            while url is None and p.poll() is None:
                m = re.search(r"(http://127\.0\.0\.1:\d+)/", log.read_text())
                url = m.group(1) if m else None
                time.sleep(0.1)
            time.sleep(3.0)                       # the replay (21 frames) is done by then
            opts = webdriver.ChromeOptions()
            opts.binary_location = "/usr/bin/chromium"
            for a in ("--headless=new", "--no-sandbox", "--disable-gpu",
                      "--window-size=1500,760"):
                opts.add_argument(a)
            d = webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=opts)
            try:
                d.get(url + "/")
                time.sleep(3.0)
                d.save_screenshot(out)
            finally:
                d.quit()
        finally:
            p.send_signal(signal.SIGINT)
            p.wait(15)
    print(f"-> {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else
                  str(ROOT / "docs" / "img" / "monitor_replay.png")))
