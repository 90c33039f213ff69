"""Reporting: the reproduction report, output pages, the paper's values and claims, figures.

* :func:`write_report` — ``DIR/report.html`` and the aggregate ``DIR/summary.json`` of a
  reproduction (:mod:`trustloc.report.html`).
* :func:`write_output_page` — the same kind of page for any output folder with a
  ``summary.json`` and figures (``trustloc simulate``, ``trustloc localize``).
* :mod:`trustloc.paper` — the values the paper prints, with their LaTeX labels.
* the paper's claims are declared in ``trustloc/experiments/claims.toml`` and checked beside
  each experiment (``*_claims.py``, machinery in :mod:`trustloc.experiments._claims`); every
  run writes their verdicts to ``<id>/claims.json``, which the report shows.
* :mod:`trustloc.report.text` — number formatting and the terminal's summary lines.
* :mod:`trustloc.style` — the one figure style every experiment's ``plot`` uses.
* :func:`write_index` — the Markdown index (``DIR/index.md``): key numbers, verdicts,
  figures.
"""

from __future__ import annotations

import json
from pathlib import Path

from .html import write_output_page, write_report

__all__ = ["write_report", "write_output_page", "write_index"]


def write_index(out_dir: Path, ids: list[str]) -> Path:
    """Write ``<out>/index.md``: per experiment its key numbers beside the paper's, its
    verdict and claims (estimate ± SE, from ``claims.json``) and its figures, with links to
    ``report.html`` and each ``summary.json`` (the same lines the command printed)."""
    from .text import summary_lines

    lines = ["# trustloc reproduction", "",
             "The full page with every table, figure and configuration: "
             "[report.html](report.html). Every number of an experiment is in its "
             "`summary.json`, every verdict in its `claims.json`.", ""]
    for eid in ids:
        d = Path(out_dir) / eid
        try:
            summary = json.loads((d / "summary.json").read_text())
        except OSError:
            continue
        meta = summary.get("_meta", {})
        lines += [f"## {eid} ({meta.get('paper_label', '')})", "",
                  f"{meta.get('title', '')} — seed {meta.get('seed')}, "
                  f"{'quick run' if meta.get('quick') else 'full run'}; "
                  f"[summary.json]({eid}/summary.json), [claims.json]({eid}/claims.json)", ""]
        lines += [f"    {x}" for x in summary_lines(eid, summary, d)] + [""]
        for png in sorted(d.glob("*.png")):
            lines.append(f"![{png.name}]({eid}/{png.name})")
        lines.append("")
    path = Path(out_dir) / "index.md"
    path.write_text("\n".join(lines), encoding="utf-8")
    return path
