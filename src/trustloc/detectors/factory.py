"""Detectors by name: ``make_detector("tad", threshold=0.9)``.

Every detector, trustloc's own and a plug-in's, is an entry of the ``detector`` kind of
:mod:`trustloc.plugins`. The built-ins register where they are defined
(``@plugins.builtin("detector", params=..., doc=...)``): ``none`` (:mod:`.base`), ``tad``
(:mod:`.tad`), ``tad_rp`` (:mod:`.rp`), ``recursive`` (:mod:`.recursive`), ``wdoc`` and
``twdoc`` (:mod:`.doc`), ``raim``, ``huber`` and ``ransac`` (:mod:`.robust`); this
package imports them all. Each built-in is built from its parameter dataclass the same way
(:meth:`~trustloc.detectors.base.Detector.from_params`): the baselines *are* their
parameter dataclass, TAD takes :class:`~trustloc.detectors.tad.TADParams` and TAD + RP
:class:`~trustloc.detectors.rp.RPParams`.

Any other name is a plug-in's: a detector registered with
:func:`trustloc.plugins.register_detector` (from code or from an installed package's
``trustloc.plugins`` entry point, loaded on the first lookup). ``make_detector(name,
**params)`` calls the registered class or factory with ``params``.
"""

from __future__ import annotations

from .. import plugins
from ..errors import ConfigError
# imported in the paper's order (tab:performAD), which is the registry's: importing registers
from . import base, tad, rp, recursive, doc, robust  # noqa: F401
from .base import Detector

_REG = plugins.registry("detector")


def detector_names() -> list[str]:
    """All names :func:`make_detector` knows: the built-ins, then the plug-ins'."""
    return _REG.names()


def available_detectors() -> list[str]:
    """The names :func:`make_detector` can build (the same as :func:`detector_names`)."""
    return detector_names()


def _entry(name: str):
    e = _REG.entry(name)
    if e is None:
        raise ConfigError(f"The detector name must be one of {', '.join(detector_names())}. "
                          f"Got {name!r} instead.{plugins.failed_note()}")
    return e


def make_detector(name: str, **params) -> Detector:
    """Build the detector registered under ``name`` with the parameters ``params``.

    For a built-in, ``params`` are fields of its parameter dataclass (``tad``:
    :class:`~trustloc.detectors.tad.TADParams`; ``tad_rp``:
    :class:`~trustloc.detectors.rp.RPParams` fields, TADParams fields applied to its ``tad``
    and ``cloud``, a :class:`~trustloc.detectors.rp.ReputationCloud`; a baseline: its own
    fields). A plug-in's class or factory is called with ``params``.
    """
    e = _entry(name)
    if e.builtin:
        return e.obj.from_kwargs(**params)
    try:
        det = e.obj(**params)
    except TypeError as exc:
        raise ConfigError(f"Bad parameters for detector {name!r}: {exc}") from exc
    if not all(callable(getattr(det, a, None)) for a in ("init_state", "weights", "update")):
        raise ConfigError(f"Detector {name!r} (registered by {e.origin}) built a "
                          f"{type(det).__name__}, which lacks init_state/weights/update.")
    return det


def detector_tables() -> dict[str, tuple[type, str]]:
    """``{name: (parameter class, doc)}`` of the built-ins with a parameter table (the
    tables of :class:`trustloc.experiments.DetectorsConfig`), in the registry's order."""
    return {e.name: (e.obj.parameters(), e.options["doc"])
            for e in _REG.entries(builtin=True) if e.options.get("doc")}
