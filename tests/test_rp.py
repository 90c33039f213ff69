"""Reputation propagation (Sec. VI-B): the equation, resistance to falsified uploads."""

import numpy as np
import pytest

from trustloc.attacks import falsify_reputations
from trustloc.detectors.base import DetectionContext
from trustloc.detectors.factory import make_detector
from trustloc.detectors.rp import (
    ReputationCloud,
    RPParams,
    TADRPDetector,
    propagate,
    propagation_function,
)
from trustloc.errors import ConfigError, InputError
from trustloc.types import Links


def test_equation_by_hand():
    # one target, ids 0..3; uploaders are ids 0 and 1; rate anchor 2 and 3
    local = np.array([[1.0, 0.5, 0.8, 0.6]])
    uploads = np.array([[[1, 1, 0.2, 1.0], [1, 1, 0.6, 0.0]]])
    valid = np.ones((1, 2, 4), bool)
    merged, rt = propagate(local, uploads, np.array([[0, 1]]), valid, RPParams())
    r2 = (1.0 * 0.2 + 0.5 * 0.6) / 1.5
    r3 = (1.0 * 1.0 + 0.5 * 0.0) / 1.5
    np.testing.assert_allclose(rt[0, 2:], [r2, r3], rtol=1e-12)
    np.testing.assert_allclose(merged[0, 2:], [(r2 ** 2 + 0.8) / 2, (r3 ** 2 + 0.6) / 2],
                               rtol=1e-12)
    # m ∉ {k, n}: anchor 0 is rated only by uploader 1 (uploader 0 is anchor 0 itself)
    np.testing.assert_allclose(rt[0, 0], 1.0)
    np.testing.assert_allclose(merged[0, 0], 1.0)


def test_unrated_anchor_keeps_local_reputation():
    local = np.array([[0.3, 0.9, 0.4]])
    valid = np.zeros((1, 1, 3), bool)
    merged, rt = propagate(local, np.ones((1, 1, 3)), np.array([[1]]), valid)
    np.testing.assert_array_equal(merged, local)
    assert np.all(np.isnan(rt))


def test_propagation_function_convex_and_fixed_ends():
    r = np.linspace(0, 1, 101)
    for fam in ("power", "exp"):
        f = propagation_function(r, RPParams(propagation=fam))
        np.testing.assert_allclose([f[0], f[-1]], [0.0, 1.0], atol=1e-12)
        assert np.all(np.diff(f, 2) >= -1e-12)
        assert np.all(f <= r + 1e-12)


def test_falsified_uploads_weighted_down():
    """Honest uploaders distrust malicious anchors; liars are themselves distrusted."""
    n_ids = 20
    malicious = np.zeros((1, n_ids), bool)
    malicious[0, :6] = True
    # the target's own TAD: malicious anchors (incl. lying uploaders 0..2) at 0.2
    local = np.where(malicious, 0.2, 1.0)
    uploader_id = np.array([[0, 1, 2, 10, 11, 12, 13, 14, 15, 16]])
    honest_up = np.where(malicious, 0.1, 1.0)[:, None, :].repeat(10, axis=1)
    lying = uploader_id < 6
    uploads = falsify_reputations(honest_up, lying, malicious)
    valid = np.ones((1, 10, n_ids), bool)
    merged_f, _ = propagate(local, uploads, uploader_id, valid)
    merged_h, _ = propagate(local, honest_up, uploader_id, valid)
    # liars push malicious reputations up only slightly: weight 0.2 each vs 1 per honest
    assert merged_f[0, 3:6].max() < 0.2 + 0.05
    # honest anchors stay near full trust
    assert merged_f[0, 6:].min() > 0.9
    # unweighted averaging would do much worse
    naive = (uploads[0, :, 3:6].mean(axis=0) ** 2 + 0.2) / 2
    assert np.all(merged_f[0, 3:6] < naive)
    # RP makes malicious anchors less trusted than TAD alone, with or without liars
    assert np.all(merged_h[0, 3:6] < 0.2) and np.all(merged_f[0, 3:6] < 0.2)


def test_detector_reads_cloud_and_falls_back_to_tad():
    cloud = ReputationCloud()
    det = make_detector("tad_rp", cloud=cloud, exponent=2.0, threshold=0.95)
    assert isinstance(det, TADRPDetector)
    st = det.init_state(1, 4)
    links = Links.create(np.array([[[10.0, 0, 0], [0, 10.0, 0]]]), np.full((1, 2), 10.0),
                         None, None, np.array([[2, 3]]))
    ctx = DetectionContext(np.zeros((1, 2)), np.ones((1, 2)))
    w, _ = det.weights(st, links, ctx)
    np.testing.assert_array_equal(w, 1.0)
    up = np.array([[[1, 1, 0.0, 1], [1, 1, 0.0, 1]]])
    cloud.publish(up, np.array([[0, 1]]), np.ones((1, 2, 4), bool))
    w, _ = det.weights(st, links, ctx)
    np.testing.assert_allclose(w, [[0.5, 1.0]])
    cloud.publish(np.zeros((2, 1, 4)), np.zeros((2, 1), int), np.ones((2, 1, 4), bool))
    with pytest.raises(InputError, match="cloud"):
        det.weights(st, links, ctx)


def test_bad_shapes():
    with pytest.raises(InputError, match="'uploads'"):
        propagate(np.ones((1, 3)), np.ones((1, 2, 4)), np.zeros((1, 2), int),
                  np.ones((1, 2, 4), bool))


