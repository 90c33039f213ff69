"""``simulate``: a user's scenario as data (``trustloc simulate --config FILE.toml``).

One configuration tree, :class:`SimulationConfig`, describes a whole study: the world (the
swarm of ``tab:setup2`` or the stalking scenario of ``tab:performTP``), the attack (mode
``"none"``: a clean run), the detectors (built-ins and plug-ins, each with its parameters),
the Monte-Carlo counts and a ``[sweep]`` table — dotted key -> list of values — whose
cartesian product gives the *sweep points*, each a full effective configuration validated
before anything runs.

The experiment is registered under the id ``simulate`` and marked ``hidden`` (it is not one
of the paper's, so ``trustloc list`` and ``reproduce`` leave it out); ``trustloc simulate``
runs it through :func:`trustloc.runner.run_experiment`, which gives it the progress bar, the
resumable cell store and the local / Dask backends of ``trustloc run``.

Cells are the repetition blocks. A cell draws one seed from its generator and runs every
sweep point from it, so all points of a block see the same random draws where their
settings let them (common random numbers: a sweep over the attack rate or the detector
compares configurations on the same worlds). Points that differ only in ``detectors`` share
one simulation. The localizer (``tracker``) is MAGD (``alg:MAGD``) with the world's ``magd``
parameters by default; the fixed-step GD tracker, the static estimators of Sec. V-A/B and
plug-ins' trackers or estimators run through the same :class:`~trustloc.localizer.Localizer`.

Statistics of a point and detector pool the per-step errors of all its runs and steps; the
standard errors are those of a bootstrap over runs (the runs are independent, the steps of a
run are not): :data:`BOOTSTRAP_RESAMPLES` resamples of the runs with replacement, from a
fixed seed, so ``summary.json`` is reproducible. Steps without an estimate (too few anchors)
are counted (``failed_steps``) and left out of the statistics.
"""

from __future__ import annotations

import dataclasses
import difflib
import itertools
import json
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..attacks import TAB_SETUP2, AttackConfig
from ..config import (
    Config,
    fingerprint,
    from_dict,
    get_path,
    load_toml,
    param,
    parse_set,
    with_overrides,
)
from ..config.tree import TomlTable, flatten, in_files
from ..detectors.metrics import COUNT_FIELDS, ConfusionCounts
from ..errors import ConfigError
from ..estimators import GNParams
from ..estimators.magd import GDTrackerParams
from ..localizer import localizer_methods
from ..sim.security import SecurityScenario, StalkingScenario, simulate_security, simulate_stalking
from ._configs import DetectorsConfig, EstimatorsConfig
from .base import Experiment, Row
from .catalog import register

KINDS = ("swarm", "stalking")
#: the detector configurations of the stalking simulation (:func:`simulate_stalking`)
STALKING_DETECTORS = ("none", "tad", "tad_rp", "tad_rp_falsified_reputation")
#: stalking detector name -> victim of :func:`trustloc.sim.security.simulate_stalking`
_STALKING_VICTIM = {"none": "no_detection", "tad": "tad", "tad_rp": "tad_rp",
                    "tad_rp_falsified_reputation": "tad_rp_falsified_reputation"}
#: the clean reference every stalking point also reports (the followers fly but do not lie)
STALKING_REFERENCE = "no_attack"
#: the world table read by each kind; the other one must not be set
_WORLD = {"swarm": "scenario", "stalking": "stalking"}
#: keys that cannot be swept (they shape the cells, or the sweep itself)
_NOT_SWEPT = ("blocks", "sweep")
BOOTSTRAP_RESAMPLES = 200
BOOTSTRAP_SEED = 0
QUICK_CAP = 2
#: points of the empirical error CDF drawn in the figure (its quantiles, evenly spaced)
CDF_POINTS = 400
#: the attack of the default configuration: tab:setup2's parameters, mode "none" (clean)
CLEAN = replace(TAB_SETUP2, mode="none")


# ------------------------------------------------------------------------------------------
# the [sweep] table
# ------------------------------------------------------------------------------------------
def _freeze(v):
    if isinstance(v, (list, tuple)):
        return tuple(_freeze(x) for x in v)
    if isinstance(v, dict):
        return {k: _freeze(x) for k, x in v.items()}
    return v


