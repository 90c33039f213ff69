"""Declared constraints for configuration dataclasses.

Every parameter set of trustloc (error models, estimator, detector and attack parameters,
scenarios, experiment configurations) is a frozen dataclass deriving from :class:`Config`
whose fields are declared with :func:`param`. A field's constraints — its range, its
choices, whether it must be an integer, whether it names a *reading* of an ambiguous passage
of the paper — are data in the field's metadata, so that validation, the TOML round trip,
the documentation's configuration reference and the tests all read the same declaration::

    @dataclass(frozen=True)
    class TADParams(Config):
        threshold: float = param(0.95, ge=0.0, le=1.0, doc="confidence threshold ε^t")
        cdf_reading: str = param("one_sided", choices=("one_sided", "two_sided"),
                                 reading=True, doc="one- or two-sided CDF of alg:TDAD")

Constraints between fields are data as well: ``__relations__ = (("sigma_max", ">=",
"sigma_min"),)``. Validation runs on construction and raises
:class:`~trustloc.errors.ConfigError` naming the field, what was expected and what came.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import types
import typing
from dataclasses import MISSING
from functools import cache
from typing import Any, ClassVar

from ..errors import ConfigError

__all__ = ["Config", "param", "field_spec", "FieldSpec", "check_value", "resolve_hints"]

#: magnitude bounds of every number of a configuration (see :func:`check_value`): lengths
#: (unit "m") within 1e9 m, any other number within 1e100 and, unless 0, above 1e-100
MAX_ABS_M = 1e9
MAX_ABS = 1e100
MIN_ABS = 1e-100

_OPS = {
    ">=": (lambda a, b: a >= b, ">="),
    ">": (lambda a, b: a > b, ">"),
    "<=": (lambda a, b: a <= b, "<="),
    "<": (lambda a, b: a < b, "<"),
}


def param(default: Any = MISSING, *, default_factory: Any = MISSING, doc: str = "",
          ge: float | None = None, gt: float | None = None, le: float | None = None,
          lt: float | None = None, choices: tuple | None = None, integer: bool = False,
          reading: bool = False, unit: str | None = None, length: int | None = None,
          item_choices: tuple | None = None, inert: str | None = None,
          unique: bool = False, min_length: int | None = None,
          includes: tuple | None = None) -> Any:
    """A dataclass field with declared constraints.

    Parameters
    ----------
    default, default_factory
        As for :func:`dataclasses.field`.
    doc : str
        One-line description (shown by ``trustloc config show`` and the reference).
    ge, gt, le, lt : float, optional
        Bounds of a number (for a tuple of numbers: of every item).
    choices : tuple, optional
        The allowed values.
    integer : bool
        The value must be an integer (bool excluded).
    reading : bool
        The field chooses a reading of an ambiguous passage of the paper (listed in
        ``docs/reproduction.md``).
    unit : str, optional
        Unit of the value ("m", "s", "dB", ...).
    length : int, optional
        Required length of a tuple value.
    item_choices : tuple, optional
        The allowed values of every item of a tuple value.
    inert : str, optional
        Why changing this key cannot change a result (e.g. a label); the key-coverage test
        accepts such keys without a change of the cell key.
    unique : bool
        A tuple value must not repeat an item.
    min_length : int, optional
        Least length of a tuple value (1: not empty).
    includes : tuple, optional
        Items a tuple value must contain (e.g. the "none" baseline of a comparison).
    """
    meta = {"doc": doc, "ge": ge, "gt": gt, "le": le, "lt": lt, "choices": choices,
            "integer": integer, "reading": reading, "unit": unit, "length": length,
            "item_choices": item_choices, "inert": inert, "unique": unique,
            "min_length": min_length, "includes": includes}
    kw: dict[str, Any] = {"metadata": {"trustloc": meta}}
    if default_factory is not MISSING:
        kw["default_factory"] = default_factory
    elif default is not MISSING:
        if isinstance(default, (list, dict, set)):
            raise TypeError("param(): use a tuple or default_factory for mutable defaults")
        kw["default"] = default
    return dataclasses.field(**kw)


@dataclasses.dataclass(frozen=True)
class FieldSpec:
    """The declared type and constraints of one field."""

    name: str
    type: Any
    doc: str = ""
    ge: float | None = None
    gt: float | None = None
    le: float | None = None
    lt: float | None = None
    choices: tuple | None = None
    integer: bool = False
    reading: bool = False
    unit: str | None = None
    length: int | None = None
    item_choices: tuple | None = None
    inert: str | None = None
    unique: bool = False
    min_length: int | None = None
    includes: tuple | None = None

    @property
    def constraints(self) -> dict:
        """The declared constraints that are set (for docs and tests)."""
        keys = ("ge", "gt", "le", "lt", "choices", "integer", "length", "item_choices",
                "unique", "min_length", "includes")
        return {k: getattr(self, k) for k in keys
                if getattr(self, k) not in (None, False)}

    def describe(self) -> str:
        """What a value must be, in words (used in error messages)."""
        kind = _type_words(self.type, self)
        parts = [kind]
        lo = (f">= {self.ge:g}" if self.ge is not None else
              f"> {self.gt:g}" if self.gt is not None else None)
        hi = (f"<= {self.le:g}" if self.le is not None else
              f"< {self.lt:g}" if self.lt is not None else None)
        rng = " and ".join(x for x in (lo, hi) if x)
        if rng:
            parts.append(rng)
        if self.choices is not None:
            parts = [f"one of {list(self.choices)}"]
        if self.item_choices is not None:
            parts.append(f"with items from {list(self.item_choices)}")
        if self.length is not None:
            parts.append(f"of length {self.length}")
        if self.min_length is not None:
            parts.append(f"of at least {self.min_length} item(s)")
        if self.unique:
            parts.append("without repeats")
        if self.includes:
            parts.append(f"including {list(self.includes)}")
        return " ".join(parts)


def resolve_hints(cls) -> dict[str, Any]:
    """Type hints of a dataclass with string annotations resolved (cached per class)."""
    return _hints(cls)


@cache
def _hints(cls) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def field_spec(cls, f: dataclasses.Field) -> FieldSpec:
    """The :class:`FieldSpec` of field ``f`` of dataclass ``cls``."""
    return _specs(cls)[f.name]


@cache
def _specs(cls) -> dict[str, FieldSpec]:
    """Every field's :class:`FieldSpec`, computed once per class."""
    hints = resolve_hints(cls)
    return {f.name: FieldSpec(name=f.name, type=hints[f.name],
                              **dict(f.metadata.get("trustloc", {})))
            for f in dataclasses.fields(cls)}


