"""Configuration pieces shared by several experiments' trees."""

from __future__ import annotations

from dataclasses import dataclass

from ..config import Config, param
from ..estimators import ADMMParams, GDParams, GNParams, LSParams, WLSParams


@dataclass(frozen=True)
class EstimatorsConfig(Config):
    """The parameters of every static estimator of Sec. V (one table per method)."""

    ls: LSParams = param(default_factory=LSParams, doc="linear least squares (Sec. V-A)")
    wls: WLSParams = param(default_factory=WLSParams, doc="weighted least squares (Sec. V-A)")
    l1: ADMMParams = param(default_factory=ADMMParams, doc="LN-1 by ADMM (Sec. V-A)")
    gd: GDParams = param(default_factory=GDParams, doc="gradient descent (Sec. V-B)")
    gn: GNParams = param(default_factory=GNParams, doc="Gauss–Newton / LM maximum likelihood")
