"""The live Localizer (trustloc.localizer)."""

import doctest

import numpy as np
import pytest

import trustloc.localizer as localizer_mod
from trustloc.detectors.base import Detector
from trustloc.errors import InputError
from trustloc.estimators.magd import GDTrackerParams, MAGDParams, magd_init, magd_step
from trustloc.localizer import Localizer
from trustloc.models.combined import default_table
from trustloc.types import Links, Status


def _stream(rng, B=4, N=10, T=12, noise=1.0):
    """Frames of B targets moving at 2 m/s with anchors moving along."""
    offsets = rng.uniform(-30, 30, (B, N, 3))
    vel = rng.normal(0, 1.2, (B, 3))
    out = []
    for t in range(T):
        truth = vel * t
        anchors = truth[:, None] + offsets + rng.normal(0, 0.5, (B, N, 3))
        d = np.linalg.norm(anchors - truth[:, None], axis=-1)
        ranges = np.abs(d + noise * rng.standard_normal(d.shape))
        sig = rng.uniform(0.3, 1.7, (B, N))
        mask = rng.random((B, N)) > 0.15
        mask[:, :5] = True
        out.append((anchors, ranges, sig, mask, truth))
    return out


@pytest.mark.parametrize("method,kw", [("magd", {}), ("gd_fixed", {"alpha": 0.8}),
                                       ("gd", {}), ("ls", {}), ("wls", {})])
def test_single_target_equals_batch(rng, method, kw):
    frames = _stream(rng, B=3)
    batch = Localizer(method, **kw)
    singles = [Localizer(method, **kw) for _ in range(3)]
    for anchors, ranges, sig, mask, _ in frames:
        eb = batch.update(anchors, ranges, sig, mask=mask)
        for b, loc in enumerate(singles):
            es = loc.update(anchors[b], ranges[b], sig[b], mask=mask[b])
            assert es.position_m.shape == (3,)
            np.testing.assert_array_equal(es.position_m, eb.position_m[b])
            assert int(es.status) == int(eb.status[b])
    if method in ("magd", "gd_fixed"):
        for b, loc in enumerate(singles):
            np.testing.assert_array_equal(loc.state.alpha[0], batch.state.alpha[b])


def test_magd_localizer_is_magd_step_with_table(rng):
    frames = _stream(rng, B=2)
    loc = Localizer("magd")
    state = magd_init(2)
    table = default_table()
    for anchors, ranges, sig, mask, _ in frames:
        est = loc.update(anchors, ranges, sig, mask=mask)
        mu, sf = table.lookup(ranges, sig)
        links = Links.create(anchors, ranges, sig, mask)
        ref, state = magd_step(state, links, MAGDParams(), mu_f_m=np.where(mask, mu, 0),
                               sigma_f_m=np.where(mask, sf, 1))
        np.testing.assert_array_equal(est.position_m, ref.position_m)
    np.testing.assert_array_equal(loc.state.position_m, state.position_m)


def test_tracks_moving_targets(rng):
    frames = _stream(rng, B=6, T=20, noise=0.5)
    loc = Localizer("magd")
    for anchors, ranges, sig, mask, truth in frames:
        est = loc.update(anchors, ranges, sig, mask=mask)
    assert np.all(est.usable)
    assert np.median(np.linalg.norm(est.position_m - truth, axis=1)) < 2.0


def test_static_methods_warm_start(rng):
    frames = _stream(rng, B=3, noise=0.3)
    for method in ("ls", "wls", "gd", "gn", "l1"):
        loc = Localizer(method)
        for anchors, ranges, sig, mask, truth in frames[:4]:
            est = loc.update(anchors, ranges, sig, mask=mask)
        assert est.method == method
        assert np.median(np.linalg.norm(est.position_m - truth, axis=1)) < 3.0
        np.testing.assert_array_equal(loc.position_m, est.position_m)
        assert loc.state is None


