"""The compiled loops of ``localize_log`` against its Python loops (issue 19, item 8).

The oracle (``tests/_pipeline_oracle.py``) runs the same ``localize_log`` with every loop in
Python: a ``Localizer`` call per epoch, an ``AsyncTracker`` call per range, the jump gate
one range at a time. Both paths do the same arithmetic in the same order, so the tracks,
statuses, detector rows and counts agree to rounding (most of them bit for bit; the
compiled TAD takes Φ from libm's erf/erfc, scipy from its own).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from _pipeline_oracle import jump_gate_reference, python_loops

from trustloc.detectors.tad import TADDetector, TADParams
from trustloc.errors import InputError
from trustloc.real import pipeline
from trustloc.real._fast import epochs_latest, jump_gate
from trustloc.real.asynclog import AsyncSchedule, simulate_async_log
from trustloc.real.pipeline import LocalizeConfig, localize_log

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "measurements" / "uwb-hanyang"
needs_data = pytest.mark.skipif(not DATA.is_dir(), reason="Hanyang UWB data not present")
CASES = ("LOS_Trajectory_A_Case_1", "NLOS_Trajectory_A_Case_1")
#: the methods with a compiled loop (epoch methods without a detector; all but gd, the height
#: methods and the tracker also with TAD)
PLAIN = ("ls", "wls", "l1", "gd", "gn", "magd", "ls-h", "gn-h", "ekf", "ekf-h")
WITH_TAD = ("ls", "wls", "l1", "gn", "magd", "ls-h", "gn-h", "ekf", "ekf-h")
#: position agreement (m): rounding only
ATOL_M = 1e-9


def _flight(seconds: float, height: float = 1.5):
    from trustloc.mobility.trajectories import Trajectory

    t = np.arange(0.0, seconds, 0.1)
    pos = np.c_[4 * np.cos(t / 6), 4 * np.sin(t / 6), height + 0.4 * np.sin(t / 9)]
    return Trajectory(t, pos, name="circle", source="test")


def _async_log(kind: str, rate: float, n_anchors: int, seconds: float, seed: int):
    sch = AsyncSchedule("test", n_anchors, rate, kind, 0.15, 0.15)
    log, _, _ = simulate_async_log(_flight(seconds), sch, np.random.default_rng(seed))
    return log


def _both(log, cfg, detector=None, **kw):
    fast = localize_log(log, cfg, detector=detector() if detector else None, **kw)
    with python_loops():
        slow = localize_log(log, cfg, detector=detector() if detector else None, **kw)
    return fast, slow


def _assert_same(fast, slow):
    np.testing.assert_array_equal(fast.t_s, slow.t_s)
    np.testing.assert_array_equal(fast.status, slow.status)
    np.testing.assert_allclose(fast.position_m, slow.position_m, rtol=0, atol=ATOL_M)
    assert set(fast.rep_rows) == set(slow.rep_rows)
    for k in fast.rep_rows:
        a, b = np.asarray(fast.rep_rows[k]), np.asarray(slow.rep_rows[k])
        assert a.shape == b.shape, k
        if a.dtype.kind == "f":
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-12, err_msg=k)
        else:
            np.testing.assert_array_equal(a, b, err_msg=k)
    keys = set(fast.report) | set(slow.report)
    for k in keys - {"solve_s"}:
        fa, sl = fast.report.get(k), slow.report.get(k)
        if isinstance(fa, list):
            np.testing.assert_allclose(fa, sl, rtol=0, atol=1e-9, err_msg=k)
        else:
            assert fa == sl, k


def _cfg(method, **kw):
    return LocalizeConfig(method=method, height_m=1.5 if method.endswith("-h") else None,
                          **kw)


@pytest.mark.parametrize("kind,rate,n_anchors", [("round-robin", 20.0, 8), ("random", 8.0, 6)])
@pytest.mark.parametrize("method", PLAIN)
def test_compiled_equals_python_on_simulated_async_logs(kind, rate, n_anchors, method):
    log = _async_log(kind, rate, n_anchors, 90.0, seed=3)
    fast, slow = _both(log, _cfg(method, max_age_s=1.0))
    assert fast.usable.any()
    _assert_same(fast, slow)


@pytest.mark.parametrize("method", WITH_TAD)
@pytest.mark.parametrize("policy", ["reputation", "exclude"])
def test_compiled_tad_equals_python_tad_under_attack(method, policy):
    """A replayed bias attack on the simulated log (TAD flags, penalises, forces links)."""
    from trustloc.attacks import AttackConfig
    from trustloc.real.replay import replay_attack

    log = _async_log("round-robin", 20.0, 6, 60.0, seed=5)
    att, _ = replay_attack(log, AttackConfig(mode="bias", strategy="random", rate=0.7,
                                             bias_m=6.0, sigma_m2=600.0),
                           log.anchors()[0], np.random.default_rng(1), frame_s=1.0)
    fast, slow = _both(att, _cfg(method, max_age_s=1.0, detector_policy=policy),
                       TADDetector)
    assert fast.rep_rows["flagged"].any()
    _assert_same(fast, slow)


@pytest.mark.parametrize("method", ["ls", "wls", "l1", "gn"])
def test_compiled_static_tad_is_the_python_loop_bit_for_bit(method):
    """ls, wls, l1 and gn with TAD (one compiled loop over the estimators' kernels): on six
    anchors under attack, where the estimators differ, the tracks, statuses and detector
    rows are the Python loop's bit for bit, and so is the count of forced links."""
    from trustloc.attacks import AttackConfig
    from trustloc.real.replay import replay_attack

    log = _async_log("round-robin", 20.0, 6, 60.0, seed=7)
    att, _ = replay_attack(log, AttackConfig(mode="bias", strategy="random", rate=0.5,
                                             bias_m=4.0, sigma_m2=400.0),
                           log.anchors()[1], np.random.default_rng(2), frame_s=1.0)
    for policy in ("reputation", "exclude"):
        fast, slow = _both(att, _cfg(method, max_age_s=1.0, detector_policy=policy),
                           TADDetector)
        assert fast.usable.sum() > 300 and fast.rep_rows["flagged"].any()
        assert fast.status.tobytes() == slow.status.tobytes()
        assert fast.position_m.tobytes() == slow.position_m.tobytes()
        for k in slow.rep_rows:
            assert fast.rep_rows[k].tobytes() == np.asarray(slow.rep_rows[k]).tobytes(), k
        assert fast.report["forced_links"] == slow.report["forced_links"]


@pytest.mark.parametrize("params", [TADParams(order="after"),
                                    TADParams(exclude_flagged=True),
                                    TADParams(cdf_reading="one_sided",
                                              update_reading="printed",
                                              branch_reading="printed")])
@pytest.mark.parametrize("method", ["ls", "wls", "l1", "gn", "magd", "gn-h", "ekf"])
def test_compiled_tad_follows_every_reading(params, method):
    log = _async_log("random", 10.0, 6, 60.0, seed=11)
    fast, slow = _both(log, _cfg(method, max_age_s=1.0), lambda: TADDetector(params))
    _assert_same(fast, slow)


def test_tracker_options_and_calibrated_biases_follow_the_python_loop():
    log = _async_log("round-robin", 12.0, 6, 90.0, seed=2)
    bias = {a: 0.1 * k for k, a in enumerate(log.anchors())}
    for cfg in (_cfg("ekf", bias="fixed"), _cfg("ekf", clip_sigma=None, long_gate_chi2=None),
                _cfg("ekf-h", lever_arm_m=(0.1, 0.0, -0.2)), _cfg("ekf", init_window_s=0.5)):
        fast, slow = _both(log, cfg, anchor_bias=bias)
        _assert_same(fast, slow)


@pytest.mark.parametrize("method", ["ekf", "ls", "l1"])
def test_other_detectors_keep_the_python_loop(method):
    """A detector that is not a plain TAD runs per range (per epoch) in Python (its calls
    are seen)."""
    calls = []

    class Counting(TADDetector):
        def weights(self, state, links, ctx):
            calls.append(1)
            return super().weights(state, links, ctx)

    log = _async_log("round-robin", 20.0, 6, 30.0, seed=4)
    fast = localize_log(log, _cfg(method, max_age_s=1.0), detector=Counting())
    assert len(calls) > 100
    with python_loops():
        slow = localize_log(log, _cfg(method, max_age_s=1.0), detector=Counting())
    _assert_same(fast, slow)


@needs_data
@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("method,tad", [(m, False) for m in PLAIN] + [(m, True)
                                                                      for m in WITH_TAD])
def test_compiled_equals_python_on_the_hanyang_cases(case, method, tad):
    from trustloc.io.readers import read_hanyang_uwb

    log = read_hanyang_uwb(DATA / "dynamic" / case)
    cfg = LocalizeConfig(method=method, height_m=1.0)
    fast, slow = _both(log, cfg, TADDetector if tad else None)
    assert fast.usable.sum() > 500
    _assert_same(fast, slow)


def test_jump_gate_equals_its_reference():
    rng = np.random.default_rng(0)
    n = 5000
    a = rng.integers(0, 5, n)
    t = np.sort(rng.uniform(0, 100, n))
    r = 5 + np.cumsum(rng.normal(0, 0.2, n)) * 0.1 + np.where(rng.random(n) < 0.1, 3.0, 0.0)
    r[rng.random(n) < 0.02] = np.nan
    for cfg in (LocalizeConfig(), LocalizeConfig(jump_gate_m=0.2, jump_gate_max=2),
                LocalizeConfig(jump_gate_m=None)):
        for tt in (None, t):
            np.testing.assert_array_equal(jump_gate(a, r, cfg, tt),
                                          jump_gate_reference(a, r, cfg, tt))


def test_latest_association_equals_the_searchsorted_form():
    rng = np.random.default_rng(1)
    t = np.sort(rng.uniform(0, 50, 800))
    t[100:103] = t[100]                                   # equal stamps
    a = rng.integers(0, 4, t.size)
    cfg = LocalizeConfig(max_age_s=0.4)
    grid = t[0] + cfg.epoch_s * np.arange(int((t[-1] - t[0]) / cfg.epoch_s) + 1)
    held = epochs_latest(t, a, 4, cfg.max_age_s, grid)
    with python_loops():
        g2, ref = pipeline._epochs_latest(t, a, 4, cfg, float(t[0]), float(t[-1]))
    np.testing.assert_array_equal(grid, g2)
    np.testing.assert_array_equal(held, ref)
    assert epochs_latest(t[::-1], a, 4, cfg.max_age_s, grid) is None   # unsorted: refused


def test_gd_sequential_is_the_localizer_step_by_step():
    from trustloc.estimators.gd import gd_sequential
    from trustloc.localizer import Localizer

    rng = np.random.default_rng(3)
    B, N = 40, 6
    truth = np.c_[np.linspace(0, 5, B), np.zeros(B), np.full(B, 1.0)]
    anc = rng.uniform(-10, 10, (B, N, 3))
    r = np.linalg.norm(anc - truth[:, None], axis=-1) + rng.normal(0, 0.1, (B, N))
    m = rng.random((B, N)) < 0.85
    m[:3] = False                                         # no fix before the fourth step
    est = gd_sequential(anc, r, mask=m)
    loc = Localizer("gd")
    for k in range(B):
        e = loc.update(anc[k], r[k], np.zeros(N), mask=m[k])
        assert e.status == est.status[k]
        if e.usable:
            np.testing.assert_array_equal(est.position_m[k], e.position_m)


def test_gn_sequential_is_the_localizer_step_by_step():
    from trustloc.estimators.gn import gn_sequential
    from trustloc.localizer import Localizer
    from trustloc.real.solvers import ConstantErrorTable

    rng = np.random.default_rng(2)
    B, N = 60, 6
    truth = np.c_[np.linspace(0, 5, B), np.zeros(B), np.full(B, 1.0)]
    anc = rng.uniform(-10, 10, (B, N, 3))
    r = np.linalg.norm(anc - truth[:, None], axis=-1) + rng.normal(0, 0.1, (B, N))
    m = rng.random((B, N)) < 0.85
    m[5] = False                                          # an epoch without a fix
    est = gn_sequential(anc, r, sigma_m=0.1, mask=m)
    loc = Localizer("gn", error_table=ConstantErrorTable(0.0, 0.1))
    for k in range(B):
        e = loc.update(anc[k], r[k], np.zeros(N), mask=m[k])
        assert e.status == est.status[k]
        if e.usable:
            np.testing.assert_allclose(est.position_m[k], e.position_m, rtol=0, atol=1e-9)
    with pytest.raises(InputError):
        gn_sequential(anc[None], r[None])                 # one sequence only
    bad = r.copy()
    bad[3, 0] = np.nan
    with pytest.raises(InputError):
        gn_sequential(anc, bad)


def test_a_non_finite_anchor_position_is_a_clear_error():
    from dataclasses import replace

    log = _async_log("round-robin", 20.0, 6, 20.0, seed=6)
    pos = log.anchor_pos_m.copy()
    pos[7, 1] = np.nan
    bad = replace(log, anchor_pos_m=pos)
    for method in ("ls", "gn", "gn-h", "ekf"):
        with pytest.raises(InputError, match="anchor positions must be finite"):
            localize_log(bad, _cfg(method))


@pytest.mark.parametrize("height", [None, 1.2])
def test_compiled_window_fix_equals_the_trackers(height):
    """Windows of 3–12 anchors with NLOS outliers (the drop-the-worst loop), a bias vector
    and degenerate draws: the compiled fix is the tracker's, bit for bit or both None."""
    from trustloc.real import _fast
    from trustloc.real.tracker import window_fix

    rng = np.random.default_rng(8)
    fixes = 0
    for _ in range(300):
        n = int(rng.integers(3, 13))
        anc = rng.uniform(-8, 8, (n, 3))
        if rng.random() < 0.1:
            anc[:, 2] = 1.0                                   # coplanar anchors
        p = np.r_[rng.uniform(-5, 5, 2), 1.2 if height else rng.uniform(0, 3)]
        r = np.linalg.norm(anc - p, axis=1) + rng.normal(0, 0.1, n)
        r += np.where(rng.random(n) < 0.2, rng.uniform(0.5, 3.0, n), 0.0)   # NLOS
        bias = rng.uniform(0.0, 0.3, n)
        need = 3 if height else 4
        kw = {"need": need, "sigma_m": 0.1, "height_m": height, "bias_m": bias}
        a, b = window_fix(anc, r, **kw), _fast.window_fix(anc, r, **kw)
        assert (a is None) == (b is None)
        if a is not None:
            fixes += 1
            np.testing.assert_array_equal(a, b)
    assert fixes > 100


def test_magd_sequential_is_the_localizer_step_by_step():
    """magd_sequential carries MAGD's state over the rows exactly as Localizer("magd")
    does when fed one row per step (rows without links skipped, state kept)."""
    from trustloc.errors import InputError
    from trustloc.estimators.magd import MAGDParams, magd_sequential
    from trustloc.localizer import Localizer

    rng = np.random.default_rng(11)
    E, N = 120, 7
    A = rng.uniform(-30, 30, (E, N, 3))
    truth = np.cumsum(rng.normal(0, 0.3, (E, 3)), axis=0)
    R = np.linalg.norm(A - truth[:, None], axis=-1) + rng.normal(0, 0.5, (E, N))
    M = rng.random((E, N)) < 0.8
    M[5] = False
    M[9, :4] = False                                   # too few links: TOO_FEW, state kept
    S = np.full((E, N), 0.5)
    loc = Localizer("magd", n_ids=N)
    mu, sig = np.zeros((E, N)), np.ones((E, N))
    mu[M], sig[M] = loc.error_table.lookup(R[M], S[M])
    A0, R0 = np.where(M[..., None], A, 0.0), np.where(M, R, 0.0)
    est = magd_sequential(A0, R0, mask=M, mu_f_m=mu, sigma_f_m=sig)
    for k in range(E):
        if not M[k].any():
            assert not est.usable[k]
            continue
        ref = loc.update(A0[k], R0[k], S[k], mask=M[k], anchor_id=np.arange(N))
        assert int(ref.status) == int(est.status[k])
        if ref.usable:
            np.testing.assert_array_equal(est.position_m[k], ref.position_m)
    with pytest.raises(InputError, match="init"):
        magd_sequential(A0, R0, mask=M, mu_f_m=mu, sigma_f_m=sig,
                        params=MAGDParams(init="ls"))


def test_magd_indexed_is_magd_sequential_of_the_gathered_rows():
    """magd_indexed (the rows' links by index into per-message arrays, as the pipeline holds
    them) gives magd_sequential of the (E, N) arrays gathered from them, bit for bit, with
    the estimate's iterations and cost."""
    from trustloc.estimators.magd import magd_indexed, magd_sequential

    rng = np.random.default_rng(12)
    M_, E, N = 300, 150, 6
    pos = rng.uniform(-20, 20, (M_, 3))
    r = rng.uniform(2, 40, M_)
    mu, sig = rng.normal(0, 0.1, M_), rng.uniform(0.3, 2.0, M_)
    index = np.where(rng.random((E, N)) < 0.75, rng.integers(0, M_, (E, N)), -1)
    index[7] = -1                                          # no link: not a step
    has = index >= 0
    safe = np.maximum(index, 0)
    dense = magd_sequential(np.where(has[..., None], pos[safe], 0.0),
                            np.where(has, r[safe], 0.0), mask=has,
                            mu_f_m=np.where(has, mu[safe], 0.0),
                            sigma_f_m=np.where(has, sig[safe], 1.0))
    est = magd_indexed(index, pos, r, mu_f_m=mu, sigma_f_m=sig)
    assert est.usable.sum() > 100
    for a, b in ((est.position_m, dense.position_m), (est.status, dense.status),
                 (est.iterations, dense.iterations), (est.cost, dense.cost)):
        assert a.tobytes() == b.tobytes()
