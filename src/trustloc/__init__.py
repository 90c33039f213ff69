"""trustloc — trustworthy cooperative localization of UAV swarms.

A target UAV estimates its 3-D position from the positions its neighbours broadcast and
RSSI ranges to them, while some neighbours lie. See the README for a tour, and
``docs/reproduction.md`` for how each figure of Fang, Han & Schotten (IEEE TVT 2025) is
reproduced.
"""

from __future__ import annotations

import os as _os
import time as _time

# compiled kernels are cached once per machine, not once per checkout: numba reads
# NUMBA_CACHE_DIR when it is first imported, which trustloc does only after this line
# (set NUMBA_CACHE_DIR yourself to choose another folder)
_os.environ.setdefault("NUMBA_CACHE_DIR", _os.path.join(
    _os.environ.get("XDG_CACHE_HOME") or _os.path.join(_os.path.expanduser("~"), ".cache"),
    "trustloc", "numba"))

from ._version import __version__  # noqa: F401
from .errors import (
    ConfigError,
    GeometryError,
    InputError,
    StoreError,
    TrajectoryFormatError,
    TrustlocError,
)
from .types import Estimate, Links, Status

#: when this package was first imported: the modules of trustloc in memory were read from
#: disk after it (give or take the imports above), so a file unchanged since is what the
#: process runs (trustloc._numba_cache)
_IMPORTED_NS = _time.time_ns()

__all__ = ["__version__", "TrustlocError", "InputError", "GeometryError", "ConfigError",
           "TrajectoryFormatError", "StoreError", "Estimate", "Links", "Status", "estimate",
           "Localizer"]


def __getattr__(name):  # lazy: keep `import trustloc` light and numba-free
    if name == "estimate":
        from .estimators import estimate

        return estimate
    if name == "Localizer":
        from .localizer import Localizer

        return Localizer
    if name in ("bounds", "geometry", "models", "estimators", "mobility", "attacks",
                "detectors", "sim", "experiments", "runner"):
        import importlib

        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module 'trustloc' has no attribute {name!r}")
