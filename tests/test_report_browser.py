"""The reproduction report, opened in headless Chromium (Debian's ``chromium`` package).

Checks what a reader sees: every image decodes and is displayed, the page logs no console
error and makes no network request, every experiment id and every paper label of
``trustloc list`` has its section, and a screenshot is not blank.

The report is built from a fixture folder the test writes (one summary.json and one figure
per registered experiment), so the test takes seconds. Skipped with the reason when Chromium,
chromedriver or selenium is missing, except under ``CI=true``, where that fails the test
(``.ci/run`` installs Chromium with apt when it is missing).
"""

from __future__ import annotations

import json
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

#: subprocesses, clusters, browsers or whole experiments: the full suite only
pytestmark = pytest.mark.slow

CHROMIUM = shutil.which("chromium") or ("/usr/bin/chromium"
                                        if Path("/usr/bin/chromium").exists() else None)
DRIVER = shutil.which("chromedriver") or ("/usr/bin/chromedriver"
                                          if Path("/usr/bin/chromedriver").exists() else None)


def _need_browser():
    try:
        import selenium  # noqa: F401
    except ImportError:
        missing = "the selenium package (pip install -e '.[test]')"
    else:
        missing = None
    if CHROMIUM is None:
        missing = "Debian's chromium (apt-get install -y chromium chromium-driver)"
    elif DRIVER is None:
        missing = "chromedriver (apt-get install -y chromium-driver)"
    if missing is None:
        return
    if os.environ.get("CI") == "true":
        pytest.fail(f"CI=true but {missing} is missing; .ci/run should install it")
    pytest.skip(f"browser test needs {missing}")


def _fixture_run(tmp_path: Path) -> tuple[Path, dict]:
    """A folder shaped like `trustloc reproduce --quick` output, for every experiment."""
    from trustloc import style
    from trustloc.experiments import all_experiments

    fig, ax = style.subplots(figsize=(4, 2.5))
    x = np.linspace(0, 1, 20)
    ax.plot(x, x**2, label="ours", **style.series(1))
    style.mark_paper(ax, 0.5, label="paper")
    style.draw_crlb(ax, x, 0.5 * x**2, label="√CRLB (m)")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("error (m)")
    ax.legend()
    png = style.save(fig, tmp_path / "_fig", "figure")
    exps = all_experiments()
    for eid, cls in exps.items():
        d = tmp_path / "run" / eid
        d.mkdir(parents=True)
        summary = {"mean_error_m": 1.23, "curve_m": [0.1 * i for i in range(12)],
                   "p_d": float("nan"),
                   "_meta": {"experiment": eid, "paper_label": cls.paper_label,
                             "title": cls.title, "seed": 0, "quick": True, "n_cells": 1,
                             "trustloc_version": "test"}}
        (d / "summary.json").write_text(json.dumps(summary), encoding="utf-8")
        shutil.copy(png, d / f"{eid.replace('-', '_')}.png")
    return tmp_path / "run", exps


@pytest.fixture(scope="module")
def driver():
    _need_browser()
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
              "--disable-background-networking", "--disable-component-update",
              "--disable-sync", "--no-first-run", "--window-size=1280,1600"):
        opts.add_argument(a)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL", "performance": "ALL"})
    drv = webdriver.Chrome(service=Service(DRIVER), options=opts)
    try:
        yield drv
    finally:
        drv.quit()


def test_report_in_chromium(driver, tmp_path):
    from trustloc.report import write_report

    run, exps = _fixture_run(tmp_path)
    page = write_report(run, timings={e: {"wall_s": 0.1, "n_cells": 1, "n_resumed": 0}
                                      for e in exps})
    driver.get(page.resolve().as_uri())
    driver.execute_script("return document.readyState")

    imgs = driver.execute_script(
        "return Array.from(document.images).map(i => ({src: i.src.slice(0, 22),"
        " complete: i.complete, w: i.naturalWidth, h: i.naturalHeight,"
        " shown: i.getBoundingClientRect().width, display: getComputedStyle(i).display}))")
    assert len(imgs) == len(exps), "one figure per experiment in the fixture"
    for im in imgs:
        assert im["src"].startswith("data:image/png"), im  # embedded, no file or network
        assert im["complete"] and im["w"] > 0 and im["h"] > 0, im  # decoded
        assert im["shown"] > 0 and im["display"] != "none", im  # displayed

    errors = [e for e in driver.get_log("browser") if e["level"] in ("SEVERE", "ERROR")]
    assert errors == [], errors
    requests = []
    for entry in driver.get_log("performance"):
        msg = json.loads(entry["message"])["message"]
        if msg.get("method") == "Network.requestWillBeSent":
            url = msg["params"]["request"]["url"]
            if not url.startswith(("file:", "data:")):
                requests.append(url)
    assert requests == [], requests  # self-contained: nothing fetched

    sections = driver.execute_script(
        "return Array.from(document.querySelectorAll('section.exp')).map(s =>"
        " [s.id, s.getAttribute('data-paper-labels'), s.querySelector('h2').innerText])")
    ids = {s[0] for s in sections}
    assert set(exps) <= ids
    labels_on_page = " ".join(f"{s[1]} {s[2]}" for s in sections)
    for eid, cls in exps.items():
        for label in re.findall(r"[A-Za-z]+:[A-Za-z0-9_\-]+", cls.paper_label):
            assert label in labels_on_page, (eid, label)
    banner = driver.execute_script(
        "const b = document.getElementById('quick-banner');"
        " return b ? [b.innerText, b.getBoundingClientRect().top] : null")
    assert banner is not None and "fewer Monte-Carlo repetitions" in banner[0]
    assert banner[1] < 400  # at the top, seen without scrolling

    shot = tmp_path / "shot.png"
    assert driver.save_screenshot(str(shot))
    import matplotlib.image as mpimg

    px = mpimg.imread(shot)[..., :3]
    assert px.shape[0] > 200 and px.shape[1] > 200
    assert px.std() > 0.05, "screenshot is blank"
    assert (px.mean(axis=-1) < 0.5).mean() > 0.005, "no dark text pixels in the screenshot"
