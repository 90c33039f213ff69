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