class SweepTable(dict):
    """The ``[sweep]`` table: dotted key -> tuple of values (read-only, hashable).

    Nested TOML tables (``[sweep.attack]`` with ``rate = [...]``) and quoted dotted keys
    (``"attack.rate" = [...]``) give the same table.
    """

    def __init__(self, data=None):
        super().__init__()
        for k, v in flatten_sweep(dict(data or {})).items():
            dict.__setitem__(self, k, _freeze(v))

    def _readonly(self, *a, **k):
        raise TypeError("a SweepTable is read-only")

    __setitem__ = __delitem__ = update = pop = popitem = clear = setdefault = _readonly

    def __hash__(self):
        return hash(json.dumps(self, sort_keys=True, default=str))

    def __reduce__(self):
        return (SweepTable, (dict(self),))


#: ``{"attack": {"rate": [..]}}`` -> ``{"attack.rate": [..]}`` (lists end the path)
flatten_sweep = flatten


def _nest(flat: dict) -> dict:
    out: dict = {}
    for path, v in flat.items():
        d = out
        *head, last = path.split(".")
        for k in head:
            d = d.setdefault(k, {})
        d[last] = v
    return out


def _label_value(v) -> str:
    if isinstance(v, (tuple, list)):
        return "+".join(_label_value(x) for x in v)
    if isinstance(v, dict):
        return json.dumps(v, sort_keys=True, default=str)
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


def point_label(sets: dict) -> str:
    """``"attack.rate=0.3, detectors=tad"`` (``"base"`` without sweep)."""
    return ", ".join(f"{k}={_label_value(v)}" for k, v in sets.items()) or "base"


def _tree_paths(cls) -> dict[str, Any]:
    """Every key path of the tree of ``cls`` -> its field type (tables included)."""
    from ..config.schema import _is_optional, field_spec

    out: dict = {}

    def walk(c, prefix):
        for f in dataclasses.fields(c):
            if not f.init:
                continue
            spec = field_spec(c, f)
            _, tp = _is_optional(spec.type)
            out[prefix + f.name] = tp
            if isinstance(tp, type) and dataclasses.is_dataclass(tp):
                walk(tp, f"{prefix}{f.name}.")

    walk(cls, "")
    return out


def _is_tuple_type(tp) -> bool:
    import typing

    return tp is tuple or typing.get_origin(tp) is tuple


def _bad(key: str, expected: str, got) -> ConfigError:
    return ConfigError(f"The {key!r} parameter of SimulationConfig must be {expected}. "
                       f"Got {got!r} instead.")


# ------------------------------------------------------------------------------------------
# the configuration tree
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TrackerParamsConfig(EstimatorsConfig):
    """Parameters of the localizers other than MAGD (whose table is the world's ``magd``):
    the static estimators' tables and the fixed-step GD tracker's."""

    gn: GNParams = param(default_factory=GNParams, doc="Gauss–Newton maximum likelihood")
    gd_fixed: GDTrackerParams = param(default_factory=GDTrackerParams,
                                      doc="fixed-step GD tracker (Sec. V-B)")


