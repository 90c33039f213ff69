"""The real-data API and what the commands do with it (issue 19, items 2, 3, 5, 6, 7):
trustloc.real.localize / evaluate with the commands' defaults, same-epoch baselines,
contradictions refused, no-fix runs, APE/RPE with a tested Umeyama and evo's agreement,
one ranging loader, and the tracker on simulated asynchronous flights."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

import trustloc.real as real
from trustloc.cli import main
from trustloc.errors import ConfigError, InputError
from trustloc.real.evaluate import ape_rpe, umeyama

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
HANYANG = DATA / "measurements" / "uwb-hanyang"
needs_data = pytest.mark.skipif(not HANYANG.is_dir(), reason="Hanyang UWB data not present")
CASES = ("LOS_Trajectory_A_Case_1", "NLOS_Trajectory_A_Case_1")
#: the authors' LS of RMSD_results.txt (3-D, m)
AUTHORS_LS = {"LOS_Trajectory_A_Case_1": 1.574, "NLOS_Trajectory_A_Case_1": 1.340}


def _log(tmp_path, n_anchors=6, seconds=10.0, name="log.csv"):
    rng = np.random.default_rng(3)
    anchors = rng.uniform(-20.0, 20.0, (n_anchors, 3))
    t = np.arange(0.0, seconds, 0.5)
    truth = np.c_[5 * np.cos(t / 5), 5 * np.sin(t / 5), np.full_like(t, 2.0)]
    with open(tmp_path / name, "w") as f:
        f.write("t_s,target_id,anchor_id,anchor_x_m,anchor_y_m,anchor_z_m,range_m\n")
        for k, tk in enumerate(t):
            for i, a in enumerate(anchors):
                r = np.linalg.norm(truth[k] - a) + rng.normal(0.0, 0.05)
                f.write(f"{tk + 0.01 * i:.3f},tag,a{i},{a[0]},{a[1]},{a[2]},{r}\n")
    with open(tmp_path / "truth.csv", "w") as f:
        f.write("t,x,y,z\n")
        for tk, (x, y, z) in zip(t, truth):
            f.write(f"{tk},{x},{y},{z}\n")
    return tmp_path / name, tmp_path / "truth.csv"


@pytest.mark.slow
@needs_data
@pytest.mark.parametrize("case", CASES)
def test_defaults_beat_the_authors_ls_on_the_same_epochs(case):
    """Hanyang defaults are applied by the library; trustloc beats the authors' LS (their
    published result on its own rows, and their node re-run on the same epochs)."""
    run = real.localize(HANYANG / "dynamic" / case, format="hanyang-uwb")
    assert run.config.method == "ekf-h" and run.config.height_m == 1.0
    assert run.metrics["rmse_3d_m"] < AUTHORS_LS[case]
    same = run.same_epochs
    assert same["trustloc"]["n_epochs"] == same["authors-ls"]["n_epochs"] > 1000
    assert same["trustloc"]["rmse_3d_m"] < same["authors-ls"]["rmse_3d_m"]
    assert same["trustloc"]["rmse_3d_m"] < same["windowed-lm"]["rmse_3d_m"]
    # no regression against the previous tracker (0.866 / 0.851 m)
    assert run.metrics["rmse_3d_m"] <= {"LOS_Trajectory_A_Case_1": 0.866,
                                        "NLOS_Trajectory_A_Case_1": 0.851}[case] + 1e-3


def test_api_run_dataframe_and_save(tmp_path):
    log, truth = _log(tmp_path)
    run = real.localize(log, truth=truth, truth_options={"time_unit": "s"})
    df = run.to_dataframe()
    assert list(df.columns) == ["t_s", "x_m", "y_m", "z_m", "status", "fix"]
    assert len(df) == run.result.t_s.size and df["fix"].sum() == run.n_fix
    out = run.save(tmp_path / "out", plot=False)
    m = json.loads((out / "metrics.json").read_text())
    assert m["rmse_3d_m"] < 0.5 and set(m["same_epochs"]) == {"trustloc", "authors-ls",
                                                              "windowed-lm"}
    assert (out / "track.tum").read_text().count("\n") == run.n_fix + 1


def test_cli_equals_api(tmp_path, capsys):
    log, truth = _log(tmp_path)
    assert main(["localize", str(log), "--truth", str(truth), "--truth-time-unit", "s",
                 "--out", str(tmp_path / "cli"), "--no-plot"]) == 0
    text = capsys.readouterr().out
    assert "reader: " in text and "same " in text
    run = real.localize(log, truth=truth, truth_options={"time_unit": "s"})
    m = json.loads((tmp_path / "cli" / "metrics.json").read_text())
    assert m["rmse_3d_m"] == pytest.approx(run.metrics["rmse_3d_m"], rel=1e-12)


def test_no_fix_warns_and_exits_1(tmp_path, capsys):
    log, _ = _log(tmp_path, n_anchors=1)
    with pytest.warns(real.NoFixWarning):
        run = real.localize(log)
    assert run.n_fix == 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert main(["localize", str(log), "--out", str(tmp_path / "o"), "--no-plot"]) == 1


def test_contradicting_options_and_detector_names(tmp_path, capsys):
    log, _ = _log(tmp_path)
    assert main(["localize", str(log), "--method", "ekf", "--height", "1",
                 "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err
    assert "--height" in err and "ekf-h" in err and err.count("\n") == 1
    with pytest.raises(ConfigError, match="the detectors are .*tad"):
        real.localize(log, detector="nosuch")
    with pytest.raises(ConfigError, match="--format hanyang-uwb"):
        real.localize(tmp_path)                        # a folder without --format


def test_truth_checked_before_the_solve_in_cli_words(tmp_path):
    log, truth = _log(tmp_path)
    # the truth's seconds read as milliseconds: no overlap, asked for the unit, no solve
    with pytest.raises(InputError, match="--truth-time-unit"):
        real.localize(log, truth=truth, truth_options={"time_unit": "ms"})


def test_umeyama_recovers_a_rigid_motion():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(50, 3)) * 5
    a = 0.7
    R = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    y = x @ R.T + np.array([1.0, -2.0, 0.5])
    Rh, th = umeyama(x, y)
    assert np.allclose(Rh, R, atol=1e-9) and np.allclose(th, [1.0, -2.0, 0.5], atol=1e-9)
    t = np.arange(50.0)
    assert ape_rpe(t, x, y, align="se3")["ape_rmse_m"] < 1e-9
    assert ape_rpe(t, x, y, align="none")["ape_rmse_m"] > 1.0
    off = ape_rpe(t, x + [3.0, 0, 0], x, align="position")
    assert off["ape_rmse_m"] < 1e-9 and off["rpe_rmse_m"] < 1e-9


def test_evaluate_plots_metrics_and_finds_track_in_data_folder(tmp_path, capsys):
    log, truth = _log(tmp_path)
    data = tmp_path / "data"
    (data / "runs").mkdir(parents=True)
    real.localize(log).save(data / "runs", plot=False)
    assert main(["evaluate", "runs/track.csv", "--data", str(data), "--truth", str(truth),
                 "--truth-time-unit", "s", "--align", "se3",
                 "--out", str(tmp_path / "ev")]) == 0
    m = json.loads((tmp_path / "ev" / "metrics.json").read_text())
    assert m["alignment"] == "se3" and m["ape_rmse_m"] <= m["rmse_3d_m"] + 1e-12
    assert m["rpe_rmse_m"] is not None and "interpolated" in m["matching"]
    assert (tmp_path / "ev" / "track_over_truth.png").is_file()


def test_evo_reads_track_tum_and_agrees(tmp_path):
    evo_fi = pytest.importorskip("evo.tools.file_interface")
    from evo.core import metrics, sync

    log, truth = _log(tmp_path, seconds=30.0)
    run = real.localize(log)
    run.save(tmp_path / "out", plot=False)
    # the truth as TUM at the track's epochs, so that nearest-time association and linear
    # interpolation pair the same rows
    t = run.result.t_s[run.result.usable]
    tt = np.loadtxt(truth, delimiter=",", skiprows=1)
    ref = np.column_stack([np.interp(t, tt[:, 0], tt[:, k]) for k in (1, 2, 3)])
    with open(tmp_path / "truth.tum", "w") as f:
        for ti, p in zip(t, ref):
            f.write(f"{ti:.9f} {p[0]:.9f} {p[1]:.9f} {p[2]:.9f} 0 0 0 1\n")
    est = evo_fi.read_tum_trajectory_file(str(tmp_path / "out" / "track.tum"))
    gt = evo_fi.read_tum_trajectory_file(str(tmp_path / "truth.tum"))
    gt, est = sync.associate_trajectories(gt, est, max_diff=0.01)
    est.align(gt, correct_scale=False)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((gt, est))
    ours = real.evaluate(tmp_path / "out" / "track.tum", tmp_path / "truth.tum", align="se3",
                         truth_options={"format": "tum"})
    assert ours.metrics["ape_rmse_m"] == pytest.approx(ape.get_statistic(
        metrics.StatisticsType.rmse), rel=0.05)


def test_one_ranging_loader_reads_calibrates_file(tmp_path):
    from trustloc.io.models import load_ranging
    from trustloc.remoteid.screen import load_ranging as remoteid_loader

    (tmp_path / "ranging.toml").write_text(
        "# written by calibrate\n\n[scenario.ranging]\nn_p = 0.7\np0_dbm = -74.0\n"
        'log_base = "10"\nsigma_r_min_db = 2.7\nsigma_r_max_db = 2.7\n')
    a, b = load_ranging(tmp_path / "ranging.toml"), remoteid_loader(tmp_path / "ranging.toml")
    assert a == b and a.n_p == 0.7


def test_async_tracker_defaults_on_a_simulated_flight():
    """Issue 19 item 2 on one schedule of the study (a short EuRoC flight): a fix at every
    epoch after the start, and below the windowed LM on the same epochs."""
    traj_file = DATA / "trajectories" / "euroc_V1_02_medium_gt_200hz.csv"
    if not traj_file.is_file():
        pytest.skip("shared trajectories not present")
    from trustloc.mobility.trajectories import load_trajectory
    from trustloc.real.asynclog import AsyncSchedule, simulate_async_log
    from trustloc.real.baselines import windowed_lm
    from trustloc.real.pipeline import LocalizeConfig, localize_log

    sch = AsyncSchedule("test", 8, 10.0, "round-robin", 0.2, 0.10)
    log, (t_f, p_f), _ = simulate_async_log(load_trajectory(traj_file), sch,
                                            np.random.default_rng([7, 1, 0]))
    res = localize_log(log)
    wlm = windowed_lm(log, LocalizeConfig())
    first = np.flatnonzero(res.usable)[0]
    assert res.usable[first:].mean() >= 0.95
    same = res.usable & wlm.usable

    def rmse(r):
        ref = np.column_stack([np.interp(r.t_s[same], t_f, p_f[:, j]) for j in range(3)])
        return np.sqrt(np.mean(np.sum((r.position_m[same] - ref) ** 2, axis=1)))

    assert rmse(res) < 0.75 * rmse(wlm)
    # the epoch method with its real-time defaults rarely has four fresh ranges here
    gn = localize_log(log, LocalizeConfig(method="gn"))
    assert gn.usable.mean() < 0.5


def test_progress_bar_on_request(tmp_path, capsys):
    from trustloc.io.log import read_log
    from trustloc.real.pipeline import LocalizeConfig, localize_log

    log, _ = _log(tmp_path)
    lg = read_log(log)
    a = localize_log(lg, progress=True)
    assert "range" in capsys.readouterr().err
    b = localize_log(lg, progress=False)
    assert np.array_equal(a.position_m, b.position_m, equal_nan=True)
    localize_log(lg, LocalizeConfig(method="gn"), progress=True)
    assert "epoch" in capsys.readouterr().err


def test_tracker_predict_is_the_constant_velocity_model():
    from trustloc.real.tracker import BiasRangeEKF

    e = BiasRangeEKF(np.zeros(3), 0.0, 2, bias0=np.zeros(2), bias_sigma_m=0.3,
                     accel_sigma=1.3, bias_walk=0.01)
    A = np.random.default_rng(0).normal(size=(8, 8))
    e.P = A @ A.T
    P0 = e.P.copy()
    dt = 0.7
    e.predict(dt)
    F = np.eye(8)
    F[:3, 3:6] = dt * np.eye(3)
    q = 1.3 ** 2
    Q = np.zeros((8, 8))
    Q[:3, :3] = q * dt ** 3 / 3 * np.eye(3)
    Q[:3, 3:6] = Q[3:6, :3] = q * dt ** 2 / 2 * np.eye(3)
    Q[3:6, 3:6] = q * dt * np.eye(3)
    Q[6:, 6:] = 0.01 ** 2 * dt * np.eye(2)
    assert np.allclose(e.P, F @ P0 @ F.T + Q, atol=1e-12)


@pytest.mark.slow
@needs_data
def test_evaluate_scores_the_authors_results_on_the_same_epochs(tmp_path, capsys):
    case = HANYANG / "dynamic" / CASES[0]
    real.localize(case, format="hanyang-uwb").save(tmp_path / "run", plot=False)
    assert main(["evaluate", str(tmp_path / "run" / "track.csv"), "--truth",
                 str(case / "trajectory.csv"), "--protocol", "hanyang", "--baseline",
                 str(case / "LS.csv"), "--out", str(tmp_path / "ev"), "--no-plot"]) == 0
    m = json.loads((tmp_path / "ev" / "metrics.json").read_text())
    s = m["same_epochs"]
    assert s["track"]["n_epochs"] == s["LS.csv"]["n_epochs"] > 1000
    assert s["track"]["rmse_3d_m"] < s["LS.csv"]["rmse_3d_m"]
    assert "same " in capsys.readouterr().out


def test_one_time_unit_rule_for_truth_in_cli_words(tmp_path):
    """A ``timestamp`` column above 1e15 is ns for truth as for tracks; an unknown unit is
    asked for with the command's option, not the Python name."""
    from trustloc.errors import TrajectoryFormatError
    from trustloc.real.evaluate import read_truth

    g = tmp_path / "trajectory.csv"
    g.write_text("timestamp,x,y,z\n1.7e18,0,0,0\n1.7000000001e18,1,0,0\n")
    tr = read_truth(g)
    assert tr.t_s[0] == pytest.approx(1.7e9)
    h = tmp_path / "t.csv"
    h.write_text("t,x,y,z\n1,0,0,0\n2,1,1,1\n")
    with pytest.raises(TrajectoryFormatError) as ei:
        read_truth(h)
    assert "give --truth-time-unit s|ms|us|ns" in str(ei.value)
    assert "time_unit=" not in str(ei.value)


