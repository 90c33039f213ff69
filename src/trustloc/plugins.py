"""One registration mechanism for detectors, estimators, trackers, attacks and experiments.

A plug-in adds a component under a name without editing trustloc, either from code::

    from trustloc.detectors import Detector
    from trustloc.plugins import register_detector

    @register_detector("three_sigma")
    class ThreeSigma(Detector):
        ...

or from an installed package that declares an entry point in the ``trustloc.plugins``
group of its ``pyproject.toml``::

    [project.entry-points."trustloc.plugins"]
    three_sigma = "my_package.detectors"          # a module: importing it registers
    extras = "my_package:register_all"            # a callable: calling it registers

Entry points are discovered once per process, lazily, by the first lookup of any kind
(:func:`trustloc.detectors.make_detector`, :func:`trustloc.detectors.available_detectors`,
:func:`trustloc.estimators.estimate` with a method it does not know, :class:`trustloc.Localizer`,
the attack modes of :class:`trustloc.attacks.AttackConfig`, the experiment registry), so the
worker processes of a sweep (spawned, or on a Dask cluster) see the same plug-ins as the
parent. An entry point whose import or call fails is left out with one
:class:`PluginWarning` naming it and the error (in the main process), and every "unknown
name" error of a lookup lists the plug-ins that failed to load — a broken plug-in is never
silently missing.

Kinds and what a registered object must be (``docs/guide/plugins.md``):

* ``detector`` — a :class:`~trustloc.detectors.base.Detector` subclass (or a factory
  returning one); ``make_detector(name, **params)`` calls it with ``params``.
* ``estimator`` — a static estimator ``fn(anchor_pos_m, range_m, *, mask, sigma_m, x0,
  params) -> Estimate`` for ``estimate(method=name)`` and ``Localizer(name)``.
* ``tracker`` — an object with ``init(batch, params) -> state`` and ``step(state, links,
  params, *, reputation, mu_f_m, sigma_f_m) -> (Estimate, state)`` for ``Localizer(name)``.
* ``attack`` — an attack mode: an object with ``falsify(config, anchor_pos_m, range_m,
  sigma_p_m, active, rng) -> (pos_m, range_m or None, sigma_p_m)`` and optionally
  ``falsify_ranges(config, range_m, active, rng) -> range_m`` (per receiver), for
  ``AttackConfig(mode=name)``.
* ``experiment`` — an :class:`~trustloc.experiments.base.Experiment` subclass (its ``id``
  is the name) for ``trustloc run``.

Check a plug-in with :mod:`trustloc.testing` (``check_detector``, ``check_estimator``,
``check_experiment``).
"""

from __future__ import annotations

import importlib.metadata
import inspect
import threading
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from .errors import ConfigError

__all__ = [
    "ENTRY_POINT_GROUP",
    "KINDS",
    "PluginWarning",
    "Registry",
    "failed_plugins",
    "load_plugins",
    "loaded_plugins",
    "register_attack",
    "register_detector",
    "register_estimator",
    "register_experiment",
    "register_tracker",
    "registry",
    "builtin",
]

#: the entry-point group scanned for installed plug-ins
ENTRY_POINT_GROUP = "trustloc.plugins"
#: the kinds of component a plug-in can register
KINDS = ("detector", "estimator", "tracker", "attack", "experiment")


class PluginWarning(UserWarning):
    """A ``trustloc.plugins`` entry point could not be loaded (it is left out)."""


@dataclass(frozen=True)
class Entry:
    """One registration: the object, the keyword options it was registered with, where it
    came from (the entry point's name, else the defining module) and whether it is one of
    trustloc's own components (``builtin``)."""

    name: str
    obj: Any
    origin: str
    options: dict
    builtin: bool = False


