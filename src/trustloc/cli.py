"""Command line: ``trustloc list | run | reproduce | bench | trajectory info``.

Entry points import their machinery lazily, so ``trustloc --help`` is instant. Known errors
(bad options, bad files, bad input) print one line and exit with status 1, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

from ._version import __version__
from .commands._options import add_config_options, add_run_options  # noqa: F401
from .errors import ConfigError, TrustlocError


class _Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose usage errors are one line (argparse's exit status 2).

    (argparse's own ``error`` prints the whole usage as well.) Sub-command parsers are made
    of the same class.
    """

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


#: modules under trustloc/commands/ that add sub-commands (each defines ``register(sub)``;
#: keep their top-level imports light, so that ``trustloc --help`` stays instant)
COMMAND_MODULES: tuple[str, ...] = ("config", "report", "remoteid", "localize", "evaluate",
                                     "calibrate", "simulate", "plugins", "monitor")


#: library parameters the run options set, and the option a CLI user typed for each: the
#: library's errors name parameters, the CLI's name options (:func:`_cli_words`)
_OPTION_WORDS = (
    ("'seed' parameter of run_experiment", "'--seed' option"),
    ("'out' parameter of run_experiment", "'--out' option"),
    ("'config_files' and 'sets' parameters of run_experiment", "'--config'/'--set' options"),
    ("'workers' parameter of Executor", "'--workers' option"),
    ("'backend' parameter of Executor", "'--backend' option"),
    ("'scheduler' parameter of Executor", "'--scheduler' option"),
    ("backend='dask'", "'--backend dask'"),
    # an experiment id: 'run ID' or 'reproduce --only ID'
    ("The 'ID' argument must be one of", "An experiment id (ID, --only ID) must be one of"),
)

#: the same for one command only: ``trustloc trajectory info FILE --format ...`` sets
#: load_trajectory's parameters (elsewhere, e.g. localize's --truth-format, they differ)
_COMMAND_WORDS = {"trajectory": (
    ("'format' parameter of load_trajectory", "'--format' option"),
    ("'pos_cols' parameter of load_trajectory", "'--pos-cols' option"),
    ("'time_col' parameter of load_trajectory", "'--time-col' option"),
    ("'time_unit' parameter of load_trajectory", "'--time-unit' option"),
    ("'delimiter' parameter of load_trajectory", "'--delimiter' option"),
    ("'max_gap_s' parameter of Trajectory.describe", "'--max-gap' option"),
)}


def _cli_words(message: str, command: str | None = None) -> str:
    """A library error message with the run options' parameters named as CLI options."""
    for lib, opt in _OPTION_WORDS + _COMMAND_WORDS.get(command, ()):
        message = message.replace(lib, opt)
    return message


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="trustloc",
        description="Trustworthy cooperative localization of UAV swarms: reproduce the paper, "
                    "run experiments, benchmark, inspect trajectories.")

    parser.add_argument("--version", action="version", version=f"trustloc {__version__}")
    parser.add_argument("--debug", action="store_true",
                        help="print the traceback of an unexpected internal error")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    sub.add_parser("list", help="list the experiments and the paper labels they reproduce")

    p = sub.add_parser("run", help="run one experiment")
    p.add_argument("id", metavar="ID", help="experiment id (see 'trustloc list')")
    add_run_options(p)

    p = sub.add_parser("reproduce", help="run every experiment of the paper")
    p.add_argument("--only", nargs="+", metavar="ID", default=None,
                   help="restrict to these experiment ids")
    add_run_options(p)

    p = sub.add_parser("bench", help="speed benchmarks, each against a baseline in the same run")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.add_argument("--quick", action="store_true", help="smaller sizes (smoke test)")
    p.add_argument("--only", nargs="+", default=None, metavar="NAME",
                   help="run only these benchmarks")
    p.add_argument("--steps", type=int, default=None, metavar="N",
                   help="time steps of the soak benchmark (default 100000; --quick 2000)")
    p.add_argument("--threads", type=int, default=None, metavar="N",
                   help="threads of the all-cores rows (default TRUSTLOC_THREADS or every core)")

    p = sub.add_parser("trajectory", help="trajectory tools")
    tsub = p.add_subparsers(dest="tcommand", metavar="SUBCOMMAND")
    ti = tsub.add_parser("info", help="duration, rate, gaps, extent and speed of a flight file")
    ti.add_argument("file", metavar="FILE")
    ti.add_argument("--format", default="auto",
                    help="auto (default), tum, euroc, rostopic, csv")
    ti.add_argument("--time-col", default=None, help="time column (name or 0-based index)")
    ti.add_argument("--pos-cols", default=None,
                    help="three position columns, comma separated (names or indices)")
    ti.add_argument("--time-unit", default=None, choices=["s", "ms", "us", "ns"],
                    help="unit of the time column")
    ti.add_argument("--delimiter", default=None, help="column delimiter (default: sniffed)")
    ti.add_argument("--max-gap", type=float, default=None, metavar="S",
                    help="gaps longer than this (s) are reported (default: 5 sample periods)")
    ti.add_argument("--json", action="store_true", help="print JSON")
    ti.add_argument("--data", default=None, metavar="DIR",
                    help="data folder in which a relative FILE that is not found is looked "
                         "for (default: $TRUSTLOC_DATA, else the checkout's ../shared/data)")

    # further sub-commands live in their own modules (trustloc/commands/*.py); each module
    # has ``register(sub)``, which adds its parsers with ``set_defaults(func=handler)``
    import importlib

    for mod in COMMAND_MODULES:
        importlib.import_module(f"{__package__}.commands.{mod}").register(sub)
    return parser


