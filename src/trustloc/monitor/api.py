"""The monitor's HTTP and WebSocket API (FastAPI), and its page.

Endpoints (documented at ``/docs`` and ``/openapi.json``):

=====================================  ====================================================
``GET /api/health``                    status, source, replay state, messages, uptime
``GET /api/stats``                     messages per ``msg_type`` (messages.csv names),
                                       frames (read, with Remote ID, not Remote ID,
                                       malformed, …), senders
``GET /api/drones``                    per sender: ids, latest position and time,
                                       reputation, flags with reasons, message count
``GET /api/drones/{sender_id}/track``  the sender's claimed positions (``since``, ``limit``)
``GET /api/messages``                  stored messages (``sender_id``, ``msg_type``,
                                       ``since``, ``limit`` ≤ :data:`MAX_LIMIT`)
``GET /api/config``                    the receiver (map frame) and the optional tile URL
``WS /ws``                             pushes new positions and verdicts
``GET /``                              the page; ``/static/…`` its scripts and styles
=====================================  ====================================================

The handlers are coroutines that query SQLite directly on the event loop (each query takes
a few milliseconds; no thread hand-offs). Inputs are validated (422 with the parameter
named), an unknown path or sender is 404, and there is no catch-all route. Static files
come only from the package's ``static`` folder (Starlette's ``StaticFiles``, which refuses
paths that leave it). Nothing received is ever executed: WebSocket input is read and
discarded (the text ``ping`` gets ``{"type": "pong"}`` back, a liveness probe).
"""

from __future__ import annotations

import asyncio
import enum
import json
import math
import time
from pathlib import Path

from fastapi import FastAPI, HTTPException, Query, WebSocket, WebSocketDisconnect
from fastapi import Path as PathParam
from fastapi.responses import FileResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles

from .. import _version
from ..remoteid.decode import FRAME_SKIP_REASONS, MSG_TYPES
from .store import MSG_COLUMNS, Store

__all__ = ["create_app", "MAX_LIMIT", "MAX_TRACK", "STATIC_DIR"]

MAX_LIMIT = 1000
MAX_TRACK = 20000
STATIC_DIR = Path(__file__).with_name("static")

MsgType = enum.Enum("MsgType", {v: v for v in MSG_TYPES.values()}, type=str)


def _num(v):
    return None if isinstance(v, float) and not math.isfinite(v) else v


class MonitorState:
    """What the API reports about the running monitor (``monitor``: has ``status()`` ->
    ``(state, error)`` and ``source.finite``)."""

    def __init__(self, source_key: str, kind: str, receiver=None, monitor=None,
                 tiles_url: str | None = None):
        self.source_key = source_key
        self.kind = kind
        self.receiver = receiver
        self.monitor = monitor
        self.tiles_url = tiles_url
        self.t0 = time.monotonic()

    def status(self) -> tuple[str, str | None]:
        return self.monitor.status() if self.monitor is not None else ("done", None)

    def replay(self):
        """``"running"`` / ``"done"`` for a source that ends (a replay), else None."""
        if self.monitor is None or not self.monitor.source.finite:
            return None
        return "running" if self.status()[0] in ("starting", "running") else "done"


#: seconds a read endpoint's answer is reused for the same query (many clients polling one
#: dashboard ask the same questions; the store changes once per ingest batch anyway)
CACHE_S = 0.25


