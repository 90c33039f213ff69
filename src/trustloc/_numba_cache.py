"""Compiled kernels cached by the content of their source, not by where it lies.

numba's own cache locators file each kernel under a folder named after the *absolute path*
of its source folder, so a fresh clone, a second worktree or a CI checkout compiles every
kernel again although the source is byte for byte the same. :class:`ContentCacheLocator`
files the kernels of trustloc (and of any other root given to :func:`register_root`) under
``$NUMBA_CACHE_DIR/<folder>_<key>``, where ``key`` is the SHA-256 over the paths *inside the
root* (``estimators/_kernels.py``) and the contents of the kernel's file and of the files it
depends on (:func:`dependencies`):

* every module of the root that the kernel's file imports from (anywhere in the file), which
  is where the constants a kernel freezes at compile time live (``estimators.fit.DIST_EPS_M``);
* and so on from every numba-bearing file reached (one that imports numba and names a jit
  decorator: the kernels a kernel calls, and what *they* import), and from any file to a
  numba-bearing file it imports (a kernel re-exported by a package ``__init__``).

The same key is the index's source stamp. numba adds the rest to each entry: the Python
version (file name), numba's version (index header), the signature, the CPU target and the
hash of the function's bytecode and closure (index key). So identical source anywhere on the
machine shares one entry, and different source never does.

This is stricter than numba's default on purpose: numba compiles a kernel together with the
jitted functions it calls and the globals it reads, but its stamp covers only the kernel's
own file, so editing a called kernel in another file leaves the caller's stale entry in use
(``tests/test_numba_cache.py`` shows it). Here such an edit gives every kernel that can reach
the file a new key (they compile again once); kernels that cannot reach it keep theirs. Not
covered, as with numba's default: code of other packages, functions looked up dynamically,
and a constant that reaches a kernel's module through two plain (not numba-bearing) modules.

A kernel whose key covers a file modified after this process began importing trustloc
(:data:`_SINCE_NS`, less :data:`_SLACK_NS` for coarse file-system clocks) also falls back:
the process may be running an older copy of that file than the one on disk (a module edited
and reloaded, a ``git pull`` under a long-running process), and filing its compiled code
under the new content's key would hand it to every later process. numba's own locator
stamps such an entry with the file's time and size instead.

Anything unusual falls back to numba's own locators (the function's file is not a regular
file under a registered root, a file cannot be read, no ``NUMBA_CACHE_DIR``, a frozen
executable, a numba whose caching internals differ). ``NUMBA_CACHE_LOCATOR_CLASSES`` set by
the user replaces the whole list, this locator included, and a user's ``NUMBA_CACHE_DIR`` is
the folder used (trustloc only sets a default).

This module must be imported before the ``@njit(cache=True)`` decorators run (numba picks
a function's locator when it is decorated): each kernel module imports it first.
"""

from __future__ import annotations

import hashlib
import os
import re
import sys
import threading
import time

__all__ = ["register_root", "cache_key", "dependencies", "ContentCacheLocator", "installed"]

SCHEME = b"trustloc-numba-cache-1"      # bump to orphan every entry of this scheme

_ROOTS: set[str] = set()
_LOCK = threading.Lock()
_KEYS: dict[str, tuple] = {}             # file -> (its files' stamps, key)
#: files of a key modified after this (ns since the epoch) send the kernel to numba's own
#: locators: the first import of trustloc (its modules in memory were read after it)
_SINCE_NS = getattr(sys.modules.get("trustloc"), "_IMPORTED_NS", None) or time.time_ns()
#: file-system time stamps can lag the clock by a tick: a file this close before
#: :data:`_SINCE_NS` counts as modified after it
_SLACK_NS = 2_000_000_000
_INFO: dict[str, tuple] = {}             # file -> (numba-bearing, files it imports)
_FILE_HASH: dict[tuple, bytes] = {}      # (path, mtime_ns, size) -> sha256 digest

_NUMBA_IMPORT = re.compile(rb"^[ \t]*(?:from[ \t]+numba[ \t.]|import[ \t]+numba\b)", re.M)
_JIT_WORD = re.compile(rb"\b(?:njit|jit|vectorize|guvectorize|cfunc|stencil)\b")
_FROM_IMPORT = re.compile(
    rb"^[ \t]*from[ \t]+(\.*)([\w.]*)[ \t]+import[ \t]+(\([^)]*\)|[^\n#]*)", re.M)
_PLAIN_IMPORT = re.compile(rb"^[ \t]*import[ \t]+([^\n#]*)", re.M)


def register_root(path) -> None:
    """Cache the kernels of the files under ``path`` (a package folder or one file) by content.

    Call it before the module defining the kernels is imported. A kernel's key covers the
    files of the root it depends on (:func:`dependencies`).
    """
    root = os.path.realpath(os.fspath(path))
    with _LOCK:
        _ROOTS.add(root)
        _KEYS.clear()
        _INFO.clear()


def _root_of(real: str) -> str | None:
    best = None
    for r in _ROOTS:
        if (real == r or real.startswith(r + os.sep)) and (best is None or len(r) > len(best)):
            best = r
    return best


def _read(path: str) -> bytes:
    with open(path, "rb") as f:
        return f.read()


def _file_hash(path: str) -> bytes:
    st = os.stat(path)
    k = (path, st.st_mtime_ns, st.st_size)
    h = _FILE_HASH.get(k)
    if h is None:
        h = _FILE_HASH[k] = hashlib.sha256(_read(path)).digest()
    return h


