"""All cores in one call: a batch split into slices run by compiled kernels on threads.

Every batched kernel of the package treats its trials (rows of the leading axis)
independently, so a batch can be cut into contiguous slices, each slice handed to the same
compiled kernel on its own thread (the kernels are compiled with ``nogil=True`` and release
the interpreter lock), and the outputs — written in place into views of the caller's
arrays — are bit-identical to one call on the whole batch: the same arithmetic on the same
trial, in the same order, whatever the number of threads (``tests/test_threads.py``).

How many threads
----------------
``threads=None`` (every public function that takes it) reads the environment variable
``TRUSTLOC_THREADS``; when it is unset, every core the process may run on
(``os.sched_getaffinity``). ``threads=1`` is one thread (the calling one). Small batches
stay on one thread whatever is asked: a slice must hold at least ``min_work`` units (trials
x anchor slots) — below that, starting threads costs more than it saves.
"""

from __future__ import annotations

import math
import os
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from .errors import ConfigError, bad_param

__all__ = ["ENV_VAR", "available_cores", "resolve_threads", "split", "run_sliced",
           "run_rows"]

#: environment variable read when ``threads=None``
ENV_VAR = "TRUSTLOC_THREADS"

#: default smallest slice, in work units (trials x anchor slots). Handing a slice to a
#: pool thread and joining it costs about 90 us here (2 cores under load); a slice of
#: 32,768 units is ~2 ms of GN kernel time (20 anchors) and ~0.2 ms of LS, so a split pays
#: for GN and the iterative methods from a few thousand trials on (docs/performance.md)
MIN_WORK = 32_768

#: slice boundaries are multiples of this (the LS kernel works in blocks of 32 trials)
ALIGN = 32

_pool: ThreadPoolExecutor | None = None
_pool_size = 0
_pool_lock = threading.Lock()


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity; ``os.cpu_count()`` elsewhere)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def resolve_threads(threads, func: str) -> int:
    """The number of threads a call of ``func`` uses (see the module docstring).

    Parameters
    ----------
    threads : int or None
        Positive integer, or None for ``TRUSTLOC_THREADS`` / every available core.
    func : str
        Name of the public function, for the error message.

    Returns
    -------
    int
        At least 1.

    Raises
    ------
    InputError
        ``threads`` is not a positive integer or None.
    ConfigError
        ``TRUSTLOC_THREADS`` is set to something other than a positive integer.
    """
    if threads is None:
        env = os.environ.get(ENV_VAR, "").strip()
        if not env:
            return available_cores()
        try:
            n = int(env)
        except ValueError:
            n = 0
        if n < 1:
            raise ConfigError(f"The {ENV_VAR} environment variable must be a positive "
                              f"integer (number of threads). Got {env!r} instead.")
        return n
    if isinstance(threads, (bool, np.bool_)) or not isinstance(threads, (int, np.integer)) \
            or threads < 1:
        raise bad_param(func, "threads", "a positive integer or None", threads)
    return int(threads)


def split(n_rows: int, n_threads: int, work_per_row: int = 1,
          min_work: int | None = None) -> list[tuple[int, int]]:
    """Contiguous slices ``[(lo, hi), ...]`` of ``range(n_rows)``, one per thread used.

    As many slices as ``n_threads`` allows with at least ``min_work`` units each
    (``work_per_row`` units per row; ``min_work`` default :data:`MIN_WORK`), of near-equal
    size, boundaries multiples of :data:`ALIGN` (except the end). One slice
    ``[(0, n_rows)]`` for a small batch.
    """
    min_work = MIN_WORK if min_work is None else min_work
    if n_rows <= 0:
        return [(0, max(n_rows, 0))]
    total = n_rows * max(int(work_per_row), 1)
    k = max(1, min(int(n_threads), total // max(int(min_work), 1), math.ceil(n_rows / ALIGN)))
    if k == 1:
        return [(0, n_rows)]
    step = math.ceil(n_rows / k / ALIGN) * ALIGN
    bounds = list(range(0, n_rows, step)) + [n_rows]
    return list(zip(bounds[:-1], bounds[1:]))


def _executor(n: int) -> ThreadPoolExecutor:
    """A process-wide pool with at least ``n`` worker threads (grown on demand)."""
    global _pool, _pool_size
    with _pool_lock:
        if _pool is None or _pool_size < n:
            old = _pool
            _pool = ThreadPoolExecutor(max_workers=n, thread_name_prefix="trustloc")
            _pool_size = n
            if old is not None:
                old.shutdown(wait=False)
        return _pool


def run_sliced(kernel, args: tuple, n_rows: int, threads, func: str, *,
               work_per_row: int = 1, min_work: int | None = None,
               parallel: bool = True) -> int:
    """Call ``kernel(*args)`` on slices of the batch, one thread per slice.

    Every argument that is an ndarray whose first axis has length ``n_rows`` is sliced
    along that axis (views: outputs are written in place); every other argument is passed
    unchanged to each slice. The kernel must treat rows independently and release the GIL
    (numba ``nogil=True``). Exceptions from any slice are raised here, after all finished.

    Parameters
    ----------
    kernel : callable
    args : tuple
    n_rows : int
        Batch size B (the length of the sliced axis).
    threads : int or None
        As :func:`resolve_threads`.
    func : str
        Public function name for error messages.
    work_per_row, min_work : int
        See :func:`split`.
    parallel : bool
        False: one call whatever ``threads`` says (kernels that are not thread-safe, e.g.
        the NumPy references); ``threads`` is still validated.

    Returns
    -------
    int
        The number of slices (threads) used.
    """
    n = resolve_threads(threads, func)
    parts = split(n_rows, n, work_per_row, min_work) if n > 1 and parallel else [(0, n_rows)]
    if len(parts) == 1:
        kernel(*args)
        return 1
    batched = [isinstance(x, np.ndarray) and x.ndim >= 1 and x.shape[0] == n_rows
               for x in args]

    def call(lo, hi):
        kernel(*[x[lo:hi] if b else x for x, b in zip(args, batched)])

    return _run_parts(call, parts)


def _run_parts(call, parts) -> int:
    """``call(lo, hi)`` for every part, the first on this thread, the rest on the pool;
    the first exception is raised once every part has finished."""
    pool = _executor(len(parts) - 1)
    futures = [pool.submit(call, lo, hi) for lo, hi in parts[1:]]
    err = None
    try:
        call(*parts[0])          # the calling thread takes the first slice
    except BaseException as exc:  # wait for the others before raising
        err = exc
    for f in futures:
        try:
            f.result()
        except BaseException as exc:
            err = err or exc
    if err is not None:
        raise err
    return len(parts)


def run_rows(kernel, args: tuple, n_rows: int, threads, func: str, *,
             work_per_row: int = 1, min_work: int | None = None) -> int:
    """Call ``kernel(lo, hi, *args)`` for contiguous row ranges, one thread per range.

    For kernels that take their row range explicitly (no argument is sliced): they must
    write only rows ``lo..hi-1`` of their outputs and release the GIL. Same slicing rules,
    thread count and error handling as :func:`run_sliced`; returns the number of ranges.
    """
    n = resolve_threads(threads, func)
    parts = split(n_rows, n, work_per_row, min_work) if n > 1 else [(0, n_rows)]
    if len(parts) == 1:
        kernel(0, max(n_rows, 0), *args)
        return 1
    return _run_parts(lambda lo, hi: kernel(lo, hi, *args), parts)
