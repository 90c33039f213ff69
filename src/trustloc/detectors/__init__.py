"""Anomaly detectors: TAD, reputation propagation, DOC baselines, robust baselines.

Build any of them by name with :func:`make_detector` (``"none"``, ``"tad"``, ``"tad_rp"``,
``"wdoc"``, ``"twdoc"``, ``"recursive"``, ``"raim"``, ``"huber"``, ``"ransac"``), or subclass
:class:`Detector` to bring your own: the simulations and :class:`trustloc.Localizer` accept
any object with its three methods.
"""

from .base import DetectionContext, Detector, NoDetector
from .factory import available_detectors, detector_names, make_detector

__all__ = ["DetectionContext", "Detector", "NoDetector", "available_detectors",
           "detector_names", "make_detector"]