class _DropFirst(Detector):
    """Zero weight on anchor id 0, flags it, and checks that estimate_with commits nothing."""

    name = "drop-first"

    def init_state(self, batch, n_ids):
        return {"calls": np.zeros(batch), "n_ids": n_ids}

    def weights(self, state, links, ctx):
        w = np.where(links.mask, 1.0, 0.0)
        w[links.anchor_id == 0] = 0.0
        trial = ctx.estimate_with(w)            # must not change the tracker state
        state = dict(state, trial=trial.position_m.copy())
        return w, state

    def update(self, state, links, position_m, ctx):
        np.testing.assert_array_equal(state["trial"], position_m)
        flags = links.anchor_id == 0
        return flags, dict(state, calls=state["calls"] + 1)


def test_detector_protocol(rng):
    frames = _stream(rng, B=2)
    loc = Localizer("magd", detector=_DropFirst(), n_ids=50)
    ref = Localizer("magd")
    for anchors, ranges, sig, mask, _ in frames:
        m2 = mask.copy()
        m2[:, 0] = False
        est = loc.update(anchors, ranges, sig, mask=mask)
        est_ref = ref.update(anchors, ranges, sig, mask=m2)   # dropping == weight 0
        np.testing.assert_array_equal(est.position_m, est_ref.position_m)
    assert loc.detector_state["n_ids"] == 50
    np.testing.assert_array_equal(loc.detector_state["calls"], len(frames))
    assert loc.flags.shape == (2, 10) and loc.flags[:, 0].all() and not loc.flags[:, 1:].any()
    assert np.all(loc.reputation[:, 0] == 0.0)


def test_no_detector_flags_and_reputation(rng):
    anchors, ranges, sig, mask, _ = _stream(rng, B=1)[0]
    loc = Localizer()
    loc.update(anchors[0], ranges[0], sig[0], mask=mask[0])
    assert loc.flags.shape == (10,) and not loc.flags.any()
    np.testing.assert_array_equal(loc.reputation, mask[0].astype(float))


def test_reset_and_batch_change(rng):
    f3 = _stream(rng, B=3)
    f2 = _stream(rng, B=2)
    loc = Localizer("magd")
    loc.update(*f3[0][:3])
    with pytest.raises(InputError, match="reset"):
        loc.update(*f2[0][:3])
    with pytest.raises(InputError, match="reset"):
        loc.update(f3[0][0][0], f3[0][1][0], f3[0][2][0])
    loc.reset()
    assert loc.state is None
    est = loc.update(*f2[0][:3])
    assert est.position_m.shape == (2, 3)


def test_too_few_anchors_keeps_previous_estimate(rng):
    anchors, ranges, sig, _, _ = _stream(rng, B=1)[0]
    loc = Localizer()
    e1 = loc.update(anchors[0], ranges[0], sig[0])
    m = np.zeros(10, bool)
    m[:3] = True
    e2 = loc.update(anchors[0], ranges[0], sig[0], mask=m)
    assert int(e2.status) == Status.TOO_FEW_ANCHORS and np.all(np.isnan(e2.position_m))
    np.testing.assert_array_equal(loc.position_m, e1.position_m)


