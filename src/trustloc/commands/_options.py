"""Argument declarations the command modules share.

Every command that reads input files and writes an output folder (``localize``,
``evaluate``, ``calibrate``, ``remoteid``) declares ``--out DIR`` and ``--data DIR`` together
and ``--no-plot`` and ``--quiet`` together, through these helpers, so that the options mean
the same everywhere.
"""

from __future__ import annotations

from ..errors import ConfigError


def add_out_data_options(p, out: str | None, *, help: str = "output folder") -> None:
    """``--out DIR`` (default ``out``; required where ``out`` is ``None``), then ``--data DIR``
    (:func:`trustloc.data.add_data_option`: where relative input names are looked for)."""
    from ..data import add_data_option

    if out is None:
        p.add_argument("--out", required=True, metavar="DIR", help=help)
    else:
        p.add_argument("--out", default=out, metavar="DIR", help=help)
    add_data_option(p)


def add_plot_quiet_options(p, *, plot: str = "skip the figures",
                           quiet: str = "print nothing but errors") -> None:
    """``--no-plot`` (help ``plot``) and ``--quiet`` (help ``quiet``)."""
    p.add_argument("--no-plot", action="store_true", help=plot)
    p.add_argument("--quiet", action="store_true", help=quiet)


def add_output_options(p, out: str, *, plot: str = "skip the figures") -> None:
    """The last options of a command that writes figures into an output folder:
    ``--out DIR`` (default ``out``), ``--data DIR``, ``--no-plot`` and ``--quiet``."""
    add_out_data_options(p, out)
    add_plot_quiet_options(p, plot=plot)


def add_run_options(p) -> None:
    """The options of ``run``, ``reproduce`` and ``simulate``: scale, output, seed, workers,
    backend, progress, figures, configuration and data."""
    p.add_argument("--quick", action="store_true",
                   help="same curves with fewer Monte-Carlo repetitions (seconds)")
    p.add_argument("--out", default="results", metavar="DIR",
                   help="output directory (default: ./results)")
    p.add_argument("--seed", type=int, default=0, help="root seed (default 0)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes (default: all cores)")
    p.add_argument("--backend", choices=["local", "dask"], default="local",
                   help="execution backend (default local processes)")
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="Dask scheduler address (default: start a local cluster)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--no-plot", action="store_true", help="skip the figures")
    add_config_options(p)
    from ..data import add_data_options

    add_data_options(p)


def add_config_options(p) -> None:
    """``--config FILE.toml`` (repeatable, merged in order) and ``--set KEY=VALUE``."""
    p.add_argument("--config", action="append", default=[], metavar="FILE.toml",
                   dest="config_files",
                   help="TOML configuration merged over the defaults (repeatable, in order)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="sets",
                   help="override one configuration key, VALUE a TOML literal "
                        "(e.g. --set scenario.ranging.log_base='\"10\"'); repeatable")


def check_finite_options(args, *names: str) -> None:
    """Refuse NaN/inf in float options (argparse's ``float`` accepts "nan" and "inf"):
    one :class:`~trustloc.errors.ConfigError` line naming the option."""
    import math


    for name in names:
        v = getattr(args, name.lstrip("-").replace("-", "_"), None)
        if v is not None and not math.isfinite(v):
            raise ConfigError(f"The '{name}' option must be a finite number. Got {v!r} "
                              f"instead.")
