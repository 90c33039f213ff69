"""Deprecated alias of :mod:`trustloc.detectors.factory`.

Renamed in 0.3, so that no two modules share a name; removed in 0.4.
"""

import importlib as _importlib
import warnings as _warnings

_warnings.warn("trustloc.detectors.registry is renamed trustloc.detectors.factory",
               DeprecationWarning, stacklevel=2)


def __getattr__(name):
    return getattr(_importlib.import_module("trustloc.detectors.factory"), name)
