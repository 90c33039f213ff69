"""Smoke tests of the example scripts for each main use (examples/*.py): each runs and prints
what its docstring promises. (live_localizer.py and custom_detector.py: tests/test_examples.py.)
"""

import subprocess
import sys
from pathlib import Path

import pytest

#: subprocesses, clusters, browsers or whole experiments: the full suite only
pytestmark = pytest.mark.slow

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

CASES = {
    "reproduce_report.py": ["[ranging-error]", "[crlb-coverage]", "paper 6.00", "report: "],
    "custom_scenario.py": ["no_attack", "random_bias", "spatial-distribution, 12 anchors"],
    "localize_real_data.py": ["RMSE 3-D", "page: "],
    "custom_estimator.py": ["trimmed_ls", "bias   20 m", "report: "],
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_example_runs(name, tmp_path):
    p = subprocess.run([sys.executable, str(EXAMPLES / name)], capture_output=True, text=True,
                       timeout=600, cwd=tmp_path)
    assert p.returncode == 0, p.stderr[-3000:]
    assert "Traceback" not in p.stderr
    for needle in CASES[name]:
        assert needle in p.stdout, (needle, p.stdout)
    for line in p.stdout.splitlines():
        if line.startswith(("report: ", "page: ")):
            page = Path(line.split(": ", 1)[1])
            assert page.exists() and "data:image/png;base64," in page.read_text()


def test_trimmed_ls_resists_one_biased_link():
    """The estimator of custom_estimator.py does what the guide says (independent check)."""
    import importlib.util

    import numpy as np

    import trustloc
    from trustloc import plugins

    spec = importlib.util.spec_from_file_location("custom_estimator",
                                                  EXAMPLES / "custom_estimator.py")
    mod = importlib.util.module_from_spec(spec)
    rng = np.random.default_rng(5)
    anchors = rng.uniform(-30.0, 30.0, (400, 10, 3))
    ranges = np.linalg.norm(anchors, axis=-1)            # exact ranges, target at the origin
    ranges[:, 0] += 20.0
    try:
        spec.loader.exec_module(mod)                     # registers the two plug-ins
        pos = trustloc.estimate(anchors, ranges, method="trimmed_ls").position_m
    finally:  # keep the registries as the other tests see them
        plugins.registry("experiment").remove("my-trimmed-ls")
        plugins.registry("estimator").remove("trimmed_ls")
    # with exact ranges on the other nine links, dropping the biased one recovers the origin
    assert np.median(np.linalg.norm(pos, axis=-1)) < 1e-6
    ls = trustloc.estimate(anchors, ranges, method="ls").position_m
    assert np.median(np.linalg.norm(ls, axis=-1)) > 1.0