@cache
def _field_plan(cls) -> tuple:
    """(name, spec, optional, inner type, is-tuple) of every init field, once per class."""
    plan = []
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        spec = _specs(cls)[f.name]
        opt, tp = _is_optional(spec.type)
        plan.append((f.name, spec, tp, tp is tuple or typing.get_origin(tp) is tuple))
    return tuple(plan)


@cache
def _origin(tp):
    return typing.get_origin(tp)


@cache
def _is_optional(tp) -> tuple[bool, Any]:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) < len(typing.get_args(tp)):
            return True, (args[0] if len(args) == 1 else typing.Union[tuple(args)])  # noqa: UP007
    return False, tp


def _type_words(tp, spec: FieldSpec | None = None) -> str:
    opt, inner = _is_optional(tp)
    if opt:
        return f"{_type_words(inner, spec)} or none"
    origin = typing.get_origin(inner)
    if inner is bool:
        return "a boolean"
    if inner is int or (spec is not None and spec.integer and inner is not tuple):
        return "an integer"
    if inner is float:
        return "a number"
    if inner is str:
        return "a string"
    if inner is tuple or origin is tuple:
        args = typing.get_args(inner)
        item = _type_words(args[0]) if args else "value"
        return f"a list of {item.split(' ', 1)[-1]}s" if args else "a list"
    if isinstance(inner, type) and dataclasses.is_dataclass(inner):
        return f"a table ({inner.__name__})"
    return getattr(inner, "__name__", str(inner))


def _bad(owner: str, name: str, expected: str, got) -> ConfigError:
    return ConfigError(f"The {name!r} parameter of {owner} must be {expected}. "
                       f"Got {got!r} instead.")


