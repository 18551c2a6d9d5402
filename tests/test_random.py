"""The counter-based noise of the compiled loop (quadafc._random): the kernel equals its
plain-integer reference (a wrong bit of the hash changes a draw by O(1); the kernel's
polynomial log and cos differ from libm's by a few ulp), and its draws are standard normal
and independent across streams, counters and keys by the standard tests of scipy.stats."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from quadafc._random import key_halves, normal, normal_pair, normal_pairs, normal_py, normals


def test_kernel_equals_integer_reference() -> None:
    rng = np.random.default_rng(1)
    for _ in range(500):
        k = key_halves(int(rng.integers(0, 2**32)))
        s, c = int(rng.integers(0, 64)), int(rng.integers(0, 2**40))
        ref = normal_py(k[0], k[1], s, c)
        assert abs(normal(k[0], k[1], s, c) - ref) <= 1e-14 * max(1.0, abs(ref))


def test_keys_are_exact_halves_of_the_seed_sequence() -> None:
    hi, lo = key_halves(2020)
    w = np.random.SeedSequence(2020).generate_state(2, np.uint32)
    assert (hi, lo) == (float(w[0]), float(w[1]))
    assert key_halves(2020, (3,)) != key_halves(2020, (4,))


@pytest.mark.parametrize("stream", [0, 17])
def test_draws_are_standard_normal(stream: int) -> None:
    k = key_halves(5)
    x = np.empty(200_000)
    normals(k[0], k[1], stream, 0, x)
    # Kolmogorov-Smirnov against N(0, 1); mean and variance within ~5 standard errors
    assert stats.kstest(x, "norm").pvalue > 1e-3
    assert abs(x.mean()) < 5 / np.sqrt(x.size)
    assert abs(x.var() - 1) < 5 * np.sqrt(2 / x.size)


def test_streams_counters_and_keys_are_uncorrelated() -> None:
    n = 100_000
    k, k2 = key_halves(5), key_halves(6)
    a, b, c = (np.empty(n) for _ in range(3))
    normals(k[0], k[1], 0, 0, a)
    normals(k[0], k[1], 1, 0, b)  # another stream
    normals(k2[0], k2[1], 0, 0, c)  # another key
    bound = 5 / np.sqrt(n)
    for x, y in ((a, b), (a, c), (a[:-1], a[1:])):  # the last: lag-1 autocorrelation
        assert abs(np.corrcoef(x, y)[0, 1]) < bound


def test_pairs_are_both_halves_of_box_muller() -> None:
    """The pair's first draw is normal()'s (the same uniforms; sincos within a few ulp of
    libm's cos), the second its sine half; both halves standard normal, uncorrelated."""
    k = key_halves(8)
    for c in (0, 1, 99, 12345):
        a, b = normal_pair(k[0], k[1], 4, c)
        ref = normal_py(k[0], k[1], 4, c)
        assert abs(a - ref) <= 1e-14 * max(1.0, abs(ref))
        assert a * a + b * b == pytest.approx(ref * ref / np.cos(np.arctan2(b, a)) ** 2, rel=1e-9)
    x = np.empty(200_000)
    normal_pairs(k[0], k[1], 2, 0, x)
    for half in (x[0::2], x[1::2]):
        assert stats.kstest(half, "norm").pvalue > 1e-3
    assert abs(np.corrcoef(x[0::2], x[1::2])[0, 1]) < 5 / np.sqrt(x.size / 2)
