"""Configuration trees: to and from plain data and TOML, overrides by key path, fingerprints.

A configuration tree is a :class:`~trustloc.config.schema.Config` dataclass whose fields are
scalars, tuples or nested ``Config`` dataclasses. Its keys are dotted paths
(``scenario.tad.threshold``). Everything a user writes (a TOML file, ``--set key=VALUE``)
goes through :func:`from_dict`, which rejects unknown keys with a "did you mean" hint and
names the key path, the expected type or range and the value found.
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import json
import tomllib
import typing
from pathlib import Path
from typing import Any

from .._text import plain_scalar
from ..errors import ConfigError
from .schema import FieldSpec, _is_optional, check_value, field_spec

__all__ = ["Leaf", "to_dict", "from_dict", "iter_leaves", "with_overrides", "parse_set",
           "load_toml", "to_toml", "fingerprint", "get_path", "merge_dicts", "flatten"]


@dataclasses.dataclass(frozen=True)
class Leaf:
    """One leaf key of a configuration tree (for docs, ``config show`` and tests)."""

    path: str
    type: Any
    default: Any
    value: Any
    spec: FieldSpec

    @property
    def doc(self) -> str:
        return self.spec.doc

    @property
    def reading(self) -> bool:
        return self.spec.reading

    @property
    def constraints(self) -> dict:
        return self.spec.constraints

    @property
    def inert(self) -> str | None:
        return self.spec.inert


def _is_config_type(tp) -> bool:
    return isinstance(tp, type) and dataclasses.is_dataclass(tp)


def _plain(v):
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return to_dict(v)
    if isinstance(v, (tuple, list)):
        return [_plain(x) for x in v]
    if hasattr(v, "item") and not isinstance(v, (str, bytes)):  # NumPy scalar
        return v.item()
    return v


def to_dict(cfg) -> dict:
    """The tree as nested plain dicts (tuples as lists), in field order."""
    return {f.name: _plain(getattr(cfg, f.name)) for f in dataclasses.fields(cfg) if f.init}


def _default_of(f: dataclasses.Field):
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
        return f.default_factory()  # type: ignore[misc]
    return dataclasses.MISSING


def iter_leaves(cfg, prefix: str = ""):
    """Yield a :class:`Leaf` for every leaf key of ``cfg`` (an instance or a class).

    For a class, the values are the defaults.
    """
    cls = cfg if isinstance(cfg, type) else type(cfg)
    inst = cfg if not isinstance(cfg, type) else None
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        spec = field_spec(cls, f)
        path = f"{prefix}{f.name}"
        default = _default_of(f)
        value = getattr(inst, f.name) if inst is not None else default
        _, tp = _is_optional(spec.type)
        if _is_config_type(tp) and (value is not None and value is not dataclasses.MISSING):
            yield from iter_leaves(value, prefix=f"{path}.")
        else:
            yield Leaf(path=path, type=spec.type, default=default, value=value, spec=spec)


def _hint(name: str, options) -> str:
    near = difflib.get_close_matches(name, list(options), n=1, cutoff=0.6)
    return f" (did you mean {near[0]!r}?)" if near else ""


def _coerce(value, spec: FieldSpec, path: str, owner: str, base):
    """Turn plain data into the field's type (nested tables into their dataclass)."""
    opt, tp = _is_optional(spec.type)
    if value is None:
        return None
    if opt and tp is not str and isinstance(value, str) and value.lower() == "none":
        return None        # TOML has no null: the word none switches an optional field off
    if _is_config_type(tp):
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            return value
        if not isinstance(value, dict):
            raise ConfigError(f"config key {path!r} must be a table ({tp.__name__}). "
                              f"Got {value!r} instead.")
        start = base if isinstance(base, tp) else None
        return _build(tp, value, f"{path}.", start)
    if isinstance(value, list):
        value = tuple(value)
    try:   # a TOML integer has no size limit; float() of a 400-digit one overflows
        if tp is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if (tp is tuple or typing.get_origin(tp) is tuple) and isinstance(value, tuple):
            args = [a for a in typing.get_args(tp) if a is not Ellipsis]
            if args and args[0] is float:
                value = tuple(float(x) if isinstance(x, int) and not isinstance(x, bool)
                              else x for x in value)
    except OverflowError:
        raise ConfigError(f"config key {path!r} must be {spec.describe()} (a finite "
                          f"number). Got an integer too large for a float instead.") from None
    try:
        check_value(value, spec, owner, spec.name)
    except ConfigError as exc:
        got = repr(value)
        if len(got) > 80:   # a huge integer or a long list: the start is enough to find it
            got = f"{got[:60]}... ({len(got)} characters)"
        import re

        # the check's own words, which may add a bound (64-bit, finite, magnitude)
        m = re.search(r" must be (.*)\. Got ", str(exc))
        what = m.group(1) if m and m.group(1).startswith(spec.describe()) else spec.describe()
        raise ConfigError(f"config key {path!r} must be {what}. "
                          f"Got {got} instead.") from None
    return value


