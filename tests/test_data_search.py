"""The one data search (trustloc.data): --data, TRUSTLOC_DATA, the checkout's shared data;
deprecated aliases; the synthetic fall back reported on stderr and in summary.json;
--require-data (issue 14, item 5)."""

from __future__ import annotations

import json
import shutil

import _robust_experiments  # noqa: F401  (registers robust-data-probe)
import pytest

import trustloc.data as data
from trustloc.cli import main
from trustloc.data import DATASETS, DataNotFoundError

EUROC = DATASETS["euroc_flight"].relpath
_FLIGHT = "timestamp,tx,ty,tz\n" + "".join(f"{i * 0.05:.2f},{i * 0.01:.3f},0,1\n"
                                           for i in range(400))


@pytest.fixture
def clean_env(monkeypatch):
    for v in (data.DATA_ENV, data.REQUIRE_ENV, "TRUSTLOC_TRAJECTORY", "TRUSTLOC_FLIGHT"):
        # setenv first, so that the teardown also removes what --data/--require-data set
        monkeypatch.setenv(v, "")
        monkeypatch.delenv(v)
    return monkeypatch


@pytest.fixture
def data_dir(tmp_path):
    d = tmp_path / "data"
    (d / "trajectories").mkdir(parents=True)
    (d / EUROC).write_text(_FLIGHT)
    return d


def test_order_explicit_then_env_then_checkout(clean_env, data_dir, tmp_path):
    other = tmp_path / "other"
    (other / "trajectories").mkdir(parents=True)
    (other / EUROC).write_text(_FLIGHT)
    clean_env.setenv(data.DATA_ENV, str(other))
    assert data.locate("euroc_flight", data_dir=data_dir).path == data_dir / EUROC
    loc = data.locate("euroc_flight")
    assert loc.path == other / EUROC and loc.source == data.DATA_ENV
    clean_env.delenv(data.DATA_ENV)
    loc = data.locate("euroc_flight")
    co = data.checkout_data_dir()
    assert loc.source == ("checkout" if co is not None else "none")


def test_only_one_folder_is_searched(clean_env, tmp_path):
    """An explicit folder without the file is 'not found', never another copy elsewhere."""
    empty = tmp_path / "empty"
    empty.mkdir()
    clean_env.setenv(data.DATA_ENV, str(empty))
    loc = data.locate("euroc_flight")
    assert loc.path is None and str(empty) in loc.searched
    assert data.locate("euroc_flight", data_dir=empty).path is None


@pytest.mark.parametrize("how", ["arg", "env"])
def test_bad_data_folder_is_an_error(clean_env, tmp_path, how):
    f = tmp_path / "afile"
    f.write_text("x")
    with pytest.raises(data.ConfigError, match="must be an existing folder"):
        if how == "arg":
            data.locate("euroc_flight", data_dir=f)
        else:
            clean_env.setenv(data.DATA_ENV, str(f))
            data.locate("euroc_flight")


@pytest.mark.parametrize("name, alias", [("euroc_flight", "TRUSTLOC_TRAJECTORY"),
                                         ("uzhfpv_flight", "TRUSTLOC_FLIGHT")])
def test_deprecated_aliases_warn_and_work(clean_env, tmp_path, name, alias):
    f = tmp_path / "my_flight.csv"
    f.write_text(_FLIGHT)
    clean_env.setenv(alias, str(f))
    with pytest.warns(DeprecationWarning, match=alias):
        assert data.find(name) == f
    # --data wins over the alias
    d = tmp_path / "d"
    d.mkdir()
    assert data.find(name, data_dir=d) is None


def test_sim_helpers_use_the_search(clean_env, data_dir):
    from trustloc.sim.security import default_trajectory_path
    from trustloc.sim.tracking import find_flight

    clean_env.setenv(data.DATA_ENV, str(data_dir))
    assert default_trajectory_path() == data_dir / EUROC
    assert find_flight() is None      # not in this folder, and no other folder is searched


def _run_probe(tmp_path, *extra):
    return main(["run", "robust-data-probe", "--out", str(tmp_path / "out"), "--workers", "1",
                 "--quiet", "--no-plot", *extra])


def test_fallback_reported_on_stderr_and_in_summary(clean_env, tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    assert _run_probe(tmp_path, "--data", str(empty)) == 0
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if "euroc_flight not found" in ln]
    assert len(lines) == 1 and "synthetic target motion" in lines[0]
    s = json.loads((tmp_path / "out" / "robust-data-probe" / "summary.json").read_text())
    d = s["data"]["euroc_flight"]
    assert d["found"] is False and d["path"] is None and "synthetic" in d["fallback"]
    assert s["found"] == [False, False]    # the workers saw the same (empty) folder


