"""The security simulation (tab:setup2, stalking): common random numbers, world, records."""

import math

import numpy as np
import pytest

from trustloc.attacks import AttackConfig
from trustloc.detectors.base import NoDetector
from trustloc.detectors.tad import TADDetector
from trustloc.errors import ConfigError
from trustloc.mobility.motion import stationary_waypoints
from trustloc.sim.security import (
    SecurityScenario,
    StalkingScenario,
    make_stalking_world,
    make_world,
    paper_attacks,
    random_waypoint,
    reduce_means,
    security_rows,
    simulate_security,
    simulate_stalking,
)

SMALL = SecurityScenario(n_anchors=40, n_malicious=12, duration_s=1.5, map_m=(120, 120, 10),
                         target_spread_m=10.0)


def test_common_random_numbers_across_rows_and_columns():
    atk2 = {"no_attack": AttackConfig(mode="none"),
            "random_bias": AttackConfig(mode="bias", bias_m=10.0)}
    dets = {"none": NoDetector, "none2": NoDetector, "tad": TADDetector}
    r2 = simulate_security(SMALL, atk2, dets, 3, np.random.default_rng(7))
    r1 = simulate_security(SMALL, {"no_attack": atk2["no_attack"]}, {"none": NoDetector}, 3,
                           np.random.default_rng(7))
    # identical detectors give identical errors; adding a row leaves the others unchanged
    np.testing.assert_array_equal(r2.error_m["none"], r2.error_m["none2"])
    np.testing.assert_array_equal(r2.error_m["none"][0], r1.error_m["none"][0])
    # every column sees the same falsified links
    c = {d: r2.counts[d].tp[1] + r2.counts[d].fn[1] for d in dets}
    np.testing.assert_array_equal(c["none"], c["tad"])
    assert c["none"].sum() > 0
    # a 17 m bias hurts and TAD takes part of it back
    e = {d: np.nanmean(r2.error_m[d], axis=(1, 2)) for d in dets}
    assert e["none"][1] > e["none"][0] + 1.0
    assert e["tad"][1] < e["none"][1]


def test_falsified_share_is_malicious_share_times_rate():
    scn = SecurityScenario(n_anchors=60, n_malicious=20, duration_s=2.0, map_m=(120, 120, 10),
                           target_spread_m=10.0)
    res = simulate_security(scn, {"random_bias": AttackConfig(mode="bias", rate=0.7)},
                            {"none": NoDetector}, 8, np.random.default_rng(3))
    n_links = res.n_links.sum()
    # the in-range anchors are a random subset; binomial + subset tolerance, 6 sigma
    tol = 6 * math.sqrt(0.23 * 0.77 / n_links) + 6 * math.sqrt(0.33 * 0.67 / (8 * 60)) * 0.7
    assert abs(res.falsified_share[0] - 20 / 60 * 0.7) < tol


def test_rows_and_reduction_agree():
    res = simulate_security(SMALL, paper_attacks(names=("no_attack", "coordinated_bias")),
                            {"tad": TADDetector}, 2, np.random.default_rng(1))
    rows = security_rows(res, SMALL.dt_s)
    red = reduce_means(rows)
    cnt = res.counts["tad"][1].total()
    assert red[("coordinated_bias", "tad")]["P_d"] == pytest.approx(cnt.tp / (cnt.tp + cnt.fn))
    assert red[("coordinated_bias", "tad")]["P_f"] == pytest.approx(cnt.fp / (cnt.fp + cnt.tn))
    assert red[("no_attack", "tad")]["error_m"] == pytest.approx(
        np.nanmean(np.nanmean(res.error_m["tad"][0], axis=1)), rel=1e-12)
    n_curve = sum(r["kind"] == "curve" for r in rows)
    assert n_curve == 2 * SMALL.n_steps


def test_default_scenario_has_about_15_neighbours():
    w = make_world(SecurityScenario(), 30, np.random.default_rng(0))
    d = np.linalg.norm(w.target_m[:, :, 0, None, :] - w.anchor_true_m, axis=-1)
    n = (d <= 50.0).sum(axis=-1).mean()
    assert 12.0 < n < 18.0
    assert w.malicious.sum(axis=1).tolist() == [33] * 30
    assert w.anchor_true_m.shape == (150, 30, 100, 3)


def test_random_waypoint_speed_and_box(rng):
    pos = random_waypoint(4, 20, 50, 0.5, (100, 100, 10), (0.3, 1.7), rng)
    step = np.linalg.norm(np.diff(pos, axis=0), axis=-1)
    assert step.max() <= 1.7 * 0.5 + 1e-9
    assert pos.min() >= 0 and np.all(pos.max(axis=(0, 1, 2)) <= [100, 100, 10])


def test_stationary_start_is_denser_in_the_middle(rng):
    p, d = stationary_waypoints((20000,), np.array([300.0, 300.0, 10.0]), rng)
    mid = np.all(np.abs(p[:, :2] - 150) < 50, axis=1).mean()
    edge = np.all(np.abs(p[:, :2] - 150) > 100, axis=1).mean()
    # uniform would give 1/9 for both the central square and the four corners
    assert mid > 1.5 / 9 and edge < 0.5 / 9
    assert np.all((d >= 0) & (d <= [300, 300, 10]))


