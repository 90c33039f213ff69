"""The experiment protocol: defaults + a grid, each cell run with its own seed.

An experiment is a class with a stable ``id``, the paper label it reproduces, a
configuration class, ``config_class`` (a :class:`trustloc.config.Config` tree holding
*every* setting the experiment depends on: scenario, models, estimator, detector, attack,
Monte-Carlo counts and every reading of an ambiguous passage) and four methods. The runner
(:mod:`trustloc.runner.sweep`) builds the effective configuration (defaults, then the
experiment's ``quick`` overrides when ``--quick``, then ``--config`` files, then ``--set``
overrides), calls :meth:`Experiment.cells` once, then :meth:`Experiment.run_cell` for each
cell — possibly in other processes or on a Dask cluster — then
:meth:`Experiment.summarize` and :meth:`Experiment.plot` on all rows.

Rules for implementers
----------------------
* Every setting lives in the configuration tree (``config_class``); ``grid`` names the keys whose
  values span the grid of cells. No module constant or class attribute is read by
  ``run_cell`` instead of the configuration.
* ``cells(config)`` returns JSON-serialisable dicts (the cell's coordinates in the grid and
  its repetition block) and uses no randomness.
* ``run_cell(cell, rng, config)`` uses only the ``rng`` it is given (never a global seed),
  returns a list of flat rows (dicts of str/int/float/bool) and is a pure function of
  (cell, rng, config).
* ``summarize(rows, config)`` returns the JSON-serialisable key numbers (``summary.json``).
* ``plot`` writes figures into ``out_dir`` and returns their paths (Agg backend).

The class attributes (``id``, ``paper_label``, ``title``, ``config_class``, ``grid``,
``quick``, ``data_needs``, ``hidden``) may be set in the class body or, once, as class
keywords: ``class MyStudy(Experiment, id="my-study", title=..., config_class=MyConfig)``.
The built-in experiments take ``paper_label``, ``title``, ``grid``, ``quick`` and
``data_needs`` from the catalogue ``catalog.toml`` of this package (one table per id:
:func:`catalog`), so that every figure/table of the paper and its quick settings read as
one table; what a class sets itself (body or keyword) wins over its catalogue entry.
"""

from __future__ import annotations

import functools
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any, ClassVar

from ..config import Config, resolve

Row = dict[str, Any]

#: the class attributes an experiment may also declare as class keywords
METADATA = ("id", "paper_label", "title", "config_class", "grid", "quick", "data_needs",
            "hidden")
#: ``data_needs`` of the studies driven by a recorded flight: the EuRoC flight when found
#: (:mod:`trustloc.data`), else synthetic target motion
EUROC_FLIGHT = ("euroc_flight",)
#: the metadata an entry of the catalogue (``catalog.toml``) may give
CATALOG_KEYS = ("paper_label", "title", "grid", "quick", "data_needs", "hidden")


def _tuples(value):
    """TOML arrays as tuples (as the classes declared them), inside tables too."""
    if isinstance(value, list):
        return tuple(_tuples(v) for v in value)
    if isinstance(value, dict):
        return {k: _tuples(v) for k, v in value.items()}
    return value


@functools.cache
def catalog() -> dict[str, dict[str, Any]]:
    """The catalogue of the built-in experiments, ``{id: {metadata name: value}}``.

    Read once from ``catalog.toml`` (package data of :mod:`trustloc.experiments`); arrays
    are tuples. An entry names only keys of :data:`CATALOG_KEYS`.
    """
    text = resources.files(__package__).joinpath("catalog.toml").read_text(encoding="utf-8")
    entries = {eid: _tuples(entry) for eid, entry in tomllib.loads(text).items()}
    for eid, entry in entries.items():
        unknown = sorted(set(entry) - set(CATALOG_KEYS))
        if unknown:
            raise TypeError(f"catalog.toml [{eid}]: unknown keys {unknown}; they must be "
                            f"among {list(CATALOG_KEYS)}.")
    return entries


def run_blocks(n: int, per_block: int) -> list[int]:
    """Sizes of the consecutive blocks of at most ``per_block`` that make up ``n`` runs."""
    return [min(per_block, n - s) for s in range(0, n, per_block)]


