"""Optional dependencies of the real-data tools (the ``real`` extra), imported on demand."""

from __future__ import annotations

import importlib

from ..errors import ConfigError

_WHY = {
    "pyarrow": "Parquet logs",
    "rosbags": "ROS bags",
    "pymap3d": "geodetic anchor positions",
}


def require(module: str, what: str | None = None):
    """Import ``module`` or raise a one-line :class:`ConfigError` saying how to install it."""
    try:
        return importlib.import_module(module)
    except ImportError:
        top = module.split(".")[0]
        why = what or _WHY.get(top, "this feature")
        raise ConfigError(f"{why} need the optional package {top!r}, which is not installed: "
                          f"pip install 'trustloc[real]' (or pip install {top})") from None