def test_found_data_recorded_and_used(clean_env, tmp_path, data_dir, capsys):
    assert _run_probe(tmp_path, "--data", str(data_dir)) == 0
    assert "not found" not in capsys.readouterr().err
    s = json.loads((tmp_path / "out" / "robust-data-probe" / "summary.json").read_text())
    assert s["data"]["euroc_flight"]["found"] is True
    assert s["data"]["euroc_flight"]["fallback"] is None
    assert s["found"] == [True, True]


def test_require_data_refuses_before_writing(clean_env, tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    assert _run_probe(tmp_path, "--data", str(empty), "--require-data") == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--require-data" in err[0] and "euroc_flight" in err[0]
    assert not (tmp_path / "out").exists()          # no partial outputs
    clean_env.setenv(data.REQUIRE_ENV, "1")
    with pytest.raises(DataNotFoundError):
        data.check_needs(["euroc_flight"])


def test_data_found_or_not_gives_other_cell_keys(clean_env, tmp_path, data_dir, capsys):
    """Cells computed on the fall back are not resumed once the data are there."""
    empty = tmp_path / "empty"
    empty.mkdir()
    assert _run_probe(tmp_path, "--data", str(empty)) == 0
    cells = tmp_path / "out" / "robust-data-probe" / "cells"
    first = {p.name for p in cells.glob("*.json")}
    assert _run_probe(tmp_path, "--data", str(data_dir)) == 0
    capsys.readouterr()
    s = json.loads((tmp_path / "out" / "robust-data-probe" / "summary.json").read_text())
    assert s["found"] == [True, True]      # recomputed, not the stored fall-back rows
    second = {p.name for p in cells.glob("*.json")}
    assert first.isdisjoint(second)
    # the same bytes elsewhere: the same fingerprint (the keys do not depend on the place)
    copy = tmp_path / "copy"
    shutil.copytree(data_dir, copy)
    assert data.fingerprint({"euroc_flight": {"found": True, "path": str(data_dir / EUROC)}}) \
        == data.fingerprint({"euroc_flight": {"found": True, "path": str(copy / EUROC)}})


def test_trajectory_info_resolves_relative_names_in_data(clean_env, data_dir, capsys):
    assert main(["trajectory", "info", EUROC, "--data", str(data_dir), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["source"] == str(data_dir / EUROC)


@pytest.mark.slow
@pytest.mark.parametrize("cmd", ["remoteid", "localize"])
def test_commands_reading_files_take_data(clean_env, tmp_path, cmd, capsys):
    """A relative input that is not here is looked for in the --data folder."""
    rel = {"remoteid": "remoteid/odid_wifi_bcn_sample.pcap",
           "localize": "measurements/uwb-hanyang/dynamic/LOS_Trajectory_A_Case_1"}[cmd]
    src = data.find(rel)
    if src is None:
        pytest.skip(f"{rel} not in the project's data")
    if cmd == "remoteid":
        pytest.importorskip("scapy")
    d = tmp_path / "d"
    (d / rel).parent.mkdir(parents=True)
    (shutil.copytree if src.is_dir() else shutil.copy)(src, d / rel)
    argv = {"remoteid": ["remoteid", rel, "--no-plot"],
            "localize": ["localize", rel, "--format", "hanyang-uwb", "--no-plot"]}[cmd]
    out = tmp_path / "out"
    assert main([*argv, "--data", str(d), "--out", str(out), "--quiet"]) == 0
    assert any(out.iterdir())
    capsys.readouterr()
    assert main([*argv, "--out", str(tmp_path / "o2"), "--quiet",
                 "--data", str(tmp_path)]) == 1           # not in that folder: one line
    assert capsys.readouterr().err.count("\n") == 1


def test_report_shows_the_fallback(clean_env, tmp_path, capsys):
    from trustloc.report.html import write_report

    empty = tmp_path / "empty"
    empty.mkdir()
    assert _run_probe(tmp_path, "--data", str(empty)) == 0
    capsys.readouterr()
    page = write_report(tmp_path / "out", ids=["robust-data-probe"])
    html = (page if str(page).endswith(".html") else tmp_path / "out" / "report.html")
    text = open(html, encoding="utf-8").read()
    assert "<strong>Data:</strong> euroc_flight was not found" in text
    assert "synthetic target motion" in text


@pytest.mark.parametrize("exp_id", ["reputation-propagation", "rp-gain-map"])
def test_stalking_studies_declare_the_flight_they_fall_back_from(exp_id):
    """The stalking studies follow the EuRoC flight when found: they say so (the summary's
    ``data`` entry, a note) and --require-data refuses to run without it."""
    from trustloc.experiments import get

    assert "euroc_flight" in get(exp_id).data_needs
