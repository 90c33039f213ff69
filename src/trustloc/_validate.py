"""Up-front argument checks shared by every public function."""

from __future__ import annotations

import numpy as np

from .errors import InputError, bad_param


def _describe(a: np.ndarray) -> str:
    return f"an array of shape {a.shape}"


def as_float_array(x, func: str, name: str, *, ndim_min: int = 0, last: int | None = None,
                   finite: bool = True, nonneg: bool = False, allow_none: bool = False):
    """Convert ``x`` to a float64 array and check it.

    Parameters
    ----------
    last : int, optional
        Required size of the last axis (3 for positions).
    finite : bool
        Reject NaN and inf.
    nonneg : bool
        Reject negative values.
    """
    if x is None:
        if allow_none:
            return None
        raise bad_param(func, name, "an array", None)
    dt = getattr(x, "dtype", None)
    if dt is not None and getattr(dt, "kind", "") == "c":
        # np.asarray(..., float64) would drop the imaginary part with only a warning
        raise bad_param(func, name, "a real numeric array", f"values of dtype {dt}")
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        raise bad_param(func, name, "a numeric array", type(x).__name__) from None
    if a.ndim < ndim_min:
        raise bad_param(func, name, f"an array with at least {ndim_min} dimensions",
                        _describe(a))
    if last is not None and (a.ndim == 0 or a.shape[-1] != last):
        raise bad_param(func, name, f"an array whose last axis has size {last}", _describe(a))
    if finite and not np.all(np.isfinite(a)):
        n_bad = int(np.size(a) - np.count_nonzero(np.isfinite(a)))
        raise InputError(f"The {name!r} parameter of {func} must be finite. "
                         f"Got {n_bad} NaN/inf value(s) instead.")
    if nonneg and np.any(a < 0):
        raise InputError(f"The {name!r} parameter of {func} must be non-negative. "
                         f"Got minimum {float(np.min(a))!r} instead.")
    return a


def as_mask(mask, shape: tuple[int, ...], func: str, name: str = "mask") -> np.ndarray:
    """Return a boolean mask of ``shape`` (all True when ``mask`` is None)."""
    if mask is None:
        return np.ones(shape, dtype=bool)
    m = np.asarray(mask)
    if m.dtype != bool:
        if not np.all(np.isin(m, (0, 1))):
            raise bad_param(func, name, "a boolean array", f"values of dtype {m.dtype}")
        m = m.astype(bool)
    try:
        return np.broadcast_to(m, shape)
    except ValueError:
        raise bad_param(func, name, f"an array broadcastable to {shape}", _describe(m)) from None


def check_positive(value, func: str, name: str, *, strict: bool = True, integer: bool = False,
                   cls: type = InputError):
    """Check a scalar parameter is (strictly) positive, optionally an integer.

    ``cls`` is the error raised (``ConfigError`` for configuration objects).
    """
    ok_type = isinstance(value, (int, np.integer)) if integer else isinstance(
        value, (int, float, np.integer, np.floating))
    if isinstance(value, bool) or not ok_type:
        kind = "an integer" if integer else "a number"
        raise bad_param(func, name, kind, value, cls)
    if not np.isfinite(value) or (value <= 0 if strict else value < 0):
        raise bad_param(func, name, "> 0" if strict else ">= 0", value, cls)
    return value


def check_in_range(value, lo: float, hi: float, func: str, name: str, *,
                   lo_open: bool = False, hi_open: bool = False, cls: type = InputError) -> float:
    """Check ``lo <= value <= hi`` (with optional open ends)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise bad_param(func, name, "a number", value, cls)
    lo_ok = value > lo if lo_open else value >= lo
    hi_ok = value < hi if hi_open else value <= hi
    if not (np.isfinite(value) and lo_ok and hi_ok):
        left = "(" if lo_open else "["
        right = ")" if hi_open else "]"
        raise bad_param(func, name, f"in {left}{lo}, {hi}{right}", value, cls)
    return float(value)


def check_choice(value, choices, func: str, name: str, cls: type = InputError):
    """Check ``value`` is one of ``choices``."""
    if value not in choices:
        raise bad_param(func, name, f"one of {sorted(choices)}", value, cls)
    return value


def check_type(value, cls, func: str, name: str, what: str | None = None):
    """Check ``value`` is an instance of ``cls`` (a class or a tuple of classes).

    The error names the parameter, ``what`` was expected (default "a <class name>") and the
    type that came.
    """
    if not isinstance(value, cls):
        if what is None:
            what = " or ".join(_class_name(c) for c in (cls if isinstance(cls, tuple)
                                                        else (cls,)))
        raise bad_param(func, name, what, type(value).__name__)
    return value


def _class_name(cls) -> str:
    """"a Name" for a trustloc or builtin class, "a pkg.mod.Name" (public path) otherwise."""
    # the public module path: numpy.random._generator -> numpy.random
    mod = ".".join(m for m in getattr(cls, "__module__", "").split(".")
                   if not m.startswith("_"))
    own = mod.startswith("trustloc") or mod in ("builtins", "")
    return f"a {cls.__qualname__}" if own else f"a {mod}.{cls.__qualname__}"


def machine_memory_bytes() -> int:
    """Physical memory of this machine (bytes), the smaller of RAM and an address-space
    limit (``RLIMIT_AS``) where one is set; 0 when it cannot be told."""
    import os

    total = 0
    try:
        total = int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        pass
    try:
        import resource

        soft, _ = resource.getrlimit(resource.RLIMIT_AS)
        if soft not in (resource.RLIM_INFINITY, -1) and soft > 0:
            total = min(total, int(soft)) if total else int(soft)
    except (ImportError, ValueError, OSError):  # pragma: no cover - not POSIX
        pass
    return total


def _gib(n: float) -> str:
    for unit, k in (("TiB", 2 ** 40), ("GiB", 2 ** 30), ("MiB", 2 ** 20)):
        if n >= k:
            return f"{n / k:.3g} {unit}"
    return f"{n / 1024:.3g} KiB"


def require_memory(n_bytes: float, what: str, cls: type = InputError) -> None:
    """Refuse up front a run whose estimated memory ``n_bytes`` exceeds the machine's.

    ``what`` says what asks for it (e.g. "localize: 2.3e11 epochs of 0.1 s over 23 s").
    Raises ``cls`` (one line with the estimate) instead of a ``MemoryError`` later.
    """
    import math

    have = machine_memory_bytes()
    if not math.isfinite(n_bytes) or (have and n_bytes > have):
        need = "more than can be counted" if not math.isfinite(n_bytes) else _gib(n_bytes)
        raise cls(f"{what} needs about {need} of memory; this machine has "
                  f"{_gib(have) if have else 'less'}. Refused before starting.")
