"""The compiled loop's sin/cos against NumPy's libm."""

from __future__ import annotations

import numba as nb
import numpy as np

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
