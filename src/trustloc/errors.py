"""One error hierarchy for the whole package.

Every error raised on purpose by trustloc derives from :class:`TrustlocError` and from the
builtin it refines, so ``except ValueError`` keeps working for callers that do not know us.
Messages follow one form: name the parameter, say what was expected, say what came.
"""

from __future__ import annotations


class TrustlocError(Exception):
    """Base class of every error trustloc raises on purpose."""


class InputError(TrustlocError, ValueError):
    """An argument has the wrong shape, type, range or contains NaN/inf."""


class GeometryError(InputError):
    """Anchors cannot determine a 3-D position (too few, collinear or coplanar)."""


class ConfigError(TrustlocError, ValueError):
    """A configuration value (experiment, CLI option, parameter set) is invalid."""


class TrajectoryFormatError(TrustlocError, ValueError):
    """A trajectory file cannot be parsed or violates the time-stamp rules."""


class MeasurementFormatError(TrustlocError, ValueError):
    """A measurement log or real-data file cannot be parsed (names file, line and problem)."""


class StoreError(TrustlocError, RuntimeError):
    """The result store under an output directory is unreadable or inconsistent."""


class OutputError(TrustlocError, RuntimeError):
    """A command's outputs could not be written (a full disk, no permission); nothing of the
    run was left behind (names the file)."""


class WorkerLostError(TrustlocError, RuntimeError):
    """A worker process (local or Dask) died while running cells; finished cells are kept."""


def bad_param(func: str, name: str, expected: str, got: object, cls: type = InputError):
    """Build an error in the package's message form.

    ``The 'name' parameter of func must be EXPECTED. Got GOT instead.``
    """
    return cls(f"The {name!r} parameter of {func} must be {expected}. Got {got!r} instead.")
