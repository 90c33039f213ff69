"""Model files: the one loader of a ranging model (``ranging.toml``).

``trustloc calibrate`` writes its fit as a ``[scenario.ranging]`` table (so that ``simulate
--config`` merges it into a scenario); users also write a ``[ranging]`` table or the keys at
the top level. :func:`load_ranging` reads all three, for ``localize --ranging`` and
``remoteid --ranging`` alike. :func:`load_anchor_biases` reads a calibration of per-anchor
range biases for ``localize --anchor-bias``.
"""

from __future__ import annotations

from ..config import from_dict, load_toml
from ..errors import ConfigError

__all__ = ["load_ranging", "load_anchor_biases"]


def load_ranging(path):
    """A :class:`~trustloc.models.ranging.RangingModel` from a TOML file: a
    ``[scenario.ranging]`` table (what ``calibrate`` writes), a ``[ranging]`` table or
    top-level keys. Errors name the file."""
    from ..models.ranging import RangingModel

    data = load_toml(path)
    if isinstance(data.get("scenario"), dict) and isinstance(data["scenario"].get("ranging"),
                                                             dict):
        data = data["scenario"]["ranging"]
    elif isinstance(data.get("ranging"), dict):
        data = data["ranging"]
    try:
        return from_dict(RangingModel, data)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def load_anchor_biases(path) -> dict:
    """Anchor id -> range bias (m) from a TOML file: an ``[anchor_bias_m]`` table or
    top-level keys, e.g. ``"3" = 0.19``. Values must be finite numbers."""
    import math


    data = load_toml(path)
    if isinstance(data.get("anchor_bias_m"), dict):
        data = data["anchor_bias_m"]
    out = {}
    for k, v in data.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ConfigError(f"{path}: the bias of anchor {k!r} must be a finite number of "
                              f"metres, got {v!r}")
        out[str(k)] = float(v)
    return out
