"""Experiments reproducing the paper's figures and tables, one module each.

Each experiment's claims of the paper are declared in ``claims.toml`` (one table per claim)
and their checks registered beside it (``<module>_claims.py``) with :func:`claim`, which a
plug-in calls with the metadata as keywords (machinery: :mod:`trustloc.experiments._claims`);
:func:`evaluate_claims` decides them on a run's summary and per-run rows (``claims.json``).
"""

from ._claims import (
    Comparison,
    Verdict,
    claim,
    claims_of,
    comparison_table,
    comparisons,
    evaluate_claims,
    overall,
)
from .base import Experiment
from .catalog import all_experiments, get, register

__all__ = ["Experiment", "all_experiments", "get", "register", "claim", "comparison_table",
           "Verdict", "Comparison", "claims_of", "comparisons", "evaluate_claims", "overall"]