def test_anchor_bias_file_and_lever_arm(tmp_path):
    """A calibrated per-anchor bias is the fixed value with ``bias=fixed`` (a wrong one moves
    the track); the lever arm is removed from the track."""
    from trustloc.io.models import load_anchor_biases

    log, truth = _log(tmp_path)
    (tmp_path / "bias.toml").write_text('[anchor_bias_m]\na0 = 0.5\na1 = -0.5\n')
    biases = load_anchor_biases(tmp_path / "bias.toml")
    assert biases == {"a0": 0.5, "a1": -0.5}
    a = real.localize(log, bias="fixed", baselines=False)
    b = real.localize(log, bias="fixed", anchor_bias=biases, baselines=False)
    assert np.nanmax(np.abs(a.result.position_m - b.result.position_m)) > 0.05
    c = real.localize(log, lever_arm_m=(0.0, 0.0, 0.3), baselines=False)
    d = real.localize(log, baselines=False)
    np.testing.assert_allclose(c.result.position_m, d.result.position_m - [0, 0, 0.3])
    (tmp_path / "bad.toml").write_text('a0 = "x"\n')
    with pytest.raises(ConfigError, match="a0"):
        load_anchor_biases(tmp_path / "bad.toml")


def test_tracker_update_is_the_kalman_update():
    """The compiled range update equals the dense Kalman update with H = [u, 0, e_k]."""
    from trustloc.real.tracker import BiasRangeEKF

    rng = np.random.default_rng(1)
    e = BiasRangeEKF(np.array([1.0, 2.0, 0.5]), 0.0, 3, bias0=np.full(3, 0.1),
                     bias_sigma_m=0.3, clip_sigma=None, gate_chi2=1e9, long_gate_chi2=1e9)
    A = rng.normal(size=(9, 9))
    e.P = A @ A.T + np.eye(9)
    x0, P0 = e.x.copy(), e.P.copy()
    a = np.array([4.0, -1.0, 2.0])
    ok, nis = e.update_range(0.0, a, 5.0, 1)
    u = (x0[:3] - a) / np.linalg.norm(x0[:3] - a)
    H = np.zeros(9)
    H[:3], H[7] = u, 1.0
    nu = 5.0 - x0[7] - np.linalg.norm(x0[:3] - a)
    S = H @ P0 @ H + 0.1 ** 2
    K = P0 @ H / S
    assert ok and nis == pytest.approx(nu * nu / S)
    np.testing.assert_allclose(e.x, x0 + K * nu, atol=1e-12)
    np.testing.assert_allclose(e.P, P0 - np.outer(K, H @ P0), atol=1e-10)


