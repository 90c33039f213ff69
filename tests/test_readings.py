"""Readings of issue 10: scaled CRLB (Sec. IV-C), attack start, P_d over evaluated steps."""

import numpy as np
import pytest

from trustloc import bounds
from trustloc.errors import InputError
from trustloc.geometry import sample_spherical_cap


def test_stretched_scaled_fim_is_the_fim_of_the_stretched_geometry(rng):
    a = sample_spherical_cap(5.0, 12, rng, d_max_m=50.0, batch=4)
    t = rng.normal(0, 1, (4, 3))
    s = np.sqrt(bounds.scale_matrix(5.0, 50.0)[2, 2])
    stretched = t[:, None, :] + (a - t[:, None, :]) * np.array([1.0, 1.0, s])
    np.testing.assert_allclose(
        bounds.fim_scaled(a, t, 1.3, 5.0, reading="stretched"),
        bounds.fim(stretched, t, 1.3), rtol=1e-12)
    # s = 1 at the isotropic R_z = d_max/√3: both readings are the unscaled FIM
    rz = 50.0 / np.sqrt(3.0)
    for reading in bounds.SCALED_READINGS:
        np.testing.assert_allclose(bounds.fim_scaled(a, t, 1.3, rz, reading=reading),
                                   bounds.fim(a, t, 1.3), rtol=1e-12)


def test_printed_scaled_crlb_breaks_the_9_sigma2_over_n_floor_stretched_does_not(rng):
    n, sigma = 30, 1.0
    a = sample_spherical_cap(3.0, n, rng, d_max_m=50.0, batch=400)
    floor = bounds.crlb_tight(sigma, n)
    printed = bounds.crlb_scaled(a, np.zeros(3), sigma, 3.0)
    stretched = bounds.crlb_scaled(a, np.zeros(3), sigma, 3.0, reading="stretched")
    assert np.mean(printed) < 0.7 * floor          # measured 0.51 x the floor
    assert np.all(stretched >= floor * (1 - 1e-9))
    with pytest.raises(InputError, match="'reading'"):
        bounds.fim_scaled(a, np.zeros(3), sigma, 3.0, reading="stretch")


def test_manipulation_hold_per_frame_keeps_the_offset_within_a_frame(rng):
    from trustloc.attacks import AttackConfig, ManipulationOffsets, falsify

    cfg = AttackConfig(mode="manipulation", sigma_m2=600.0, frame_steps=4,
                       manipulation_hold="per_frame")
    h = ManipulationOffsets(cfg)
    pos = np.zeros((2, 5, 3))
    act = np.ones((2, 5), bool)
    sig = np.ones((2, 5))
    out = [falsify(cfg, pos, None, sig, act, rng, offsets_m=h.offsets(t, pos.shape, rng))[0]
           for t in range(8)]
    for t in range(1, 4):
        np.testing.assert_array_equal(out[t], out[0])
        np.testing.assert_array_equal(out[4 + t], out[4])
    assert not np.allclose(out[4], out[0])
    assert np.all(np.abs(out[0]) <= np.sqrt(600.0))      # zero_mean: U(−σ̃_M, σ̃_M)
    assert ManipulationOffsets(AttackConfig(mode="manipulation")).offsets(
        0, pos.shape, rng) is None                        # per_step: falsify draws


def test_jamming_readings_same_variance_different_mean(rng):
    from trustloc.attacks import AttackConfig, jamming_range_offsets

    n = 200_000
    pr = jamming_range_offsets(AttackConfig(mode="jamming", sigma_j2=8.0), n, rng)
    zm = jamming_range_offsets(AttackConfig(mode="jamming", sigma_j2=8.0,
                                            jamming_reading="zero_mean"), n, rng)
    se = 8.0 / np.sqrt(12.0 * n)
    assert abs(pr.mean() - 4.0) < 5 * se and abs(zm.mean()) < 5 * se
    np.testing.assert_allclose([pr.var(), zm.var()], 64.0 / 12.0, rtol=0.02)
