"""Simulate your own scenario: a smaller, more hostile swarm, and an experiment under overrides.

1. The paper's security simulation (tab:setup2) with 60 anchors of which 20 are malicious and
   a stronger bias attack, TAD against no detection in the same worlds.
2. The ``spatial-distribution`` experiment (fig:errorsp) with 12 anchors and the log10
   path-loss reading, run through the same runner as ``trustloc run``.

Run: python examples/custom_scenario.py
"""

import tempfile

import numpy as np

from trustloc.attacks import AttackConfig
from trustloc.detectors import make_detector
from trustloc.experiments import get
from trustloc.runner import run_experiment
from trustloc.sim.security import SecurityScenario, simulate_security

scenario = SecurityScenario(n_anchors=60, n_malicious=20, duration_s=5.0,
                            target_motion="synthetic")
attacks = {"no_attack": AttackConfig(mode="none"),
           "random_bias": AttackConfig(mode="bias", strategy="random", bias_m=8.0)}
detectors = {"none": lambda: make_detector("none"), "tad": lambda: make_detector("tad")}
res = simulate_security(scenario, attacks, detectors, n_runs=8, rng=np.random.default_rng(0))
print(f"{'attack':<14}" + "".join(f"{d:>9}" for d in res.detectors))
for i, a in enumerate(res.attacks):
    print(f"{a:<14}" + "".join(f"{np.nanmean(res.error_m[d][i]):>8.2f}m" for d in res.detectors))

exp = get("spatial-distribution")
cfg = exp.config(quick=True, sets={"n_anchors": 12, "repetitions": 10,
                                   "ranging.log_base": "10"})
out = tempfile.mkdtemp(prefix="trustloc-scenario-")
run = run_experiment("spatial-distribution", quick=True, out=out, quiet=True, workers=1,
                     plot=False, config=cfg)
ratio = run.summary["degradation_ratio"]
print("spatial-distribution, 12 anchors, log10: error ratio R_z = 3 m / 29 m:",
      {m: round(v, 2) for m, v in ratio.items()})
