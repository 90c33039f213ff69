"""Deprecated alias of :mod:`trustloc.paper` (moved to the low layer in 0.3; removed in 0.4)."""

import warnings as _warnings

from .. import paper as _target


def __getattr__(name):
    _warnings.warn("trustloc.paper moved to trustloc.paper", DeprecationWarning, stacklevel=2)
    return getattr(_target, name)