def test_bad_inputs_raise(rng):
    anchors, ranges, sig, mask, _ = _stream(rng, B=2)[0]
    loc = Localizer()
    with pytest.raises(InputError, match="'method'"):
        Localizer("kalman")
    with pytest.raises(InputError, match="'alpha'"):
        Localizer("magd", alpha=1.0)
    with pytest.raises(InputError, match="'params'"):
        Localizer("magd", params=GDTrackerParams())
    with pytest.raises(InputError, match="'detector'"):
        Localizer(detector=object())
    with pytest.raises(InputError, match="'n_ids'"):
        Localizer(n_ids=0)
    with pytest.raises(InputError, match="'range_m'"):
        loc.update(anchors, ranges[:, :5], sig)
    with pytest.raises(InputError, match="'range_m'.*finite"):
        loc.update(anchors, np.full_like(ranges, np.nan), sig)
    bad = anchors.copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(InputError, match="'anchor_pos_m'.*finite"):
        loc.update(bad, ranges, sig)
    with pytest.raises(InputError, match="'anchor_pos_m'"):
        loc.update(anchors[..., :2], ranges, sig)
    with pytest.raises(InputError, match="'anchor_pos_m'"):
        loc.update(anchors[None], ranges[None], sig[None])
    with pytest.raises(InputError, match="'sigma_p_m'"):
        loc.update(anchors, ranges, None)
    with pytest.raises(InputError, match="'sigma_p_m'"):
        loc.update(anchors, ranges, sig[:, :3])
    with pytest.raises(InputError, match="'mask'"):
        loc.update(anchors, ranges, sig, mask=mask[:, :3])
    with pytest.raises(InputError, match="'anchor_id'"):
        loc.update(anchors, ranges, sig, anchor_id=np.zeros((2, 10)))
    from trustloc.detectors.tad import TADDetector

    loc = Localizer(detector=TADDetector(), n_ids=10)
    loc.update(anchors, ranges, sig)
    with pytest.raises(InputError, match="'anchor_id'.*range\\(10\\)"):
        loc.update(anchors, ranges, sig, anchor_id=np.full((2, 10), 12))
    with pytest.raises(InputError, match="'anchor_id'"):
        loc.update(anchors, ranges, sig, anchor_id=np.full((2, 10), -3))


def test_docstring_example_runs():
    res = doctest.testmod(localizer_mod, verbose=False)
    assert res.attempted >= 3 and res.failed == 0


def test_runs_with_the_package_detectors(rng):
    tad = pytest.importorskip("trustloc.detectors.tad")
    rec = pytest.importorskip("trustloc.detectors.recursive")
    frames = _stream(rng, B=3, T=8)
    for det in (tad.TADDetector(), rec.RecursiveDetector()):
        loc = Localizer("magd", detector=det)
        for anchors, ranges, sig, mask, truth in frames:
            est = loc.update(anchors, ranges, sig, mask=mask)
        assert np.all(est.usable)
        assert loc.flags.shape == (3, 10) and loc.flags.dtype == bool
        w = loc.reputation
        assert np.all((w >= 0) & (w <= 1)) and np.all(w[~mask] == 0)
        assert np.median(np.linalg.norm(est.position_m - truth, axis=1)) < 5.0


# ---------------------------------------------------------------- review regressions
def _one_target(rng, N=8):
    truth = np.array([10.0, 0.0, 5.0])
    anchors = truth + rng.uniform(-30, 30, (N, 3))
    return anchors, np.linalg.norm(anchors - truth, axis=1), truth


def test_anchor_ids_are_unused_without_a_detector(rng):
    """Anchors coming and going with ids beyond the first step's: no detector, no tables."""
    anchors, ranges, _ = _one_target(rng)
    a, b = Localizer("magd"), Localizer("magd")
    for t in range(4):
        ea = a.update(anchors, ranges, 0.5, anchor_id=np.arange(8) + 5 * t)
        eb = b.update(anchors, ranges, 0.5)
        np.testing.assert_array_equal(ea.position_m, eb.position_m)


