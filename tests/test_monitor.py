"""trustloc monitor: store, ingest, API contract, replay parity with the batch command."""

from __future__ import annotations

import csv
import io
import json
import math
import sqlite3
from collections import Counter

import pytest

pytest.importorskip("fastapi")
pytest.importorskip("httpx")
pytest.importorskip("pymap3d")

from fastapi.testclient import TestClient

from trustloc.data import find
from trustloc.monitor import sources
from trustloc.monitor.demo import SPOOFER_SERIAL, write_capture
from trustloc.monitor.server import Monitor
from trustloc.monitor.store import MIGRATIONS, SCHEMA_VERSION, Store, StoreError
from trustloc.remoteid import report
from trustloc.remoteid.decode import MESSAGE_COLUMNS
from trustloc.remoteid.stream import EVALUATION_COLUMNS, FLAG_COLUMNS

SHARED = find("remoteid")
NAMES = ("odid_wifi_sample.pcap", "odid_wifi_bcn_sample.pcap", "odid_bt5_lr_sample.pcapng")
needs_shared = pytest.mark.skipif(SHARED is None or not (SHARED / NAMES[0]).exists(),
                                  reason="shared Remote ID captures not present")
RX = "45.5450,-122.9720,230.0"


def ingest(db, src, receiver=None, **kw) -> Monitor:
    mon = Monitor(db, src, receiver=receiver, **kw)
    mon.ingestor.run()
    return mon


def stored_rows(db, table, source, cols, order):
    con = sqlite3.connect(db)
    con.row_factory = sqlite3.Row
    q = ", ".join(f'"{c}"' for c in cols)
    rows = [dict(r) for r in con.execute(f"SELECT {q} FROM {table} WHERE source = ? "
                                         f"ORDER BY {order}", (source,))]
    con.close()
    return rows


def as_csv(rows, cols) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in rows:
        w.writerow([report._cell(r.get(c)) for c in cols])
    return buf.getvalue()


@pytest.fixture(scope="module")
def demo_pcap(tmp_path_factory):
    p = tmp_path_factory.mktemp("demo") / "demo.pcap"
    write_capture(p, 6000, other_frames_per_odid=1)
    return p


# ------------------------------------------------------------------ replay == batch
@needs_shared
@pytest.mark.parametrize("name", NAMES)
def test_replay_equals_batch_remoteid(tmp_path, name):
    from trustloc.cli import main
    from trustloc.commands.remoteid import parse_receiver

    out = tmp_path / "batch"
    assert main(["remoteid", str(SHARED / name), "--out", str(out), "--receiver", RX,
                 "--quiet", "--no-plot"]) == 0
    db = tmp_path / "m.sqlite"
    mon = ingest(db, sources.ReplaySource(SHARED / name, speed=0), parse_receiver(RX))
    assert mon.ingestor.state == "done" and mon.ingestor.error is None
    key = mon.state.source_key
    # messages.csv, message for message and field for field
    msgs = stored_rows(db, "messages", key, MESSAGE_COLUMNS, "frame, msg_index")
    assert as_csv(msgs, MESSAGE_COLUMNS) == (out / "messages.csv").read_text()
    # the screening verdicts: every flag with its reason, every TAD evaluation
    flags = stored_rows(db, "flags", key, FLAG_COLUMNS, "seq")
    assert as_csv(flags, FLAG_COLUMNS) == (out / "verdicts.csv").read_text()
    evals = stored_rows(db, "evaluations", key, EVALUATION_COLUMNS, "seq")
    for r in evals:
        r["flagged"] = bool(r["flagged"])                # SQLite keeps booleans as 0/1
    assert as_csv(evals, EVALUATION_COLUMNS) == (out / "screening.csv").read_text()
    # /api/stats agrees with messages.csv
    c = TestClient(mon.app())
    st = c.get("/api/stats").json()
    with open(out / "messages.csv") as fh:
        want = Counter(r["msg_type"] for r in csv.DictReader(fh))
    assert {k: v for k, v in st["messages"].items() if v} == dict(want)
    summary = json.loads((out / "summary.json").read_text())
    cap = summary["captures"][name]
    assert st["frames"]["read"] == cap["frames_read"]
    drones = c.get("/api/drones").json()
    v = summary["verdicts"]["senders"]
    assert {d["sender_id"]: (d["status"], d["flags"]) for d in drones} == \
        {k: (x["status"], x["flags"]) for k, x in v.items()}


