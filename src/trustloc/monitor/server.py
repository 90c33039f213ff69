"""Run the monitor: the ingest thread, the API server, the status line.

:func:`run_monitor` opens the store, starts the source's :class:`~.ingest.Ingestor` in a
thread and serves the API with uvicorn in the calling thread until interrupted. It prints
the page's URL, then a one-line status every ``status_every_s`` seconds. A finished replay
keeps being served. An ingest failure (a full disk, say) stops the server and is raised as
one clear error; the store stays at the last committed frame.
"""

from __future__ import annotations

import sys
import threading
import time

from ..errors import ConfigError

__all__ = ["Monitor", "run_monitor", "status_line"]


def status_line(ing, store, t_last: tuple) -> tuple[str, tuple]:
    """``"[monitor] ..."`` with messages, rate since the last line, senders and frames."""
    now = time.monotonic()
    rate = (ing.messages - t_last[1]) / max(now - t_last[0], 1e-9)
    flagged = sum(1 for s in ing.senders.values() if s["status"] == "flagged")
    line = (f"[monitor] {ing.state}: {ing.messages} messages ({rate:.0f}/s), "
            f"{len(ing.senders)} senders ({flagged} flagged), {ing.frames} frames")
    return line, (now, ing.messages)


class Monitor:
    """A monitor's parts, ready to run (also used by tests and the benchmark in-process).

    Parameters
    ----------
    db : path of the SQLite store
    source : trustloc.monitor.sources.Source
    receiver : (lat, lon, alt) or None
    ranging : RangingModel or None
    """

    def __init__(self, db, source, *, receiver=None, ranging=None, params=None,
                 batch_frames: int = 2000, batch_s: float = 0.5, tiles_url=None):
        from ..remoteid.stream import StreamScreener
        from .api import MonitorState
        from .ingest import EventHub, Ingestor
        from .store import Store

        receiver = tuple(receiver) if receiver else source.receiver
        source.receiver = receiver
        self.store = Store(db)
        self.hub = EventHub()
        screener = StreamScreener({"rx0": receiver} if receiver else None, ranging,
                                  params=params)
        self.ingestor = Ingestor(self.store, source, screener, hub=self.hub,
                                 batch_frames=batch_frames, batch_s=batch_s)
        self.state = MonitorState(source.key, source.kind, receiver, self.hub, self.ingestor,
                                  tiles_url)
        self.db = db
        self.thread: threading.Thread | None = None

    def start_ingest(self) -> threading.Thread:
        self.thread = threading.Thread(target=self.ingestor.run, name="trustloc-ingest",
                                       daemon=True)
        self.thread.start()
        return self.thread

    def app(self):
        from .api import create_app

        # the store exists once the ingestor's store opened it (migrations done)
        return create_app(self.db, self.state)


def run_monitor(mon: Monitor, host: str = "127.0.0.1", port: int = 8787, *,
                status_every_s: float = 5.0, out=sys.stdout) -> int:
    """Serve ``mon`` until interrupted; returns 0, or raises the ingest's error."""
    import uvicorn

    if not 0 <= int(port) <= 65535:
        raise ConfigError(f"The '--port' option must be in [0, 65535]. Got {port!r} instead.")
    app = mon.app()
    config = uvicorn.Config(app, host=host, port=int(port), log_level="warning",
                            access_log=False, lifespan="off")
    server = uvicorn.Server(config)
    mon.start_ingest()
    stop = threading.Event()

    def report():
        while not server.started and not stop.is_set():
            time.sleep(0.05)
        if server.started:
            socks = [s for srv in server.servers for s in srv.sockets]
            p = socks[0].getsockname()[1] if socks else port
            shown = f"[{host}]" if ":" in host else host
            print(f"trustloc monitor: http://{shown}:{p}/  (API docs: /docs; "
                  f"source {mon.state.source_key}; store {mon.db})", file=out, flush=True)
        last = (time.monotonic(), 0)
        while not stop.wait(status_every_s):
            line, last = status_line(mon.ingestor, mon.store, last)
            print(line, file=out, flush=True)
            if mon.ingestor.error is not None:
                server.should_exit = True
                return

    th = threading.Thread(target=report, name="trustloc-status", daemon=True)
    th.start()
    watcher = threading.Thread(target=_watch, args=(mon, server), daemon=True)
    watcher.start()
    try:
        server.run()
    finally:
        stop.set()
        mon.ingestor.stop()
        if mon.thread is not None:
            mon.thread.join(timeout=10.0)
    if mon.ingestor.error is not None:
        raise mon.ingestor.error
    return 0


def _watch(mon: Monitor, server) -> None:
    """Stop the server as soon as the ingest fails (the error is raised by run_monitor)."""
    while mon.thread is not None and mon.thread.is_alive():
        mon.thread.join(0.2)
    if mon.ingestor.error is not None:
        server.should_exit = True
