"""``trustloc localize INPUT --format F [--truth FILE] [--method M] [--detector D] --out DIR``.

Reads a measurement log (or a real layout), localizes its target with the pipeline of
:mod:`trustloc.real.pipeline` and writes ``DIR/track.csv``, ``DIR/track.tum``,
``DIR/meta.json`` (configuration, reader counts, throughput), ``DIR/reputations.csv`` with a
detector, and with truth ``DIR/metrics.json`` and the figures.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

from ..config import load_toml, parse_set
from ..errors import ConfigError

FORMATS = ("log", "hanyang-uwb", "csv", "rosbag")


def register(sub) -> None:
    from ._options import add_output_options

    p = sub.add_parser("localize", help="localize a target from a real measurement log",
                       description="Localize a target from recorded ranges (UWB/RSSI) to "
                                   "anchors that broadcast their positions.")
    p.add_argument("input", metavar="INPUT", help="log file, case folder or bag")
    p.add_argument("--format", default="log", choices=FORMATS,
                   help="input layout (default: log, the trustloc long format)")
    p.add_argument("--truth", default=None, metavar="FILE",
                   help="ground-truth trajectory (default for hanyang-uwb: trajectory.csv)")
    p.add_argument("--no-truth", action="store_true", help="do not score against truth")
    p.add_argument("--truth-format", default="auto", help="truth layout (load_trajectory)")
    p.add_argument("--truth-time-unit", default=None, choices=["s", "ms", "us", "ns"],
                   help="unit of the truth's time column")
    p.add_argument("--method", default=None,
                   help="solver: ekf, ekf-h, gn-h, ls-h, ls, wls, gn, gd, l1, magd, gd_fixed "
                        "(default: ekf; ekf-h with the known height for hanyang-uwb)")
    p.add_argument("--detector", default=None, help="anomaly detector, e.g. tad")
    p.add_argument("--config", default=None, metavar="FILE",
                   help="TOML with LocalizeConfig fields (top level or [localize])")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override one LocalizeConfig field (repeatable)")
    p.add_argument("--height", type=float, default=None, metavar="M",
                   help="known target height (m) for the -h methods")
    p.add_argument("--ranges", default=None, choices=["range", "rssi"],
                   help="use range_m (default) or ranges from rssi_dbm (needs --ranging)")
    p.add_argument("--ranging", default=None, metavar="FILE",
                   help="RangingModel TOML (e.g. calibrate's ranging.toml) for --ranges rssi")
    p.add_argument("--anchor-bias", default=None, metavar="FILE",
                   help="TOML of per-anchor range biases (m), [anchor_bias_m] \"3\" = 0.19: "
                        "the tracker's prior (bias online) or fixed values (bias fixed)")
    p.add_argument("--protocol", default=None, choices=["plain", "hanyang"],
                   help="scoring protocol (default: hanyang for hanyang-uwb, else plain)")
    p.add_argument("--trajectory-type", default=None, choices=["A", "B"],
                   help="hanyang protocol window (default: from the folder name)")
    p.add_argument("--height-offset", type=float, default=None, metavar="M",
                   help="added to the truth's z when scoring (hanyang default 1 m)")
    p.add_argument("--target", default=None, help="target id (logs with several targets)")
    g = p.add_argument_group("csv format")
    g.add_argument("--columns", default=None, metavar="LOG=SRC,...",
                   help="column mapping, e.g. t_s=time,anchor_id=node,range_m=dist")
    g.add_argument("--time-unit", default="s", choices=["s", "ms", "us", "ns"],
                   help="unit of the time column (csv, numeric bag fields)")
    g.add_argument("--delimiter", default=None, help="column delimiter (default: sniffed)")
    g.add_argument("--target-id", default=None, help="constant target id")
    g.add_argument("--anchor-id", default=None, help="constant anchor id")
    g = p.add_argument_group("rosbag format")
    g.add_argument("--topics", default=None, help="comma-separated topics (default: all with "
                   "the range/RSSI field)")
    g.add_argument("--time-field", default="stamp",
                   help="message time field, or 'bag' for the receive time")
    g.add_argument("--id-field", default="id", help="anchor id field ('' = topic name)")
    g.add_argument("--position-fields", default="x,y,z", help="anchor position fields")
    g.add_argument("--range-field", default="distanceFromTag", help="range field ('' none)")
    g.add_argument("--rssi-field", default="rssi", help="RSSI field ('' none)")
    g.add_argument("--ros-distro", default=None, metavar="DISTRO",
                   help="type store for a bag without stored message definitions: humble, "
                        "jazzy, iron, foxy, galactic, noetic... (default: the bag's metadata)")
    g.add_argument("--msg", action="append", default=[], metavar="PATH",
                   help="a custom message's .msg file, or a folder of them (repeatable)")
    add_output_options(p, "localize")
    p.set_defaults(func=_handler)


def reader_options(args: argparse.Namespace) -> dict:
    """The reader options of ``args.format`` (readers of :mod:`trustloc.io`)."""

    if args.format == "csv":
        cols = {}
        for item in (args.columns.split(",") if args.columns else []):
            if "=" not in item:
                raise ConfigError(f"--columns: expected LOG=SOURCE items, got {item!r}")
            k, v = item.split("=", 1)
            cols[k.strip()] = v.strip()
        return {"columns": cols, "time_unit": args.time_unit, "delimiter": args.delimiter,
                "target_id": args.target_id, "anchor_id": args.anchor_id}
    if args.format == "rosbag":
        return {"topics": [s.strip() for s in args.topics.split(",")] if args.topics else None,
                "time_field": args.time_field, "id_field": args.id_field,
                "position_fields": tuple(s.strip() for s in args.position_fields.split(",")),
                "range_field": args.range_field or None, "rssi_field": args.rssi_field or None,
                "time_unit": args.time_unit, "ros_distro": args.ros_distro,
                "msg_paths": args.msg}
    return {}


def build_config(args, fmt: str):
    """LocalizeConfig from the format's defaults, --config, --set and the direct options
    (:func:`trustloc.real.api.make_config`: contradictions refused)."""
    from ..real.api import make_config

    data = {}
    if args.config:
        d = load_toml(args.config)
        data.update(d.get("localize", d) if isinstance(d.get("localize"), dict) else d)
    for s in args.sets:
        k, v = parse_set(s)
        data[k] = None if isinstance(v, str) and v.lower() == "none" else v  # off switches
    for k, v in (("method", args.method), ("height_m", args.height), ("ranges", args.ranges)):
        if v is not None:
            data[k] = v
    return make_config(fmt, data)


def _handler(args) -> int:
    from ..data import resolve_input
    from ..io.models import load_anchor_biases, load_ranging
    from ..real.api import NoFixWarning, localize
    from ._options import check_finite_options

    check_finite_options(args, "--height", "--height-offset")
    args.input = str(resolve_input(args.input, args.data))    # relative: also the data folder
    truth = "auto" if args.truth is None else str(resolve_input(args.truth, args.data))
    topt = {"format": args.truth_format, **({"time_unit": args.truth_time_unit}
                                            if args.truth_time_unit else {})}
    cfg = build_config(args, args.format)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", NoFixWarning)
        run = localize(args.input, args.format, truth=None if args.no_truth else truth,
                       protocol=args.protocol, trajectory_type=args.trajectory_type,
                       height_offset_m=args.height_offset, truth_options=topt,
                       detector=args.detector, target_id=args.target, anchor_bias=(
                           load_anchor_biases(args.anchor_bias) if args.anchor_bias else None),
                       ranging=load_ranging(args.ranging) if args.ranging else None,
                       reader_options=reader_options(args), config=cfg.__dict__)
    for w in caught:        # the no-fix warning, in the command's words
        print(f"trustloc: warning: {w.message}", file=sys.stderr)
    run.save(args.out, plot=not args.no_plot)
    if not args.no_plot:   # the output page: metrics, figures and the run's facts
        from ..report import write_output_page

        write_output_page(args.out, title=f"trustloc localize: {Path(args.input).name}")
    if not args.quiet:
        print(_summary(run, cfg.method, args.out))
    return 0 if run.n_fix else 1


def _summary(run, method: str, out) -> str:
    """The summary line, the reader's counts and the metrics against the truth."""
    from ..io.log import reader_summary

    r, meta = run.result, run.meta
    text = (f"{len(run.log)} messages from {len(r.anchor_ids)} anchors over "
            f"{run.log.duration_s:.1f} s -> {r.t_s.size} epochs ({run.n_fix} with a fix) by "
            f"{method} in {r.report['solve_s']:.2f} s ({meta['ranges_per_s']:.0f} "
            f"ranges/s; the log's real time: {meta['realtime_ranges_per_s']:.1f} ranges/s)"
            f" -> {out}\n  reader: {reader_summary(run.log.report)}")
    if run.metrics:
        text += "\n" + _metrics_line(run.metrics) + "".join(
            f"\n  same {m['n_epochs']} epochs: {k} {m['rmse_3d_m']:.3f} m"
            for k, m in run.same_epochs.items() if m)
    return text


def _metrics_line(m) -> str:
    return (f"  {m['protocol']}: RMSE 3-D {m['rmse_3d_m']:.3f} m, 2-D {m['rmse_2d_m']:.3f} m, "
            f"median {m['median_3d_m']:.3f} m, p95 {m['p95_3d_m']:.3f} m over "
            f"{m['n_epochs']} epochs")