@dataclass(frozen=True)
class SimulationConfig(Config):
    """A user's scenario: world, attack, detectors, counts and a sweep (``trustloc simulate``).

    ``kind = "swarm"`` simulates the ``tab:setup2`` swarm (:class:`SecurityScenario` in the
    ``scenario`` table: map, anchors, motion or a trajectory file, range, Δt, error models,
    MAGD); ``kind = "stalking"`` the ``tab:performTP`` stalking scenario
    (:class:`StalkingScenario` in the ``stalking`` table, whose ``base`` table is the world).
    The table of the other kind is not read, and setting it is an error.
    """

    kind: str = param("swarm", choices=KINDS,
                      doc="'swarm' (tab:setup2, world in [scenario]) or 'stalking' "
                          "(tab:performTP, world in [stalking], its base in [stalking.base])")
    scenario: SecurityScenario = param(default_factory=SecurityScenario,
                                       doc="the world of kind 'swarm' (tab:setup2)")
    stalking: StalkingScenario = param(default_factory=StalkingScenario,
                                       doc="the world of kind 'stalking' (tab:performTP)")
    attack: AttackConfig = param(CLEAN, doc="the attack (mode 'none': a clean run; "
                                            "tab:setup2's parameters)")
    detectors: tuple[str, ...] = param(
        ("none",), doc="detectors run on the same worlds: swarm — any registered name "
                       "(plug-ins included); stalking — none, tad, tad_rp, "
                       "tad_rp_falsified_reputation")
    detector_params: DetectorsConfig = param(default_factory=DetectorsConfig,
                                             doc="parameters of each detector")
    tracker: str = param("magd", doc="the localizer of every UAV: 'magd' (alg:MAGD, its "
                                     "parameters in the world's magd table), 'gd_fixed', a "
                                     "static estimator ls/wls/l1/gd/gn, or a plug-in's name")
    tracker_params: TrackerParamsConfig = param(
        default_factory=TrackerParamsConfig, doc="parameters of the localizers other than MAGD")
    runs: int = param(8, ge=1, doc="Monte-Carlo runs per block")
    blocks: int = param(2, ge=1, doc="blocks (cells of the run store, run in parallel)")
    sweep: Any = param(default_factory=SweepTable,
                       doc="dotted key -> list of values; every combination is one point")

    def __post_init__(self):
        super().__post_init__()
        if not isinstance(self.sweep, dict):
            raise _bad("sweep", "a table of dotted keys -> lists of values", self.sweep)
        if not isinstance(self.sweep, SweepTable):
            object.__setattr__(self, "sweep", SweepTable(self.sweep))
        object.__setattr__(self, "_points", None)   # the sweep points, built once
        self._check_detectors()
        self._check_tracker()
        if self.sweep:
            self._check_sweep()

    # -- checks ----------------------------------------------------------------------------
    def _check_detectors(self) -> None:
        if not self.detectors:
            raise _bad("detectors", "a non-empty list of detector names", list(self.detectors))
        if self.kind == "stalking":
            known = list(STALKING_DETECTORS)
        else:
            from ..detectors.factory import available_detectors

            known = available_detectors()
        for i, d in enumerate(self.detectors):
            if d not in known:
                near = difflib.get_close_matches(str(d), known, n=1, cutoff=0.6)
                hint = f" (did you mean {near[0]!r}?)" if near else ""
                raise ConfigError(f"The 'detectors' parameter of SimulationConfig must list "
                                  f"detectors of kind {self.kind!r}, from {known}. Got "
                                  f"{d!r} at detectors[{i}] instead{hint}.")
        if len(set(self.detectors)) != len(self.detectors):
            raise _bad("detectors", "a list without repeats", list(self.detectors))

    def _check_tracker(self) -> None:
        known = localizer_methods()
        if self.tracker not in known:
            near = difflib.get_close_matches(str(self.tracker), known, n=1, cutoff=0.6)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            raise ConfigError(f"The 'tracker' parameter of SimulationConfig must be one of "
                              f"{known}. Got {self.tracker!r} instead{hint}.")

    def tracker_spec(self) -> tuple | None:
        """``(method, params)`` for :func:`~trustloc.sim.security.simulate_security`, or
        None for MAGD with the world's ``magd`` table."""
        if self.tracker == "magd":
            return None
        if self.tracker in self.tracker_params.__dataclass_fields__:
            return self.tracker, getattr(self.tracker_params, self.tracker)
        return self.tracker, None        # a plug-in: its own default parameters

    def _check_sweep(self) -> None:
        paths = _tree_paths(type(self))
        for key, values in self.sweep.items():
            name = f"sweep.{key}"
            if key not in paths:
                near = difflib.get_close_matches(key, list(paths), n=1, cutoff=0.6)
                hint = f" (did you mean {near[0]!r}?)" if near else ""
                raise ConfigError(f"The {name!r} parameter of SimulationConfig must name a "
                                  f"key of the configuration{hint}. Got unknown key "
                                  f"{key!r} instead.")
            if key.split(".")[0] in _NOT_SWEPT:
                raise _bad(name, f"a key other than {list(_NOT_SWEPT)} (they set the "
                                 f"cells and the sweep)", key)
            if not isinstance(values, tuple) or not values:
                raise _bad(name, "a non-empty list of values", values)
            if any(k != key and (k.startswith(key + ".") or key.startswith(k + "."))
                   for k in self.sweep):
                other = next(k for k in self.sweep if k != key and (
                    k.startswith(key + ".") or key.startswith(k + ".")))
                raise _bad(name, f"a key that does not overlap another sweep key "
                                 f"({other!r})", key)
        self._build_points()

    def _build_points(self) -> list[tuple[dict, SimulationConfig]]:

        paths = _tree_paths(type(self))
        keys = list(self.sweep)
        grids = []
        for k in keys:
            vals = self.sweep[k]
            if _is_tuple_type(paths[k]):   # a scalar item of a list key is a 1-list
                vals = tuple(v if isinstance(v, tuple) else (v,) for v in vals)
            grids.append(vals)
        base = replace(self, sweep=SweepTable())
        points = []
        for i, combo in enumerate(itertools.product(*grids)):
            sets = dict(zip(keys, combo))
            try:
                cfg = from_dict(SimulationConfig, _nest(sets), base=base)
                cfg._check_world_keys(sets)
            except ConfigError as exc:
                msg = str(exc)
                blame = next((k for k in keys if f"'{k}" in msg), keys[0])
                raise ConfigError(f"The 'sweep.{blame}' parameter of SimulationConfig must "
                                  f"give valid configurations: at sweep point {i} "
                                  f"({point_label(sets)}), {msg}") from None
            points.append((sets, cfg))
        object.__setattr__(self, "_points", points)
        return points

    def _check_world_keys(self, flat_keys) -> None:
        """Refuse keys of the world table this kind does not read (and RP's TAD table, which
        the stalking simulation replaces by ``detector_params.tad``)."""

        other = _WORLD["stalking" if self.kind == "swarm" else "swarm"]
        default = SimulationConfig()
        for k in flat_keys:
            try:   # a value equal to the default is harmless (a full template, config.toml)
                if get_path(self, k) == get_path(default, k):
                    continue
            except ConfigError:
                pass
            if k == other or k.startswith(other + "."):
                rest = k.split(".", 1)[1] if "." in k else ""
                if self.kind == "swarm":   # stalking.base.X is scenario.X
                    alt = f"scenario.{rest[5:]}" if rest.startswith("base.") else ""
                else:
                    alt = f"stalking.base.{rest}" if rest else ""
                alt = f"; did you mean {alt!r}?" if alt else ""
                raise ConfigError(f"config key {k!r} is not read with kind = {self.kind!r} "
                                  f"(its world is the [{_WORLD[self.kind]}] table{alt})")
            if self.kind == "stalking" and (k == "detector_params.tad_rp.tad" or
                                            k.startswith("detector_params.tad_rp.tad.")):
                raise ConfigError(f"config key {k!r} is not read with kind = 'stalking' "
                                  f"(TAD of the victim, of TAD + RP and of the uploaders is "
                                  f"'detector_params.tad')")

    # -- API -------------------------------------------------------------------------------
    def points(self) -> list[tuple[dict, SimulationConfig]]:
        """The sweep points: ``(sets, config)`` pairs, ``sets`` the swept values (dotted key
        -> value) and ``config`` the point's full effective configuration (no sweep).

        Without a sweep, one point: ``({}, self)``.
        """
        if not self.sweep:
            return [({}, self)]
        pts = getattr(self, "_points", None)
        return pts if pts is not None else self._build_points()

    @property
    def world(self) -> SecurityScenario:
        """The scenario table of the world this kind simulates."""
        return self.scenario if self.kind == "swarm" else self.stalking.base

    def series(self) -> list[str]:
        """The detector series reported for this point (stalking: the clean reference
        ``no_attack`` first)."""
        ref = [STALKING_REFERENCE] if self.kind == "stalking" else []
        return ref + list(self.detectors)


