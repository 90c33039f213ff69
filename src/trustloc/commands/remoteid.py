"""``trustloc remoteid FILE... --out DIR``: decode Remote ID captures, screen their claims.

Writes ``DIR/messages.csv`` (one row per message occurrence), ``DIR/summary.json`` (frames,
skips and their reasons, messages per type / sender / transport / capture, RSSI ranges) and
``DIR/measurements.csv`` (the Location messages as a measurement log, trustloc.io format).
``DIR/verdicts.csv`` holds every flag of the screening (:mod:`trustloc.remoteid.stream`,
the same code as ``trustloc monitor``'s), each with its reason. With ``--receiver`` the
screening also rates every sender's claims against its RSSI-implied ranges with TAD's
reputation (``DIR/screening.csv``); ``--synthetic-demo`` adds the labelled synthetic
screening demonstration built on the decoded claims (``DIR/demo/``).
"""

from __future__ import annotations

import argparse
import math

from ..errors import ConfigError


def register(sub) -> None:
    from ._options import add_out_data_options, add_plot_quiet_options

    p = sub.add_parser(
        "remoteid", help="decode Remote ID (ASTM F3411 / Open Drone ID) captures; screen claims",
        description="Decode Open Drone ID broadcasts (Wi-Fi Beacon, Wi-Fi NAN, Bluetooth 4 "
                    "legacy and Bluetooth 5 long-range advertisements) from pcap/pcapng "
                    "captures and, given receiver positions, rate how plausible each "
                    "sender's claimed track is against its RSSI with TAD's reputation.")
    p.add_argument("files", nargs="+", metavar="FILE", help="pcap or pcapng capture(s)")
    add_out_data_options(p, None, help="output directory")
    p.add_argument("--receiver", action="append", default=[], metavar="LAT,LON,ALT",
                   help="receiver position (WGS-84 deg, deg, ellipsoidal m): once for all "
                        "captures, or once per capture in the order given")
    p.add_argument("--ranging", default=None, metavar="FILE.toml",
                   help="path-loss model (RangingModel keys, e.g. calibrate's ranging.toml); "
                        "default for screening: tab:pathpara read with log10, uncalibrated")
    p.add_argument("--epoch", type=float, default=1.0, metavar="S",
                   help="screening epoch length in s (default 1)")
    p.add_argument("--synthetic-demo", action="store_true",
                   help="also run the SYNTHETIC screening demo on the decoded claims")
    p.add_argument("--demo-runs", type=int, default=200, metavar="N",
                   help="Monte-Carlo runs of the synthetic demo (default 200)")
    p.add_argument("--seed", type=int, default=0, help="seed of the synthetic demo")
    add_plot_quiet_options(p, plot="skip the figure", quiet="print nothing on success")
    p.set_defaults(func=_handler)


def parse_receiver(text: str) -> tuple[float, float, float]:
    """``"LAT,LON,ALT"`` -> floats, checked (a one-line ConfigError otherwise)."""
    parts = [x.strip() for x in str(text).split(",")]
    try:
        vals = tuple(float(x) for x in parts)
    except ValueError:
        vals = ()
    if len(vals) != 3 or not all(math.isfinite(v) for v in vals):
        raise ConfigError(f"The '--receiver' option must be LAT,LON,ALT (three finite numbers, "
                          f"degrees, degrees, metres). Got {text!r} instead.")
    if not (-90.0 <= vals[0] <= 90.0 and -180.0 <= vals[1] <= 180.0):
        raise ConfigError(f"The '--receiver' option must have latitude in [-90, 90] and "
                          f"longitude in [-180, 180]. Got {text!r} instead.")
    return vals


