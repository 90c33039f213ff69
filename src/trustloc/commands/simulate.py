"""``trustloc simulate --config FILE.toml [--out DIR]``: a user's scenario as data.

The file follows the schema of :class:`trustloc.experiments.scenario.SimulationConfig`
(``trustloc config show simulate`` prints it, every key with its default and meaning),
including a ``[sweep]`` table. The run goes through :func:`trustloc.runner.run_experiment`
(the experiment ``simulate``): progress bar, resumable cell store, local workers or Dask.
Everything — the files, ``--set``, every sweep point, detector names, trajectory files — is
checked before ``DIR`` is created; a bad configuration is one line naming the key path, the
expected type or range and the value found, and exit status 1.
"""

from __future__ import annotations

import sys
from pathlib import Path

from ..config import with_overrides
from ..errors import ConfigError


def register(sub) -> None:
    from ._options import add_run_options

    p = sub.add_parser(
        "simulate", help="run a user scenario from a TOML file (with a [sweep] table)",
        description="Simulate a user scenario: a swarm (tab:setup2) or stalking "
                    "(tab:performTP) world, an attack, detectors, Monte-Carlo counts and a "
                    "[sweep] table of dotted key -> list of values (every combination is "
                    "one point). Writes results.csv, summary.json, figures and report.html. "
                    "'trustloc config show simulate' prints the full schema with defaults.")
    add_run_options(p)
    for a in p._actions:
        if a.dest == "out":
            a.help = "output folder itself (default: results/<stem of the last --config>)"
        elif a.dest == "config_files":
            a.help = ("the scenario (TOML, required; repeatable: merged in order, sweep "
                      "tables key by key)")
        elif a.dest == "quick":
            a.help = "at most 2 runs and 2 blocks (smoke test)"
    p.set_defaults(out=None, func=_cmd_simulate)


def _resolve_trajectories(cfg, files):
    """The configuration with a relative ``trajectory_path`` found (next to a config file,
    then by the data search) made absolute; every point's file checked. Returns it."""
    from ..data import find

    def locate(path: str):
        p = Path(path).expanduser()
        if p.is_file():
            return p.resolve()
        if not p.is_absolute():
            for f in files:
                q = Path(f).resolve().parent / p
                if q.is_file():
                    return q
            found = find(str(p))
            if found is not None and Path(found).is_file():
                return Path(found).resolve()
        return None

    key = "scenario" if cfg.kind == "swarm" else "stalking.base"
    path = cfg.world.trajectory_path
    if path is not None:
        p = locate(path)
        if p is None:
            raise ConfigError(f"config key '{key}.trajectory_path' must be a trajectory file "
                              f"(absolute, relative to the working folder or to the config "
                              f"file, or a data-folder path). Got {path!r} instead, which "
                              f"was not found.")
        cfg = with_overrides(cfg, sets={f"{key}.trajectory_path": str(p)})
    for i, (_sets, pt) in enumerate(cfg.points()):
        tp = pt.world.trajectory_path
        if tp is not None and locate(tp) is None:
            k = "scenario" if pt.kind == "swarm" else "stalking.base"
            raise ConfigError(f"config key 'sweep.{k}.trajectory_path' must give trajectory "
                              f"files: at sweep point {i}, {tp!r} was not found.")
    return cfg


def _motion_note(cfg) -> str | None:
    """A stderr note when a point asks for a recorded flight and none is found."""
    from ..data import require_data
    from ..sim.security import default_trajectory_path

    wants = any(p.world.target_motion == "trajectory" and p.world.trajectory_path is None
                for _, p in cfg.points())
    if not wants or default_trajectory_path() is not None:
        return None
    msg = ("the recorded EuRoC flight (euroc_flight) was not found by the data search; "
           "the target flies synthetic legs (pass --data DIR or set trajectory_path)")
    if require_data():
        raise ConfigError(f"--require-data: {msg}")
    return msg


def _fmt(v, se=None, unit="") -> str:
    if v is None:
        return "n/a"
    s = f"{v:.3f}"
    if se is not None:
        s += f" ± {se:.3f}"
    return s + unit


def _cmd_simulate(args) -> int:
    from ..runner import run_experiment

    cfg, note = _scenario(args)
    out_dir = (Path(args.out) if args.out is not None
               else Path("results") / Path(args.config_files[-1]).stem)
    _check_backend(args)
    if out_dir.exists() and not out_dir.is_dir():
        raise ConfigError(f"The '--out' option must be a folder. Got {str(out_dir)!r} "
                          f"instead, which is a file.")
    if note:
        print(f"trustloc: simulate: {note}", file=sys.stderr)
    from ..runner import Executor

    # the workers (or the Dask scheduler) are reached before DIR is made
    with Executor(backend=args.backend, workers=args.workers,
                  scheduler=args.scheduler) as ex:
        if args.scheduler is not None:
            ex.start()
        res = run_experiment("simulate", quick=args.quick, seed=args.seed, quiet=args.quiet,
                             plot=not args.no_plot, config=cfg, out_dir=out_dir, executor=ex)
    from ..report import write_output_page

    page = write_output_page(
        out_dir, title=f"trustloc simulate: {Path(args.config_files[-1]).stem}",
        description=f"{res.summary['n_points']} sweep point(s), "
                    f"{', '.join(res.summary['target_motion'])} target motion; "
                    f"standard errors: {res.summary['standard_errors']}.")
    print(f"[simulate] {res.n_cells} cells ({res.n_resumed} resumed) in {res.wall_s:.1f} s "
          f"-> {out_dir} (report: {page.name})")
    _print_points(res.summary)
    return 0


def _scenario(args):
    """The checked configuration and the motion note, before DIR exists (files, --set,
    sweep points, detectors, trajectories)."""
    from ..data import apply_data_options
    from ..experiments import get

    if not args.config_files:
        raise ConfigError("'trustloc simulate' needs '--config FILE.toml' (the scenario; "
                          "'trustloc config show simulate' prints the schema)")
    apply_data_options(args)
    cfg = get("simulate").config(quick=args.quick, files=args.config_files, sets=args.sets)
    cfg = _resolve_trajectories(cfg, args.config_files)
    return cfg, _motion_note(cfg)


def _check_backend(args) -> None:
    """--scheduler only with --backend dask, and dask installed for it (before DIR exists)."""

    if args.scheduler is not None and args.backend != "dask":
        raise ConfigError(f"The '--scheduler' option needs '--backend dask'. Got --backend "
                          f"{args.backend} instead.")
    if args.backend == "dask":
        try:
            import dask.distributed  # noqa: F401
        except ImportError:
            raise ConfigError("'--backend dask' needs dask.distributed: "
                              "pip install 'trustloc[dask]'") from None


def _print_points(summary: dict) -> None:
    """Per sweep point and detector: mean ± SE, median, p95 (and P_d / P_f)."""
    for p in summary["points"]:
        print(f"  {p['label']}")
        for d, s in p["detectors"].items():
            line = (f"    {d:<28} mean {_fmt(s['error_mean_m'], s['error_mean_m_se'], ' m')}"
                    f"  median {_fmt(s['error_median_m'])}  p95 {_fmt(s['error_p95_m'])} m")
            if "P_d" in s:
                line += f"  P_d {_fmt(s['P_d'])}  P_f {_fmt(s['P_f'])}"
            print(line)
