"""``trustloc localize INPUT --format F [--truth FILE] [--method M] [--detector D] --out DIR``.

Reads a measurement log (or a real layout), localises its target with the pipeline of
:mod:`trustloc.real.pipeline` and writes ``DIR/track.csv``, ``DIR/track.tum``,
``DIR/meta.json`` (configuration, reader counts, throughput), ``DIR/reputations.csv`` with a
detector, and with truth ``DIR/metrics.json`` and the figures.
"""

from __future__ import annotations

import argparse

FORMATS = ("log", "hanyang-uwb", "csv", "rosbag")


def register(sub) -> None:
    from ._common import add_output_options

    p = sub.add_parser("localize", help="localise a target from a real measurement log",
                       description="Localise a target from recorded ranges (UWB/RSSI) to "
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
    add_output_options(p, "localize")
    p.set_defaults(func=_handler)


def read_input(args: argparse.Namespace):
    """The log of ``args.input`` in ``args.format`` (readers of :mod:`trustloc.io`)."""
    from ..errors import ConfigError
    from ..io.readers import read_measurements

    if args.format == "csv":
        cols = {}
        if args.columns:
            for item in args.columns.split(","):
                if "=" not in item:
                    raise ConfigError(f"--columns: expected LOG=SOURCE items, got {item!r}")
                k, v = item.split("=", 1)
                cols[k.strip()] = v.strip()
        return read_measurements(args.input, "csv", columns=cols, time_unit=args.time_unit,
                                 delimiter=args.delimiter, target_id=args.target_id,
                                 anchor_id=args.anchor_id)
    if args.format == "rosbag":
        pf = tuple(s.strip() for s in args.position_fields.split(","))
        return read_measurements(
            args.input, "rosbag",
            topics=[s.strip() for s in args.topics.split(",")] if args.topics else None,
            time_field=args.time_field, id_field=args.id_field, position_fields=pf,
            range_field=args.range_field or None, rssi_field=args.rssi_field or None,
            time_unit=args.time_unit)
    return read_measurements(args.input, args.format)


def load_ranging(path):
    """A RangingModel from a TOML file: a ``[scenario.ranging]`` table (what ``calibrate``
    writes, mergeable into a ``simulate`` scenario), a ``[ranging]`` table or top-level keys.
    """
    from ..config import from_dict, load_toml
    from ..models.ranging import RangingModel

    data = load_toml(path)
    if isinstance(data.get("scenario"), dict) and isinstance(data["scenario"].get("ranging"),
                                                             dict):
        data = data["scenario"]["ranging"]
    elif isinstance(data.get("ranging"), dict):
        data = data["ranging"]
    return from_dict(RangingModel, data)


def build_config(args, fmt: str):
    """LocalizeConfig from the format's defaults, --config, --set and the direct options."""
    from ..config import from_dict, load_toml, parse_set
    from ..real.pipeline import HANYANG_DEFAULTS, LocalizeConfig

    data = dict(HANYANG_DEFAULTS) if fmt == "hanyang-uwb" else {}
    if args.config:
        d = load_toml(args.config)
        d = d.get("localize", d) if isinstance(d.get("localize"), dict) else d
        data.update(d)
    for s in args.sets:
        k, v = parse_set(s)
        data[k] = None if isinstance(v, str) and v.lower() == "none" else v  # off switches
    if args.method:
        data["method"] = args.method
    if args.height is not None:
        data["height_m"] = args.height
    if args.ranges:
        data["ranges"] = args.ranges
    return from_dict(LocalizeConfig, data)


def check_size(log, cfg) -> None:
    """Refuse up front a log and configuration whose epochs would not fit in memory (one
    line with the estimate), instead of a ``MemoryError`` in the solve."""
    from .._validate import require_memory

    n_epochs = log.duration_s / cfg.epoch_s + 1
    # per epoch: time, position, status, usable flag, covariance and detector rows (~ 200 B)
    require_memory(n_epochs * 200.0, f"localize: {n_epochs:.3g} epochs of epoch_s = "
                   f"{cfg.epoch_s:g} s over the log's {log.duration_s:.6g} s")


def skips_line(report: dict) -> str:
    """The reader's skips and drops, for the summary line ("" when there were none)."""
    names = {"skipped_blank": "blank cells", "skipped_short": "short rows",
             "blank_lines": "blank lines", "nul_lines": "NUL lines",
             "out_of_span": "stamps out of the log's span", "merged_duplicates": "merged "
             "duplicates", "sorted_rows": "rows sorted"}
    parts = [f"{int(report[k])} {v}" for k, v in names.items() if report.get(k)]
    return f"; reader: {', '.join(parts)}" if parts else ""


def _handler(args) -> int:
    import time
    from pathlib import Path

    from ..data import resolve_input

    # relative names that do not exist here are looked for in the data folder
    args.input = str(resolve_input(args.input, args.data))
    if args.truth is not None:
        args.truth = str(resolve_input(args.truth, args.data))

    import numpy as np

    from ..errors import ConfigError
    from ..io.outputs import output_folder
    from ..io.readers import default_truth
    from ..real.evaluate import Track, evaluate_track, write_track
    from ..real.outputs import plot_track_figures, write_json, write_reputations
    from ..real.pipeline import localize_log
    from ._common import check_finite_options

    check_finite_options(args, "--height", "--height-offset")
    t_read = time.perf_counter()
    log = read_input(args)
    t_read = time.perf_counter() - t_read
    cfg = build_config(args, args.format)
    ranging = load_ranging(args.ranging) if args.ranging else None
    if cfg.ranges == "rssi" and ranging is None:
        raise ConfigError("--ranges rssi needs --ranging FILE (a RangingModel TOML, e.g. "
                          "the ranging.toml of 'trustloc calibrate')")
    detector = None
    if args.detector:
        from ..detectors import make_detector

        detector = make_detector(args.detector)
    check_size(log, cfg)
    final = Path(args.out)
    # everything goes to a temporary folder beside --out, moved into place on success only
    with output_folder(final) as o:
        res = localize_log(log, cfg, detector=detector, ranging=ranging, target_id=args.target)
        out = o.dir
        write_track(o / "track.csv", o / "track.tum", res.t_s, res.position_m, res.status)
        if detector is not None:
            write_reputations(o / "reputations.csv", res.rep_rows, res.anchor_ids)
        n_used = res.report["with_range"] - res.report["jump_gated"]
        meta = {"input": str(args.input), "format": args.format,
                "config": cfg.__dict__, "detector": args.detector, "log": log.report,
                "log_origin": log.origin, "pipeline": res.report,
                "log_duration_s": log.duration_s, "read_s": t_read,
                "ranges_per_s": n_used / max(res.report["solve_s"], 1e-12),
                "realtime_ranges_per_s": n_used / max(log.duration_s, 1e-12)}
        truth = args.truth
        if truth is None and args.format == "hanyang-uwb" and not args.no_truth:
            truth = default_truth(args.input)
        if truth is not None and not args.no_truth:
            protocol = args.protocol or ("hanyang" if args.format == "hanyang-uwb"
                                         else "plain")
            topt = {"format": args.truth_format}
            if args.truth_time_unit:
                topt["time_unit"] = args.truth_time_unit
            elif args.format == "hanyang-uwb":
                topt["time_unit"] = "ns"
            track = Track(res.t_s, "s", res.position_m, res.usable)
            m, t_err, e3, _ = evaluate_track(track, truth, protocol=protocol,
                                             trajectory_type=args.trajectory_type,
                                             height_offset_m=args.height_offset,
                                             truth_options=topt)
            m["method"] = cfg.method
            write_json(o / "metrics.json", m)
            meta["metrics"] = m
            if not args.no_plot:
                from ..real.evaluate import read_hanyang_truth

                if protocol == "hanyang":
                    _, txyz = read_hanyang_truth(truth)
                else:
                    from ..mobility.trajectories import load_trajectory

                    txyz = load_trajectory(truth, **topt).pos_m
                ok = res.usable
                anchors = np.unique(log.anchor_pos_m[:, :2], axis=0)
                plot_track_figures(out, res.position_m[ok], txyz, t_err * 1e-9
                                   if protocol == "hanyang" else t_err, np.sqrt(e3),
                                   anchors_xy=anchors, label=cfg.method)
        write_json(o / "meta.json", meta)
        if not args.no_plot:   # the output page: metrics, figures and the run's facts
            from ..report import write_output_page

            write_output_page(out, title=f"trustloc localize: {Path(args.input).name}")
    if not args.quiet:
        n_fix = int(res.usable.sum())
        print(f"{len(log)} messages from {len(res.anchor_ids)} anchors over "
              f"{log.duration_s:.1f} s -> {res.t_s.size} epochs ({n_fix} with a fix) by "
              f"{cfg.method} in {res.report['solve_s']:.2f} s "
              f"({meta['ranges_per_s']:.0f} ranges/s; the log's real time: "
              f"{meta['realtime_ranges_per_s']:.1f} ranges/s{skips_line(log.report)}) "
              f"-> {final}")
        if "metrics" in meta:
            m = meta["metrics"]
            print(f"  {m['protocol']}: RMSE 3-D {m['rmse_3d_m']:.3f} m, 2-D "
                  f"{m['rmse_2d_m']:.3f} m, median {m['median_3d_m']:.3f} m, p95 "
                  f"{m['p95_3d_m']:.3f} m over {m['n_epochs']} epochs")
    return 0