def create_app(db_path, state: MonitorState, cache_s: float = CACHE_S) -> FastAPI:
    """The FastAPI application serving the store at ``db_path`` for ``state``'s source."""
    store = Store(db_path, readonly=True)
    cache: dict = {}

    def cached(key, make):
        """``make()`` (a JSON-able value), rendered once per ``cache_s`` for ``key``."""
        now = time.monotonic()
        hit = cache.get(key)
        if hit is not None and now - hit[0] < cache_s:
            body = hit[1]
        else:
            body = json.dumps(make(), separators=(",", ":"), allow_nan=False).encode()
            if len(cache) > 256:
                cache.clear()
            cache[key] = (now, body)
        return Response(body, media_type="application/json")
    src = state.source_key
    app = FastAPI(title="trustloc monitor", version=_version.__version__,
                  description="A live Remote ID receiver that screens what drones claim: "
                              "store, API and map page. See docs/monitor.md.")

    def q(sql: str, args=()) -> list:
        cur = store.db.execute(sql, args)
        names = [d[0] for d in cur.description]
        return [dict(zip(names, r)) for r in cur]

    def fast(content) -> JSONResponse:
        # already JSON types (SQLite values): skip FastAPI's per-value encoder
        return JSONResponse(content)

    def sender_exists(sid: str) -> bool:
        return bool(q("SELECT 1 FROM senders WHERE source = ? AND sender_id = ?", (src, sid)))

    @app.get("/api/health", summary="Health and progress of the monitor")
    async def health() -> dict:
        counts = store.counts(src)
        return {"status": "failed" if state.status()[0] == "failed" else "ok",
                "source": src, "replay": state.replay(),
                "messages": sum(v for k, v in counts.items() if k.startswith("msg_type:")),
                "uptime_s": round(time.monotonic() - state.t0, 3)}

    @app.get("/api/stats", summary="Counts by message type, frames and senders",
             response_class=JSONResponse)
    async def stats():
        return cached("stats", _stats)

    def _stats() -> dict:
        c = store.counts(src)
        msgs = {t: c.get(f"msg_type:{t}", 0) for t in MSG_TYPES.values()}
        skipped = {r: c.get(f"frames_skipped:{r}", 0) for r in FRAME_SKIP_REASONS}
        n_send = q("SELECT count(*) AS n, sum(status = 'flagged') AS f FROM senders "
                   "WHERE source = ?", (src,))[0]
        return {"messages": msgs, "messages_total": sum(msgs.values()),
                "frames": {"read": c.get("frames_read", 0),
                           "with_odid": c.get("frames_with_odid", 0),
                           "non_odid": skipped["no_odid"], "malformed": skipped["malformed"],
                           "skipped": skipped, "cut": c.get("cut_frames", 0)},
                "message_skipped": {k.split(":", 1)[1]: v for k, v in c.items()
                                    if k.startswith("message_skipped:")},
                "senders": int(n_send["n"] or 0), "flagged_senders": int(n_send["f"] or 0)}

    @app.get("/api/drones", summary="Every sender: latest claim, reputation and flags",
             response_class=JSONResponse)
    async def drones():
        return cached("drones", _drones)

    def _drones() -> list:
        out = []
        for r in q("SELECT * FROM senders WHERE source = ? ORDER BY sender_id", (src,)):
            out.append({"sender_id": r["sender_id"], "uas_id": r["uas_id"],
                        "lat_deg": r["lat_deg"], "lon_deg": r["lon_deg"],
                        "alt_m": r["alt_m"], "t_s": r["t_s"], "reputation": r["reputation"],
                        "status": r["status"], "flags": json.loads(r["flags"] or "{}"),
                        "messages": r["messages"]})
        return out

    @app.get("/api/drones/{sender_id}/track", summary="A sender's claimed track")
    async def track(sender_id: str = PathParam(..., max_length=64),
              since: float | None = Query(None, allow_inf_nan=False,
                                          description="only points after this time (s)"),
              limit: int = Query(2000, ge=1, le=MAX_TRACK)):
        if not sender_exists(sender_id):
            raise HTTPException(404, f"unknown sender_id {sender_id!r}")
        return cached(("track", sender_id, since, limit), lambda: {
            "sender_id": sender_id, "points": q(
                "SELECT t_s, lat_deg, lon_deg, alt_m, speed_mps, direction_deg FROM messages "
                "WHERE source = ? AND sender_id = ? AND msg_type = 'location' AND lat_deg IS "
                "NOT NULL AND t_s > ? ORDER BY t_s, frame, msg_index LIMIT ?",
                (src, sender_id, -math.inf if since is None else since, limit))})

    def filters(sender_id, since, **equal) -> tuple[list, list]:
        """The WHERE terms and arguments of a listing (404 for an unknown sender)."""
        if sender_id is not None and not sender_exists(sender_id):
            raise HTTPException(404, f"unknown sender_id {sender_id!r}")
        where, args = ["source = ?"], [src]
        for col, v in {"sender_id": sender_id, **equal}.items():
            if v is not None:
                where.append(f"{col} = ?")
                args.append(v)
        if since is not None:
            where.append("t_s > ?")
            args.append(since)
        return where, args

    @app.get("/api/messages", summary="Stored messages (messages.csv columns)")
    async def messages(sender_id: str | None = Query(None, max_length=64),
                 msg_type: MsgType | None = Query(None),  # noqa: B008
                 since: float | None = Query(None, allow_inf_nan=False),
                 limit: int = Query(100, ge=1, le=MAX_LIMIT,
                                    description=f"at most {MAX_LIMIT}")):
        where, args = filters(sender_id, since, msg_type=None if msg_type is None
                              else msg_type.value)
        cols = ", ".join(f'"{c}"' for c in MSG_COLUMNS)

        def make():
            rows = q(f"SELECT {cols} FROM messages WHERE {' AND '.join(where)} "
                     f"ORDER BY frame, msg_index LIMIT ?", (*args, limit))
            return {"limit": limit, "count": len(rows), "messages": rows}
        return cached(("messages", tuple(args), limit), make)

    @app.get("/api/flags", summary="Flags raised by the screening, with their reasons")
    async def flags(sender_id: str | None = Query(None, max_length=64),
              since: float | None = Query(None, allow_inf_nan=False),
              limit: int = Query(100, ge=1, le=MAX_LIMIT)):
        where, args = filters(sender_id, since)
        rows = q(f'SELECT seq, t_s, frame, sender_id, "check", value, reason FROM flags '
                 f"WHERE {' AND '.join(where)} ORDER BY seq DESC LIMIT ?", (*args, limit))
        return fast({"limit": limit, "count": len(rows), "flags": rows})

    @app.get("/api/config", summary="The receiver (map frame origin) and optional tiles")
    async def config() -> dict:
        rx = state.receiver
        return {"receiver": None if rx is None else
                {"lat_deg": rx[0], "lon_deg": rx[1], "alt_m": rx[2]},
                "tiles_url": state.tiles_url, "source": src}

    def cursor() -> tuple[int, int]:
        r = store.db.execute("SELECT (SELECT coalesce(max(changed), 0) FROM senders WHERE "
                             "source = ?), (SELECT coalesce(max(seq), -1) FROM flags WHERE "
                             "source = ?)", (src, src)).fetchone()
        return int(r[0]), int(r[1])

    def events_since(cur: tuple[int, int]) -> tuple[tuple[int, int], list]:
        """Sender rows changed and flags raised after the cursor (frame, flag seq)."""
        changed, fseq = cur
        out = []
        for r in q("SELECT * FROM senders WHERE source = ? AND changed > ? "
                   "ORDER BY sender_id", (src, changed)):
            changed = max(changed, r["changed"])
            out.append({"type": "drone", "sender_id": r["sender_id"], "uas_id": r["uas_id"],
                        "lat_deg": r["lat_deg"], "lon_deg": r["lon_deg"], "alt_m": r["alt_m"],
                        "t_s": r["t_s"], "reputation": r["reputation"],
                        "status": r["status"], "flags": json.loads(r["flags"] or "{}"),
                        "messages": r["messages"]})
        for r in q('SELECT seq, t_s, frame, sender_id, "check", value, reason FROM flags '
                   "WHERE source = ? AND seq > ? ORDER BY seq LIMIT 500", (src, fseq)):
            fseq = r["seq"]
            out.append({"type": "flag", **r})
        return (changed, fseq), out

    @app.websocket("/ws")
    async def ws(websocket: WebSocket) -> None:
        await websocket.accept()
        cur = cursor()
        await websocket.send_json({"type": "hello", "source": src})
        try:
            while True:
                try:                  # read; nothing received is executed or interpreted,
                    text = await asyncio.wait_for(websocket.receive_text(), timeout=0.5)
                    if text == "ping":              # except the fixed liveness probe
                        await websocket.send_json({"type": "pong"})
                except TimeoutError:
                    pass
                cur, events = events_since(cur)
                if events:
                    await websocket.send_json({"type": "events",
                                               "events": _jsonable(events)})
        except (WebSocketDisconnect, RuntimeError):
            return

    @app.get("/", include_in_schema=False)
    async def index():
        return FileResponse(STATIC_DIR / "index.html", media_type="text/html")

    app.mount("/static", StaticFiles(directory=STATIC_DIR), name="static")
    return app


def _jsonable(v):
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    return _num(v)
