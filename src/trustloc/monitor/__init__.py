"""``trustloc monitor``: a live Remote ID receiver that screens what drones claim.

Layer L7: it builds on :mod:`trustloc.remoteid` (decoding, the raw-byte fast path, the
streaming screening shared with ``trustloc remoteid``), and nothing but the command line
imports it.

* :mod:`~trustloc.monitor.store` — SQLite (WAL) store, versioned migrations, idempotent
  SIGKILL-safe ingest;
* :mod:`~trustloc.monitor.sources` — ``--replay FILE``, ``--demo``, ``--iface`` (scapy);
* :mod:`~trustloc.monitor.demo` — the synthetic swarm with a spoofer, and its capture writer;
* :mod:`~trustloc.monitor.ingest` — frames -> decoded messages -> screening -> store;
* :mod:`~trustloc.monitor.api` — FastAPI endpoints, WebSocket and the offline page;
* :mod:`~trustloc.monitor.server` — the runner (uvicorn, status line).

The optional dependencies are the ``monitor`` extra (FastAPI, uvicorn, websockets).
"""

from __future__ import annotations

__all__ = ["api", "demo", "ingest", "server", "sources", "store"]
