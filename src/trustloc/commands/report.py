"""``trustloc report DIR``: rebuild the HTML report of a folder from its stored results.

Nothing is rerun. A folder written by ``trustloc reproduce`` / ``trustloc run`` (with
``<id>/summary.json`` inside) gets the reproduction report, ``DIR/report.html``; a single
output folder of a command (``simulate``, ``localize``, ``evaluate``, ``calibrate``,
``remoteid``: a ``summary.json``, ``meta.json``, ``metrics.json`` or ``fit.json`` beside its
figures) gets its output page, ``DIR/report.html``.
"""

from __future__ import annotations

from ..errors import InputError

#: what an output folder holds: simulate / remoteid (summary.json), localize (meta.json),
#: evaluate (metrics.json), calibrate (fit.json)
OUTPUT_FILES = ("summary.json", "meta.json", "metrics.json", "fit.json")


def register(sub) -> None:
    p = sub.add_parser("report", help="rebuild DIR/report.html from stored results (no rerun)",
                       description="Rebuild the self-contained HTML report of DIR from the "
                                   "summary.json files and figures stored there, without "
                                   "rerunning anything.")
    p.add_argument("dir", metavar="DIR", help="a folder written by 'trustloc reproduce', "
                                              "'run', 'simulate', 'localize', 'evaluate', "
                                              "'calibrate' or 'remoteid'")
    p.add_argument("--only", nargs="+", metavar="ID", default=None,
                   help="show only these experiments (default: every registered one)")
    p.set_defaults(func=_handler)


def _handler(args) -> int:
    from pathlib import Path


    d = Path(args.dir)
    if not d.is_dir():
        raise InputError(f"The 'DIR' argument must be an existing folder. Got {args.dir!r} "
                         f"instead.")
    from ..report import write_output_page, write_report

    if any(d.glob("*/summary.json")):
        if args.only:
            from ..experiments import all_experiments

            known = set(all_experiments()) | {p.parent.name for p in d.glob("*/summary.json")}
            bad = [i for i in args.only if i not in known]
            if bad:
                raise InputError(f"The '--only' option must name experiments of "
                                 f"{sorted(known)}. Got {bad!r} instead.")
        path = write_report(d, args.only)
    elif any((d / f).exists() for f in OUTPUT_FILES):
        path = write_output_page(d)
    else:
        raise InputError(f"The 'DIR' argument must be a folder with results (<id>/summary.json, "
                         f"or one of {', '.join(OUTPUT_FILES)} of a command's output). Got "
                         f"{args.dir!r} instead, which has none.")
    print(f"report: {path}")
    return 0
