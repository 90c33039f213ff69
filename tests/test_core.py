"""Tests of the shared foundations: errors, validation, types, CLI behaviour."""

import subprocess
import sys

import numpy as np
import pytest

import trustloc
from trustloc import errors
from trustloc._validate import as_float_array, as_mask, check_choice, check_in_range
from trustloc.cli import main
from trustloc.types import Links, Status


def test_error_hierarchy():
    for cls in (errors.InputError, errors.GeometryError, errors.ConfigError,
                errors.TrajectoryFormatError):
        assert issubclass(cls, errors.TrustlocError)
        assert issubclass(cls, ValueError)
    assert issubclass(errors.StoreError, RuntimeError)


def test_bad_param_message_form():
    e = errors.bad_param("f", "x", "positive", -1)
    assert str(e) == "The 'x' parameter of f must be positive. Got -1 instead."


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_as_float_array_rejects_non_finite(bad):
    with pytest.raises(errors.InputError, match="'r'.*finite"):
        as_float_array([1.0, bad], "f", "r")


def test_as_float_array_checks():
    with pytest.raises(errors.InputError, match="non-negative"):
        as_float_array([-1.0], "f", "r", nonneg=True)
    with pytest.raises(errors.InputError, match="last axis has size 3"):
        as_float_array(np.zeros((4, 2)), "f", "p", last=3)
    with pytest.raises(errors.InputError, match="numeric"):
        as_float_array(["a"], "f", "p")
    # complex input is rejected, not silently cut to its real part
    with pytest.raises(errors.InputError, match="'p' parameter of f must be a real numeric "
                                                "array. Got 'values of dtype complex128'"):
        as_float_array(np.array([1.0 + 2.0j]), "f", "p")
    with pytest.raises(errors.InputError, match="real numeric"):
        as_float_array(np.complex64(1.0), "f", "p")


def test_as_mask():
    assert as_mask(None, (2, 3), "f").all()
    with pytest.raises(errors.InputError, match="broadcastable"):
        as_mask(np.ones(4, bool), (2, 3), "f")
    with pytest.raises(errors.InputError, match="boolean"):
        as_mask(np.array([0, 2, 1]), (3,), "f")


def test_choice_and_range():
    with pytest.raises(errors.InputError, match="one of"):
        check_choice("x", {"a", "b"}, "f", "mode")
    with pytest.raises(errors.InputError, match=r"in \(0, 1\]"):
        check_in_range(0.0, 0, 1, "f", "p", lo_open=True)
    assert check_in_range(1, 0, 1, "f", "p") == 1.0


def test_links_create_shapes_and_errors():
    L = Links.create(np.zeros((2, 5, 3)), np.ones((2, 5)), 0.5)
    assert L.range_m.shape == (2, 5) and L.sigma_p_m.shape == (2, 5)
    assert (L.anchor_id == np.arange(5)).all()
    with pytest.raises(errors.InputError, match="'range_m'"):
        Links.create(np.zeros((5, 3)), np.ones(4))
    # a measured range may be negative (additive noise near an anchor): kept as measured
    np.testing.assert_array_equal(Links.create(np.zeros((5, 3)), -np.ones(5)).range_m,
                                  -np.ones((1, 5)))
    with pytest.raises(errors.InputError, match="'anchor_pos_m'"):
        Links.create(np.zeros((5, 2)), np.ones(5))
    # ids are not truncated: 1.5 is not silently anchor 1
    with pytest.raises(errors.InputError, match="'anchor_id' parameter of Links.create must "
                                                "be integers"):
        Links.create(np.zeros((3, 3)), np.ones(3), anchor_id=[0.0, 1.5, 2.0])
    with pytest.raises(errors.InputError, match="'anchor_id' parameter of Links.create"):
        Links.create(np.zeros((3, 3)), np.ones(3), anchor_id=[0.0, np.nan, 2.0])
    assert Links.create(np.zeros((3, 3)), np.ones(3), anchor_id=[4.0, 1.0, 2.0]).anchor_id \
        .tolist() == [[4, 1, 2]]


def test_status_codes_stable():
    # stored results refer to these integers: they must never change
    assert [s.value for s in Status] == [0, 1, 2, 3, 4]