def _build(cls, data: dict, prefix: str, base=None):
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    for k in data:
        if k not in fields:
            raise ConfigError(f"unknown config key {prefix + k!r}"
                              f"{_hint(k, fields)}; the keys of {prefix.rstrip('.') or 'the root'}"
                              f" are {sorted(fields)}")
    kwargs = {}
    for name, f in fields.items():
        spec = field_spec(cls, f)
        cur = getattr(base, name) if base is not None else _default_of(f)
        if name in data:
            kwargs[name] = _coerce(data[name], spec, prefix + name, cls.__name__, cur)
        elif cur is not dataclasses.MISSING:
            kwargs[name] = cur
    try:
        return cls(**kwargs)
    except ConfigError as exc:
        msg = str(exc)
        # "The 'x' parameter of Cls must ..." -> name the key path
        if msg.startswith("The '"):
            name = msg.split("'", 2)[1]
            rest = msg.split(" must ", 1)[1] if " must " in msg else msg
            raise ConfigError(f"config key {prefix + name.split('[')[0]!r} must {rest}") \
                from None
        raise ConfigError(f"{prefix.rstrip('.') or 'config'}: {msg}") from None
    except TypeError as exc:
        raise ConfigError(f"{prefix.rstrip('.') or 'config'}: {exc}") from None


def from_dict(cls, data: dict, *, base=None):
    """Build a ``cls`` tree from plain data, on top of ``base`` (default: the defaults).

    Keys absent from ``data`` keep ``base``'s value. Unknown keys, wrong types and values out
    of range raise :class:`ConfigError` naming the dotted key path.
    """
    if not isinstance(data, dict):
        raise ConfigError(f"a configuration must be a table of keys. Got {data!r} instead.")
    return _build(cls, data, "", base)


def flatten(table: dict, prefix: str = "") -> dict:
    """``{"a": {"b": 1}}`` -> ``{"a.b": 1}``: dotted key paths of a nested table (any value
    that is not a table, a list included, ends its path)."""
    out: dict = {}
    for k, v in table.items():
        path = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, f"{path}."))
        else:
            out[path] = v
    return out


def merge_dicts(a: dict, b: dict) -> dict:
    """Deep merge: ``b``'s keys win; nested tables merge."""
    out = dict(a)
    for k, v in b.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge_dicts(out[k], v)
        else:
            out[k] = v
    return out


def _nest(path: str, value) -> dict:
    keys = path.split(".")
    if not all(keys):
        raise ConfigError(f"a config key path must be dotted names like 'a.b.c'. "
                          f"Got {path!r} instead.")
    d: Any = value
    for k in reversed(keys):
        d = {k: d}
    return d


def with_overrides(cfg, overrides: dict | None = None, sets: dict[str, Any] | None = None):
    """A copy of ``cfg`` with a nested ``overrides`` table and dotted-path ``sets`` applied."""
    data: dict = {}
    if overrides:
        data = merge_dicts(data, overrides)
    for path, v in (sets or {}).items():
        data = merge_dicts(data, _nest(path, v))
    return from_dict(type(cfg), data, base=cfg) if data else cfg


