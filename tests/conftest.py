import os

os.environ.setdefault("MPLBACKEND", "Agg")
import numpy as np
import pytest

import trustloc  # noqa: E402,F401  (sets the shared NUMBA_CACHE_DIR before numba loads)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


# the runner's test experiment (tests/_exp_fixture.py, "selftest-sweep") is imported by name
# in worker processes and subprocesses: make tests/ importable there as it is here
_TESTS_DIR = os.path.dirname(os.path.abspath(__file__))
os.environ["PYTHONPATH"] = os.pathsep.join(
    p for p in (_TESTS_DIR, os.environ.get("PYTHONPATH", "")) if p)


@pytest.fixture
def selftest_experiment():
    """The registered runner test experiment's module (registers ``selftest-sweep``)."""
    import _exp_fixture

    return _exp_fixture