def test_stalking_world_followers_stay_close():
    st = StalkingScenario(base=SecurityScenario(n_anchors=40), n_steps=10)
    w, up_id, lies, _ = make_stalking_world(st, 3, np.random.default_rng(2))
    n_mal = st.n_malicious
    d = np.linalg.norm(w.anchor_true_m[:, :, :n_mal] - w.target_m[:, :, :1], axis=-1)
    # on their stand-off points (20 m) up to the aim noise and the speed cap
    assert d.max() < st.follow.standoff_m + 6 * st.follow.aim_noise_std_m + 1.0
    assert w.malicious[:, :n_mal].all() and not w.malicious[:, n_mal:].any()
    assert lies.sum(axis=1).tolist() == [3, 3, 3]
    assert np.all(w.malicious[np.arange(3)[:, None], up_id] == lies)
    # the uploaders localize themselves: their query positions are their own positions
    np.testing.assert_allclose(w.target_m[:, :, 1:], np.take_along_axis(
        w.anchor_true_m, up_id[None, :, :, None].repeat(10, 0), axis=2))


def test_stalking_simulation_runs_and_no_attack_is_best():
    st = StalkingScenario(base=SecurityScenario(n_anchors=50), n_steps=20)
    res = simulate_stalking(st, AttackConfig(mode="bias", strategy="stalking", bias_m=8.0), 4,
                            np.random.default_rng(5))
    assert set(res.error_m) == {"no_attack", "no_detection", "tad", "tad_rp",
                                "tad_rp_falsified_reputation"}
    m = {k: float(np.nanmean(v)) for k, v in res.error_m.items()}
    assert all(np.isfinite(list(m.values())))
    assert m["no_detection"] > 2 * m["no_attack"]


def test_bad_scenarios():
    with pytest.raises(ConfigError, match="n_malicious"):
        SecurityScenario(n_anchors=10, n_malicious=20)
    with pytest.raises(ConfigError, match="uploaders"):
        StalkingScenario(n_uploaders=10, n_lying_uploaders=11)


def test_localizer_uses_the_scenarios_error_table():
    # the (μ^f, σ^f) table must describe the simulated noise: a scenario with another
    # ranging model gets its own table (it used to get the default one)
    from trustloc.estimators.magd import MAGDParams
    from trustloc.models.combined import default_table
    from trustloc.sim.security import _localizer, log10_pathloss_ranging

    r = log10_pathloss_ranging()
    loc = _localizer(None, 5, MAGDParams(), r)
    assert loc.error_table is default_table(r)
    assert _localizer(None, 5, MAGDParams()).error_table is default_table()
    _, s_10 = loc.error_table.lookup(np.array([30.0]), np.array([1.0]))
    _, s_0 = default_table().lookup(np.array([30.0]), np.array([1.0]))
    assert s_0[0] < 0.7 * s_10[0]


def test_log10_pathloss_ranging_scales_the_range_noise_by_ln10():
    from trustloc.models.ranging import RangingModel
    from trustloc.sim.security import log10_pathloss_ranging, scenario_ranging

    r = log10_pathloss_ranging(RangingModel())
    assert r.log_base == "10"
    assert r.kappa == pytest.approx(math.log(10) * RangingModel().kappa, rel=1e-12)
    assert scenario_ranging("paper") == RangingModel()
    assert scenario_ranging("log10_pathloss") == r
    with pytest.raises(Exception, match="noise"):
        scenario_ranging("low")


def test_stalking_extra_lies_share_the_world():
    st = StalkingScenario(base=SecurityScenario(n_anchors=50), n_steps=8)
    atk = AttackConfig(mode="bias", strategy="stalking")
    r1 = simulate_stalking(st, atk, 2, np.random.default_rng(4))
    r2 = simulate_stalking(st, atk, 2, np.random.default_rng(4),
                           extra_lies=("all_one", "invert"))
    assert set(r2.error_m) == set(r1.error_m) | {"tad_rp_falsified_reputation:all_one"}
    for k in r1.error_m:
        np.testing.assert_array_equal(r1.error_m[k], r2.error_m[k])


