"""The architecture as contracts: the layers of pyproject.toml's ``[tool.importlinter]``
hold, and no module of src/ or benchmarks/ is part of an import cycle."""

import ast
import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _sccs(adj: dict) -> list[list]:
    """The strongly connected components of more than one node (Tarjan, iterative)."""
    index, low, on, stack, out, counter = {}, {}, set(), [], [], [0]
    for root in adj:
        if root in index:
            continue
        work = [(root, iter(adj[root]))]
        index[root] = low[root] = counter[0]
        counter[0] += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in adj:
                    continue
                if w not in index:
                    index[w] = low[w] = counter[0]
                    counter[0] += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(adj[w])))
                    break
                if w in on:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on.discard(w)
                        comp.append(w)
                        if w == v:
                            break
                    if len(comp) > 1:
                        out.append(sorted(comp))
    return out


def test_sccs_finds_a_planted_cycle():
    assert _sccs({"a": ["b"], "b": ["c"], "c": ["a"], "d": ["a"]}) == [["a", "b", "c"]]
    assert _sccs({"a": ["b"], "b": []}) == []


def test_import_linter_contracts_are_kept(monkeypatch, capsys):
    pytest.importorskip("importlinter")
    from importlinter.cli import lint_imports

    monkeypatch.chdir(ROOT)
    monkeypatch.syspath_prepend(str(ROOT / "src"))
    code = lint_imports(config_filename=str(ROOT / "pyproject.toml"), no_cache=True,
                        no_logo=True)
    out = capsys.readouterr().out
    assert code == 0, out
    assert "0 broken" in out


def test_no_import_cycles_between_modules_of_src():
    grimp = pytest.importorskip("grimp")
    sys.path.insert(0, str(ROOT / "src"))
    try:
        g = grimp.build_graph("trustloc", cache_dir=None)
    finally:
        sys.path.remove(str(ROOT / "src"))
    adj = {m: sorted(g.find_modules_directly_imported_by(m)) for m in sorted(g.modules)}
    assert _sccs(adj) == []


def _script_imports(path: Path, names: set) -> list:
    """The sibling scripts of benchmarks/ that ``path`` imports (anywhere in it)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            out.add(node.module.split(".")[0])
    return sorted(out & names)


def test_no_import_cycles_between_benchmark_scripts_and_src_never_imports_them():
    bench = ROOT / "benchmarks"
    scripts = {p.stem: p for p in bench.glob("*.py")}
    adj = {n: _script_imports(p, set(scripts) - {n}) for n, p in scripts.items()}
    assert _sccs(adj) == []
    for p in (ROOT / "src").rglob("*.py"):
        text = p.read_text(encoding="utf-8")
        assert "import benchmarks" not in text and "from benchmarks" not in text, p
    assert os.path.isdir(bench)


def test_architecture_page_shows_the_layers_the_contract_declares():
    import tomllib

    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    layers = next(c["layers"] for c in cfg["tool"]["importlinter"]["contracts"]
                  if c["type"] == "layers")
    page = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    block = page.split("<!-- layers:", 1)[1].split("<!-- /layers -->", 1)[0]
    shown = [ln.strip() for ln in block.split("```")[1].splitlines() if ln.strip()]
    assert shown == layers
