"""Text of plain scalars, shared by the writers that spell them (TOML, the HTML report)."""

from __future__ import annotations

import math


def plain_scalar(v, true: str, false: str) -> str | None:
    """``v`` as text when it is a bool, an int or a non-finite float, else None.

    A bool is spelled ``true``/``false`` as given (a writer's own words), an int in decimal
    and a non-finite float as ``nan``, ``inf`` or ``-inf``; a finite float, whose format is the
    writer's choice, and anything else give None.
    """
    if isinstance(v, bool):
        return true if v else false
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    return None