class Registry:
    """Names of one kind of component (``detector``, ``estimator``, ...), built-ins included.

    trustloc's own components register here where they are defined, exactly as plug-ins do
    (with ``builtin=True``); this module imports none of them. The first lookup of a kind
    (:meth:`get`, :meth:`entry`, :meth:`names`, ``in``) imports the kind's home module,
    whose import registers the built-ins, then loads the installed plug-ins
    (:func:`load_plugins`, once per process) — the built-ins are the entry points trustloc
    declares for itself.

    Parameters
    ----------
    kind : str
    home : str, optional
        The module whose import registers the built-ins of this kind (``"module:function"``:
        and then the call of that function of it).
    namespace : str, optional
        Another kind that shares this kind's names (an estimator and a tracker are both a
        ``Localizer`` method, so neither may take the other's name).
    lazy_home : bool
        A registration does not import the home (the experiments: a worker process imports
        only the module of its experiment); a plug-in's name that a built-in takes later is
        refused then, as registered twice.
    """

    def __init__(self, kind: str, home: str | None = None, namespace: str | None = None,
                 lazy_home: bool = False):
        self.kind = kind
        self.home = home
        self.namespace = namespace
        self.lazy_home = lazy_home
        self._entries: dict[str, Entry] = {}
        self._home_loaded = home is None

    def _load_home(self) -> None:
        if not self._home_loaded:
            self._home_loaded = True
            module, _, func = self.home.partition(":")
            mod = importlib.import_module(module)
            if func:
                getattr(mod, func)()

    def reserved(self) -> tuple[str, ...]:
        """The names a plug-in registration may not take: this kind's built-ins and every
        name of the kind that shares its namespace."""
        self._load_home()
        names = [n for n, e in self._entries.items() if e.builtin]
        if self.namespace is not None:
            other = _REGISTRIES[self.namespace]
            other._load_home()
            names += [n for n in other._entries if n not in names]
        return tuple(names)

    def _loaded_builtins(self) -> tuple[str, ...]:
        return tuple(n for n, e in self._entries.items() if e.builtin)

    def add(self, name: str, obj: Any, *, builtin: bool = False, **options) -> Any:
        """Register ``obj`` under ``name``; return ``obj``.

        Raises
        ------
        ConfigError
            ``name`` is not a non-empty string, is a built-in name, or is already registered
            for another object (registering the same object again is a no-op).
        """
        if not isinstance(name, str) or not name.strip():
            raise ConfigError(f"The 'name' of a {self.kind} registration must be a non-empty "
                              f"string. Got {name!r} instead.")
        origin = _CURRENT.origin or getattr(obj, "__module__", None) or "?"
        old = self._entries.get(name)
        if old is not None and _same(old.obj, obj):
            return obj
        if not builtin and name in (self._loaded_builtins() if self.lazy_home
                                    else self.reserved()):
            raise ConfigError(f"{self.kind} name {name!r} (registered by {origin}) is taken "
                              f"by a built-in trustloc component or another kind's "
                              f"registration; choose another name")
        if old is not None:
            raise ConfigError(f"{self.kind} name {name!r} is registered twice: by "
                              f"{old.origin} and by {origin}")
        self._entries[name] = Entry(name, obj, origin, dict(options), builtin)
        return obj

    def remove(self, name: str) -> None:
        """Forget the plug-in registration ``name`` (tests; unknown names and built-ins are
        ignored)."""
        e = self._entries.get(name)
        if e is not None and not e.builtin:
            del self._entries[name]

    def entry(self, name: str) -> Entry | None:
        """The :class:`Entry` registered under ``name`` (built-ins and plug-ins loaded
        first), or None."""
        self._load_home()
        e = self._entries.get(name) if isinstance(name, str) else None
        if e is None or not e.builtin:
            load_plugins()
            e = self._entries.get(name) if isinstance(name, str) else None
        return e

    def get(self, name: str, default: Any = None) -> Any:
        """The object registered under ``name`` (plug-ins loaded first), or ``default``."""
        e = self.entry(name)
        return default if e is None else e.obj

    def names(self, *, builtin: bool | None = None) -> list[str]:
        """Registered names: all of them, only the built-ins (``builtin=True``) or only the
        plug-ins' (``builtin=False``). The built-ins come first, the paper's components
        before those beyond it (registered with ``paper=False``), each group in
        registration order; then the plug-ins in registration order."""
        self._load_home()
        if builtin is not True:
            load_plugins()
        es = self._entries.values()
        # the built-ins of the paper first, then those beyond it (``paper=False``)
        own = sorted((e for e in es if e.builtin), key=lambda e: not e.options.get("paper", True))
        return ([e.name for e in own] if builtin is not False else []) + \
            ([e.name for e in es if not e.builtin] if builtin is not True else [])

    def entries(self, *, builtin: bool | None = None) -> list[Entry]:
        """The :class:`Entry` of every name of :meth:`names` (same filter and order)."""
        return [self._entries[n] for n in self.names(builtin=builtin)]

    def registered(self, name: str) -> Any:
        """The object under ``name`` *without* loading anything (None when absent)."""
        e = self._entries.get(name)
        return None if e is None else e.obj

    def __contains__(self, name) -> bool:
        return self.entry(name) is not None


