"""Real-data pipeline: localize recorded logs, score tracks, calibrate path loss, replay attacks.

The API of the commands (:mod:`trustloc.real.api`):

* :func:`localize` — ``trustloc localize`` as a function (the format's defaults, truth read
  before the solve, the fair baselines on the same epochs); a :class:`LocalizeRun`;
* :func:`evaluate` — ``trustloc evaluate`` (protocols, alignment, APE/RPE); an
  :class:`Evaluation`.

Modules:

* :mod:`trustloc.real.pipeline` — :func:`localize_log` with :class:`LocalizeConfig`
  (epoch association policy, methods, height prior, range-jump gate);
* :mod:`trustloc.real.tracker` — the per-range tracker for asynchronous ranging;
* :mod:`trustloc.real.baselines` — the dataset authors' LS node and a windowed LM;
* :mod:`trustloc.real.solvers` — known-height solvers;
* :mod:`trustloc.real.evaluate` — ``plain`` and ``hanyang`` scoring protocols, APE/RPE (the
  module; ``trustloc.real.evaluate`` the attribute is the function);
* :mod:`trustloc.real.asynclog` — asynchronous ranging logs simulated along real flights;
* :mod:`trustloc.real.calibrate` — path-loss OLS fit with confidence intervals;
* :mod:`trustloc.real.replay` — falsified broadcast positions replayed into a real log.

See docs/real-data.md.
"""

from .api import Evaluation, LocalizeRun, NoFixWarning, evaluate, localize
from .pipeline import HEIGHT_METHODS, METHODS, LocalizeConfig, LocalizeResult, localize_log

__all__ = ["HEIGHT_METHODS", "METHODS", "LocalizeConfig", "LocalizeResult", "localize_log",
           "localize", "evaluate", "LocalizeRun", "Evaluation", "NoFixWarning"]
