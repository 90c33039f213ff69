#!/usr/bin/env python
"""Where the time of ``estimate(method="gn")`` goes, against fused variants (same run).

Times, on the ``trustloc bench`` static problem (20,000 trials x 20 anchors, ``--quick``
2,000):

* ``library``: ``estimate(method="gn", sigma_m=...)``; ``library kernel``: the part spent
  inside ``trustloc.estimators._kernels.gn_kernel`` (timer wrapped around it);
* ``fused GN k``: ``yardsticks.gn_fused`` (this folder) with k fixed iterations;
* ``fused Newton+mask k``: the same loop with the exact Hessian of the weighted range
  residuals (the library's ``second_order=True``) and the per-link mask test, i.e. the
  library's per-pass arithmetic without its extra passes and damping bookkeeping.

The ratios say how much of the library's gap to the fused kernel is arithmetic per pass and
how much is extra passes (see docs/performance.md).
"""

from __future__ import annotations

import argparse
import math
import statistics

import numpy as np
import yardsticks as _fused  # benchmarks/yardsticks.py, beside this script
from numba import njit

from trustloc.bench._timing import BenchConfig, _problems, _time_pair
from trustloc.bench.static import _time_inside


@njit(cache=True)
def newton_mask_fused(a, d, w, m, n_iter, pos):
    """Fused exact-Hessian Newton with the mask test, from the LS start (no damping)."""
    B, N = d.shape
    for i in range(B):
        _, _, _, px, py, pz, _ = _fused._ls_start(a, d, d, False, i)
        for _k in range(n_iter):
            h00 = h01 = h02 = h11 = h12 = h22 = 0.0
            g0 = g1 = g2 = 0.0
            c = 0.0
            for n in range(N):
                if m[i, n]:
                    dx = px - a[i, n, 0]
                    dy = py - a[i, n, 1]
                    dz = pz - a[i, n, 2]
                    rr = math.sqrt(dx * dx + dy * dy + dz * dz)
                    inv = 1.0 / rr
                    ux = dx * inv
                    uy = dy * inv
                    uz = dz * inv
                    wr = w[i, n] * (rr - d[i, n])
                    g0 += wr * ux
                    g1 += wr * uy
                    g2 += wr * uz
                    k = wr * inv
                    c += k
                    wm = w[i, n] - k
                    h00 += wm * ux * ux
                    h01 += wm * ux * uy
                    h02 += wm * ux * uz
                    h11 += wm * uy * uy
                    h12 += wm * uy * uz
                    h22 += wm * uz * uz
            s0, s1, s2 = _fused._solve3_sym(h00 + c, h01, h02, h11 + c, h12, h22 + c,
                                            g0, g1, g2)
            px -= s0
            py -= s1
            pz -= s2
        pos[i, 0] = px
        pos[i, 1] = py
        pos[i, 2] = pz


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    from trustloc.estimators import _kernels, estimate

    cfg = BenchConfig.quick() if args.quick else BenchConfig()
    _, a, d, sig = _problems(cfg, cfg.n_trials, np.random.default_rng(cfg.seed))
    B, N = d.shape
    w = np.ascontiguousarray(sig ** -2.0)
    m = np.ones((B, N), dtype=bool)
    pos = np.empty((B, 3))
    est = estimate(a, d, method="gn", sigma_m=sig)
    k_lib = round(float(np.mean(est.iterations)))
    fns = {"library": lambda: estimate(a, d, method="gn", sigma_m=sig),
           "fused GN 5": lambda: _fused.gn_fused(a, d, w, 5, pos),
           f"fused GN {k_lib}": lambda: _fused.gn_fused(a, d, w, k_lib, pos),
           f"fused Newton+mask {k_lib}": lambda: newton_mask_fused(a, d, w, m, k_lib, pos)}
    t = _time_pair(fns, cfg.repeats, cfg.min_sample_s)
    split = [_time_inside(_kernels, "gn_kernel",
                          lambda: estimate(a, d, method="gn", sigma_m=sig))
             for _ in range(cfg.repeats)]
    kern = statistics.median(s[1] for s in split)
    base = t["fused GN 5"]["median_s"]
    print(f"{B} trials x {N} anchors; library iterations mean "
          f"{float(np.mean(est.iterations)):.2f}")
    for name, v in t.items():
        print(f"  {name:<24} {v['median_s'] * 1e3:8.2f} ms   {v['median_s'] / base:5.2f}x "
              f"fused GN 5")
    print(f"  {'library kernel':<24} {kern * 1e3:8.2f} ms   {kern / base:5.2f}x fused GN 5")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
