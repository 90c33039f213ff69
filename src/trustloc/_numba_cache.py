"""Compiled kernels cached by the content of their source, not by where it lies.

numba's own cache locators file each kernel under a folder named after the *absolute path*
of its source folder, so a fresh clone, a second worktree or a CI checkout compiles every
kernel again although the source is byte for byte the same. :class:`ContentCacheLocator`
files the kernels of trustloc (and of any other root given to :func:`register_root`) under
``$NUMBA_CACHE_DIR/<folder>_<key>``, where ``key`` is the SHA-256 of

* the source file's path *inside its root* (``estimators/_kernels.py``) and its content, and
* the **fingerprint** of the root: the content of every numba-bearing file of the root (one
  that imports numba and names a jit decorator) and of every module of the root that one of
  them imports from (the constants a kernel freezes at compile time, such as
  ``estimators.fit.DIST_EPS_M``, live there).

The same key is the index's source stamp. numba adds the rest to each entry: the Python
version (file name), numba's version (index header), the signature, the CPU target and the
hash of the function's bytecode and closure (index key). So identical source anywhere on the
machine shares one entry, and different source never does.

The fingerprint is stricter than numba's default on purpose: numba compiles a kernel
together with the jitted functions it calls and the globals it reads, but its stamp covers
only the kernel's own file, so editing a called kernel in another file leaves the caller's
stale entry in use. Here any change to a numba-bearing file, or to a module they import from,
gives every kernel of the root a new key (they compile again once). Not covered, as with
numba's default: code of other packages a kernel calls, and modules of the root reached only
through two or more imports.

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

__all__ = ["register_root", "cache_key", "fingerprint", "ContentCacheLocator", "installed"]

SCHEME = b"trustloc-numba-cache-1"      # bump to orphan every entry of this scheme

_ROOTS: set[str] = set()
_LOCK = threading.Lock()
_FINGERPRINTS: dict[str, str] = {}       # root -> fingerprint, once per process
_FILE_HASH: dict[tuple, bytes] = {}      # (path, mtime_ns, size) -> sha256 digest

_NUMBA_IMPORT = re.compile(rb"^[ \t]*(?:from[ \t]+numba[ \t.]|import[ \t]+numba\b)", re.M)
_JIT_WORD = re.compile(rb"\b(?:njit|jit|vectorize|guvectorize|cfunc|stencil)\b")
_FROM_IMPORT = re.compile(
    rb"^[ \t]*from[ \t]+(\.*)([\w.]*)[ \t]+import[ \t]+(\([^)]*\)|[^\n#]*)", re.M)
_PLAIN_IMPORT = re.compile(rb"^[ \t]*import[ \t]+([^\n#]*)", re.M)


def register_root(path) -> None:
    """Cache the kernels of the files under ``path`` (a package folder or one file) by content.

    Call it before the module defining the kernels is imported. The root's fingerprint
    covers its numba-bearing files and the modules of the root they import from.
    """
    root = os.path.realpath(os.fspath(path))
    with _LOCK:
        _ROOTS.add(root)
        _FINGERPRINTS.pop(root, None)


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


def fingerprint(root: str) -> str:
    """SHA-256 (hex) over the numba-bearing files of ``root`` and the root's modules they
    import from: their paths inside the root and their contents. Computed once per process."""
    fp = _FINGERPRINTS.get(root)
    if fp is not None:
        return fp
    if os.path.isfile(root):
        files = {root}
    else:
        jit_files = []
        for d, dirs, names in os.walk(root):
            dirs[:] = sorted(x for x in dirs if not x.startswith((".", "__pycache__")))
            for n in names:
                if n.endswith(".py"):
                    p = os.path.join(d, n)
                    text = _read(p)
                    if (b"numba" in text and _NUMBA_IMPORT.search(text)
                            and _JIT_WORD.search(text)):
                        jit_files.append((p, text))
        files = {p for p, _ in jit_files}
        for p, text in jit_files:
            files |= _imported_files(root, p, text)
    base = root if os.path.isdir(root) else os.path.dirname(root)
    h = hashlib.sha256(SCHEME)
    for p in sorted(files):
        h.update(b"\0" + os.path.relpath(p, base).replace(os.sep, "/").encode() + b"\0")
        h.update(_file_hash(p))
    fp = _FINGERPRINTS[root] = h.hexdigest()
    return fp


def cache_key(py_file) -> str | None:
    """The content key of the kernels defined in ``py_file``; None where this scheme does not
    apply (not a regular file under a registered root) and numba's own locators serve."""
    real = os.path.realpath(os.fspath(py_file))
    if not os.path.isfile(real):
        return None
    root = _root_of(real)
    if root is None:
        return None
    base = root if os.path.isdir(root) else os.path.dirname(root)
    h = hashlib.sha256(SCHEME)
    h.update(b"\0" + os.path.relpath(real, base).replace(os.sep, "/").encode() + b"\0")
    h.update(_file_hash(real))
    h.update(b"\0" + fingerprint(root).encode())
    return h.hexdigest()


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