def _check_number(v, spec: FieldSpec, owner: str, name: str, integer: bool):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or (
            integer and not isinstance(v, int)):
        import numpy as np

        if not (isinstance(v, (np.integer, np.floating)) and not isinstance(v, np.bool_)
                and (not integer or isinstance(v, np.integer))):
            raise _bad(owner, name, spec.describe(), v)
    # a TOML integer has no size limit: beyond 64 bits it cannot be a count or a float
    if isinstance(v, int) and not -2**63 <= v < 2**63:
        raise _bad(owner, name, f"{spec.describe()} (within 64-bit integers)",
                   f"an integer of {len(str(abs(v)))} digits")
    if not math.isfinite(float(v)):
        raise _bad(owner, name, f"{spec.describe()} (finite)", v)
    # sizes that no computation can use: a length beyond 1e9 m, any number beyond 1e100
    # or (other than 0) below 1e-100 (their products and squares overflow or vanish)
    a = abs(float(v))
    big = MAX_ABS_M if spec.unit == "m" else MAX_ABS
    if a > big or (0 < a < MIN_ABS and not isinstance(v, int)):
        lim = (f"|value| <= {big:g}" + ("" if isinstance(v, int) else
                                         f" and, unless 0, >= {MIN_ABS:g}"))
        raise _bad(owner, name, f"{spec.describe()} ({lim})", v)
    for key, op in (("ge", ">="), ("gt", ">"), ("le", "<="), ("lt", "<")):
        bound = getattr(spec, key)
        if bound is not None and not _OPS[op][0](float(v), bound):
            raise _bad(owner, name, spec.describe(), v)


def check_value(value, spec: FieldSpec, owner: str, name: str | None = None) -> None:
    """Check ``value`` against ``spec``; raise :class:`ConfigError` naming ``name``."""
    name = name or spec.name
    opt, tp = _is_optional(spec.type)
    if value is None:
        if opt:
            return
        raise _bad(owner, name, spec.describe(), value)
    if spec.choices is not None:
        if value not in spec.choices:
            raise _bad(owner, name, f"one of {list(spec.choices)}", value)
        return
    origin = _origin(tp)
    if tp is bool:
        if not isinstance(value, bool):
            import numpy as np

            if not isinstance(value, np.bool_):
                raise _bad(owner, name, "a boolean", value)
        return
    if tp in (int, float):
        _check_number(value, spec, owner, name, integer=tp is int or spec.integer)
        return
    if tp is str:
        if not isinstance(value, str):
            raise _bad(owner, name, "a string", value)
        return
    if tp is tuple or origin is tuple:
        if not isinstance(value, tuple):
            raise _bad(owner, name, spec.describe(), value)
        if spec.length is not None and len(value) != spec.length:
            raise _bad(owner, name, spec.describe(), value)
        if spec.min_length is not None and len(value) < spec.min_length:
            raise _bad(owner, name, spec.describe(), value)
        if spec.unique and len(set(map(repr, value))) != len(value):
            raise _bad(owner, name, spec.describe(), value)
        if spec.includes and any(x not in value for x in spec.includes):
            raise _bad(owner, name, spec.describe(), value)
        args = [a for a in typing.get_args(tp) if a is not Ellipsis]
        item_tp = args[0] if args else Any
        for i, item in enumerate(value):
            if spec.item_choices is not None and item not in spec.item_choices:
                raise _bad(owner, f"{name}[{i}]", f"one of {list(spec.item_choices)}", item)
            if item_tp in (int, float):
                _check_number(item, spec, owner, f"{name}[{i}]",
                              integer=item_tp is int or spec.integer)
            elif item_tp is str and not isinstance(item, str):
                raise _bad(owner, f"{name}[{i}]", "a string", item)
        return
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        if not isinstance(value, tp):
            raise _bad(owner, name, f"a {tp.__name__}", type(value).__name__)
        return
    # other annotations (Any, callables, arrays): not checked here


