"""Plain-text pieces of the report: number formatting and the terminal's summary lines."""

from __future__ import annotations

import json
from pathlib import Path

from .._text import plain_scalar
from ..experiments import comparisons, evaluate_claims, overall
from ..experiments._claims import NOT_EVALUATED, is_num
from ..runner.sweep import load_results

__all__ = ["fmt", "summary_lines", "run_claims", "key_numbers", "estimate_text"]


def fmt(v) -> str:
    """A number (or range, list, text) as the report prints it."""
    s = plain_scalar(v, "yes", "no")
    if s is not None:
        return s
    if isinstance(v, float):
        a = abs(v)
        if a == 0:
            return "0"
        if 0.01 <= a < 1000:
            return f"{v:.3f}".rstrip("0").rstrip(".") if a < 1 else f"{v:.2f}"
        if 1000 <= a < 1e6:
            return f"{v:.0f}"
        return f"{v:.3g}"
    if isinstance(v, tuple) and len(v) == 2:
        return f"[{fmt(v[0])}, {fmt(v[1])}]"
    if isinstance(v, list):
        if len(v) > 6:
            nums = [x for x in v if isinstance(x, (int, float)) and not isinstance(x, bool)]
            if len(nums) == len(v):
                return f"{len(v)} values, {fmt(min(nums))} … {fmt(max(nums))}"
            return f"{len(v)} values"
        return "[" + ", ".join(fmt(x) for x in v) + "]"
    return str(v)


def estimate_text(entry: dict, *, signed: bool = False) -> str:
    """A claim's estimate as ``1.23 ± 0.04 m``, ``3.1 [2.5, 3.8]`` or ``–`` (``signed``: a
    positive estimate with its ``+``, ``+0.012 ± 0.045 m``)."""
    est, se, iv, unit = (entry.get(k) for k in ("estimate", "se", "interval", "unit"))
    if not is_num(est):
        return "–"
    nd = 3 if abs(est) < 10 else 1
    out = f"{est:{'+' if signed else ''}.{nd}f}"
    if is_num(se):
        out += f" ± {se:.{nd}f}"
    if iv and all(is_num(x) for x in iv):
        out += f" [{iv[0]:.{nd}f}, {iv[1]:.{nd}f}]"
    return out + (f" {unit}" if unit else "")


def run_claims(exp_id: str, summary: dict, folder: str | Path | None = None) -> list[dict]:
    """The claims' entries of a run: ``folder/claims.json`` when the run wrote one, else
    evaluated now on ``folder``'s ``results.csv`` (or on the summary alone)."""
    if folder is not None:
        p = Path(folder) / "claims.json"
        if p.is_file():
            data = json.loads(p.read_text(encoding="utf-8"))
            if isinstance(data, list):
                return data
        if (Path(folder) / "results.csv").is_file():
            rows, _ = load_results(folder)
            return evaluate_claims(exp_id, summary, rows)
    return evaluate_claims(exp_id, summary)


def key_numbers(exp_id: str, summary: dict, n: int = 3):
    """Up to ``n`` paper-vs-ours rows with a number of ours, those the paper prints first."""
    rows = [c for c in comparisons(exp_id, summary) if is_num(c.ours)]
    rows.sort(key=lambda c: not (is_num(c.paper) or isinstance(c.paper, tuple)))
    return rows[:n]


def summary_lines(exp_id: str, summary: dict, folder: str | Path | None = None,
                  n: int = 3) -> list[str]:
    """A few lines for the terminal: key numbers beside the paper's, and the verdict line.

    Where no paper-vs-ours row is registered for ``exp_id``, the first ``n`` scalar numbers
    of the summary are shown instead. ``folder`` is the run's folder (its claims.json).
    """
    lines = []
    rows = key_numbers(exp_id, summary, n)
    for c in rows:
        unit = f" {c.unit}" if c.unit else ""
        paper_part = ("no paper value" if c.paper == "not in the paper"
                      else f"paper {fmt(c.paper)}")
        lines.append(f"{c.quantity}: {paper_part}, ours {fmt(c.ours)}{unit}"
                     + (f" ({c.deviation})" if c.deviation != "–" else ""))
    if not rows:
        for k, v in summary.items():
            if k.startswith("_") or k == "effective_config":
                continue
            if is_num(v):
                lines.append(f"{k}: {fmt(v)}")
            if len(lines) >= n:
                break
    entries = run_claims(exp_id, summary, folder)
    if entries:
        status, text = overall(entries)
        lines.append(f"verdict: {status} ({text})")
        for e in entries:
            if e["verdict"] != NOT_EVALUATED:
                lines.append(f"  {e['verdict']}: {e['id']} — {estimate_text(e)}")
    return lines
