"""Configuration pieces shared by several experiments' trees."""

from __future__ import annotations

from dataclasses import dataclass, replace

from .. import plugins
from ..attacks import TAB_SETUP2, AttackConfig
from ..config import Config, param
from ..config.schema import document_fields

# the detector tables' classes, by name, for the resolution of DetectorsConfig's annotations
from ..detectors.doc import TWDOCDetector, WDOCDetector  # noqa: F401
from ..detectors.factory import detector_tables, make_detector
from ..detectors.recursive import RecursiveDetector  # noqa: F401
from ..detectors.robust import HuberDetector, RAIMDetector, RANSACDetector  # noqa: F401
from ..detectors.rp import RPParams  # noqa: F401
from ..detectors.tad import TADParams  # noqa: F401
from ..estimators import ADMMParams, GDParams, GNParams, LSParams, WLSParams
from ..models.position import PositionErrorModel
from ..models.ranging import RangingModel


@dataclass(frozen=True)
class RangingConfig(Config):
    """An experiment's RSSI ranging model (``eq:pathloss``, ``tab:pathpara``)."""

    ranging: RangingModel = param(default_factory=RangingModel,
                                  doc="RSSI path-loss model (eq:pathloss, tab:pathpara)")


@dataclass(frozen=True)
class LinkModelsConfig(RangingConfig):
    """The error models of a link: RSSI ranging and the broadcast position error."""

    position: PositionErrorModel = param(default_factory=PositionErrorModel,
                                         doc="broadcast position error (tab:setup1)")


@dataclass(frozen=True)
class EstimatorsConfig(Config):
    """The parameters of every static estimator of Sec. V (one table per method)."""

    ls: LSParams = param(default_factory=LSParams, doc="linear least squares (Sec. V-A)")
    wls: WLSParams = param(default_factory=WLSParams, doc="weighted least squares (Sec. V-A)")
    l1: ADMMParams = param(default_factory=ADMMParams, doc="LN-1 by ADMM (Sec. V-A)")
    gd: GDParams = param(default_factory=GDParams, doc="gradient descent (Sec. V-B)")
    gn: GNParams = param(default_factory=GNParams, doc="Gauss–Newton / LM maximum likelihood")


def _detector_tables(cls):
    """Declare one field per built-in detector with a parameter table
    (:func:`trustloc.detectors.factory.detector_tables`) on ``cls`` (before
    ``@dataclass``): ``name: Class = param(default_factory=Class, doc=doc)``."""
    annotations = dict(cls.__dict__.get("__annotations__", {}))
    for name, (ptype, doc) in detector_tables().items():
        annotations[name] = ptype.__name__      # as `from __future__ import annotations`
        setattr(cls, name, param(default_factory=ptype, doc=doc))
    cls.__annotations__ = annotations
    document_fields(cls)
    return cls


@dataclass(frozen=True)
@_detector_tables
class DetectorsConfig(Config):
    """The parameters of every detector an experiment can run, one table per detector
    (one field per built-in detector with a parameter table).

    The baselines are themselves parameter dataclasses (their fields are their
    parameters); TAD and TAD + RP take :class:`~trustloc.detectors.tad.TADParams` and
    :class:`~trustloc.detectors.rp.RPParams`. A detector registered by a plug-in runs with
    its own defaults.
    """

    def make(self, name: str):
        """A fresh detector ``name`` with this configuration's parameters (a plug-in's, or a
        built-in without a table, with its defaults)."""
        if name in self.__dataclass_fields__:
            return plugins.registry("detector").get(name).from_params(getattr(self, name))
        return make_detector(name)

    def factory(self, name: str):
        """A zero-argument factory of :meth:`make` (what the simulations take)."""
        return lambda: self.make(name)


@dataclass(frozen=True)
class AttackStudyConfig(Config):
    """What the attack-parameter studies share (``attack-effectiveness``,
    ``optimal-attack``): the strategy, the other attack parameters and the detectors."""

    strategy: str = param("random", choices=("random", "coordinated", "stalking"),
                          doc="attack strategy")
    attack: AttackConfig = param(TAB_SETUP2, doc="other attack parameters (tab:setup2)")
    detectors: DetectorsConfig = param(default_factory=DetectorsConfig,
                                       doc="detector parameters")


#: the stalking bias attack of ``tab:performTP`` with the ``tab:setup2`` parameters
STALKING_BIAS = replace(TAB_SETUP2, mode="bias", strategy="stalking")


@dataclass(frozen=True)
class StalkingAttackConfig(Config):
    """The attack of the stalking studies (``reputation-propagation``, ``rp-gain-map``)."""

    attack: AttackConfig = param(STALKING_BIAS,
                                 doc="the stalking bias attack (tab:setup2 parameters)")
