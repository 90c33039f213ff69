"""From frames to the store: decode, carry sender fields, screen, commit in batches.

:class:`Ingestor` runs one source (:mod:`trustloc.monitor.sources`) into a
:class:`~trustloc.monitor.store.Store`. Each frame is decoded with the batch command's own
:func:`~trustloc.remoteid.decode.decode_frame` (raw-byte fast path), screened with its own
:class:`~trustloc.remoteid.stream.StreamScreener`, and stored under ``(source, frame,
msg_index)``. On a restart it first feeds the stored messages of the source through a fresh
screener (nothing is written), which rebuilds the per-sender state exactly, then resumes
after the stored frame.
"""

from __future__ import annotations

import math
import os
import threading
import time

from ..remoteid.decode import CaptureStats, anchor_utc, basic_id_rank, decode_frame

__all__ = ["Ingestor"]


def _anchor_sql(h, t, utc, t_sys):
    if h is None or t is None:
        return None
    v = anchor_utc(float(h), float(t), float(utc), float(t_sys))
    return v if math.isfinite(v) else None


class Ingestor:
    """Ingest one source into a store, screening as it goes.

    Parameters
    ----------
    store : Store
    source : trustloc.monitor.sources.Source
    screener : trustloc.remoteid.stream.StreamScreener
    batch_frames : int
        Frames per transaction at most.
    batch_s : float
        Seconds between transactions at most (live and paced sources).
    """

    def __init__(self, store, source, screener, *, batch_frames: int = 2000,
                 batch_s: float = 0.5):
        self.store = store
        self.src = source
        self.screener = screener
        self.batch_frames = batch_frames
        self.batch_s = batch_s
        self.state = "starting"          # starting, running, done, stopped, failed
        self.error: Exception | None = None
        self.stop_event = threading.Event()
        self.best_id: dict = {}          # sender -> (rank, text)
        self.last_sys: dict = {}         # sender -> (utc, t)
        self.senders: dict = {}          # sender -> state row for the store
        self.messages = 0
        self.frames = 0
        self.t_started = time.monotonic()
        self._touched: set = set()
        self._id_changed: set = set()
        self._updates: list = []
        self.flag_seq = 0
        self.eval_seq = 0
        self.parent_pid = None           # set in the ingest child: stop when orphaned

    # ------------------------------------------------------------------ rows
    def _sender(self, sid: str) -> dict:
        s = self.senders.get(sid)
        if s is None:
            s = self.senders[sid] = {"uas_id": "", "messages": 0, "reputation": None,
                                     "status": "ok", "flags": {}, "t_s": None,
                                     "lat_deg": None, "lon_deg": None, "alt_m": None}
        return s

    def _carry(self, r: dict, live: bool) -> None:
        """uas_id and ts_utc_s as the batch's carry_sender gives them at the end."""
        sid = r["sender_id"]
        br = basic_id_rank(r)
        if br is not None:
            cur = self.best_id.get(sid)
            if cur is None or br[0] < cur[0]:
                self.best_id[sid] = br
                if live:
                    self._id_changed.add(sid)
        hit = self.best_id.get(sid)
        r["uas_id"] = hit[1] if hit else ""
        mt = r["msg_type"]
        if mt == "system" and _fin(r.get("system_time_utc_s")):
            first = sid not in self.last_sys
            self.last_sys[sid] = (r["system_time_utc_s"], r["t_s"])
            if first and live:           # earlier Location rows: anchored by this first one
                self._updates.append((
                    "UPDATE messages SET ts_utc_s = anchor_utc(ts_hour_s, t_s, ?, ?) "
                    "WHERE source = ? AND sender_id = ? AND msg_type = 'location' AND "
                    "ts_utc_s IS NULL", (r["system_time_utc_s"], r["t_s"], self.src.key, sid)))
        elif mt == "location" and live:
            ref = self.last_sys.get(sid)
            r["ts_utc_s"] = anchor_utc(r["ts_hour_s"], r["t_s"], *ref) if ref else math.nan

    def _screen(self, r: dict, flags: list, evals: list, live: bool) -> None:
        f, e = self.screener.feed(r)
        self._note(f, e, flags, evals, live)
        s = self._sender(r["sender_id"])
        s["messages"] += 1
        if r["msg_type"] == "location" and _fin(r["lat_deg"]) and _fin(r["lon_deg"]):
            s.update(t_s=r["t_s"], lat_deg=r["lat_deg"], lon_deg=r["lon_deg"],
                     alt_m=r["alt_m"] if _fin(r["alt_m"]) else r["alt_baro_m"])
        self._touched.add(r["sender_id"])

    def _note(self, f, e, flags, evals, live) -> None:
        for x in f:
            if live:
                flags.append((self.flag_seq, x))
            self.flag_seq += 1
            self._touched.add(x["sender_id"])
        for x in e:
            if live:
                evals.append((self.eval_seq, x))
            self.eval_seq += 1
            self._touched.add(x["sender_id"])

    def _sender_rows(self) -> dict:
        info = self.screener.senders()
        out = {}
        for sid in self._touched:
            s = self._sender(sid)
            i = info.get(sid)
            if i is not None:
                s["reputation"] = i["reputation"]
                s["status"] = i["status"]
                s["flags"] = {k: {"count": v["count"], "reason": v["reason"]}
                              for k, v in sorted(i["flags"].items())}
            s["uas_id"] = self.best_id[sid][1] if sid in self.best_id else ""
            out[sid] = dict(s)
        self._touched = set()
        return out

    # ------------------------------------------------------------------ run
    def resume(self) -> int:
        """Register the source and rebuild the screening state from the stored messages;
        returns the frame to resume after."""
        row = self.store.open_source(self.src.key, self.src.kind, self.src.fingerprint,
                                     self.src.receiver, self.src.new_fingerprint())
        self.src.bind(row)
        self.store.db.create_function("anchor_utc", 4, _anchor_sql, deterministic=True)
        n = 0
        for r in self.store.iter_messages(self.src.key):
            self._carry(r, live=False)
            self._screen(r, [], [], live=False)
            n += 1
        self.messages = n
        if row["done"]:
            f, e = self.screener.flush()
            self._note(f, e, [], [], live=False)
        self._sender_rows()
        counts = self.store.counts(self.src.key)
        self.frames = counts.get("frames_read", 0)
        stored_flags = self.store.n_rows("flags", self.src.key)
        stored_evals = self.store.n_rows("evaluations", self.src.key)
        if (stored_flags, stored_evals) != (self.flag_seq, self.eval_seq):
            from .store import StoreError

            raise StoreError(f"{self.store.path}: the stored verdicts of {self.src.key!r} "
                             f"({stored_flags} flags, {stored_evals} evaluations) differ from "
                             f"the re-screened messages ({self.flag_seq}, {self.eval_seq}); "
                             f"was it written by another screening configuration? Use "
                             f"another --db")
        self.done_before = bool(row["done"])
        return int(row["last_frame"])

    def run(self) -> None:
        """Ingest until the source ends or :meth:`stop`; errors are kept in ``error``."""
        try:
            last = self.resume()
            if self.done_before:
                self.state = "done"
                return
            self.state = "running"
            self._loop(last)
            if self.stop_event.is_set() and self.state == "running":
                self.state = "stopped"
        except Exception as exc:         # reported by the runner as one line
            self.error = exc
            self.state = "failed"

    def stop(self) -> None:
        self.stop_event.set()
        self.src.stop()

    def _loop(self, last: int) -> None:
        stats = CaptureStats(capture=self.src.capture_name)
        msgs: list = []
        flags: list = []
        evals: list = []
        t_commit = time.monotonic()
        n_batch = 0
        frame = last
        for frame, t, lt, data, cut in self.src.frames(last, self.stop_event):
            stats.cut_frames += cut
            rows = decode_frame(data, lt, t, frame, stats)
            for i, r in enumerate(rows):
                self._carry(r, live=True)
                self._screen(r, flags, evals, live=True)
                msgs.append((frame, i, r))
            n_batch += 1
            now = time.monotonic()
            if n_batch >= self.batch_frames or now - t_commit >= self.batch_s:
                self._commit(frame, stats, msgs, flags, evals, done=False)
                stats = CaptureStats(capture=self.src.capture_name)
                msgs, flags, evals = [], [], []
                n_batch = 0
                t_commit = now
            if self.stop_event.is_set():
                break
        ended = not self.stop_event.is_set() and self.src.finite
        if ended:
            f, e = self.screener.flush()
            self._note(f, e, flags, evals, live=True)
        self._commit(frame, stats, msgs, flags, evals, done=ended)
        if ended:
            self.state = "done"

    def _commit(self, frame, stats, msgs, flags, evals, done) -> None:
        counts = {"frames_read": stats.frames_read, "frames_with_odid": stats.frames_with_odid,
                  "empty_packs": stats.empty_packs, "cut_frames": stats.cut_frames}
        for k, v in stats.frames_skipped.items():
            counts[f"frames_skipped:{k}"] = v
        for k, v in stats.message_skipped.items():
            counts[f"message_skipped:{k}"] = v
        for k, v in stats.linktypes.items():
            counts[f"linktype:{k}"] = v
        for _, _, r in msgs:
            counts[f"msg_type:{r['msg_type']}"] = counts.get(f"msg_type:{r['msg_type']}", 0) + 1
        updates = list(self._updates)
        for sid in sorted(self._id_changed):
            updates.append(("UPDATE messages SET uas_id = ? WHERE source = ? AND sender_id = ?",
                            (self.best_id[sid][1], self.src.key, sid)))
        senders = self._sender_rows()
        if self.parent_pid is not None and os.getppid() != self.parent_pid:
            raise SystemExit(0)          # the monitor is gone: write nothing more
        self.store.commit_batch(self.src.key, frame, msgs, counts, flags, evals, senders,
                                updates, done=done)
        self._updates = []
        self._id_changed = set()
        self.messages += len(msgs)
        self.frames += stats.frames_read


def _fin(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
