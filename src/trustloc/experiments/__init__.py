"""Experiments reproducing the paper's figures and tables, one module each."""

from .base import Experiment
from .catalog import all_experiments, get, register

__all__ = ["Experiment", "all_experiments", "get", "register"]