def resolve(base, *, quick: dict | None = None, files=(), sets=None,
            section: str | None = None):
    """The one configuration path of every command: ``base`` (the defaults), then ``quick``
    (dotted-path overrides of a quick run), then the TOML ``files`` merged in order, then the
    ``sets``.

    Parameters
    ----------
    base : Config
        The starting tree (an experiment's or a command's defaults).
    quick : dict, optional
        ``{"a.b": value}`` overrides applied first (an experiment's ``--quick``).
    files : sequence of path or dict
        TOML files (or parsed tables), merged in order; an error names the file and line
        that set the key.
    sets : dict or sequence of str, optional
        Dotted-path overrides, ``{"a.b": value}`` or ``["a.b=VALUE", ...]`` (VALUE a TOML
        literal; ``none`` switches an optional field off), applied last.
    section : str, optional
        A file whose top-level table ``section`` is a table is read from that table
        (``[localize]`` in a file that configures several commands).

    Returns
    -------
    Config
        A tree of ``type(base)``.
    """
    cfg = base
    if quick:
        cfg = with_overrides(cfg, sets=dict(quick))
    loaded = [f if isinstance(f, dict) else load_toml(f) for f in files or ()]
    if section is not None:
        loaded = [t[section] if isinstance(t.get(section), dict) else t for t in loaded]
    table: dict = {}
    for t in loaded:
        table = merge_dicts(table, t)
    if table:
        try:
            cfg = with_overrides(cfg, overrides=table)
        except ConfigError as exc:      # name the file and line that set the key
            raise in_files(exc, loaded) from None
    if sets:
        if not isinstance(sets, dict):
            sets = dict(parse_set(s) for s in sets)
        cfg = with_overrides(cfg, sets=sets)
    return cfg


def get_path(cfg, path: str):
    """The value at a dotted key path."""
    v = cfg
    for k in path.split("."):
        if not dataclasses.is_dataclass(v) or k not in {f.name for f in dataclasses.fields(v)}:
            raise ConfigError(f"unknown config key {path!r}")
        v = getattr(v, k)
    return v


def parse_set(text: str) -> tuple[str, Any]:
    """Parse ``path.to.key=VALUE`` with VALUE a TOML literal (a bare word is a string)."""
    if "=" not in text:
        raise ConfigError(f"'--set' takes KEY=VALUE (VALUE a TOML literal, e.g. "
                          f"scenario.tad.threshold=0.9 or ranging.log_base=\"10\"). "
                          f"Got {text!r} instead.")
    key, raw = text.split("=", 1)
    key, raw = key.strip(), raw.strip()
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except RecursionError:
        raise ConfigError(f"'--set {key}=...': the value is nested too deeply") from None
    except tomllib.TOMLDecodeError:
        if raw and all(c.isalnum() or c in "_-." for c in raw):
            value = raw
        else:
            raise ConfigError(f"'--set {text}': {raw!r} is not a TOML literal (quote "
                              f"strings, e.g. \"{raw}\")") from None
    return key, value


#: largest configuration file read (a configuration is a few kB; this stops a wrong file)
MAX_TOML_BYTES = 4 * 1024 * 1024


class TomlTable(dict):
    """A parsed TOML file: a plain ``dict`` that also knows its file and where each key is.

    Attributes
    ----------
    source : str
        The file's path.
    key_lines : dict
        Dotted key path (tables and leaves) -> 1-based line of its definition.
    """

    def __init__(self, data: dict, source: str = "", key_lines: dict | None = None):
        super().__init__(data)
        self.source = source
        self.key_lines = dict(key_lines or {})

    def line_of(self, path: str) -> int | None:
        """Line of ``path`` or of its longest defined prefix, or None."""
        parts = path.split(".")
        for n in range(len(parts), 0, -1):
            ln = self.key_lines.get(".".join(parts[:n]))
            if ln is not None:
                return ln
        return None


def _toml_key(text: str) -> str:
    parts = []
    for part in _split_dotted(text):
        part = part.strip()
        if len(part) >= 2 and part[0] == part[-1] and part[0] in "'\"":
            part = part[1:-1]
        parts.append(part)
    return ".".join(parts)


def _split_dotted(text: str) -> list[str]:
    out, cur, quote = [], "", None
    for c in text:
        if quote:
            cur += c
            if c == quote:
                quote = None
        elif c in "'\"":
            quote = c
            cur += c
        elif c == ".":
            out.append(cur)
            cur = ""
        else:
            cur += c
    out.append(cur)
    return out


def _key_lines(text: str) -> dict[str, int]:
    """Dotted key path -> line of its definition (a line-based scan, for messages only)."""
    lines: dict[str, int] = {}
    prefix = ""
    in_multi = None
    for n, raw in enumerate(text.splitlines(), start=1):
        s = raw.strip()
        if in_multi:
            if s.count(in_multi) % 2 == 1:
                in_multi = None
            continue
        if not s or s.startswith("#"):
            continue
        if s.startswith("["):
            inner = s.lstrip("[").split("]", 1)[0]
            prefix = _toml_key(inner)
            lines.setdefault(prefix, n)
            prefix += "."
            continue
        if "=" in s:
            key = _toml_key(s.split("=", 1)[0])
            lines.setdefault(prefix + key, n)
            for q in ('"""', "'''"):
                if s.count(q) % 2 == 1:
                    in_multi = q
    return lines


