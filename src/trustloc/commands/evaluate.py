"""``trustloc evaluate TRACK --truth FILE [--protocol plain|hanyang] --out DIR``.

Scores any track (trustloc's ``track.csv``/``track.tum``, or a CSV with a time and x, y, z
columns such as the Hanyang authors' ``LS.csv``) against ground truth by the protocols of
:mod:`trustloc.real.evaluate`, and writes ``DIR/metrics.json`` and the error figures.
"""

from __future__ import annotations

from ..errors import ConfigError


def register(sub) -> None:
    from ._options import add_output_options

    p = sub.add_parser("evaluate", help="score a track against ground truth",
                       description="Score a track against ground truth (RMSE 3-D/2-D, median, "
                                   "p95) by a stated protocol.")
    p.add_argument("track", metavar="TRACK", help="track file (CSV or TUM)")
    p.add_argument("--truth", default=None, metavar="FILE",
                   help="truth trajectory (default: trajectory.csv beside TRACK)")
    p.add_argument("--protocol", default="plain", choices=["plain", "hanyang"],
                   help="plain (default) or the Hanyang dataset authors' evaluation")
    p.add_argument("--trajectory-type", default=None, choices=["A", "B"],
                   help="hanyang window (default: from the case folder's name)")
    p.add_argument("--height-offset", type=float, default=None, metavar="M",
                   help="added to the truth's z (hanyang default 1 m, plain 0)")
    p.add_argument("--time-unit", default=None, choices=["s", "ms", "us", "ns"],
                   help="unit of the track's time column")
    p.add_argument("--truth-format", default="auto", help="truth layout (plain protocol)")
    p.add_argument("--truth-time-unit", default=None, choices=["s", "ms", "us", "ns"],
                   help="unit of the truth's time column (plain protocol)")
    p.add_argument("--baseline", action="append", default=[], metavar="TRACK",
                   help="another track (e.g. the authors' LS.csv) scored with TRACK on the "
                        "same epochs (repeatable)")
    p.add_argument("--align", default="none", choices=["none", "position", "se3"],
                   help="alignment before APE/RPE: none (default), position (mean offset) "
                        "or se3 (rotation and translation, Umeyama)")
    add_output_options(p, "evaluate")
    p.set_defaults(func=_handler)


def _handler(args) -> int:
    from pathlib import Path

    from ..data import resolve_input
    from ..real.api import evaluate
    from ._options import check_finite_options

    check_finite_options(args, "--height-offset")

    track = str(resolve_input(args.track, args.data))   # relative: also the data folder
    truth = None if args.truth is None else str(resolve_input(args.truth, args.data))
    if truth is None:
        cand = Path(track).parent / "trajectory.csv"
        if not cand.is_file():
            raise ConfigError("--truth FILE is required (no trajectory.csv beside the track)")
        truth = str(cand)
    topt = {"format": args.truth_format, **({"time_unit": args.truth_time_unit}
                                            if args.truth_time_unit else {})}
    ev = evaluate(track, truth, protocol=args.protocol, align=args.align,
                  time_unit=args.time_unit, trajectory_type=args.trajectory_type,
                  height_offset_m=args.height_offset, truth_options=topt,
                  baselines=[str(resolve_input(b, args.data)) for b in args.baseline])
    ev.save(args.out, plot=not args.no_plot)
    if not args.quiet:
        print(_summary(args, ev.metrics))
    return 0


def _summary(args, m: dict) -> str:
    """The one summary line (and the reader's counts where it dropped or skipped rows)."""
    from pathlib import Path

    from ..io.log import drops_summary

    rep = m.get("track_report") or {}
    skipped = [f"{rep[k]} {k.replace('_', ' ')}" for k in ("skipped_short", "duplicate_times")
               if rep.get(k)]
    reader = "; ".join(x for x in [drops_summary(rep), ", ".join(skipped)] if x)
    return (f"{args.protocol}: RMSE 3-D {m['rmse_3d_m']:.3f} m, 2-D {m['rmse_2d_m']:.3f} m, "
            f"median {m['median_3d_m']:.3f} m, p95 {m['p95_3d_m']:.3f} m over "
            f"{m['n_epochs']} rows; APE ({args.align}) {m['ape_rmse_m']:.3f} m, RPE "
            f"{_f(m['rpe_rmse_m'])} m per {m['rpe_delta_s']:g} s -> "
            f"{Path(args.out) / 'metrics.json'}"
            + "".join(f"\n  same {v['n_epochs']} epochs: {k} {v['rmse_3d_m']:.3f} m"
                      for k, v in m.get("same_epochs", {}).items() if v)
            + (f"\n  track reader: {rep.get('rows', '?')} rows; {reader}" if reader else ""))


def _f(v) -> str:
    return "n/a" if v is None else f"{v:.3f}"
