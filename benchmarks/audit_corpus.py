"""The audit's bad inputs and faults, rerun through ``trustloc`` (issue 22): a tally.

Every case runs ``trustloc.cli.main(argv)`` in a forked child (the package imported once
in the parent), in its own folder, under an address-space limit (``--mem-gib``, default 3)
and a time limit (``--timeout``, default 90 s). A case is *handled* when the run ends in one
of the rule's outcomes:

* exit 0 (a result) where the input is valid (``expect`` "ok" or "either");
* exit 0 with the lost value counted in the summary line ("dropped ...") where the input
  holds a value the readers' lost-value policy drops (``expect`` "dropped": a NaN cell,
  an RSSI of 1e308);
* exit 1 with exactly one stderr line ``trustloc: error: ...`` (not an internal error, not
  "out of memory") where the input is bad ("error" or "either"), and no output folder left
  behind (or the previous one unchanged);
* exit 2 with one stderr line for a usage error ("usage").

Anything else — a traceback, an internal error, several lines, exit 0 on bad input, a
timeout, the memory limit, a partial output — is *failed*. Run::

    python benchmarks/audit_corpus.py [--only CATEGORY] [--json FILE] [-v]

It prints ``tried / handled / failed`` per category and in all, and each failure.
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import os
import resource
import shutil
import signal
import struct
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))


@dataclass
class Case:
    category: str
    name: str
    argv: list
    expect: str                 # "ok", "error", "either", "usage", "dropped"
    files: dict = field(default_factory=dict)     # relative path -> str | bytes
    out: str | None = "out"     # the --out folder that must not be left by a failure
    prior: bool = False         # an earlier run's outputs exist in out (must stay as they were)


# ----------------------------------------------------------------------------- inputs
HEADER = "t_s,target_id,anchor_id,anchor_x_m,anchor_y_m,anchor_z_m,range_m,rssi_dbm"
_ANCH = [(0.0, 0.0, 0.0), (20.0, 0.0, 1.0), (0.0, 20.0, 2.0), (20.0, 20.0, 8.0),
         (10.0, -5.0, 5.0)]


def log_rows(n_steps=30, t0=0.0):
    rows = []
    for k in range(n_steps):
        p = np.array([5.0 + 0.2 * k, 6.0, 3.0])
        for j, a in enumerate(_ANCH):
            r = float(np.linalg.norm(p - np.array(a)))
            rows.append(f"{t0 + 0.1 * k + 0.001 * j:.3f},tag,A{j},{a[0]},{a[1]},{a[2]},"
                        f"{r:.6f},-60")
    return rows


ROWS = log_rows()
GOOD = HEADER + "\n" + "\n".join(ROWS) + "\n"
TRUTH = "t_s,x,y,z\n" + "".join(f"{0.1 * k:.3f},{5.0 + 0.2 * k},6.0,3.0\n" for k in range(30))
META = '#trustloc-log {"format_version": 1}\n'


def with_row(i, row, text=GOOD):
    lines = text.splitlines()
    lines[i] = row
    return "\n".join(lines) + "\n"


def cell(i, col, value, text=GOOD):
    lines = text.splitlines()
    c = lines[i].split(",")
    c[col] = value
    lines[i] = ",".join(c)
    return "\n".join(lines) + "\n"


def geo_log(lat0=50.0, bad=None):
    rows = ["t_s,target_id,anchor_id,lat_deg,lon_deg,alt_m,range_m"]
    for k in range(30):
        for j in range(5):
            lat = lat0 + 1e-4 * (j % 3)
            lon = 8.0 + 1e-4 * (j // 2)
            rows.append(f"{0.1 * k + 0.001 * j:.3f},tag,A{j},{lat},{lon},{j * 2.0},{20 + j}")
    if bad:
        rows[bad[0]] = bad[1]
    return "\n".join(rows) + "\n"


def static_files(rssi=lambda d, j: -40.0 - 20 * np.log10(d) + 0.5 * ((j % 5) - 2),
                 dists=(2, 4, 8), prefix="st/"):
    return {f"{prefix}{d}m.csv": "RSSI(dBm),Distance\n" + "".join(
        f"{float(rssi(d, j))!r},{d}\n" for j in range(20)) for d in dists}


def hanyang_case(swap=False, dup=False):
    """A small Hanyang-style case folder from the shared data (first 200 rows)."""
    from trustloc.data import find

    root = find("measurements/uwb-hanyang/dynamic/LOS_Trajectory_A_Case_1")
    if root is None:
        return None
    files = {}
    for f in sorted(Path(root).glob("A*.csv")):
        files[f"LOS_Trajectory_A_Case_1/{f.name}"] = "\n".join(
            f.read_text().splitlines()) + "\n"
    tr = (Path(root) / "trajectory.csv").read_text().splitlines()
    if swap:
        tr[100], tr[101] = tr[101], tr[100]
    if dup:
        tr[101] = tr[100]
    files["LOS_Trajectory_A_Case_1/trajectory.csv"] = "\n".join(tr) + "\n"
    return files


def capture_bytes(name):
    from trustloc.data import find

    p = find(f"remoteid/{name}")
    return None if p is None else Path(p).read_bytes()


def pcap_stamped(raw: bytes, sec: int) -> bytes | None:
    """A classic pcap with its first packet stamped at ``sec`` (e.g. 2106)."""
    if raw is None or len(raw) < 40:
        return None
    magic = raw[:4]
    if magic in (b"\xd4\xc3\xb2\xa1", b"\x4d\x3c\xb2\xa1"):
        fmt = "<I"
    elif magic in (b"\xa1\xb2\xc3\xd4", b"\xa1\xb2\x3c\x4d"):
        fmt = ">I"
    else:
        return None
    b = bytearray(raw)
    b[24:28] = struct.pack(fmt, sec)
    return bytes(b)


def mutate(raw: bytes, seed: int, n: int = 6) -> bytes:
    rng = np.random.default_rng(seed)
    b = bytearray(raw)
    for _ in range(n):
        i = int(rng.integers(0, len(b)))
        b[i] = int(rng.integers(0, 256))
    return bytes(b)


# ----------------------------------------------------------------------------- the corpus
def corpus() -> list[Case]:
    C: list[Case] = []

    def add(cat, name, argv, expect, files=None, out="out", prior=False):
        C.append(Case(cat, name, list(argv), expect, dict(files or {}), out, prior))

    loc = ["localize", "in.csv", "--out", "out", "--no-plot", "--quiet"]

    def log_case(cat, name, text, expect="error", extra=()):
        add(cat, name, [*loc, *extra], expect, {"in.csv": text})

    # metadata lines
    for i, m in enumerate(["[1,2]", '"x"', "1", "null", "true", '{"origin": "x"}',
                           '{"origin": {"lat_deg": "a", "lon_deg": 8, "alt_m": 0}}',
                           '{"origin": {"lat_deg": 50, "lon_deg": 8}}',
                           '{"origin": {"lat_deg": 91, "lon_deg": 8, "alt_m": 0}}',
                           '{"origin": {"lat_deg": NaN, "lon_deg": 8, "alt_m": 0}}',
                           '{"origin": [50, 8]}', "{bad json", "{" * 5000 + "}" * 5000,
                           "[" * 100000, '{"format_version": 1, "origin": null}',
                           '{"origin": {"lat_deg": 50, "lon_deg": 8, "alt_m": 1e308}}']):
        ok = m in ('{"format_version": 1, "origin": null}',)
        log_case("metadata", f"meta-{i}", f"#trustloc-log {m}\n" + GOOD,
                 "ok" if ok else "error")
    for i, m in enumerate(["[1,2]", '{"origin": "x"}', '{"origin": {"lat_deg": 91}}',
                           '{"origin": {"lat_deg": 50, "lon_deg": 8, "alt_m": 0}}']):
        ok = i == 3
        add("metadata", f"geo-meta-{i}", loc, "ok" if ok else "error",
            {"in.csv": f"#trustloc-log {m}\n" + geo_log()})
    # quoting
    log_case("quoting", "open-quote-row", with_row(5, '"' + ROWS[4]))
    log_case("quoting", "open-quote-mid", cell(5, 1, '"tag'))
    log_case("quoting", "quote-in-header", '"t_s,target_id\n' + "\n".join(ROWS) + "\n")
    log_case("quoting", "quoted-fields-valid", cell(5, 1, '"tag"'), "ok")
    log_case("quoting", "quoted-number-valid", cell(5, 6, '"5.5"'), "ok")
    log_case("quoting", "quote-then-text", cell(5, 1, '"tag"x'))
    log_case("quoting", "empty-quoted", cell(5, 1, '""'), "either")
    log_case("quoting", "quoted-comma", cell(5, 2, '"A,1"'), "either")
    log_case("quoting", "last-row-open-quote", GOOD + '"1.0,tag')
    log_case("quoting", "quote-every-row", "\n".join([HEADER] + ['"' + r for r in ROWS]) + "\n")
    # overflow and physical ranges
    for col, v in [(0, "-1e308"), (0, "1e308"), (0, "1e400"), (6, "1e308"), (3, "1e308"),
                   (4, "-1e308"), (5, "1e300"), (7, "1e308"), (7, "-1e308"), (6, "1e-320"),
                   (0, "-0"), (6, "-5.0"), (0, "9e15"), (0, "-9e15")]:
        # the lost-value policy drops an implausible value and counts it (a result), the
        # reader refuses what it cannot parse (one line): either is the rule
        log_case("overflow", f"col{col}={v}", cell(5, col, v), "either")
    log_case("overflow", "dup-1e308", with_row(6, ROWS[4].rsplit(",", 2)[0] + ",1e308,-60",
                                               with_row(5, ROWS[4].rsplit(",", 2)[0]
                                                        + ",1e308,-60")), "either")
    log_case("overflow", "dup-5e8", with_row(6, ROWS[4].rsplit(",", 2)[0] + ",5e8,-60",
                                             with_row(5, ROWS[4].rsplit(",", 2)[0]
                                                      + ",5e8,-60")), "either")
    log_case("overflow", "sigma-1e308", HEADER + ",anchor_sigma_m\n"
             + "\n".join(r + ",1e308" for r in ROWS) + "\n", "either")
    log_case("overflow", "sigma-1e200", HEADER + ",anchor_sigma_m\n"
             + "\n".join(r + ",1e200" for r in ROWS) + "\n", "either")
    for i, row in enumerate(["0.1,tag,A0,91,8,0,20", "0.1,tag,A0,-90.5,8,0,20",
                             "0.1,tag,A0,50,181,0,20", "0.1,tag,A0,50,8,1e308,20",
                             "0.1,tag,A0,50,8,0,1e308", "0.1,tag,A0,nan,8,0,20"]):
        add("overflow", f"geo-{i}", loc, "either", {"in.csv": geo_log(bad=(3, row))})
    add("overflow", "geo-valid", loc, "ok", {"in.csv": geo_log()})
    # encodings
    log_case("encoding", "latin-1", GOOD.encode().replace(b"A3", b"A\xe9", 1))
    log_case("encoding", "utf-16", GOOD.encode("utf-16"))
    log_case("encoding", "utf-8-bom", "\ufeff" + GOOD, "ok")
    log_case("encoding", "random-binary", bytes(np.random.default_rng(1).integers(
        0, 256, 4000, dtype=np.uint8)))
    log_case("encoding", "nul-padding", GOOD + "\x00" * 500, "ok")
    log_case("encoding", "nul-inside", cell(5, 1, "ta\x00g"))
    log_case("encoding", "crlf", GOOD.replace("\n", "\r\n"), "ok")
    log_case("encoding", "cr-only", GOOD.replace("\n", "\r"), "either")
    log_case("encoding", "pickle", b"\x80\x04\x95" + b"\x00" * 40)
    log_case("encoding", "gzip", b"\x1f\x8b\x08\x00" + b"\x00" * 100)
    # sizes
    log_case("sizes", "field-140k", cell(5, 1, "x" * 140_000))
    log_case("sizes", "field-4096", cell(5, 1, "x" * 4000), "either")
    log_case("sizes", "line-2M", GOOD + "1" * 2_000_000 + "\n")
    log_case("sizes", "10k-columns", HEADER + "," + ",".join(f"c{i}" for i in range(10000))
             + "\n" + "\n".join(r + "," * 10000 for r in ROWS) + "\n", "either")
    log_case("sizes", "empty", "")
    log_case("sizes", "header-only", HEADER + "\n")
    log_case("sizes", "meta-only", META)
    log_case("sizes", "one-row", HEADER + "\n" + ROWS[0] + "\n", "either")
    log_case("sizes", "blank-lines-only", "\n\n\n\n")
    log_case("sizes", "short-rows", GOOD + "Distance Mean,10.08\n", "ok")
    log_case("sizes", "long-row", with_row(5, ROWS[4] + ",7"))
    # time stamps
    far = [r.replace(r.split(",")[0], "4291747200.0", 1) if i == 10 else r
           for i, r in enumerate(ROWS)]
    log_case("stamps", "one-in-2106", HEADER + "\n" + "\n".join(far) + "\n", "ok")
    log_case("stamps", "one-at-minus-1e308", cell(5, 0, "-1e308"), "either")
    two = log_rows(30) + log_rows(30, t0=3.2e9)
    log_case("stamps", "two-sessions-100y", HEADER + "\n" + "\n".join(two) + "\n", "either")
    log_case("stamps", "reversed", HEADER + "\n" + "\n".join(reversed(ROWS)) + "\n", "ok")
    log_case("stamps", "all-same", HEADER + "\n" + "\n".join(
        "0.0," + r.split(",", 1)[1] for r in ROWS) + "\n", "either")
    log_case("stamps", "ns-stamps", HEADER + "\n" + "\n".join(
        f"{1.7e18 + i * 1e8:.0f}," + r.split(",", 1)[1] for i, r in enumerate(ROWS)) + "\n",
             "either")
    # ids
    log_case("ids", "formula-ids", GOOD.replace(",A1,", ",=HYPERLINK(\"x\"),"), "ok")
    log_case("ids", "huge-number-ids", GOOD.replace(",A1,", ",1000000000000,"), "ok")
    log_case("ids", "unicode-ids", GOOD.replace(",A1,", ",锚1,"), "ok")
    log_case("ids", "blank-id", cell(5, 2, ""), "ok")
    log_case("ids", "space-id", cell(5, 2, "  "), "ok")
    # localize configuration and options
    for s in ["epoch_s=1e-300", "epoch_s=0", "epoch_s=-1", "epoch_s=nan", "epoch_s=inf",
              "epoch_s=1e-9", "epoch_s=1e308", "anchor_sigma_m=1e308", "max_age_s=1e308",
              "method=nope", "jump_gate_max=100000000000000000000000", "range_sigma_m=0",
              "gate_chi2=1e-300", "height_m=1e308", "accel_sigma=1e200", "nope=1",
              "epoch_s=\"0.1\"", "epoch_s=[0.1]", "epoch_s={a=1}", "=1", "epoch_s"]:
        add("config", f"localize-set-{s}", [*loc, "--set", s], "error", {"in.csv": GOOD})
    add("config", "localize-set-ok", [*loc, "--set", "epoch_s=0.2"], "ok", {"in.csv": GOOD})
    add("config", "localize-config-deep", [*loc, "--config", "c.toml"], "error",
        {"in.csv": GOOD, "c.toml": "a = " + "[" * 5000 + "]" * 5000 + "\n"})
    add("config", "localize-config-binary", [*loc, "--config", "c.toml"], "error",
        {"in.csv": GOOD, "c.toml": b"\xff\xfe\x00\x01"})
    add("config", "localize-ranging-missing", [*loc, "--ranges", "rssi"], "error",
        {"in.csv": GOOD})
    add("config", "localize-ranging-bad", [*loc, "--ranges", "rssi", "--ranging", "r.toml"],
        "error", {"in.csv": GOOD, "r.toml": "n_p = -1\n"})
    add("config", "localize-detector-bad", [*loc, "--detector", "nope"], "error",
        {"in.csv": GOOD})
    add("config", "localize-detector-tad", [*loc, "--detector", "tad"], "ok",
        {"in.csv": GOOD})
    add("config", "localize-height-nan", [*loc, "--method", "gn-h", "--height", "nan"],
        "error", {"in.csv": GOOD})
    add("config", "localize-target-nope", [*loc, "--target", "nope"], "error",
        {"in.csv": GOOD})
    add("config", "localize-csv-columns-bad", ["localize", "in.csv", "--format", "csv",
                                               "--columns", "t_s", "--out", "out"], "error",
        {"in.csv": GOOD})
    add("config", "localize-csv-delim-bad", ["localize", "in.csv", "--format", "csv",
                                             "--delimiter", ";;", "--out", "out"], "error",
        {"in.csv": GOOD})
    add("config", "localize-missing-file", loc, "error", {})
    add("config", "localize-folder-as-log", loc, "error", {"in.csv/x": "1"})
    add("config", "localize-out-is-file", loc, "error", {"in.csv": GOOD, "out": "x"},
        out=None)
    # truth
    tl = [*loc, "--truth", "truth.csv"]
    for name, tr, exp in [("ok", TRUTH, "ok"), ("missing", None, "error"),
                          ("empty", "", "error"), ("binary", b"\x00\xff\x01" * 50, "error"),
                          ("dup", TRUTH.replace("0.500,", "0.400,"), "error"),
                          ("backwards", TRUTH.replace("0.500,", "0.350,"), "error"),
                          ("latin-1", TRUTH.encode().replace(b"6.0", b"\xe9", 1), "error"),
                          ("nan", TRUTH.replace("6.0,3.0\n", "nan,3.0\n", 1), "error")]:
        files = {"in.csv": GOOD}
        if tr is not None:
            files["truth.csv"] = tr
        add("truth", f"truth-{name}", tl, exp, files)
        if exp == "error":
            add("truth", f"truth-{name}-prior", tl, exp, files, prior=True)
    hy = hanyang_case()
    if hy is not None:
        hl = ["localize", "LOS_Trajectory_A_Case_1", "--format", "hanyang-uwb", "--out", "out",
              "--no-plot", "--quiet"]
        add("truth", "hanyang-ok", hl, "ok", hy)
        add("truth", "hanyang-swapped", hl, "error", hanyang_case(swap=True))
        add("truth", "hanyang-dup", hl, "error", hanyang_case(dup=True))
        add("truth", "hanyang-swapped-evaluate",
            ["evaluate", "LOS_Trajectory_A_Case_1/LS.csv", "--protocol", "hanyang", "--out",
             "out", "--no-plot"], "error",
            {**hanyang_case(swap=True), "LOS_Trajectory_A_Case_1/LS.csv": hanyang_ls()})
    # evaluate
    ev = ["evaluate", "track.csv", "--truth", "truth.csv", "--out", "out", "--no-plot"]
    track = "t_s,x_m,y_m,z_m,status\n" + "".join(
        f"{0.1 * k:.3f},{5.0 + 0.2 * k},6.0,3.0,OK\n" for k in range(30))
    for name, tr, exp in [("ok", track, "ok"), ("binary", b"\x00\x01\xff" * 100, "error"),
                          ("latin-1", track.encode().replace(b"6.0", b"\xe9", 1), "error"),
                          ("empty", "", "error"), ("text", "hello world\n", "error"),
                          ("tum-text", "0.0 a b c 0 0 0 1\n", "error"),
                          ("nan", track.replace("6.0,3.0,OK\n", "nan,3.0,OK\n", 1),
                           "dropped"),
                          ("1e308", track.replace("6.0,3.0,OK\n", "1e308,3.0,OK\n", 1),
                           "either"),
                          ("quote", track.replace("0.500,", '"0.500,'), "error")]:
        add("evaluate", f"track-{name}", ev, exp, {"track.csv": tr, "truth.csv": TRUTH})
    add("evaluate", "truth-missing", ev, "error", {"track.csv": track})
    add("evaluate", "height-offset-nan", [*ev, "--height-offset", "nan"], "error",
        {"track.csv": track, "truth.csv": TRUTH})
    add("evaluate", "time-unit-wrong", [*ev, "--time-unit", "ns"], "either",
        {"track.csv": track, "truth.csv": TRUTH})
    # calibrate
    cal = ["calibrate", "st", "--out", "out", "--no-plot", "--quiet"]
    add("calibrate", "ok", cal, "ok", static_files())
    add("calibrate", "constant-rssi", cal, "error", static_files(lambda d, j: -60.0))
    cal_loud = [a for a in cal if a != "--quiet"]     # the summary line names the drops
    add("calibrate", "p0-1.86e305", cal_loud, "dropped",
        static_files(lambda d, j: 1.86e305 if j == 0 else -60.0 - d))
    add("calibrate", "one-distance", cal, "error", static_files(dists=(4,)))
    add("calibrate", "nan-cell", cal_loud, "dropped", {**static_files(), "st/2m.csv":
                                                "RSSI(dBm),Distance\nnan,2\n-50,2\n"})
    add("calibrate", "binary-file", cal, "error", {**static_files(),
                                                   "st/2m.csv": b"\x00\xff" * 100})
    add("calibrate", "latin-1", cal, "error", {**static_files(), "st/2m.csv":
                                               b"RSSI(dBm),Distance\n-5\xe9,2\n"})
    add("calibrate", "empty-folder", cal, "error", {"st/readme.txt": "x"})
    add("calibrate", "not-a-folder", cal, "error", {"st": "x"})
    add("calibrate", "missing-column", cal, "error", {**static_files(), "st/2m.csv":
                                                      "rssi,Distance\n-50,2\n"})
    add("calibrate", "zero-distance", cal, "error", {**static_files(), "st/0m.csv":
                                                     "RSSI(dBm),Distance\n-50,0\n"})
    add("calibrate", "confidence-2", [*cal, "--confidence", "2"], "error", static_files())
    add("calibrate", "confidence-nan", [*cal, "--confidence", "nan"], "error", static_files())
    add("calibrate", "quote", cal, "error", {**static_files(), "st/2m.csv":
                                             'RSSI(dBm),Distance\n"-50,2\n-51,2\n'})
    add("calibrate", "huge-rssi", cal_loud, "dropped",
        static_files(lambda d, j: 1e308 if j == 3 else -40.0 - d))
    # simulate and run configurations
    sim = ["simulate", "--config", "s.toml", "--out", "out", "--workers", "1", "--quiet",
           "--no-plot"]
    s_toml = ("runs = 1\nblocks = 1\n[scenario]\nduration_s = 1.0\nn_anchors = 20\n"
              "n_malicious = 5\n")
    for s in ["scenario.duration_s=1e308", "scenario.dt_s=1e-300", "scenario.dt_s=0",
              "scenario.map_m=[1e308,1e308,10.0]", "scenario.map_m=[1,2]",
              "scenario.n_anchors=100000000000", "scenario.n_anchors=0",
              "scenario.n_anchors=-5", "runs=1000000000000000000000",
              "scenario.radius_m=nan", "scenario.ranging.n_p=1e-300",
              "detectors=[]", 'detectors=["tad","tad"]', 'detectors=["nope"]',
              "scenario.duration_s=1e9", "scenario.n_malicious=1000", "nope=1",
              "scenario.position.low=1e308", 'kind="nope"', "sweep={a=[1,2]}"]:
        add("simulate", f"set-{s}", [*sim, "--set", s], "error", {"s.toml": s_toml})
    add("simulate", "deep-toml", sim, "error",
        {"s.toml": "a = " + "[" * 5000 + "]" * 5000 + "\n"})
    add("simulate", "binary-toml", sim, "error", {"s.toml": b"\x00\x01\xff"})
    add("simulate", "huge-toml", sim, "error", {"s.toml": "# " + "x" * (5 << 20) + "\n"})
    add("simulate", "scheduler-not-url", [*sim, "--backend", "dask", "--scheduler",
                                          "not a url"], "error", {"s.toml": s_toml})
    add("simulate", "scheduler-no-dask", [*sim, "--scheduler", "tcp://127.0.0.1:1"], "error",
        {"s.toml": s_toml})
    add("simulate", "no-config", ["simulate", "--out", "out"], "error", {})
    add("simulate", "ok", sim, "ok", {"s.toml": s_toml}, out=None)
    run = ["run", "detector-comparison", "--quick", "--out", "out", "--workers", "1",
           "--quiet", "--no-plot"]
    for s in ['detectors=["tad","tad"]', "detectors=[]", 'detectors=["tad"]',
              'low_noise_detectors=[]', "scenario.n_anchors=100000000000", "runs=0",
              "blocks=100000000000000000000"]:
        add("run", f"detector-comparison-{s}", [*run, "--set", s], "error")
    add("run", "unknown-experiment", ["run", "nope", "--out", "out"], "error")
    add("run", "seed-negative", ["run", "error-model", "--seed", "-1", "--out", "out"],
        "error")
    add("run", "workers-zero", ["run", "error-model", "--workers", "0", "--out", "out"],
        "error")
    add("config", "config-show-bad-set", ["config", "show", "simulate", "--set", "x=1"],
        "error", out=None)
    add("config", "config-show-nope", ["config", "show", "nope"], "error", out=None)
    add("config", "config-show-ok", ["config", "show", "simulate"], "ok", out=None)
    # remoteid
    rid = ["remoteid", "c.pcap", "--out", "out", "--quiet"]
    for name, raw in [("empty", b""), ("text", b"not a capture\n"), ("magic-only",
                                                                     b"\xd4\xc3\xb2\xa1"),
                      ("nul", b"\x00" * 100), ("random", bytes(np.random.default_rng(2)
                                                               .integers(0, 256, 3000,
                                                                         dtype=np.uint8)))]:
        add("remoteid", f"capture-{name}", rid, "either", {"c.pcap": raw})
    for cap_name in ("odid_wifi_sample.pcap", "odid_wifi_bcn_sample.pcap",
                     "odid_bt5_lr_sample.pcapng"):
        raw = capture_bytes(cap_name)
        if raw is None:
            continue
        add("remoteid", f"{cap_name}-ok", [*rid, "--receiver", "50,8,100"], "ok",
            {"c.pcap": raw})
        for seed in range(4):
            add("remoteid", f"{cap_name}-mutated-{seed}", rid, "either",
                {"c.pcap": mutate(raw, seed)})
        add("remoteid", f"{cap_name}-cut", rid, "either", {"c.pcap": raw[: len(raw) // 2]})
        st = pcap_stamped(raw, 4294967295)
        if st is not None:
            add("remoteid", f"{cap_name}-stamped-2106", [*rid, "--receiver", "50,8,100"],
                "either", {"c.pcap": st})
            add("remoteid", f"{cap_name}-stamped-2106-no-rx", rid, "either", {"c.pcap": st})
    raw = capture_bytes("odid_wifi_sample.pcap") or b""
    for opt in (["--receiver", "91,0,0"], ["--receiver", "a,b"], ["--receiver", "nan,0,0"],
                ["--receiver", "1,2"], ["--epoch", "0"], ["--epoch", "-1"],
                ["--epoch", "nan"], ["--epoch", "1e-300"], ["--demo-runs", "0"],
                ["--ranging", "missing.toml"], ["--receiver", "1,2,3", "--receiver", "1,2,3"]):
        add("remoteid", f"opt-{' '.join(opt)}", [*rid, *opt], "error", {"c.pcap": raw})
    add("remoteid", "missing-capture", rid, "error", {})
    # trajectory info
    tr = "timestamp,tx,ty,tz\n" + "".join(f"{i * 0.1:.1f},{i},0,1\n" for i in range(20))
    for name, txt, exp in [("ok", tr, "ok"), ("binary", b"\x00\x01\xff", "error"),
                           ("quote", tr.replace("1.0,10", '"1.0,10'), "error"),
                           ("1e400", tr.replace("1.0,10", "1.0,1e400"), "error"),
                           ("empty", "", "error"), ("latin-1", tr.encode().replace(
                               b"0.5,5", b"0.5,\xe95"), "error")]:
        add("trajectory", f"info-{name}", ["trajectory", "info", "t.csv"], exp,
            {"t.csv": txt}, out=None)
    # argument parsing (usage errors: exit 2, one line)
    for argv in (["localize"], ["localize", "in.csv", "--format", "nope"],
                 ["localize", "in.csv", "--height", "x"], ["localize", "in.csv", "--nope"],
                 ["evaluate"], ["evaluate", "t", "--protocol", "x"], ["calibrate"],
                 ["calibrate", "x", "--confidence", "high"], ["remoteid"],
                 ["remoteid", "c", "--epoch", "x"], ["remoteid", "c"],
                 ["simulate", "--workers", "x"], ["simulate", "--backend", "nope"],
                 ["run"], ["run", "x", "--seed", "1.5"], ["reproduce", "--only"],
                 ["config", "show"], ["bench", "--steps", "x"], ["trajectory", "info"],
                 ["trajectory", "info", "x", "--time-unit", "h"], ["nope"], ["--nope"],
                 ["report"], ["plugins", "--nope"], ["localize", "in.csv", "--time-unit", "y"]):
        add("usage", " ".join(argv) or "(none)", argv, "usage", out=None)
    return C


def hanyang_ls():
    from trustloc.data import find

    root = find("measurements/uwb-hanyang/dynamic/LOS_Trajectory_A_Case_1")
    return (Path(root) / "LS.csv").read_text()


# ----------------------------------------------------------------------------- running
def _tree(folder: Path) -> dict:
    if not folder.exists():
        return {}
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def run_case(case: Case, root: Path, mem_gib: float, timeout: float) -> dict:
    d = root / f"{case.category}-{abs(hash(case.name)) % 10**8}"
    shutil.rmtree(d, ignore_errors=True)
    d.mkdir(parents=True)
    for rel, content in case.files.items():
        p = d / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(content if isinstance(content, bytes) else content.encode())
    before = None
    if case.prior and case.out:
        o = d / case.out
        o.mkdir()
        (o / "track.csv").write_text("a previous run's track\n")
        (o / "metrics.json").write_text('{"previous": true}\n')
        before = _tree(o)
    err_path, out_path = d / ".stderr", d / ".stdout"
    pid = os.fork()
    if pid == 0:                                    # the child: one trustloc command
        try:
            os.chdir(d)
            lim = int(mem_gib * 2 ** 30)
            resource.setrlimit(resource.RLIMIT_AS, (lim, lim))
            fd_e = os.open(err_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
            fd_o = os.open(out_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
            os.dup2(fd_e, 2)
            os.dup2(fd_o, 1)
            sys.stderr = io.TextIOWrapper(os.fdopen(2, "wb", buffering=0), write_through=True)
            sys.stdout = io.TextIOWrapper(os.fdopen(1, "wb", buffering=0), write_through=True)
            sys.argv = ["trustloc", *case.argv]
            from trustloc.cli import main
            try:
                rc = main(case.argv)
            except SystemExit as e:
                rc = e.code if isinstance(e.code, int) else 1
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(int(rc or 0))
        except BaseException:           # what would reach the user as a traceback
            import traceback

            traceback.print_exc()
            sys.stderr.flush()
            os._exit(99)
    t0 = time.perf_counter()
    status = None
    while time.perf_counter() - t0 < timeout:
        wpid, status = os.waitpid(pid, os.WNOHANG)
        if wpid:
            break
        time.sleep(0.02)
    else:
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        return {"ok": False, "why": f"timeout after {timeout:g} s"}
    wall = time.perf_counter() - t0
    if os.WIFSIGNALED(status):
        return {"ok": False, "why": f"killed by signal {os.WTERMSIG(status)}"}
    rc = os.WEXITSTATUS(status)
    err = err_path.read_text(errors="replace").strip().splitlines()
    res = {"rc": rc, "stderr": err[:3], "wall_s": round(wall, 2)}
    one = len(err) == 1
    if rc == 99 or any("Traceback" in e for e in err):
        return {**res, "ok": False, "why": "traceback"}
    if rc == 0:
        if case.expect == "dropped":
            ok = "dropped" in out_path.read_text(errors="replace")
            return {**res, "ok": ok, "why": "" if ok else "a dropped value not in the summary"}
        ok = case.expect in ("ok", "either")
        return {**res, "ok": ok, "why": "" if ok else "exit 0 on bad input"}
    if rc == 2:
        ok = case.expect == "usage" and one
        return {**res, "ok": ok, "why": "" if ok else "unexpected usage error"}
    if rc == 1 and err and "got a fix" in err[-1] and err[-1].startswith("trustloc: warning"):
        # localize's outcome for a run without a single fix: exit 1 and one warning line
        ok = case.expect in ("ok", "either")
        return {**res, "ok": ok, "why": "" if ok else "no fix on bad input"}
    if rc == 1:
        if not one:
            return {**res, "ok": False, "why": f"{len(err)} stderr lines"}
        line = err[0]
        if line.startswith("trustloc: internal error"):
            return {**res, "ok": False, "why": "internal error"}
        if "out of memory" in line or "nested too deeply to process" in line:
            return {**res, "ok": False, "why": "caught only when it blew up"}
        if not line.startswith("trustloc: error: "):
            return {**res, "ok": False, "why": "not the error form"}
        if case.expect not in ("error", "either"):
            return {**res, "ok": False, "why": "error on valid input"}
        if case.out:
            o = d / case.out
            if before is not None and _tree(o) != before:
                return {**res, "ok": False, "why": "previous outputs changed"}
            if before is None and o.exists():
                return {**res, "ok": False, "why": "output folder left behind"}
            left = [p.name for p in d.iterdir() if p.name.endswith(".tmp")]
            if left:
                return {**res, "ok": False, "why": f"temporary files left: {left}"}
        return {**res, "ok": True, "why": ""}
    return {**res, "ok": False, "why": f"exit status {rc}"}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="+", default=None, metavar="CATEGORY")
    ap.add_argument("--mem-gib", type=float, default=3.0)
    ap.add_argument("--timeout", type=float, default=90.0)
    ap.add_argument("--json", default=None, metavar="FILE", help="write the tally here")
    ap.add_argument("-v", "--verbose", action="store_true")
    ap.add_argument("--shard", default=None, metavar="K/N",
                    help="run every N-th case from the K-th (0-based): N processes side by side")
    a = ap.parse_args(argv)
    os.environ.setdefault("TRUSTLOC_THREADS", "1")
    import trustloc.cli  # noqa: F401  (imported once; every child forks from here)
    import trustloc.commands.localize  # noqa: F401
    import trustloc.real.pipeline  # noqa: F401

    cases = [c for c in corpus() if a.only is None or c.category in a.only]
    if a.shard:
        k, n = (int(x) for x in a.shard.split("/"))
        if not 0 <= k < n:
            ap.error(f"--shard K/N needs 0 <= K < N; got {a.shard!r}")
        cases = cases[k::n]
    tally: dict = {}
    failures = []
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="trustloc-audit-") as tmp:
        for c in cases:
            r = run_case(c, Path(tmp), a.mem_gib, a.timeout)
            t = tally.setdefault(c.category, {"tried": 0, "handled": 0, "failed": 0})
            t["tried"] += 1
            t["handled" if r["ok"] else "failed"] += 1
            if not r["ok"]:
                failures.append({"category": c.category, "case": c.name, **r})
            if a.verbose:
                print(f"{'ok ' if r['ok'] else 'FAIL'} {c.category:<11} {c.name[:60]:<60} "
                      f"rc={r.get('rc')} {r.get('why', '')} {r.get('stderr', [''])[:1]}")
    total = {k: sum(t[k] for t in tally.values()) for k in ("tried", "handled", "failed")}
    for cat, t in tally.items():
        print(f"{cat:<12} tried {t['tried']:>4}  handled {t['handled']:>4}  failed "
              f"{t['failed']:>3}")
    print(f"{'all':<12} tried {total['tried']:>4}  handled {total['handled']:>4}  failed "
          f"{total['failed']:>3}   ({time.perf_counter() - t0:.0f} s)")
    for f in failures:
        print(f"FAILED {f['category']}/{f['case']}: {f['why']} {f.get('stderr', [''])[:1]}")
    if a.json:
        Path(a.json).write_text(json.dumps({"total": total, "by_category": tally,
                                            "failures": failures}, indent=2) + "\n")
    return 0 if total["failed"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
