"""Scenarios and readings as data: one typed, validated configuration tree.

* :mod:`trustloc.config.schema` — :class:`Config` and :func:`param`: constraints declared as
  field metadata, checked on construction.
* :mod:`trustloc.config.tree` — plain data and TOML in and out, overrides by dotted key path
  (``--set scenario.tad.threshold=0.9``), unknown keys rejected with a hint, fingerprints
  (the cell key of the runner), and :func:`iter_leaves` (the configuration reference).
"""

from .schema import Config, FieldSpec, param
from .tree import (
    Leaf,
    fingerprint,
    from_dict,
    get_path,
    iter_leaves,
    load_toml,
    merge_dicts,
    parse_set,
    resolve,
    to_dict,
    to_toml,
    with_overrides,
)

__all__ = ["Config", "FieldSpec", "Leaf", "param", "fingerprint", "from_dict", "get_path",
           "iter_leaves", "load_toml", "merge_dicts", "parse_set", "resolve", "to_dict", "to_toml",
           "with_overrides"]
