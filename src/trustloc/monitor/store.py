"""The monitor's store: SQLite in WAL mode, versioned migrations, idempotent ingest.

Tables (schema version in ``PRAGMA user_version``; :data:`MIGRATIONS` bring an older file
forward, one step per version, each in its own transaction):

* ``sources`` — one row per message source (a replayed capture, the demo, an interface):
  the last frame stored, whether it is done;
* ``messages`` — every decoded message, with the columns of ``messages.csv``
  (:data:`trustloc.remoteid.decode.MESSAGE_COLUMNS`), keyed ``UNIQUE(source, frame,
  msg_index)``: a frame stored twice is ignored (``INSERT OR IGNORE``);
* ``counts`` — frames read, with Open Drone ID, skipped per reason (``non_odid`` frames and
  malformed ones among them), messages per type, per source;
* ``flags`` and ``evaluations`` — the screening's flag rows (with reasons) and TAD
  evaluations over time, keyed ``(source, seq)``;
* ``senders`` — each sender's latest position, reputation, flags and message count.

Every batch of frames goes in one transaction together with the source's frame index, so a
process killed at any moment (SIGKILL) leaves the store at a frame boundary: a restart on
the same source resumes after the stored frame, and nothing is lost or stored twice. A full
disk (``SQLITE_FULL``) rolls the batch back and raises one clear :class:`StoreError`.
"""

from __future__ import annotations

import json
import math
import operator
import sqlite3
import threading
from pathlib import Path

from ..errors import InputError
from ..remoteid.decode import MESSAGE_COLUMNS
from ..remoteid.stream import EVALUATION_COLUMNS, FLAG_COLUMNS

try:                                     # POSIX advisory locks: one writer per store
    import fcntl
except ImportError:                      # pragma: no cover (Windows)
    fcntl = None

__all__ = ["Store", "StoreError", "SCHEMA_VERSION", "MIGRATIONS", "MSG_COLUMNS"]

#: columns of the messages table besides the key
MSG_COLUMNS = MESSAGE_COLUMNS
_TEXT = {"capture", "transport", "sender_id", "uas_id", "phy", "msg_type", "height_ref",
         "status", "id_type", "text", "ua_category", "ua_class"}


_INT = {"frame", "counter", "pack_index", "proto_version", "ua_type", "operator_location_type",
        "classification_type", "area_count", "auth_type", "auth_page"}


def _coltype(c: str) -> str:
    return "TEXT" if c in _TEXT else "INTEGER" if c in _INT else "REAL"


def _script(db: sqlite3.Connection, sql: str) -> None:
    """Statements one by one, inside the caller's transaction (``executescript`` would
    commit it)."""
    for stmt in sql.split(";"):
        if stmt.strip():
            db.execute(stmt)


def _v1(db: sqlite3.Connection) -> None:
    cols = ", ".join(f'"{c}" {_coltype(c)}' for c in MSG_COLUMNS)
    _script(db, f"""
        CREATE TABLE sources (source TEXT PRIMARY KEY, kind TEXT NOT NULL,
                              fingerprint TEXT, last_frame INTEGER NOT NULL DEFAULT 0,
                              done INTEGER NOT NULL DEFAULT 0, started_utc TEXT);
        CREATE TABLE messages (id INTEGER PRIMARY KEY, source TEXT NOT NULL,
                               msg_index INTEGER NOT NULL, {cols},
                               UNIQUE (source, frame, msg_index));
        CREATE INDEX messages_sender ON messages (sender_id, t_s);
        CREATE TABLE counts (source TEXT NOT NULL, key TEXT NOT NULL,
                             n INTEGER NOT NULL, PRIMARY KEY (source, key));
        CREATE TABLE flags (source TEXT NOT NULL, seq INTEGER NOT NULL, t_s REAL,
                            frame INTEGER, sender_id TEXT, "check" TEXT, value REAL,
                            reason TEXT, PRIMARY KEY (source, seq));
        CREATE TABLE evaluations (source TEXT NOT NULL, seq INTEGER NOT NULL, t_s REAL,
                                  receiver_id TEXT, sender_id TEXT, claim_e_m REAL,
                                  claim_n_m REAL, claim_u_m REAL, rssi_dbm REAL,
                                  range_m REAL, claimed_dist_m REAL, sigma_p_m REAL,
                                  mu_f_m REAL, sigma_f_m REAL, xi REAL, flagged INTEGER,
                                  reputation REAL, PRIMARY KEY (source, seq));
        CREATE TABLE senders (source TEXT NOT NULL, sender_id TEXT NOT NULL, uas_id TEXT,
                              messages INTEGER, reputation REAL, status TEXT, flags TEXT,
                              t_s REAL, lat_deg REAL, lon_deg REAL, alt_m REAL,
                              PRIMARY KEY (source, sender_id));
    """)