def test_check_same_clock_tells_a_unit_slip_from_another_recording():
    """Disjoint times with spans a factor 1000 apart point at a unit; with equal spans, at
    the truth of another recording (not at --truth-time-unit, which would not help)."""
    from trustloc.errors import InputError
    from trustloc.io.timeunits import check_same_clock

    t = np.linspace(0.0, 100.0, 50)
    check_same_clock(t, t + 0.5)                     # overlapping: silent
    with pytest.raises(InputError, match=r"1000× the track's.*--truth-time-unit"):
        check_same_clock(t, 1e6 + 1e3 * t)
    with pytest.raises(InputError, match="another recording") as err:
        check_same_clock(t, t + 500.0)
    assert "--truth-time-unit" not in str(err.value)


def test_hanyang_protocol_with_another_truth_file_points_at_protocol_plain(tmp_path):
    """A plain trajectory given where the hanyang protocol expects a case's trajectory.csv
    is named as such (not asked for its trajectory type)."""
    from trustloc.errors import MeasurementFormatError
    from trustloc.real.evaluate import read_truth

    f = tmp_path / "flight.csv"
    f.write_text("#timestamp,x,y,z\n0,0,0,0\n1,1,0,0\n")
    with pytest.raises(MeasurementFormatError, match="give --protocol plain"):
        read_truth(f, protocol="hanyang")


