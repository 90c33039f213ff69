"""Every leaf key of every experiment's configuration reaches ``run_cell``.

For each registered experiment and each leaf key of its effective configuration, the key is
changed to another valid value (``--set`` semantics) and the test checks that

* the effective configuration carries the new value,
* every cell key of the store changes (stale cells are never reused), unless the key is
  declared inert (``param(inert="why")``),
* the configuration the runner hands to ``run_cell`` in a worker is exactly that one.

So a configuration key cannot be a facade over a constant read elsewhere without the
experiment's author having declared it. The experiments' science is not run: ``run_cell`` is
replaced by a recorder.
"""

from __future__ import annotations

import math
import typing

import pytest

from trustloc.config import get_path, iter_leaves, with_overrides
from trustloc.config.schema import _is_optional
from trustloc.errors import ConfigError
from trustloc.experiments import all_experiments, get
from trustloc.runner import sweep


def _bounded(x: float, spec) -> bool:
    return ((spec.ge is None or x >= spec.ge) and (spec.gt is None or x > spec.gt)
            and (spec.le is None or x <= spec.le) and (spec.lt is None or x < spec.lt))


def _numbers(v: float, spec, integer: bool):
    """Candidate replacements of a number, nearest first."""
    if integer:
        cands = [v + 1, v - 1, v + 2, v * 2]
    else:
        step = abs(v) * 0.1 or 0.05
        cands = [v + step, v - step, v + 0.5 * step, v * 0.5, v + 1.0]
    return [c for c in cands if c != v and _bounded(c, spec)]


def _registered_names() -> list[str]:
    """Names a free string key may hold: registered detectors, estimators and trackers."""
    from trustloc.detectors.factory import detector_names
    from trustloc.estimators import available_estimators

    return list(dict.fromkeys([*detector_names(), *available_estimators(), "magd",
                               "gd_fixed"]))


def candidates(leaf, root=None):
    """Other valid values for a leaf, in order of preference."""
    spec, v = leaf.spec, leaf.value
    if isinstance(v, dict):           # a free table (simulate's [sweep]): sweep a count
        return [{"runs": [1, 2]}, {"n_runs": [1, 2]}]
    opt, tp = _is_optional(spec.type)
    origin = typing.get_origin(tp)
    if spec.choices is not None:
        return [c for c in spec.choices if c != v]
    if v is None:
        if tp is str:
            return ["changed"]
        lo = spec.ge if spec.ge is not None else (spec.gt + 1 if spec.gt is not None else 1)
        if tp in (int, float):
            return [tp(lo + 1)]
        if tp is tuple or origin is tuple:
            return [(float(lo + 100),) * (spec.length or 1)]
        return []
    if tp is bool:
        return [not v]
    if tp in (int, float):
        return _numbers(v, spec, integer=tp is int or spec.integer)
    if tp is str:
        return [v + "_changed"] + [n for n in _registered_names() if n != v]
    if tp is tuple or origin is tuple:
        v = tuple(v)
        out = []
        if spec.item_choices is not None:
            others = [c for c in spec.item_choices if c not in v]
            if others and spec.length is None:
                out.append(v + (others[0],))
            if len(v) > 1 and spec.length is None:
                out.append(v[:-1])
            if others and v:
                out.append(v[:-1] + (others[0],))
            return out
        if not v:
            return []
        args = [a for a in typing.get_args(tp) if a is not Ellipsis]
        item_tp = args[0] if args else type(v[-1])
        if item_tp in (int, float) and isinstance(v[-1], (int, float)):
            for c in _numbers(v[-1], spec, integer=item_tp is int or spec.integer):
                out.append(v[:-1] + (item_tp(c),))
            if len(v) > 1 and spec.length is None:
                out.append(v[:-1])
        elif isinstance(v[-1], str):
            if len(v) > 1 and spec.length is None:
                out.append(v[:-1])
            out.append(v[:-1] + (v[-1] + "_changed",))
            out += [v + (n,) for n in _registered_names() if n not in v]
        return out
    return []


def _perturb(cfg, leaf):
    """(new value, new config) for the first candidate the schema accepts, else None."""
    for c in candidates(leaf):
        try:
            new = with_overrides(cfg, sets={leaf.path: c})
        except ConfigError:
            continue
        return c, new
    return None


def _equal(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, (tuple, list)) and isinstance(b, (tuple, list)):
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    return a == b


#: the package's experiments (test fixtures and plug-ins registered by other test files are
#: not trustloc's to check here)
EXPERIMENTS = sorted(k for k, c in all_experiments(include_hidden=True).items()
                     if c.__module__.startswith("trustloc."))


@pytest.mark.parametrize("exp_id", EXPERIMENTS)
def test_every_leaf_key_reaches_run_cell(exp_id, monkeypatch):
    exp = get(exp_id)
    assert exp.config_class is not None, f"{exp_id} has no configuration tree"
    base = exp.config(quick=True)
    _, base_keys = sweep.plan_cells(exp, base, seed=0, quick=True)
    seen = []
    monkeypatch.setattr(type(exp), "run_cell",
                        lambda self, cell, rng, config: seen.append(config) or [])
    leaves = list(iter_leaves(base))
    assert leaves, exp_id
    stuck, unchanged = [], []
    for leaf in leaves:
        got = _perturb(base, leaf)
        if got is None:
            if not leaf.inert:
                stuck.append(leaf.path)
            continue
        value, cfg = got
        assert _equal(get_path(cfg, leaf.path), value), leaf.path
        try:
            cells, keys = sweep.plan_cells(exp, cfg, seed=0, quick=True)
        except ConfigError:
            continue     # a grid the experiment refuses (e.g. p_a above r_a): not runnable
        if leaf.inert:
            continue
        if not cells or set(keys) & set(base_keys):
            unchanged.append(leaf.path)
            continue
        seen.clear()
        sweep._run_cell_task(exp_id, 0, cells[0], 0, type(exp).__module__, cfg)
        assert len(seen) == 1 and seen[0] == cfg, leaf.path
        assert _equal(get_path(seen[0], leaf.path), value), leaf.path
    assert not stuck, f"{exp_id}: no valid other value found for {stuck}"
    assert not unchanged, f"{exp_id}: cell keys did not change for {unchanged}"


def test_candidates_cover_the_field_kinds():
    """The value generator itself: choices, bounds, tuples, optionals."""
    from dataclasses import dataclass

    from trustloc.config import Config, param

    @dataclass(frozen=True)
    class K(Config):
        a: float = param(1.0, le=1.0, doc="at its upper bound")
        b: str = param("x", choices=("x", "y"))
        c: tuple[int, ...] = param((1, 2), ge=1)
        d: str | None = param(None)
        e: bool = param(True)

    got = {leaf.path: _perturb(K(), leaf) for leaf in iter_leaves(K())}
    assert got["a"][0] < 1.0
    assert got["b"][0] == "y"
    assert got["c"][0] == (1, 3)
    assert got["d"][0] == "changed"
    assert got["e"][0] is False
