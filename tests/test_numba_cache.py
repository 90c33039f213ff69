"""Compiled kernels are cached by source content (trustloc._numba_cache; issue 20, item 7):
identical source at another path loads from the cache, changed source never does, and a
change to a kernel's dependency in another file (a called kernel, a constant) recompiles."""

import importlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from trustloc import _numba_cache as nc

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "trustloc"

PKG = {
    "__init__.py": "",
    "consts.py": "OFFSET = 1.0\n",
    "dep.py": "from numba import njit\n\n\n@njit(cache=True)\ndef scale(x):\n"
              "    return x * 2.0\n",
    "kern.py": "from numba import njit\n\nfrom .consts import OFFSET\nfrom .dep import scale\n"
               "\n\n@njit(cache=True)\ndef f(x):\n    return scale(x) + OFFSET\n",
    "other.py": "NOTE = 'not imported by a kernel file'\n",
}


def _write(path: Path, text: str, mtime: float | None = None) -> None:
    """Write ``text``, dated ``mtime`` or a minute ago: a file changed after a process
    began importing trustloc is not filed by content there (the process may run an older
    copy), so the subprocess tests date their files before the process starts."""
    path.write_text(text, encoding="utf-8")
    t = time.time() - 60.0 if mtime is None else mtime
    os.utime(path, (t, t))


def _write_pkg(folder: Path, mtime: float | None = None) -> Path:
    pkg = folder / "kpkg"
    pkg.mkdir(parents=True)
    for name, text in PKG.items():
        _write(pkg / name, text, mtime)
    return pkg


@pytest.fixture
def roots(monkeypatch):
    # these tests edit files inside this process: count every edit as made before it
    monkeypatch.setattr(nc, "_SINCE_NS", time.time_ns() + 10 ** 15)
    added = []

    def register(path):
        nc.register_root(path)
        added.append(os.path.realpath(path))

    yield register
    for r in added:
        nc._ROOTS.discard(r)
    nc._KEYS.clear()
    nc._INFO.clear()


def _fresh(pkg: Path, name: str = "kern.py") -> str:
    """The key of kpkg/``name`` as a new process would compute it (the memos forgotten: a
    rewrite of the same size can keep the mtime within the file system's resolution)."""
    nc._KEYS.clear()
    nc._INFO.clear()
    nc._FILE_HASH.clear()
    return nc.cache_key(pkg / name)


def test_every_cached_kernel_of_the_package_is_filed_by_content():
    from numba.core.dispatcher import Dispatcher

    assert nc.installed
    files = [p for p in SRC.rglob("*.py") if "cache=True" in p.read_text(encoding="utf-8")]
    assert len(files) >= 6
    seen = 0
    for p in files:
        mod = importlib.import_module(
            ".".join(("trustloc",) + p.relative_to(SRC).with_suffix("").parts))
        for v in vars(mod).values():
            if not (isinstance(v, Dispatcher) and v.py_func.__module__ == mod.__name__):
                continue                                     # imported from another module
            cache = getattr(v, "_cache", None)
            if cache is not None and type(cache).__name__ != "NullCache":
                assert type(cache._impl.locator).__name__ == "ContentCacheLocator", (p, v)
                assert cache._impl.locator.get_cache_path().endswith(
                    nc.cache_key(p)), (p, v)
                seen += 1
    assert seen >= 50


def test_the_key_follows_content_not_path_or_mtime(tmp_path, roots):
    a = _write_pkg(tmp_path / "a")
    b = _write_pkg(tmp_path / "b", mtime=1e9)
    roots(a)
    roots(b)
    ka = _fresh(a)
    assert ka is not None and len(ka) == 64
    assert _fresh(b) == ka
    assert [Path(p).name for p in nc.dependencies(b / "kern.py")] == [
        "kern.py", "consts.py", "dep.py"]
    assert [Path(p).name for p in nc.dependencies(b / "dep.py")] == ["dep.py"]
    kdep = _fresh(b, "dep.py")
    assert kdep not in (None, ka)                            # another file, another key
    (b / "other.py").write_text("NOTE = 'changed'\n", encoding="utf-8")
    assert _fresh(b) == ka                                   # no kernel file reads it
    (b / "kern.py").write_text(PKG["kern.py"] + "# a comment\n", encoding="utf-8")
    assert _fresh(b, "dep.py") == kdep                       # dep.py does not import kern.py
    (b / "kern.py").write_text(PKG["kern.py"], encoding="utf-8")
    for name, text in (("kern.py", PKG["kern.py"] + "# a comment\n"),
                       ("dep.py", PKG["dep.py"].replace("2.0", "3.0")),
                       ("consts.py", "OFFSET = 2.0\n")):
        (b / name).write_text(text, encoding="utf-8")
        kb = _fresh(b)
        assert kb != ka, name
        (b / name).write_text(PKG[name], encoding="utf-8")
        assert _fresh(b) == ka, name


def test_files_outside_a_root_or_not_files_fall_back_to_numbas_locators(tmp_path):
    (tmp_path / "m.py").write_text("x = 1\n", encoding="utf-8")
    assert nc.cache_key(tmp_path / "m.py") is None
    assert nc.cache_key(SRC / "no-such-file.py") is None
    assert nc.cache_key("<ipython-input-1>") is None
    assert nc.cache_key(SRC / "estimators" / "_kernels.py") is not None


_RUN = """
import json, sys
sys.path.insert(0, sys.argv[1])
from trustloc._numba_cache import register_root
register_root(sys.argv[1] + "/kpkg")
import kpkg.kern as k
r = k.f(1.5)
s = k.f.stats
print(json.dumps({"r": r, "hits": sum(s.cache_hits.values()),
                  "misses": sum(s.cache_misses.values()), "path": k.f._cache.cache_path}))
"""