def _same(a, b) -> bool:
    """The same object, or the same class/function defined again (a module imported under
    two names, e.g. a script's ``__main__`` and its re-import in a spawned worker)."""
    if a is b:
        return True
    return (getattr(a, "__qualname__", None) is not None
            and getattr(a, "__qualname__", None) == getattr(b, "__qualname__", None)
            and getattr(a, "__module__", None) in ("__main__", "__mp_main__")
            and getattr(b, "__module__", None) in ("__main__", "__mp_main__"))


_REGISTRIES: dict[str, Registry] = {
    "detector": Registry("detector", "trustloc.detectors"),
    "estimator": Registry("estimator", "trustloc.estimators", namespace="tracker"),
    "tracker": Registry("tracker", "trustloc.estimators.magd", namespace="estimator"),
    "attack": Registry("attack", "trustloc.attacks"),
    "experiment": Registry("experiment", "trustloc.experiments.catalog:load_builtins",
                           lazy_home=True),
}


def registry(kind: str) -> Registry:
    """The :class:`Registry` of ``kind`` (one of :data:`KINDS`)."""
    try:
        return _REGISTRIES[kind]
    except KeyError:
        raise ConfigError(f"The 'kind' parameter of registry must be one of {list(KINDS)}. "
                          f"Got {kind!r} instead.") from None


# ---------------------------------------------------------------------------- decorators
def _decorator(kind: str, name, options: dict, default_name: Callable[[Any], str] | None,
               builtin: bool = False):
    reg = registry(kind)

    def deco(obj):
        n = name
        if n is None and default_name is not None:
            n = default_name(obj)
        if n is None:
            raise ConfigError(f"register_{kind}: give a name (register_{kind}('my_name'))")
        reg.add(n, obj, builtin=builtin, **options)
        return obj

    return deco


def _attr_name(attr: str):
    def get(obj):
        # a class's own attribute: a Detector subclass inherits the base's name "none"
        v = vars(obj).get(attr) if inspect.isclass(obj) else getattr(obj, attr, None)
        return v if isinstance(v, str) and v else None

    return get


def register_detector(name: str | None = None):
    """Class decorator: register a detector under ``name`` (default: its ``name`` attribute).

    The object is a :class:`~trustloc.detectors.base.Detector` subclass or any callable
    returning a detector; ``make_detector(name, **params)`` returns ``obj(**params)``.
    Give the class a ``name`` attribute equal to the registered name (figures and tables
    label columns by the registered name).

    Examples
    --------
    >>> from trustloc.detectors import Detector
    >>> from trustloc.plugins import register_detector, registry
    >>> @register_detector("doc_example_detector")
    ... class Mine(Detector):
    ...     name = "doc_example_detector"
    >>> from trustloc.detectors import make_detector
    >>> type(make_detector("doc_example_detector")).__name__
    'Mine'
    >>> registry("detector").remove("doc_example_detector")
    """
    if callable(name) and not isinstance(name, str):   # used bare: @register_detector
        return _decorator("detector", None, {}, _attr_name("name"))(name)
    return _decorator("detector", name, {}, _attr_name("name"))


def builtin(kind: str, name: str | None = None, **options):
    """Decorator for trustloc's own components: register ``obj`` as a built-in of ``kind``
    (a name no plug-in may take) with ``options``.

    The options the lookups read: ``params`` (the parameter class; a detector's is the
    table of :class:`trustloc.experiments.DetectorsConfig` when ``doc`` is given too),
    ``doc``, and an estimator's ``takes_x0``, ``takes_sigma``, ``iterative``.
    """
    if kind in ("attack", "tracker"):     # registered as an instance, like plug-ins'
        def deco(obj):
            registry(kind).add(name, obj() if inspect.isclass(obj) else obj, builtin=True,
                               **options)
            return obj

        return deco
    default = _attr_name("name") if kind == "detector" else None
    return _decorator(kind, name, options, default, builtin=True)


