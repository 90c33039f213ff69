"""Writing outputs: atomic files, all-or-nothing output folders, spreadsheet-safe CSV cells.

* :func:`atomic_write_text` / :func:`atomic_write_texts` — one file, or several files of a
  folder, through temporary files, ``fsync`` and ``os.replace`` (the cell store of
  :mod:`trustloc.runner` and the report pages use them).
* :func:`output_folder` — a command's whole output folder: everything is written into a
  temporary folder beside ``--out`` and moved into place only when the command succeeds, so
  a failed run (bad input found late, a full disk, an interrupt) leaves the previous outputs
  untouched and creates no folder.
* :func:`csv_cell` — text for a CSV cell that a spreadsheet shows as text (never as a
  formula).

Every file written here follows the process's umask (``tempfile.mkstemp`` and
``tempfile.mkdtemp`` create 0600 / 0700 entries; they are given the umask's mode before
they are renamed into place).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

from ..errors import ConfigError, OutputError

__all__ = ["atomic_write_text", "atomic_write_texts", "output_folder", "OutputFolder",
           "csv_cell", "csv_uncell", "umask_mode", "MANIFEST"]

#: the file in an output folder that lists what the last successful run wrote there (so a
#: rerun into the same folder removes the previous run's files that it does not write again)
MANIFEST = ".trustloc-outputs.json"


def umask_mode(kind: str = "file") -> int:
    """The mode a new file (0666) or folder (0777) gets under the current umask."""
    mask = os.umask(0)
    os.umask(mask)
    return (0o777 if kind == "dir" else 0o666) & ~mask


def _fsync_dir(folder: Path) -> None:
    """Make a rename in ``folder`` durable (no-op where folders cannot be opened)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # pragma: no cover - e.g. Windows
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover - some file systems refuse fsync on folders
        pass
    finally:
        os.close(fd)


def _write_temp(folder: Path, name: str, text: str) -> Path:
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, umask_mode())
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return Path(tmp)