def block_cells(n_blocks: int, **axes) -> list[dict]:
    """One cell per combination of the ``axes`` values (the first axis slowest) and block.

    ``block_cells(2, p_a=(0.1, 0.2))`` is ``[{"p_a": 0.1, "block": 0}, {"p_a": 0.1,
    "block": 1}, {"p_a": 0.2, "block": 0}, {"p_a": 0.2, "block": 1}]``.
    """
    cells = [{}]
    for name, values in axes.items():
        cells = [{**c, name: v} for c in cells for v in values]
    return [{**c, "block": b} for c in cells for b in range(n_blocks)]


class Experiment:
    """Base class of every registered experiment."""

    #: the kind of :mod:`trustloc.plugins` a subclass given as an entry point registers as
    plugin_kind: ClassVar[str] = "experiment"
    #: stable identifier used by ``trustloc run ID``
    id: str = ""
    #: LaTeX label(s) of the paper figure/table reproduced, e.g. ``"fig:errorsp"``
    paper_label: str = ""
    #: one-line title
    title: str = ""
    #: the configuration class (a frozen ``Config`` dataclass tree); every experiment has
    #: one (the protocol ``cells(config)``, ``run_cell(cell, rng, config)``,
    #: ``summarize(rows, config)``)
    config_class: ClassVar[type[Config] | None] = None
    #: dotted keys of the configuration whose values span the grid of cells
    grid: ClassVar[tuple[str, ...]] = ()
    #: overrides (dotted key -> value) applied by ``--quick``: fewer repetitions
    quick: ClassVar[dict[str, Any]] = {}
    #: recorded data sets (names of :data:`trustloc.data.DATASETS`) the experiment uses when
    #: they are found; the runner reports a fall back (stderr, ``summary.json`` ``data``)
    #: and ``--require-data`` makes it an error
    data_needs: ClassVar[tuple[str, ...]] = ()
    #: not one of the paper's experiments (e.g. ``simulate``, the runner of a user's
    #: scenario): left out of ``trustloc list``, ``reproduce`` and the report, but
    #: ``trustloc run ID`` / ``config show ID`` and :func:`~trustloc.experiments.get` find it
    hidden: ClassVar[bool] = False

    def __init_subclass__(cls, **metadata):
        super().__init_subclass__()
        unknown = sorted(set(metadata) - set(METADATA))
        if unknown:
            raise TypeError(f"{cls.__name__}: unknown experiment class keywords {unknown}; "
                            f"they must be among {list(METADATA)}.")
        for name, value in metadata.items():
            setattr(cls, name, value)
        # a built-in experiment's catalogue entry, for what the class does not set itself
        if "id" in cls.__dict__ and cls.__module__.startswith(f"{__package__}."):
            for name, value in catalog().get(cls.id, {}).items():
                if name not in cls.__dict__:
                    setattr(cls, name, value)

    def default_config(self) -> Config:
        """The experiment's base configuration (the paper's settings)."""
        return type(self).config_class()

    def config(self, *, quick: bool = False, files=(), sets=None) -> Config:
        """The effective configuration: defaults, ``quick``, TOML ``files``, then ``sets``.

        Parameters
        ----------
        quick : bool
            Apply :attr:`quick` (fewer repetitions).
        files : sequence of path or dict
            TOML files (or already parsed tables), merged in order.
        sets : dict or sequence of str, optional
            Dotted-path overrides, as ``{"a.b": value}`` or ``["a.b=VALUE", ...]`` (VALUE a
            TOML literal).
        """
        return resolve(self.default_config(), quick=self.quick if quick else None,
                       files=files, sets=sets)

    def cells(self, config) -> list[dict]:
        """Return the grid of independent cells (grid point x repetition block)."""
        raise NotImplementedError

    def run_cell(self, cell: dict, rng, config) -> list[Row]:
        """Run one cell with its own ``numpy.random.Generator`` and return its rows."""
        raise NotImplementedError

    def summarize(self, rows: list[Row], config) -> dict:
        """Reduce all rows to the key numbers written to ``summary.json``."""
        raise NotImplementedError

    def plot(self, rows: list[Row], summary: dict, out_dir: Path) -> list[Path]:
        """Write the figure(s) as PNG into ``out_dir``; return their paths."""
        return []


class SecurityStudy(Experiment):
    """Base class of the studies of the security simulation (:mod:`trustloc.sim.security`),
    whose target follows the recorded EuRoC flight when it is found."""

    data_needs = EUROC_FLIGHT
