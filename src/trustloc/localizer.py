"""The live localizer: one object that tracks one or many targets time step by time step.

:class:`Localizer` holds the tracker state (:class:`~trustloc.estimators.magd.MAGDState`)
and the detector state, and runs, per call of :meth:`Localizer.update` (the protocol of
:mod:`trustloc.detectors.base`)::

    μ^f, σ^f   = error_table.lookup(d°, σ_p)                  # Sec. V-A reference table
    w, dstate  = detector.weights(dstate, links, ctx)         # reputations in [0, 1]
    est, state = tracker_step(state, links, reputation=w, μ^f, σ^f)
    flags, dstate = detector.update(dstate, links, est.position_m, ctx)

The simulations (:mod:`trustloc.sim.tracking` and the security studies) call exactly
:meth:`Localizer.update` once per time step, so what a user runs live is what the
experiments measured.
"""

from __future__ import annotations

from dataclasses import fields

import numpy as np

from ._validate import as_float_array, as_mask
from .errors import InputError, bad_param
from .estimators._frontend import broadcast
from .estimators.magd import MAGDState  # (registers the built-in trackers)
from .plugins import failed_note, registry
from .types import Estimate, Links

__all__ = ["Localizer", "localizer_methods"]


def localizer_methods() -> list[str]:
    """Every ``Localizer`` method: the trackers (built-ins, then plug-ins), then the static
    estimators of :func:`trustloc.estimators.estimate` (built-ins, then plug-ins)."""
    return registry("tracker").names() + registry("estimator").names()


def __getattr__(name):
    # hand-kept name lists before 0.3; the registry is the one list now
    lists = {"TRACKERS": ("tracker",), "STATIC_METHODS": ("estimator",),
             "METHODS": ("tracker", "estimator")}
    if name in lists:
        import warnings

        warnings.warn(f"trustloc.localizer.{name} is deprecated: use "
                      f"trustloc.plugins.registry(...).names(builtin=True)",
                      DeprecationWarning, stacklevel=2)
        return tuple(n for k in lists[name] for n in registry(k).names(builtin=True))
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _method_entry(method, func: str):
    """``(kind, Entry)`` of the tracker or estimator named ``method``."""
    if isinstance(method, str):
        for kind in ("tracker", "estimator"):
            entry = registry(kind).entry(method)
            if entry is not None:
                return kind, entry
    raise InputError(f"The 'method' parameter of {func} must be one of "
                     f"{localizer_methods()}. Got {method!r} instead.{failed_note()}")


def _method_params(func: str, method: str, params, cls):
    """``params`` of a tracker (default ``cls()``); a parameter error if not a ``cls``."""
    params = cls() if params is None else params
    if not isinstance(params, cls):
        raise bad_param(func, "params", f"a {cls.__name__} for method {method!r}",
                        type(params).__name__)
    return params


