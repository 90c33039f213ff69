"""Deprecated alias of :mod:`trustloc.mobility.motion`.

Renamed in 0.3, so that no two modules share a name; removed in 0.4.
"""

import importlib as _importlib
import warnings as _warnings

_warnings.warn("trustloc.mobility.swarm is renamed trustloc.mobility.motion",
               DeprecationWarning, stacklevel=2)


def __getattr__(name):
    return getattr(_importlib.import_module("trustloc.mobility.motion"), name)
