"""``trustloc plugins``: what the installed plug-ins registered, and which failed to load.

Lists, per kind (detector, estimator, tracker, attack, experiment), the built-in names and
the registered ones with where each came from (the ``trustloc.plugins`` entry point or the
defining module), then every entry point that could not be loaded with its error
(:mod:`trustloc.plugins`). ``--json`` prints the same as one JSON object.
"""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("plugins", help="list plug-in components and failed plug-ins",
                       description="Built-in and registered detectors, estimators, trackers, "
                                   "attack modes and experiments, and the trustloc.plugins "
                                   "entry points that failed to load.")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_handler)


def listing() -> dict:
    """``{"kinds": {kind: {"builtin": [...], "registered": {name: origin}}}, "loaded":
    {entry point: value}, "failed": {entry point: error}}``."""
    from .. import plugins

    kinds = {}
    for kind in plugins.KINDS:
        reg = plugins.registry(kind)
        kinds[kind] = {"builtin": reg.names(builtin=True),
                       "registered": {e.name: e.origin for e in reg.entries(builtin=False)}}
    return {"kinds": kinds, "loaded": plugins.loaded_plugins(),
            "failed": plugins.failed_plugins()}


def _handler(args) -> int:
    import json
    import warnings

    with warnings.catch_warnings():    # the failures are listed below, not warned twice
        warnings.simplefilter("ignore")
        info = listing()
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    for kind, d in info["kinds"].items():
        print(f"{kind}s: {', '.join(d['builtin']) or '-'}")
        for name, origin in d["registered"].items():
            print(f"  + {name}  ({origin})")
    if info["loaded"]:
        print("entry points loaded: " + ", ".join(f"{k} = {v}"
                                                 for k, v in info["loaded"].items()))
    else:
        print("entry points loaded: none")
    for name, err in info["failed"].items():
        print(f"FAILED plug-in {name}: {err}")
    return 0
