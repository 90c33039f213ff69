"""The documentation: the Sphinx site builds without a warning, and every Python block of
the README and the user guide runs as written.

The site build is skipped when the docs extra (sphinx, myst-parser, numpydoc) is missing;
the test extra includes it, so CI builds the site. A code block preceded by the line
``<!-- not-run -->`` is not run (shell blocks that install packages or name a cluster must
carry it, which the last test checks).
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

#: subprocesses, clusters, browsers or whole experiments: the full suite only
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = [ROOT / "README.md", *sorted((DOCS / "guide").glob("*.md"))]
NOT_RUN = "<!-- not-run -->"
FENCE = re.compile(r"^(?P<marker>" + re.escape(NOT_RUN) + r"\n)?```(?P<lang>[A-Za-z]*)\n"
                   r"(?P<body>.*?)^```\s*$", re.M | re.S)


def blocks(path: Path, lang: str):
    """``(code, runs)`` of every fenced block of ``lang`` in ``path``."""
    text = path.read_text(encoding="utf-8")
    return [(m["body"], m["marker"] is None) for m in FENCE.finditer(text)
            if m["lang"] == lang]


def test_docs_build_without_warnings(tmp_path):
    for mod in ("sphinx", "myst_parser", "numpydoc"):
        pytest.importorskip(mod, reason="the docs extra is not installed: "
                                        "pip install -e '.[docs]'")
    p = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html",
                        "-d", str(tmp_path / "doctrees"), str(DOCS), str(tmp_path / "html")],
                       capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert p.returncode == 0, p.stderr[-4000:]
    assert "WARNING" not in p.stderr, p.stderr[-4000:]
    html = tmp_path / "html"
    for page in ("index", "guide/reproduce", "guide/plugins", "reference/config",
                 "reference/api", "reference/cli"):
        assert (html / f"{page}.html").exists(), page
    config = (html / "reference" / "config.html").read_text(encoding="utf-8")
    assert "log_base" in config and "reading" in config  # generated from the schema
    api = (html / "reference" / "api.html").read_text(encoding="utf-8")
    assert "write_report" in api and "Parameters" in api  # numpydoc sections rendered


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_python_blocks_run(page, tmp_path):
    code = [b for b, runs in blocks(page, "python") if runs]
    if not code:
        pytest.skip(f"{page.name} has no Python block to run")
    script = tmp_path / "blocks.py"
    script.write_text("\n\n".join(code), encoding="utf-8")
    p = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                       timeout=600, cwd=tmp_path)
    assert p.returncode == 0, f"{page.name}: {p.stderr[-3000:]}"


def test_shell_blocks_that_install_or_need_a_cluster_are_marked():
    risky = re.compile(r"pip install|apt-get|tcp://|--scheduler")
    for page in PAGES:
        for body, runs in blocks(page, "bash"):
            if risky.search(body):
                assert not runs, f"{page.name}: mark this block {NOT_RUN}:\n{body}"


def test_every_guide_page_is_in_the_site():
    index = (DOCS / "index.md").read_text(encoding="utf-8")
    for page in (DOCS / "guide").glob("*.md"):
        assert f"guide/{page.stem}" in index, page.name
