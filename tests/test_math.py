"""The compiled loop's sin/cos and log against NumPy's libm."""

from __future__ import annotations

import numba as nb
import numpy as np
import pytest

from quadafc._math import log
from quadafc.blocks import sincos


@nb.njit
def _many(x, s, c):
    for i in range(x.size):
        s[i], c[i] = sincos(x[i])


def _run(x):
    s, c = np.empty_like(x), np.empty_like(x)
    _many(x, s, c)
    return s, c


def test_sincos_matches_numpy():
    rng = np.random.default_rng(3)
    for scale, tol in ((1.0, 2.5e-16), (10.0, 1e-15), (1e4, 1e-12)):
        x = rng.uniform(-scale, scale, 200_000)
        s, c = _run(x)
        assert np.max(np.abs(s - np.sin(x))) < tol, scale
        assert np.max(np.abs(c - np.cos(x))) < tol, scale


def test_sincos_quadrant_edges_and_nonfinite():
    k = np.arange(-8, 9)
    x = np.concatenate([k * np.pi / 4, k * np.pi / 2 + 1e-12, [0.0, -0.0, 1e-300]])
    s, c = _run(x)
    np.testing.assert_allclose(s, np.sin(x), rtol=0, atol=5e-16)
    np.testing.assert_allclose(c, np.cos(x), rtol=0, atol=5e-16)
    s, c = _run(np.array([np.inf, -np.inf, np.nan]))
    assert np.all(np.isnan(s)) and np.all(np.isnan(c))


@nb.njit
def _logs(x, y):
    for i in range(x.size):
        y[i] = log(x[i])


@pytest.mark.parametrize("lo, hi", [(2.0**-54, 1.0), (0.5, 2.0), (1 - 1e-9, 1 + 1e-9),
                                    (1e-300, 1e-290), (1.0, 1e300)])  # fmt: skip
def test_log_within_one_ulp_of_numpy(lo: float, hi: float) -> None:
    """The Box-Muller range (0, 1) first; around 1 (where log is small) and the exponent's
    extremes; log-uniform samples where the range spans decades."""
    rng = np.random.default_rng(7)
    if hi / lo > 10:
        x = np.exp(rng.uniform(np.log(lo), np.log(hi), 200_000))
    else:
        x = rng.uniform(lo, hi, 200_000)
    x = np.concatenate([x, [lo, hi, 1.0, 2.0, 0.5, np.sqrt(2.0), np.sqrt(0.5)]])
    y = np.empty_like(x)
    _logs(x, y)
    ref = np.log(x)
    assert np.all(np.abs(y - ref) <= np.spacing(np.abs(ref))), (lo, hi)
