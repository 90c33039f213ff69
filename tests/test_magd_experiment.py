"""Tracking simulation (trustloc.sim.tracking) and the magd-step-size experiment."""

import json
from pathlib import Path

import numpy as np
import pytest

from trustloc.errors import ConfigError, InputError
from trustloc.experiments import get
from trustloc.experiments.magd_step_size import ALPHAS, N_ANCHORS
from trustloc.localizer import Localizer
from trustloc.sim.tracking import (
    TrackingScenario,
    find_flight,
    load_flight,
    make_frames,
    run_tracking,
    simulate_tracking,
)

needs_flight = pytest.mark.skipif(find_flight() is None,
                                  reason="UZH-FPV flight file not found (TRUSTLOC_FLIGHT)")

PAPER = json.loads((Path(__file__).parent / "data" / "paper_tab_simuMAGD.json").read_text())


def test_paper_table_matches_the_grid():
    assert "tab:simuMAGD" in PAPER["source"]
    assert [float(k) for k in PAPER["fixed_step_error_m"]] == list(ALPHAS)
    assert len(ALPHAS) == 29 and ALPHAS[0] == 0.1 and ALPHAS[-1] == 2.9


def test_frames_follow_the_scenario(rng):
    sc = TrackingScenario()
    n_a = np.array([5, 12, 40])
    fr = make_frames(sc, n_a, rng)
    T = sc.n_steps
    assert T == 50 and fr.anchor_pos_m.shape == (T, 3, 40, 3)
    np.testing.assert_array_equal(fr.mask.sum(axis=1), n_a)
    # anchors stay inside the 50-m cooperative sphere (shell 1..50 m) around the target
    off = np.linalg.norm(fr.anchor_true_m - fr.target_pos_m[:, :, None], axis=-1)
    assert off.max() <= 50.0 + 1e-9 and off.min() >= 1.0 - 1e-9
    # target speed within tab:setup1's U(0.6, 3.4) m/s
    v = np.linalg.norm(np.diff(fr.target_pos_m, axis=0), axis=-1) / sc.dt_s
    assert v.min() >= 0.6 - 1e-9 and v.max() <= 3.4 + 1e-9
    # σ_p from σ² ~ U(0.1, 3): σ in [0.316, 1.732], constant per anchor over the run
    s = fr.sigma_p_m[:, fr.mask]
    assert s.min() >= np.sqrt(0.1) - 1e-12 and s.max() <= np.sqrt(3.0) + 1e-12
    np.testing.assert_array_equal(s[0], s[-1])
    assert np.all(fr.range_m >= 0)


@needs_flight
def test_real_flight_drives_the_target(rng):
    flight = load_flight()
    fr = make_frames(TrackingScenario(), np.array([8, 8, 8, 8]), rng, flight=flight)
    v = np.linalg.norm(np.diff(fr.target_pos_m, axis=0), axis=-1)
    # UZH-FPV indoor_forward_7: mean speed 4.7 m/s (1-s steps of a curving flight: a bit less)
    assert 2.0 < v.mean() < 6.0 and v.max() < 13.0
    assert not np.allclose(fr.target_pos_m[:, 0], fr.target_pos_m[:, 1])


def test_localizer_step_by_step_equals_simulation(rng):
    sc = TrackingScenario(duration_s=12.0)
    for method, kw in (("magd", {}), ("gd_fixed", {"alpha": 0.4})):
        frames, res = simulate_tracking(sc, [5, 9, 14], np.random.default_rng(7),
                                        method=method, **kw)
        for b in range(3):
            loc = Localizer(method, **kw)
            n = frames.n_anchors[b]
            for k in range(frames.n_steps):
                est = loc.update(frames.anchor_pos_m[k, b, :n], frames.range_m[k, b, :n],
                                 frames.sigma_p_m[k, b, :n])
                np.testing.assert_array_equal(est.position_m, res.position_m[k, b])
        again = run_tracking(frames, Localizer(method, **kw))
        np.testing.assert_array_equal(again.error_m, res.error_m)
        assert res.error_m.shape == (12, 3) and np.all(np.isfinite(res.error_m))


def test_simulation_is_seeded():
    sc = TrackingScenario(duration_s=5.0)
    _, a = simulate_tracking(sc, [6, 7], np.random.default_rng(3))
    _, b = simulate_tracking(sc, [6, 7], np.random.default_rng(3))
    _, c = simulate_tracking(sc, [6, 7], np.random.default_rng(4))
    np.testing.assert_array_equal(a.error_m, b.error_m)
    assert not np.array_equal(a.error_m, c.error_m)


def test_bad_simulation_inputs(rng):
    with pytest.raises(InputError, match="'n_anchors'"):
        make_frames(TrackingScenario(), [0, 5], rng)
    with pytest.raises(InputError, match="'rng'"):
        make_frames(TrackingScenario(), [5], 1)
    with pytest.raises(ConfigError, match="'dt_s'"):
        TrackingScenario(dt_s=0.0)
    with pytest.raises(ConfigError, match="'dt_s' parameter of TrackingScenario must be <= "
                                          "duration_s"):
        TrackingScenario(duration_s=1.0, dt_s=3.0)
    with pytest.raises(InputError, match="'method'"):
        simulate_tracking(TrackingScenario(duration_s=2.0), [5], rng, method="nope")


@needs_flight
def test_experiment_cell_and_summary(tmp_path):
    exp = get("magd-step-size")
    cfg = exp.config(quick=True, sets={"runs": 1})
    cells = exp.cells(cfg)
    assert {c["driver"] for c in cells} == {"synthetic", "real"}
    assert len(exp.cells(exp.config())) > len(cells)
    rows = []
    for i, c in enumerate(cells):
        rows += [dict(r, cell=i) for r in exp.run_cell(c, np.random.default_rng(i), cfg)]
    means = [r for r in rows if r["kind"] == "mean"]
    assert {r["n_anchors"] for r in means} == set(N_ANCHORS)
    assert all(r["failed_steps"] == 0 for r in means)
    s = exp.summarize(rows, cfg)
    json.dumps(s)
    assert list(s["fixed_step_error_m"]) == [f"{a:.1f}" for a in ALPHAS]
    assert np.isfinite(s["magd_error_m"])
    fixed = s["fixed_step_error_m"]
    # the cold start punishes the smallest step: α0 = 0.1 is several times the best
    assert fixed["0.1"] > 2.0 * s["best_fixed_step"]["error_m"]
    assert s["magd_error_m"] < fixed["0.1"]
    assert set(s["real_trajectory"]) >= {"fixed_step_error_m", "magd_error_m"}
    figs = exp.plot(rows, s, tmp_path)
    assert [p.name for p in figs] == ["magd_step_size.png", "magd_step_size_real.png"]
    assert all(p.stat().st_size > 10_000 for p in figs)
