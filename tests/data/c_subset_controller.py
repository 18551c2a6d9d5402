"""Controllers for tests/test_export_c.py: one that uses every construct the C emitter
accepts beyond what the built-in schemes use (run-time loops, while, break and continue,
floored // and % of negatives, integer and real powers, a helper returning a tuple, min and
max of three, chained comparisons, int() of negatives, a module tuple indexed at run time),
and some it must refuse."""

from __future__ import annotations

import math

import numba
import numpy as np

from quadafc import NumbaController
from quadafc.records import M_STATE, M_T, M_TS

TABLE = (0.5, -1.25, 2.0, 3.5)
GAIN = 1.5


@numba.njit
def helper(a, b):
    if a > b:
        return a - b, a * b
    return b - a, a + b


@numba.njit
def counted(n, x):
    s = 0.0
    k = 0
    while k < n:
        k += 1
        if k % 3 == 0:
            continue
        s += x / k
        if s > 10.0:
            break
    return s


@numba.njit
def step(p, x, meas, ref, u):
    e = ref[2] - meas[M_STATE + 2]
    n = int(abs(e) * 7.0) + 1  # a loop bound known only at run time
    acc = 0.0
    for i in range(n):
        acc += TABLE[i % 4] * e if i < 4 else -0.5 * acc
    q = n // 3 - (-n) // 4 + n % 5 + (-n) % 3
    w = e**2 + e**3 - abs(e) ** 0.5 + 2**3
    d, m = helper(e, meas[M_STATE + 5])
    lo = min(e, d, m)
    hi = max(e, -d, 0.25)
    t = meas[M_T]
    flag = 0.0 < t <= 1.0 and not (e > 5.0 or e < -5.0)
    z = math.atan2(e, 1.0 + t) + math.exp(-abs(e)) + math.tanh(e) + np.sign(e)
    c = counted(n + 2, e)
    x[0] += e * meas[M_TS]
    x[1] = float(q) + (1.0 if flag else -1.0)
    u[0] = GAIN * (acc + w + lo + hi + z + c) + p[0]
    u[1] = x[0] + x[1] / 7
    u[2] = float(n) / 4 + int(-2.7) + int(2.7)
    u[3] = -(-e) if e >= 0 else e * e  # noqa: B002 (a double negation, written in C as -(-e))


class Subset(NumbaController):
    state_size = 2
    step = staticmethod(step)
    needs_accel = False

    def params(self, scenario):
        return np.array([0.3])


@numba.njit
def _whole_array(p, x, meas, ref, u):
    u[0] = np.sum(p)


@numba.njit
def _shape(p, x, meas, ref, u):
    u[0] = p.shape[0]


@numba.njit
def _random(p, x, meas, ref, u):
    u[0] = np.random.normal()  # noqa: NPY002 (the call the emitter must refuse)


class Refused(NumbaController):
    """``kind``: which construct its step uses."""

    state_size = 1
    steps = {"whole": _whole_array, "shape": _shape, "random": _random}  # noqa: RUF012

    def __init__(self, kind):
        self.step = self.steps[kind]
