"""Conformance checks for detectors, estimators and experiments (built-ins and plug-ins).

Every built-in passes them (``tests/test_conformance.py``); a plug-in's own tests call them
on its components (``docs/guide/plugins.md``)::

    from trustloc.testing import check_detector, check_estimator, check_experiment

    def test_my_detector():
        check_detector(MyDetector())          # or a registered name: check_detector("mine")

Each check runs the component on small synthetic problems of fixed seeds and raises
:class:`AssertionError` with a message naming the component, the property and what was
found. What is checked:

* :func:`check_detector` — the protocol of :mod:`trustloc.detectors.base` over a few time
  steps of a small batch with attacked links and empty (masked) slots: ``init_state``
  returns a dict; ``weights`` are a finite ``(B, N)`` array in [0, 1] on the used links;
  ``update`` returns ``(B, N)`` flags, never on an empty slot; reputation arrays of the
  state (keys containing ``"reputation"``) stay in [0, 1]; the contents of empty slots do not
  change anything; each batch row is independent of the others; the inputs are not modified;
  the same instance run twice (state lives in the dict, not in the object) and a second run
  under the same seed give identical results.
* :func:`check_estimator` — shapes for one problem, a batch and two leading axes; exact
  recovery at zero noise; masked slots (holding NaN) never read — the result equals the
  problem without them; too few anchors in a batch give a non-OK status and a NaN
  position; determinism; the inputs are not modified.
* :func:`check_experiment` — the protocol of :mod:`trustloc.experiments.base`: the
  configuration is a frozen :class:`~trustloc.config.Config` whose ``grid`` and ``quick``
  keys exist; ``cells`` is a non-empty, JSON-serialisable list of dicts, the same on every
  call, and changes neither the configuration nor anything else; ``run_cell`` is pure in
  ``(cell, rng, config)``: two runs of a cell with generators of the same seed give equal
  rows, whatever the global NumPy random state, another cell run in between, and without
  modifying the cell; rows are flat dicts of str/int/float/bool/None; ``summarize`` (when
  every cell ran) returns a JSON-serialisable dict.
"""

from __future__ import annotations

import copy
import json
import math

import numpy as np

from .config import Config, fingerprint, get_path
from .types import Estimate, Links, Status

__all__ = ["check_detector", "check_estimator", "check_experiment"]


# ---------------------------------------------------------------------------- helpers
def _fail(who: str, what: str) -> None:
    raise AssertionError(f"{who}: {what}")


