"""The Python loops of ``localize_log`` as the oracle of its compiled ones (test code).

:func:`python_loops` runs :func:`trustloc.real.pipeline.localize_log` with every loop in
Python: the range-jump gate below (the rule as it was written before it was compiled), the
per-epoch ``Localizer``/height-solver loop and the per-range ``AsyncTracker`` loop that the
pipeline keeps for detectors other than a plain TAD.
"""

from __future__ import annotations

import contextlib

import numpy as np
import pytest

from trustloc.real import pipeline


def jump_gate_reference(anchor_idx, r, cfg, t=None):
    """The range-jump gate, one range at a time in Python."""
    keep = np.isfinite(r)
    if cfg.jump_gate_m is None:
        return keep
    prev: dict = {}
    last_t: dict = {}
    run: dict = {}
    speed = cfg.jump_speed_mps
    for i in np.flatnonzero(keep):
        a = anchor_idx[i]
        gate = cfg.jump_gate_m
        if t is not None and a in last_t:
            gate = max(gate, speed * (t[i] - last_t[a]))
        if a in prev and abs(r[i] - prev[a]) > gate:
            run[a] = run.get(a, 0) + 1
            if run[a] < cfg.jump_gate_max:
                keep[i] = False
                continue
        run[a] = 0
        prev[a] = r[i]
        if t is not None:
            last_t[a] = t[i]
    return keep


@contextlib.contextmanager
def python_loops():
    """Within the block, ``localize_log`` runs its Python loops only."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(pipeline, "COMPILED", False)
        mp.setattr(pipeline, "_jump_gate", jump_gate_reference)
        yield
