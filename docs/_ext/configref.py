"""Generate the configuration reference (``reference/config.md``) from the schema.

Every key of every registered experiment's configuration tree, with its type, default,
allowed range or choices, unit, whether it is a *reading* of an ambiguous passage of the
paper, and its doc string — all read from :func:`trustloc.config.iter_leaves` and each
experiment's ``default_config()``, so the page cannot drift from the code.

As a Sphinx extension it writes the page when the build starts (only when its text
changed). Standalone: ``python docs/_ext/configref.py`` prints the Markdown.
"""

from __future__ import annotations

import dataclasses
import typing
from pathlib import Path

OUT = Path(__file__).resolve().parents[1] / "reference" / "config.md"
#: the prose that opens the page (the concepts), written by hand
INTRO = Path(__file__).resolve().parents[1] / "configuration.md"


def _type_name(tp) -> str:
    if tp is None or tp is type(None):
        return "None"
    origin = typing.get_origin(tp)
    if origin is not None:
        args = [a for a in typing.get_args(tp)]
        if origin is typing.Union or str(origin) == "<class 'types.UnionType'>":
            return " or ".join(_type_name(a) for a in args)
        name = getattr(origin, "__name__", str(origin))
        inner = ", ".join(_type_name(a) for a in args if a is not Ellipsis)
        return f"{name}[{inner}]" if inner else name
    if isinstance(tp, str):
        return tp
    return getattr(tp, "__name__", str(tp))


def _range(c: dict) -> str:
    parts = []
    for k, sym in (("ge", "≥"), ("gt", ">"), ("le", "≤"), ("lt", "<")):
        if k in c:
            parts.append(f"{sym} {c[k]:g}" if isinstance(c[k], (int, float)) else
                         f"{sym} {c[k]}")
    if "choices" in c:
        parts.append("one of " + ", ".join(f"`{v}`" for v in c["choices"]))
    if c.get("integer"):
        parts.append("integer")
    if "length" in c:
        parts.append(f"length {c['length']}")
    if "item_choices" in c:
        parts.append("items from " + ", ".join(f"`{v}`" for v in c["item_choices"]))
    return "; ".join(parts) or "any"


def _value(v) -> str:
    if v is dataclasses.MISSING:
        return "(required)"
    if isinstance(v, str):
        return f'`"{v}"`'
    if isinstance(v, tuple):
        v = list(v)
    return f"`{v!r}`"


def _cell(s) -> str:
    return str(s).replace("|", "\\|").replace("\n", " ")


def generate() -> str:
    """The Markdown text of the configuration reference."""
    from trustloc.config import iter_leaves
    from trustloc.experiments import all_experiments

    exps = all_experiments()
    # one page: the concepts (docs/configuration.md, not a page of its own) and, below them,
    # the generated reference of every key
    intro = INTRO.read_text(encoding="utf-8").splitlines()
    lines = intro + [
        "",
        "## Every key",
        "",
        "Generated from the configuration schema (`trustloc.config`) when the documentation "
        "is built: every key of every experiment's configuration tree, its type, default, "
        "allowed values, unit, and whether it is a **reading** — the choice made where the "
        "paper is ambiguous or silent. Override any key for one run with "
        "`trustloc run ID --set KEY=VALUE` (a TOML literal) or a TOML file with "
        "`--config FILE`; `trustloc config show ID` prints the effective tree.",
        "",
    ]
    with_cfg = {eid: cls for eid, cls in exps.items()
                if getattr(cls, "config_class", None) is not None}
    without = [eid for eid in exps if eid not in with_cfg]
    readings: dict[tuple, list[str]] = {}
    sections = []
    for eid, cls in with_cfg.items():
        cfg = cls().default_config()
        leaves = list(iter_leaves(cfg))
        quick = getattr(cls, "quick", {}) or {}
        grid = getattr(cls, "grid", ()) or ()
        sec = [f"## `{eid}`", "", f"{cls.title} ({cls.paper_label}). "
               f"Configuration class `{type(cfg).__module__}.{type(cfg).__qualname__}`; "
               f"{len(leaves)} keys.", ""]
        if grid:
            sec += ["Keys spanning the grid of cells: " + ", ".join(f"`{g}`" for g in grid)
                    + ".", ""]
        if quick:
            sec += ["`--quick` sets: " + ", ".join(f"`{k} = {v!r}`" for k, v in quick.items())
                    + ".", ""]
        sec += ["| key | type | default | allowed | unit | reading | meaning |",
                "|---|---|---|---|---|---|---|"]
        for lf in leaves:
            unit = getattr(lf.spec, "unit", None) or ""
            sec.append(f"| `{lf.path}` | {_cell(_type_name(lf.type))} | {_cell(_value(lf.default))}"
                       f" | {_cell(_range(lf.constraints))} | {_cell(unit)} | "
                       f"{'**reading**' if lf.reading else ''} | {_cell(lf.doc)} |")
            if lf.reading:
                key = (lf.path.rsplit(".", 1)[-1], _value(lf.default), _range(lf.constraints),
                       lf.doc)
                if eid not in readings.setdefault(key, []):
                    readings[key].append(eid)
        sections += sec + [""]
    lines += ["## Readings of ambiguous passages", "",
              "Each reading is a configuration key with a stated default; the same default "
              "is used by every experiment that has the key.", "",
              "| key | default | alternatives | meaning | experiments |", "|---|---|---|---|---|"]
    for (name, default, rng, doc), eids in sorted(readings.items()):
        lines.append(f"| `{name}` | {_cell(default)} | {_cell(rng)} | {_cell(doc)} | "
                     + ", ".join(f"`{e}`" for e in eids) + " |")
    lines.append("")
    lines += sections
    if without:
        lines += ["## Experiments without a configuration tree yet", "",
                  "These still take their settings from their module (see its docstring): "
                  + ", ".join(f"`{e}`" for e in without) + ".", ""]
    return "\n".join(lines)


CLI_OUT = OUT.parent / "cli.md"


def generate_cli() -> str:
    """The Markdown text of the command-line reference (every command's ``--help``)."""
    import argparse
    import os

    from trustloc.cli import build_parser

    os.environ.setdefault("COLUMNS", "96")
    parser = build_parser()
    lines = ["# Command-line reference", "",
             "Generated from the argument parser when the documentation is built. Every "
             "command prints the same with `--help`; errors print one line on stderr and exit "
             "with status 1.", "", "```text", parser.format_help().rstrip(), "```", ""]
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    for sp in subs:
        for name, p in sp.choices.items():
            lines += [f"## `trustloc {name}`", "", "```text", p.format_help().rstrip(), "```",
                      ""]
            for a in p._actions:
                if isinstance(a, argparse._SubParsersAction):
                    for n2, p2 in a.choices.items():
                        lines += [f"### `trustloc {name} {n2}`", "", "```text",
                                  p2.format_help().rstrip(), "```", ""]
    return "\n".join(lines)


def _write(path: Path, text: str) -> bool:
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.exists() and path.read_text(encoding="utf-8") == text:
        return False
    path.write_text(text, encoding="utf-8")
    return True


def write(path: Path = OUT) -> bool:
    """Write the configuration page if its text changed; return whether it was written."""
    return _write(path, generate())


def _on_init(app):
    write()
    _write(CLI_OUT, generate_cli())


def setup(app):
    app.connect("builder-inited", _on_init)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}


if __name__ == "__main__":  # pragma: no cover
    print(generate())
