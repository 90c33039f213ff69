"""Real-data pipeline: the authors' protocol (golden values), localize, evaluate, replay."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from trustloc.attacks import AttackConfig
from trustloc.cli import main
from trustloc.detectors import make_detector
from trustloc.errors import ConfigError, InputError
from trustloc.io.log import MeasurementLog
from trustloc.real.evaluate import Track, evaluate_track, hanyang_errors, read_track
from trustloc.real.pipeline import KeepFix, LocalizeConfig, _epochs_latest, localize_log
from trustloc.real.replay import detection_rates_of, replay_attack
from trustloc.real.solvers import gn_height, ls_height
from trustloc.types import Links

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "measurements" / "uwb-hanyang"
needs_data = pytest.mark.skipif(not DATA.is_dir(), reason="Hanyang UWB data not present")
CASES = ("LOS_Trajectory_A_Case_1", "NLOS_Trajectory_A_Case_1")
#: the dataset's RMSD_results.txt, rounded as its README prints them (m)
GOLDEN = {"LOS_Trajectory_A_Case_1": {"LS": (1.574, 1.038), "ESKF": (1.335, 1.116)},
          "NLOS_Trajectory_A_Case_1": {"LS": (1.340, 0.978), "ESKF": (1.153, 0.938)}}
#: the Hanyang anchors (broadcast positions of A3, A5, A9, A12)
ANCHORS = {"3": (2.5775, 0.87, 1.97), "5": (2.5775, -0.87, 1.97), "9": (2.5775, -0.87, 0.5),
           "12": (0.69, 0.87, 0.5)}


# --------------------------------------------------------------------------- golden
@needs_data
@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("who", ["LS", "ESKF"])
def test_authors_protocol_reproduces_their_rmse(case, who):
    folder = DATA / "dynamic" / case
    m, *_ = evaluate_track(read_track(folder / f"{who}.csv"), folder / "trajectory.csv",
                           protocol="hanyang")
    g3, g2 = GOLDEN[case][who]
    assert round(m["rmse_3d_m"], 3) == g3 and round(m["rmse_2d_m"], 3) == g2
    # and to the last digit of their file
    text = (folder / "RMSD_results.txt").read_text()
    full3 = float(re.search(rf"{who} RMSE: ([0-9.]+)", text).group(1))
    full2 = float(re.search(rf"{who} RMSE_2d: ([0-9.]+)", text).group(1))
    assert m["rmse_3d_m"] == pytest.approx(full3, rel=1e-12)
    assert m["rmse_2d_m"] == pytest.approx(full2, rel=1e-12)
    assert m["trajectory_type"] == "A"


# --------------------------------------------------------------------------- protocol
def _truth_line(kind):
    """A synthetic truth crossing the type-A or type-B window regions, 10 Hz, ns stamps."""
    n = 400
    t_ns = 1.7e18 + np.arange(n) * 1e8
    if kind == "A":
        x = np.linspace(55.0, 5.0, n)
        y = np.where(x > 30, -4.0, 5.0)
    else:
        x = np.linspace(-5.0, 15.0, n)
        y = np.full(n, -8.0)
    z = np.zeros(n)
    z[::7] = 0.8                      # rows the |z| < 0.5 filter drops
    return t_ns, np.column_stack([x, y, z])


@pytest.mark.parametrize("kind", ["A", "B"])
def test_hanyang_protocol_window_filter_offset(kind):
    t_ns, xyz = _truth_line(kind)
    keep = np.abs(xyz[:, 2]) < 0.5
    # track = kept truth (z + 1 m) shifted by (0.3, -0.4, 1.2): errors 0.5 (2-D), 1.3 (3-D)
    tt = t_ns[keep][5:-5] + 3e7
    tx = np.column_stack([np.interp(tt, t_ns[keep], xyz[keep, k]) for k in range(3)])
    tx = tx + [0.3, -0.4, 1.0 + 1.2]
    track = Track(tt, "ns", tx, np.ones(tt.size, bool))
    t, e3, e2, info = hanyang_errors(track, t_ns, xyz, kind)
    x = xyz[:, 0]
    if kind == "A":
        start = np.flatnonzero((x > 49.3) & (xyz[:, 1] > -5))[0]
        end = start + np.flatnonzero((x[start:] <= 12) & (xyz[start:, 1] > 3.4))[0]
    else:
        start = np.flatnonzero((x < 8.6) & (xyz[:, 1] < -7))[0]
        end = start + np.flatnonzero((x[start:] > 8.6) & (xyz[start:, 1] < -7))[0]
    inside = (tt >= t_ns[start]) & (tt <= t_ns[end])
    assert t.size == inside.sum() > 0
    assert np.allclose(np.sqrt(e2), 0.5, atol=1e-9)
    assert np.allclose(np.sqrt(e3), 1.3, atol=1e-9)
    with pytest.raises(InputError, match="type-"):
        hanyang_errors(track, t_ns, xyz, "B" if kind == "A" else "A")


def test_plain_protocol_against_independent_interp(tmp_path):
    t = np.linspace(0, 10, 101)
    truth = np.column_stack([t, np.sin(t), 0.1 * t])
    f = tmp_path / "truth.csv"
    f.write_text("t_s,x,y,z\n" + "\n".join(",".join(repr(float(v)) for v in row)
                                             for row in np.column_stack([t, truth])))
    q = np.linspace(-1, 11, 50)            # some rows outside the truth's span
    est = np.column_stack([np.interp(q, t, truth[:, k]) for k in range(3)]) + [0.0, 0.0, 0.25]
    m, *_ = evaluate_track(Track(q, "s", est, np.ones(q.size, bool)), f, protocol="plain",
                           truth_options={"time_unit": "s"})
    assert m["rows_outside_truth"] == int(((q < 0) | (q > 10)).sum())
    assert m["rmse_3d_m"] == pytest.approx(0.25, abs=1e-12)
    assert m["rmse_2d_m"] == pytest.approx(0.0, abs=1e-12)


# --------------------------------------------------------------------------- synthetic logs
def _synthetic_log(pos_fn, duration_s=20.0, rate_hz=10.0, seed=0, noise_m=0.0):
    """Asynchronous messages from the four Hanyang anchors (each at its own phase)."""
    rng = np.random.default_rng(seed)
    rows = []
    for k, (aid, a) in enumerate(ANCHORS.items()):
        t = np.arange(0, duration_s, 1 / rate_hz) + 0.013 * k + 1.7e9
        for ti in t:
            p = pos_fn(ti - 1.7e9)
            r = np.linalg.norm(p - np.asarray(a)) + rng.normal(0, noise_m)
            rows.append((ti, aid, a, r))
    rows.sort(key=lambda r: r[0])
    n = len(rows)
    return MeasurementLog(np.array([r[0] for r in rows]), np.full(n, "tag"),
                          np.array([r[1] for r in rows]), np.array([r[2] for r in rows]),
                          np.array([r[3] for r in rows]), np.full(n, np.nan),
                          np.full(n, np.nan), None, {}, "synthetic")


STATIC = np.array([-12.0, 7.0, 1.0])


@pytest.mark.parametrize("method", ["gn", "ls-h", "gn-h", "ekf", "ekf-h"])
def test_static_target_recovered_without_noise(method):
    lg = _synthetic_log(lambda t: STATIC, duration_s=6.0)
    res = localize_log(lg, LocalizeConfig(method=method, height_m=1.0))
    ok = res.usable
    assert ok.sum() > 0.8 * ok.size
    err = np.linalg.norm(res.position_m[ok] - STATIC, axis=1)
    tol = 1e-3 if method.startswith("ekf") else 1e-6
    assert np.max(err[-10:]) < tol
    assert np.all(np.diff(res.t_s) > 0) and res.t_s[0] >= lg.t_s[0]     # input clock


def test_moving_target_tracked_and_latest_policy():
    def path(t):
        return np.array([-5.0 - 1.5 * t, 3.0 + 0.2 * t, 1.0])

    lg = _synthetic_log(path, duration_s=15.0)
    # the log has no range bias: with the bias fixed at 0 the filter tracks exactly; online,
    # centimetres of bias trade against the position in this clustered geometry
    cfg = LocalizeConfig(method="ekf-h", height_m=1.0, bias="fixed")
    res = localize_log(lg, cfg)
    truth = np.array([path(t - 1.7e9) for t in res.t_s])
    err = np.linalg.norm(res.position_m - truth, axis=1)[res.usable]
    assert np.sqrt(np.mean(err[20:] ** 2)) < 0.1
    # the latest policy: every held message is at most max_age old and at or before its epoch
    aidx = np.array([list(ANCHORS).index(a) for a in lg.anchor_id])
    grid, held = _epochs_latest(lg.t_s, aidx, 4, cfg, lg.t_s[0], lg.t_s[-1])
    h = held >= 0
    age = grid[:, None] - lg.t_s[np.maximum(held, 0)]
    assert np.all(age[h] >= 0) and np.all(age[h] <= cfg.max_age_s + 1e-9)
    assert np.allclose(np.diff(grid), cfg.epoch_s)


def test_gap_gives_no_fix_and_jump_gate_counts():
    lg = _synthetic_log(lambda t: STATIC, duration_s=10.0)
    keep = ~((lg.t_s - 1.7e9 > 4.0) & (lg.t_s - 1.7e9 < 6.0))
    lg = lg.subset(keep)
    r = lg.range_m.copy()
    spikes = np.flatnonzero(lg.anchor_id == "5")[[10, 30]]
    r[spikes] += 3.0                          # two isolated jumps
    lg = lg.replace(range_m=r)
    res = localize_log(lg, LocalizeConfig(method="gn-h", height_m=1.0))
    assert res.report["jump_gated"] == 2
    gap = (res.t_s - 1.7e9 > 4.4) & (res.t_s - 1.7e9 < 5.9)
    assert not res.usable[gap].any() and res.report["epochs_no_fix"] >= gap.sum()
    assert np.allclose(res.position_m[res.usable], STATIC, atol=1e-6)


def test_height_solvers_three_anchors_and_mirror():
    a = np.array([ANCHORS["3"], ANCHORS["5"], ANCHORS["9"]])   # collinear in x-y
    r = np.linalg.norm(a - STATIC, axis=1)
    assert ls_height(a, r, 1.0) is None                          # mirror ambiguity
    p, _, _ = gn_height(a, r, STATIC + [0.5, -0.4, 0.0], sigma_m=0.1, height_m=1.0)
    assert np.allclose(p, STATIC, atol=1e-6)
    four = np.array(list(ANCHORS.values()))
    q = ls_height(four, np.linalg.norm(four - STATIC, axis=1), 1.0)
    assert np.allclose(q, STATIC, atol=1e-9)


def test_config_errors():
    with pytest.raises(ConfigError, match="height_m"):
        LocalizeConfig(method="gn-h")
    with pytest.raises(ConfigError, match="epoch_s"):
        LocalizeConfig(epoch_s=0.0)
    with pytest.raises(ConfigError, match="method"):
        LocalizeConfig(method="nope")


# --------------------------------------------------------------------------- detection
def test_keepfix_forces_best_links():
    class AllZero:
        name = "zero"

        def init_state(self, b, n):
            return {}

        def weights(self, state, links, ctx):
            w = np.zeros(links.mask.shape)
            w[0, 2] = 0.4
            return w, state

        def update(self, state, links, p, ctx):
            return np.zeros(links.mask.shape, bool), state

    links = Links(np.zeros((1, 4, 3)), np.ones((1, 4)), np.zeros((1, 4)),
                  np.array([[True, True, True, False]]), np.array([[0, 1, 2, -1]]))
    k = KeepFix(AllZero(), 3)
    w, _ = k.weights({}, links, None)
    assert w[0, 2] == 0.4 and w[0, 0] == 1.0 and w[0, 1] == 1.0 and w[0, 3] == 0.0
    assert k.forced == 2


def test_replay_schedules_and_offsets():
    lg = _synthetic_log(lambda t: STATIC, duration_s=20.0)
    mine = lg.anchor_id == "12"
    att, act = replay_attack(lg, AttackConfig(mode="bias", strategy="random", rate=0.7),
                             "12", np.random.default_rng(3))
    assert not act[~mine].any()
    frac = act[mine].mean()
    n = mine.sum()
    assert abs(frac - 0.7) < 4 * np.sqrt(0.7 * 0.3 / n)        # binomial, 4 sigma
    assert np.allclose(att.anchor_pos_m[act] - lg.anchor_pos_m[act], 6.0)
    assert np.array_equal(att.anchor_pos_m[~act], lg.anchor_pos_m[~act])
    assert np.array_equal(att.range_m, lg.range_m)
    _, act_c = replay_attack(lg, AttackConfig(mode="bias", strategy="coordinated", rate=0.5),
                             "12", np.random.default_rng(4), frame_s=2.0)
    frame = np.floor((lg.t_s - lg.t_s[0]) / 2.0)
    for f in np.unique(frame):
        s = act_c[mine & (frame == f)]
        assert s.all() or not s.any()                            # whole frames
    with pytest.raises(InputError, match="jamming"):
        replay_attack(lg, AttackConfig(mode="jamming"), "12", np.random.default_rng(0))


@pytest.mark.parametrize("policy", ["reputation", "exclude"])
def test_tad_on_replayed_bias(policy):
    lg = _synthetic_log(lambda t: STATIC, duration_s=10.0, noise_m=0.02)
    att, act = replay_attack(lg, AttackConfig(mode="bias", strategy="random", rate=0.7),
                             "12", np.random.default_rng(5), start_s=3.0)
    # the attack starts once the track is established (the first 3 s are honest): with
    # anchor 12 excluded the other three are collinear in x-y, and a first fix taken from
    # falsified data could lock onto the mirror image
    assert not act[lg.t_s - lg.t_s[0] < 3.0].any()
    cfg = LocalizeConfig(method="ekf-h", height_m=1.0, detector_policy=policy)
    clean = localize_log(lg, cfg, detector=make_detector("tad"))
    pf0 = detection_rates_of(clean.rep_rows, np.zeros(len(lg), bool))["p_f"]
    res = localize_log(att, cfg, detector=make_detector("tad"))
    rates = detection_rates_of(res.rep_rows, act)
    # alg:TDAD's weights keep a first-flagged link at reputation 0.2: its pull on the fix
    # makes honest links look wrong more often than when flagged links are excluded
    assert pf0 < 0.02 and rates["p_d"] > 0.9
    assert rates["p_f"] < (0.15 if policy == "reputation" else 0.05)
    err_tad = np.linalg.norm(res.position_m[res.usable] - STATIC, axis=1)[20:]
    plain = localize_log(att, cfg)
    err_none = np.linalg.norm(plain.position_m[plain.usable] - STATIC, axis=1)[20:]
    assert np.sqrt(np.mean(err_tad ** 2)) < 0.5 * np.sqrt(np.mean(err_none ** 2))


# --------------------------------------------------------------------------- CLI
def _slice_case(tmp_path, rows=150):
    src = DATA / "dynamic" / CASES[0]
    dst = tmp_path / CASES[0]
    dst.mkdir()
    for f in ("A3.csv", "A5.csv", "A9.csv", "A12.csv", "trajectory.csv"):
        lines = (src / f).read_text().splitlines()
        (dst / f).write_text("\n".join(lines[:rows + 1]) + "\n")
    return dst


@needs_data
def test_cli_localize_slice(tmp_path, capsys):
    case = _slice_case(tmp_path)
    out = tmp_path / "out"
    # the slice never reaches the authors' window: score with the plain protocol, +1 m
    rc = main(["localize", str(case), "--format", "hanyang-uwb", "--protocol", "plain",
               "--height-offset", "1", "--detector", "tad", "--out", str(out), "--no-plot"])
    assert rc == 0
    head = (out / "track.csv").read_text().splitlines()
    assert head[0] == "t_s,x_m,y_m,z_m,status"
    t0 = float(head[1].split(",")[0])
    assert 1.7e9 < t0 < 1.8e9 and head[1].split(",")[-1] in ("OK", "TOO_FEW_ANCHORS")
    tum = [ln.split() for ln in (out / "track.tum").read_text().splitlines()[1:]]
    assert all(len(r) == 8 and r[4:] == ["0", "0", "0", "1"] for r in tum)
    m = json.loads((out / "metrics.json").read_text())
    assert {"rmse_3d_m", "rmse_2d_m", "median_3d_m", "p95_3d_m", "n_epochs"} <= set(m)
    assert m["method"] == "ekf-h" and m["rmse_3d_m"] < 1.0      # the tag stands still here
    reps = (out / "reputations.csv").read_text().splitlines()
    assert reps[0] == "t_s,anchor_id,reputation,flagged" and len(reps) > 100
    meta = json.loads((out / "meta.json").read_text())
    assert meta["ranges_per_s"] > meta["realtime_ranges_per_s"] > 0


@needs_data
def test_cli_evaluate_authors_ls(tmp_path, capsys):
    f = DATA / "dynamic" / CASES[1] / "LS.csv"
    rc = main(["evaluate", str(f), "--protocol", "hanyang", "--out", str(tmp_path),
               "--no-plot"])
    assert rc == 0
    assert "RMSE 3-D 1.340 m, 2-D 0.978 m" in capsys.readouterr().out


def test_cli_errors_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("t_s,target_id,anchor_id,anchor_x_m,anchor_y_m,anchor_z_m,range_m\n"
                   "1,t,a,0,0,0,nan\n")
    assert main(["localize", str(bad), "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "no data rows" in err and "1 non-finite range_m" in err
    assert main(["localize", str(tmp_path / "missing.csv")]) == 1
    capsys.readouterr()
    good = tmp_path / "good.csv"
    good.write_text(bad.read_text().replace("nan", "2.0"))
    assert main(["localize", str(good), "--method", "gn-h", "--out", str(tmp_path / "o")]) == 1
    assert "height_m" in capsys.readouterr().err


@needs_data
def test_real_uwb_run_rows_load_back_and_give_the_aggregates(tmp_path):
    """Each draw is a row ``kind="run"`` with an integer ``run`` shared by the detector
    settings of the draw (one falsified log); the aggregate rows and the summary are the
    median and the share of draws over twice the clean RMSE of those rows."""
    from trustloc.runner.sweep import load_results, run_experiment

    res = run_experiment("real-uwb", quick=True, out=tmp_path, workers=1, quiet=True,
                         plot=False, sets={"seeds": 3})
    rows, _ = load_results(res.out_dir)
    runs = [r for r in rows if r["kind"] == "run"]
    aggs = [r for r in rows if r["kind"] == "attack"]
    assert runs and aggs
    for agg in aggs:
        mine = [r for r in runs if all(r[k] == agg[k] for k in ("case", "method", "mode",
                                                                  "strategy", "detector"))]
        assert sorted(r["run"] for r in mine) == [0, 1, 2]
        assert all(isinstance(r["run"], int) for r in mine)
        att = np.array([r["rmse_attack_m"] for r in mine])
        clean = np.array([r["rmse_clean_m"] for r in mine])
        assert agg["runs"] == 3
        assert agg["rmse_attack_median_m"] == pytest.approx(np.median(att))
        assert agg["share_over_2x_clean"] == pytest.approx(np.mean(att > 2 * clean))
    summary = json.loads((res.out_dir / "summary.json").read_text())
    for case, tab in summary["attack"].items():
        for key, v in tab.items():
            assert v["rmse_attack_m"] == v["rmse_attack_median_m"] and v["runs"] == 3
