"""Compare two reproduction folders key by key: every value of every experiment's
summary.json (run metadata ``_meta`` and ``effective_config`` left out).

    python benchmarks/compare_runs.py BEFORE_DIR AFTER_DIR [--rtol 0] [--json RECORD]

Prints one line per differing key and a closing count; exits 1 when any value differs
(beyond ``--rtol`` for numbers) or an experiment is missing from one side.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

SKIP = {"_meta", "effective_config"}


def _walk(v, path=""):
    if isinstance(v, dict):
        for k in sorted(v):
            if path == "" and k in SKIP:
                continue
            yield from _walk(v[k], f"{path}.{k}" if path else str(k))
    elif isinstance(v, list):
        for i, x in enumerate(v):
            yield from _walk(x, f"{path}[{i}]")
    else:
        yield path, v


def _same(a, b, rtol: float) -> bool:
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) \
            and not isinstance(a, bool) and not isinstance(b, bool):
        if math.isnan(a) and math.isnan(b):
            return True
        return a == b or (rtol > 0 and math.isclose(a, b, rel_tol=rtol))
    return a == b


def compare(before: Path, after: Path, rtol: float = 0.0) -> tuple[int, int, list[str]]:
    """``(keys compared, keys differing, lines)`` over the experiments of both folders."""
    lines, n, bad = [], 0, 0
    ids = sorted({p.parent.name for p in before.glob("*/summary.json")}
                 | {p.parent.name for p in after.glob("*/summary.json")})
    for eid in ids:
        pa, pb = before / eid / "summary.json", after / eid / "summary.json"
        if not (pa.is_file() and pb.is_file()):
            lines.append(f"{eid}: only in {'before' if pa.is_file() else 'after'}")
            bad += 1
            continue
        a = dict(_walk(json.loads(pa.read_text())))
        b = dict(_walk(json.loads(pb.read_text())))
        for k in sorted(set(a) | set(b)):
            n += 1
            if k not in a or k not in b or not _same(a[k], b[k], rtol):
                bad += 1
                lines.append(f"{eid}: {k}: {a.get(k, '<absent>')!r} -> {b.get(k, '<absent>')!r}")
    return n, bad, lines


def _record(before: Path, after: Path, rtol: float) -> dict:
    """Per experiment: values compared, differing exactly and beyond ``rtol``, and the keys
    that differ beyond ``rtol`` with both values."""
    out = {"before": str(before), "after": str(after), "rtol": rtol, "experiments": {}}
    for eid in sorted(p.parent.name for p in before.glob("*/summary.json")):
        pa, pb = before / eid / "summary.json", after / eid / "summary.json"
        if not pb.is_file():
            out["experiments"][eid] = {"only_in": "before"}
            continue
        a = dict(_walk(json.loads(pa.read_text())))
        b = dict(_walk(json.loads(pb.read_text())))
        keys = sorted(set(a) | set(b))
        exact = [k for k in keys if k not in a or k not in b or not _same(a[k], b[k], 0.0)]
        beyond = [k for k in exact if k not in a or k not in b or not _same(a[k], b[k], rtol)]
        out["experiments"][eid] = {
            "values": len(keys), "differ_exactly": len(exact), "differ_beyond_rtol": len(beyond),
            "beyond_rtol": {k: [a.get(k), b.get(k)] for k in beyond}}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("before", type=Path)
    ap.add_argument("after", type=Path)
    ap.add_argument("--rtol", type=float, default=0.0)
    ap.add_argument("--only", nargs="*", default=None, help="experiment ids to compare")
    ap.add_argument("--json", type=Path, default=None,
                    help="also write a record: per experiment the values compared and the "
                         "differing keys, at rtol 0 and at --rtol")
    ap.add_argument("--labels", nargs=2, default=None, metavar=("BEFORE", "AFTER"),
                    help="what each folder is (e.g. the commits it was run at), for the record")
    args = ap.parse_args(argv)
    n, bad, lines = compare(args.before, args.after, args.rtol)
    if args.only is not None:
        lines = [ln for ln in lines if ln.split(":", 1)[0] in args.only]
    if args.json is not None:
        rec = _record(args.before, args.after, args.rtol)
        if args.labels:
            rec["labels"] = dict(zip(("before", "after"), args.labels))
        args.json.write_text(json.dumps(rec, indent=1) + "\n")
    print("\n".join(lines))
    print(f"{n} values compared, {bad} differ")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
