"""Detectors by name: ``make_detector("tad", threshold=0.9)``.

Names: ``none``, ``tad``, ``tad_rp`` (this package's TAD and RP), and the baselines written
in :mod:`trustloc.detectors.doc` (``wdoc``, ``twdoc``), :mod:`trustloc.detectors.recursive`
(``recursive``) and :mod:`trustloc.detectors.robust` (``raim``, ``huber``, ``ransac``),
imported lazily by name: the class is the :class:`~trustloc.detectors.base.Detector` subclass
of that module whose ``name`` attribute matches. A missing module raises :class:`ConfigError`.

Any other name is a plug-in's: a detector registered with
:func:`trustloc.plugins.register_detector` (from code or from an installed package's
``trustloc.plugins`` entry point, loaded on the first lookup). ``make_detector(name,
**params)`` calls the registered class or factory with ``params``.
"""

from __future__ import annotations

import dataclasses
import importlib

from .. import plugins
from ..errors import ConfigError
from .base import Detector, NoDetector

#: detector name -> module that defines it
DETECTOR_MODULES = {
    "none": "base", "tad": "tad", "tad_rp": "rp",
    "wdoc": "doc", "twdoc": "doc", "recursive": "recursive",
    "raim": "robust", "huber": "robust", "ransac": "robust",
}


def detector_names() -> list[str]:
    """All names :func:`make_detector` knows (whether or not their module exists): the
    built-ins, then the plug-ins' registrations."""
    return list(DETECTOR_MODULES) + [n for n in plugins.registry("detector").names()
                                     if n not in DETECTOR_MODULES]


def available_detectors() -> list[str]:
    """The names whose module imports and defines them, plug-ins' registrations included."""
    out = []
    for n in detector_names():
        try:
            _find_class(n)
        except ConfigError:
            continue
        out.append(n)
    return out


def _find_class(name: str) -> type[Detector]:
    if name not in DETECTOR_MODULES:
        obj = plugins.registry("detector").get(name) if isinstance(name, str) else None
        if obj is None:
            raise ConfigError(f"The 'name' parameter of make_detector must be one of "
                              f"{detector_names()}. Got {name!r} instead."
                              f"{plugins.failed_note()}")
        return obj
    if name == "none":
        return NoDetector
    mod_name = f"{__package__}.{DETECTOR_MODULES[name]}"
    try:
        mod = importlib.import_module(mod_name)
    except ImportError as exc:
        raise ConfigError(f"Detector {name!r} needs module {mod_name}, which cannot be "
                          f"imported ({exc}).") from exc
    for obj in vars(mod).values():
        if isinstance(obj, type) and issubclass(obj, Detector) and \
                getattr(obj, "name", None) == name and obj.__module__ == mod.__name__:
            return obj
    raise ConfigError(f"Module {mod_name} defines no Detector subclass named {name!r}.")


def make_detector(name: str, **params) -> Detector:
    """Build the detector registered under ``name``.

    For ``tad``, ``params`` are :class:`~trustloc.detectors.tad.TADParams` fields; for
    ``tad_rp``, :class:`~trustloc.detectors.rp.RPParams` fields, TADParams fields (applied to
    its ``tad``) and ``cloud`` (a :class:`~trustloc.detectors.rp.ReputationCloud`). Other
    detectors receive ``params`` as keyword arguments of their constructor.
    """
    cls = _find_class(name)
    if name not in DETECTOR_MODULES:   # a plug-in's class or factory
        try:
            det = cls(**params)
        except TypeError as exc:
            raise ConfigError(f"Bad parameters for detector {name!r}: {exc}") from exc
        if not all(callable(getattr(det, a, None)) for a in ("init_state", "weights",
                                                              "update")):
            raise ConfigError(f"Detector {name!r} (registered by "
                              f"{plugins.registry('detector').entry(name).origin}) built a "
                              f"{type(det).__name__}, which lacks init_state/weights/update.")
        return det
    if name == "none":
        if params:
            raise ConfigError(f"Detector 'none' takes no parameters. Got {sorted(params)} "
                              f"instead.")
        return cls()
    if name == "tad":
        from .tad import TADParams

        return cls(_build(TADParams, params, name))
    if name == "tad_rp":
        from .rp import RPParams
        from .tad import TADParams

        cloud = params.pop("cloud", None)
        tad_fields = {f.name for f in dataclasses.fields(TADParams)}
        tad_kw = {k: params.pop(k) for k in list(params) if k in tad_fields}
        rp = _build(RPParams, dict(params, tad=_build(TADParams, tad_kw, name)), name)
        return cls(rp, cloud=cloud)
    try:
        return cls(**params)
    except TypeError as exc:
        raise ConfigError(f"Bad parameters for detector {name!r}: {exc}") from exc


def _build(dc, params: dict, name: str):
    fields = {f.name for f in dataclasses.fields(dc)}
    bad = sorted(set(params) - fields)
    if bad:
        raise ConfigError(f"Detector {name!r} has no parameter(s) {bad}; known: "
                          f"{sorted(fields)}.")
    return dc(**params)