def test_stalking_jamming_lengthens_the_victims_ranges(monkeypatch):
    """Jamming's range part (d° + d̃)⁺ reaches the stalking victim (it used to falsify only
    positions and σ_p there): per step, the attacked victim's ranges are the clean victim's
    plus d̃ >= 0 on the falsified links and unchanged elsewhere."""
    from trustloc.localizer import Localizer

    calls = []
    real = Localizer.update

    def spy(self, anchor_pos_m, range_m, *a, **k):
        calls.append((id(self), np.array(range_m)))
        return real(self, anchor_pos_m, range_m, *a, **k)

    monkeypatch.setattr(Localizer, "update", spy)
    st = StalkingScenario(base=SecurityScenario(n_anchors=40), n_steps=4)
    simulate_stalking(st, AttackConfig(mode="jamming", strategy="stalking", rate=1.0), 2,
                      np.random.default_rng(3))
    per_step = len(calls) // st.n_steps          # 5 victims + the uploaders per step
    extra = 0.0
    for t in range(st.n_steps):
        clean = calls[t * per_step][1]           # "no_attack"
        jammed = calls[t * per_step + 1][1]      # "no_detection"
        d = jammed - clean
        assert np.all(d >= 0.0) and np.all(d <= 8.0)
        extra += d.sum()
    assert extra > 0.0


@pytest.mark.parametrize("delay", [1, 0])
def test_stalking_cloud_latency_reads_the_right_step(monkeypatch, delay):
    """The victim's RP at step t reads the uploads of step t − cloud_delay_steps (the
    uploaders' TAD state after that step), the liars' rows of the falsified cloud carry
    the lie for every anchor, and the honest cloud carries the uploaders' own state."""
    from trustloc.detectors import rp as rpmod

    published, read = [], []
    real_pub = rpmod.ReputationCloud.publish
    real_merge = rpmod.TADRPDetector.merged_reputation

    def pub(self, uploads, uploader_id, valid, target_id=None):
        published.append((id(self), np.array(uploads), np.array(valid), np.array(uploader_id)))
        return real_pub(self, uploads, uploader_id, valid, target_id)

    def merge(self, state):
        read.append((id(self.cloud), None if self.cloud.empty else self.cloud.uploads.copy()))
        return real_merge(self, state)

    monkeypatch.setattr(rpmod.ReputationCloud, "publish", pub)
    monkeypatch.setattr(rpmod.TADRPDetector, "merged_reputation", merge)
    st = StalkingScenario(base=SecurityScenario(n_anchors=40), n_steps=5,
                          cloud_delay_steps=delay)
    res = simulate_stalking(st, AttackConfig(mode="bias", strategy="stalking"), 2,
                            np.random.default_rng(7))
    T = st.n_steps
    assert len(published) == 2 * T and len(read) == 2 * T      # honest + falsified cloud
    honest = [p for p in published if p[0] == published[0][0]]
    fake = [p for p in published if p[0] != published[0][0]]
    reads_h = [r for r in read if r[0] == published[0][0]]
    for t in range(T):
        src = t - delay
        if src < 0:
            assert reads_h[t][1] is None                         # empty cloud: plain TAD
        else:
            np.testing.assert_array_equal(reads_h[t][1], honest[src][1])
    if delay == 1:   # an empty cloud at step 0: TAD + RP is TAD there
        np.testing.assert_array_equal(res.error_m["tad_rp"][:, 0], res.error_m["tad"][:, 0])
    # liars' uploads reach the falsified cloud: "invert" = the malicious mask, all valid
    w, up_id, lies, _ = make_stalking_world(st, 2, np.random.default_rng(7).spawn(2)[0])
    _, up_f, val_f, uid_f = fake[-1]
    np.testing.assert_array_equal(uid_f, up_id)
    for b in range(2):
        for j in np.flatnonzero(lies[b]):
            np.testing.assert_array_equal(up_f[b, j], w.malicious[b].astype(float))
            assert val_f[b, j].all()
        for j in np.flatnonzero(~lies[b]):
            np.testing.assert_array_equal(up_f[b, j], honest[-1][1][b, j])


def test_stalking_ring_placement_and_bad_latency():
    st = StalkingScenario(base=SecurityScenario(n_anchors=40), n_steps=10,
                          uploader_placement="ring", uploader_ring_m=40.0)
    w, up_id, lies, _ = make_stalking_world(st, 3, np.random.default_rng(2))
    hon = up_id[:, ~lies[0]]
    d = np.linalg.norm(np.take_along_axis(w.anchor_true_m, hon[None, :, :, None]
                                          .repeat(10, 0), axis=2) - w.target_m[:, :, :1],
                       axis=-1)
    assert d.min() > 40.0 - 6 * st.follow.aim_noise_std_m - 1.0
    assert d.max() < 40.0 + 6 * st.follow.aim_noise_std_m + 1.0
    # the default ("followers") world is unchanged by the new fields
    a = make_stalking_world(StalkingScenario(base=SecurityScenario(n_anchors=40), n_steps=5),
                            2, np.random.default_rng(3))[0]
    b = make_stalking_world(StalkingScenario(base=SecurityScenario(n_anchors=40), n_steps=5,
                                             uploader_ring_m=25.0, cloud_delay_steps=0),
                            2, np.random.default_rng(3))[0]
    np.testing.assert_array_equal(a.anchor_true_m, b.anchor_true_m)
    with pytest.raises(ConfigError, match="cloud_delay_steps"):
        StalkingScenario(cloud_delay_steps=2)
    with pytest.raises(ConfigError, match="uploader_placement"):
        StalkingScenario(uploader_placement="far")