# ------------------------------------------------------------------------------------------
# statistics
# ------------------------------------------------------------------------------------------
def _stats(err: np.ndarray) -> dict:
    """Mean, median and 95th percentile of the finite per-step errors of ``err`` (runs, T)."""
    v = err[np.isfinite(err)]
    if v.size == 0:
        return {"error_mean_m": None, "error_median_m": None, "error_p95_m": None}
    med, p95 = np.percentile(v, [50.0, 95.0])
    return {"error_mean_m": float(v.mean()), "error_median_m": float(med),
            "error_p95_m": float(p95)}


def _rates(c: np.ndarray) -> tuple[float | None, float | None]:
    """(P_d, P_f) of summed counts ``c`` in :data:`~trustloc.detectors.metrics.COUNT_FIELDS`
    order, by :class:`~trustloc.detectors.metrics.ConfusionCounts` (None where undefined)."""
    rates = ConfusionCounts(*(int(x) for x in c)).rates()
    return tuple(None if not np.isfinite(r) else float(r) for r in rates)


def point_statistics(err: np.ndarray, counts: np.ndarray | None, *,
                     resamples: int = BOOTSTRAP_RESAMPLES, seed: int = BOOTSTRAP_SEED) -> dict:
    """The summary numbers of one (point, detector).

    Parameters
    ----------
    err : (runs, T) float
        Per-step errors (m); NaN marks a step without an estimate.
    counts : (runs, 4) int, optional
        Per-run confusion counts (tp, fn, fp, tn) summed over steps and links; ``None`` for
        a series without a detector.
    resamples, seed
        The bootstrap over runs that gives every ``*_se``.

    Returns
    -------
    dict
        ``error_mean_m``, ``error_median_m``, ``error_p95_m`` (pooled finite per-step errors),
        ``P_d``, ``P_f`` (pooled counts; left out without a detector, None where undefined),
        each with ``<name>_se`` (None with fewer than two runs), and ``runs``, ``steps``,
        ``failed_steps``.
    """
    n = err.shape[0]
    out = _stats(err)
    if counts is not None:
        pd, pf = _rates(counts.sum(axis=0))
        out["P_d"], out["P_f"] = pd, pf
    names = list(out)
    for k in names:
        out[f"{k}_se"] = None
    if n >= 2 and resamples > 1:
        rng = np.random.default_rng(seed)
        draws: dict = {k: [] for k in names}
        for _ in range(int(resamples)):
            idx = rng.integers(0, n, n)
            s = _stats(err[idx])
            if counts is not None:
                s["P_d"], s["P_f"] = _rates(counts[idx].sum(axis=0))
            for k in names:
                if s[k] is not None:
                    draws[k].append(s[k])
        for k in names:
            if out[k] is not None and len(draws[k]) >= 2:
                out[f"{k}_se"] = float(np.std(draws[k], ddof=1))
    out["runs"] = int(n)
    out["steps"] = int(err.size)
    out["failed_steps"] = int((~np.isfinite(err)).sum())
    return out


