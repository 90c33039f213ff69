"""``trustloc config show ID`` and the effective configurations of ``run`` / ``reproduce``."""

from __future__ import annotations

from ..config import get_path, iter_leaves, load_toml, merge_dicts, parse_set, to_toml
from ..config.tree import flatten as _flatten
from ..config.tree import in_files
from ..errors import ConfigError


def _has_path(cfg, path: str) -> bool:

    try:
        get_path(cfg, path)
    except ConfigError:
        return False
    return True


def effective_configs(ids, *, quick: bool, files=(), sets=(), strict: bool = True) -> dict:
    """``{id: effective Config}`` for the experiments ``ids``.

    A top-level table named by an experiment id applies to that experiment only (so one
    file serves ``run`` and ``reproduce``). With ``strict`` (one experiment) every other key
    of ``files`` and ``sets`` must exist in its tree. Otherwise (``reproduce``) every other
    key applies to each experiment whose tree has it; a key that no experiment has is an
    error.
    """
    from ..experiments import get

    exps = {eid: get(eid) for eid in ids}
    tables = [f if isinstance(f, dict) else load_toml(f) for f in files or ()]
    set_pairs = [parse_set(s) for s in sets or ()]
    configs = {}
    if strict:
        from ..experiments import all_experiments

        known = set(all_experiments(include_hidden=True))
        for eid, exp in exps.items():
            own = []
            for t in tables:
                if not any(k in known for k in t):
                    own.append(t)       # a plain table: all of it is this experiment's
                    continue
                per = {k: v for k, v in t.items() if k not in known}
                if isinstance(t.get(eid), dict):
                    per = merge_dicts(per, t[eid])
                own.append(per)
            configs[eid] = exp.config(quick=quick, files=own, sets=dict(set_pairs))
        return configs
    used: set[str] = set()
    for eid, exp in exps.items():
        base = exp.config(quick=quick)
        merged: dict = {}
        for t in tables:
            per = {k: v for k, v in t.items() if k not in exps}
            if isinstance(t.get(eid), dict):
                per = merge_dicts(per, t[eid])
                used.update(f"{eid}.{k}" for k in _flatten(t[eid]))
            flat = {k: v for k, v in _flatten(per).items() if _has_path(base, k)}
            used.update(flat)
            merged = merge_dicts(merged, {k: v for k, v in per.items()
                                          if any(f.split(".")[0] == k for f in flat)})
            # keep only the leaves this experiment has
            merged = _only(merged, flat)
        own_sets = {k: v for k, v in set_pairs if _has_path(base, k)}
        used.update(own_sets)
        try:
            configs[eid] = exp.config(quick=quick, files=[merged] if merged else (),
                                      sets=own_sets)
        except ConfigError as exc:   # name the file and line that set the key
            raise in_files(exc, tables, skip=own_sets) from None
    every = {k for t in tables for k in _flatten({x: y for x, y in t.items() if x not in exps})}
    every |= {k for k, _ in set_pairs}
    unused = sorted(every - used)
    if unused:
        raise in_files(ConfigError(f"configuration key {unused[0]!r} exists in none of the "
                                   f"experiments {list(ids)}"), tables,
                       skip={k for k, _ in set_pairs})
    return configs


def _only(table: dict, flat_keep: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in table.items():
        path = f"{prefix}{k}"
        if isinstance(v, dict):
            sub = _only(v, flat_keep, f"{path}.")
            if sub:
                out[k] = sub
        elif path in flat_keep:
            out[k] = v
    return out


def _cmd_show(args) -> int:

    cfg = effective_configs([args.id], quick=args.quick, files=args.config_files,
                            sets=args.sets)[args.id]
    if cfg is None:
        raise ConfigError(f"experiment {args.id!r} has no configuration tree")
    if args.keys:
        for leaf in iter_leaves(cfg):
            tag = " [reading]" if leaf.reading else ""
            cons = ", ".join(f"{k}={v}" for k, v in leaf.constraints.items())
            print(f"{leaf.path} = {leaf.value!r}{tag}"
                  + (f"  ({cons})" if cons else "") + (f"  # {leaf.doc}" if leaf.doc else ""))
        return 0
    from ..experiments import get

    exp = get(args.id)
    head = [f"# effective configuration of {args.id} ({exp.paper_label})"]
    if exp.grid:
        head.append(f"# grid (swept keys): {', '.join(exp.grid)}")
    if args.quick:
        head.append("# --quick: " + ", ".join(f"{k}={v!r}" for k, v in exp.quick.items()))
    print("\n".join(head) + "\n\n" + to_toml(cfg, comments=not args.bare), end="")
    return 0


def register(sub) -> None:
    from ._options import add_config_options

    p = sub.add_parser("config", help="show an experiment's effective configuration")
    csub = p.add_subparsers(dest="ccommand", metavar="SUBCOMMAND")
    s = csub.add_parser("show", help="print the full effective configuration as TOML")
    s.add_argument("id", metavar="ID", help="experiment id (see 'trustloc list')")
    s.add_argument("--quick", action="store_true", help="with the --quick overrides")
    s.add_argument("--keys", action="store_true",
                   help="one line per key: value, constraints, description")
    s.add_argument("--bare", action="store_true", help="TOML without comments")
    add_config_options(s)
    s.set_defaults(func=_cmd_show)
    p.set_defaults(func=_usage)


def _usage(args) -> int:
    raise ConfigError("usage: trustloc config show ID [--quick] [--keys] [--set KEY=VALUE] "
                      "[--config FILE.toml]")
