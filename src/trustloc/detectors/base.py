"""The one interface every anomaly detector implements.

A detector turns what a target receives into per-link weights for the estimator and, after
the estimate, into per-link anomaly flags. The tracking loop (``trustloc.Localizer`` and the
simulations, which call it) runs, per time step::

    w, dstate = det.weights(dstate, links, ctx)        # before estimating: (B, N) in [0, 1]
    est, tstate = tracker_step(tstate, links, reputation=w)
    flags, dstate = det.update(dstate, links, est.position_m, ctx)   # (B, N) bool

``ctx`` is a :class:`DetectionContext`: the per-link fitted error mean/spread (μ^f, σ^f) from
the error-model table and a callable ``estimate_with(weights)`` that runs the tracker's step
from the *current* state without committing it (the recursive approach localizes twice).

State is a plain dict of arrays passed in and returned, never hidden in the object, so one
detector instance serves any number of independent runs. Reputation-keeping detectors index
their tables by ``links.anchor_id`` (global anchor ids in ``range(n_ids)``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .. import plugins
from ..errors import ConfigError
from ..types import Links


@dataclass
class DetectionContext:
    """What a detector may use besides the links.

    Attributes
    ----------
    mu_f_m, sigma_f_m : (B, N) fitted per-link error mean and spread (error-model table).
    estimate_with : callable ``(weights (B, N)) -> Estimate`` running the tracker's step
        from the current state without committing it (may be None where not available).
    prev_position_m : (B, 3) previous estimate (NaN before the first step).
    """

    mu_f_m: np.ndarray
    sigma_f_m: np.ndarray
    estimate_with: Callable | None = None
    prev_position_m: np.ndarray | None = None


class Detector:
    """Base class: no detection (all weights 1, no flags).

    A built-in detector is built from its parameter dataclass by :meth:`from_params` (and
    from that dataclass's fields by :meth:`from_kwargs`); a subclass whose parameters live
    in another class sets :attr:`params_class` and overrides :meth:`from_params`.
    """

    name = "none"
    #: the kind of :mod:`trustloc.plugins` a subclass given as an entry point registers as
    plugin_kind = "detector"
    #: the parameter dataclass (None: no parameters; a Config baseline is its own)
    params_class = None

    @classmethod
    def parameters(cls):
        """The parameter dataclass: :attr:`params_class`, else the class itself when it is a
        dataclass (a baseline is its own parameter table), else None (no parameters)."""
        if cls.params_class is not None:
            return cls.params_class
        return cls if dataclasses.is_dataclass(cls) else None

    @classmethod
    def from_params(cls, params=None):
        """A fresh detector with ``params`` (an instance of :meth:`parameters`; None: its
        defaults). A baseline that is its own parameter dataclass returns a copy; a
        subclass with a separate :attr:`params_class` overrides this."""
        pc = cls.parameters()
        if pc is None:
            return cls()
        if pc is cls:
            return dataclasses.replace(params) if params is not None else cls()
        raise NotImplementedError(f"{cls.__name__} must override from_params")

    @classmethod
    def from_kwargs(cls, **params):
        """A fresh detector with its parameter dataclass built from ``params`` (its fields).

        Raises
        ------
        ConfigError
            A name that is not a field, or a detector without parameters given some.
        """
        pc = cls.parameters()
        if pc is None:
            if params:
                raise ConfigError(f"Detector {cls.name!r} takes no parameters. Got "
                                  f"{sorted(params)} instead.")
            return cls()
        return cls.from_params(build_params(pc, params, cls.name))

    def init_state(self, batch: int, n_ids: int) -> dict:
        """State for ``batch`` targets observing anchors with ids in ``range(n_ids)``."""
        return {}

    def weights(self, state: dict, links: Links, ctx: DetectionContext):
        """Weights in [0, 1] for the links of this step, shape (B, N); 0 excludes a link."""
        return np.where(links.mask, 1.0, 0.0), state

    def update(self, state: dict, links: Links, position_m: np.ndarray, ctx: DetectionContext):
        """Flags (B, N) of links judged anomalous at this step, and the new state."""
        return np.zeros(links.mask.shape, dtype=bool), state


def build_params(dc, params: dict, name: str):
    """``dc(**params)`` with the unknown names listed in one :class:`ConfigError`."""
    known = {f.name for f in dataclasses.fields(dc)}
    bad = sorted(set(params) - known)
    if bad:
        raise ConfigError(f"Detector {name!r} has no parameter(s) {bad}; known: "
                          f"{sorted(known)}.")
    return dc(**params)


@plugins.builtin("detector")
class NoDetector(Detector):
    """Explicit 'no anomaly detection' (the paper's "No AD" column)."""

    name = "none"
