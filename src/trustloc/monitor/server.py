"""Run the monitor: the ingest process, the API server, the status line.

:func:`run_monitor` serves the API with uvicorn in the calling process while the source is
ingested in a **child process** (:func:`ingest_process`): decoding and screening are pure
Python, and in one process they would hold the interpreter lock against the API's requests.
The two share only the SQLite store (WAL: readers never wait for the writer). The child
holds the store's writer lock and dies with its parent (``PR_SET_PDEATHSIG`` on Linux, and
a parent check per batch), so a monitor killed with SIGKILL leaves no writer behind.

It prints the page's URL, then a one-line status every ``status_every_s`` seconds. A
finished replay keeps being served. An ingest failure (a full disk, say) stops the server
and is raised as one clear error; the store stays at the last committed frame.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
import threading
import time

from ..errors import ConfigError, InputError

__all__ = ["Monitor", "run_monitor", "ingest_process"]


def _die_with_parent() -> None:
    try:
        import ctypes
        import signal

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL)                # PR_SET_PDEATHSIG
    except (OSError, AttributeError):                # not Linux: the per-batch check stays
        pass


def _build(db, source, receiver, ranging, params, batch_frames, batch_s):
    from ..remoteid.stream import StreamScreener
    from .ingest import Ingestor
    from .store import Store

    store = Store(db)
    screener = StreamScreener({"rx0": receiver} if receiver else None, ranging, params=params)
    return Ingestor(store, source, screener, batch_frames=batch_frames, batch_s=batch_s)


def ingest_process(db, source, receiver, ranging, params, batch_frames, batch_s, errors,
                   parent_pid) -> None:
    """Entry point of the ingest child: lock the store, ingest, report an error.

    The child runs at a lower scheduling priority (``nice`` +5): on a busy machine the API
    keeps answering and the ingest takes the CPU that is left."""
    _die_with_parent()
    try:
        os.nice(5)
    except (OSError, AttributeError):
        pass
    try:
        ing = _build(db, source, receiver, ranging, params, batch_frames, batch_s)
        ing.parent_pid = parent_pid
        ing.store.lock()
        ing.run()
        if ing.error is not None:
            raise ing.error
    except Exception as exc:                         # reported by the parent as one line
        errors.put(f"{exc}")
        sys.exit(1)


class Monitor:
    """A monitor's parts: the store, the source, the screening.

    Parameters
    ----------
    db : path of the SQLite store
    source : trustloc.monitor.sources.Source
    receiver : (lat, lon, alt) or None
        Default: the source's own (the demo's receiver).
    ranging : RangingModel or None
    params : trustloc.remoteid.stream.StreamParams or None

    ``ingestor`` runs the source in this process (tests, the benchmark); :func:`run_monitor`
    runs it in a child process instead.
    """

    def __init__(self, db, source, *, receiver=None, ranging=None, params=None,
                 batch_frames: int = 2000, batch_s: float = 0.5, tiles_url=None):
        from .api import MonitorState

        receiver = tuple(receiver) if receiver else source.receiver
        source.receiver = receiver
        self.db, self.source, self.receiver = db, source, receiver
        self.ranging, self.params = ranging, params
        self.batch = (batch_frames, batch_s)
        self.ingestor = _build(db, source, receiver, ranging, params, batch_frames, batch_s)
        self.store = self.ingestor.store
        self.proc = None
        self.errors = None
        self.state = MonitorState(source.key, source.kind, receiver, self, tiles_url)

    # ------------------------------------------------------------------ the child
    def start_process(self) -> None:
        ctx = multiprocessing.get_context("spawn")
        self.errors = ctx.Queue()
        self.proc = ctx.Process(target=ingest_process, name="trustloc-ingest", daemon=True,
                                args=(self.db, self.source, self.receiver, self.ranging,
                                      self.params, *self.batch, self.errors, os.getpid()))
        self.proc.start()

    def status(self) -> tuple[str, str | None]:
        """``(state, error)``: starting, running, done, stopped or failed."""
        if self.proc is None:
            ing = self.ingestor
            return ing.state, None if ing.error is None else str(ing.error)
        if self.proc.is_alive():
            return "running", None
        if self.proc.exitcode == 0:
            row = self.store.source(self.source.key)
            return ("done" if row and row["done"] else "stopped"), None
        msg = None
        try:
            msg = self.errors.get(timeout=1.0)
        except Exception:                            # noqa: BLE001 (no message: killed)
            pass
        self._error = msg or f"the ingest process ended with status {self.proc.exitcode}"
        return "failed", self._error

    def stop(self) -> None:
        if self.proc is not None and self.proc.is_alive():
            self.proc.terminate()
            self.proc.join(10)

    def app(self):
        from .api import create_app

        return create_app(self.db, self.state)


def status_line(mon: Monitor, last: tuple) -> tuple[str, tuple]:
    """``"[monitor] ..."``: state, messages and rate since the last line, senders, frames."""
    st = mon.store
    c = st.counts(mon.source.key)
    n = sum(v for k, v in c.items() if k.startswith("msg_type:"))
    now = time.monotonic()
    rate = (n - last[1]) / max(now - last[0], 1e-9)
    row = st.db.execute("SELECT count(*), sum(status = 'flagged') FROM senders WHERE "
                        "source = ?", (mon.source.key,)).fetchone()
    state, _ = mon.status()
    line = (f"[monitor] {state}: {n} messages ({rate:.0f}/s), {row[0]} senders "
            f"({row[1] or 0} flagged), {c.get('frames_read', 0)} frames "
            f"({c.get('frames_skipped:no_odid', 0)} not Remote ID, "
            f"{c.get('frames_skipped:malformed', 0)} malformed)")
    return line, (now, n)


def run_monitor(mon: Monitor, host: str = "127.0.0.1", port: int = 8787, *,
                status_every_s: float = 5.0, out=sys.stdout) -> int:
    """Serve ``mon`` until interrupted; returns 0, or raises the ingest's error."""
    import uvicorn

    if not 0 <= int(port) <= 65535:
        raise ConfigError(f"The '--port' option must be in [0, 65535]. Got {port!r} instead.")
    app = mon.app()
    server = uvicorn.Server(uvicorn.Config(app, host=host, port=int(port),
                                           log_level="warning", access_log=False,
                                           lifespan="off"))
    mon.start_process()
    stop = threading.Event()
    failure: list = []

    def report():
        while not server.started and not stop.wait(0.05):
            pass
        if server.started:
            socks = [s for srv in server.servers for s in srv.sockets]
            p = socks[0].getsockname()[1] if socks else port
            shown = f"[{host}]" if ":" in host else host
            print(f"trustloc monitor: http://{shown}:{p}/  (API docs: /docs; source "
                  f"{mon.state.source_key}; store {mon.db})", file=out, flush=True)
        last = (time.monotonic(), 0)
        t_line = time.monotonic()
        while not stop.wait(0.2):
            state, err = mon.status()
            if state == "failed":
                failure.append(err)
                server.should_exit = True
                return
            if time.monotonic() - t_line >= status_every_s:
                t_line = time.monotonic()
                line, last = status_line(mon, last)
                print(line, file=out, flush=True)

    th = threading.Thread(target=report, name="trustloc-status", daemon=True)
    th.start()
    try:
        server.run()
    finally:
        stop.set()
        mon.stop()
    if failure:
        raise InputError(failure[0])
    return 0
