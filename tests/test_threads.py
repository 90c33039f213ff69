"""All cores in one call: results identical to one thread, thread control, slicing rules."""

from __future__ import annotations

import numpy as np
import pytest

from trustloc import _threads
from trustloc.errors import ConfigError, InputError
from trustloc.estimators import estimate
from trustloc.estimators.magd import magd_init, magd_step
from trustloc.types import Links

FIELDS = ("position_m", "status", "iterations", "cost")


def _batch(rng, B=333, N=9):
    truth = rng.uniform(-50, 50, (B, 3))
    a = truth[:, None, :] + rng.uniform(-40, 40, (B, N, 3))
    sig = rng.uniform(0.5, 2.0, (B, N))
    d = np.linalg.norm(a - truth[:, None, :], axis=-1) + sig * rng.standard_normal((B, N))
    mask = rng.uniform(size=(B, N)) > 0.25          # some trials get < 4 links: statuses
    a[~mask] = np.nan                               # masked slots are never read
    d[~mask] = np.nan
    return a, d, sig, mask


@pytest.fixture
def tiny_slices(monkeypatch):
    """Slice even small batches (a slice of >= 1 work unit), so the test stays fast."""
    monkeypatch.setattr(_threads, "MIN_WORK", 1)


@pytest.mark.parametrize("method", ["ls", "wls", "l1", "gd", "gn"])
def test_every_estimator_is_bit_identical_on_any_number_of_threads(method, rng, tiny_slices):
    a, d, sig, mask = _batch(rng)
    one = estimate(a, d, method=method, sigma_m=sig, mask=mask, threads=1)
    assert np.any(one.status != 0) and np.any(one.status == 0)   # both kinds of rows
    for n in (2, 3, 7):
        many = estimate(a, d, method=method, sigma_m=sig, mask=mask, threads=n)
        for f in FIELDS:
            np.testing.assert_array_equal(getattr(many, f), getattr(one, f), err_msg=f)


def test_magd_step_is_bit_identical_on_any_number_of_threads(rng, tiny_slices):
    a, d, sig, mask = _batch(rng, B=200)
    links = Links.create(np.nan_to_num(a), np.nan_to_num(d), sig, mask)
    s1 = s3 = magd_init(200)
    for _ in range(3):                               # t >= 1: Steps 3 and 4 active
        e1, s1 = magd_step(s1, links, threads=1)
        e3, s3 = magd_step(s3, links, threads=3)
        np.testing.assert_array_equal(e3.position_m, e1.position_m)
        np.testing.assert_array_equal(e3.iterations, e1.iterations)
        np.testing.assert_array_equal(s3.alpha, s1.alpha)
        np.testing.assert_array_equal(s3.window, s1.window)


def test_slices_cover_the_batch_aligned_and_small_batches_stay_on_one_thread():
    for n_rows, n_thr in [(1000, 2), (1001, 3), (64, 16), (33, 2), (5, 4)]:
        parts = _threads.split(n_rows, n_thr, min_work=1)
        assert parts[0][0] == 0 and parts[-1][1] == n_rows
        assert all(hi == lo2 for (_, hi), (lo2, _) in zip(parts[:-1], parts[1:]))
        assert all(lo % _threads.ALIGN == 0 for lo, _ in parts)
        assert len(parts) <= n_thr and all(hi > lo for lo, hi in parts)
    assert _threads.split(100, 8, work_per_row=20) == [(0, 100)]     # 2,000 units: one
    assert len(_threads.split(100_000, 2, work_per_row=20)) == 2


def test_threads_argument_and_environment(monkeypatch):
    monkeypatch.delenv(_threads.ENV_VAR, raising=False)
    assert _threads.resolve_threads(None, "f") == _threads.available_cores()
    assert _threads.resolve_threads(3, "f") == 3
    monkeypatch.setenv(_threads.ENV_VAR, "1")
    assert _threads.resolve_threads(None, "f") == 1
    assert _threads.resolve_threads(2, "f") == 2          # the argument wins
    for bad in ("0", "two", "-1"):
        monkeypatch.setenv(_threads.ENV_VAR, bad)
        with pytest.raises(ConfigError, match="TRUSTLOC_THREADS"):
            _threads.resolve_threads(None, "f")
    for bad in (0, -2, 1.5, True, "2"):
        with pytest.raises(InputError, match="'threads' parameter of ls must be a positive"):
            estimate(np.eye(4, 3), np.ones(4), method="ls", threads=bad)


def test_an_error_in_one_slice_is_raised_after_every_slice_ran(tiny_slices):
    seen = []

    def kernel(x):
        seen.append(len(x))
        if x[0] == 64:
            raise ValueError("slice starting at 64")

    with pytest.raises(ValueError, match="slice starting at 64"):
        _threads.run_sliced(kernel, (np.arange(128),), 128, 4, "k")
    assert sum(seen) == 128
