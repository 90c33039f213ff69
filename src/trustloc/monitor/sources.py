"""Where the monitor's frames come from: a replayed capture, the demo swarm, an interface.

Each source yields ``(frame, t_s, linktype, data, cut)`` from the frame after a resume
point; ``key`` names it in the store (with ``fingerprint``, what a restart must match).

* :class:`ReplaySource` — a pcap / pcapng file through the raw reader, paced at its
  recorded rate × ``speed`` (``speed = 0``: as fast as possible);
* :class:`DemoSource` — the synthetic swarm of :mod:`trustloc.monitor.demo`, paced the same
  way; its frames are a function of the frame number, so a restart continues it exactly;
* :class:`SniffSource` — scapy's ``sniff`` on a monitor-mode interface (``iface``), or on a
  capture file (``offline``: the same code path, for tests). Packets are turned back into
  their bytes and link type and take the raw-byte path like every other source.
"""

from __future__ import annotations

import hashlib
import queue
import threading
import time
from pathlib import Path

from ..errors import ConfigError, InputError

__all__ = ["Source", "ReplaySource", "DemoSource", "SniffSource", "fingerprint"]


def fingerprint(path) -> str:
    """Size and SHA-256 of the first MiB of a file (what a restart must find again)."""
    p = Path(path)
    h = hashlib.sha256()
    with open(p, "rb") as fh:
        h.update(fh.read(1 << 20))
    return f"{p.stat().st_size}:{h.hexdigest()[:16]}"


class Source:
    """Base class of the monitor's sources."""

    kind = "source"
    key = "source"
    fingerprint = ""
    capture_name = "source"
    finite = True
    receiver = None

    def __init__(self):
        self._stop = threading.Event()

    def __getstate__(self):                      # sent to the ingest process (spawn)
        d = dict(self.__dict__)
        d.pop("_stop", None)
        return d

    def __setstate__(self, d):
        self.__dict__.update(d)
        self._stop = threading.Event()

    def bind(self, row: dict) -> None:
        """Adopt what the store recorded about this source (a restart)."""

    def new_fingerprint(self) -> str:
        """What the store records for this source when it first sees it."""
        return self.fingerprint

    def stop(self) -> None:
        self._stop.set()

    def frames(self, after: int, stop: threading.Event):
        raise NotImplementedError


class _Pacer:
    """Sleep so that frame time stamps are met at ``speed`` × real time (0: no pacing)."""

    def __init__(self, speed: float):
        self.speed = float(speed)
        self.t_first = None
        self.wall = 0.0

    def wait(self, t: float, stop: threading.Event) -> None:
        if self.speed <= 0:
            return
        if self.t_first is None:
            self.t_first, self.wall = t, time.monotonic()
            return
        due = self.wall + (t - self.t_first) / self.speed
        delay = due - time.monotonic()
        if delay > 0:
            stop.wait(min(delay, 3600.0))


class ReplaySource(Source):
    """Replay a capture file."""

    kind = "replay"

    def __init__(self, path, speed: float = 1.0):
        super().__init__()
        self.path = Path(path)
        if not self.path.is_file():
            raise InputError(f"No such capture file: '{self.path}'")
        self.speed = _speed(speed)
        self.fingerprint = fingerprint(self.path)
        self.capture_name = self.path.name
        self.key = f"replay:{self.path.name}"

    def frames(self, after: int, stop: threading.Event):
        from ..remoteid import raw
        from ..remoteid.decode import open_capture

        pacer = _Pacer(self.speed)
        with open_capture(self.path) as fh:
            try:
                for n, t, lt, data, cut in raw.iter_capture(fh, str(self.path), after):
                    if stop.is_set() or self._stop.is_set():
                        return
                    pacer.wait(t, stop)
                    yield n, t, lt, data, int(cut)
            except raw.CaptureReadError as exc:
                self.unreadable_tail = str(exc)