def _handler(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ..data import resolve_input

    # relative names that do not exist here are looked for in the data folder
    args.files = [str(resolve_input(f, args.data)) for f in args.files]

    from ..io.models import load_ranging
    from ..io.outputs import output_folder
    from ..remoteid import report
    from ..remoteid.decode import decode_captures

    receivers = [parse_receiver(r) for r in args.receiver]
    n_files = len(args.files)
    if len(receivers) not in (0, 1, n_files):
        raise ConfigError(f"The '--receiver' option must be given once (all captures) or once "
                          f"per capture ({n_files}). Got {len(receivers)} instead.")
    if not 1e-3 <= args.epoch <= 1e6:      # NaN fails this too
        raise ConfigError(f"The '--epoch' option must be a number of seconds in [0.001, "
                          f"1e6]. Got {args.epoch!r} instead.")
    if args.demo_runs < 1:
        raise ConfigError(f"The '--demo-runs' option must be a positive integer. Got "
                          f"{args.demo_runs!r} instead.")
    ranging = load_ranging(args.ranging) if args.ranging else None

    final = Path(args.out)
    # the captures are read before --out exists; everything is written into a temporary
    # folder beside it, moved into place on success only (all or nothing)
    decoded = decode_captures(args.files)
    rows = [r for d in decoded for r in d.rows]
    summary = report.decode_summary(decoded)
    with output_folder(final) as o:
        out = o.dir
        _outputs(args, decoded, rows, summary, receivers, ranging, out)
    if not args.quiet:
        print(report.text_summary(summary))
        print(f"-> {final}")
    return 0


def _outputs(args, decoded, rows, summary, receivers, ranging, out) -> None:
    """Write messages.csv, measurements.csv, screening.csv, demo/ and summary.json into
    ``out`` (the staging folder of :func:`trustloc.io.outputs.output_folder`)."""
    import json

    from ..remoteid import report
    from ..remoteid.screen import DemoParams, ScreenParams, location_log, synthetic_demo
    from ..remoteid.stream import EVALUATION_COLUMNS, FLAG_COLUMNS, StreamParams, screen_messages

    report.write_messages_csv(rows, out / "messages.csv")

    if len(receivers) <= 1:
        target_of = lambda r: "rx0"                                          # noqa: E731
        rx_geo = {"rx0": receivers[0]} if receivers else {}
    else:
        cap_rx = {d.stats.capture: f"rx{i}" for i, d in enumerate(decoded)}
        target_of = lambda r: cap_rx[r["capture"]]                           # noqa: E731
        rx_geo = {f"rx{i}": g for i, g in enumerate(receivers)}
    origin = receivers[0] if receivers else None
    log, counts = location_log(rows, target_of=target_of, origin=origin, ranging=ranging)
    report.write_measurements(log, out / "measurements.csv")
    summary["measurements"] = {**counts, "file": "measurements.csv",
                               "origin": None if log is None else log.origin,
                               "target_ids": {} if log is None else {
                                   t: rx_geo.get(t) for t in log.targets()},
                               "range_m": "RSSI through --ranging" if ranging else "absent"}

    # the monitor's screening, message by message (trustloc.remoteid.stream)
    sc, flags, evals = screen_messages([d.rows for d in decoded], rx_geo, ranging,
                                       params=StreamParams(epoch_s=args.epoch),
                                       target_of=target_of if rx_geo else None)
    report.write_rows_csv(flags, out / "verdicts.csv", columns=FLAG_COLUMNS)
    verdicts = sc.summary()
    summary["verdicts"] = {"file": "verdicts.csv", "counts": verdicts["counts"],
                           "senders": {k: {"status": v["status"], "flags": v["flags"]}
                                       for k, v in verdicts["senders"].items()}}
    if receivers:
        report.write_rows_csv(evals, out / "screening.csv", columns=EVALUATION_COLUMNS)
        summary["screening"] = {**verdicts, "file": "screening.csv",
                                "ranging_source": args.ranging or
                                "default (tab:pathpara, log10; uncalibrated)",
                                "receivers_geodetic": rx_geo}

    if args.synthetic_demo:
        demo = synthetic_demo(rows, ranging=ranging, params=DemoParams(n_runs=args.demo_runs),
                              screen=ScreenParams(epoch_s=args.epoch), seed=args.seed)
        ddir = out / "demo"
        ddir.mkdir(exist_ok=True)
        for scen, res in demo["runs"].items():
            report.write_rows_csv(res.rows, ddir / f"screening_{scen}_run0.csv")
        dsum = {k: v for k, v in demo.items() if k != "runs"}
        dsum["run0"] = {s: report.reputation_series(res) for s, res in demo["runs"].items()}
        (ddir / "summary.json").write_text(json.dumps(report.jsonable(dsum), indent=2) + "\n")
        if not args.no_plot:
            report.plot_demo(demo, ddir / "screening_demo.png")
        summary["synthetic_demo"] = {"dir": "demo", "label": "synthetic",
                                     "statistics": demo["statistics"]}

    (out / "summary.json").write_text(json.dumps(report.jsonable(summary), indent=2) + "\n")
