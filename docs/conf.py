"""Sphinx configuration of the trustloc documentation (user guide + API reference).

Build: ``python -m sphinx -W -b html docs docs/_build/html`` (``tests/test_docs.py`` does it
and fails on any warning). Pages are Markdown (MyST); the API reference is generated from
the numpydoc docstrings; the configuration reference (``reference/config.md``) is generated
from the configuration schema (:mod:`trustloc.config`) when the build starts.
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))
sys.path.insert(0, str(HERE.parent / "src"))

project = "trustloc"
author = "trustloc developers"
copyright = "trustloc developers, MIT licence"  # noqa: A001
from trustloc import __version__ as release  # noqa: E402

version = release

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "numpydoc",
    "configref",
]
source_suffix = {".md": "markdown"}
root_doc = "index"
# configuration.md opens the generated reference/config.md (one page); the recorded full run
# is data, not pages
exclude_patterns = ["_build", "figures/*", "img/*", "README.md", "configuration.md",
                    "repro/full-run/**"]
myst_heading_anchors = 3
myst_enable_extensions = ["colon_fence"]
# links to repository files outside docs/ (scripts, data, the README) are not pages of
# this site; MyST reports them as missing references, which is what they are not
suppress_warnings = ["myst.xref_missing"]

autosummary_generate = False  # numpydoc loads autosummary; this site has no stub pages
autodoc_member_order = "bysource"
autodoc_default_options = {"members": True, "undoc-members": False}
autodoc_typehints = "none"  # numpydoc's Parameters sections carry the types
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

html_theme = "alabaster"
html_static_path: list[str] = []
html_theme_options = {"description": "Trustworthy cooperative localization of UAV swarms",
                      "fixed_sidebar": True}
html_sidebars = {"**": ["about.html", "navigation.html", "searchbox.html"]}