def test_inferred_n_ids_grows_like_a_preset_n_ids(rng):
    """n_ids inferred from the first update grows when a larger id arrives; the grown
    tables keep the old reputations and start the new ids at the detector's initial state,
    exactly as a localizer built with the final n_ids from the start."""
    from trustloc.detectors.tad import TADDetector

    anchors, ranges, _ = _one_target(rng)
    lie = ranges.copy()
    lie[2] += 25.0                                   # slot 2 lies every step
    grow = Localizer("magd", detector=TADDetector())
    fixed = Localizer("magd", detector=TADDetector(), n_ids=20)
    for t in range(6):
        ids = np.arange(8) if t < 3 else np.arange(8) + 12    # ids 12..19 arrive at t = 3
        eg = grow.update(anchors, lie, 0.5, anchor_id=ids)
        ef = fixed.update(anchors, lie, 0.5, anchor_id=ids)
        np.testing.assert_array_equal(eg.position_m, ef.position_m)
        np.testing.assert_array_equal(grow.reputation, fixed.reputation)
    rep_g = grow.detector_state["reputation"]
    assert rep_g.shape == (1, 16)                    # dense columns: the 16 ids seen
    cols = grow.anchor_ids                           # the id of each column
    np.testing.assert_array_equal(cols, list(range(8)) + list(range(12, 20)))
    np.testing.assert_array_equal(rep_g, fixed.detector_state["reputation"][:, cols])
    np.testing.assert_array_equal(grow.detector_state["seen"],
                                  fixed.detector_state["seen"][:, cols])
    assert rep_g[0, 2] < 0.5 and rep_g[0, 10] < 0.5       # the liar under both ids (2, 14)
    np.testing.assert_array_equal(fixed.detector_state["reputation"][0, 8:12], 1.0)


def test_huge_anchor_ids_map_to_dense_columns(rng):
    """Ids of 4e8 or 1e12 cost one column each (they used to size the tables: 10 GB, or a
    MemoryError), and the track is the one with ids 0..N-1."""
    import time

    from trustloc.detectors.tad import TADDetector

    anchors, ranges, _ = _one_target(rng)
    lie = ranges.copy()
    lie[2] += 25.0
    small = Localizer("magd", detector=TADDetector())
    big = Localizer("magd", detector=TADDetector())
    ids = np.arange(8, dtype=np.int64)
    t0 = time.perf_counter()
    for _ in range(4):
        es = small.update(anchors, lie, 0.5, anchor_id=ids)
        eb = big.update(anchors, lie, 0.5, anchor_id=ids * 400_000_000 + 10**12)
        np.testing.assert_array_equal(es.position_m, eb.position_m)
        np.testing.assert_array_equal(small.reputation, big.reputation)
    assert time.perf_counter() - t0 < 5.0
    assert big.detector_state["reputation"].shape == (1, 8)
    np.testing.assert_array_equal(big.anchor_ids, ids * 400_000_000 + 10**12)


class _ConstWeights(Detector):
    def __init__(self, value, shape=None):
        self.value, self.shape = value, shape

    def weights(self, state, links, ctx):
        shape = links.mask.shape if self.shape is None else self.shape
        return np.full(shape, self.value), state


@pytest.mark.parametrize("method", ["magd", "ls"])
@pytest.mark.parametrize("value", [2.0, -0.5, np.nan])
def test_detector_weights_outside_unit_interval_raise(rng, method, value):
    anchors, ranges, _ = _one_target(rng)
    loc = Localizer(method, detector=_ConstWeights(value))
    with pytest.raises(InputError, match="weights returned by _ConstWeights.weights"):
        loc.update(anchors, ranges, 0.5)


def test_detector_weights_of_the_wrong_shape_raise(rng):
    anchors, ranges, _ = _one_target(rng)
    loc = Localizer("magd", detector=_ConstWeights(1.0, shape=(8,)))
    with pytest.raises(InputError, match="shape \\(2, 8\\)"):
        loc.update(np.stack([anchors, anchors]), np.stack([ranges, ranges]), 0.5)
    # empty slots may hold anything: only the used links are checked (and zeroed)
    loc = Localizer("magd", detector=_EmptySlotGarbage())
    m = np.ones(8, bool)
    m[1] = False
    est = loc.update(anchors, ranges, 0.5, mask=m)
    assert np.all(np.isfinite(est.position_m))
    np.testing.assert_array_equal(loc.reputation, m.astype(float))


class _EmptySlotGarbage(Detector):
    def weights(self, state, links, ctx):
        return np.where(links.mask, 1.0, np.nan), state


class _FailingUpdate(Detector):
    """Raises in update() from the third step on."""

    def init_state(self, batch, n_ids):
        return {"n": 0}

    def update(self, state, links, position_m, ctx):
        if state["n"] >= 2:
            raise RuntimeError("detector broke")
        return np.zeros(links.mask.shape, bool), {"n": state["n"] + 1}