def _v2(db: sqlite3.Connection) -> None:
    # the receiver each source was screened from (for the page's map frame)
    db.execute("ALTER TABLE sources ADD COLUMN receiver TEXT")


def _v3(db: sqlite3.Connection) -> None:
    # the frame at which a sender's row last changed (the WebSocket's cursor)
    db.execute("ALTER TABLE senders ADD COLUMN changed INTEGER NOT NULL DEFAULT 0")


#: schema version -> migration from the version before
MIGRATIONS = {1: _v1, 2: _v2, 3: _v3}
SCHEMA_VERSION = max(MIGRATIONS)


#: the float columns the decoder fills with NaN (not None) for "unknown", per message type
_NAN_COLS = {"rssi_dbm", "channel", "lat_deg", "lon_deg", "alt_m", "alt_baro_m", "height_m",
             "direction_deg", "speed_mps", "vspeed_mps", "h_accuracy_m", "v_accuracy_m",
             "baro_accuracy_m", "speed_accuracy_mps", "ts_hour_s", "ts_accuracy_s",
             "operator_lat_deg", "operator_lon_deg", "operator_alt_m", "area_ceiling_m",
             "area_floor_m", "system_time_utc_s", "ts_utc_s"}


_ROW_GETTER = operator.itemgetter(*MSG_COLUMNS)


class StoreError(InputError):
    """The store cannot be written (full disk, read-only file) or is not a monitor store."""


def _clean(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, bool):
        return int(v)
    return v