def _module_file(root: str, parts: list[str]) -> str | None:
    p = os.path.join(root, *parts)
    for c in (p + ".py", os.path.join(p, "__init__.py")):
        if os.path.isfile(c):
            return c
    return None


def _imported_files(root: str, path: str, text: bytes) -> set[str]:
    """The files of the package ``root`` that ``path`` imports from (one step, any depth in
    the file: module level and inside functions alike; a mention in a string counts too)."""
    pkg = os.path.basename(root)
    rel = os.path.relpath(path, root).split(os.sep)
    here = rel[:-1]                      # the package folder of ``path``, inside the root
    out: set[str] = set()

    def add(parts, names=()):
        f = _module_file(root, parts)
        if f:
            out.add(f)
        for n in names:                  # ``from pkg import submodule``
            f = _module_file(root, parts + [n])
            if f:
                out.add(f)

    for dots, mod, names in _FROM_IMPORT.findall(text):
        mod = mod.decode("ascii", "replace")
        names = [n.split()[0] for n in names.decode("ascii", "replace").strip("()").replace(
            "\n", " ").split(",") if n.strip() and not n.strip().startswith("#")]
        if dots:
            up = len(dots) - 1
            if up > len(here):
                continue
            base = here[:len(here) - up]
            parts = base + [m for m in mod.split(".") if m]
        elif mod.split(".")[0] == pkg:
            parts = mod.split(".")[1:]
        else:
            continue
        add(parts, names)
    for line in _PLAIN_IMPORT.findall(text):
        for item in line.decode("ascii", "replace").split(","):
            words = item.split()
            if words and words[0].split(".")[0] == pkg:
                add(words[0].split(".")[1:])
    return out


def _info(root: str, path: str) -> tuple[bool, set[str]]:
    """Whether ``path`` is numba-bearing, and the files of the root it imports from."""
    got = _INFO.get(path)
    if got is None:
        text = _read(path)
        numba = bool(b"numba" in text and _NUMBA_IMPORT.search(text) and _JIT_WORD.search(text))
        deps = _imported_files(root, path, text) if os.path.isdir(root) else set()
        got = _INFO[path] = (numba, deps - {path})
    return got


def dependencies(py_file) -> list[str] | None:
    """The files whose content is in the key of the kernels of ``py_file`` (itself first,
    then sorted), or None where this scheme does not apply (see :func:`cache_key`)."""
    real = os.path.realpath(os.fspath(py_file))
    if not os.path.isfile(real):
        return None
    root = _root_of(real)
    if root is None:
        return None
    seen, todo = {real}, [real]
    while todo:
        x = todo.pop()
        numba, deps = _info(root, x)
        for y in deps:
            # out of the kernel's own file and numba-bearing files: everything they import;
            # out of a plain module: only the numba-bearing files it imports
            if y not in seen and (x == real or numba or _info(root, y)[0]):
                seen.add(y)
                todo.append(y)
    return [real] + sorted(seen - {real})


def cache_key(py_file) -> str | None:
    """The content key of the kernels defined in ``py_file``; None where this scheme does not
    apply (not a regular file under a registered root) and numba's own locators serve."""
    real = os.path.realpath(os.fspath(py_file))
    files = dependencies(real)
    if files is None:
        return None
    stamps = []
    for p in files:
        st = os.stat(p)
        if st.st_mtime_ns > _SINCE_NS - _SLACK_NS:
            return None                  # maybe not what this process imported: numba's own
        stamps.append((p, st.st_mtime_ns, st.st_size))
    memo = _KEYS.get(real)
    if memo is not None and memo[0] == stamps:
        return memo[1]
    root = _root_of(real)
    base = root if os.path.isdir(root) else os.path.dirname(root)
    h = hashlib.sha256(SCHEME)
    for p in files:
        h.update(b"\0" + os.path.relpath(p, base).replace(os.sep, "/").encode() + b"\0")
        h.update(_file_hash(p))
    key = h.hexdigest()
    _KEYS[real] = (stamps, key)
    return key


register_root(os.path.dirname(os.path.realpath(__file__)))   # the trustloc package

ContentCacheLocator = None
installed = False

try:  # numba is a dependency, but keep this module importable without it
    from numba.core import caching as _caching
    from numba.core import config as _config

    _Impl = getattr(_caching, "CacheImpl", None) or getattr(_caching, "_CacheImpl", None)
    _Base = _caching._CacheLocator
    _classes = _Impl._locator_classes
except Exception:  # pragma: no cover - numba missing or its internals moved
    _Impl = None

if _Impl is not None and isinstance(_classes, list):

    class ContentCacheLocator(_Base):
        """numba cache locator keyed on source content (see the module docstring)."""

        def __init__(self, py_func, py_file, key):
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            self._key = key
            folder = os.path.basename(os.path.dirname(os.path.realpath(py_file)))
            self._cache_path = os.path.join(_config.CACHE_DIR, f"{folder}_{key}")

        def get_cache_path(self):
            return self._cache_path

        def get_source_stamp(self):
            return self._key

        def get_disambiguator(self):
            return str(self._lineno)

        @classmethod
        def from_function(cls, py_func, py_file):
            if not _config.CACHE_DIR or getattr(sys, "frozen", False):
                return None
            try:
                key = cache_key(py_file)
            except (OSError, ValueError):
                return None
            if key is None:
                return None
            self = cls(py_func, py_file, key)
            try:
                self.ensure_cache_path()
            except OSError:
                return None
            return self

    if not any(getattr(c, "__name__", "") == "ContentCacheLocator" for c in _classes):
        _classes.insert(0, ContentCacheLocator)
    installed = True
