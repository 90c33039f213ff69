"""Screenshots of a reproduction report for the docs (headless Debian chromium + selenium).

usage: python docs/img/screenshots.py RESULTS_DIR [SECTION_ID]

Writes docs/img/report_top.png (the top of RESULTS_DIR/report.html: banner and summary
table) and docs/img/report_section.png (the section SECTION_ID, default magd-step-size).
"""

import sys
from pathlib import Path

from selenium import webdriver
from selenium.webdriver.chrome.service import Service

HERE = Path(__file__).resolve().parent


def main(results: str, section: str = "magd-step-size") -> None:
    page = (Path(results) / "report.html").resolve()
    opts = webdriver.ChromeOptions()
    opts.binary_location = "/usr/bin/chromium"
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
              "--disable-background-networking", "--window-size=1280,1100"):
        opts.add_argument(a)
    drv = webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=opts)
    try:
        drv.get(page.as_uri())
        drv.save_screenshot(str(HERE / "report_top.png"))
        drv.set_window_size(1280, 1500)
        drv.execute_script(f"document.getElementById('{section}').scrollIntoView()")
        drv.save_screenshot(str(HERE / "report_section.png"))
    finally:
        drv.quit()


if __name__ == "__main__":
    main(*sys.argv[1:])
