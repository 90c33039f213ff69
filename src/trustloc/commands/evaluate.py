"""``trustloc evaluate TRACK --truth FILE [--protocol plain|hanyang] --out DIR``.

Scores any track (trustloc's ``track.csv``/``track.tum``, or a CSV with a time and x, y, z
columns such as the Hanyang authors' ``LS.csv``) against ground truth by the protocols of
:mod:`trustloc.real.evaluate`, and writes ``DIR/metrics.json`` and the error figures.
"""

from __future__ import annotations


def register(sub) -> None:
    from ._common import add_output_options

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
    add_output_options(p, "evaluate")
    p.set_defaults(func=_handler)


def _handler(args) -> int:
    from pathlib import Path

    from ..data import resolve_input
    from ..errors import ConfigError
    from ..io.outputs import output_folder
    from ..real.evaluate import evaluate_track, read_track
    from ..real.outputs import write_json
    from ._common import check_finite_options

    check_finite_options(args, "--height-offset")
    track = read_track(args.track, time_unit=args.time_unit)
    truth = None if args.truth is None else str(resolve_input(args.truth, args.data))
    if truth is None:
        cand = Path(args.track).parent / "trajectory.csv"
        if not cand.is_file():
            raise ConfigError("--truth FILE is required (no trajectory.csv beside the track)")
        truth = cand
    topt = {"format": args.truth_format}
    if args.truth_time_unit:
        topt["time_unit"] = args.truth_time_unit
    m, t, e3, _ = evaluate_track(track, truth, protocol=args.protocol,
                                 trajectory_type=args.trajectory_type,
                                 height_offset_m=args.height_offset, truth_options=topt)
    m["track"] = str(args.track)
    m["truth"] = str(truth)
    m["track_report"] = track.report
    final = Path(args.out)
    with output_folder(final) as o:   # all or nothing, moved into place on success
        write_json(o / "metrics.json", m)
        if not args.no_plot:
            _plot(t, e3, args.protocol, o.dir)
    if not args.quiet:
        print(f"{args.protocol}: RMSE 3-D {m['rmse_3d_m']:.3f} m, 2-D {m['rmse_2d_m']:.3f} m, "
              f"median {m['median_3d_m']:.3f} m, p95 {m['p95_3d_m']:.3f} m over "
              f"{m['n_epochs']} rows -> {final / 'metrics.json'}")
    return 0


def _plot(t, e3, protocol: str, out) -> None:
    """error.png: the 3-D error over time and its CDF."""
    import numpy as np

    from .. import style

    ts = t * 1e-9 if protocol == "hanyang" else t
    fig, ax = style.subplots(1, 2, figsize=(10, 3.6))
    ax[0].plot(ts - ts[0], np.sqrt(e3), linewidth=0.8, color=style.COLORS[1])
    ax[0].set_xlabel("time since first scored row (s)")
    ax[0].set_ylabel("3-D error (m)")
    e = np.sort(np.sqrt(e3))
    ax[1].plot(e, np.arange(1, e.size + 1) / e.size, color=style.COLORS[1])
    ax[1].set_xlabel("3-D error (m)")
    ax[1].set_ylabel("CDF")
    style.save(fig, out, "error")
