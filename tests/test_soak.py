"""Soak, short version: a long Localizer run keeps flat memory (no timing is asserted)."""

from __future__ import annotations

import math

import pytest

from trustloc import bench
from trustloc.bench.soak import soak_run
from trustloc.errors import ConfigError


@pytest.fixture(scope="module")
def soak():
    # 400 measured steps of a 100-UAV swarm (MAGD + TAD, every UAV a target), 4 windows
    return soak_run(100, 400, windows=4, warmup_steps=20, seed=5)


@pytest.mark.slow
def test_state_and_objects_stay_flat(soak):
    w = soak["windows"]
    assert len(w) == 4 and w[-1]["step_end"] == 400
    # the tracker and detector tables have a fixed size: any growth is a leak
    assert len({x["state_bytes"] for x in w}) == 1 and w[0]["state_bytes"] > 0
    # objects tracked by the garbage collector: generous tolerance (+2 %, +2,000)
    assert w[-1]["gc_objects"] <= 1.02 * w[0]["gc_objects"] + 2000


def test_resident_memory_stays_flat(soak):
    w = soak["windows"]
    if math.isnan(w[0]["rss_mb"]):
        pytest.skip("no /proc/self/statm on this platform")
    # generous: a leak of one 1 kB array per UAV and step would add ~30 MB here
    assert w[-1]["rss_mb"] - w[0]["rss_mb"] < 20.0


def test_every_uav_keeps_neighbours(soak):
    # the stationary random-waypoint start: neighbourhoods neither empty nor crowd out
    nb = [x["mean_neighbors"] for x in soak["windows"]]
    assert 5.0 < min(nb) and max(nb) < 40.0
    assert all(x["usable_fraction"] > 0.5 for x in soak["windows"])


def test_soak_is_a_named_benchmark_with_a_steps_option():
    assert "soak" in bench.BENCHES and "soak" not in bench.NAMES   # never in the default run
    with pytest.raises(ConfigError, match="'--steps' option must be a positive integer"):
        bench.run(only=["soak"], steps=0)
