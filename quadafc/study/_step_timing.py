"""A compiled loop that calls a controller's step many times, to time it from compiled
code as the simulation loop calls it (:mod:`quadafc.study.flight_code`, ``make bench``)."""

from __future__ import annotations

from typing import Any

import numba

from quadafc._jit import KERNEL
from quadafc.records import M_STATE, M_T

__all__ = ["time_steps"]


@numba.njit(**KERNEL)
def time_steps(step: Any, p: Any, x: Any, meas: Any, ref: Any, u: Any, n: int) -> float:
    """Call ``step(p, x, meas, ref, u)`` ``n`` times, the time and z moving so no call is
    the same as the last; returns the sum of U1 (so nothing is optimised away)."""
    acc = 0.0
    for k in range(n):
        meas[M_T] = k * 1e-3
        meas[M_STATE + 2] = 1e-3 * (k % 100)
        for i in range(4):
            u[i] = 0.0
        step(p, x, meas, ref, u)
        acc += u[0]
    return acc
