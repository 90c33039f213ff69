"""Embedded, crash-safe store of finished cells: one JSON file per cell.

Each finished cell is written to ``<out>/<id>/cells/<key>.json`` through a temporary file,
``fsync`` and ``os.replace`` (then an ``fsync`` of the folder, so the rename itself survives a
power cut), so a file is either absent or complete, whatever kills the process. The key hashes
the experiment id, cell index, cell, root seed, quick flag, the fingerprint of the full
effective configuration and the trustloc version, so a rerun with other settings never
reuses a stale cell; cells of other settings found in the folder are moved aside (never
deleted, never mixed in) by :meth:`CellStore.set_aside`.

A run holds an advisory lock (``fcntl.flock`` on ``<out>/<id>/.lock``) while it writes; the
kernel drops it when the process dies, even by SIGKILL, so a rerun after a crash starts at
once, while a second *concurrent* run into the same folder is refused instead of racing.
Temporary files left by a killed run (``.<name>.*.tmp``) are never read as cells and are
removed when the next run takes the lock.
"""

from __future__ import annotations

import hashlib
import json
import os
from contextlib import contextmanager
from pathlib import Path

from ..errors import StoreError
from ..io.outputs import _fsync_dir, atomic_write_text, atomic_write_texts

__all__ = ["CellStore", "atomic_write_text", "atomic_write_texts", "cell_key", "dumps"]