# ------------------------------------------------------------------------------------------
# the experiment
# ------------------------------------------------------------------------------------------
def _sweep_columns(sets: dict) -> dict:
    """The point's swept values as result columns ``sweep.<key>`` (lists joined by '+')."""
    return {f"sweep.{k}": _label_value(v) if isinstance(v, (tuple, list, dict)) else v
            for k, v in sets.items()}


@register
class Simulate(Experiment, id="simulate",
               paper_label="user scenario (tab:setup2 / tab:performTP schema)",
               title="User scenario", hidden=True, config_class=SimulationConfig,
               grid=("sweep", "blocks"), quick={}):
    """A user's scenario of the configuration schema, with an optional sweep.

    ``--quick`` caps runs and blocks (in the sweep too) at ``QUICK_CAP``; see :meth:`config`.
    """

    def config(self, *, quick: bool = False, files=(), sets=None) -> SimulationConfig:
        """The effective configuration: defaults, TOML ``files``, ``--quick``, then ``sets``.

        Sweep tables of several files merge key by key (a later file's list wins);
        ``--set sweep.KEY=[...]`` adds or replaces one sweep key. ``--quick`` caps ``runs``
        and ``blocks`` at 2 after the files (a user's file sets them). Keys of the world
        table the kind does not read are refused.
        """

        loaded = []
        for f in files or ():
            t = f if isinstance(f, dict) else load_toml(f)
            if isinstance(t.get("sweep"), dict):
                data = dict(t, sweep=flatten_sweep(t["sweep"]))
                t = (TomlTable(data, t.source, t.key_lines) if isinstance(t, TomlTable)
                     else data)
            loaded.append(t)
        if sets and not isinstance(sets, dict):
            sets = dict(parse_set(s) for s in sets)
        sets = dict(sets or {})
        sweep_sets = {k[len("sweep."):]: v for k, v in sets.items() if k.startswith("sweep.")}
        sets = {k: v for k, v in sets.items() if not k.startswith("sweep.")}
        if sweep_sets:
            loaded.append({"sweep": sweep_sets})
        cfg = super().config(files=loaded)
        if quick:
            cap = {"runs": min(cfg.runs, QUICK_CAP), "blocks": min(cfg.blocks, QUICK_CAP)}
            if "runs" in cfg.sweep:
                cap["sweep"] = dict(cfg.sweep, runs=tuple(dict.fromkeys(
                    min(int(v), QUICK_CAP) if isinstance(v, int) else v
                    for v in cfg.sweep["runs"])))
            cfg = replace(cfg, **cap)
        if sets:

            cfg = with_overrides(cfg, sets=sets)
        given = set()
        for t in loaded:
            given |= set(flatten_sweep({k: v for k, v in t.items() if k != "sweep"}))
        try:
            cfg._check_world_keys(sorted(given | set(sets)))
        except ConfigError as exc:
            raise in_files(exc, loaded, skip=set(sets)) from None
        return cfg

    def cells(self, config) -> list[dict]:
        n = len(config.points())
        return [{"block": b, "points": n} for b in range(config.blocks)]

    def run_cell(self, cell: dict, rng, config) -> list[Row]:

        block = int(cell["block"])
        seed = int(rng.integers(0, 2**63 - 1))
        points = config.points()
        # points that differ only in their detectors share one simulation
        groups: dict = {}
        for i, (_sets, p) in enumerate(points):
            groups.setdefault(fingerprint(replace(p, detectors=("none",))), []).append(i)
        rows: list[Row] = []
        for members in groups.values():
            p0 = points[members[0]][1]
            names = list(dict.fromkeys(d for i in members for d in points[i][1].detectors))
            sim = _simulate(p0, names, np.random.default_rng(seed))
            for i in members:
                sets, p = points[i]
                rows += _rows(sim, p, i, sets, block)
        return rows

    def summarize(self, rows: list[Row], config) -> dict:
        points = config.points()
        runs_rows: dict = {}
        steps: dict = {}
        for r in rows:
            key = (r["point"], r["detector"])
            if r["kind"] == "run":
                runs_rows.setdefault(key, []).append(r)
            elif r["kind"] == "step":
                steps.setdefault(key, []).append(r)
        out_points = []
        motions = set()
        for i, (sets, p) in enumerate(points):
            dets = {}
            for d in p.series():
                rr = sorted(runs_rows.get((i, d), []), key=lambda r: r["run"])
                if not rr:
                    continue
                T = max(r["steps"] for r in rr)
                run_index = {r["run"]: j for j, r in enumerate(rr)}
                err = np.full((len(rr), T), np.nan)
                for s in steps.get((i, d), []):
                    err[run_index[s["run"]], s["step"]] = s["error_m"]
                has_det = d not in ("none", STALKING_REFERENCE)
                counts = (np.array([[r[k] for k in COUNT_FIELDS] for r in rr])
                          if has_det else None)
                st = point_statistics(err, counts)
                st["mean_links"] = float(np.mean([r["mean_links"] for r in rr]))
                st["falsified_share"] = float(np.mean([r["falsified_share"] for r in rr]))
                if has_det and st.get("P_d") is None:
                    st["P_d_note"] = "no falsified link (P_d undefined)"
                motions |= {r["motion"] for r in rr}
                dets[d] = st
            out_points.append({"point": i, "label": point_label(sets),
                               "sets": {k: list(v) if isinstance(v, tuple) else v
                                        for k, v in sets.items()},
                               "kind": p.kind, "detectors": dets})
        return {
            "points": out_points,
            "n_points": len(points),
            "sweep": {k: list(v) for k, v in config.sweep.items()},
            "runs_per_point": [int(p.runs * config.blocks) for _, p in points],
            "target_motion": sorted(motions),
            "standard_errors": (
                f"bootstrap over runs: {BOOTSTRAP_RESAMPLES} resamples of the runs with "
                f"replacement (seed {BOOTSTRAP_SEED}); each statistic recomputed on the "
                f"resampled runs' pooled steps or counts"),
            "statistics": ("pooled over all runs and steps of a point; steps without an "
                           "estimate are counted in failed_steps and left out; P_d, P_f "
                           "pool the confusion counts of every link and step"),
        }

    def plot(self, rows: list[Row], summary: dict, out_dir: Path) -> list[Path]:
        """``error_over_time``: the error averaged over runs per step; ``error_cdf``: the
        empirical CDF of the per-step errors. One line per (sweep point, detector); with
        several points and several detectors, one panel per detector."""
        from .. import style

        series: dict = {}
        for r in rows:
            if r["kind"] == "step":
                series.setdefault((r["point"], r["detector"]), []).append(r)
        pts = {p["point"]: p for p in summary["points"]}
        dets = list(dict.fromkeys(d for p in summary["points"] for d in p["detectors"]))
        panels = dets if len(pts) > 1 and len(dets) > 1 else [None]
        ncol = min(len(panels), 3)
        nrow = -(-len(panels) // ncol)
        size = (6.0 * ncol if ncol > 1 else 8.0, 4.3 * nrow + 0.3)
        figs = [style.subplots(nrow, ncol, figsize=size, squeeze=False, sharey=True)
                for _ in range(2)]
        top = 0.0
        for k, panel in enumerate(panels):
            ax, ax2 = (f[1][k // ncol][k % ncol] for f in figs)
            for j, ((i, d), rs) in enumerate(sorted(series.items())):
                if panel is not None and d != panel:
                    continue
                sets = {x: v for x, v in pts[i]["sets"].items() if x != "detectors"}
                where = point_label(sets) if len(pts) > 1 else ""
                name = " · ".join(x for x in (where, None if panel else d) if x) or d
                m = pts[i]["detectors"][d].get("error_mean_m")
                tag = f" ({m:.2f} m)" if m is not None else ""
                acc: dict = {}
                vals = []
                for r in rs:
                    if np.isfinite(r["error_m"]):
                        a = acc.setdefault(r["t_s"], [0.0, 0])
                        a[0] += r["error_m"]
                        a[1] += 1
                        vals.append(r["error_m"])
                if not vals:
                    continue
                st = style.series(i if panel else j)   # a point keeps its style across panels
                t = np.array(sorted(acc))
                e = np.array([acc[x][0] / acc[x][1] for x in t])
                ax.plot(t, e, color=st["color"], ls=st["ls"], marker=st["marker"],
                        markevery=max(1, len(t) // 8), label=name + tag)
                # the empirical CDF, drawn through at most CDF_POINTS of its quantiles
                v = np.sort(vals)
                q = np.arange(1, v.size + 1) / v.size
                top = max(top, float(np.percentile(v, 99.5)))
                if v.size > CDF_POINTS:
                    keep = np.unique(np.linspace(0, v.size - 1, CDF_POINTS).round()
                                     .astype(int))
                    v, q = v[keep], q[keep]
                ax2.plot(v, q, color=st["color"], ls=st["ls"], marker=st["marker"],
                         markevery=max(1, v.size // 8), label=name + tag)
            title = f"detector {panel}" if panel else ""
            ax.set_title(title or "error over time (mean over runs)", fontsize=10)
            ax2.set_title(title or "error CDF (all runs and steps)", fontsize=10)
            ax.set_xlabel("time (s)")
            ax2.set_xlabel("localization error (m)")
            if k % ncol == 0:
                ax.set_ylabel("mean localization error (m)")
                ax2.set_ylabel("share of steps below")
            for a in (ax, ax2):
                a.legend(fontsize=7)
        for _fig, ax_grid in figs:
            for k in range(len(panels), nrow * ncol):   # unused panels of the grid
                ax_grid[k // ncol][k % ncol].set_visible(False)
        if top > 0:
            for a in figs[1][1].ravel():
                a.set_xlim(0.0, top)
        if len(panels) > 1:
            figs[0][0].suptitle("error over time (mean over runs)")
            figs[1][0].suptitle("error CDF (all runs and steps; x up to the largest p99.5)")
        for f, _ in figs:
            f.tight_layout()
        # PNG only (what the report page embeds): a user run should not wait on SVG
        return [style.save(figs[0][0], out_dir, "error_over_time", svg=False),
                style.save(figs[1][0], out_dir, "error_cdf", svg=False)]


def _simulate(p: SimulationConfig, names: list[str], rng):
    """Run one point with the detectors ``names``; returns a dict of arrays per series."""

    if p.kind == "swarm":
        facs = {n: p.detector_params.factory(n) for n in names}
        res = simulate_security(p.scenario, {"attack": p.attack}, facs, int(p.runs), rng,
                                tracker=p.tracker_spec())
        out = {}
        for n in names:
            c = res.run_counts[n]
            out[n] = (res.error_m[n][0], np.stack([c.tp[0], c.fn[0], c.fp[0], c.tn[0]], 1))
        return {"series": out, "n_links": res.n_links, "falsified_share":
                float(res.falsified_share[0]), "motion": res.motion,
                "dt_s": float(p.scenario.dt_s)}
    rp = p.detector_params.tad_rp
    rp_kw = {f.name: getattr(rp, f.name) for f in dataclasses.fields(rp) if f.name != "tad"}
    res = simulate_stalking(p.stalking, p.attack, int(p.runs), rng,
                            tad=p.detector_params.tad, rp_kw=rp_kw, tracker=p.tracker_spec())
    out = {}
    for n in [STALKING_REFERENCE] + names:
        v = STALKING_REFERENCE if n == STALKING_REFERENCE else _STALKING_VICTIM[n]
        c = res.counts[v]
        out[n] = (res.error_m[v], np.stack([c.tp, c.fn, c.fp, c.tn], 1))
    return {"series": out, "n_links": res.n_links, "falsified_share": res.falsified_share,
            "motion": res.motion, "dt_s": float(p.stalking.base.dt_s)}


def _rows(sim: dict, p: SimulationConfig, point: int, sets: dict, block: int) -> list[Row]:
    """Flat rows of one point: ``kind="run"`` per (detector, run) — its mean error, failed
    steps, confusion counts, anchors in range — and ``kind="step"`` per (detector, run,
    step) with the error."""
    cols = _sweep_columns(sets)
    rows: list[Row] = []
    dt = sim["dt_s"]
    links = sim["n_links"].mean(axis=1)
    for d in p.series():
        err, cnt = sim["series"][d]
        B, T = err.shape
        for b in range(B):
            run = block * int(p.runs) + b
            e = err[b]
            fin = np.isfinite(e)
            rows.append(dict(kind="run", point=point, detector=d, **cols, block=block,
                             run=run, steps=int(T), failed_steps=int((~fin).sum()),
                             error_mean_m=float(e[fin].mean()) if fin.any() else float("nan"),
                             tp=int(cnt[b, 0]), fn=int(cnt[b, 1]), fp=int(cnt[b, 2]),
                             tn=int(cnt[b, 3]), mean_links=float(links[b]),
                             falsified_share=float(sim["falsified_share"]),
                             motion=sim["motion"]))
            rows.extend(dict(kind="step", point=point, detector=d, **cols, block=block,
                             run=run, step=t, t_s=round(t * dt, 6), error_m=float(e[t]))
                        for t in range(T))
    return rows