def _declared_params(cls) -> list[tuple[str, Any, dict, Any]]:
    """``(name, annotation, trustloc metadata, default)`` of every :func:`param` of ``cls``:
    the inherited dataclass fields first, then its own (in the order a dataclass takes)."""
    out: dict[str, tuple] = {}
    for base in reversed(cls.__mro__[1:]):
        for f in getattr(base, "__dataclass_fields__", {}).values():
            if "trustloc" in f.metadata:
                out[f.name] = (f.name, f.type, f.metadata["trustloc"], f)
    if "__dataclass_fields__" in cls.__dict__:          # already a dataclass: its fields
        for f in cls.__dataclass_fields__.values():
            if "trustloc" in f.metadata:
                out.pop(f.name, None)
                out[f.name] = (f.name, f.type, f.metadata["trustloc"], f)
        return list(out.values())
    own = cls.__dict__.get("__annotations__", {})
    for name, ann in own.items():
        f = cls.__dict__.get(name)
        if isinstance(f, dataclasses.Field) and "trustloc" in f.metadata:
            out.pop(name, None)
            out[name] = (name, ann, f.metadata["trustloc"], f)
    return list(out.values())


def _default_words(f: dataclasses.Field) -> str:
    if f.default is not MISSING:
        v = f.default
        if dataclasses.is_dataclass(v):
            return f"a {type(v).__name__}"
        return f"``{v!r}``"
    if f.default_factory is not MISSING:
        fac = f.default_factory
        return f"a {getattr(fac, '__name__', 'new value')}()"
    return "required"


def document_fields(cls) -> None:
    """Give ``cls`` a numpydoc ``Attributes`` section generated from its :func:`param`
    declarations (their ``doc``, unit, default and reading flag), unless its docstring has
    one written by hand. Every field is documented once, where it is declared."""
    doc = cls.__dict__.get("__doc__")
    if doc is None:
        return
    if "\nAttributes\n" in inspect.cleandoc(doc) or inspect.cleandoc(doc).startswith(
            "Attributes\n"):
        return
    params = _declared_params(cls)
    if not params:
        return
    lines = ["", "Attributes", "----------"]
    for name, ann, meta, f in params:
        tp = ann if isinstance(ann, str) else getattr(ann, "__name__", str(ann))
        lines.append(f"{name} : {tp}")
        text = meta.get("doc") or ""
        extra = []
        if meta.get("unit"):
            extra.append(f"in {meta['unit']}")
        extra.append(f"default {_default_words(f)}")
        if meta.get("reading"):
            extra.append("a reading of an ambiguous passage of the paper")
        tail = "; ".join(extra)
        body = (text.rstrip(".") + ". " if text else "") + tail[:1].upper() + tail[1:] + "."
        lines.append(f"    {body}")
    cls.__doc__ = inspect.cleandoc(doc) + "\n" + "\n".join(lines) + "\n"


class Config:
    """Base class of trustloc's configuration dataclasses (validated on construction).

    Subclasses are ``@dataclass(frozen=True)`` classes whose fields use :func:`param`.
    ``__relations__`` lists cross-field constraints as ``(field, op, other_field)`` with
    ``op`` one of ``>=, >, <=, <``. A subclass that needs more (a derived default, say)
    defines ``__post_init__`` and calls ``super().__post_init__()`` first.
    """

    __relations__: ClassVar[tuple] = ()

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        document_fields(cls)

    def __post_init__(self):
        cls = type(self)
        owner = cls.__name__
        for name, spec, tp, is_tuple in _field_plan(cls):
            value = getattr(self, name)
            # lists from TOML/JSON become tuples (configs are frozen and hashable)
            if isinstance(value, list) and is_tuple:
                value = tuple(value)
                object.__setattr__(self, name, value)
            # an int where a float is declared is a float (TOML writes 3 for 3.0)
            if tp is float and isinstance(value, int) and not isinstance(value, bool):
                value = float(value)
                object.__setattr__(self, name, value)
            check_value(value, spec, owner)
        for a, op, b in cls.__relations__:
            va, vb = getattr(self, a), getattr(self, b)
            if va is None or vb is None:
                continue
            if not _OPS[op][0](va, vb):
                raise _bad(owner, a, f"{op} {b}={vb!r}", va)
