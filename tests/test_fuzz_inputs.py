"""Fuzzed and malformed input files (issue 14, item 3): trajectory files and TOML
configurations. Each bad file gets one line naming the file, the line and the problem
(``trustloc: error: ...``, exit 1 through the CLI), never a traceback, and nothing is
evaluated or unpickled."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from _fuzz import FUZZ, mutated
from _fuzz import write as _write
from hypothesis import given
from hypothesis import strategies as st

from trustloc.cli import main
from trustloc.config import load_toml
from trustloc.errors import ConfigError, TrajectoryFormatError
from trustloc.mobility.trajectories import Trajectory, load_trajectory

_GOOD = "timestamp,tx,ty,tz\n" + "".join(f"{i * 0.1:.1f},{i},0,1\n" for i in range(20))


# (name, file content, the problem the message must state, line it must name or None)
_BAD_TRAJECTORIES = [
    ("truncated", _GOOD[: len(_GOOD) // 2 + 3], "cannot read ''", 11),
    ("binary", b"timestamp,tx\n\x00\x01\x02\xff", "binary", 2),
    ("empty", "", "empty file", None),
    ("header-only", "timestamp,tx,ty,tz\n", "header only", 1),
    ("nan", _GOOD.replace("1.0,10,0,1", "1.0,nan,0,1"), "non-finite value nan", 12),
    ("inf", _GOOD.replace("1.0,10,0,1", "1.0,0,-inf,1"), "non-finite value -inf", 12),
    ("overflow", _GOOD.replace("1.0,10,0,1", "1.0,1e400,0,1"), "non-finite value inf", 12),
    ("wrong-delimiter-row", _GOOD.replace("1.0,10,0,1", "1.0;10;0;1"), "missing column", 12),
    ("no-header", "".join(f"{i * 0.1:.1f},{i},0,1\n" for i in range(20)),
     "cannot tell the layout", None),
    ("backward", _GOOD.replace("1.0,10,0,1", "0.5,10,0,1"), "goes backwards", 12),
    ("duplicate", _GOOD.replace("1.0,10,0,1", "0.9,10,0,1"), "duplicate time stamp", 12),
    ("mixed-units", _GOOD.replace("1.0,10,0,1", "1000000000000000000,10,0,1"),
     "look like ns", 12),
    ("unit-in-cell", _GOOD.replace("1.0,10,0,1", "1.0 s,10 m,0,1"), "as a number", 12),
    ("latin-1", _GOOD.encode().replace(b"0.5,5", b"0.5,\xe95"), "not a UTF-8", 7),
    ("one-row", "timestamp,tx,ty,tz\n0,0,0,0\n", "only 1 data row", 2),
    ("unbalanced-quote", _GOOD.replace("1.0,10,0,1", '"1.0,10,0,1'), "cannot", 12),
    ("pickle", pickle.dumps({"t": [0, 1]}), "binary", 1),
]


@pytest.mark.parametrize("name, content, problem, line", _BAD_TRAJECTORIES,
                         ids=[c[0] for c in _BAD_TRAJECTORIES])
def test_bad_trajectory_one_line_with_file_line_problem(tmp_path, name, content, problem,
                                                        line):
    path = _write(tmp_path, f"{name}.csv", content)
    with pytest.raises(TrajectoryFormatError) as ei:
        load_trajectory(path)
    msg = str(ei.value)
    assert "\n" not in msg and msg.startswith(path) and problem in msg
    if line is not None:
        assert f"line {line}" in msg


@pytest.mark.parametrize("name, content, problem, line", _BAD_TRAJECTORIES[:6],
                         ids=[c[0] for c in _BAD_TRAJECTORIES[:6]])
def test_bad_trajectory_cli_exit_1_one_line(tmp_path, capsys, name, content, problem, line):
    path = _write(tmp_path, f"{name}.csv", content)
    assert main(["trajectory", "info", path]) == 1
    cap = capsys.readouterr()
    err = cap.err.strip().splitlines()
    assert cap.out == "" and len(err) == 1 and err[0].startswith("trustloc: error: ")
    assert path in err[0] and problem in err[0]


def test_odd_but_valid_trajectories_load(tmp_path):
    """Semicolons, CRLF, a BOM and a large file are data, not errors."""
    for name, content in [("semi", _GOOD.replace(",", ";")), ("crlf", _GOOD.replace("\n", "\r\n")),
                          ("bom", "\ufeff" + _GOOD)]:
        tr = load_trajectory(_write(tmp_path, f"{name}.csv", content))
        np.testing.assert_array_equal(tr.pos_m[:, 0], np.arange(20.0))
    n = 50_000           # a long flight (200 Hz for 250 s): parsed in one pass
    t = np.arange(n) * 0.005
    big = "timestamp,tx,ty,tz\n" + "\n".join(f"{x:.3f},{x:.3f},0,1" for x in t) + "\n"
    tr = load_trajectory(_write(tmp_path, "big.csv", big))
    assert tr.pos_m.shape == (n, 3) and tr.t_s[-1] == pytest.approx(t[-1])


_TOKENS = st.sampled_from(["0", "1", "-2.5", "1e3", "nan", "inf", "1e400", ",", ";", "\t",
                           " ", "\n", "\r\n", "#", "%", "timestamp", "tx", "ty", "tz", "t [ms]",
                           '"', "x", "\x00", "é", "1_0", "٣"])


@FUZZ
@given(st.one_of(st.binary(max_size=300),
                 st.lists(_TOKENS, max_size=80).map(lambda t: "".join(t).encode())))
def test_fuzzed_trajectory_bytes(tmp_path, data):
    """Anything at all: a valid Trajectory, or a one-line TrajectoryFormatError naming the
    file (never another exception, never a NaN in a loaded flight)."""
    path = _write(tmp_path, "fuzz.csv", data)
    try:
        tr = load_trajectory(path)
    except TrajectoryFormatError as exc:
        msg = str(exc)
        assert "\n" not in msg and msg.startswith(path)
        return
    assert isinstance(tr, Trajectory)
    assert np.all(np.isfinite(tr.t_s)) and np.all(np.isfinite(tr.pos_m))
    assert np.all(np.diff(tr.t_s) > 0)


@FUZZ
@given(st.data())
def test_fuzzed_mutations_of_a_valid_file(tmp_path, data):
    """One byte changed, inserted or dropped, or the file cut anywhere."""
    path = _write(tmp_path, "mut.csv", mutated(data, _GOOD))
    try:
        tr = load_trajectory(path)
    except TrajectoryFormatError as exc:
        assert "\n" not in str(exc) and str(exc).startswith(path)
        return
    assert np.all(np.isfinite(tr.pos_m)) and np.all(np.diff(tr.t_s) > 0)


# ------------------------------------------------------------------------------- TOML
_BAD_TOML = [
    ("truncated", "[ranging]\nn_p = 3.\n", "invalid TOML", 2),
    ("binary", b"d_max_m = 1\n\xff\xfe\x00", "not a UTF-8", 2),
    ("duplicate", "d_max_m = 50.0\nd_max_m = 51.0\n", "invalid TOML", 2),
    ("nan", "hist_range_m = 1.0\nd_max_m = nan\n", "d_max_m", 2),
    ("inf", "d_max_m = inf\n", "d_max_m", 1),
    ("huge-int", "hist_bins = 1" + "0" * 400 + "\n", "hist_bins", 1),
    ("huge-int-for-float", "\n\nd_max_m = 1" + "0" * 400 + "\n", "too large", 3),
    ("beyond-int64", "pdf_blocks = 9223372036854775808\n", "pdf_blocks", 1),
    ("wrong-type", "[ranging]\nn_p = \"3\"\n", "ranging.n_p", 2),
    ("unknown-key", "d_max_m = 5.0\n\n[ranging]\nn_pp = 3\n", "did you mean 'n_p'", 4),
    ("missing-table-header", "d_max_m = 5.0\nn_p = 3.0\n", "unknown config key 'n_p'", 2),
    ("array-of-tables", "[[ranging]]\nn_p = 1\n", "must be a table", 1),
    ("mixed-units", "d_max_m = \"50 m\"\n", "d_max_m", 1),
    ("csv-not-toml", "a,b,c\n1,2,3\n", "invalid TOML", 1),
    ("pickle", pickle.dumps({"d_max_m": 1.0}), "", None),
]


@pytest.mark.parametrize("name, content, problem, line", _BAD_TOML,
                         ids=[c[0] for c in _BAD_TOML])
def test_bad_toml_one_line_with_file_line_problem(tmp_path, capsys, name, content, problem,
                                                  line):
    path = _write(tmp_path, f"{name}.toml", content)
    out = tmp_path / "out"
    assert main(["run", "error-model", "--quick", "--config", path, "--out", str(out),
                 "--workers", "1", "--quiet", "--no-plot"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"trustloc: error: {path}")
    assert problem in err[0]
    if line is not None:
        assert f"line {line}" in err[0], err[0]
    assert not out.exists()                   # nothing written before the check


def test_empty_toml_is_an_empty_table(tmp_path):
    assert load_toml(_write(tmp_path, "e.toml", "")) == {}
    assert load_toml(_write(tmp_path, "c.toml", "# only a comment\n")) == {}


def test_huge_toml_refused_without_reading(tmp_path):
    from trustloc.config.tree import MAX_TOML_BYTES

    p = tmp_path / "huge.toml"
    with open(p, "wb") as fh:
        fh.truncate(MAX_TOML_BYTES + 1)       # sparse: no real disk used
    with pytest.raises(ConfigError, match="not a configuration file"):
        load_toml(p)


@FUZZ
@given(st.one_of(st.binary(max_size=200),
                 st.lists(st.sampled_from(["d_max_m", "hist_bins", "[ranging]", "n_p", "=",
                                           " ", "\n", "1", "-1", "2.5", "nan", "inf", '"x"',
                                           "[", "]", "{", "}", ",", "#", "'''", "true",
                                           "1" + "0" * 30, "[[a]]", ".", "position.low"]),
                          max_size=40).map(lambda t: "".join(t).encode())))
def test_fuzzed_toml(tmp_path, data):
    """Any bytes as --config: a valid configuration or one ConfigError line naming the file."""
    from trustloc.experiments import get

    path = _write(tmp_path, "fuzz.toml", data)
    try:
        get("error-model").config(quick=True, files=[path])
    except ConfigError as exc:
        msg = str(exc)
        assert "\n" not in msg
        assert msg.startswith(path) or "config key" in msg or "configuration" in msg


def test_nothing_untrusted_is_evaluated(tmp_path, monkeypatch):
    """A config or trajectory holding Python code or a pickle is never run."""
    import builtins

    from trustloc.experiments import all_experiments, get

    all_experiments()        # imported first: dataclasses build their methods with exec()
    calls = []
    code = "__import__('os').system('touch PWNED')"

    def spy(real, name):
        # typing evaluates the package's own annotations with eval(); what must never reach
        # eval/exec/compile is text from the files
        def f(*a, **k):
            if any(isinstance(x, (str, bytes)) and "PWNED" in str(x) for x in a):
                calls.append(name)
            return real(*a, **k)
        return f

    for name in ("eval", "exec", "compile"):
        monkeypatch.setattr(builtins, name, spy(getattr(builtins, name), name))
    monkeypatch.setattr(pickle, "loads", lambda *a, **k: calls.append("pickle") or None)
    monkeypatch.setattr(pickle, "load", lambda *a, **k: calls.append("pickle") or None)
    p = _write(tmp_path, "code.toml", f'd_max_m = "{code}"\n')
    with pytest.raises(ConfigError):
        get("error-model").config(files=[p])
    with pytest.raises(TrajectoryFormatError):
        load_trajectory(_write(tmp_path, "code.csv", f"timestamp,tx,ty,tz\n{code},0,0,0\n"))
    with pytest.raises(TrajectoryFormatError):
        load_trajectory(_write(tmp_path, "p.csv", pickle.dumps([1, 2, 3])))
    assert calls == [] and not (tmp_path / "PWNED").exists()
