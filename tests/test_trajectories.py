"""Trajectory container, loaders (real and synthetic files), gaps, resampling, placement."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from trustloc.errors import InputError, TrajectoryFormatError, TrustlocError
from trustloc.mobility.trajectories import Trajectory, load_trajectory

HERE = Path(__file__).resolve().parent
FIX = HERE / "data" / "trajectories"
REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "trajectories"
EUROC = REAL / "euroc_V1_02_medium_gt_200hz.csv"
UZH = REAL / "uzhfpv_indoor_forward_7_snapdragon_gt_10hz.csv"


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


# ---------------------------------------------------------------- real files
@pytest.mark.skipif(not EUROC.exists(), reason="shared EuRoC file not present")
def test_euroc_ground_truth_matches_readme():
    tr = load_trajectory(EUROC)
    d = tr.describe()
    assert tr.meta["format"] == "euroc" and tr.meta["time_unit"] == "ns"
    assert d["samples"] == 16702
    assert d["duration_s"] == pytest.approx(83.5, rel=0.01)
    assert d["rate_hz"] == pytest.approx(200.0, rel=0.01)
    # README: speed mean 0.91 m/s, max 2.19 m/s
    assert d["speed_mean_mps"] == pytest.approx(0.91, rel=0.03)
    assert d["speed_max_mps"] == pytest.approx(2.19, rel=0.03)
    assert d["gap_count"] == 0
    # first row of the file: 0.515356, 1.996773, 0.971104
    np.testing.assert_allclose(tr.pos_m[0], [0.515356, 1.996773, 0.971104], rtol=0, atol=1e-9)
    assert tr.meta["first_line"] == 2


@pytest.mark.skipif(not UZH.exists(), reason="shared UZH-FPV file not present")
def test_uzhfpv_matches_readme_and_irregular_ends_are_not_gaps():
    tr = load_trajectory(UZH)
    d = tr.describe()
    assert d["samples"] == 668
    assert d["duration_s"] == pytest.approx(66.7, rel=0.01)
    assert d["rate_hz"] == pytest.approx(10.0, rel=0.01)
    assert d["speed_mean_mps"] == pytest.approx(4.7, rel=0.03)
    assert d["speed_max_mps"] == pytest.approx(12.1, rel=0.03)
    assert d["gap_count"] == 0
    assert d["dt_min_s"] == pytest.approx(0.065, abs=1e-4)   # the irregular last step
    assert np.min(tr.pos_m[:, 2]) < 0                        # z below 0 is kept
    assert tr.t_start_s == pytest.approx(1540821844.7649498, abs=1e-6)


# ---------------------------------------------------------------- synthetic layouts
def test_tum_with_comment_header():
    tr = load_trajectory(FIX / "tum_line_10hz.txt")
    d = tr.describe()
    assert tr.meta["format"] == "tum"
    assert d["samples"] == 50
    assert d["duration_s"] == pytest.approx(4.9, abs=1e-9)
    assert d["speed_mean_mps"] == pytest.approx(2.0, rel=1e-6)
    assert d["speed_max_mps"] == pytest.approx(2.0, rel=1e-6)
    assert d["extent_x_m"] == pytest.approx(9.8, abs=1e-9)
    assert d["extent_y_m"] == 0.0
    assert d["path_length_m"] == pytest.approx(9.8, abs=1e-9)


def test_tum_headerless_and_explicit_format(tmp_path):
    rows = "\n".join(f"{0.5 * k} {k} {2 * k} 0" for k in range(5))
    p = _write(tmp_path, "four.txt", rows + "\n")
    with pytest.raises(TrajectoryFormatError, match="time_unit"):
        load_trajectory(p)                  # 4 whitespace columns: not recognised as TUM
    tr = load_trajectory(p, format="tum")
    np.testing.assert_allclose(tr.t_s, 0.5 * np.arange(5), rtol=0, atol=0)
    np.testing.assert_allclose(tr.pos_m[:, 1], 2 * np.arange(5), rtol=0, atol=0)


def test_rostopic_posestamped_uses_header_stamp():
    tr = load_trajectory(FIX / "rostopic_pose_ns.csv")
    assert tr.meta["format"] == "rostopic"
    assert tr.meta["time_col"] == "field.header.stamp"
    # %time is 1.234567 ms later than the stamp: the stamp must be the one used
    assert tr.t_start_s == pytest.approx(1.6e9, abs=1e-6)
    d = tr.describe()
    assert d["samples"] == 40
    assert d["rate_hz"] == pytest.approx(20.0, rel=1e-4)
    assert d["speed_mean_mps"] == pytest.approx(1.0, rel=1e-4)
    np.testing.assert_allclose(tr.pos_m[:, [0, 2]], [[0.5, 2.0]] * 40, rtol=0, atol=0)


def test_rostopic_receive_time_on_request():
    tr = load_trajectory(FIX / "rostopic_pose_ns.csv", time_col="%time")
    assert tr.meta["time_unit"] == "ns"                  # every rostopic stamp is in ns
    assert tr.t_start_s == pytest.approx(1.6e9 + 1.234567e-3, abs=1e-6)


def test_rostopic_odometry_variant():
    tr = load_trajectory(FIX / "rostopic_odom_ns.csv")
    assert tr.meta["pos_cols"] == ("field.pose.pose.position.x", "field.pose.pose.position.y",
                                   "field.pose.pose.position.z")
    d = tr.describe()
    assert d["samples"] == 30
    assert d["speed_median_mps"] == pytest.approx(5.0, rel=1e-4)


def test_rostopic_uses_percent_time_without_header(tmp_path):
    text = "%time,field.x,field.y,field.z\n" + "".join(
        f"{1_000_000_000 * (k + 1)},{k},0,0\n" for k in range(4))
    tr = load_trajectory(_write(tmp_path, "pt.csv", text))
    assert tr.meta["time_col"] == "%time"
    assert tr.t_s[0] == pytest.approx(1.0, abs=1e-12) and tr.describe()["speed_mean_mps"] == \
        pytest.approx(1.0, rel=1e-12)


def test_generic_csv_needs_options_and_says_which():
    p = FIX / "generic_semicolon_ms.csv"
    with pytest.raises(TrajectoryFormatError) as exc:
        load_trajectory(p)
    msg = str(exc.value)
    for opt in ("time_col", "pos_cols", "time_unit", "--time-col"):
        assert opt in msg
    by_name = load_trajectory(p, time_col="t_rel", pos_cols=["east", "north", "up"],
                              time_unit="ms")
    by_index = load_trajectory(p, time_col="4", pos_cols=["1", "2", 3], time_unit="ms")
    for tr in (by_name, by_index):
        assert tr.duration_s == pytest.approx(0.96, abs=1e-12)
        assert tr.describe()["speed_mean_mps"] == pytest.approx(0.1 * math.sqrt(2) / 0.04,
                                                                rel=1e-9)
        np.testing.assert_allclose(tr.pos_m[:, 2], 10.0, rtol=0, atol=0)
    with pytest.raises(TrajectoryFormatError, match="time_unit"):
        load_trajectory(p, time_col="t_rel", pos_cols=["east", "north", "up"])
    with pytest.raises(TrajectoryFormatError, match="no column 'nope'"):
        load_trajectory(p, time_col="nope", pos_cols=["east", "north", "up"], time_unit="s")


def test_header_csv_with_unit_in_name_and_tab_delimiter(tmp_path):
    text = "time [ms]\tx\ty\tz\n" + "".join(f"{10 * k}\t{k}\t0\t0\n" for k in range(6))
    tr = load_trajectory(_write(tmp_path, "u.tsv", text))
    assert tr.meta["time_unit"] == "ms" and tr.meta["delimiter"] == "\t"
    assert tr.describe()["speed_mean_mps"] == pytest.approx(100.0, rel=1e-12)
    tr2 = load_trajectory(_write(tmp_path, "v.txt", text.replace("\t", "|")), delimiter="|")
    np.testing.assert_array_equal(tr2.t_s, tr.t_s)


def test_seconds_layout_with_nanosecond_stamps_is_refused(tmp_path):
    text = "timestamp,tx,ty,tz\n" + "".join(
        f"{1_600_000_000_000_000_000 + k * 10_000_000},{k},0,0\n" for k in range(5))
    p = _write(tmp_path, "ns.csv", text)
    with pytest.raises(TrajectoryFormatError, match="time_unit='ns'"):
        load_trajectory(p)
    tr = load_trajectory(p, time_unit="ns")
    assert tr.describe()["rate_hz"] == pytest.approx(100.0, rel=1e-4)


def test_generic_time_unit_hint_from_magnitude(tmp_path):
    text = "time,x,y,z\n" + "".join(f"{1_600_000_000_000 + 100 * k},{k},0,0\n" for k in range(5))
    with pytest.raises(TrajectoryFormatError, match="unix time in ms"):
        load_trajectory(_write(tmp_path, "ms.csv", text))


# ---------------------------------------------------------------- bad files
@pytest.mark.parametrize("body, line, what", [
    ("0.0 0 0 0 0 0 0 1\n0.1 1 0 0 0 0 0 1\n0.1 2 0 0 0 0 0 1\n", 4, "duplicate"),
    ("0.0 0 0 0 0 0 0 1\n0.2 1 0 0 0 0 0 1\n# note\n0.1 2 0 0 0 0 0 1\n", 5, "backwards"),
    ("0.0 0 0 0 0 0 0 1\n0.1 1 0\n0.2 2 0 0 0 0 0 1\n", 3, "missing column"),
    ("0.0 0 0 0 0 0 0 1\n0.1 1 abc 0 0 0 0 1\n", 3, "column 3"),
    ("0.0 0 0 0 0 0 0 1\n0.1 1 nan 0 0 0 0 1\n", 3, "non-finite"),
])
def test_bad_rows_name_the_file_line(tmp_path, body, line, what):
    p = _write(tmp_path, "bad.txt", "# timestamp tx ty tz qx qy qz qw\n" + body)
    with pytest.raises(TrajectoryFormatError) as exc:
        load_trajectory(p)
    assert f"line {line}" in str(exc.value)
    assert what in str(exc.value)


def test_euroc_like_duplicate_row_number(tmp_path):
    lines = ["#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m]"]
    lines += [f"{1000 + 5 * k},{k},0,0" for k in range(10)]
    lines.insert(7, lines[6])      # file line 8 repeats file line 7
    p = _write(tmp_path, "dup.csv", "\n".join(lines) + "\n")
    with pytest.raises(TrajectoryFormatError, match=r"line 8: duplicate"):
        load_trajectory(p)


@pytest.mark.parametrize("text, match", [
    ("", "empty file"),
    ("# only a comment\n\n", "empty file"),
    ("timestamp,tx,ty,tz\n", "no data rows"),
    ("timestamp,tx,ty,tz\n1.0,0,0,0\n", "at least 2"),
])
def test_empty_and_too_short(tmp_path, text, match):
    with pytest.raises(TrajectoryFormatError, match=match):
        load_trajectory(_write(tmp_path, "e.csv", text))


def test_binary_missing_file_and_bad_options(tmp_path):
    b = tmp_path / "b.bin"
    b.write_bytes(b"\x00\x01\x02garbage")
    with pytest.raises(TrajectoryFormatError, match="binary"):
        load_trajectory(b)
    with pytest.raises(FileNotFoundError):
        load_trajectory(tmp_path / "missing.csv")
    with pytest.raises(InputError, match="'format' parameter of load_trajectory"):
        load_trajectory(FIX / "tum_line_10hz.txt", format="kml")
    with pytest.raises(InputError, match="'pos_cols'"):
        load_trajectory(FIX / "tum_line_10hz.txt", pos_cols=["1", "2"])
    with pytest.raises(TrajectoryFormatError, match="does not look like"):
        load_trajectory(FIX / "tum_line_10hz.txt", format="euroc")


def test_errors_are_trustloc_and_value_errors(tmp_path):
    with pytest.raises(TrustlocError):
        load_trajectory(_write(tmp_path, "x.csv", "a,b\n1,2\n"))
    with pytest.raises(ValueError):
        load_trajectory(_write(tmp_path, "y.csv", "a,b\n1,2\n"))


# ---------------------------------------------------------------- container
def _line(n=11, dt=0.1):
    t = dt * np.arange(n)
    return Trajectory(t, np.stack([t, 2 * t, np.zeros(n)], axis=1), name="line")


def test_container_is_immutable_and_validated():
    tr = _line()
    with pytest.raises(ValueError):
        tr.t_s[0] = 5.0
    with pytest.raises(ValueError):
        tr.pos_m[0, 0] = 5.0
    src = np.zeros((3, 3))
    tr2 = Trajectory([0, 1, 2], src)
    src[0, 0] = 9.0
    assert tr2.pos_m[0, 0] == 0.0
    with pytest.raises(InputError, match="strictly increasing"):
        Trajectory([0, 1, 1], np.zeros((3, 3)))
    with pytest.raises(InputError, match="at least 2"):
        Trajectory([0.0], np.zeros((1, 3)))
    with pytest.raises(InputError, match="pos_m"):
        Trajectory([0, 1], np.zeros((3, 3)))
    with pytest.raises(TypeError):
        tr.meta["x"] = 1


def test_position_at_vectorised_and_bounds():
    tr = _line()
    q = np.array([[0.05, 0.5], [0.95, 1.0]])
    p = tr.position_at(q)
    assert p.shape == (2, 2, 3)
    np.testing.assert_allclose(p[..., 0], q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(p[..., 1], 2 * q, rtol=0, atol=1e-12)
    with pytest.raises(InputError, match="looped"):
        tr.position_at(1.5)
    np.testing.assert_allclose(tr.position_at([-1.0, 2.0], outside="hold")[:, 0], [0.0, 1.0],
                               rtol=0, atol=0)


def test_gaps_reported_with_default_and_explicit_threshold():
    tr = load_trajectory(FIX / "tum_gaps.txt")
    d = tr.describe()
    assert d["max_gap_s"] == pytest.approx(0.5, rel=1e-9)      # 5 median periods
    assert d["gap_count"] == 2
    assert d["longest_gap_s"] == pytest.approx(2.5, abs=1e-9)
    assert d["gaps"] == [(0.9, 1.0), (3.8, 2.5)]
    d2 = tr.describe(max_gap_s=2.0)
    assert d2["gap_count"] == 1 and d2["gaps"] == [(3.8, 2.5)]
    # speeds exclude the gap steps: x = t so every measured speed is 1 m/s
    assert d["speed_max_mps"] == pytest.approx(1.0, rel=1e-6)
    with pytest.raises(InputError, match="max_gap_s"):
        tr.describe(max_gap_s=-1.0)


def test_resample_split_hold_interpolate():
    tr = load_trajectory(FIX / "tum_gaps.txt")
    segs = tr.resample(0.05)                       # default policy: split
    assert isinstance(segs, list) and len(segs) == 3
    spans = [(s.t_start_s, s.t_end_s) for s in segs]
    np.testing.assert_allclose(spans, [(0.0, 0.9), (1.9, 3.8), (6.3, 7.2)], rtol=0, atol=1e-9)
    for s in segs:
        np.testing.assert_allclose(np.diff(s.t_s), 0.05, rtol=0, atol=1e-9)
        np.testing.assert_allclose(s.pos_m[:, 0], s.t_s, rtol=0, atol=1e-9)  # x = t
        assert s.meta["gap_policy"] == "split"

    held = tr.resample(0.05, gap_policy="hold")
    assert not isinstance(held, list)
    in_gap = (held.t_s > 3.8 + 1e-9) & (held.t_s < 6.3 - 1e-9)
    assert in_gap.sum() == 49
    np.testing.assert_allclose(held.pos_m[in_gap, 0], 3.8, rtol=0, atol=1e-9)
    assert len(held.meta["held_gaps"]) == 2

    interp = tr.resample(0.05, gap_policy="interpolate")
    np.testing.assert_allclose(interp.pos_m[:, 0], interp.t_s, rtol=0, atol=1e-9)
    bridged = interp.meta["bridged_gaps"]
    np.testing.assert_allclose(bridged, [(0.9, 1.0), (3.8, 2.5)], rtol=0, atol=1e-9)

    # a threshold above every gap: nothing is split, nothing recorded
    one = tr.resample(0.05, max_gap_s=3.0)
    assert len(one) == 1 and one[0].meta["gaps"] == ()
    with pytest.raises(InputError, match="gap_policy"):
        tr.resample(0.1, gap_policy="drop")


def test_resample_short_gaps_interpolated_linearly():
    tr = load_trajectory(FIX / "tum_line_10hz.txt")
    (r,) = tr.resample(0.025)
    assert len(r) == 197
    np.testing.assert_allclose(r.pos_m[:, 0], 2.0 * (r.t_s - 100.0), rtol=0, atol=1e-6)


def test_segments_drop_isolated_samples():
    t = np.array([0.0, 0.1, 0.2, 5.0, 10.0, 10.1, 10.2])
    tr = Trajectory(t, np.zeros((7, 3)))
    segs = tr.segments(max_gap_s=1.0)
    assert [len(s) for s in segs] == [3, 3]
    assert segs[0].meta["dropped_samples_s"] == (5.0,)


def test_transformed_and_centered_do_not_touch_the_original():
    tr = _line()
    r = tr.transformed(offset_m=(10, 0, 1), yaw_rad=math.pi / 2, time_shift_s=-0.5)
    np.testing.assert_allclose(r.pos_m[-1], [10 - 2.0, 1.0, 1.0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(r.t_s, tr.t_s - 0.5, rtol=0, atol=1e-15)
    np.testing.assert_allclose(tr.pos_m[-1], [1.0, 2.0, 0.0], rtol=0, atol=0)
    c = tr.centered((150, 150, 5))
    lo, hi = c.pos_m.min(0), c.pos_m.max(0)
    np.testing.assert_allclose(0.5 * (lo + hi), [150, 150, 5], rtol=0, atol=1e-12)
    assert c.t_start_s == 0.0
    # rotation about the centre keeps the centre
    rc = c.transformed(yaw_rad=1.0, rotate_about="centre")
    np.testing.assert_allclose(rc.pos_m.mean(0), c.pos_m.mean(0), rtol=0, atol=1e-9)


def test_looped_pingpong_is_continuous_and_wrap_records_jump():
    tr = _line()                                   # 1 s long, x from 0 to 1
    lp = tr.looped(3.25)
    assert lp.duration_s == pytest.approx(3.25, abs=1e-12)
    steps = np.linalg.norm(np.diff(lp.pos_m, axis=0), axis=1)
    assert steps.max() <= np.linalg.norm([0.1, 0.2, 0]) + 1e-12
    np.testing.assert_allclose(lp.position_at([1.0, 2.0, 3.0, 3.25])[:, 0],
                               [1.0, 0.0, 1.0, 0.75], rtol=0, atol=1e-12)
    wr = tr.looped(2.5, mode="wrap")
    assert wr.meta["wrap_jump_m"] == pytest.approx(math.sqrt(5), rel=1e-12)
    np.testing.assert_allclose(wr.position_at([0.5, 1.6, 2.5])[:, 0], [0.5, 0.5, 0.3],
                               rtol=0, atol=1e-12)
    cut = tr.looped(0.55)
    assert cut.t_end_s == pytest.approx(0.55) and cut.pos_m[-1, 0] == pytest.approx(0.55)


# ---------------------------------------------------------------- properties
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=25, deadline=None)
@given(n=st.integers(2, 40), seed=st.integers(0, 2**32 - 1),
       layout=st.sampled_from(["tum", "csv", "euroc"]))
def test_roundtrip_written_files(tmp_path_factory, n, seed, layout):
    rng = np.random.default_rng(seed)
    t = 1000.0 + np.cumsum(rng.uniform(1e-3, 1.0, n))
    pos = rng.normal(0.0, 50.0, (n, 3))
    d = tmp_path_factory.mktemp("rt")
    t, pos = t.tolist(), pos.tolist()           # plain floats: repr() round-trips exactly
    if layout == "tum":
        text = "".join(f"{a!r} {x!r} {y!r} {z!r} 0 0 0 1\n" for a, (x, y, z) in zip(t, pos))
        t_expect = t
    elif layout == "csv":
        text = "timestamp,tx,ty,tz,qx,qy,qz,qw\n" + "".join(
            f"{a!r},{x!r},{y!r},{z!r},0,0,0,1\n" for a, (x, y, z) in zip(t, pos))
        t_expect = t
    else:
        ns = np.round(np.array(t) * 1e6).astype(np.int64).tolist()
        ns = [v * 1000 for v in ns]
        text = "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m]\n" + "".join(
            f"{a},{x!r},{y!r},{z!r}\n" for a, (x, y, z) in zip(ns, pos))
        t_expect = np.array(ns, dtype=np.float64) * 1e-9
    p = d / f"f.{layout}"
    p.write_text(text)
    tr = load_trajectory(p)
    assert tr.meta["format"] == layout
    np.testing.assert_array_equal(tr.pos_m, pos)
    np.testing.assert_allclose(tr.t_s, t_expect, rtol=1e-15, atol=0)
    # resampling at the median period and interpolating back stays on the polyline
    r = tr.resample(tr.median_dt_s / 2, gap_policy="interpolate")
    np.testing.assert_allclose(r.pos_m, tr.position_at(r.t_s), rtol=0, atol=1e-9)


def test_find_shared_trajectory(monkeypatch, tmp_path):
    from trustloc.mobility.trajectories import find_shared_trajectory

    assert find_shared_trajectory("no-such-flight-file.csv") is None
    f = tmp_path / "x.csv"
    f.write_text("timestamp,tx,ty,tz\n0,0,0,0\n1,1,0,0\n")
    monkeypatch.setenv("TRUSTLOC_TEST_FLIGHT", str(f))
    with pytest.warns(DeprecationWarning, match="TRUSTLOC_TEST_FLIGHT"):   # an alias now
        assert find_shared_trajectory("no-such-flight-file.csv", "TRUSTLOC_TEST_FLIGHT") == f


# ---------------------------------------------------------------- odd but valid files
_PLAIN = "timestamp,tx,ty,tz\n0,0,0,0\n0.5,1,2,3\n1,2,4,6\n"


@pytest.mark.parametrize("name, raw", [
    ("bom", "\ufeff" + _PLAIN),
    ("crlf", _PLAIN.replace("\n", "\r\n")),
    ("cr-only", _PLAIN.replace("\n", "\r")),
    ("bom-crlf", "\ufeff" + _PLAIN.replace("\n", "\r\n")),
    ("trailing-delimiters", "".join(x + ",\n" for x in _PLAIN.splitlines())),
    ("trailing-delimiter-data-only", "timestamp,tx,ty,tz\n0,0,0,0,\n0.5,1,2,3,\n1,2,4,6,\n"),
    ("comments-everywhere", "# exported\n% by hand\ntimestamp,tx,ty,tz\n0,0,0,0\n# mid\n\n"
                            "0.5,1,2,3\n   # indented\n1,2,4,6\n# end\n"),
    ("nan-in-unused-column", "timestamp,tx,ty,tz,qw\n0,0,0,0,nan\n0.5,1,2,3,1\n1,2,4,6,x\n"),
    ("quoted-header", '"timestamp","tx","ty","tz"\n0,0,0,0\n0.5,1,2,3\n1,2,4,6\n'),
])
def test_odd_but_valid_files_read_like_the_plain_one(tmp_path, name, raw):
    p = tmp_path / f"{name}.csv"
    p.write_bytes(raw.encode("utf-8"))
    tr = load_trajectory(p)
    np.testing.assert_array_equal(tr.t_s, [0.0, 0.5, 1.0])
    np.testing.assert_array_equal(tr.pos_m, [[0, 0, 0], [1, 2, 3], [2, 4, 6]])
    assert tr.meta["time_unit"] == "s" and tr.meta["pos_cols"] == ("tx", "ty", "tz")


def test_tum_with_crlf_bom_and_trailing_blanks(tmp_path):
    body = "# timestamp tx ty tz qx qy qz qw\n0 0 0 0 0 0 0 1  \n1 1 2 3 0 0 0 1 \n"
    p = tmp_path / "t.txt"
    p.write_bytes(("\ufeff" + body.replace("\n", "\r\n")).encode("utf-8"))
    tr = load_trajectory(p)
    assert tr.meta["format"] == "tum"
    np.testing.assert_array_equal(tr.pos_m, [[0, 0, 0], [1, 2, 3]])


@pytest.mark.parametrize("body, line, what", [
    # NaN / inf in the middle of a used column: the line, the column and the value
    ("0,0,0,0\n1,1,1,1\n2,nan,2,2\n3,3,3,3\n", 4, "column 2 (tx): non-finite value nan"),
    ("0,0,0,0\n1,1,1,1\n2,2,-inf,2\n3,3,3,3\n", 4, "column 3 (ty): non-finite value -inf"),
    ("0,0,0,0\nnan,1,1,1\n2,2,2,2\n", 3, "column 1 (timestamp): non-finite value nan"),
    ("0,0,0,0\n1,,1,1\n", 3, "column 2 (tx): cannot read ''"),
    # Python's float() takes these, NumPy's loadtxt does not: they used to give only
    # "cannot parse the data rows", without a line
    ("0,0,0,0\n1,1_0,1,1\n", 3, "column 2 (tx): cannot read '1_0'"),
    ("0,0,0,0\n1,\u0661,1,1\n", 3, "column 2 (tx): cannot read"),
    ('0,0,0,0\n1,"1,1,1\n', 3, "cannot parse the row"),
])
def test_bad_values_name_line_and_column(tmp_path, body, line, what):
    p = tmp_path / "bad.csv"
    p.write_text("timestamp,tx,ty,tz\n" + body, encoding="utf-8")
    with pytest.raises(TrajectoryFormatError) as exc:
        load_trajectory(p)
    assert f"line {line}" in str(exc.value) and what in str(exc.value)


@pytest.mark.parametrize("text", ["t\n0\n1\n2\n", "0\n1\n2\n", "t,x\n0,1\n1,2\n"])
def test_too_few_columns_asks_for_options(tmp_path, text):
    p = tmp_path / "narrow.csv"
    p.write_text(text)
    with pytest.raises(TrajectoryFormatError, match="--pos-cols"):
        load_trajectory(p)


def test_resample_split_with_every_segment_too_short_raises():
    # used to return [] silently, while "hold"/"interpolate" raise for the same dt_s
    tr = Trajectory(np.arange(5.0), np.c_[np.arange(5.0), np.zeros(5), np.zeros(5)])
    for policy in ("split", "hold", "interpolate"):
        with pytest.raises(InputError, match="'dt_s' parameter of Trajectory.resample"):
            tr.resample(10.0, gap_policy=policy)
    gappy = Trajectory([0.0, 1.0, 2.0, 50.0, 51.0], np.zeros((5, 3)))
    with pytest.raises(InputError, match=r"longest gap-free segment \(2.0 s\)"):
        gappy.resample(3.0)
    (one,) = gappy.resample(1.5)            # the 1 s segment is dropped, and listed
    assert one.meta["dropped_segments"] == ((50.0, 1.0),)
