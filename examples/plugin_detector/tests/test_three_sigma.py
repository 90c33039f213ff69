"""The plug-in's own tests: trustloc's conformance suite and one property of the rule."""

import numpy as np
from trustloc_three_sigma import ThreeSigmaDetector

from trustloc.detectors import make_detector
from trustloc.detectors.base import DetectionContext
from trustloc.testing import check_detector
from trustloc.types import Links


def test_conforms():
    check_detector(ThreeSigmaDetector())
    check_detector("three_sigma")          # through trustloc's registry


def test_a_lying_link_is_excluded_and_flagged():
    rng = np.random.default_rng(1)
    anchors = rng.uniform(-20, 20, size=(1, 8, 3))
    p = np.zeros((1, 3))
    d = np.linalg.norm(anchors - p[:, None], axis=-1)
    d[0, 2] += 10.0                                   # one range 10 σ too long
    links = Links(anchors, d, np.full((1, 8), 0.1), np.ones((1, 8), bool),
                  np.arange(8)[None])
    ctx = DetectionContext(np.zeros((1, 8)), np.ones((1, 8)), prev_position_m=p)
    det = make_detector("three_sigma", k=3.0)
    w, st = det.weights(det.init_state(1, 8), links, ctx)
    assert w[0].tolist() == [1, 1, 0, 1, 1, 1, 1, 1]
    flags, _ = det.update(st, links, p, ctx)
    assert flags[0].tolist() == [False, False, True] + [False] * 5
