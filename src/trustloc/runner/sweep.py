"""Run an experiment's grid of cells on local processes or a Dask cluster, resumably.

Results do not depend on the backend, the number of workers or the completion order: each
cell gets its own seed from :func:`trustloc.runner.seeds.cell_seed_sequence`, and rows are
assembled in cell order at the end. Finished cells are persisted one by one in the
:class:`~trustloc.runner.store.CellStore`, so an interrupted run resumes where it stopped.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import platform
import signal
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._version import __version__
from ..config import fingerprint, to_dict, to_toml
from ..errors import ConfigError, StoreError, WorkerLostError
from ..experiments import catalog as registry
from ..experiments import evaluate_claims, get
from ..io.outputs import csv_cell, csv_uncell
from .seeds import cell_rng
from .store import CellStore, atomic_write_texts, cell_key, dumps

BACKENDS = ("local", "dask")


def _run_cell_task(exp_id: str, index: int, cell: dict, seed: int,
                   module: str | None, config) -> tuple[int, list[dict]]:
    """Executed in a worker: rebuild the experiment by id and run one cell.

    ``module`` is the module defining the experiment's class; importing it registers
    experiments the registry's discovery skips (private ``_`` modules, user plug-ins).
    ``config`` is the effective configuration.
    """
    exp = _worker_experiment(exp_id, module)
    rng = cell_rng(seed, exp_id, index)
    rows = exp.run_cell(cell, rng, config)
    return index, rows


def _worker_experiment(exp_id: str, module: str | None):
    """A fresh instance of the experiment, for a worker.

    Imports only ``module`` when it registers ``exp_id`` (a worker need not import every
    experiment module of the package, which the registry's discovery would do); falls back
    to the registry's full lookup otherwise.
    """
    cls = None
    if module:
        import importlib


        importlib.import_module(module)
        cls = registry.registered(exp_id)
    if cls is None:

        return get(exp_id)
    return cls()


def _worker_env() -> dict[str, str]:
    """Environment of worker processes: one compiled-kernel thread each, unless the user set
    ``TRUSTLOC_THREADS`` (N processes x all cores would oversubscribe the machine)."""
    from .._threads import ENV_VAR

    return {ENV_VAR: os.environ.get(ENV_VAR) or "1"}


def _watch_parent(parent_pid: int, period_s: float = 0.5, env: dict | None = None) -> None:
    """Worker initializer: set ``env``, then exit when the parent process is gone.

    A ``ProcessPoolExecutor`` worker whose parent was SIGKILLed would otherwise wait on its
    task queue forever (it holds a copy of the queue's write end, so it never sees EOF).
    """
    os.environ.update(env or {})
    signal.signal(signal.SIGINT, signal.SIG_IGN)     # a Ctrl-C is the parent's to handle

    def watch():
        while True:
            time.sleep(period_s)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, name="trustloc-parent-watch", daemon=True).start()


@contextlib.contextmanager
def _sigint_ignored():
    """SIGINT ignored while worker processes are started (in the main thread only): a
    process started meanwhile keeps it ignored (Python leaves an ignored SIGINT alone), so a
    Ctrl-C reaches the parent alone, which stops the workers, instead of every worker
    printing its own KeyboardInterrupt traceback."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def _first_line(exc: BaseException) -> str:
    return (str(exc).splitlines() or [type(exc).__name__])[0]


def default_workers() -> int:
    """Cores this process may use (CPU affinity where the OS tells it, else ``cpu_count``)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - macOS, Windows
        return os.cpu_count() or 1


@dataclass
class RunResult:
    """What :func:`run_experiment` produced."""

    exp_id: str
    out_dir: Path
    summary: dict
    rows: list[dict]
    figures: list[Path] = field(default_factory=list)
    n_cells: int = 0
    n_resumed: int = 0
    wall_s: float = 0.0


class Executor:
    """A reusable pool of workers (local processes or a Dask client).

    Use as a context manager so several experiments share one pool::

        with Executor(workers=2) as ex:
            run_experiment("error-model", executor=ex)

    Parameters
    ----------
    backend : {"local", "dask"}
        ``"local"``: ``workers`` spawned processes (``workers=1`` runs in this process).
        ``"dask"``: a ``dask.distributed`` client, of the scheduler at ``scheduler`` or of a
        ``LocalCluster`` of ``workers`` single-threaded worker processes on 127.0.0.1.
    workers : int, optional
        Number of worker processes; default all cores this process may use.
    scheduler : str, optional
        ``tcp://HOST:PORT`` of a running Dask scheduler (needs ``backend="dask"``). Its
        workers must have trustloc installed (the same version, for identical results).
    connect_timeout_s : float
        How long to wait for that scheduler before raising :class:`ConfigError`.

    Notes
    -----
    Results never depend on the choice: each cell draws from its own seed and rows are put
    in cell order at the end (see :mod:`trustloc.runner.seeds`).
    """

    def __init__(self, backend: str = "local", workers: int | None = None,
                 scheduler: str | None = None, connect_timeout_s: float = 20.0):
        if backend not in BACKENDS:
            raise ConfigError(f"The 'backend' parameter of Executor must be one of "
                              f"{list(BACKENDS)}. Got {backend!r} instead.")
        if workers is not None and (not isinstance(workers, int) or workers < 1):
            raise ConfigError(f"The 'workers' parameter of Executor must be an integer >= 1. "
                              f"Got {workers!r} instead.")
        if scheduler is not None and backend != "dask":
            raise ConfigError(f"The 'scheduler' parameter of Executor needs backend='dask'. "
                              f"Got backend={backend!r} instead.")
        self.backend = backend
        self.workers = workers or default_workers()
        self.scheduler = scheduler
        self.connect_timeout_s = float(connect_timeout_s)
        self._pool = None
        self._client = None
        self._cluster = None

    # -- lifecycle -------------------------------------------------------------------------
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
            self._pool = None
        self._close_dask()

    def _kill_pool(self):
        """Stop the local workers now (an interrupt): what they run is lost, what they
        returned is stored; waiting for their cells could take minutes, and a worker blocked
        on a full result pipe would never end."""
        pool, self._pool = self._pool, None
        if pool is None:
            return
        for proc in list(getattr(pool, "_processes", {}).values()):
            if proc.is_alive():
                proc.terminate()
        # not cancel_futures: the pool's manager thread fails every pending future with
        # BrokenProcessPool once it sees the workers gone, and a future cancelled first
        # makes it raise InvalidStateError (Python 3.11); it ends as soon as it has
        pool.shutdown(wait=True, cancel_futures=False)

    def _close_dask(self):
        if self._client is not None:
            self._client.close()
            self._client = None
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None

    def start(self) -> Executor:
        """Start the workers or connect to the scheduler now (a bad ``scheduler`` is refused
        here, before any output folder is made); returns ``self``."""
        self._ensure()
        return self

    def _ensure(self):
        if self.backend == "local":
            if self.workers > 1 and self._pool is None:
                import multiprocessing as mp

                # spawn: no fork of a process holding threads (numba, tqdm, Dask) or locks
                self._pool = ProcessPoolExecutor(self.workers,
                                                 mp_context=mp.get_context("spawn"),
                                                 initializer=_watch_parent,
                                                 initargs=(os.getpid(), 0.5, _worker_env()))
        elif self._client is None:
            try:
                from dask.distributed import Client, LocalCluster
            except ImportError as exc:  # pragma: no cover - depends on the environment
                raise ConfigError("'--backend dask' needs dask.distributed: "
                                  "pip install 'trustloc[dask]'") from exc
            if self.scheduler:
                try:
                    self._client = Client(self.scheduler, timeout=self.connect_timeout_s)
                except (OSError, TimeoutError, ValueError, TypeError) as exc:   # ValueError:
                    # not an address ("missing port number in address 'not a url'")
                    raise ConfigError(
                        f"The 'scheduler' parameter of Executor must be the address of a "
                        f"running Dask scheduler (tcp://HOST:PORT). Got {self.scheduler!r} "
                        f"instead, "
                        + (f"which is not an address ({_first_line(exc)})."
                           if isinstance(exc, (ValueError, TypeError)) else
                           f"which did not answer within {self.connect_timeout_s:g} s "
                           f"({type(exc).__name__}).")) from None
            else:
                self._cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1,
                                             host="127.0.0.1", dashboard_address=None,
                                             processes=True, env=_worker_env())
                self._client = Client(self._cluster)

    # -- execution -------------------------------------------------------------------------
    def map_unordered(self, tasks):
        """Run ``_run_cell_task(*t)`` for each task tuple; yield results as they finish.

        Whatever the backend, a result is ``(cell index, rows)``; the order in which they come
        is the completion order, which the caller must not rely on. If a cell fails, the
        remaining tasks are cancelled and its exception is raised.
        """
        tasks = list(tasks)
        if not tasks:
            return
        self._ensure()
        if self.backend == "local" and self._pool is None:
            for t in tasks:
                yield _run_cell_task(*t)
            return
        if self.backend == "local":
            from concurrent.futures.process import BrokenProcessPool

            with _sigint_ignored():      # the workers inherit it: Ctrl-C is the parent's
                pending = {self._pool.submit(_run_cell_task, *t) for t in tasks}
            try:
                while pending:
                    done, pending = wait(pending, return_when=FIRST_COMPLETED)
                    failed = [f for f in done if f.exception() is not None]
                    # results that are in are handed out before a failure is raised, so the
                    # caller stores every finished cell
                    for f in done:
                        if f.exception() is None:
                            yield f.result()
                    if not failed:
                        continue
                    for f in [f for f in pending if f.done()]:
                        if not f.cancelled() and f.exception() is None:
                            yield f.result()
                    exc = failed[0].exception()
                    if isinstance(exc, BrokenProcessPool):
                        # the pool is unusable: drop it, a later map starts a fresh one
                        self._pool.shutdown(wait=False, cancel_futures=True)
                        self._pool = None
                        raise WorkerLostError("a worker process died (killed, or exited "
                                              "without returning) while running a cell") \
                            from None
                    raise exc
            except KeyboardInterrupt:
                self._kill_pool()
                raise
            finally:
                for f in pending:
                    f.cancel()
            return
        from dask.distributed import as_completed

        try:
            from distributed.scheduler import KilledWorker
        except ImportError:  # pragma: no cover - older layout
            from distributed import KilledWorker
        def workers() -> set:
            try:
                return set(self._client.scheduler_info().get("workers", {}))
            except Exception:  # pragma: no cover - a scheduler that does not answer
                return set()

        before = workers()
        futs = [self._client.submit(_run_cell_task, *t, pure=False) for t in tasks]
        handed: set[int] = set()
        try:
            for f in as_completed(futs):
                try:
                    res = f.result()
                except KilledWorker as exc:
                    # a cell that took down every worker it was tried on (Dask reruns the
                    # cells of a worker lost once elsewhere, by itself); keep what finished
                    for g in futs:
                        if id(g) not in handed and g.status == "finished":
                            handed.add(id(g))
                            yield g.result()
                    what = exc.args[0] if exc.args else "a cell"
                    raise WorkerLostError(f"a Dask worker died while running a cell, every "
                                          f"time it was tried ({what})") from None
                handed.add(id(f))
                yield res
            lost = before - workers()
            if lost:
                # Dask reran the cells of the lost workers elsewhere (each cell draws from its
                # own seed, so the results are unaffected); say so, once
                import sys

                print(f"trustloc: {len(lost)} Dask worker(s) were lost during the sweep "
                      f"({', '.join(sorted(lost))}); their cells were rerun on other "
                      f"workers", file=sys.stderr)
        finally:
            self._client.cancel([f for f in futs if not f.done()])


#: the file beside ``results.csv`` that gives each column's type (written by run_experiment)
SCHEMA_NAME = "results.schema.json"
#: column types of the schema; a cell left empty (a row without that column) reads as None
COLUMN_TYPES = ("int", "float", "bool", "str")


#: the layout of the rows a cell returns, part of every cell's store key: a stored cell of
#: an older layout (before the per-run rows, ``kind = "run"``; rows-3: those of
#: optimal-attack, rp-gain-map, ranging-error and error-model) is computed again, never
#: reused without them
ROWS_FORMAT = "rows-3"
#: the file beside ``summary.json`` holding every claim's verdict (see claims_json)
CLAIMS_NAME = "claims.json"


def claims_json(exp_id: str, summary: dict, rows: list[dict], *, quick: bool = False) -> str:
    """The text of ``claims.json``: the list of every claim of the paper registered for
    ``exp_id`` (:func:`trustloc.experiments.evaluate_claims`) decided on this run's summary
    and rows; a claim resting on too few runs (``quick``) says so in ``few_runs`` and its
    reason."""
    del quick   # the entries tell by their own counts of runs
    return json.dumps(evaluate_claims(exp_id, summary, rows), indent=2, ensure_ascii=False,
                      allow_nan=False) + "\n"


def _value_type(v) -> str | None:
    if v is None:
        return None
    if isinstance(v, (bool, np.bool_)):
        return "bool"
    if isinstance(v, (int, np.integer)):
        return "int"
    if isinstance(v, (float, np.floating)):
        return "float"
    return "str"


def column_types(rows: list[dict]) -> dict[str, str]:
    """The type of every column of ``rows``, from the values themselves (not their text).

    A column holding ints and floats is ``"float"``; a column mixing numbers or booleans
    with text, or holding only None, is ``"str"``.
    """
    kinds: dict[str, set] = {}
    for r in rows:
        for k, v in r.items():
            t = _value_type(v)
            kinds.setdefault(k, set())
            if t is not None:
                kinds[k].add(t)
    out = {}
    for k, ts in kinds.items():
        if len(ts) == 1:
            out[k] = next(iter(ts))
        elif ts == {"int", "float"}:
            out[k] = "float"
        else:
            out[k] = "str"
    return out


def _schema_json(rows: list[dict]) -> str:
    return json.dumps({"format": "trustloc results schema", "version": 1,
                       "columns": column_types(rows)}, indent=2) + "\n"


def _parse_cell(text: str, kind: str):
    if text == "":
        return None
    if kind == "int":
        return int(text)
    if kind == "float":
        return float(text)
    if kind == "bool":
        return text == "True"
    return csv_uncell(text)


def _guess_cell(v: str):
    """Type of a cell of a results.csv written without a schema (older runs): guessed."""
    try:
        return int(v)
    except ValueError:
        try:
            return float(v)
        except ValueError:
            return v


def _rows_to_csv(rows: list[dict]) -> str:
    cols: list[str] = []
    seen = set()
    for r in rows:
        for k in r:
            if k not in seen:
                seen.add(k)
                cols.append(k)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (repr(v) if isinstance(v, float) else
                        csv_cell(v) if isinstance(v, str) else v) for k, v in r.items()})
    return buf.getvalue()


def plan_cells(exp, config, *, seed: int, quick: bool,
               data_fp: str | None = None) -> tuple[list[dict], list[str]]:
    """The cells of ``exp`` under ``config`` and their store keys.

    The key of a cell fingerprints the experiment id, the cell, the root seed, the quick
    flag, the full effective configuration and the trustloc version, so that a run with any
    other setting never reuses a stored cell. ``data_fp`` (:func:`trustloc.data.fingerprint`
    of the recorded data the experiment found) joins the fingerprint, so that cells computed
    on the synthetic fall back are not reused once the data are there, and vice versa.
    """

    cells = exp.cells(config)
    fp = fingerprint(config)
    if data_fp is not None:
        fp = f"{fp}+data:{data_fp}"
    keys = [cell_key(exp.id, i, c, seed, quick, config_fp=fp,
                     version=f"{__version__}+{ROWS_FORMAT}") for i, c in enumerate(cells)]
    return cells, keys


def run_experiment(exp_id: str, *, quick: bool = False, out: str | os.PathLike = "results",
                   seed: int = 0, workers: int | None = None, backend: str = "local",
                   scheduler: str | None = None, quiet: bool = False, plot: bool = True,
                   executor: Executor | None = None, config_files=(), sets=None,
                   config=None, out_dir: str | os.PathLike | None = None) -> RunResult:
    """Run (or resume) one registered experiment and write its outputs.

    Writes ``<out>/<id>/results.csv`` (the cells' rows: aggregates and, where the
    experiment gives them, one ``kind = "run"`` row per Monte-Carlo run), ``summary.json``,
    ``claims.json`` (every claim of the paper decided on this run), PNG figures and the
    per-cell store ``cells/``. Finished cells found in the store are not run again.

    Parameters
    ----------
    exp_id : str
        Registered experiment id (see ``trustloc list``).
    quick : bool
        Fewer repetitions, same curves.
    seed : int
        Root seed; every cell derives its own ``SeedSequence`` from it.
    workers, backend, scheduler
        Execution backend (see :class:`Executor`); ignored when ``executor`` is given.
    quiet : bool
        No progress bar (the bar shows cells done of all, resumed ones included, and ETA).
    plot : bool
        Write the experiment's figures.
    executor : Executor, optional
        A pool shared between several runs.
    config_files : sequence of path or dict
        TOML configuration files (or parsed tables) merged over the experiment's defaults,
        in order (``--config``).
    sets : dict or sequence of str, optional
        Dotted-key overrides applied last (``--set key=VALUE``).
    config : Config, optional
        A complete effective configuration (then ``quick``'s overrides, ``config_files`` and
        ``sets`` are not applied).
    out_dir : path, optional
        Write into this folder itself instead of ``<out>/<id>`` (``trustloc simulate``:
        ``results/<config stem>/``).

    Returns
    -------
    RunResult

    Raises
    ------
    ConfigError
        Unknown experiment id or bad option.
    StoreError
        Another run holds ``<out>/<id>/.lock``, or a stored cell cannot be read.

    Notes
    -----
    The outputs are byte-identical whatever the backend, the worker count, the completion
    order or the number of interruptions (``tests/test_dask_backend.py``,
    ``tests/test_resume.py``).
    """

    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"The 'seed' parameter of run_experiment must be a non-negative "
                          f"integer. Got {seed!r} instead.")
    exp = get(exp_id)
    module = type(exp).__module__
    if config is None:
        config = exp.config(quick=quick, files=config_files, sets=sets)
    # recorded data: found, or the fall back reported (and refused by --require-data) before
    # anything is written
    from ..data import check_needs
    from ..data import fingerprint as data_fingerprint

    data_report = check_needs(getattr(exp, "data_needs", ()), exp_id)
    for name, d in data_report.items():
        if d["fallback"]:
            import sys

            print(f"trustloc: {exp_id}: {name} not found ({d['searched']}); using "
                  f"{d['fallback']} (pass --data DIR, or --require-data to refuse)",
                  file=sys.stderr)
    t0 = time.perf_counter()
    out_dir = Path(out) / exp_id if out_dir is None else Path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:  # a file, a folder below a file, no permission, ...
        raise ConfigError(f"The 'out' parameter of run_experiment must be a directory that "
                          f"can be written. Got "
                          f"{str(out)!r} instead ({exc.strerror or exc}: "
                          f"{exc.filename or out_dir}).") from None
    store = CellStore(out_dir)
    cells, keys = plan_cells(exp, config, seed=int(seed), quick=quick,
                             data_fp=data_fingerprint(data_report) if data_report else None)
    with store.lock():
        store.clean_temp()
        aside = store.set_aside(set(keys))
        if aside is not None:
            import sys

            print(f"trustloc: {aside[0]} stored cell(s) in {store.cells_dir} belong to other "
                  f"settings; set aside in {aside[1]} and computing the new ones",
                  file=sys.stderr)
        rows_by_cell: dict[int, list[dict]] = {}
        mismatched = []
        for i, k in enumerate(keys):
            if store.has(k):
                rec = store.get(k)
                if store.matches(rec):
                    rows_by_cell[i] = rec["rows"]
                else:   # changed after it was written (or written without a checksum)
                    mismatched.append(k)
        if mismatched:
            import sys

            n, where = store.set_aside_keys(mismatched, "mismatch")
            print(f"trustloc: {n} stored cell(s) in {store.cells_dir} do not match their "
                  f"checksum (changed after they were written); set aside in {where} and "
                  f"computed again", file=sys.stderr)
        n_resumed = len(rows_by_cell)
        todo = [(exp_id, i, cells[i], int(seed), module, config) for i in range(len(cells))
                if i not in rows_by_cell]

        bar = None
        if not quiet:
            from tqdm.auto import tqdm

            bar = tqdm(total=len(cells), initial=n_resumed, desc=exp_id, unit="cell",
                       dynamic_ncols=True, leave=True)
        own = executor is None
        ex = executor or Executor(backend=backend, workers=workers, scheduler=scheduler)

        def kept() -> str:
            return (f"{len(rows_by_cell)} of {len(cells)} cells are finished and kept in "
                    f"{store.cells_dir}; rerun the same command to compute the rest")

        try:
            for index, rows in ex.map_unordered(todo):
                rows = [dict(r, cell=index) for r in rows]
                # the stored copy, so a fresh cell is exactly what a resumed one will be
                rec = store.put(keys[index], {"exp_id": exp_id, "index": index,
                                              "cell": cells[index], "seed": int(seed),
                                              "quick": bool(quick), "rows": rows})
                rows_by_cell[index] = rec["rows"]
                if bar is not None:
                    bar.update(1)
        except WorkerLostError as exc:
            raise WorkerLostError(f"{exp_id}: {exc}; {kept()}") from None
        except OSError as exc:   # a full disk, a read-only or unwritable folder
            raise StoreError(f"{exp_id}: cannot write {exc.filename or store.cells_dir}: "
                             f"{exc.strerror or exc}; {kept()}") from None
        finally:
            if bar is not None:
                bar.close()
            if own:
                ex.close()

        rows = [r for i in range(len(cells)) for r in rows_by_cell[i]]
        summary = (exp.summarize(rows, quick=quick) if config is None
                   else exp.summarize(rows, config))
        meta = {"experiment": exp_id, "paper_label": exp.paper_label, "title": exp.title,
                "seed": int(seed), "quick": bool(quick), "n_cells": len(cells),
                "trustloc_version": __version__, "numpy_version": np.__version__,
                "python_version": platform.python_version()}
        full = dict(summary)
        if data_report:
            # which recorded data were used, and where a study fell back to synthetic motion
            full["data"] = data_report
        full["_meta"] = meta
        if config is not None:

            meta["config_fingerprint"] = fingerprint(config)
            full["effective_config"] = to_dict(config)
        outputs = {}
        if config is not None:
            outputs["config.toml"] = to_toml(config)
        outputs["results.csv"] = _rows_to_csv(rows)
        outputs[SCHEMA_NAME] = _schema_json(rows)
        outputs["summary.json"] = json.dumps(json.loads(dumps(full)), indent=2)
        outputs[CLAIMS_NAME] = claims_json(exp_id, summary, rows, quick=quick)
        try:
            atomic_write_texts(out_dir, outputs)
        except OSError as exc:
            raise StoreError(f"{exp_id}: cannot write {exc.filename or out_dir}: "
                             f"{exc.strerror or exc}; no output was replaced; {kept()}") \
                from None
        figures: list[Path] = []
        if plot:
            import matplotlib

            matplotlib.use("Agg")
            figures = list(exp.plot(rows, summary, out_dir) or [])
    return RunResult(exp_id=exp_id, out_dir=out_dir, summary=full, rows=rows, figures=figures,
                     n_cells=len(cells), n_resumed=n_resumed, wall_s=time.perf_counter() - t0)


def load_results(out_dir: str | os.PathLike) -> tuple[list[dict], dict]:
    """Load ``results.csv`` and ``summary.json`` of a run folder.

    Column types come from ``results.schema.json`` written beside the CSV (``int``,
    ``float``, ``bool``, ``str``; an empty cell — a row without that column — is None), so
    a text column that happens to hold digits stays text. A folder written before the
    schema existed is read by guessing each cell (int, else float, else text).

    Returns
    -------
    rows : list of dict
    summary : dict
    """
    out_dir = Path(out_dir)
    schema_path = out_dir / SCHEMA_NAME
    types = None
    if schema_path.is_file():
        schema = json.loads(schema_path.read_text(encoding="utf-8"))
        types = schema.get("columns") if isinstance(schema, dict) else None
        if not isinstance(types, dict) or any(t not in COLUMN_TYPES for t in types.values()):
            raise ConfigError(f"The results schema {schema_path} must map every column to one "
                              f"of {list(COLUMN_TYPES)}. Got {types!r} instead.")
    with open(out_dir / "results.csv", newline="", encoding="utf-8") as fh:
        rows = []
        for r in csv.DictReader(fh):
            if types is None:
                rows.append({k: _guess_cell(v) for k, v in r.items()})
            else:
                rows.append({k: _parse_cell(v, types.get(k, "str")) for k, v in r.items()})
    summary = json.loads((out_dir / "summary.json").read_text(encoding="utf-8"))
    return rows, summary