@pytest.mark.slow
def test_the_default_localize_imports_no_detector_and_no_scipy_special(tmp_path):
    """`trustloc localize` with the per-range tracker and no detector needs neither the
    detector package (whose modules import scipy.special, 0.3 s) nor the Localizer."""
    import os
    import subprocess
    import sys

    log, truth = _log(tmp_path)
    code = ("import sys\nfrom trustloc.cli import main\n"
            f"rc = main(['localize', {str(log)!r}, '--truth', {str(truth)!r}, "
            f"'--truth-time-unit', 's', '--out', {str(tmp_path / 'o')!r}, '--no-plot', "
            "'--quiet'])\n"
            "print(sorted(m for m in ('scipy.special', 'trustloc.detectors', "
            "'trustloc.localizer') if m in sys.modules))\nsys.exit(rc)\n")
    src = str(Path(__file__).resolve().parents[1] / "src")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       env=dict(os.environ, PYTHONPATH=src), timeout=600)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == "[]"


def test_an_empty_anchor_file_in_a_hanyang_case_is_named(tmp_path):
    """An emptied A5.csv (a lost export) is not passed over in silence: the reader names it
    in its report and its summary line."""
    import shutil

    from trustloc.io.log import reader_summary
    from trustloc.io.readers import read_hanyang_uwb

    src = Path(__file__).resolve().parents[2] / "shared" / "data" / "measurements" / \
        "uwb-hanyang" / "dynamic" / "LOS_Trajectory_A_Case_1"
    if not src.is_dir():
        pytest.skip("the shared Hanyang case is not here")
    case = tmp_path / "LOS_Trajectory_A_Case_1"
    shutil.copytree(src, case)
    (case / "A5.csv").write_text("")
    log = read_hanyang_uwb(case)
    assert log.report["skipped_files"] == {"A5.csv": "empty"}
    assert "skipped A5.csv (empty)" in reader_summary(log.report)
    assert "skipped_files" not in read_hanyang_uwb(src).report
