"""The reproduction report: one self-contained HTML page answering "does it reproduce?".

:func:`write_report` reads every ``DIR/<id>/summary.json`` and the figures beside it and
writes ``DIR/report.html`` and ``DIR/summary.json`` (every experiment's summary in one file,
with the run's seed, versions, machine and timings under ``"_run"``). The page has a summary
table at the top, one section per experiment (figure, the paper's values beside ours with the
deviation, each claim's verdict and reason, the readings in force) and the run's effective
configuration, seed, versions, machine and timings at the end. Images are embedded (base64
PNG); there are no scripts, external fonts, style sheets or network requests, so the page
reads offline, prints, and can be sent as one file.

:func:`write_output_page` makes the same kind of page for any output folder holding a
``summary.json`` and figures (``trustloc simulate`` / ``trustloc localize``).
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import json
import math
import os
import platform
from pathlib import Path

from .._version import __version__
from ..config import iter_leaves
from ..errors import InputError
from ..experiments._claims import NOT_EVALUATED, STATUSES, overall
from ..io.outputs import atomic_write_text
from .text import estimate_text, fmt, key_numbers, run_claims

__all__ = ["write_report", "write_output_page", "aggregate", "run_environment"]

_CSS = """
:root { --fg:#1a1a1a; --muted:#555; --line:#ccc; --bg-alt:#f4f4f4; }
* { box-sizing: border-box; }
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, "DejaVu Sans", sans-serif;
       color: var(--fg); margin: 0 auto; max-width: 1180px; padding: 1.2em 1.6em 3em;
       line-height: 1.4; font-size: 15px; }
h1 { font-size: 1.6em; margin: .2em 0 .3em; }
h2 { font-size: 1.3em; margin: 1.6em 0 .3em; border-bottom: 2px solid var(--fg);
     padding-bottom: .15em; }
h3 { font-size: 1.05em; margin: 1em 0 .3em; }
.sub { color: var(--muted); margin: 0 0 .8em; }
table { border-collapse: collapse; margin: .4em 0 1em; font-size: .92em; width: 100%; }
th, td { border: 1px solid var(--line); padding: .25em .5em; text-align: left;
         vertical-align: top; }
th { background: var(--bg-alt); }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
.banner { border: 3px solid #000; background: #fff3b0; padding: .7em 1em; margin: .8em 0 1.2em;
          font-size: 1.05em; }
