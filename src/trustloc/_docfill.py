"""Shared docstring fragments: one text for a parameter that several functions document.

A docstring line that holds only ``%(name)s`` is replaced by the fragment ``name``, each of
its lines indented like the placeholder (the way scipy's ``doccer`` fills shared parameter
descriptions). Fragments are written unindented, in numpydoc form::

    FRAGMENTS = {"rng": "rng : numpy.random.Generator\\n    Source of the draws."}

    @docfiller(FRAGMENTS)
    def draw(shape, rng):
        \"\"\"Draw something.

        Parameters
        ----------
        %(rng)s
        \"\"\"

Docstrings are left alone where Python strips them (``-OO``).
"""

from __future__ import annotations

import re
import textwrap

_PLACEHOLDER = re.compile(r"^(?P<indent>[ \t]*)%\((?P<name>\w+)\)s[ \t]*$", re.MULTILINE)


def fill(doc: str | None, fragments: dict[str, str]) -> str | None:
    """``doc`` with every whole-line ``%(name)s`` replaced by ``fragments[name]``."""
    if doc is None:
        return None

    def sub(m: re.Match) -> str:
        text = textwrap.dedent(fragments[m.group("name")]).strip("\n")
        return "\n".join(m.group("indent") + line if line else line
                         for line in text.split("\n"))

    return _PLACEHOLDER.sub(sub, doc)


def docfiller(fragments: dict[str, str]):
    """Decorator filling the placeholders of a function's or class's docstring."""
    def deco(obj):
        obj.__doc__ = fill(obj.__doc__, fragments)
        return obj
    return deco


#: fragments shared across the package (fill with :func:`fill_common`)
COMMON = {
    "shape_rng": """
        shape : tuple of int
            Shape of the draw (one value per link or anchor).
        rng : numpy.random.Generator
            Source of the random numbers.""",
}

#: decorator filling ``%(name)s`` lines from :data:`COMMON`
fill_common = docfiller(COMMON)