def _cmd_list(args) -> int:
    from .experiments import all_experiments

    exps = all_experiments()
    width = max((len(k) for k in exps), default=2)
    for eid, cls in exps.items():
        print(f"{eid:<{width}}  {cls.paper_label:<34}  {cls.title}")
    return 0


def _print_summary(res) -> None:
    """A few key numbers beside the paper's and the verdicts (the run's claims.json)."""
    from .report.text import summary_lines

    print(f"[{res.exp_id}] {res.n_cells} cells ({res.n_resumed} resumed) in {res.wall_s:.1f} s "
          f"-> {res.out_dir}")
    for line in summary_lines(res.exp_id, res.summary, res.out_dir):
        print(f"  {line}")


def _cmd_run(args, ids) -> int:
    from .commands.config import effective_configs
    from .data import apply_data_options
    from .runner import Executor, run_experiment

    apply_data_options(args)   # --data / --require-data, inherited by the workers
    # every id and every override is checked before anything starts
    configs = effective_configs(ids, quick=args.quick, files=args.config_files,
                                sets=args.sets, strict=len(ids) == 1)
    t0 = time.perf_counter()
    timings: dict = {}
    with Executor(backend=args.backend, workers=args.workers, scheduler=args.scheduler) as ex:
        if args.scheduler is not None:   # a bad address is refused before --out is made
            ex.start()
        for eid in ids:
            res = run_experiment(eid, quick=args.quick, out=args.out, seed=args.seed,
                                 quiet=args.quiet, plot=not args.no_plot, executor=ex,
                                 config=configs[eid])
            _print_summary(res)
            timings[eid] = {"wall_s": round(res.wall_s, 3), "n_cells": res.n_cells,
                            "n_resumed": res.n_resumed}
    if len(ids) > 1 or args.command == "reproduce":
        from .report import write_index, write_report

        index = write_index(Path(args.out), ids)
        total = time.perf_counter() - t0
        report = write_report(Path(args.out), timings=timings, run_info={
            "command": " ".join(["trustloc", *sys.argv[1:]]), "backend": args.backend,
            "workers": (args.workers if args.workers is not None
                        else f"all cores ({os.cpu_count()})"),
            "total_wall_s": round(total, 3)})
        print(f"all {len(ids)} experiments done in {total:.1f} s; index: {index}; "
              f"report: {report}")
    return 0


def _cmd_reproduce(args) -> int:
    from .experiments import all_experiments

    if args.only:
        ids = list(dict.fromkeys(args.only))       # no repeats
    else:   # the package's own studies; a plug-in experiment runs when named with --only
        ids = [k for k, c in all_experiments().items()
               if c.__module__.startswith(f"{__package__}.")]
    return _cmd_run(args, ids)


def _cmd_bench(args) -> int:
    from .bench import main as bench_main

    return bench_main(as_json=args.json, quick=args.quick, only=args.only, steps=args.steps,
                      threads=args.threads)


def _cmd_trajectory(args) -> int:
    if args.tcommand != "info":

        raise ConfigError("usage: trustloc trajectory info FILE [options]")
    from .mobility.trajectories import load_trajectory

    pos_cols = args.pos_cols.split(",") if args.pos_cols else None
    from .data import resolve_input

    file = resolve_input(args.file, args.data)   # e.g. trajectories/<name>.csv
    traj = load_trajectory(file, format=args.format, time_col=args.time_col,
                           pos_cols=pos_cols, time_unit=args.time_unit,
                           delimiter=args.delimiter)
    info = traj.describe(max_gap_s=args.max_gap)
    if args.json:
        # strict JSON: speeds are NaN when every step is a gap; NaN is not JSON, null is
        info = {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for k, v in info.items()}
        print(json.dumps(info, indent=2, default=str, allow_nan=False))
    else:
        width = max(len(k) for k in info)
        for k, v in info.items():
            if isinstance(v, float):
                v = f"{v:.4g}"
            print(f"{k:<{width}}  {v}")
    return 0


