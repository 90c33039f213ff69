"""Attacks replayed on real data: falsify one anchor's broadcast positions in a real log.

The ranges stay as the radio measured them; only what the malicious anchor *broadcasts*
changes (``bias``: p° + B̃; ``manipulation``: p° + p̃ with a tiny claimed σ_p — Sec. VI-A,
:func:`trustloc.attacks.falsify`). When it lies (``AttackConfig.strategy``):

* ``random`` — each of its messages independently with probability r_a;
* ``coordinated`` — in time frames of ``frame_s`` seconds of the log's clock, each frame on
  with probability r_a, every message of the anchor in an "on" frame falsified (with one
  malicious anchor, what "coordinated" adds is the temporal correlation: attacks come in
  bursts).

:func:`detection_rates_of` scores a detector's flags against the messages that were
falsified: P_d = flagged falsified links / falsified links evaluated, P_f = flagged honest
links / honest links evaluated.
"""

from __future__ import annotations

import numpy as np

from ..errors import bad_param

__all__ = ["replay_attack", "detection_rates_of"]


def replay_attack(log, config, anchor_id: str, rng: np.random.Generator, *,
                  frame_s: float = 1.0, honest_sigma_m: float = 0.0, start_s: float = 0.0):
    """Falsify the broadcast positions of ``anchor_id`` in ``log``.

    Parameters
    ----------
    log : MeasurementLog
    config : trustloc.attacks.AttackConfig
        Mode ``bias`` or ``manipulation`` (``jamming`` also falsifies ranges: not a
        broadcast-only attack, refused), strategy ``random`` or ``coordinated``.
    anchor_id : str
        The malicious anchor.
    rng : numpy.random.Generator
    frame_s : float
        Frame length of ``coordinated`` (s).
    honest_sigma_m : float
        σ_p written for messages without ``anchor_sigma_m`` (the falsified ones get the
        attack's claimed σ_p).
    start_s : float
        No message earlier than ``start_s`` after the log's first is falsified (the draws
        are made all the same, so the schedule after ``start_s`` does not depend on it).

    Returns
    -------
    attacked : MeasurementLog
    active : (M,) bool  the falsified rows
    """
    from ..attacks import falsify

    func = "replay_attack"
    if config.mode not in ("bias", "manipulation", "none"):
        raise bad_param(func, "config.mode", "'bias', 'manipulation' or 'none' (broadcast "
                        "positions only)", config.mode)
    if config.strategy not in ("random", "coordinated"):
        raise bad_param(func, "config.strategy", "'random' or 'coordinated'", config.strategy)
    if anchor_id not in log.anchors():
        raise bad_param(func, "anchor_id", f"one of {log.anchors()}", anchor_id)
    if not frame_s > 0:
        raise bad_param(func, "frame_s", "a positive number", frame_s)
    if not start_s >= 0:
        raise bad_param(func, "start_s", "a number >= 0", start_s)
    mine = log.anchor_id == anchor_id
    if config.mode == "none" or config.rate == 0:
        active = np.zeros(len(log), dtype=bool)
    elif config.strategy == "random":
        active = mine & (rng.random(len(log)) < config.rate)
    else:
        frame = np.floor((log.t_s - log.t_s[0]) / frame_s).astype(np.int64)
        on = rng.random(int(frame.max()) + 1) < config.rate
        active = mine & on[frame]
    active &= (log.t_s - log.t_s[0]) >= start_s
    sig = np.where(np.isfinite(log.anchor_sigma_m), log.anchor_sigma_m, honest_sigma_m)
    pos, _, sig2 = falsify(config, log.anchor_pos_m, None, sig, active, rng)
    return log.replace(anchor_pos_m=pos, anchor_sigma_m=sig2), active


def detection_rates_of(rep_rows: dict, active) -> dict:
    """P_d and P_f of a detector's evaluated links against the falsified messages."""
    msg = np.asarray(rep_rows["message"], dtype=np.int64)
    flagged = np.asarray(rep_rows["flagged"], dtype=bool)
    ok = msg >= 0
    truth = np.asarray(active, dtype=bool)[msg[ok]]
    fl = flagged[ok]
    n_att, n_hon = int(truth.sum()), int((~truth).sum())
    return {"p_d": float(fl[truth].mean()) if n_att else float("nan"),
            "p_f": float(fl[~truth].mean()) if n_hon else float("nan"),
            "n_attacked_links": n_att, "n_honest_links": n_hon}
