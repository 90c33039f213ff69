"""The paper's claims about ``threshold-sweep`` (fig:ERRinopt_ep), decided on the per-run
rows (see :mod:`trustloc.experiments._claims`)."""

from __future__ import annotations

import numpy as np

from .. import paper
from ._claims import *  # the claims vocabulary (_claims.__all__)

EXP = "threshold-sweep"
MODES = ("bias", "manipulation")


def _curve(ev, mode):
    """({threshold: {run: error}}) of TAD under ``mode``."""
    return ev.runs("error_m", by="threshold", attack=mode, detector="tad")


@claim(EXP, "optimal-threshold-in-range")
def _th_opt(ev):
    lo_p, hi_p = paper.value("fig:ERRinopt_ep.optimal_threshold").value
    parts = []
    for mode in MODES:
        ths, m = run_matrix(_curve(ev, mode))
        th = np.asarray(ths, float)
        est, lo, hi = bootstrap(m, lambda x, th=th: th[int(np.argmin(x.mean(axis=0)))])
        edge = " (at the end of the swept grid)" if est in (th.min(), th.max()) else ""
        parts.append((mode, Verdict(interval_status(lo, hi, lo_p, hi_p),
                                    f"optimum ε^t = {est:.2f}, 95 % interval [{lo:.2f}, "
                                    f"{hi:.2f}]{edge} (paper [{lo_p:g}, {hi_p:g}])",
                                    est, None, (lo, hi), m.shape[0])))
    return combine(parts, "attack modes")


@claim(EXP, "error-first-falls-then-rises")
def _th_u(ev):
    parts = []
    for mode in MODES:
        c = _curve(ev, mode)
        ths = sorted(c)
        opt = min(ths, key=lambda t: np.mean(list(c[t].values())))
        ends = [difference_verdict(c[t], c[opt], f"error at ε^t = {t:.2f} − at the optimum "
                                                 f"{opt:.2f}") for t in (ths[0], ths[-1])]
        weak = min(ends, key=lambda v: v.estimate / v.se if v.se else 0.0)
        parts.append((mode, weak))
    return combine(parts, "attack modes")


@claim(EXP, "tad-at-optimum-beats-no-tad")
def _th_gain(ev):
    def rows():
        for mode in MODES:
            c = _curve(ev, mode)
            opt = min(c, key=lambda t: np.mean(list(c[t].values())))
            none = ev.series("error_m", attack=mode, detector="none")
            yield mode, none, c[opt], f"no TAD − TAD at ε^t = {opt:.2f}"
    return paired_rows(rows(), "attack modes")


@comparison_table(EXP)
def _th_table(s):
    rng = paper.value("fig:ERRinopt_ep.optimal_threshold").value
    return [Comparison(f"optimal ε^t, {m}", "fig:ERRinopt_ep", rng, v)
            for m, v in get(s, "optimal_threshold").items()]