def test_cli_help_and_version(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert trustloc.__version__ in capsys.readouterr().out


def test_cli_unknown_experiment_one_line(capsys):
    assert main(["run", "no-such-experiment", "--quiet"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("trustloc: error:")


def test_cli_bad_workers_one_line(capsys):
    ids = list(trustloc.experiments.all_experiments())
    if not ids:
        pytest.skip("no experiment registered yet")
    assert main(["run", ids[0], "--workers", "0", "--quiet"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--workers" in err[0]


@pytest.mark.slow
def test_cli_subprocess_no_traceback(tmp_path):
    p = subprocess.run([sys.executable, "-m", "trustloc", "run", "nope", "--out",
                        str(tmp_path)], capture_output=True, text=True)
    assert p.returncode == 1
    assert "Traceback" not in p.stderr
    assert p.stderr.count("\n") == 1


def test_cli_list_runs(capsys):
    assert main(["list"]) == 0


def _one_error_line(capsys) -> str:
    cap = capsys.readouterr()
    err = cap.err.strip().splitlines()
    assert len(err) == 1, cap.err
    assert "Traceback" not in cap.err
    return err[0]


@pytest.mark.parametrize("where", ["file", "below-a-file"])
def test_cli_out_that_is_not_a_directory_one_line(tmp_path, capsys, where):
    # used to escape as a NotADirectoryError / FileExistsError traceback
    import _exp_fixture  # noqa: F401  (registers "selftest-sweep")

    f = tmp_path / "afile"
    f.write_text("x")
    out = f if where == "file" else f / "sub"
    assert main(["run", "selftest-sweep", "--quick", "--out", str(out), "--workers", "1",
                 "--quiet", "--no-plot"]) == 1
    line = _one_error_line(capsys)
    assert line.startswith("trustloc: error:") and "'--out'" in line and str(out) in line
    assert f.read_text() == "x"


def test_cli_out_without_permission_one_line(tmp_path, capsys, monkeypatch):
    # (simulated: the tests may run as root, who may write anywhere)
    import pathlib

    import _exp_fixture  # noqa: F401

    real_mkdir = pathlib.Path.mkdir

    def mkdir(self, *a, **k):
        if str(self).startswith(str(tmp_path / "ro")):
            raise PermissionError(13, "Permission denied", str(self))
        return real_mkdir(self, *a, **k)

    monkeypatch.setattr(pathlib.Path, "mkdir", mkdir)
    assert main(["run", "selftest-sweep", "--quick", "--out", str(tmp_path / "ro"),
                 "--workers", "1", "--quiet", "--no-plot"]) == 1
    line = _one_error_line(capsys)
    assert "'--out'" in line and "Permission denied" in line


@pytest.mark.parametrize("argv", [
    ["run", "error-model", "--workers", "abc"],
    ["run"],
    ["no-such-command"],
    ["run", "error-model", "--no-such-option"],
    ["reproduce", "--only"],
    ["trajectory", "info"],
    ["trajectory", "info", "f.csv", "--time-unit", "hours"],
])
def test_cli_usage_errors_one_line_exit_2(argv, capsys):
    # argparse's own errors print the whole usage; ours one line, with argparse's status 2
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    line = _one_error_line(capsys)
    assert line.startswith("trustloc") and "error:" in line and "--help" in line


def test_cli_reproduce_only_with_an_unknown_id_runs_nothing(tmp_path, capsys):
    import _exp_fixture  # noqa: F401

    assert main(["reproduce", "--only", "selftest-sweep", "no-such-id", "--quick", "--out",
                 str(tmp_path), "--workers", "1", "--quiet", "--no-plot"]) == 1
    line = _one_error_line(capsys)
    assert "--only ID" in line and "'no-such-id'" in line
    assert list(tmp_path.iterdir()) == []          # every id is checked before any run


def test_cli_reproduce_only_runs_a_repeated_id_once(tmp_path, capsys, monkeypatch):
    import _exp_fixture as selftest

    monkeypatch.setenv(selftest.SelfTestSweep.sleep_env, "0")
    assert main(["reproduce", "--only", "selftest-sweep", "selftest-sweep", "--quick",
                 "--out", str(tmp_path), "--workers", "1", "--quiet", "--no-plot"]) == 0
    out = capsys.readouterr().out
    assert out.count("[selftest-sweep]") == 1 and "(0 resumed)" in out