def test_builtin_detectors_are_registered_where_they_are_defined():
    from trustloc.detectors import registry
    from trustloc.errors import ConfigError
    from trustloc.plugins import registry as reg

    for e in reg("detector").entries(builtin=True):
        assert e.obj.__module__ == f"trustloc.detectors.{e.origin.rsplit('.', 1)[-1]}"
        det = registry.make_detector(e.name)          # each built from its defaults
        assert type(det) is e.obj and det.name == e.name
    with pytest.raises(ConfigError, match="ghost"):
        registry.make_detector("ghost")
    with pytest.raises(ConfigError, match="has no parameter"):
        registry.make_detector("tad", no_such_field=1)


def test_unmet_uploader_reading():
    # uploader ids 0 (met, r_km 0.5) and 1 (never evaluated: TAD's initial reputation 1)
    local = np.array([[0.5, 1.0, 0.9]])
    uploads = np.array([[[1.0, 1.0, 0.0], [1.0, 1.0, 1.0]]])
    valid = np.ones((1, 2, 3), bool)
    met = np.array([[True, False, True]])
    _, rt_i = propagate(local, uploads, np.array([[0, 1]]), valid,
                        RPParams(unmet_uploader="initial"), met=met)
    _, rt_x = propagate(local, uploads, np.array([[0, 1]]), valid,
                        RPParams(unmet_uploader="exclude"), met=met)
    np.testing.assert_allclose(rt_i[0, 2], (0.5 * 0.0 + 1.0 * 1.0) / 1.5, rtol=1e-12)
    np.testing.assert_allclose(rt_x[0, 2], 0.0, atol=1e-15)      # only the met uploader
    # without 'met' both readings count every uploader
    _, rt_n = propagate(local, uploads, np.array([[0, 1]]), valid,
                        RPParams(unmet_uploader="exclude"))
    np.testing.assert_allclose(rt_n, rt_i, rtol=1e-12)
    with pytest.raises(Exception, match="unmet_uploader"):
        RPParams(unmet_uploader="zero")
    with pytest.raises(InputError, match="met"):
        propagate(local, uploads, np.array([[0, 1]]), valid,
                  RPParams(unmet_uploader="exclude"), met=np.ones((1, 2), bool))


def test_target_excluded_as_uploader_and_as_rated_anchor():
    """m ∉ {k, n}: the target's own upload (m = k) and its rating of itself (n = k) are
    left out; by hand with target k = 0, uploaders 0 (the target itself), 1 and 2."""
    local = np.array([[1.0, 0.8, 0.4, 0.5]])
    uploads = np.array([[[0.0, 0.0, 0.0, 0.0],          # the target's own upload: ignored
                         [0.1, 0.9, 0.3, 0.6],
                         [0.2, 0.7, 0.9, 0.2]]])
    uid = np.array([[0, 1, 2]])
    merged, rt = propagate(local, uploads, uid, np.ones((1, 3, 4), bool), RPParams(),
                           target_id=np.array([0]))
    r3 = (0.8 * 0.6 + 0.4 * 0.2) / (0.8 + 0.4)
    np.testing.assert_allclose(rt[0, 1:], [0.7, 0.3, r3], rtol=1e-12)   # m ≠ n as well
    assert np.isnan(rt[0, 0])
    np.testing.assert_allclose(merged[0], [1.0, (0.7 ** 2 + 0.8) / 2, (0.3 ** 2 + 0.4) / 2,
                                           (r3 ** 2 + 0.5) / 2], rtol=1e-12)


def test_target_id_scalar_or_per_target_and_bad_shape():
    local = np.ones((3, 4))
    up = np.full((3, 2, 4), 0.5)
    uid = np.array([[0, 1]] * 3)
    v = np.ones((3, 2, 4), bool)
    m_scalar, rt_scalar = propagate(local, up, uid, v, target_id=0)
    m_vec, rt_vec = propagate(local, up, uid, v, target_id=np.zeros(3, int))
    np.testing.assert_array_equal(m_scalar, m_vec)
    assert np.all(np.isnan(rt_scalar[:, 0]))
    with pytest.raises(InputError, match="'target_id'"):
        propagate(local, up, uid, v, target_id=[0, 1])
    with pytest.raises(InputError, match="'target_id'"):
        propagate(local, up, uid, v, target_id=0.5)


def test_combine_rules_by_hand_and_mean_is_default():
    """``RPParams.combine``: "mean" is the paper's rule (default); "min" / "product" are
    ablations (not the paper's rule)."""
    local = np.array([[1.0, 0.5, 0.0, 0.6]])
    uploads = np.array([[[1, 1, 0.8, 0.3], [1, 1, 0.8, 0.3]]])
    valid = np.ones((1, 2, 4), bool)
    uid = np.array([[0, 1]])
    assert RPParams().combine == "mean"
    fp = np.array([0.8, 0.3]) ** 2
    r = np.array([0.0, 0.6])
    out = {}
    for rule in ("mean", "min", "product"):
        out[rule] = propagate(local, uploads, uid, valid, RPParams(combine=rule))[0][0, 2:]
    np.testing.assert_allclose(out["mean"], (fp + r) / 2, rtol=1e-12)
    np.testing.assert_allclose(out["min"], np.minimum(fp, r), rtol=1e-12)
    np.testing.assert_allclose(out["product"], fp * r, rtol=1e-12)
    # the paper's mean re-admits a link TAD zeroed (r = 0); the ablations do not
    assert out["mean"][0] > 0 and out["min"][0] == 0 and out["product"][0] == 0
    with pytest.raises(ConfigError, match="combine"):
        RPParams(combine="max")
