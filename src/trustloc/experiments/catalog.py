"""Registry of experiments by stable id.

Experiment modules live in :mod:`trustloc.experiments` and register their class with the
:func:`register` decorator; :func:`all_experiments` imports every module of the package once
(so adding an experiment is adding a file). The registry is the ``experiment`` kind of
:mod:`trustloc.plugins`: experiments of installed plug-ins (the ``trustloc.plugins`` entry
points) register the same way and are listed beside the built-ins.
"""

from __future__ import annotations

import importlib
import pkgutil
from pathlib import Path

from .. import plugins
from ..errors import ConfigError
from .base import Experiment

_LOADED = False
_SKIP = {"base", "catalog", "registry", "simulate"}  # (the last two: deprecated aliases)


def register(cls: type[Experiment]) -> type[Experiment]:
    """Class decorator adding an experiment to the registry
    (:func:`trustloc.plugins.register_experiment`)."""
    return plugins.register_experiment(cls)


def load_builtins() -> None:
    """Import every experiment module of this package once (each registers its class)."""
    global _LOADED
    if _LOADED:
        return
    here = str(Path(__file__).parent)
    for mod in pkgutil.iter_modules([here]):
        if mod.name in _SKIP or mod.name.startswith("_"):
            continue
        importlib.import_module(f"{__package__}.{mod.name}")
    _LOADED = True


def registered(exp_id: str) -> type[Experiment] | None:
    """The class registered under ``exp_id`` so far, without importing every module."""
    return plugins.registry("experiment").registered(exp_id)


def all_experiments(*, include_hidden: bool = False) -> dict[str, type[Experiment]]:
    """Return ``{id: class}`` for every registered experiment (plug-ins' included), in a
    stable order; those marked ``hidden`` (not the paper's: ``simulate``) only with
    ``include_hidden``."""
    load_builtins()
    reg = plugins.registry("experiment")
    exps = {n: reg.registered(n) for n in sorted(reg.names())}   # names() loads plug-ins
    return {n: c for n, c in exps.items()
            if include_hidden or not getattr(c, "hidden", False)}


def get(exp_id: str) -> Experiment:
    """Instantiate the experiment registered under ``exp_id``."""
    exps = all_experiments(include_hidden=True)
    if exp_id not in exps:
        raise ConfigError(
            f"The 'ID' argument must be one of {list(exps)}. Got {exp_id!r} instead."
            f"{plugins.failed_note()}")
    return exps[exp_id]()