def register_estimator(name: str, *, params: type | None = None, takes_x0: bool = True,
                       takes_sigma: bool = False):
    """Decorator: register a static estimator function under ``name``.

    ``fn(anchor_pos_m, range_m, *, mask=None, sigma_m=None, x0=None, params=None)`` returns
    a :class:`trustloc.types.Estimate` (``position_m (..., 3)``, ``status (...)``), batched
    over leading axes like the built-ins; it is then ``estimate(..., method=name)`` and
    ``Localizer(name)``.

    Parameters
    ----------
    name : str
    params : type, optional
        Its parameter class (a :class:`trustloc.config.Config`); default instance passed
        when the caller gives none.
    takes_x0 : bool
        The Localizer passes the previous estimate as ``x0`` (a warm start).
    takes_sigma : bool
        The Localizer passes the fitted per-link error spread as ``sigma_m``.
    """
    return _decorator("estimator", name, {"params": params, "takes_x0": takes_x0,
                                          "takes_sigma": takes_sigma}, None)


def register_tracker(name: str, *, params: type | None = None):
    """Decorator: register a tracker (an object or class with ``init`` and ``step``).

    ``init(batch, params) -> state`` and ``step(state, links, params, *, reputation,
    mu_f_m, sigma_f_m) -> (Estimate, state)`` (the protocol of MAGD,
    :func:`trustloc.estimators.magd.magd_step`); ``Localizer(name)`` runs it, with
    ``params`` (default ``params()``) as its parameters. A class is instantiated once with no
    argument.
    """
    def deco(obj):
        inst = obj() if inspect.isclass(obj) else obj
        for attr in ("init", "step"):
            if not callable(getattr(inst, attr, None)):
                raise ConfigError(f"register_tracker({name!r}): the tracker must have a "
                                  f"callable {attr!r}. Got {type(inst).__name__} instead.")
        registry("tracker").add(name, inst, params=params)
        return obj

    return deco


def register_attack(name: str):
    """Decorator: register an attack mode (an object or class with ``falsify``).

    ``falsify(config, anchor_pos_m, range_m, sigma_p_m, active, rng)`` returns the
    falsified ``(pos_m, range_m, sigma_p_m)`` (new arrays; ``range_m`` may be None, then
    return None in its place) where ``active``; an optional ``falsify_ranges(config, range_m,
    active, rng)`` falsifies the ranges each receiver measures. ``AttackConfig(mode=name)``
    accepts the name; the strategies (``random``, ``coordinated``, ``stalking``) and the rate
    apply unchanged. Draw from ``rng`` for every element (not only the active ones) so that
    the random stream does not depend on which messages are attacked.
    """
    def deco(obj):
        inst = obj() if inspect.isclass(obj) else obj
        if not callable(getattr(inst, "falsify", None)):
            raise ConfigError(f"register_attack({name!r}): the attack must have a callable "
                              f"'falsify'. Got {type(inst).__name__} instead.")
        registry("attack").add(name, inst)
        return obj

    return deco


def register_experiment(cls):
    """Class decorator: register an experiment class under its ``id``.

    The same as :func:`trustloc.experiments.register`.
    """
    if not getattr(cls, "id", ""):
        raise ConfigError(f"experiment class {cls.__name__} has no id")
    if not isinstance(getattr(cls, "config_class", None), type):
        raise ConfigError(f"experiment class {cls.__name__} ({cls.id!r}) has no config_class: "
                          f"an experiment declares its configuration tree (a Config "
                          f"dataclass; docs/guide/plugins.md)")
    registry("experiment").add(cls.id, cls, builtin=cls.__module__.startswith(
        "trustloc.experiments."))
    return cls


# ---------------------------------------------------------------------------- discovery
class _Current(threading.local):
    origin: str | None = None


_CURRENT = _Current()
_LOCK = threading.RLock()
_STATE = {"loaded": False, "loading": False}
_LOADED: dict[str, str] = {}
_FAILED: dict[str, str] = {}


def _entry_points():
    return list(importlib.metadata.entry_points(group=ENTRY_POINT_GROUP))


def _is_main_process() -> bool:
    import multiprocessing

    return multiprocessing.parent_process() is None


