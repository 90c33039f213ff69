"""The examples in examples/ run and print what the README says they print."""

import subprocess
import sys
from pathlib import Path

import pytest

#: subprocesses, clusters, browsers or whole experiments: the full suite only
pytestmark = pytest.mark.slow

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.mark.parametrize("name", ["live_localizer.py", "custom_detector.py"])
def test_example_runs(name):
    p = subprocess.run([sys.executable, str(EXAMPLES / name)], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stderr
    if name == "custom_detector.py":
        lines = p.stdout.strip().splitlines()
        assert lines[0].split() == ["attack", "none", "tad", "three_sigma"]
        assert len(lines) == 4
    else:
        assert "tad:" in p.stdout and "none:" in p.stdout