def _dispatch(parser, args) -> int:
    if args.command == "list":
        return _cmd_list(args)
    if args.command == "run":
        return _cmd_run(args, [args.id])
    if args.command == "reproduce":
        return _cmd_reproduce(args)
    if args.command == "bench":
        return _cmd_bench(args)
    if args.command == "trajectory":
        return _cmd_trajectory(args)
    if getattr(args, "func", None) is not None:
        return int(args.func(args) or 0)
    parser.print_help()
    return 0


def _one_line(text: str) -> str:
    """``text`` on one line (a message that spans lines is joined with "; ")."""
    return "; ".join(s.strip() for s in str(text).splitlines() if s.strip())


def _quiet_broken_pipe() -> None:
    """After a closed pipe (``trustloc config show ... | head``): nothing more is written
    (Python would otherwise complain when it flushes stdout at exit)."""
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # pragma: no cover - stdout without a descriptor
        pass


#: the commands whose runs store finished cells and resume from them
_RESUMABLE = ("run", "reproduce", "simulate")


def main(argv: list[str] | None = None) -> int:
    """Console entry point; returns the exit status.

    The rule of every command: bad input (files, options, configuration) prints one line
    ``trustloc: error: ...`` and returns 1; a usage error (argparse) exits with status 2;
    an unexpected internal error prints one line that says so and points to ``--debug``,
    which prints its traceback instead. A closed pipe ends quietly.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv[:argv.index("--")] if "--" in argv else "--debug" in argv
    if debug:   # accepted anywhere on the line, not only before the command
        argv = [a for a in argv if a != "--debug"]
    parser = build_parser()
    args = parser.parse_args(argv)
    import warnings

    with warnings.catch_warnings():   # restored when main returns (main runs in tests too)
        if not debug:   # numeric warnings (overflow in a fit of absurd input) are not messages
            warnings.simplefilter("ignore", RuntimeWarning)
            warnings.showwarning = _one_line_warning
        return _main(parser, args, debug)


def _main(parser, args, debug: bool) -> int:

    try:
        return _dispatch(parser, args)
    except BrokenPipeError:   # the reader of our stdout went away: not an error of ours
        _quiet_broken_pipe()
        return 0
    except (TrustlocError, OSError) as exc:  # OSError: missing file, folder, permission, ...
        if debug:
            raise
        print(f"trustloc: error: "
              f"{_one_line(_cli_words(_os_words(exc), getattr(args, 'command', None)))}",
              file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        cmd = getattr(args, "command", None)
        what = ("finished cells are kept, rerun to resume" if cmd in _RESUMABLE else
                "the store keeps what was ingested" if cmd == "monitor" else
                "no output was written (outputs are all or nothing)")
        print(f"trustloc: interrupted; {what}", file=sys.stderr)
        return 130
    except MemoryError:
        if debug:
            raise
        print("trustloc: error: out of memory (the input or configuration asks for more "
              "memory than this machine has; rerun with --debug for the traceback)",
              file=sys.stderr)
        return 1
    except RecursionError:
        if debug:
            raise
        print("trustloc: error: input nested too deeply to process (rerun with --debug for "
              "the traceback)", file=sys.stderr)
        return 1
    except Exception as exc:  # a bug: one line here, the traceback with --debug
        if debug:
            raise
        import traceback

        where = traceback.extract_tb(exc.__traceback__)[-1]
        print(f"trustloc: internal error: {type(exc).__name__}: {_one_line(exc)[:300]} "
              f"(at {Path(where.filename).name}:{where.lineno}; this is a bug in trustloc: "
              f"rerun with --debug for the traceback and report it)", file=sys.stderr)
        return 1


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    """A warning as one stderr line (``trustloc: warning: ...``), without source lines."""
    print(f"trustloc: warning: {_one_line(message)}", file=sys.stderr if file is None
          else file)


def _os_words(exc: BaseException) -> str:
    """The message of an error; for an ``OSError`` the file it names and the reason."""
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror if exc.filename is None else f"{exc.filename}: {exc.strerror}"
    return str(exc)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
