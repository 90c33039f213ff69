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
    from ..experiments import all_experiments

    try:
        exps = all_experiments(include_hidden=True)
    except TypeError:     # a registry without hidden experiments
        exps = all_experiments()
    kinds = {}
    for kind in plugins.KINDS:
        reg = plugins.registry(kind)
        registered = {n: reg.entry(n).origin for n in reg.names()}
        if kind == "experiment":
            builtin = sorted(n for n in exps
                             if exps[n].__module__.startswith("trustloc.experiments"))
            registered = {n: o for n, o in registered.items() if n not in builtin}
        elif kind == "estimator":
            from ..estimators import METHODS

            builtin = list(METHODS)
        elif kind == "tracker":
            from ..localizer import TRACKERS

            builtin = list(TRACKERS)
        else:
            builtin = list(reg.reserved())
        kinds[kind] = {"builtin": builtin, "registered": registered}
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
