"""Real-data pipeline: localize recorded logs, score tracks, calibrate path loss, replay attacks.

* :mod:`trustloc.real.pipeline` — :func:`localize_log` with :class:`LocalizeConfig`
  (epoch association policy, methods, height prior, range-jump gate);
* :mod:`trustloc.real.solvers` — known-height solvers and the per-range EKF;
* :mod:`trustloc.real.evaluate` — ``plain`` and ``hanyang`` scoring protocols;
* :mod:`trustloc.real.calibrate` — path-loss OLS fit with confidence intervals;
* :mod:`trustloc.real.replay` — falsified broadcast positions replayed into a real log.

See docs/real-data.md.
"""

from .pipeline import HEIGHT_METHODS, METHODS, LocalizeConfig, LocalizeResult, localize_log

__all__ = ["HEIGHT_METHODS", "METHODS", "LocalizeConfig", "LocalizeResult", "localize_log"]
