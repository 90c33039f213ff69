"""Detection and security metrics (trustloc.detectors.metrics): P_d, P_f, E, E_d."""

import math

import numpy as np
import pytest

from trustloc.detectors.metrics import (
    ConfusionCounts,
    attack_effectiveness,
    detection_counts,
    detection_rates,
    effectiveness_per_run,
    effectiveness_under_detection,
    localization_error,
)
from trustloc.errors import InputError


def test_counts_against_an_independent_loop(rng):
    flags = rng.random((5, 7)) < 0.4
    truth = rng.random((5, 7)) < 0.3
    mask = rng.random((5, 7)) < 0.8
    c = detection_counts(flags, truth, mask)
    ref = dict(tp=0, fn=0, fp=0, tn=0)
    for f, t, m in zip(flags.ravel(), truth.ravel(), mask.ravel()):
        if m:
            ref[("t" if f == t else "f") + ("p" if f else "n")] += 1
    assert c == ConfusionCounts(**ref)
    assert c.tp + c.fn + c.fp + c.tn == mask.sum()
    p_d, p_f = detection_rates(flags, truth, mask)
    assert p_d == ref["tp"] / (ref["tp"] + ref["fn"])
    assert p_f == ref["fp"] / (ref["fp"] + ref["tn"])
    # per-row counts add up to the pooled ones
    rows = detection_counts(flags, truth, mask, axis=1)
    assert rows.tp.shape == (5,) and rows.total() == c
    assert sum((rows[i] for i in range(5)), ConfusionCounts()) == c


def test_rates_undefined_are_nan_not_zero():
    c = ConfusionCounts(tp=0, fn=0, fp=2, tn=6)
    p_d, p_f = c.rates()
    assert math.isnan(p_d) and p_f == 0.25
    arr = ConfusionCounts(np.array([3, 0]), np.array([1, 0]), np.array([2, 0]), np.array([8, 0]))
    np.testing.assert_array_equal(arr.detection_rate, [0.75, np.nan])
    np.testing.assert_array_equal(arr.false_alarm_rate, [0.2, np.nan])


def test_rows_round_trip_and_pooling():
    a, b = ConfusionCounts(3, 1, 2, 8), ConfusionCounts(1, 1, 0, 4)
    rows = [dict(a.as_row(), other=1), dict(b.as_row(), other=2)]
    assert ConfusionCounts.from_row(rows[0]) == a
    assert ConfusionCounts.sum_rows(rows) == a + b == ConfusionCounts(4, 2, 2, 12)
    assert ConfusionCounts.from_row({"e_tp": 1, "e_fn": 2, "e_fp": 3, "e_tn": 4},
                                    prefix="e_") == ConfusionCounts(1, 2, 3, 4)
    z = ConfusionCounts.zeros((2, 3))
    z.tp[1, 2] = 5
    cat = ConfusionCounts.concat([z.total(axis=1), ConfusionCounts(7, 0, 0, 0)])
    np.testing.assert_array_equal(cat.tp, [0, 5, 7])


def test_bad_input_names_the_parameter():
    with pytest.raises(InputError, match="'flags' parameter of detection_counts"):
        detection_counts(np.zeros(3), np.zeros(3, bool))
    with pytest.raises(InputError, match="same shape"):
        detection_counts(np.zeros(3, bool), np.zeros(4, bool))


def test_effectiveness_paired_and_model():
    clean = np.array([1.0, 2.0, 3.0])
    attacked = np.array([[2.0, 2.5, 4.0], [1.0, 2.0, 3.0]])
    d = effectiveness_per_run(attacked, clean)
    np.testing.assert_allclose(d, [[1.0, 0.5, 1.0], [0.0, 0.0, 0.0]])
    assert attack_effectiveness(attacked[0], clean) == pytest.approx(d[0].mean(), rel=1e-15)
    # eq:atkeffectivesness1: E_d = E (1 − P_d); a perfect detector removes the whole effect
    assert effectiveness_under_detection(2.0, 0.25) == 1.5
    assert effectiveness_under_detection(2.0, 1.0) == 0.0


def test_localization_error():
    np.testing.assert_allclose(localization_error([[3.0, 4.0, 0.0]], [[0.0, 0.0, 0.0]]), [5.0])
    assert np.isnan(localization_error([np.nan, 0.0, 0.0], [0.0, 0.0, 0.0]))