def _load_one(ep) -> None:
    obj = ep.load()
    if inspect.ismodule(obj):
        return                                   # importing it registered its components
    # a class is recognised by the kind its trustloc base class declares
    # (``Detector.plugin_kind = "detector"``, ``Experiment.plugin_kind = "experiment"``)
    kind = getattr(obj, "plugin_kind", None) if inspect.isclass(obj) else None
    if kind == "detector":
        name = _attr_name("name")(obj) or ep.name
        if registry("detector").registered(name) is not obj:
            register_detector(name)(obj)
        return
    if kind == "experiment":
        register_experiment(obj)
        return
    if callable(obj):
        obj()
        return
    raise TypeError(f"entry point {ep.value!r} is neither a module nor a callable "
                    f"(got {type(obj).__name__})")


def load_plugins(*, reload: bool = False) -> dict[str, str]:
    """Load every ``trustloc.plugins`` entry point (once per process).

    Parameters
    ----------
    reload : bool
        Scan the entry points again (new installs in a running process): entry points that
        failed are tried again, those already loaded are not loaded twice.

    Returns
    -------
    dict
        ``{entry point name: value}`` of the plug-ins loaded so far.

    Warns
    -----
    PluginWarning
        For each entry point that fails to import or to register (main process only; the
        failure is kept in :func:`failed_plugins` and named by lookup errors).
    """
    with _LOCK:
        if (_STATE["loaded"] and not reload) or _STATE["loading"]:
            return dict(_LOADED)
        _STATE["loading"] = True
        if reload:
            _FAILED.clear()
        try:
            try:
                eps = _entry_points()
            except Exception as exc:   # a broken metadata directory must not break trustloc
                _FAILED["<entry points>"] = f"{type(exc).__name__}: {exc}"
                eps = []
            seen = set()
            for ep in eps:
                key = f"{ep.name}={ep.value}"
                if key in seen or ep.name in _LOADED or ep.name in _FAILED:
                    continue
                seen.add(key)
                _CURRENT.origin = f"plug-in {ep.name!r} ({ep.value})"
                try:
                    _load_one(ep)
                except Exception as exc:
                    msg = f"{type(exc).__name__}: {exc}"
                    _FAILED[ep.name] = f"{ep.value}: {msg}"
                    if _is_main_process():
                        warnings.warn(f"trustloc plug-in {ep.name!r} ({ep.value}) could not "
                                      f"be loaded and is left out: {msg}", PluginWarning,
                                      stacklevel=3)
                else:
                    _LOADED[ep.name] = ep.value
                finally:
                    _CURRENT.origin = None
        finally:
            _STATE["loading"] = False
            _STATE["loaded"] = True
    return dict(_LOADED)


def loaded_plugins() -> dict[str, str]:
    """``{entry point name: value}`` of the plug-ins loaded (loads them first)."""
    return load_plugins()


def failed_plugins() -> dict[str, str]:
    """``{entry point name: "value: error"}`` of the plug-ins that failed to load."""
    load_plugins()
    return dict(_FAILED)


def failed_note() -> str:
    """`` (plug-ins that failed to load: ...)`` for error messages; empty when none."""
    if not _FAILED:
        return ""
    return " Plug-ins that failed to load: " + "; ".join(
        f"{k} ({v})" for k, v in sorted(_FAILED.items())) + "."


class NameChoices:
    """The allowed values of a name field: every name of a kind, built-ins and plug-ins.

    A read-only sequence for :func:`trustloc.config.param` ``choices=``: membership, length
    and iteration see the registrations at the time of the check, so
    ``AttackConfig(mode="my_mode")`` validates once a plug-in registered ``my_mode``.
    """

    def __init__(self, kind: str):
        self.kind = kind

    def _all(self) -> tuple:
        return tuple(registry(self.kind).names())

    def __contains__(self, v) -> bool:
        return isinstance(v, str) and v in registry(self.kind)

    def __iter__(self):
        return iter(self._all())

    def __len__(self) -> int:
        return len(self._all())

    def __getitem__(self, i):
        return self._all()[i]

    def __eq__(self, other) -> bool:
        return tuple(self) == tuple(other) if isinstance(other, (tuple, list, NameChoices)) \
            else NotImplemented

    def __hash__(self) -> int:
        return hash(self.kind)

    def __repr__(self) -> str:
        return repr(self._all())
