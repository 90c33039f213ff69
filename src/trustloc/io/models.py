"""Model files: the one loader of a ranging model (``ranging.toml``).

``trustloc calibrate`` writes its fit as a ``[scenario.ranging]`` table (so that ``simulate
--config`` merges it into a scenario); users also write a ``[ranging]`` table or the keys at
the top level. :func:`load_ranging` reads all three, for ``localize --ranging`` and
``remoteid --ranging`` alike.
"""

from __future__ import annotations

from ..errors import ConfigError

__all__ = ["load_ranging"]


def load_ranging(path):
    """A :class:`~trustloc.models.ranging.RangingModel` from a TOML file: a
    ``[scenario.ranging]`` table (what ``calibrate`` writes), a ``[ranging]`` table or
    top-level keys. Errors name the file."""
    from ..config import from_dict, load_toml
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
