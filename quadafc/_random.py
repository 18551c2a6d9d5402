"""Counter-based Gaussian noise for the compiled loop.

Sensor noise and turbulence are drawn inside the loop, not pre-drawn: a pre-drawn series for
B = 1000 scenarios of 20 s at 1 kHz would need hundreds of megabytes. The draw is a pure
function of (key, stream, counter): the key comes from the scenario's seed, the stream names
the channel (accelerometer x, gyro bias walk q, Dryden w, ...) and the counter is the sample
index. So a run continued in segments, a lane in a batch of any size and a single run all
see the same numbers, with no generator state to carry, split or restore.

The hash is SplitMix64's output function (Steele, Lea & Flood 2014, the finaliser NumPy's
``SeedSequence`` and Java's ``SplittableRandom`` build on) applied twice; two hashed words
make one standard normal by Box-Muller, with the package's branch-free ``log`` and
``sincos`` (:mod:`quadafc._math`; libm's would keep every stage that draws out of the
vectorised lane loop). :func:`normal_py` is the same computation in plain Python integers
and libm, the reference tests/test_random.py checks the kernel against (the hashed integers
bit for bit, the draw within a few ulp) and the statistics against scipy.stats.

Keys are made in Python by :func:`key_halves` from ``numpy.random.SeedSequence(seed)``; a
key travels through the float64 parameter arrays as two exact 32-bit halves.
"""

from __future__ import annotations

import math

import numpy as np

from quadafc._jit import kernel
from quadafc._math import log, sincos, sqrt

__all__ = ["key_halves", "normal_pair", "normal_py", "normals"]

_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_C = np.uint64(0x9E3779B97F4A7C15)
_S30, _S27, _S31, _S32, _S11 = (np.uint64(v) for v in (30, 27, 31, 32, 11))
_TWO53 = 2.0**-53
_TWO_PI = 2.0 * math.pi
_MASK = (1 << 64) - 1


@kernel(forceinline=True)  # as quadafc._math's: a lane loop calling it vectorises
def _mix(z):
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@kernel(forceinline=True)
def normal(k_hi, k_lo, stream, counter):
    """A standard normal draw for (key, stream, counter). ``k_hi``/``k_lo`` are the key's
    32-bit halves as floats; ``stream`` < 2**32 and ``counter`` >= 0 are integers (floats
    holding integers are accepted)."""
    key = (np.uint64(k_hi) << _S32) | np.uint64(k_lo)
    x = _mix(key ^ _mix((np.uint64(stream) << _S32) | np.uint64(counter)))
    y = _mix(x ^ _C)
    u1 = (np.float64(x >> _S11) + 0.5) * _TWO53  # in (0, 1): the log is finite
    u2 = np.float64(y >> _S11) * _TWO53
    _, c = sincos(_TWO_PI * u2)
    return sqrt(-2.0 * log(u1)) * c


@kernel(forceinline=True)
def normal_pair(k_hi, k_lo, stream, counter):
    """Two independent standard normal draws for (key, stream, counter): both halves of
    Box-Muller (half the cost per draw of :func:`normal`). The first is :func:`normal`'s
    draw."""
    key = (np.uint64(k_hi) << _S32) | np.uint64(k_lo)
    x = _mix(key ^ _mix((np.uint64(stream) << _S32) | np.uint64(counter)))
    y = _mix(x ^ _C)
    u1 = (np.float64(x >> _S11) + 0.5) * _TWO53
    u2 = np.float64(y >> _S11) * _TWO53
    r = sqrt(-2.0 * log(u1))
    s, c = sincos(_TWO_PI * u2)
    return r * c, r * s


@kernel
def normal_pairs(k_hi, k_lo, stream, c0, out):
    """Fill ``out`` (even length) with the pairs of counters ``c0``, ``c0 + 1``, ..."""
    for i in range(out.shape[0] // 2):
        a, b = normal_pair(k_hi, k_lo, stream, c0 + i)
        out[2 * i] = a
        out[2 * i + 1] = b


@kernel
def normals(k_hi, k_lo, stream, c0, out):
    """Fill ``out`` with the draws of counters ``c0``, ``c0 + 1``, ... of one stream."""
    for i in range(out.shape[0]):
        out[i] = normal(k_hi, k_lo, stream, c0 + i)


def key_halves(seed: int, spawn_key: tuple[int, ...] = ()) -> tuple[float, float]:
    """The noise key of a scenario seeded ``seed``: 64 bits of
    ``SeedSequence(seed, spawn_key=spawn_key)``'s state, as two exact float halves."""
    w = np.random.SeedSequence(seed, spawn_key=spawn_key).generate_state(2, np.uint32)
    return float(w[0]), float(w[1])


def _mix_py(z: int) -> int:
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK
    return z ^ (z >> 31)


def normal_py(k_hi: float, k_lo: float, stream: int, counter: int) -> float:
    """:func:`normal` in Python integers (the test reference)."""
    key = (int(k_hi) << 32) | int(k_lo)
    x = _mix_py(key ^ _mix_py(((stream << 32) | counter) & _MASK))
    y = _mix_py(x ^ 0x9E3779B97F4A7C15)
    u1 = ((x >> 11) + 0.5) * _TWO53
    u2 = (y >> 11) * _TWO53
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(_TWO_PI * u2)