def test_a_failed_update_leaves_the_localizer_unchanged(rng):
    from trustloc.detectors.tad import TADDetector

    anchors, ranges, _ = _one_target(rng)
    # a first update that fails does not fix the batch size
    loc = Localizer("magd", detector=TADDetector(), n_ids=4)
    with pytest.raises(InputError, match="anchor_id"):
        loc.update(anchors, ranges, 0.5)
    assert loc.state is None and loc.detector_state is None
    est = loc.update(np.stack([anchors[:4]] * 2), np.stack([ranges[:4]] * 2), 0.5)
    assert est.position_m.shape == (2, 3)
    # a later update that fails does not advance the tracker
    loc = Localizer("magd", detector=_FailingUpdate())
    loc.update(anchors, ranges, 0.5)
    loc.update(anchors, ranges, 0.5)
    before = loc.state.copy()
    pos = loc.position_m.copy()
    with pytest.raises(RuntimeError, match="broke"):
        loc.update(anchors, ranges, 0.5)
    np.testing.assert_array_equal(loc.state.t, before.t)
    np.testing.assert_array_equal(loc.state.position_m, before.position_m)
    np.testing.assert_array_equal(loc.position_m, pos)
    assert loc.detector_state == {"n": 2}


# -- lost-track re-acquisition ------------------------------------------------------------
def _jump_run(reacquire, method="magd"):
    """A target tracked for 12 s jumps 100 m while only 3 links arrive, then 8 again."""
    from trustloc.detectors.tad import TADDetector

    rng = np.random.default_rng(0)
    loc = Localizer(method, detector=TADDetector(), reacquire=reacquire)
    off = rng.uniform(-30, 30, (8, 3))
    errs, status, usable = [], [], []
    for t in range(40):
        target = np.array([1.0 * t, 0.0, 10.0]) if t < 12 else np.array([100.0 + t, 0.0, 10.0])
        anchors = target + off
        ranges = np.linalg.norm(anchors - target, axis=1) + rng.normal(0, 0.3, 8)
        mask = np.ones(8, bool)
        if t == 12:
            mask[3:] = False                     # too few links: the estimate is lost
        est = loc.update(anchors, ranges, np.full(8, 0.5), mask=mask,
                         anchor_id=np.arange(8) + (0 if t < 12 else 8))
        status.append(int(est.status))
        usable.append(bool(est.usable))
        errs.append(float(np.linalg.norm(est.position_m - target)))
    return np.array(errs), np.array(status), np.array(usable), loc


def test_without_reacquire_a_lost_track_stays_lost_under_tad():
    # TAD (order "before") judges the fresh links against the 100 m-old estimate: every
    # link is flagged, reputations fall to 0 and MAGD never gets four links again
    errs, status, usable, loc = _jump_run(None)
    assert status[12] == Status.TOO_FEW_ANCHORS
    assert usable[:12].all()
    assert np.all(status[14:] == Status.TOO_FEW_ANCHORS)
    assert loc.reacquired == 0


@pytest.mark.parametrize("seed_method", ["gn", "l1"])
@pytest.mark.parametrize("method", ["magd", "gd_fixed", "gn"])
def test_reacquire_reseeds_a_lost_track(seed_method, method):
    errs, status, usable, loc = _jump_run(seed_method, method)
    assert status[12] == Status.TOO_FEW_ANCHORS
    assert usable[:12].all() and usable[13:].all()
    assert np.max(errs[13:]) < 2.0                # back on the target from the next step
    assert loc.reacquired == 1                     # one target-step re-seeded
    # before the loss the policy changes nothing
    ref_errs, _, _, _ = _jump_run(None, method)
    np.testing.assert_array_equal(errs[:13], ref_errs[:13])


def test_reacquire_must_name_a_static_method():
    with pytest.raises(InputError, match="'reacquire' parameter of Localizer"):
        Localizer("magd", reacquire="magd")