@pytest.mark.slow
def test_sniff_path_equals_replay(tmp_path):
    """--iface's code path (scapy's sniff), driven offline from a capture."""
    pytest.importorskip("scapy")
    demo_pcap = tmp_path / "small.pcap"
    write_capture(demo_pcap, 800, other_frames_per_odid=1)
    a = ingest(tmp_path / "a.sqlite", sources.ReplaySource(demo_pcap, speed=0))
    b = ingest(tmp_path / "b.sqlite", sources.SniffSource(offline=demo_pcap))
    ra = stored_rows(tmp_path / "a.sqlite", "messages", a.state.source_key, MESSAGE_COLUMNS,
                     "frame, msg_index")
    rb = stored_rows(tmp_path / "b.sqlite", "messages", b.state.source_key, MESSAGE_COLUMNS,
                     "frame, msg_index")
    assert len(ra) == 800 and ra == rb
    assert a.store.counts() == b.store.counts()


# ------------------------------------------------------------------ store
def test_store_idempotent_and_resumes(tmp_path, demo_pcap):
    db = tmp_path / "s.sqlite"
    mon = ingest(db, sources.ReplaySource(demo_pcap, speed=0), batch_frames=500)
    n = mon.store.n_rows("messages")
    counts = mon.store.counts()
    assert n == 6000 and counts["msg_type:location"] == 1500
    assert counts["frames_skipped:no_odid"] == 1500 and counts["frames_read"] == 3000
    # the same source again: nothing stored twice, nothing re-counted
    mon2 = ingest(db, sources.ReplaySource(demo_pcap, speed=0))
    assert mon2.ingestor.state == "done"
    assert mon2.store.n_rows("messages") == n and mon2.store.counts() == counts
    # a batch committed twice is ignored by its keys (source, frame, msg_index)
    rows = [(1, 0, {c: None for c in MESSAGE_COLUMNS} | {"frame": 1, "msg_type": "location"})]
    st = Store(tmp_path / "x.sqlite")
    st.open_source("s", "test")
    for _ in range(2):
        st.commit_batch("s", 1, rows, {}, [(0, {"sender_id": "a"})], [], {})
    assert st.n_rows("messages") == 1 and st.n_rows("flags") == 1
    assert st.db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"


@pytest.mark.slow
def test_resume_after_a_partial_run_equals_one_run(tmp_path, demo_pcap):
    full = ingest(tmp_path / "full.sqlite", sources.ReplaySource(demo_pcap, speed=0),
                  receiver=(48.137154, 11.576124, 520.0))
    db = tmp_path / "part.sqlite"
    src = sources.ReplaySource(demo_pcap, speed=0)
    mon = Monitor(db, src, receiver=(48.137154, 11.576124, 520.0), batch_frames=100)
    it = mon.ingestor
    orig = src.frames

    def some(after, stop):                       # stop after 1234 frames, as a kill would
        for i, x in enumerate(orig(after, stop)):
            if i == 1234:
                stop.set()
            yield x
    src.frames = some
    it.run()
    assert it.state == "stopped" and 0 < mon.store.n_rows("messages") < 6000
    mon = ingest(db, sources.ReplaySource(demo_pcap, speed=0),
                 receiver=(48.137154, 11.576124, 520.0))
    for table, cols, order in (("messages", MESSAGE_COLUMNS, "frame, msg_index"),
                               ("flags", FLAG_COLUMNS, "seq"),
                               ("evaluations", EVALUATION_COLUMNS, "seq")):
        assert stored_rows(db, table, mon.state.source_key, cols, order) == \
            stored_rows(tmp_path / "full.sqlite", table, full.state.source_key, cols, order)
    assert mon.store.counts() == full.store.counts()
    assert any(f["check"] == "rssi_range" for f in
               stored_rows(db, "flags", mon.state.source_key, FLAG_COLUMNS, "seq"))


def test_schema_migrations_are_versioned(tmp_path):
    db = tmp_path / "old.sqlite"
    con = sqlite3.connect(db)
    MIGRATIONS[1](con)                               # a version-1 store
    con.execute("PRAGMA user_version = 1")
    con.commit()
    con.close()
    st = Store(db)
    assert st.schema_version() == SCHEMA_VERSION
    cols = {r[1] for r in st.db.execute("PRAGMA table_info(sources)")}
    assert "receiver" in cols
    con = sqlite3.connect(tmp_path / "new.sqlite")
    con.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
    con.close()
    with pytest.raises(StoreError, match="newer"):
        Store(tmp_path / "new.sqlite")
    (tmp_path / "junk.sqlite").write_bytes(b"not a database" * 100)
    with pytest.raises(StoreError, match="not a monitor store"):
        Store(tmp_path / "junk.sqlite")