def atomic_write_text(path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (temp file in the same folder + rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _write_temp(path.parent, path.name, text)
    try:
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_dir(path.parent)


def atomic_write_texts(folder, texts: dict[str, str]) -> None:
    """Write several files of ``folder`` all or none: every temp file is written and
    ``fsync``-ed before the first rename, so a full disk or an unwritable folder leaves the
    previous outputs untouched (and no temp file) instead of a mix of old and new files."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    temps: list[tuple[str, Path]] = []
    try:
        for name, text in texts.items():
            temps.append((name, _write_temp(folder, name, text)))
    except BaseException:
        for _, tmp in temps:
            tmp.unlink(missing_ok=True)
        raise
    for name, tmp in temps:
        os.replace(tmp, folder / name)
    _fsync_dir(folder)


_FORMULA_START = ("=", "+", "-", "@", "\t", "\r")


def csv_cell(value) -> str:
    """``value`` as CSV cell text that a spreadsheet shows as text.

    A text that begins with ``=``, ``+``, ``-``, ``@`` (or a tab / carriage return) and is
    not a number would be run as a formula by a spreadsheet (``=HYPERLINK(...)``); it gets a
    leading apostrophe (OWASP's "CSV injection" advice). Numbers, ``-3.5`` included, are
    kept as they are.
    """
    s = str(value)
    if s.startswith(_FORMULA_START):
        try:
            float(s)
        except ValueError:
            return "'" + s
    return s


def csv_uncell(text: str) -> str:
    """The inverse of :func:`csv_cell`: a leading apostrophe before ``=``, ``+``, ``-``,
    ``@``, tab or carriage return is dropped (trustloc's readers read back what it wrote)."""
    if len(text) > 1 and text[0] == "'" and text[1] in "=+-@\t\r":
        return text[1:]
    return text


class OutputFolder:
    """The staging folder of :func:`output_folder`.

    Attributes
    ----------
    dir : Path
        Where the command writes (a temporary folder beside the final one).
    final : Path
        The folder the outputs go to on success (``--out``).
    """

    def __init__(self, staging: Path, final: Path):
        self.dir = staging
        self.final = final
        self._last: str | None = None

    def path(self, name: str) -> Path:
        """The staging path of output ``name`` (remembered, so an error names it)."""
        self._last = name
        return self.dir / name

    def __truediv__(self, name: str) -> Path:
        return self.path(name)

    def _failed_name(self, exc: OSError) -> str:
        """The output file a write error concerns, as it would be named in ``final``."""
        fn = getattr(exc, "filename", None)
        if fn:
            try:
                rel = Path(fn).resolve().relative_to(self.dir.resolve())
                return str(self.final / rel)
            except ValueError:
                return str(fn)
        newest = None
        try:    # the file being written when the disk filled is the newest one
            files = [p for p in self.dir.rglob("*") if p.is_file()]
            newest = max(files, key=lambda p: p.stat().st_mtime_ns) if files else None
        except OSError:  # pragma: no cover - the staging folder itself is unreadable
            pass
        if newest is not None:
            return str(self.final / newest.relative_to(self.dir))
        if self._last:
            return str(self.final / self._last)
        return str(self.final)


def _created_parents(folder: Path) -> list[Path]:
    """The missing ancestors of ``folder`` (outermost first)."""
    missing = []
    p = folder
    while not p.exists() and p != p.parent:
        missing.append(p)
        p = p.parent
    return list(reversed(missing))


def _sync_tree(folder: Path) -> None:
    for p in sorted(folder.rglob("*")):
        if p.is_file():
            fd = os.open(p, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)


def _set_modes(folder: Path) -> None:
    fmode, dmode = umask_mode("file"), umask_mode("dir")
    os.chmod(folder, dmode)
    for p in folder.rglob("*"):
        os.chmod(p, dmode if p.is_dir() else fmode)


@contextmanager
def output_folder(out, *, option: str = "--out"):
    """Write a command's outputs all or nothing.

    ``with output_folder(args.out) as o:`` — write into ``o.dir`` (or ``o / "name"``). When
    the block ends normally, the files are synced and moved into ``out`` (created if
    missing); files that the previous successful run wrote there (listed in
    :data:`MANIFEST`) and that this run did not write are removed, so a folder never mixes
    two runs. When the block raises, the temporary folder is removed and ``out`` is left as
    it was (not created when it did not exist); an ``OSError`` (a full disk, no permission)
    becomes one :class:`~trustloc.errors.OutputError` line naming the file.

    Parameters
    ----------
    out : str or Path
        The output folder (``--out``).
    option : str
        The option named in errors.
    """
    final = Path(out)
    if final.exists() and not final.is_dir():
        raise ConfigError(f"The '{option}' option must be a folder. Got {str(final)!r} "
                          f"instead, which is a file.")
    full = Path(os.path.abspath(final))          # "." and "a/.." name real folders
    parent = full.parent
    made = _created_parents(parent)
    try:
        parent.mkdir(parents=True, exist_ok=True)
        try:
            staging = Path(tempfile.mkdtemp(dir=parent, prefix=f".{full.name}.",
                                            suffix=".tmp"))
        except PermissionError:
            if not full.is_dir():
                raise
            # a writable --out in a folder we may not write: stage inside it
            staging = Path(tempfile.mkdtemp(dir=full, prefix=".trustloc-staging.",
                                            suffix=".tmp"))
    except OSError as exc:
        _remove_empty(made)
        raise OutputError(f"cannot write {final}: {exc.strerror or exc} (the '{option}' "
                          f"folder); nothing was written") from None
    o = OutputFolder(staging, final)
    try:
        yield o
        names = sorted(p.name for p in staging.iterdir() if p.name != MANIFEST)
        (staging / MANIFEST).write_text(json.dumps({"files": names}) + "\n")
        _sync_tree(staging)
        _set_modes(staging)
        _move_into_place(staging, full, names)
    except OSError as exc:
        where = o._failed_name(exc)
        shutil.rmtree(staging, ignore_errors=True)
        _remove_empty(made)
        kept = (f"the previous outputs in {final} are untouched" if final.is_dir()
                else f"{final} was not created")
        raise OutputError(f"cannot write {where}: {exc.strerror or exc}; nothing was written "
                          f"({kept})") from None
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        _remove_empty(made)
        raise


def _remove_empty(folders: list[Path]) -> None:
    for p in reversed(folders):
        try:
            p.rmdir()
        except OSError:
            break


def _move_into_place(staging: Path, final: Path, names: list[str]) -> None:
    if not final.exists():
        os.rename(staging, final)
        _fsync_dir(final.absolute().parent)
        return
    old: list[str] = []
    try:
        old = list(json.loads((final / MANIFEST).read_text()).get("files", []))
    except (OSError, ValueError, AttributeError):
        pass
    trash = Path(tempfile.mkdtemp(dir=staging, prefix=".old."))
    for name in names + [MANIFEST]:
        src, dst = staging / name, final / name
        if src.is_dir() and dst.is_dir():        # a sub-folder (remoteid's demo/)
            os.rename(dst, trash / name)
        os.replace(src, dst)
    for name in old:
        if name not in names and "/" not in name and name not in ("", ".", ".."):
            p = final / name
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p, ignore_errors=True)
            elif p.exists() or p.is_symlink():
                p.unlink(missing_ok=True)
    shutil.rmtree(staging, ignore_errors=True)
    _fsync_dir(final)