def in_files(exc: ConfigError, tables, skip=()) -> ConfigError:
    """``exc`` with ``FILE: line N:`` in front, where the key it names is set in ``tables``.

    ``tables`` are :func:`load_toml` results in merge order (the last one that sets a key
    wins, so it is the one named); keys in ``skip`` (``--set`` overrides, which come last)
    are not looked up. Returns ``exc`` itself when no file sets the key.
    """
    import re

    msg = str(exc)
    m = re.search(r"config key '([^']+)'", msg) or re.search(r"key '([^']+)'", msg)
    if m is None or m.group(1) in skip:
        return exc
    for t in reversed(list(tables)):
        if isinstance(t, TomlTable):
            ln = t.line_of(m.group(1))
            if ln is not None:
                return type(exc)(f"{t.source}: line {ln}: {msg}")
    return exc


def load_toml(path) -> TomlTable:
    """Read a TOML file; a one-line :class:`ConfigError` naming the file and line on error.

    Returns a :class:`TomlTable` (a dict that remembers the line of each key, so that a later
    error about a key can name its file and line: :func:`in_files`). An empty file is an
    empty table. Nothing in the file is evaluated: TOML is data.
    """
    p = Path(path)
    try:
        size = p.stat().st_size
        if size > MAX_TOML_BYTES:
            raise ConfigError(f"{p}: {size} bytes is not a configuration file (the limit is "
                              f"{MAX_TOML_BYTES} bytes)")
        raw = p.read_bytes()
    except OSError as exc:
        raise ConfigError(f"cannot read config file {str(p)!r}: "
                          f"{exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise ConfigError(f"{p}: line {line}: not a UTF-8 text file (byte {exc.start})") \
            from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: invalid TOML: {exc}") from None
    except RecursionError:   # arrays or tables nested thousands deep
        raise ConfigError(f"{p}: invalid TOML: nested too deeply to be a configuration") \
            from None
    return TomlTable(data, str(p), _key_lines(text))


def _toml_scalar(v) -> str:
    s = plain_scalar(v, "true", "false")
    if s is not None:
        return s
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_scalar(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_scalar(x)}" for k, x in v.items()) + " }"
    raise ConfigError(f"cannot write {type(v).__name__} {v!r} as TOML")


def to_toml(cfg, *, comments: bool = True) -> str:
    """The tree as TOML text (``None`` values are written as comments: "not set")."""
    if isinstance(cfg, dict):
        return _dict_toml(cfg, "")
    lines: list[str] = []
    _emit(cfg, "", lines, comments)
    return "\n".join(lines).strip() + "\n"


def _dict_toml(d: dict, prefix: str) -> str:
    lines = [f"{k} = {_toml_scalar(v)}" for k, v in d.items() if not isinstance(v, dict)]
    for k, v in d.items():
        if isinstance(v, dict):
            lines.append(f"\n[{prefix}{k}]")
            lines.append(_dict_toml(v, f"{prefix}{k}.").rstrip())
    return "\n".join(lines).strip() + "\n"


def _emit(cfg, prefix: str, lines: list[str], comments: bool):
    cls = type(cfg)
    tables = []
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        v = getattr(cfg, f.name)
        spec = field_spec(cls, f)
        if dataclasses.is_dataclass(v):
            tables.append((f.name, v, spec))
            continue
        if comments and spec.doc:
            tag = " [reading]" if spec.reading else ""
            unit = f" ({spec.unit})" if spec.unit else ""
            lines.append(f"# {spec.doc}{unit}{tag}")
        if v is None:
            lines.append(f"# {f.name} = (not set)")
        else:
            lines.append(f"{f.name} = {_toml_scalar(_plain(v))}")
    for name, v, spec in tables:
        lines.append("")
        if comments and spec.doc:
            lines.append(f"# {spec.doc}")
        lines.append(f"[{prefix}{name}]")
        _emit(v, f"{prefix}{name}.", lines, comments)


def fingerprint(cfg) -> str:
    """SHA-256 (hex) of the tree's canonical JSON: equal trees, equal fingerprints."""
    data = to_dict(cfg) if not isinstance(cfg, dict) else cfg
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()