def _run(folder: Path, cache: Path) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), PYTHONPATH=str(ROOT / "src"))
    env.pop("NUMBA_CACHE_LOCATOR_CLASSES", None)
    r = subprocess.run([sys.executable, "-c", _RUN, str(folder)], capture_output=True,
                       text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_a_second_checkout_loads_from_the_cache_and_a_changed_one_recompiles(tmp_path):
    cache = tmp_path / "cache"
    _write_pkg(tmp_path / "a")
    b = _write_pkg(tmp_path / "b", mtime=1e9)             # other path, other mtime
    first = _run(tmp_path / "a", cache)
    assert (first["r"], first["misses"], first["hits"]) == (4.0, 1, 0)
    second = _run(tmp_path / "b", cache)
    assert (second["r"], second["misses"], second["hits"]) == (4.0, 0, 1)
    assert second["path"] == first["path"]
    # the kernel's own file is unchanged; a kernel it calls (another file) changes
    _write(b / "dep.py", PKG["dep.py"].replace("2.0", "3.0"))
    third = _run(tmp_path / "b", cache)
    assert (third["r"], third["misses"], third["hits"]) == (5.5, 1, 0)   # stale: 4.0
    # a constant the kernel freezes at compile time, in a plain module it imports
    _write(b / "consts.py", "OFFSET = 2.0\n")
    fourth = _run(tmp_path / "b", cache)
    assert (fourth["r"], fourth["misses"], fourth["hits"]) == (6.5, 1, 0)
    # the first checkout's entry is still there, untouched by the others
    again = _run(tmp_path / "a", cache)
    assert (again["r"], again["misses"], again["hits"]) == (4.0, 0, 1)
    assert len({first["path"], third["path"], fourth["path"]}) == 3


def test_a_kernel_reached_through_a_plain_module_is_a_dependency(tmp_path, roots):
    pkg = _write_pkg(tmp_path / "c")
    (pkg / "api.py").write_text("from .dep import scale  # noqa: F401\n"
                                "from .other import NOTE  # noqa: F401\n", encoding="utf-8")
    (pkg / "kern2.py").write_text(
        "from numba import njit\n\nfrom .api import scale\n\n\n@njit(cache=True)\n"
        "def g(x):\n    return scale(x)\n", encoding="utf-8")
    roots(pkg)
    deps = [Path(p).name for p in nc.dependencies(pkg / "kern2.py")]
    # api.py (imported by the kernel's file), dep.py (numba-bearing, reached through it);
    # other.py only through a plain module: not followed
    assert deps == ["kern2.py", "api.py", "dep.py"]


def test_a_file_changed_after_the_process_began_falls_back_to_numbas_locators(tmp_path,
                                                                             roots):
    """The process may run an older copy of a file edited since it began importing
    trustloc: such a kernel is never filed under the new content's key."""
    pkg = _write_pkg(tmp_path / "d")
    roots(pkg)
    assert _fresh(pkg) is not None
    nc._SINCE_NS = time.time_ns() - 10 ** 12          # the files now look newer than it
    assert _fresh(pkg) is None
    _write(pkg / "dep.py", PKG["dep.py"], mtime=time.time() - 3600)
    assert _fresh(pkg) is None                         # kern.py and consts.py still are


_LIT = "from numba import njit\n\n\n@njit(cache=True)\ndef f(x):\n    return x * 2.0 + 1.0\n"

_RELOAD = """
import importlib, json, sys
sys.path.insert(0, sys.argv[1])
from trustloc._numba_cache import register_root
register_root(sys.argv[1] + "/kpkg")
import kpkg.lit as k
before = k.f(1.5)
path = k.__file__
orig = open(path).read()
open(path, "w").write(orig.replace("+ 1.0", "+ 3.0"))   # a literal: the bytecode is the same
importlib.reload(k)
edited = k.f(1)                                  # a new signature, compiled after the edit
open(path, "w").write(orig)                      # back to the original source
print(json.dumps({"before": before, "edited": edited}))
"""

_CALL = """
import json, sys
sys.path.insert(0, sys.argv[1])
from trustloc._numba_cache import register_root
register_root(sys.argv[1] + "/kpkg")
import kpkg.lit as k
print(json.dumps({"r": k.f(1)}))
"""


@pytest.mark.slow
def test_an_edit_and_reload_inside_a_process_leaves_no_stale_entry(tmp_path):
    """A kernel edited and reloaded in a running process compiles the edit, and what it
    compiles is not filed under the original source's key: a later process running the
    original source gets the original result (numba's index keys on the bytecode, which an
    edited literal leaves unchanged)."""
    cache = tmp_path / "cache"
    pkg = _write_pkg(tmp_path / "e")
    _write(pkg / "lit.py", _LIT)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), PYTHONPATH=str(ROOT / "src"))
    env.pop("NUMBA_CACHE_LOCATOR_CLASSES", None)

    def run(script):
        r = subprocess.run([sys.executable, "-c", script, str(tmp_path / "e")],
                           capture_output=True, text=True, env=env, timeout=300)
        assert r.returncode == 0, r.stderr
        return json.loads(r.stdout.strip().splitlines()[-1])

    got = run(_RELOAD)
    assert (got["before"], got["edited"]) == (4.0, 5.0)
    _write(pkg / "lit.py", _LIT)                      # the original source, dated before
    assert run(_CALL)["r"] == 3.0                     # 1·2 + 1 (a stale entry: 5.0)