def _json_default(o):
    import numpy as np

    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.bool_):
        return bool(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def dumps(obj, *, sort_keys: bool = True) -> str:
    """JSON text with NumPy scalars/arrays converted (NaN kept as NaN)."""
    return json.dumps(obj, default=_json_default, sort_keys=sort_keys)


#: the key of a stored cell's checksum
CHECKSUM = "sha256"


def cell_checksum(rec: dict) -> str:
    """SHA-256 (hex) of a cell record's JSON without its checksum key (key order kept)."""
    return hashlib.sha256(dumps({k: v for k, v in rec.items() if k != CHECKSUM},
                                sort_keys=False).encode()).hexdigest()


def cell_key(exp_id: str, index: int, cell: dict, seed: int, quick: bool, *,
             config_fp: str | None = None, version: str | None = None) -> str:
    """File stem of one cell: ``<index:05d>-<16 hex digits of sha256(settings)>``.

    ``config_fp`` is the fingerprint of the effective configuration
    (:func:`trustloc.config.fingerprint`), ``version`` the trustloc version.
    """
    parts = [exp_id, index, cell, int(seed), bool(quick)]
    if config_fp is not None or version is not None:
        parts += [config_fp, version]
    h = hashlib.sha256(dumps(parts).encode()).hexdigest()
    return f"{index:05d}-{h[:16]}"


class CellStore:
    """Finished cells of one experiment run under ``root`` (``<out>/<id>``)."""

    def __init__(self, root: Path):
        self.root = Path(root)
        self.cells_dir = self.root / "cells"

    def path(self, key: str) -> Path:
        return self.cells_dir / f"{key}.json"

    def has(self, key: str) -> bool:
        return self.path(key).is_file()

    def put(self, key: str, record: dict) -> dict:
        """Store ``record`` with its checksum and return it as :meth:`get` will read it.

        Key order is kept (it gives the column order of ``results.csv``), and the caller
        should use the returned copy, so a fresh cell and a resumed one are the same bytes.
        The file carries ``"sha256"``: the SHA-256 of the record's JSON without it
        (:func:`cell_checksum`), so a cell changed after it was written is found.
        """
        rec = {k: v for k, v in record.items() if k != CHECKSUM}
        text = dumps(rec, sort_keys=False)
        rec = json.loads(text)
        rec[CHECKSUM] = hashlib.sha256(text.encode()).hexdigest()
        atomic_write_text(self.path(key), dumps(rec, sort_keys=False))
        return rec

    def matches(self, rec: dict) -> bool:
        """True when a record read by :meth:`get` carries the checksum of its content."""
        return isinstance(rec.get(CHECKSUM), str) and rec[CHECKSUM] == cell_checksum(rec)

    def set_aside_keys(self, keys, why: str = "mismatch") -> tuple[int, Path] | None:
        """Move the cells ``keys`` to ``<root>/set-aside/<stamp>-<why>/`` (kept, never
        deleted); ``(count, folder)`` or None when there are none. Hold :meth:`lock`."""
        paths = [self.path(k) for k in keys if self.path(k).is_file()]
        if not paths:
            return None
        dest = self._aside_dir(why)
        for p in paths:
            os.replace(p, dest / p.name)
        _fsync_dir(self.cells_dir)
        return len(paths), dest

    def _aside_dir(self, why: str = "") -> Path:
        import time

        stamp = time.strftime("%Y%m%dT%H%M%S", time.gmtime()) + (f"-{why}" if why else "")
        dest = self.root / "set-aside" / stamp
        n = 1
        while dest.exists():
            n += 1
            dest = self.root / "set-aside" / f"{stamp}-{n}"
        dest.mkdir(parents=True)
        return dest

    def set_aside(self, keep: set[str]) -> tuple[int, Path] | None:
        """Move stored cells whose key is not in ``keep`` to ``<root>/set-aside/<stamp>/``.

        Returns ``(count, folder)`` or ``None`` when every stored cell is kept. Only call
        this while holding :meth:`lock`.
        """
        if not self.cells_dir.is_dir():
            return None
        stale = sorted(p for p in self.cells_dir.glob("*.json") if p.stem not in keep)
        if not stale:
            return None
        dest = self._aside_dir()
        for p in stale:
            os.replace(p, dest / p.name)
        _fsync_dir(self.cells_dir)
        return len(stale), dest

    def temp_files(self) -> list[Path]:
        """Leftover temporary files of interrupted writes (cells folder and run folder)."""
        found: list[Path] = []
        for folder in (self.cells_dir, self.root):
            if folder.is_dir():
                found += [p for p in folder.glob(".*.tmp") if p.is_file()]
        return sorted(found)

    def clean_temp(self) -> int:
        """Remove leftover temporary files; return how many were removed.

        Only call this while holding :meth:`lock`, so no live writer owns them.
        """
        n = 0
        for p in self.temp_files():
            try:
                p.unlink()
                n += 1
            except FileNotFoundError:  # pragma: no cover - raced with nobody, by the lock
                pass
        return n

    @contextmanager
    def lock(self):
        """Hold the run folder's advisory lock (raises :class:`StoreError` if taken)."""
        self.root.mkdir(parents=True, exist_ok=True)
        try:
            import fcntl
        except ImportError:  # pragma: no cover - Windows: no locking
            yield
            return
        with open(self.root / ".lock", "a+") as fh:
            try:
                fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                raise StoreError(f"another trustloc run is writing {self.root} (its lock is "
                                 f"held). Wait for it to finish or choose another --out.") \
                    from None
            try:
                yield
            finally:
                fcntl.flock(fh.fileno(), fcntl.LOCK_UN)

    def get(self, key: str) -> dict:
        p = self.path(key)
        try:
            # ValueError: JSONDecodeError and UnicodeDecodeError (a file that is not UTF-8)
            rec = json.loads(p.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise StoreError(f"cannot read stored cell {p}: {exc}. Delete it and rerun.") from exc
        # valid JSON is not yet a cell record: the runner needs {"rows": [{...}, ...]}
        if (not isinstance(rec, dict) or not isinstance(rec.get("rows"), list)
                or not all(isinstance(r, dict) for r in rec["rows"])):
            raise StoreError(f"cannot read stored cell {p}: not a cell record (a JSON object "
                             f"with a list of row objects under 'rows'). Delete it and rerun.")
        return rec
