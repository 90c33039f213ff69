"""``trustloc monitor``: a live Remote ID receiver that screens what drones claim.

One source (``--replay FILE``, ``--demo`` or ``--iface IFACE``) is decoded, screened with
``trustloc remoteid``'s own code, stored in SQLite (``--db``) and served as an API and a map
page on ``http://127.0.0.1:8787/`` (:mod:`trustloc.monitor`).
"""

from __future__ import annotations

import argparse


def register(sub) -> None:
    p = sub.add_parser(
        "monitor", help="live Remote ID monitor: store, API and map page; screens the claims",
        description="Receive Open Drone ID broadcasts from a capture replay, a synthetic "
                    "demo swarm or a monitor-mode interface; screen every sender's claims "
                    "as they arrive; store them in SQLite and serve an API and a map page.")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--replay", metavar="FILE", help="replay a pcap or pcapng capture")
    src.add_argument("--demo", action="store_true", help="a SYNTHETIC swarm with a spoofer")
    src.add_argument("--iface", metavar="IFACE",
                     help="live capture with scapy on a monitor-mode interface (root)")
    p.add_argument("--speed", default="1", metavar="X",
                   help="replay pace: recorded rate × X (default 1; 0: as fast as possible)")
    p.add_argument("--db", default="monitor.sqlite", metavar="FILE",
                   help="the SQLite store (default monitor.sqlite in the current folder)")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8787, help="port (default 8787)")
    p.add_argument("--receiver", default=None, metavar="LAT,LON,ALT",
                   help="receiver position for the screening (WGS-84 deg, deg, m)")
    p.add_argument("--ranging", default=None, metavar="FILE",
                   help="path-loss model TOML (default: tab:pathpara read with log10)")
    p.set_defaults(func=_handler)


def _handler(args: argparse.Namespace) -> int:
    from ..monitor import sources
    from ..monitor.server import Monitor, run_monitor
    from ..remoteid.screen import load_ranging
    from .remoteid import parse_receiver

    receiver = parse_receiver(args.receiver) if args.receiver else None
    ranging = load_ranging(args.ranging) if args.ranging else None
    if args.replay:
        src = sources.ReplaySource(args.replay, speed=args.speed)
    elif args.demo:
        src = sources.DemoSource(speed=args.speed, ranging=ranging, receiver=receiver)
    else:
        src = sources.SniffSource(iface=args.iface)
    mon = Monitor(args.db, src, receiver=receiver, ranging=ranging)
    return run_monitor(mon, args.host, args.port)