class DemoSource(Source):
    """The synthetic swarm (:class:`trustloc.monitor.demo.Swarm`), endless or ``n_frames``."""

    kind = "demo"

    def __init__(self, seed: int = 0, speed: float = 1.0, n_frames: int | None = None,
                 ranging=None, receiver=None):
        super().__init__()
        from .demo import DEMO_RECEIVER

        self.seed = int(seed)
        self.speed = _speed(speed)
        self.n_frames = n_frames
        self.finite = n_frames is not None
        self.ranging = ranging
        self.receiver = tuple(receiver) if receiver else DEMO_RECEIVER
        self.key = f"demo:seed{self.seed}"
        self.capture_name = "demo"
        self.t0 = float(int(time.time()))
        self.fingerprint = ""

    def bind(self, row: dict) -> None:
        if row.get("fingerprint"):
            self.t0 = float(row["fingerprint"])

    def new_fingerprint(self) -> str:
        return repr(self.t0)                 # the demo's time origin, kept for restarts

    def frames(self, after: int, stop: threading.Event):
        from .demo import Swarm

        sw = Swarm(self.seed, self.receiver, self.ranging, t0=self.t0)
        pacer = _Pacer(self.speed)
        k = after
        while self.n_frames is None or k < self.n_frames:
            if stop.is_set() or self._stop.is_set():
                return
            k += 1
            t, data = sw.frame(k)
            pacer.wait(t, stop)
            yield k, t, 127, data, 0


class SniffSource(Source):
    """scapy's ``sniff``: live on ``iface`` (monitor mode, root), or ``offline`` on a file."""

    kind = "iface"

    def __init__(self, iface: str | None = None, offline=None):
        super().__init__()
        from ..remoteid.decode import require_scapy

        require_scapy()
        if (iface is None) == (offline is None):
            raise ConfigError("SniffSource needs exactly one of 'iface' and 'offline'")
        self.iface = iface
        self.offline = None if offline is None else str(offline)
        self.finite = offline is not None
        name = iface if iface is not None else Path(offline).name
        self.key = f"iface:{name}"
        self.capture_name = name

    def frames(self, after: int, stop: threading.Event):
        import scapy.layers.bluetooth4LE  # noqa: F401  (registers the BLE link types)
        import scapy.layers.dot11  # noqa: F401  (registers radiotap and 802.11)
        from scapy.config import conf
        from scapy.sendrecv import sniff

        q: queue.Queue = queue.Queue(maxsize=20000)
        done = object()
        failure: list = []

        def feed(pkt):
            lt = conf.l2types.layer2num.get(type(pkt))
            data = getattr(pkt, "original", None) or bytes(pkt)   # the bytes as received
            q.put((float(pkt.time), lt if lt is not None else -1, bytes(data),
                   int(getattr(pkt, "wirelen", None) or 0)))

        def worker():
            try:
                kw = {"offline": self.offline} if self.offline else {"iface": self.iface}
                sniff(prn=feed, store=False,
                      stop_filter=lambda p: stop.is_set() or self._stop.is_set(), **kw)
            except Exception as exc:                 # no such interface, no permission
                failure.append(exc)
            finally:
                q.put(done)

        th = threading.Thread(target=worker, name="trustloc-sniff", daemon=True)
        th.start()
        n = 0
        live_base = after if self.offline is None else 0
        while True:
            try:
                item = q.get(timeout=0.5)
            except queue.Empty:
                if stop.is_set() or self._stop.is_set():
                    return
                continue
            if item is done:
                break
            n += 1
            frame = live_base + n
            if self.offline is not None and frame <= after:
                continue                                 # stored before a restart
            t, lt, data, wirelen = item
            yield frame, t, lt, data, int(wirelen > len(data))
        if failure:
            raise InputError(f"capture on {self.capture_name!r} failed: {failure[0]}")


def _speed(speed) -> float:
    try:
        v = float(speed)
    except (TypeError, ValueError):
        v = float("nan")
    if not (v >= 0.0 and v < float("inf")):
        raise ConfigError(f"The '--speed' option must be a number >= 0 (0: as fast as "
                          f"possible). Got {speed!r} instead.")
    return v