class Localizer:
    """Track targets from what their anchors broadcast, one time step per :meth:`update`.

    Parameters
    ----------
    method : {"magd", "gd_fixed", "ls", "wls", "l1", "gd", "gn"}
        ``"magd"`` (default): MAGD (Sec. V-C); ``"gd_fixed"``: the fixed-step GD tracker
        (baseline of ``tab:simuMAGD``); the others are the static estimators of
        :func:`trustloc.estimators.estimate`, ``"gd"`` and ``"gn"`` warm-started from the
        previous estimate. A name registered with :func:`trustloc.plugins.register_tracker`
        or :func:`trustloc.plugins.register_estimator` runs that plug-in.
    detector : trustloc.detectors.base.Detector, optional
        Anomaly detector giving per-link reputation weights (``eq:MAGDref``); None: all
        links weighted 1 and no flags. The trackers use the weights as r_n in the gradient
        and the loss; the static methods use them as a mask (weight 0 drops the link).
    params : MAGDParams, GDTrackerParams or the static method's params, optional
        Estimator parameters (paper defaults).
    error_table : object with ``lookup(range_m, sigma_p_m) -> (mu_f_m, sigma_f_m)``, optional
        Default :func:`trustloc.models.combined.default_table`.
    n_ids : int, optional
        Number of distinct global anchor ids (size of the detector's reputation tables).
        Given: ids outside ``range(n_ids)`` raise, and an id indexes the tables directly.
        Default: the ids are mapped to dense columns in order of first appearance
        (:attr:`anchor_ids` gives the id of each column), the tables start with
        ``max(N, distinct ids)`` columns and grow when new ids arrive (at the detector's
        initial state) — anchors come and go, and an id of 4e8 or 1e12 costs one column,
        not a table that large. Without a detector the ids are not used.
    alpha : float, optional
        Fixed initial step α0 (m) of ``"gd_fixed"`` (overrides ``params.alpha0``).
    reacquire : {None, "ls", "wls", "l1", "gd", "gn"}
        Lost-track policy (beyond the paper). None (default): a target whose update gave
        no usable estimate keeps its last one, and the detector keeps judging its links
        against it — the paper's loop. With a detector that judges before localizing
        (TAD's ``order="before"``) that is an absorbing state on a long run: the held
        estimate ages, every link is flagged, every reputation falls to 0 and the tracker
        never again gets the links it needs (``docs/performance.md``, the soak). A method
        name: before the update, each target whose last update was not usable is re-seeded
        from a static fix of all its links in range, unweighted
        (``estimate(method=reacquire)``); where that fix is usable, it becomes the
        target's reference position for the detector and its tracker restarts from it
        (a fresh state, first step from that point). ``"l1"`` is the more robust seed
        when falsified links are expected.

    Attributes
    ----------
    state : MAGDState or None
        Tracker state (``"magd"``/``"gd_fixed"``), None before the first update and for the
        static methods.
    detector_state : dict or None
    flags : ndarray of bool, (N,) or (B, N)
        Anomaly flags of the last update (all False without a detector).
    reputation : ndarray, (N,) or (B, N)
        Weights the estimator used at the last update (1 for every used link without a
        detector, 0 for empty slots).
    position_m : ndarray, (3,) or (B, 3)
        Last estimate (NaN where none yet).
    reacquired : int
        Target-steps re-seeded by the ``reacquire`` policy since the last :meth:`reset`.

    Examples
    --------
    Track a target flying at 2 m/s through a swarm of 12 anchors that moves with it:

    >>> import numpy as np
    >>> from trustloc.localizer import Localizer
    >>> rng = np.random.default_rng(1)
    >>> offsets = rng.uniform(-30, 30, (12, 3))
    >>> loc = Localizer("magd")
    >>> for t in range(20):
    ...     target = np.array([2.0 * t, 0.0, 10.0])
    ...     anchors = target + offsets
    ...     ranges = np.linalg.norm(anchors - target, axis=1)
    ...     est = loc.update(anchors, ranges, sigma_p_m=np.full(12, 0.5))
    >>> est.position_m.shape
    (3,)
    >>> bool(np.linalg.norm(est.position_m - target) < 1.0)
    True

    Many targets at once: pass ``(B, N, 3)``, ``(B, N)`` arrays; each row is an
    independent target with its own state.
    """

    def __init__(self, method: str = "magd", *, detector=None, params=None, error_table=None,
                 n_ids: int | None = None, alpha: float | None = None,
                 reacquire: str | None = None):
        func = "Localizer"
        if reacquire is not None and reacquire not in registry("estimator").names(
                builtin=True):
            raise bad_param(func, "reacquire", "None or one of "
                            f"{registry('estimator').names(builtin=True)}", reacquire)
        self.reacquire = reacquire
        self._kind, self._entry = _method_entry(method, func)
        self._plugin = None if self._entry.builtin else (self._kind, self._entry)
        self.method = method
        pclass = self._entry.options.get("params")
        if alpha is not None and not self._entry.options.get("fixed_step"):
            raise bad_param(func, "alpha", f"None for method {method!r} (only 'gd_fixed' "
                            "takes a fixed step)", alpha)
        if self._plugin is not None:
            if params is None and pclass is not None:
                params = pclass()
        elif pclass is not None and (self._kind == "tracker" or params is not None):
            params = _method_params(func, method, params, pclass)
            if alpha is not None:
                params = type(params)(**{**params.__dict__, "alpha0": alpha})
        self.params = params
        if detector is not None and not all(hasattr(detector, a) for a in
                                            ("init_state", "weights", "update")):
            raise bad_param(func, "detector", "a Detector (init_state, weights, update)",
                            type(detector).__name__)
        self.detector = detector
        if error_table is None:
            from .models.combined import default_table

            error_table = default_table()
        if not hasattr(error_table, "lookup"):
            raise bad_param(func, "error_table", "an object with lookup(range_m, sigma_p_m)",
                            type(error_table).__name__)
        self.error_table = error_table
        if n_ids is not None and (isinstance(n_ids, bool) or not isinstance(
                n_ids, (int, np.integer)) or n_ids < 1):
            raise bad_param(func, "n_ids", "a positive integer", n_ids)
        self._n_ids_arg = None if n_ids is None else int(n_ids)
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget every target (the next update may have another batch size)."""
        self.state: MAGDState | None = None
        self.detector_state: dict | None = None
        self._batch: int | None = None
        self._single: bool | None = None
        self._n_ids = self._n_ids_arg
        self._id_keys = np.zeros(0, np.int64)      # known ids, sorted (inferred n_ids only)
        self._id_cols = np.zeros(0, np.int64)      # their dense columns
        self._position = None
        self._flags = None
        self._reputation = None
        self._lost = None
        self.reacquired = 0

    def _out(self, a):
        if a is None:
            return None
        return a[0] if self._single else a

    @property
    def flags(self):
        """Anomaly flags of the last update, (N,) or (B, N) bool."""
        return self._out(self._flags)

    @property
    def reputation(self):
        """Weights the estimator used at the last update, (N,) or (B, N)."""
        return self._out(self._reputation)

    @property
    def position_m(self):
        """Last estimate, (3,) or (B, 3) (NaN where none)."""
        return self._out(self._position)

    # ------------------------------------------------------------------ one step
    def _links(self, anchor_pos_m, range_m, sigma_p_m, mask, anchor_id) -> tuple[Links, bool]:
        func = "Localizer.update"
        a = as_float_array(anchor_pos_m, func, "anchor_pos_m", ndim_min=2, last=3)
        if a.ndim not in (2, 3):
            raise bad_param(func, "anchor_pos_m", "an array of shape (N, 3) or (B, N, 3)",
                            f"an array of shape {a.shape}")
        single = a.ndim == 2
        shape = a.shape[:-1]
        r = as_float_array(range_m, func, "range_m")
        if r.shape != shape:
            raise bad_param(func, "range_m", f"an array of shape {shape} (matching "
                            "'anchor_pos_m')", f"an array of shape {r.shape}")
        if sigma_p_m is None:
            raise bad_param(func, "sigma_p_m", "an array of broadcast position-error levels",
                            None)
        s = broadcast(as_float_array(sigma_p_m, func, "sigma_p_m", nonneg=True), shape, func,
                      "sigma_p_m", f"an array broadcastable to {shape}", "an array of shape {}")
        if mask is None:
            m = np.ones(shape, dtype=bool)
        else:
            m = np.asarray(mask)
            if m.shape != shape:
                raise bad_param(func, "mask", f"an array of shape {shape}",
                                f"an array of shape {m.shape}")
            m = as_mask(m, shape, func)
        if anchor_id is None:
            ids = np.where(m, np.arange(shape[-1]), -1)
        else:
            ids = np.asarray(anchor_id)
            if ids.shape != shape or not np.issubdtype(ids.dtype, np.integer):
                raise bad_param(func, "anchor_id", f"an integer array of shape {shape}",
                                f"an array of shape {ids.shape} and dtype {ids.dtype}")
            ids = ids.astype(np.int64)
        if single:
            a, r, s, m, ids = a[None], r[None], s[None], m[None], ids[None]
        # every field was checked above: build the container directly
        links = Links(a, r, np.ascontiguousarray(s, dtype=np.float64), np.array(m, dtype=bool),
                      ids)
        return links, single

    def _check_batch(self, links: Links, single: bool) -> None:
        func = "Localizer.update"
        B, N = links.range_m.shape
        if self._batch is None:
            self._batch, self._single = B, single
            if self._n_ids is None:
                self._n_ids = int(N)     # dense columns; more when more ids arrive
            return
        if B != self._batch or single != self._single:
            got = "a single target" if single else f"{B} targets"
            want = "a single target" if self._single else f"{self._batch} targets"
            raise bad_param(func, "anchor_pos_m", f"data for {want} as in the first update "
                            "(call reset() to start over)", got)

    def _tracker(self, state, links, w, mu, sig) -> tuple[Estimate, MAGDState]:
        return self._entry.obj.step(state, links, self.params, reputation=w, mu_f_m=mu,
                                    sigma_f_m=sig)

    def _static(self, links, w, sig) -> Estimate:
        from .estimators import estimate

        used = links.mask if w is None else links.mask & (w > 0)
        kw = {}
        opts = self._entry.options
        if opts.get("takes_x0"):
            prev = self._position
            if np.all(np.isfinite(prev)):
                kw["x0"] = prev
            elif np.any(np.isfinite(prev)):
                # rows without a previous estimate start at their anchors' centroid
                cnt = np.maximum(used.sum(axis=1), 1)[:, None]
                cen = np.einsum("bn,bni->bi", used.astype(float), links.anchor_pos_m) / cnt
                kw["x0"] = np.where(np.isfinite(prev), prev, cen)
        if opts.get("takes_sigma"):
            kw["sigma_m"] = sig
        return estimate(links.anchor_pos_m, links.range_m, method=self.method, mask=used,
                        params=self.params, **kw)

    def update(self, anchor_pos_m, range_m, sigma_p_m, mask=None, anchor_id=None) -> Estimate:
        """Estimate the position(s) for one time step and commit the new state.

        Parameters
        ----------
        anchor_pos_m : array_like, (N, 3) for one target or (B, N, 3) for B targets
            Broadcast anchor positions p°_n (m); must be finite (fill empty slots with any
            finite value and mask them).
        range_m : array_like, (N,) or (B, N)
            Measured ranges d°_n (m), any finite value: a negative range (additive noise near
            an anchor) is used as measured (see :mod:`trustloc.estimators`).
        sigma_p_m : array_like, broadcastable to (N,) or (B, N)
            Broadcast position-error levels σ_p,n (m, standard deviation).
        mask : array_like of bool, same shape as ``range_m``, optional
            True for links that exist this step (default all).
        anchor_id : array_like of int, same shape as ``range_m``, optional
            Global anchor ids (index the detector's reputation tables; default the slot
            index).

        Returns
        -------
        Estimate
            ``position_m`` (3,) or (B, 3), ``status``, ``iterations``, ``cost``.

        Raises
        ------
        InputError
            Wrong shapes, NaN/inf, a batch size other than the first
            update's, with a detector negative anchor ids on used links or ids outside
            ``range(n_ids)`` for an ``n_ids`` given at construction, detector weights not
            (B, N), non-finite or outside [0, 1] on the used links. The localizer is left
            unchanged.
        """
        # a call that raises leaves the localizer as it was (no half-committed first step)
        saved = dict(self.__dict__)
        try:
            return self._update(anchor_pos_m, range_m, sigma_p_m, mask, anchor_id)
        except BaseException:
            self.__dict__.clear()
            self.__dict__.update(saved)
            raise

    @property
    def anchor_ids(self) -> np.ndarray:
        """The global anchor id of each column of the detector's tables (inferred
        ``n_ids``: order of first appearance; given ``n_ids``: ``arange(n_ids)``)."""
        if self._n_ids_arg is not None:
            return np.arange(self._n_ids_arg)
        out = np.full(len(self._id_keys), -1, np.int64)
        out[self._id_cols] = self._id_keys
        return out

    def _dense(self, links: Links, ids: np.ndarray) -> Links:
        """``links`` with global ids replaced by dense columns (new ids get new columns,
        the tables grow when they run out). Commits the new ids (the caller restores the
        localizer if the update fails)."""
        uniq, first = np.unique(ids, return_index=True)
        known = np.isin(uniq, self._id_keys)
        if not known.all():
            new = uniq[~known][np.argsort(first[~known], kind="stable")]   # first appearance
            cols = np.arange(len(self._id_keys), len(self._id_keys) + new.size)
            keys = np.concatenate([self._id_keys, new])
            allc = np.concatenate([self._id_cols, cols])
            order = np.argsort(keys, kind="stable")
            self._id_keys, self._id_cols = keys[order], allc[order]
            if len(self._id_keys) > self._n_ids:
                self._grow_ids(len(self._id_keys))
        dense = np.full(links.anchor_id.shape, -1, np.int64)
        dense[links.mask] = self._id_cols[np.searchsorted(self._id_keys, ids)]
        return Links(links.anchor_pos_m, links.range_m, links.sigma_p_m, links.mask, dense)

    def _grow_ids(self, n_new: int) -> None:
        """Enlarge the id tables to ``n_new`` ids (inferred ``n_ids`` only).

        Every detector-state array of shape ``(B, n_ids, ...)`` that ``init_state`` also
        creates keeps its old columns; the new columns get ``init_state``'s values.
        """
        old_n = self._n_ids
        st = self.detector_state
        if st is not None:
            fresh = self.detector.init_state(self._batch, n_new)
            grown = dict(st)
            for k, v in fresh.items():
                o = st.get(k)
                if (isinstance(o, np.ndarray) and isinstance(v, np.ndarray) and o.ndim >= 2
                        and v.ndim == o.ndim and o.shape[:2] == (self._batch, old_n)
                        and v.shape[:2] == (self._batch, n_new) and v.shape[2:] == o.shape[2:]):
                    v = np.array(v, dtype=np.result_type(v, o), copy=True)
                    v[:, :old_n] = o
                    grown[k] = v
            self.detector_state = grown
        self._n_ids = int(n_new)

    def _update(self, anchor_pos_m, range_m, sigma_p_m, mask, anchor_id) -> Estimate:
        func = "Localizer.update"
        links, single = self._links(anchor_pos_m, range_m, sigma_p_m, mask, anchor_id)
        self._check_batch(links, single)
        ids = links.anchor_id[links.mask]
        # the ids only index the detector's tables: without a detector they are not used
        if self.detector is not None and ids.size:
            lo, hi = int(ids.min()), int(ids.max())
            if lo < 0 or (hi >= self._n_ids and self._n_ids_arg is not None):
                raise InputError(f"The 'anchor_id' parameter of {func} must lie in "
                                 f"range({self._n_ids}) (n_ids) on the used links. Got values "
                                 f"in [{lo}, {hi}] instead.")
            if self._n_ids_arg is None:
                links = self._dense(links, ids)
        B, N = links.range_m.shape
        # the reference table is looked up on the used links only (empty slots: μ 0, σ 1)
        mu = np.zeros((B, N))
        sig = np.ones((B, N))
        if links.mask.all():
            mu[:], sig[:] = self.error_table.lookup(links.range_m, links.sigma_p_m)
        else:
            mu[links.mask], sig[links.mask] = self.error_table.lookup(
                links.range_m[links.mask], links.sigma_p_m[links.mask])

        tracker = self._kind == "tracker"
        if tracker and self.state is None:
            self.state = self._entry.obj.init(B, self.params)
        if self._position is None:
            self._position = np.full((B, 3), np.nan)
        if self.detector is not None and self.detector_state is None:
            self.detector_state = self.detector.init_state(B, self._n_ids)

        if self.reacquire is not None and self._lost is not None and self._lost.any():
            self._reacquire(links)
        state_now = self.state

        def estimate_with(weights):
            """Run this step from the current state with ``weights``; commit nothing."""
            wv = np.asarray(weights, dtype=float)
            if tracker:
                return self._tracker(state_now, links, wv, mu, sig)[0]
            return self._static(links, wv, sig)

        w = None
        if self.detector is not None:
            from .detectors.base import DetectionContext

            ctx = DetectionContext(mu_f_m=mu, sigma_f_m=sig, estimate_with=estimate_with,
                                   prev_position_m=self._position.copy())
            w, self.detector_state = self.detector.weights(self.detector_state, links, ctx)
            w = np.where(links.mask, self._checked_weights(w, links), 0.0)
        if tracker:
            est, self.state = self._tracker(state_now, links, w, mu, sig)
        else:
            est = self._static(links, w, sig)
        flags = np.zeros((B, N), dtype=bool)
        if self.detector is not None:
            flags, self.detector_state = self.detector.update(self.detector_state, links,
                                                              est.position_m, ctx)
            flags = np.asarray(flags, dtype=bool)
            if flags.shape != (B, N):
                raise InputError(f"The flags returned by {self._det_name()}.update must have "
                                 f"shape {(B, N)} (the links' slots). Got shape "
                                 f"{flags.shape} instead.")
        ok = est.usable
        self._lost = ~ok
        self._position = np.where(ok[:, None], est.position_m, self._position)
        self._flags = flags
        self._reputation = np.where(links.mask, 1.0, 0.0) if w is None else w
        if single:
            return Estimate(position_m=est.position_m[0], status=est.status[0],
                            iterations=np.asarray(est.iterations)[0],
                            cost=np.asarray(est.cost)[0], method=est.method)
        return est

    def _reacquire(self, links: Links) -> None:
        """Re-seed the targets lost at the last update from an unweighted static fix."""
        from .estimators import estimate

        rows = np.flatnonzero(self._lost)
        fix = estimate(links.anchor_pos_m[rows], links.range_m[rows], method=self.reacquire,
                       mask=links.mask[rows])
        rows = rows[fix.usable]
        if not rows.size:
            return
        p = fix.position_m[fix.usable]
        self._position = self._position.copy()
        self._position[rows] = p
        self.reacquired += int(rows.size)
        if self.state is not None and self._plugin is None and self._kind == "tracker":
            fresh = self._entry.obj.init(rows.size, self.params, x0_m=p)
            new = {}
            for f in fields(self.state):
                v = np.array(getattr(self.state, f.name), copy=True)
                v[rows] = getattr(fresh, f.name)
                new[f.name] = v
            self.state = type(self.state)(**new)

    def _det_name(self) -> str:
        return type(self.detector).__name__

    def _checked_weights(self, w, links: Links) -> np.ndarray:
        """The detector's weights as a (B, N) float array, finite and in [0, 1] on the used
        links (the protocol of :mod:`trustloc.detectors.base`)."""
        name = f"{self._det_name()}.weights"
        try:
            wv = np.asarray(w, dtype=float)
        except (TypeError, ValueError):
            raise InputError(f"The weights returned by {name} must be a numeric (B, N) array. "
                             f"Got {type(w).__name__} instead.") from None
        if wv.shape != links.mask.shape:
            raise InputError(f"The weights returned by {name} must have shape "
                             f"{links.mask.shape} (the links' slots). Got shape {wv.shape} "
                             f"instead.")
        wu = wv[links.mask]
        fin = np.isfinite(wu)
        if wu.size and not (fin.all() and wu.min() >= 0.0 and wu.max() <= 1.0):
            lo = float(wu[fin].min()) if fin.any() else float("nan")
            hi = float(wu[fin].max()) if fin.any() else float("nan")
            raise InputError(f"The weights returned by {name} must be finite and in [0, 1] "
                             f"on the used links. Got finite values in [{lo}, {hi}] and "
                             f"{int(np.count_nonzero(~fin))} NaN/inf value(s) instead.")
        return wv

    def __repr__(self) -> str:
        det = None if self.detector is None else getattr(self.detector, "name",
                                                         type(self.detector).__name__)
        return f"Localizer(method={self.method!r}, detector={det!r}, params={self.params!r})"
