"""Where trustloc finds recorded data: one documented search.

Recorded flights, measurement logs and captures are looked for in **one** data folder,
the first of these that is set:

1. ``--data DIR`` on the command line (every command that reads data has it), or the
   ``data_dir=`` argument of the functions here;
2. the environment variable ``TRUSTLOC_DATA`` (a folder);
3. the checkout's shared data, ``<checkout>/../shared/data`` (a source checkout next to
   the project's ``shared/`` folder; an installed wheel has none).

Only that one folder is searched: setting ``--data`` or ``TRUSTLOC_DATA`` to a folder
without the file means "not found", never a silent fall back to another copy somewhere
else. Inside the folder a data set has a fixed relative path (:data:`DATASETS`).

Deprecated aliases: ``TRUSTLOC_TRAJECTORY`` (the EuRoC flight of the security scenario)
and ``TRUSTLOC_FLIGHT`` (the UZH-FPV flight of the tracking study) name one *file* each.
They are still honoured when ``--data`` is not given (before ``TRUSTLOC_DATA``), with a
:class:`DeprecationWarning`.

When a study cannot find its data it falls back to synthetic motion and says so: one line
on stderr, and the ``data`` entry of its ``summary.json`` (see
:func:`trustloc.runner.run_experiment`). ``--require-data`` (or ``TRUSTLOC_REQUIRE_DATA=1``)
turns that fall back into an error before any cell runs.

The command line passes ``--data`` and ``--require-data`` to worker processes through the
environment (:func:`configure`); a Dask cluster started elsewhere needs ``TRUSTLOC_DATA``
set in its workers' environment.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from pathlib import Path

from .errors import ConfigError

DATA_ENV = "TRUSTLOC_DATA"
REQUIRE_ENV = "TRUSTLOC_REQUIRE_DATA"

__all__ = ["DATA_ENV", "DATASETS", "REQUIRE_ENV", "DataNotFoundError", "Dataset", "Location",
           "add_data_option", "add_data_options", "apply_data_options", "check_needs",
           "checkout_data_dir", "configure", "data_folder", "find", "fingerprint", "locate",
           "require_data", "resolve_input"]


class DataNotFoundError(ConfigError):
    """A study needs recorded data that the data search did not find (``--require-data``)."""


@dataclass(frozen=True)
class Dataset:
    """A data set the studies use.

    Attributes
    ----------
    name : str
        Key in :data:`DATASETS`.
    relpath : str
        Path inside the data folder.
    alias_env : str or None
        Deprecated environment variable that names the file directly.
    fallback : str
        What a study does without it (written to stderr and ``summary.json``).
    """

    name: str
    relpath: str
    alias_env: str | None
    fallback: str


#: the data sets looked up by name
DATASETS: dict[str, Dataset] = {
    "euroc_flight": Dataset(
        "euroc_flight", "trajectories/euroc_V1_02_medium_gt_200hz.csv", "TRUSTLOC_TRAJECTORY",
        "synthetic target motion (constant-speed legs) instead of the EuRoC V1_02 flight"),
    "uzhfpv_flight": Dataset(
        "uzhfpv_flight", "trajectories/uzhfpv_indoor_forward_7_snapdragon_gt_10hz.csv",
        "TRUSTLOC_FLIGHT",
        "synthetic target motion only (the real-flight driver of the study is skipped)"),
}


@dataclass(frozen=True)
class Location:
    """Outcome of :func:`locate`.

    Attributes
    ----------
    path : Path or None
        The file (or folder) found, None if absent.
    source : str
        Which step of the search gave the folder: ``"--data"``, ``"TRUSTLOC_DATA"``, the
        alias variable's name, ``"checkout"`` or ``"none"``.
    searched : str
        The place looked at (for messages).
    """

    path: Path | None
    source: str
    searched: str

    @property
    def found(self) -> bool:
        return self.path is not None


def checkout_data_dir() -> Path | None:
    """``<checkout>/../shared/data`` of a source checkout, or None.

    The checkout is recognised by its ``pyproject.toml`` two levels above this package
    (``<checkout>/src/trustloc``).
    """
    here = Path(__file__).resolve()
    checkout = here.parents[2] if len(here.parents) > 2 else None
    if checkout is None or not (checkout / "pyproject.toml").is_file():
        return None
    cand = checkout.parent / "shared" / "data"
    return cand if cand.is_dir() else None


def _as_dir(value: str | os.PathLike, what: str) -> Path:
    p = Path(value).expanduser()
    if not p.is_dir():
        raise ConfigError(f"The {what} must be an existing folder. Got {str(value)!r} "
                          f"instead ({'a file' if p.exists() else 'no such folder'}).")
    return p


def data_folder(data_dir: str | os.PathLike | None = None) -> tuple[Path | None, str]:
    """The one data folder of the search and where it came from.

    Parameters
    ----------
    data_dir : path, optional
        An explicit folder (``--data``); wins over everything else.

    Returns
    -------
    folder : Path or None
    source : {"--data", "TRUSTLOC_DATA", "checkout", "none"}

    Raises
    ------
    ConfigError
        ``data_dir`` or ``$TRUSTLOC_DATA`` is set but is not an existing folder.
    """
    if data_dir is not None:
        return _as_dir(data_dir, "'--data' option"), "--data"
    env = os.environ.get(DATA_ENV)
    if env:
        return _as_dir(env, f"{DATA_ENV} environment variable"), DATA_ENV
    co = checkout_data_dir()
    return (co, "checkout") if co is not None else (None, "none")


def locate(what: str, *, data_dir: str | os.PathLike | None = None) -> Location:
    """Find a data set (a name of :data:`DATASETS`) or a relative path in the data folder.

    Parameters
    ----------
    what : str
        ``"euroc_flight"``, ``"uzhfpv_flight"`` or a path relative to the data folder
        (e.g. ``"measurements/uwb-hanyang"``).
    data_dir : path, optional
        Explicit data folder (``--data``).

    Returns
    -------
    Location
    """
    ds = DATASETS.get(what)
    rel = ds.relpath if ds is not None else what
    if data_dir is None and ds is not None and ds.alias_env and os.environ.get(ds.alias_env):
        alias = os.environ[ds.alias_env]
        warnings.warn(f"{ds.alias_env} is deprecated; put the file at <DIR>/{ds.relpath} and "
                      f"use --data DIR or {DATA_ENV}=DIR", DeprecationWarning, stacklevel=2)
        p = Path(alias).expanduser()
        return Location(p if p.exists() else None, ds.alias_env, str(p))
    folder, source = data_folder(data_dir)
    if folder is None:
        return Location(None, "none", f"no data folder (--data, {DATA_ENV} unset and no "
                                      f"checkout shared/data)")
    p = folder / rel
    return Location(p if p.exists() else None, source, str(p))


def find(what: str, *, data_dir: str | os.PathLike | None = None) -> Path | None:
    """The path of a data set or relative path (see :func:`locate`), or None."""
    return locate(what, data_dir=data_dir).path


def require_data() -> bool:
    """True when ``TRUSTLOC_REQUIRE_DATA`` is set to a true value (``--require-data``)."""
    return os.environ.get(REQUIRE_ENV, "").strip().lower() in ("1", "true", "yes", "on")


def configure(data: str | os.PathLike | None = None, require: bool | None = None) -> None:
    """Apply ``--data`` / ``--require-data`` to this process and the workers it starts.

    Sets ``TRUSTLOC_DATA`` (to the absolute folder) and ``TRUSTLOC_REQUIRE_DATA``, which
    worker processes inherit.

    Raises
    ------
    ConfigError
        ``data`` is not an existing folder.
    """
    if data is not None:
        os.environ[DATA_ENV] = str(_as_dir(data, "'--data' option").resolve())
    if require is not None:
        if require:
            os.environ[REQUIRE_ENV] = "1"
        else:
            os.environ.pop(REQUIRE_ENV, None)


def add_data_option(p) -> None:
    """Add ``--data DIR`` to an argparse parser of a command that reads input files."""
    p.add_argument("--data", default=None, metavar="DIR",
                   help=f"data folder in which relative input names that do not exist are "
                        f"looked for (default: ${DATA_ENV}, else the checkout's "
                        "../shared/data)")


def resolve_input(path: str | os.PathLike, data_dir: str | os.PathLike | None = None) -> Path:
    """An input named on the command line: as given if it exists (or is absolute), else
    the same relative path inside the data folder if it is there, else as given (so that
    the reader reports the missing file under the name the user typed).

    Raises
    ------
    ConfigError
        ``data_dir`` (or ``$TRUSTLOC_DATA``) is set and is not an existing folder.
    """
    p = Path(path)
    if p.exists() or p.is_absolute():
        return p
    found = find(str(p), data_dir=data_dir)
    return found if found is not None else p


def add_data_options(p) -> None:
    """Add ``--data DIR`` and ``--require-data`` to an argparse parser."""
    p.add_argument("--data", default=None, metavar="DIR",
                   help=f"data folder (default: ${DATA_ENV}, else the checkout's "
                        "../shared/data)")
    p.add_argument("--require-data", action="store_true",
                   help="fail instead of falling back to synthetic motion when recorded data "
                        "are missing")


def apply_data_options(args) -> None:
    """:func:`configure` from parsed ``--data`` / ``--require-data`` (if the parser has them)."""
    data = getattr(args, "data", None)
    req = getattr(args, "require_data", False)
    if data is not None or req:
        configure(data, True if req else None)


def check_needs(names, exp_id: str = "") -> dict:
    """Resolve the data sets a study needs; the ``data`` entry of its ``summary.json``.

    Parameters
    ----------
    names : iterable of str
        Names of :data:`DATASETS`.
    exp_id : str
        For messages.

    Returns
    -------
    dict
        ``{name: {"found": bool, "path": str or None, "source": str, "searched": str,
        "fallback": str or None}}``; ``fallback`` says what the study does instead.

    Raises
    ------
    DataNotFoundError
        A data set is missing and :func:`require_data` is true.
    """
    out = {}
    for name in names:
        ds = DATASETS[name]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            loc = locate(name)
        if not loc.found and require_data():
            raise DataNotFoundError(f"{exp_id or 'the study'} needs {name} ({ds.relpath}) and "
                                    f"--require-data is set; not found at {loc.searched}")
        out[name] = {"found": loc.found, "path": str(loc.path) if loc.found else None,
                     "source": loc.source, "searched": loc.searched,
                     "fallback": None if loc.found else ds.fallback}
    return out


def fingerprint(report: dict) -> str:
    """16 hex digits identifying the data a :func:`check_needs` report found.

    Hashes each data set's name with the sha256 of its file content (or ``None`` when it
    was not found), so that the same bytes anywhere give the same fingerprint.
    """
    import hashlib
    import json

    parts = {}
    for name, d in sorted(report.items()):
        digest = None
        if d["found"] and Path(d["path"]).is_file():
            h = hashlib.sha256()
            with open(d["path"], "rb") as fh:
                for chunk in iter(lambda: fh.read(1 << 20), b""):
                    h.update(chunk)
            digest = h.hexdigest()
        parts[name] = digest
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()[:16]