class Store:
    """A monitor store in one SQLite file.

    Parameters
    ----------
    path : str or Path
        The database file (created with its folder's permissions if absent).
    readonly : bool
        Open for reading only (the API's connections).
    """

    def __init__(self, path, *, readonly: bool = False):
        self.path = Path(path)
        self.readonly = readonly
        self._local = threading.local()
        if readonly:
            if not self.path.exists():
                raise StoreError(f"{self.path}: no such monitor store")
        else:
            try:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                db = self._connect()
                db.execute("PRAGMA journal_mode=WAL")
                db.execute("PRAGMA synchronous=NORMAL")
                db.execute("PRAGMA cache_size=-65536")        # 64 MiB: index inserts
                self._migrate(db)
            except sqlite3.DatabaseError as exc:
                raise self._error(exc, "open") from None

    # ---------------------------------------------------------------- connections
    def _connect(self) -> sqlite3.Connection:
        db = getattr(self._local, "db", None)
        if db is None:
            if self.readonly:
                db = sqlite3.connect(f"file:{self.path}?mode=ro", uri=True,
                                     check_same_thread=False, timeout=10.0)
            else:
                db = sqlite3.connect(str(self.path), check_same_thread=False, timeout=10.0,
                                     isolation_level=None)
            db.row_factory = sqlite3.Row
            self._local.db = db
        return db

    @property
    def db(self) -> sqlite3.Connection:
        return self._connect()

    def close(self) -> None:
        db = getattr(self._local, "db", None)
        if db is not None:
            db.close()
            self._local.db = None

    def _error(self, exc: Exception, what: str) -> StoreError:
        msg = str(exc)
        if "full" in msg.lower():
            return StoreError(f"{self.path}: the disk is full ({msg}) while {what}; the store "
                              f"is consistent up to the last stored frame, free space and "
                              f"start again to resume")
        if "not a database" in msg or "malformed" in msg:
            return StoreError(f"{self.path}: not a monitor store ({msg})")
        return StoreError(f"{self.path}: cannot {what} the store ({msg})")

    def _migrate(self, db: sqlite3.Connection) -> None:
        have = db.execute("PRAGMA user_version").fetchone()[0]
        if have > SCHEMA_VERSION:
            raise StoreError(f"{self.path}: schema version {have} is newer than this "
                             f"trustloc's ({SCHEMA_VERSION}); upgrade trustloc")
        if have == 0 and db.execute("SELECT count(*) FROM sqlite_master").fetchone()[0]:
            raise StoreError(f"{self.path}: not a monitor store (tables without a schema "
                             f"version)")
        for v in range(have + 1, SCHEMA_VERSION + 1):
            db.execute("BEGIN IMMEDIATE")
            try:
                MIGRATIONS[v](db)
                db.execute(f"PRAGMA user_version = {v}")
                db.execute("COMMIT")
            except BaseException:
                db.execute("ROLLBACK")
                raise

    def lock(self, timeout_s: float = 15.0) -> None:
        """Take the store's writer lock (``FILE.lock``), waiting up to ``timeout_s`` for a
        previous writer (a killed monitor's ingest) to go; then hold it until exit."""
        if fcntl is None:
            return
        import time

        fh = open(str(self.path) + ".lock", "a+")
        t0 = time.monotonic()
        while True:
            try:
                fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
                self._lock_fh = fh
                return
            except OSError:
                if time.monotonic() - t0 > timeout_s:
                    fh.close()
                    raise StoreError(f"{self.path}: another monitor is writing to this "
                                     f"store; stop it or use another --db") from None
                time.sleep(0.1)

    def schema_version(self) -> int:
        return int(self.db.execute("PRAGMA user_version").fetchone()[0])

    # ---------------------------------------------------------------- sources
    def source(self, source: str):
        """The stored row of ``source`` as a dict, or None."""
        r = self.db.execute("SELECT * FROM sources WHERE source = ?", (source,)).fetchone()
        return dict(r) if r else None

    def open_source(self, source: str, kind: str, fingerprint: str = "",
                    receiver=None, new_fingerprint: str | None = None) -> dict:
        """Register ``source`` (or find it); returns its row (``last_frame``: resume after).

        A stored source whose fingerprint differs from a non-empty ``fingerprint`` is an
        error; ``new_fingerprint`` is what a new source records (default ``fingerprint``).
        """
        row = self.source(source)
        if row is not None:
            if fingerprint and row["fingerprint"] and row["fingerprint"] != fingerprint:
                raise StoreError(f"{self.path}: source {source!r} was stored from other "
                                 f"content; use another --db")
            return row
        import datetime

        try:
            self.db.execute("INSERT INTO sources (source, kind, fingerprint, started_utc, "
                            "receiver) VALUES (?, ?, ?, ?, ?)",
                            (source, kind, fingerprint if new_fingerprint is None
                             else new_fingerprint,
                             datetime.datetime.now(datetime.UTC).isoformat(
                                 timespec="seconds"),
                             json.dumps(receiver) if receiver else None))
        except sqlite3.DatabaseError as exc:
            raise self._error(exc, "register the source in") from None
        return self.source(source)

    # ---------------------------------------------------------------- ingest
    def commit_batch(self, source: str, last_frame: int, messages, counts: dict, flags,
                     evaluations, senders: dict, updates=(), done: bool = False) -> None:
        """Store one batch of frames atomically.

        Parameters
        ----------
        source : str
        last_frame : int
            The last frame of the batch (the resume point).
        messages : list of (frame, msg_index, row dict)
        counts : dict
            Increments of the ``counts`` table.
        flags, evaluations : list of (seq, row dict)
        senders : dict
            ``sender_id -> state`` rows to upsert.
        updates : list of (sql, params)
            Back-fills (``uas_id``, ``ts_utc_s`` of earlier messages of a sender).
        done : bool
            The source has ended.
        """
        db = self.db
        cols = ", ".join(f'"{c}"' for c in MSG_COLUMNS)
        qs = ", ".join("?" * (len(MSG_COLUMNS) + 2))
        try:
            db.execute("BEGIN IMMEDIATE")
            # SQLite stores a NaN as NULL: decoded rows bind as they are (no bools, no inf)
            get = _ROW_GETTER
            db.executemany(f"INSERT OR IGNORE INTO messages (source, msg_index, {cols}) "
                           f"VALUES ({qs})",
                           [(source, i, *get(r)) for _, i, r in messages])
            for sql, params in updates:
                db.execute(sql, params)
            db.executemany("INSERT INTO counts (source, key, n) VALUES (?, ?, ?) "
                           "ON CONFLICT (source, key) DO UPDATE SET n = n + excluded.n",
                           [(source, k, int(v)) for k, v in counts.items() if v])
            db.executemany(f"INSERT OR IGNORE INTO flags (source, seq, {_q(FLAG_COLUMNS)}) "
                           f"VALUES (?, ?{', ?' * len(FLAG_COLUMNS)})",
                           [(source, s, *(_clean(f.get(c)) for c in FLAG_COLUMNS))
                            for s, f in flags])
            db.executemany(f"INSERT OR IGNORE INTO evaluations (source, seq, "
                           f"{_q(EVALUATION_COLUMNS)}) VALUES "
                           f"(?, ?{', ?' * len(EVALUATION_COLUMNS)})",
                           [(source, s, *(_clean(e.get(c)) for c in EVALUATION_COLUMNS))
                            for s, e in evaluations])
            db.executemany("INSERT INTO senders (source, sender_id, uas_id, messages, "
                           "reputation, status, flags, t_s, lat_deg, lon_deg, alt_m, changed) "
                           "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?) ON CONFLICT (source, "
                           "sender_id) DO UPDATE SET changed = excluded.changed, "
                           "uas_id = excluded.uas_id, messages = "
                           "excluded.messages, reputation = excluded.reputation, status = "
                           "excluded.status, flags = excluded.flags, t_s = "
                           "coalesce(excluded.t_s, t_s), lat_deg = coalesce(excluded.lat_deg, "
                           "lat_deg), lon_deg = coalesce(excluded.lon_deg, lon_deg), alt_m = "
                           "coalesce(excluded.alt_m, alt_m)",
                           [(source, sid, v["uas_id"], v["messages"], _clean(v["reputation"]),
                             v["status"], json.dumps(v["flags"]), _clean(v.get("t_s")),
                             _clean(v.get("lat_deg")), _clean(v.get("lon_deg")),
                             _clean(v.get("alt_m")), int(last_frame))
                            for sid, v in senders.items()])
            db.execute("UPDATE sources SET last_frame = ?, done = ? WHERE source = ?",
                       (int(last_frame), int(done), source))
            db.execute("COMMIT")
        except sqlite3.DatabaseError as exc:
            try:
                db.execute("ROLLBACK")
            except sqlite3.DatabaseError:
                pass
            raise self._error(exc, f"storing frames up to {last_frame} in") from None

    # ---------------------------------------------------------------- reads
    def counts(self, source: str | None = None) -> dict:
        q = "SELECT key, sum(n) AS n FROM counts"
        args: tuple = ()
        if source is not None:
            q += " WHERE source = ?"
            args = (source,)
        return {r["key"]: int(r["n"]) for r in self.db.execute(q + " GROUP BY key", args)}

    def iter_messages(self, source: str):
        """The stored messages of ``source`` in frame order (the screener's re-feed)."""
        cur = self.db.execute(f"SELECT {_q(MSG_COLUMNS)} FROM messages WHERE source = ? "
                              f"ORDER BY frame, msg_index", (source,))
        for r in cur:
            yield {c: (math.nan if r[c] is None and c in _NAN_COLS else r[c])
                   for c in MSG_COLUMNS}

    def n_rows(self, table: str, source: str | None = None) -> int:
        if table not in ("messages", "flags", "evaluations", "senders"):
            raise InputError(f"unknown table {table!r}")
        if source is None:
            return int(self.db.execute(f"SELECT count(*) FROM {table}").fetchone()[0])
        return int(self.db.execute(f"SELECT count(*) FROM {table} WHERE source = ?",
                                   (source,)).fetchone()[0])

    def next_seq(self, table: str, source: str) -> int:
        if table not in ("flags", "evaluations"):
            raise InputError(f"unknown table {table!r}")
        r = self.db.execute(f"SELECT max(seq) FROM {table} WHERE source = ?",
                            (source,)).fetchone()[0]
        return 0 if r is None else int(r) + 1


def _q(cols) -> str:
    return ", ".join(f'"{c}"' for c in cols)