def test_full_disk_is_a_clear_error_and_the_store_stays_consistent(tmp_path, demo_pcap):
    db = tmp_path / "full.sqlite"
    mon = Monitor(db, sources.ReplaySource(demo_pcap, speed=0), batch_frames=50)
    pages = mon.store.db.execute("PRAGMA page_count").fetchone()[0]
    mon.store.db.execute(f"PRAGMA max_page_count = {pages + 40}")   # the disk fills up
    mon.ingestor.run()
    err = mon.ingestor.error
    assert isinstance(err, StoreError) and "disk is full" in str(err)
    assert mon.ingestor.state == "failed"
    st = Store(db)
    last = st.source(mon.state.source_key)["last_frame"]
    n = st.n_rows("messages")
    assert 0 < last < 3000 and n == sum(v for k, v in st.counts().items()
                                        if k.startswith("msg_type:"))
    assert st.counts()["frames_read"] == last           # counts end at the same frame
    # with room again, it resumes to what one uninterrupted run stores
    mon = ingest(db, sources.ReplaySource(demo_pcap, speed=0))
    assert mon.store.n_rows("messages") == 6000 and mon.ingestor.state == "done"


def test_malformed_and_truncated_frames_are_counted_not_fatal(tmp_path):
    import struct

    from test_remoteid import LOCATION, beacon

    from trustloc.remoteid.encode import encode_location, encode_pack

    good = bytes(beacon(encode_pack([encode_location(**LOCATION)])))
    bad_pack = bytes(beacon(b"\xf2\x19\x0a" + b"\x00" * 25))     # 10 messages declared
    frames = [good, good[:-10], bad_pack, b"\x00\x00\x08\x00", b"\x01" * 3, good]
    p = tmp_path / "bad.pcap"
    with open(p, "wb") as fh:
        fh.write(struct.pack("<IHHiIII", 0xA1B2C3D4, 2, 4, 0, 0, 65535, 127))
        for i, f in enumerate(frames):
            fh.write(struct.pack("<IIII", 1000 + i, 0, len(f), len(f)) + f)
        fh.write(b"\x05\x00")                                    # a cut record header
    mon = ingest(tmp_path / "b.sqlite", sources.ReplaySource(p, speed=0))
    assert mon.ingestor.state == "done" and mon.ingestor.error is None
    st = TestClient(mon.app()).get("/api/stats").json()
    assert st["frames"]["read"] == 6 and st["frames"]["with_odid"] == 2
    assert st["frames"]["malformed"] == 1 and st["frames"]["skipped"]["truncated"] == 3
    assert st["messages"]["location"] == 2


# ------------------------------------------------------------------ API contract
@pytest.fixture(scope="module")
def demo_app(tmp_path_factory, demo_pcap):
    db = tmp_path_factory.mktemp("api") / "api.sqlite"
    mon = ingest(db, sources.ReplaySource(demo_pcap, speed=0),
                 receiver=(48.137154, 11.576124, 520.0))
    return mon, TestClient(mon.app())


def test_api_contract(demo_app):
    mon, c = demo_app
    h = c.get("/api/health").json()
    assert set(h) == {"status", "source", "replay", "messages", "uptime_s"}
    assert h["replay"] == "done" and h["messages"] == 6000 and h["status"] == "ok"
    st = c.get("/api/stats").json()
    assert {"location", "basic_id", "system", "operator_id", "self_id", "auth"} <= \
        set(st["messages"])
    assert st["messages"]["location"] == 1500 and st["senders"] == 7
    assert st["frames"]["non_odid"] == 1500 and st["frames"]["malformed"] == 0
    drones = c.get("/api/drones").json()
    assert len(drones) == 7
    keys = {"sender_id", "uas_id", "lat_deg", "lon_deg", "t_s", "reputation", "flags",
            "messages"}
    assert all(keys <= set(d) for d in drones)
    ghost = next(d for d in drones if d["uas_id"] == SPOOFER_SERIAL)
    assert ghost["reputation"] < 0.5 and "rssi_range" in ghost["flags"]
    assert ghost["flags"]["rssi_range"]["reason"].startswith("reputation")
    honest = [d for d in drones if d["uas_id"] != SPOOFER_SERIAL]
    assert all("rssi_range" not in d["flags"] for d in honest)
    sid = ghost["sender_id"]
    tr = c.get(f"/api/drones/{sid}/track", params={"limit": 10}).json()
    assert len(tr["points"]) == 10 and tr["points"][0]["t_s"] <= tr["points"][-1]["t_s"]
    t5 = tr["points"][5]["t_s"]
    tr2 = c.get(f"/api/drones/{sid}/track", params={"since": t5, "limit": 3}).json()
    assert all(p["t_s"] > t5 for p in tr2["points"]) and len(tr2["points"]) == 3
    m = c.get("/api/messages", params={"sender_id": sid, "msg_type": "system",
                                       "limit": 5}).json()
    assert m["count"] == 5 and {r["msg_type"] for r in m["messages"]} == {"system"}
    assert set(m["messages"][0]) == set(MESSAGE_COLUMNS)
    assert c.get("/api/flags", params={"sender_id": sid}).json()["count"] > 0
    assert c.get("/api/config").json()["receiver"]["lat_deg"] == 48.137154


