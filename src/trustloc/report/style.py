"""Deprecated alias of :mod:`trustloc.style` (moved to the low layer in 0.3; removed in 0.4)."""

import warnings as _warnings

from .. import style as _target


def __getattr__(name):
    _warnings.warn("trustloc.style moved to trustloc.style", DeprecationWarning, stacklevel=2)
    return getattr(_target, name)
