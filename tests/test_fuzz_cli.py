"""Every command's argument parsing and run, fuzzed (issue 22, item 8): two outcomes only.

A command line ends in a result (exit 0), one ``trustloc: error: ...`` line with exit 1,
or — for a usage error — one line with argparse's exit status 2. Never a traceback, never
an internal error, never several lines. The audit's corpus itself (the bad inputs and
faults the issue lists, tallied) is ``benchmarks/audit_corpus.py``; its reader categories
run here as a slow test.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from _fuzz import FUZZ
from hypothesis import given
from hypothesis import strategies as st

from trustloc.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[1]

LOG = ("t_s,target_id,anchor_id,anchor_x_m,anchor_y_m,anchor_z_m,range_m\n"
       + "".join(f"{0.1 * k + 0.01 * j:.2f},tag,A{j},{x},{y},{z},{5 + 0.1 * k + j}\n"
                 for k in range(20) for j, (x, y, z) in
                 enumerate([(0, 0, 0), (20, 0, 1), (0, 20, 2), (20, 20, 8)])))
TRACK = "t_s,x_m,y_m,z_m\n" + "".join(f"{0.1 * k:.1f},{k},0,1\n" for k in range(20))

#: option values worth trying anywhere
_VALUES = st.sampled_from(["", "0", "-1", "1", "1e308", "-1e308", "1e-300", "nan", "inf",
                           "x", "log", "csv", "tad", "none", "ekf", "plain", "hanyang", "s",
                           "ns", "log.csv", "track.csv", "missing.csv", "out", "epoch_s=0",
                           "epoch_s=1e-300", "epoch_s=0.2", "a=b=c", "=", "[", '"', "A",
                           "10", "e", "50,8,100", "91,0,0", "é", "\x00x"])

_COMMANDS = {
    "localize": ["--format", "--truth", "--no-truth", "--method", "--detector", "--set",
                 "--height", "--ranges", "--protocol", "--target", "--columns",
                 "--time-unit", "--delimiter", "--height-offset", "--no-plot", "--quiet"],
    "evaluate": ["--truth", "--protocol", "--trajectory-type", "--height-offset",
                 "--time-unit", "--truth-format", "--no-plot", "--quiet"],
    "calibrate": ["--format", "--log-base", "--rssi-column", "--range-column",
                  "--confidence", "--no-plot", "--quiet"],
    "trajectory info": ["--format", "--time-col", "--pos-cols", "--time-unit",
                        "--delimiter", "--max-gap", "--json"],
    "config show": ["--quick", "--keys", "--bare", "--set"],
    "remoteid": ["--receiver", "--epoch", "--demo-runs", "--seed", "--ranging"],
    "simulate": ["--config", "--set", "--seed", "--workers", "--backend", "--scheduler"],
    "run": ["--seed", "--workers", "--backend", "--set", "--quick"],
}
_FLAGS = {"--no-truth", "--no-plot", "--quiet", "--json", "--quick", "--keys", "--bare"}


def _argv(data, command: str) -> list[str]:
    argv = command.split()
    if command in ("localize", "evaluate", "calibrate", "trajectory info", "remoteid"):
        argv.append(data.draw(st.sampled_from(["log.csv", "track.csv", "st", "missing.csv",
                                               "x.pcap"])))
    elif command in ("config show", "run"):
        argv.append(data.draw(st.sampled_from(["simulate", "error-model", "nope"])))
    for _ in range(data.draw(st.integers(0, 4))):
        opt = data.draw(st.sampled_from(_COMMANDS[command]))
        argv.append(opt)
        if opt not in _FLAGS and data.draw(st.integers(0, 9)) > 0:
            argv.append(data.draw(_VALUES))
    return argv


def _outcome(capsys, argv) -> None:
    """The two outcomes (and argparse's usage error)."""
    try:
        rc = main(argv)
    except SystemExit as e:           # argparse: a usage error, or --help / --version
        err = capsys.readouterr().err.strip().splitlines()
        assert e.code == 2 and len(err) == 1 and "error:" in err[0], (argv, err)
        return
    cap = capsys.readouterr()
    err = cap.err.strip().splitlines()
    assert rc in (0, 1), (argv, rc)
    if rc == 1 and err and "got a fix" in err[-1]:
        # localize's own outcome for a run without a single fix: exit 1 and one warning
        assert err[-1].startswith("trustloc: warning: "), (argv, err)
        return
    if rc == 1:
        assert len(err) == 1 and err[0].startswith("trustloc: error: "), (argv, err)
    else:
        assert not any(e.startswith("trustloc: error") for e in err), (argv, err)


@FUZZ
@given(st.data())
def test_fuzzed_argument_parsing_of_every_command(capsys, data):
    """Parsing alone, for every command: a Namespace or one usage line with exit 2."""
    command = data.draw(st.sampled_from(sorted(_COMMANDS)))
    argv = _argv(data, command)
    try:
        build_parser().parse_args(argv)
    except SystemExit as e:
        err = capsys.readouterr().err.strip().splitlines()
        assert e.code == 2 and len(err) == 1 and "error:" in err[0], (argv, err)


@FUZZ
@given(st.data())
def test_fuzzed_command_lines_run(tmp_path_factory, monkeypatch, capsys, data):
    """The cheap commands run on tiny inputs with fuzzed options: a result or one line."""
    d = tmp_path_factory.mktemp("cli")
    (d / "log.csv").write_text(LOG)
    (d / "track.csv").write_text(TRACK)
    (d / "st").mkdir()
    for dist in (2, 4):
        (d / "st" / f"{dist}m.csv").write_text(
            "RSSI(dBm),Distance\n" + "".join(f"{-50 - dist - j % 3},{dist}\n"
                                             for j in range(6)))
    monkeypatch.chdir(d)
    command = data.draw(st.sampled_from(["localize", "evaluate", "calibrate",
                                         "trajectory info", "config show"]))
    argv = _argv(data, command)
    if command in ("localize", "evaluate", "calibrate"):
        argv += ["--out", "out", "--no-plot"]
    _outcome(capsys, argv)


@pytest.mark.slow
def test_audit_corpus_reader_categories_all_handled(tmp_path):
    """benchmarks/audit_corpus.py on the readers' shapes (metadata lines, quoting, overflow,
    encodings, sizes, out-of-span stamps, ids) and the usage errors: 0 failed."""
    import json

    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    shards = 2                                    # two processes side by side (2 cores)
    procs = []
    for k in range(shards):
        out = tmp_path / f"tally{k}.json"
        procs.append((out, subprocess.Popen(
            [sys.executable, str(ROOT / "benchmarks" / "audit_corpus.py"), "--only",
             "metadata", "quoting", "overflow", "encoding", "sizes", "stamps", "ids", "usage",
             "--shard", f"{k}/{shards}", "--json", str(out)],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)))
    tried = failed = 0
    report = ""
    for out, p in procs:
        report += p.communicate(timeout=1200)[0][-1500:]
        tally = json.loads(out.read_text())
        tried += tally["total"]["tried"]
        failed += tally["total"]["failed"]
    assert tried >= 100
    assert failed == 0, report