@pytest.mark.parametrize("url, code", [
    ("/api/messages?limit=1001", 422), ("/api/messages?limit=0", 422),
    ("/api/messages?limit=ten", 422), ("/api/messages?msg_type=position", 422),
    ("/api/messages?since=nan", 422), ("/api/messages?since=inf", 422),
    ("/api/drones/nobody/track", 404), ("/api/messages?sender_id=nobody", 404),
    ("/api/drones/x/track?limit=-1", 422), ("/nothing", 404), ("/api/nothing", 404),
    ("/index.html", 404), ("/static/../store.py", 404), ("/static/%2e%2e/store.py", 404),
    ("/static/..%2fstore.py", 404), ("/static/%2e%2e%2f%2e%2e%2fpyproject.toml", 404),
    ("/static//etc/passwd", 404), ("/static/monitor.js", 200), ("/", 200),
    ("/docs", 200), ("/openapi.json", 200)])
def test_api_errors_and_paths(demo_app, url, code):
    _, c = demo_app
    r = c.get(url)
    assert r.status_code == code, (url, r.status_code, r.text[:200])
    if code == 422:
        assert r.json()["detail"][0]["loc"][-1] in ("limit", "msg_type", "since")


def test_openapi_documents_the_endpoints(demo_app):
    _, c = demo_app
    paths = c.get("/openapi.json").json()["paths"]
    assert {"/api/health", "/api/stats", "/api/drones", "/api/drones/{sender_id}/track",
            "/api/messages"} <= set(paths)


def test_websocket_pushes_positions_and_verdicts(tmp_path):
    db = tmp_path / "ws.sqlite"
    p = tmp_path / "w.pcap"
    write_capture(p, 400)
    src = sources.ReplaySource(p, speed=0)
    mon = Monitor(db, src)
    c = TestClient(mon.app())
    mon.ingestor.resume()
    with c.websocket_connect("/ws") as ws:
        assert ws.receive_json()["type"] == "hello"
        ws.send_text("__import__('os').system('false')")           # read, never run
        ws.send_text("ping")
        assert ws.receive_json()["type"] == "pong"
        mon.ingestor._loop(0)                                      # a batch arrives
        msg = ws.receive_json()
        assert msg["type"] == "events"
        kinds = Counter(e["type"] for e in msg["events"])
        assert kinds["drone"] == 7
        ev = next(e for e in msg["events"] if e["type"] == "drone")
        assert {"sender_id", "lat_deg", "lon_deg", "reputation", "flags"} <= set(ev)


def test_monitor_binds_loopback_by_default():
    from trustloc.cli import build_parser

    a = build_parser().parse_args(["monitor", "--demo"])
    assert (a.host, a.port, a.db, a.speed) == ("127.0.0.1", 8787, "monitor.sqlite", "1")


def test_cli_errors_are_one_line(tmp_path, capsys):
    from trustloc.cli import main

    assert main(["monitor", "--replay", str(tmp_path / "none.pcap"), "--db",
                 str(tmp_path / "d.sqlite")]) == 1
    assert main(["monitor", "--demo", "--speed", "-2", "--db", str(tmp_path / "d.sqlite")]) == 1
    assert main(["monitor", "--demo", "--receiver", "1,2", "--db",
                 str(tmp_path / "d.sqlite")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all(e.startswith("trustloc: error:") for e in err)
    assert math.isfinite(1.0)