def _equal(a, b) -> bool:
    """Equal arrays/values, NaN equal to NaN, recursively through dicts/lists/tuples."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        if a.shape != b.shape:
            return False
        if a.dtype.kind in "fc" or b.dtype.kind in "fc":
            return bool(np.array_equal(a, b, equal_nan=True))
        return bool(np.array_equal(a, b))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    try:
        return bool(a == b)
    except Exception:   # objects without a usable ==
        return a is b


def _frozen_copy(x):
    if isinstance(x, np.ndarray):
        return x.copy()
    return copy.deepcopy(x)


# ---------------------------------------------------------------------------- detectors
def _world(seed: int, batch: int, n_slots: int, n_steps: int, n_ids: int, junk: float):

    rng = np.random.default_rng(seed)
    anchors = rng.uniform([-40.0, -40.0, 0.0], [40.0, 40.0, 12.0], size=(batch, n_ids, 3))
    target = rng.uniform([-5.0, -5.0, 2.0], [5.0, 5.0, 6.0], size=(batch, 3))
    malicious = rng.random((batch, n_ids)) < 0.3
    sig_p = rng.uniform(0.1, 0.5, size=(batch, n_ids))
    steps = []
    grng = np.random.default_rng(seed + 7919)     # the garbage of empty slots
    for _ in range(n_steps):
        target = target + rng.normal(0.0, 0.3, size=target.shape)
        ids = np.stack([rng.permutation(n_ids)[:n_slots] for _ in range(batch)])
        pos_true = np.take_along_axis(anchors, ids[..., None], axis=1)
        bc = pos_true + rng.normal(0.0, 1.0, size=pos_true.shape) * \
            np.take_along_axis(sig_p, ids, axis=1)[..., None]
        d = np.linalg.norm(pos_true - target[:, None, :], axis=-1)
        rng_m = d + rng.normal(0.0, 0.3, size=d.shape)
        lying = np.take_along_axis(malicious, ids, axis=1) & (rng.random(d.shape) < 0.7)
        bc = np.where(lying[..., None], bc + 8.0, bc)
        mask = rng.random(d.shape) > 0.15
        mask[:, :5] = True                           # at least 5 used links per row
        sp = np.take_along_axis(sig_p, ids, axis=1)
        # empty slots: finite garbage that a detector must not read
        g = junk * grng.uniform(1.0, 2.0, size=bc.shape)
        bc = np.where(mask[..., None], bc, g)
        rng_m = np.where(mask, rng_m, junk * grng.uniform(1.0, 2.0, size=d.shape))
        sp = np.where(mask, sp, junk * 0.01 + 0.1)
        # the ids of empty slots stay in range(n_ids): a detector may index its tables
        # with every slot before masking
        steps.append((Links(np.ascontiguousarray(bc), np.ascontiguousarray(rng_m),
                            np.ascontiguousarray(sp), mask, ids.astype(np.int64)), target))
    return steps


def _run_detector(det, steps, n_ids: int, who: str, *, check: bool = True):
    """Run ``det`` over ``steps`` as the Localizer does (LS on the links weighted > 0)."""
    from .detectors.base import DetectionContext
    from .estimators import estimate

    B, N = steps[0][0].mask.shape
    st = det.init_state(B, n_ids)
    if check and not isinstance(st, dict):
        _fail(who, f"init_state({B}, {n_ids}) must return a dict. Got {type(st).__name__}.")
    prev = np.full((B, 3), np.nan)
    out = []
    for t, (links, _truth) in enumerate(steps):
        mu = np.zeros((B, N))
        sig = np.where(links.mask, 0.3 + 0.05 * links.range_m * links.mask, 1.0)
        before = [_frozen_copy(a) for a in (links.anchor_pos_m, links.range_m,
                                            links.sigma_p_m, links.mask, links.anchor_id)]

        def estimate_with(weights, links=links):
            used = links.mask & (np.asarray(weights, dtype=float) > 0)
            return estimate(links.anchor_pos_m, links.range_m, method="ls", mask=used)

        ctx = DetectionContext(mu_f_m=mu, sigma_f_m=sig, estimate_with=estimate_with,
                               prev_position_m=prev.copy())
        res = det.weights(st, links, ctx)
        if check and not (isinstance(res, tuple) and len(res) == 2):
            _fail(who, f"weights must return (weights, state). Got {type(res).__name__}.")
        w, st = res
        w = np.asarray(w, dtype=float)
        if check:
            if w.shape != (B, N):
                _fail(who, f"weights must have shape {(B, N)} at step {t}. Got {w.shape}.")
            wu = w[links.mask]
            if not np.all(np.isfinite(wu)):
                _fail(who, f"weights must be finite on the used links at step {t}. Got "
                           f"{int(np.count_nonzero(~np.isfinite(wu)))} NaN/inf value(s).")
            if wu.size and (wu.min() < 0.0 or wu.max() > 1.0):
                _fail(who, f"weights must lie in [0, 1] on the used links at step {t}. Got "
                           f"values in [{wu.min():.6g}, {wu.max():.6g}].")
        w = np.where(links.mask, w, 0.0)
        used = links.mask & (w > 0)
        est = estimate(links.anchor_pos_m, links.range_m, method="ls", mask=used)
        if check and not isinstance(est, Estimate):
            _fail(who, "internal: estimate did not return an Estimate")
        res = det.update(st, links, est.position_m, ctx)
        if check and not (isinstance(res, tuple) and len(res) == 2):
            _fail(who, f"update must return (flags, state). Got {type(res).__name__}.")
        flags, st = res
        flags = np.asarray(flags)
        if check:
            if flags.shape != (B, N):
                _fail(who, f"update's flags must have shape {(B, N)} at step {t}. Got "
                           f"{flags.shape}.")
            if flags.dtype != bool and not np.isin(flags, (0, 1)).all():
                _fail(who, f"update's flags must be boolean at step {t}. Got dtype "
                           f"{flags.dtype} with values other than 0/1.")
            bad = int(np.count_nonzero(flags.astype(bool) & ~links.mask))
            if bad:
                _fail(who, f"update flagged {bad} empty (masked) slot(s) at step {t}; flags "
                           f"must be False there.")
            if not isinstance(st, dict):
                _fail(who, f"the state must stay a dict. Got {type(st).__name__} at step {t}.")
            for k, v in st.items():
                if "reputation" in str(k) and isinstance(v, np.ndarray) and v.dtype.kind == "f":
                    if v.size and not (np.all(np.isfinite(v)) and v.min() >= 0.0
                                       and v.max() <= 1.0):
                        _fail(who, f"state[{k!r}] (a reputation) must stay finite and in "
                                   f"[0, 1]. Got values in [{np.nanmin(v):.6g}, "
                                   f"{np.nanmax(v):.6g}] at step {t}.")
            after = (links.anchor_pos_m, links.range_m, links.sigma_p_m, links.mask,
                     links.anchor_id)
            names = ("anchor_pos_m", "range_m", "sigma_p_m", "mask", "anchor_id")
            for nm, b0, a1 in zip(names, before, after):
                if not _equal(b0, a1):
                    _fail(who, f"modified its input links.{nm} in place at step {t}.")
        ok = est.usable
        prev = np.where(ok[:, None], est.position_m, prev)
        out.append((np.where(links.mask, w, 0.0), flags.astype(bool) & links.mask,
                    est.position_m.copy()))
    return out


def _same_runs(a, b) -> str | None:
    for t, ((w1, f1, p1), (w2, f2, p2)) in enumerate(zip(a, b)):
        if not _equal(w1, w2):
            return f"weights differ at step {t}"
        if not _equal(f1, f2):
            return f"flags differ at step {t}"
        if not _equal(p1, p2):
            return f"positions differ at step {t}"
    return None


def _close_runs(a, b, rows=slice(None), atol: float = 1e-9) -> str | None:
    for t, ((w1, f1, p1), (w2, f2, p2)) in enumerate(zip(a, b)):
        if not np.allclose(w1[rows], w2, atol=atol, rtol=0, equal_nan=True):
            return f"weights differ at step {t}"
        if not np.array_equal(f1[rows], f2):
            return f"flags differ at step {t}"
        if not np.allclose(p1[rows], p2, atol=1e-6, rtol=0, equal_nan=True):
            return f"positions differ at step {t}"
    return None


def check_detector(detector, *, seed: int = 0, batch: int = 3, n_slots: int = 12,
                   n_steps: int = 6, batch_independent: bool = True) -> None:
    """Check that ``detector`` follows the detector protocol (raise AssertionError if not).

    Parameters
    ----------
    detector : Detector, str or callable
        An instance, a registered name (:func:`trustloc.detectors.make_detector`) or a
        zero-argument factory (a class).
    seed : int
        Seed of the synthetic world (positions, noise, attacks, empty slots).
    batch, n_slots, n_steps : int
        Size of the world: targets, link slots per target and step, time steps.
    batch_independent : bool
        Also check that each target's results do not depend on the other targets of the
        batch (set False only for a detector that pools targets on purpose).

    Raises
    ------
    AssertionError
        Naming the detector and the first property that fails.
    """
    from .detectors.factory import make_detector

    if isinstance(detector, str):
        det = make_detector(detector)
    elif isinstance(detector, type) or (callable(detector)
                                        and not hasattr(detector, "weights")):
        det = detector()
    else:
        det = detector
    who = f"detector {getattr(det, 'name', type(det).__name__)!r} ({type(det).__name__})"
    for attr in ("init_state", "weights", "update"):
        if not callable(getattr(det, attr, None)):
            _fail(who, f"has no callable {attr!r} (the protocol of trustloc.detectors.base)")
    n_ids = n_slots + 6
    steps = _world(seed, batch, n_slots, n_steps, n_ids, junk=1e3)
    first = _run_detector(det, steps, n_ids, who)
    # state lives in the dict: the same instance, run again, gives the same results
    again = _run_detector(det, steps, n_ids, who, check=False)
    why = _same_runs(first, again)
    if why:
        _fail(who, f"is not deterministic or keeps state in the object: a second run of the "
                   f"same instance on the same links gives other results ({why})")
    # a fresh world of the same seed: identical
    why = _same_runs(first, _run_detector(det, _world(seed, batch, n_slots, n_steps, n_ids,
                                                      junk=1e3), n_ids, who, check=False))
    if why:
        _fail(who, f"is not deterministic under a fixed seed ({why})")
    # empty slots are not read: other garbage there changes nothing
    why = _close_runs(first, _run_detector(det, _world(seed, batch, n_slots, n_steps, n_ids,
                                                       junk=-7.5e2), n_ids, who, check=False))
    if why:
        _fail(who, f"reads empty (masked) slots: other values there change its results "
                   f"({why})")
    if batch_independent and batch > 1:
        for b in range(batch):
            sub = [(_row_links(links, b), truth[b:b + 1]) for links, truth in steps]
            why = _close_runs(first, _run_detector(det, sub, n_ids, who, check=False),
                              rows=slice(b, b + 1))
            if why:
                _fail(who, f"couples the targets of a batch: target {b} run alone gives "
                           f"other results than in the batch of {batch} ({why})")


def _row_links(links, b: int):

    s = slice(b, b + 1)
    return Links(links.anchor_pos_m[s].copy(), links.range_m[s].copy(),
                 links.sigma_p_m[s].copy(), links.mask[s].copy(), links.anchor_id[s].copy())


# ---------------------------------------------------------------------------- estimators
def _estimator_call(method):
    """``(fn(anchor_pos_m, range_m, **kw) -> Estimate, label)``."""
    if isinstance(method, str):
        from .estimators import estimate

        def fn(a, r, **kw):
            return estimate(a, r, method=method, **kw)

        return fn, f"estimator {method!r}"
    if not callable(method):
        raise TypeError(f"check_estimator takes a method name or a callable. Got "
                        f"{type(method).__name__}.")
    return method, f"estimator {getattr(method, '__name__', repr(method))}"


def check_estimator(method, *, seed: int = 0, exact_tol_m: float = 1e-4) -> None:
    """Check that an estimator follows the estimator contract (raise AssertionError if not).

    Parameters
    ----------
    method : str or callable
        A method of :func:`trustloc.estimators.estimate` (built-in or a plug-in's), or a
        function ``fn(anchor_pos_m, range_m, *, mask=None, sigma_m=None, x0=None,
        params=None) -> Estimate``.
    seed : int
        Seed of the synthetic geometries.
    exact_tol_m : float
        Largest position error (m) accepted at zero noise.

    Raises
    ------
    AssertionError
        Naming the estimator and the first property that fails.
    """

    fn, who = _estimator_call(method)
    rng = np.random.default_rng(seed)
    B, N = 4, 9
    anchors = rng.uniform([-30.0, -30.0, 0.0], [30.0, 30.0, 20.0], size=(B, N, 3))
    truth = rng.uniform([-5.0, -5.0, 5.0], [5.0, 5.0, 10.0], size=(B, 3))
    d = np.linalg.norm(anchors - truth[:, None, :], axis=-1)
    sigma = np.full((B, N), 0.5)
    x0 = truth + rng.normal(0.0, 1.0, size=truth.shape)

    def call(a, r, **kw):
        kw.setdefault("sigma_m", np.broadcast_to(0.5, np.shape(r)).copy())
        try:
            est = fn(a, r, **kw)
        except AssertionError:
            raise
        except Exception as exc:
            _fail(who, f"raised {type(exc).__name__} on a valid problem of shape "
                       f"{np.shape(a)}: {exc}")
        if not isinstance(est, Estimate):
            _fail(who, f"must return a trustloc.types.Estimate. Got {type(est).__name__}.")
        return est

    # one problem, exact at zero noise
    before = [a.copy() for a in (anchors, d, sigma, x0)]
    e1 = call(anchors[0], d[0], x0=x0[0])
    p = np.asarray(e1.position_m)
    if p.shape != (3,) or np.shape(e1.status) != ():
        _fail(who, f"one problem ((N, 3), (N,)) must give position (3,) and a scalar status. "
                   f"Got {p.shape} and {np.shape(e1.status)}.")
    err = float(np.linalg.norm(p - truth[0])) if np.all(np.isfinite(p)) else math.inf
    if not err <= exact_tol_m:
        _fail(who, f"must recover the position exactly at zero noise: error {err:.3g} m "
                   f"> {exact_tol_m:g} m (status {int(e1.status)}).")
    # a batch
    eb = call(anchors, d, x0=x0, mask=np.ones((B, N), bool), sigma_m=sigma)
    pb = np.asarray(eb.position_m)
    if pb.shape != (B, 3) or np.shape(eb.status) != (B,):
        _fail(who, f"a batch ((B, N, 3), (B, N)) must give positions (B, 3) and statuses (B,)."
                   f" Got {pb.shape} and {np.shape(eb.status)}.")
    errs = np.linalg.norm(pb - truth, axis=1)
    if not np.all(errs <= exact_tol_m):
        _fail(who, f"must recover every position of a batch at zero noise: errors "
                   f"{np.round(errs, 6).tolist()} m.")
    if not np.all(eb.usable):
        _fail(who, f"well-posed problems must have a usable status (OK or MAX_ITER). Got "
                   f"{np.asarray(eb.status)}.")
    # two leading axes
    a2 = anchors.reshape(2, 2, N, 3)
    e2 = call(a2, d.reshape(2, 2, N), x0=x0.reshape(2, 2, 3))
    if np.shape(e2.position_m) != (2, 2, 3) or np.shape(e2.status) != (2, 2):
        _fail(who, f"leading axes (2, 2) must give positions (2, 2, 3) and statuses (2, 2). "
                   f"Got {np.shape(e2.position_m)} and {np.shape(e2.status)}.")
    if not np.allclose(np.asarray(e2.position_m).reshape(B, 3), pb, atol=1e-9, rtol=0):
        _fail(who, "the result for leading axes (2, 2) differs from the same problems as a "
                   "batch of 4.")
    # masks: masked slots hold NaN and are never read; equal to the problem without them
    noisy = d + rng.normal(0.0, 0.3, size=d.shape)
    mask = np.ones((B, N), bool)
    mask[:, [1, 4]] = False
    a_nan = anchors.copy()
    r_nan = noisy.copy()
    a_nan[~mask] = np.nan
    r_nan[~mask] = np.nan
    em = call(a_nan, r_nan, mask=mask, x0=x0)
    keep = [i for i in range(N) if i not in (1, 4)]
    ek = call(anchors[:, keep], noisy[:, keep], x0=x0)
    pm, pk = np.asarray(em.position_m), np.asarray(ek.position_m)
    if not np.all(np.isfinite(pm)):
        _fail(who, "masked slots holding NaN must not be read: got NaN positions "
                   f"{np.argwhere(~np.isfinite(pm[:, 0])).ravel().tolist()}.")
    if not np.allclose(pm, pk, atol=1e-6, rtol=0):
        _fail(who, f"a masked problem must equal the problem without its masked slots: "
                   f"largest difference {float(np.max(np.abs(pm - pk))):.3g} m.")
    # too few anchors in a batch: flagged, NaN position
    few = np.ones((B, N), bool)
    few[0, 3:] = False
    ef = call(anchors, d, mask=few, x0=x0)
    st = np.asarray(ef.status)
    if int(st[0]) == Status.OK or np.any(np.isfinite(np.asarray(ef.position_m)[0])):
        _fail(who, f"a batch trial with 3 usable anchors must get a non-OK status and a NaN "
                   f"position. Got status {int(st[0])} and {np.asarray(ef.position_m)[0]}.")
    if not np.all(np.asarray(ef.usable)[1:]):
        _fail(who, "one bad trial of a batch must not change the status of the others.")
    # determinism and untouched inputs
    again = call(anchors, noisy, x0=x0, mask=np.ones((B, N), bool))
    once = call(anchors, noisy, x0=x0, mask=np.ones((B, N), bool))
    if not _equal(np.asarray(again.position_m), np.asarray(once.position_m)):
        _fail(who, "is not deterministic: two calls on the same problem differ.")
    for nm, b0, a1 in zip(("anchor_pos_m", "range_m", "sigma_m", "x0"), before,
                          (anchors, d, sigma, x0)):
        if not _equal(b0, a1):
            _fail(who, f"modified its input {nm} in place.")


# ---------------------------------------------------------------------------- experiments
_SCALARS = (str, int, float, bool, type(None), np.integer, np.floating, np.bool_)


def _resolve_experiment(exp):
    from .experiments import get
    from .experiments.base import Experiment

    if isinstance(exp, str):
        return get(exp)
    if isinstance(exp, type) and issubclass(exp, Experiment):
        return exp()
    return exp


def _check_rows(rows, who: str, cell) -> None:
    if not isinstance(rows, list):
        _fail(who, f"run_cell must return a list of rows. Got {type(rows).__name__} for cell "
                   f"{cell}.")
    for i, r in enumerate(rows):
        if not isinstance(r, dict):
            _fail(who, f"row {i} of cell {cell} must be a dict. Got {type(r).__name__}.")
        for k, v in r.items():
            if not isinstance(k, str) or not isinstance(v, _SCALARS):
                _fail(who, f"row {i} of cell {cell} must be flat (str keys, str/int/float/"
                           f"bool/None values). Got {k!r}: {type(v).__name__}.")


def check_experiment(exp, *, sets=None, quick: bool = True, seed: int = 0,
                     max_cells: int = 1, run: bool = True) -> dict:
    """Check that an experiment follows the experiment protocol (raise AssertionError if not).

    Parameters
    ----------
    exp : str, Experiment or Experiment subclass
        A registered id, an instance or a class.
    sets : dict or sequence of str, optional
        ``--set`` overrides that make the check small (``{"runs": 1}``).
    quick : bool
        Start from the ``quick`` overrides.
    seed : int
        Seed of the cells' generators.
    max_cells : int
        Run at most this many cells (the first ones); ``summarize`` is checked when every
        cell of the grid ran.
    run : bool
        False: check the configuration and ``cells`` only, without running a cell.

    Returns
    -------
    dict
        ``{"cells": n, "ran": k, "summarized": bool}``.

    Raises
    ------
    AssertionError
        Naming the experiment and the first property that fails.
    """
    import dataclasses

    from .runner.store import dumps

    e = _resolve_experiment(exp)
    who = f"experiment {getattr(e, 'id', type(e).__name__)!r}"
    if not (isinstance(getattr(e, "config_class", None), type)
            and issubclass(e.config_class, Config) and dataclasses.is_dataclass(e.config_class)):
        _fail(who, "config_class must be a dataclass deriving from trustloc.config.Config")
    if not e.config_class.__dataclass_params__.frozen:
        _fail(who, "config_class must be a frozen dataclass")
    config = e.config(quick=quick, sets=sets)
    for key in tuple(e.grid) + tuple(e.quick):
        try:
            get_path(config, key)
        except Exception as exc:
            _fail(who, f"names key {key!r} in grid/quick, which its configuration lacks "
                       f"({exc})")
    fp = fingerprint(config)
    cells = e.cells(config)
    cells2 = e.cells(config)
    if fingerprint(config) != fp:
        _fail(who, "cells(config) changed the configuration")
    if not isinstance(cells, list) or not cells:
        _fail(who, f"cells must return a non-empty list. Got {cells!r:.80}.")
    for c in cells:
        if not isinstance(c, dict):
            _fail(who, f"every cell must be a dict. Got {type(c).__name__}.")
    try:
        json.dumps(cells)
    except (TypeError, ValueError) as exc:
        _fail(who, f"cells must be JSON-serialisable ({exc})")
    if not _equal(cells, cells2):
        _fail(who, "cells must be the same on every call (no randomness, no hidden state)")
    report = {"cells": len(cells), "ran": 0, "summarized": False}
    if not run:
        return report

    def run_cell(i, cell, s):
        from .runner.seeds import cell_rng

        rng = cell_rng(s, e.id, i)
        return e.run_cell(cell, rng, config)

    n = min(len(cells), max(1, int(max_cells)))
    rows_all, first = [], None
    for i in range(n):
        cell = cells[i]
        kept = copy.deepcopy(cell)
        np.random.seed(12345)
        rows = run_cell(i, cell, seed)
        _check_rows(rows, who, cell)
        if not _equal(cell, kept):
            _fail(who, f"run_cell modified its cell {kept}")
        if i == 0:
            first = rows
        rows_all += [dict(r, cell=i) for r in rows]
    # the first cell again, under another global random state and (when more than one cell
    # ran) after other cells: a pure run_cell gives the same rows
    np.random.seed(54321)
    rows2 = run_cell(0, copy.deepcopy(cells[0]), seed)
    if not _equal(first, rows2):
        diff = next((j for j, (a, b) in enumerate(zip(first, rows2)) if not _equal(a, b)),
                    min(len(first), len(rows2)))
        _fail(who, f"run_cell is not pure in (cell, rng, config): a second run of cell "
                   f"{cells[0]} with a generator of the same seed gives other rows (first "
                   f"difference at row {diff} of {len(first)}/{len(rows2)})")
    report["ran"] = n
    if n == len(cells):
        summary = e.summarize(rows_all, config)
        if not isinstance(summary, dict):
            _fail(who, f"summarize must return a dict. Got {type(summary).__name__}.")
        try:
            dumps(summary)
        except (TypeError, ValueError) as exc:
            _fail(who, f"summarize must return JSON-serialisable values ({exc})")
        report["summarized"] = True
    return report