.banner strong { font-size: 1.1em; }
.verdict { display: inline-block; padding: .05em .5em; border-radius: .3em;
           border: 1.5px solid #000; font-weight: 600; white-space: nowrap; }
.v-holds { background: #d9f2d9; }
.v-partly { background: #fff0c2; border-style: dashed; }
.v-does-not-hold { background: #f7d4d4; border-width: 3px; }
.v-not-evaluated { background: #eee; border-style: dotted; }
figure { margin: .6em 0 1em; page-break-inside: avoid; break-inside: avoid; }
figure img { max-width: 100%; height: auto; border: 1px solid var(--line); }
figcaption { color: var(--muted); font-size: .85em; }
section.exp { page-break-before: auto; }
.reason { margin: .3em 0 .8em; }
code, .mono { font-family: ui-monospace, "DejaVu Sans Mono", Menlo, Consolas, monospace;
              font-size: .88em; }
details { margin: .3em 0 .8em; }
summary { cursor: pointer; color: var(--muted); }
.kv td:first-child { white-space: nowrap; }
.missing { color: var(--muted); font-style: italic; }
@media print {
  body { max-width: none; font-size: 11pt; padding: 0; }
  h2 { page-break-after: avoid; }
  details > summary { display: none; }
  a { color: inherit; text-decoration: none; }
}
"""


# ---------------------------------------------------------------------------------------
# small formatting helpers
def _e(x) -> str:
    return html.escape(str(x), quote=True)


def _fmt(v) -> str:
    return fmt(v)


def _verdict_html(status: str) -> str:
    cls = "v-" + status.replace(" ", "-")
    return f'<span class="verdict {cls}">{_e(status)}</span>'


def _flatten(d, prefix="") -> list[tuple[str, object]]:
    out = []
    if isinstance(d, dict):
        for k, v in d.items():
            p = f"{prefix}.{k}" if prefix else str(k)
            if isinstance(v, dict) and v:
                out.extend(_flatten(v, p))
            else:
                out.append((p, v))
    return out


def _img_tag(png: Path, alt: str) -> str:
    data = base64.b64encode(png.read_bytes()).decode("ascii")
    return (f'<img src="data:image/png;base64,{data}" alt="{_e(alt)}" '
            f'loading="eager" decoding="sync">')


def _figures_html(folder: Path, rel: str) -> str:
    pngs = sorted(folder.glob("*.png"))
    if not pngs:
        return '<p class="missing">No figure in this folder (run without --no-plot).</p>'
    parts = []
    for png in pngs:
        svg = png.with_suffix(".svg")
        link = (f' — vector: <a href="{_e(rel + "/" + svg.name)}">{_e(svg.name)}</a>'
                if svg.exists() else "")
        parts.append(f"<figure>{_img_tag(png, png.stem.replace('_', ' '))}"
                     f"<figcaption>{_e(rel + '/' + png.name)}{link}</figcaption></figure>")
    return "\n".join(parts)


def _load_summary(path: Path) -> dict:
    return json.loads(path.read_text(encoding="utf-8"))


def _strict(obj):
    """A copy with NaN/inf replaced by ``None`` (strict JSON)."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _strict(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_strict(v) for v in obj]
    return obj


# ---------------------------------------------------------------------------------------
# readings and configuration
def _effective_config(summary: dict):
    return summary.get("effective_config") or summary.get("_meta", {}).get("effective_config")


def readings_in_force(exp_id: str, summary: dict) -> list[dict]:
    """The readings of ambiguous passages in force for one experiment's run.

    From the experiment's configuration schema (leaves declared ``reading=True``) and the
    effective configuration stored in ``summary.json``; where an experiment has no schema
    yet, the summary's own ``*reading*`` entries. Each item: ``path``, ``value``,
    ``default`` (``None`` if unknown) and ``doc``.
    """
    eff = _effective_config(summary)
    out: list[dict] = []
    cls = None
    try:
        from ..experiments import all_experiments

        cls = all_experiments().get(exp_id)
    except Exception:  # noqa: BLE001 - a broken plug-in must not stop the report
        cls = None
    config_class = getattr(cls, "config_class", None) if cls is not None else None
    if config_class is not None:

        for leaf in iter_leaves(config_class):
            if not leaf.reading:
                continue
            value = leaf.default
            if isinstance(eff, dict):
                cur = eff
                for p in leaf.path.split("."):
                    cur = cur.get(p) if isinstance(cur, dict) else None
                value = cur if cur is not None else value
            out.append({"path": leaf.path, "value": value, "default": leaf.default,
                        "doc": leaf.doc})
        return out
    for path, v in _flatten({k: v for k, v in summary.items() if k != "_meta"}):
        last = path.rsplit(".", 1)[-1]
        if "reading" in last or last in ("effectiveness_reference", "lie", "log_base"):
            if isinstance(v, (str, int, float, bool)):
                out.append({"path": path, "value": v, "default": None, "doc": ""})
    return out


def _readings_html(items: list[dict]) -> str:
    if not items:
        return '<p class="missing">No reading of an ambiguous passage is recorded.</p>'
    rows = []
    for r in items:
        changed = (r["default"] is not None and r["value"] != r["default"])
        note = f" (default {_e(_fmt(r['default']))})" if changed else ""
        rows.append(f"<tr><td class='mono'>{_e(r['path'])}</td><td class='mono'>"
                    f"{_e(_fmt(r['value']))}{note}</td><td>{_e(r['doc'])}</td></tr>")
    return ("<table><tr><th>key</th><th>in force</th><th>what it reads</th></tr>"
            + "".join(rows) + "</table>")


def _kv_table(pairs, limit: int = 400) -> str:
    rows = [f"<tr><td class='mono'>{_e(k)}</td><td class='mono'>{_e(_fmt(v))}</td></tr>"
            for k, v in pairs[:limit]]
    more = (f"<tr><td colspan='2' class='missing'>… {len(pairs) - limit} more in "
            f"summary.json</td></tr>" if len(pairs) > limit else "")
    return "<table class='kv'>" + "".join(rows) + more + "</table>"


# ---------------------------------------------------------------------------------------
# the run environment
def run_environment() -> dict:
    """Versions and machine of this process (recorded in the aggregate ``summary.json``)."""
    env = {"python": platform.python_version(), "platform": platform.platform(),
           "machine": platform.machine(), "processor": platform.processor() or None,
           "cpu_count": os.cpu_count()}
    try:
        from ..runner.sweep import default_workers

        env["cores_available"] = default_workers()
    except Exception:  # noqa: BLE001 - best effort only
        pass

    env["trustloc"] = __version__
    import importlib.metadata as md

    for pkg in ("numpy", "scipy", "numba", "matplotlib", "dask"):
        try:
            env[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            env[pkg] = None
    return env


def _experiment_ids(out_dir: Path, ids) -> list[str]:
    """Registered experiments in registry order, then any other folder with a summary."""
    if ids is not None:
        return list(dict.fromkeys(ids))
    from ..experiments import all_experiments

    known = list(all_experiments())
    found = sorted(p.parent.name for p in out_dir.glob("*/summary.json"))
    return known + [f for f in found if f not in known]


def aggregate(out_dir, ids=None, *, timings: dict | None = None,
              run_info: dict | None = None) -> dict:
    """Every experiment's summary in one dict; also written to ``out_dir/summary.json``.

    Parameters
    ----------
    out_dir : str or Path
        The folder a reproduction wrote (``<out_dir>/<id>/summary.json``).
    ids : list of str, optional
        Experiments to include (default: every registered one, then any other folder).
    timings : dict, optional
        ``{id: {"wall_s": ..., "n_cells": ..., "n_resumed": ...}}`` of this run. When not
        given, those recorded by an earlier run in ``out_dir/summary.json`` are kept.
    run_info : dict, optional
        Extra facts about the run (command line, workers, backend, total wall time).

    Returns
    -------
    dict
        ``{"_run": {...}, "experiments": {id: summary}}`` with NaN written as ``null``.
    """
    out_dir = Path(out_dir)
    previous = {}
    agg_path = out_dir / "summary.json"
    if agg_path.exists():
        try:
            prev = _load_summary(agg_path)
            previous = prev.get("_run", {}) if isinstance(prev, dict) else {}
        except (OSError, ValueError):
            previous = {}
    exps = {}
    for eid in _experiment_ids(out_dir, ids):
        p = out_dir / eid / "summary.json"
        if p.exists():
            exps[eid] = _load_summary(p)
    run = {"report_built": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
           "environment": run_environment()}
    if timings is not None:
        run["timings"] = timings
        run["run_environment"] = run["environment"]
    elif "timings" in previous:
        run["timings"] = previous["timings"]
        run["run_environment"] = previous.get("run_environment")
    info = dict(previous.get("info", {})) if timings is None else {}
    info.update(run_info or {})
    if info:
        run["info"] = info
    seeds = sorted({s.get("_meta", {}).get("seed") for s in exps.values()} - {None})
    run["seeds"] = seeds
    run["quick"] = sorted({bool(s.get("_meta", {}).get("quick")) for s in exps.values()})
    agg = {"_run": run, "experiments": exps}
    atomic_write_text(agg_path, json.dumps(_strict(agg), indent=1, allow_nan=False))
    return agg


# ---------------------------------------------------------------------------------------
# the page
def _comparison_html(rows, beyond: bool = False) -> str:
    """The paper-vs-ours table; an experiment beyond the paper (``beyond``) has no paper
    column, only its own numbers."""
    if not rows:
        return ('<p class="missing">The paper prints no number for this experiment; the '
                'verdicts below compare with the claims its text makes.</p>')
    if beyond:
        out = ["<p class='sub'>Beyond the paper: it prints no number for this study, so "
               "there is no paper column.</p><table><tr><th>quantity</th><th>ours</th></tr>"]
        for c in rows:
            unit = f" {c.unit}" if c.unit and isinstance(c.ours, (int, float)) else ""
            out.append(f"<tr><td>{_e(c.quantity)}</td>"
                       f"<td class='num'>{_e(_fmt(c.ours))}{_e(unit)}</td></tr>")
        out.append("</table>")
        return "".join(out)
    out = ["<table><tr><th>quantity</th><th>paper label</th><th>paper</th><th>ours</th>"
           "<th>deviation</th></tr>"]
    for c in rows:
        unit = f" {c.unit}" if c.unit and isinstance(c.ours, (int, float)) else ""
        punit = f" {c.unit}" if c.unit and isinstance(c.paper, (int, float, tuple)) else ""
        out.append(f"<tr><td>{_e(c.quantity)}</td><td class='mono'>{_e(c.label)}</td>"
                   f"<td class='num'>{_e(_fmt(c.paper))}{_e(punit)}</td>"
                   f"<td class='num'>{_e(_fmt(c.ours))}{_e(unit)}</td>"
                   f"<td class='num'>{_e(c.deviation)}</td></tr>")
    out.append("</table>")
    return "".join(out)


def _claims_html(entries: list[dict]) -> str:
    if not entries:
        return '<p class="missing">No claim of the paper is registered for this study.</p>'
    out = ["<table><tr><th>the paper's claim</th><th>label</th><th>statistic</th>"
           "<th>ours (estimate ± SE [interval])</th><th>verdict</th><th>rule</th>"
           "<th>reason (from the numbers)</th></tr>"]
    for c in entries:
        few = (" <span class='verdict v-partly'>too few runs</span>"
               if c.get("few_runs") else "")
        n = "" if c.get("n") is None else f" (n = {c['n']})"
        out.append(f"<tr id='claim-{_e(c['id'])}'><td>{_e(c['text'])}<br>"
                   f"<span class='mono'>{_e(c['id'])}</span></td>"
                   f"<td class='mono'>{_e(c['label'])}</td><td class='mono'>"
                   f"{_e(c['statistic'])}</td><td class='num'>{_e(estimate_text(c))}"
                   f"{_e(n)}</td>"
                   f"<td>{_verdict_html(c['verdict'])}{few}</td><td>{_e(c['rule'])}</td>"
                   f"<td>{_e(c['reason'])}</td></tr>")
    out.append("</table>")
    return "".join(out)


def beyond_paper(label: str) -> bool:
    """Whether an experiment's paper label marks it as going beyond the paper (no paper
    column in its table)."""
    return "beyond the paper" in (label or "") or "real data" in (label or "")


def _labels_of(paper_label: str) -> list[str]:
    import re

    return re.findall(r"[A-Za-z]+:[A-Za-z0-9_\-]+", paper_label or "")


def _section(eid: str, cls, summary: dict | None, out_dir: Path) -> tuple[str, dict]:
    label = getattr(cls, "paper_label", "") if cls is not None else ""
    title = getattr(cls, "title", "") if cls is not None else ""
    if summary is not None:
        meta = summary.get("_meta", {})
        label = meta.get("paper_label", label)
        title = meta.get("title", title)
    labels = _labels_of(label)
    head = (f'<section class="exp" id="{_e(eid)}" data-experiment="{_e(eid)}" '
            f'data-paper-labels="{_e(" ".join(labels))}">'
            f"<h2>{_e(eid)} <span class='mono'>({_e(label or 'beyond the paper')})</span></h2>"
            f"<p class='sub'>{_e(title)}</p>")
    if summary is None:
        body = (f"<p class='missing'>Not in this run: no <code>{_e(eid)}/summary.json</code> "
                f"in this folder. Run <code>trustloc run {_e(eid)} --out {_e(out_dir)}</code>"
                f" and then <code>trustloc report {_e(out_dir)}</code>.</p>")
        return head + body + "</section>", {"status": NOT_EVALUATED,
                                            "reason": "not run", "label": label,
                                            "title": title, "key": [], "claims": []}
    entries = run_claims(eid, summary, out_dir / eid)
    status, reason = overall(entries)
    meta = summary.get("_meta", {})
    quick = (" <span class='verdict v-partly'>quick run</span>" if meta.get("quick") else "")
    from ..experiments import comparisons

    beyond = beyond_paper(label)
    parts = [head,
             f"<p class='reason'><strong>Verdict:</strong> {_verdict_html(status)}{quick} "
             f"— {_e(reason)}</p>",
             _data_html(summary),
             _figures_html(out_dir / eid, eid),
             "<h3>" + ("Our numbers" if beyond else "Paper beside ours") + "</h3>",
             _comparison_html(comparisons(eid, summary), beyond),
             "<h3>The paper's claims</h3>", _claims_html(entries),
             "<details><summary>readings in force</summary>"
             + _readings_html(readings_in_force(eid, summary)) + "</details>"]
    numbers = [(k, v) for k, v in _flatten({k: v for k, v in summary.items()
                                            if k not in ("_meta", "effective_config")})]
    parts.append(f"<details><summary>all key numbers of summary.json ({len(numbers)})"
                 f"</summary>{_kv_table(numbers)}</details>")
    parts.append("</section>")
    key = [] if beyond else key_numbers(eid, summary)
    return "\n".join(parts), {"status": status, "reason": reason, "label": label,
                              "title": title, "key": key, "claims": entries}


def _data_html(summary: dict) -> str:
    """A visible note for every recorded data set the run fell back from (trustloc.data)."""
    notes = []
    for name, d in (summary.get("data") or {}).items():
        if isinstance(d, dict) and d.get("fallback"):
            notes.append(f"<p class='missing'><strong>Data:</strong> {_e(name)} was not found "
                         f"(<code>{_e(d.get('searched', ''))}</code>); this run used "
                         f"{_e(d['fallback'])}.</p>")
    return "\n".join(notes)


def _summary_table(rows: list[tuple[str, dict]]) -> str:
    out = ["<table id='summary'><tr><th>experiment</th><th>reproduces</th><th>verdict</th>"
           "<th>key numbers: paper → ours</th></tr>"]
    for eid, r in rows:
        keys = "<br>".join(f"{_e(c.quantity)}: {_e(_fmt(c.paper))} → "
                           f"<strong>{_e(_fmt(c.ours))}</strong>"
                           f"{_e(' ' + c.unit if c.unit else '')}" for c in r["key"])
        out.append(f"<tr><td><a href='#{_e(eid)}'>{_e(eid)}</a></td>"
                   f"<td class='mono'>{_e(r['label'] or 'beyond the paper')}</td>"
                   f"<td>{_verdict_html(r['status'])}</td><td>{keys or '–'}</td></tr>")
    out.append("</table>")
    return "".join(out)


def _toc_html(rows: list[tuple[str, dict]]) -> str:
    items = "".join(f"<li><a href='#{_e(eid)}'>{_e(eid)}</a> "
                    f"<span class='mono'>({_e(r['label'] or 'beyond the paper')})</span> "
                    f"{_verdict_html(r['status'])}</li>" for eid, r in rows)
    return ("<nav id='toc'><h2>Contents</h2><ol><li><a href='#summary-heading'>Summary</a>"
            f"</li>{items}<li><a href='#run'>The run: configuration, versions, timings</a>"
            "</li></ol></nav>")


def _run_html(agg: dict, out_dir: Path) -> str:
    run = agg["_run"]
    exps = agg["experiments"]
    parts = ["<section id='run'><h2>The run</h2>"]
    seeds = run.get("seeds") or []
    parts.append(f"<p>Root seed {', '.join(map(str, seeds)) or '–'}; "
                 f"{'quick' if True in run.get('quick', []) else 'paper-scale'} Monte-Carlo "
                 f"counts; report built {_e(run.get('report_built'))} from "
                 f"<code>{_e(out_dir)}</code>.</p>")
    info = run.get("info") or {}
    if info:
        parts.append("<h3>Command</h3>" + _kv_table(sorted(info.items())))
    t = run.get("timings") or {}
    if t:
        rows = ["<table><tr><th>experiment</th><th>cells</th><th>resumed</th>"
                "<th>wall time (s)</th></tr>"]
        for eid, d in t.items():
            rows.append(f"<tr><td>{_e(eid)}</td><td class='num'>{_e(d.get('n_cells', '–'))}"
                        f"</td><td class='num'>{_e(d.get('n_resumed', '–'))}</td>"
                        f"<td class='num'>{_e(_fmt(float(d.get('wall_s', float('nan')))))}"
                        f"</td></tr>")
        rows.append("</table>")
        parts.append("<h3>Timings</h3>" + "".join(rows))
    else:
        parts.append("<h3>Timings</h3><p class='missing'>Not recorded (the results were "
                     "written by an earlier version or by single runs).</p>")
    env = run.get("run_environment") or run.get("environment") or {}
    parts.append("<h3>Versions and machine</h3>" + _kv_table(sorted(env.items())))
    cfgs = [(eid, _effective_config(s), s.get("_meta", {})) for eid, s in exps.items()]
    parts.append("<h3>Effective configuration per experiment</h3>")
    for eid, cfg, meta in cfgs:
        extra = [(f"_meta.{k}", v) for k, v in meta.items()]
        body = _kv_table(_flatten(cfg) + extra) if isinstance(cfg, dict) else (
            "<p class='missing'>No effective_config in summary.json (a legacy experiment); "
            "its run facts:</p>" + _kv_table(extra))
        parts.append(f"<details><summary>{_e(eid)}"
                     f"{' — fingerprint ' + _e(meta['config_fingerprint']) if meta.get('config_fingerprint') else ''}"  # noqa: E501
                     f"</summary>{body}</details>")
    parts.append("</section>")
    return "\n".join(parts)


def _page(title: str, body: str) -> str:
    return ("<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
            "<meta name='viewport' content='width=device-width, initial-scale=1'>"
            "<meta http-equiv='Content-Security-Policy' content=\"default-src 'none'; "
            "img-src data:; style-src 'unsafe-inline'\">"
            f"<title>{_e(title)}</title><style>{_CSS}</style></head>\n<body>\n{body}\n"
            "</body></html>\n")


def _quick_banner(n_quick: int, n_total: int) -> str:
    return ("<div class='banner' id='quick-banner' role='alert'><strong>Quick run.</strong> "
            f"{n_quick} of {n_total} experiments ran with fewer Monte-Carlo repetitions "
            "(<code>--quick</code>): their numbers are noisier than the paper's, and a verdict "
            "may differ from that of a full run. Run <code>trustloc reproduce</code> without "
            "<code>--quick</code> for the paper's counts.</div>")


def write_report(out_dir, ids=None, *, timings: dict | None = None,
                 run_info: dict | None = None) -> Path:
    """Write ``out_dir/report.html`` and the aggregate ``out_dir/summary.json``.

    Parameters
    ----------
    out_dir : str or Path
        Folder written by ``trustloc reproduce --out DIR`` (or ``trustloc run``).
    ids : list of str, optional
        Experiments to show, in order (default: every registered experiment; those without
        results get a short "not in this run" section).
    timings, run_info : dict, optional
        Facts of the run that just finished (see :func:`aggregate`); ``trustloc report DIR``
        keeps those recorded earlier.

    Returns
    -------
    Path
        ``out_dir/report.html``.

    Raises
    ------
    InputError
        ``out_dir`` is not a folder or holds no ``<id>/summary.json``.
    """

    out_dir = Path(out_dir)
    if not out_dir.is_dir():
        raise InputError(f"The 'DIR' argument must be a folder written by 'trustloc reproduce'. "
                         f"Got {str(out_dir)!r} instead, which is not a folder.")
    if not any(out_dir.glob("*/summary.json")):
        raise InputError(f"The 'DIR' argument must be a folder written by 'trustloc reproduce' "
                         f"(with <id>/summary.json inside). Got {str(out_dir)!r} instead, "
                         f"which holds none.")
    agg = aggregate(out_dir, ids, timings=timings, run_info=run_info)
    from ..experiments import all_experiments

    classes = all_experiments()
    exps = agg["experiments"]
    order = _experiment_ids(out_dir, ids)
    sections, rows = [], []
    for eid in order:
        # verdicts need the summary with NaN intact: re-read the per-experiment file
        p = out_dir / eid / "summary.json"
        s = _load_summary(p) if p.exists() else None
        sec, row = _section(eid, classes.get(eid), s, out_dir)
        sections.append(sec)
        rows.append((eid, row))
    n_quick = sum(bool(s.get("_meta", {}).get("quick")) for s in exps.values())
    counts = {st: sum(r["status"] == st for _, r in rows) for st in STATUSES}
    claim_counts = {st: sum(c["verdict"] == st for _, r in rows for c in r.get("claims", []))
                    for st in STATUSES}
    head = ["<h1>trustloc — reproduction of Fang, Han &amp; Schotten (IEEE TVT 2025)</h1>",
            f"<p class='sub'>{len(exps)} of {len(order)} experiments in "
            f"<code>{_e(out_dir)}</code>. Verdicts: "
            + ", ".join(f"{_verdict_html(st)} {n}" for st, n in counts.items() if n)
            + ". Claims: " + ", ".join(f"{_verdict_html(st)} {n}"
                                        for st, n in claim_counts.items() if n)
            + ". Each claim is a statistical statement declared beside its experiment "
            "(<code>trustloc/experiments/*_claims.py</code>), decided by its stated rule on the "
            "run's per-run rows and written to <code>&lt;id&gt;/claims.json</code>.</p>"]
    if n_quick:
        head.append(_quick_banner(n_quick, len(exps)))
    head.append(_toc_html(rows))
    head.append("<h2 id='summary-heading'>Summary: paper beside ours</h2>")
    head.append(_summary_table(rows))
    body = "\n".join(head + sections + [_run_html(agg, out_dir)])
    path = out_dir / "report.html"
    atomic_write_text(path, _page("trustloc reproduction report", body))
    return path


def _other_json(out_dir: Path) -> dict:
    """``{stem: object}`` of the folder's ``*.json`` files (``meta.json`` as ``_meta``)."""
    found = {}
    for p in sorted(out_dir.glob("*.json")):
        obj = _load_summary(p)
        if isinstance(obj, dict):
            found["_meta" if p.stem == "meta" else p.stem] = obj
    if not found:
        raise OSError(f"no summary.json in {out_dir}")
    return found


def write_output_page(out_dir, *, title: str | None = None, description: str | None = None,
                      name: str = "report.html") -> Path:
    """A page for one output folder: its ``summary.json`` and figures, self-contained.

    For ``trustloc simulate`` and ``trustloc localize`` (and any other command whose output
    folder holds a ``summary.json`` and PNG figures).

    Parameters
    ----------
    out_dir : str or Path
        The folder. Should contain ``summary.json`` (a JSON object); without one, its other
        ``*.json`` objects are shown instead (``metrics.json`` as ``metrics.*``, ``meta.json``
        as the run facts, as ``trustloc localize`` writes them). Every ``*.png`` in it is
        embedded, in name order. ``summary["_meta"]`` (title, quick, seed, versions) and
        ``summary["effective_config"]`` are shown at the end when present.
    title : str, optional
        Page heading (default: ``_meta.title``, else the folder's name).
    description : str, optional
        One paragraph under the heading (plain text).
    name : str
        File name of the page inside ``out_dir`` (default ``report.html``).

    Returns
    -------
    Path
        ``out_dir/name``.

    Raises
    ------
    InputError
        ``out_dir/summary.json`` is missing or not a JSON object.
    """

    out_dir = Path(out_dir)
    sp = out_dir / "summary.json"
    try:
        if not sp.exists() and out_dir.is_dir():
            summary = _other_json(out_dir)
        else:
            summary = _load_summary(sp)
    except OSError:
        raise InputError(f"The 'out_dir' parameter of write_output_page must be a folder with a "
                         f"summary.json. Got {str(out_dir)!r} instead, which has none.") from None
    except ValueError as exc:
        raise InputError(f"The 'out_dir' parameter of write_output_page must hold a valid "
                         f"summary.json. Got {str(sp)!r}, which is not JSON ({exc}).") from None
    if not isinstance(summary, dict):
        raise InputError(f"The 'out_dir' parameter of write_output_page must hold a "
                         f"summary.json with a JSON object. Got {type(summary).__name__}.")
    meta = summary.get("_meta", {}) if isinstance(summary.get("_meta"), dict) else {}
    heading = title or meta.get("title") or out_dir.name
    parts = [f"<h1>{_e(heading)}</h1>"]
    if description:
        parts.append(f"<p class='sub'>{_e(description)}</p>")
    if meta.get("quick"):
        parts.append(_quick_banner(1, 1))
    numbers = _flatten({k: v for k, v in summary.items()
                        if k not in ("_meta", "effective_config")})
    parts += ["<h2>Key numbers</h2>", _kv_table(numbers), "<h2>Figures</h2>",
              _figures_html(out_dir, ".")]
    parts.append("<section id='run'><h2>The run</h2>")
    parts.append(_kv_table(_flatten(meta, "_meta") + sorted(run_environment().items())))
    cfg = _effective_config(summary)
    if isinstance(cfg, dict):
        parts.append("<h3>Effective configuration</h3>" + _kv_table(_flatten(cfg)))
    parts.append("</section>")
    path = out_dir / name
    atomic_write_text(path, _page(str(heading), "\n".join(parts)))
    return path
