"""Experiments reproducing the paper's figures and tables, one module each.

Each experiment's claims of the paper are declared beside it (``<module>_claims.py``) with
:func:`trustloc.experiments._claims.claim`; :func:`evaluate_claims` decides them on a run's
summary and per-run rows (``claims.json``).
"""

from ._claims import claims_of, comparisons, evaluate_claims, overall
from .base import Experiment
from .registry import all_experiments, get, register

__all__ = ["Experiment", "all_experiments", "get", "register", "claims_of", "comparisons",
           "evaluate_claims", "overall"]
