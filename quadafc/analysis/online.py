"""Metrics accumulated inside the compiled loop, so a sweep needs no recorded time series.

Each of the axes x, y, z, psi keeps a handful of running sums and indices that give exactly
the offline metrics of :func:`quadafc.analysis.metrics.axis_metrics` (stepinfo definitions,
y_final = the final reference, backward-difference jerk); tests/test_online_metrics.py
checks the two agree. Other metric settings (y_final = "last", another jerk method, a jerk
filter, a jerk sample time) need the recorded series: :func:`supports` says which.
"""

from __future__ import annotations

import math

import numpy as np

from quadafc._jit import kernel

__all__ = ["N_ACC", "finalize", "init_accumulators", "supports"]

(LAST_OUT, RISE_LO, RISE_HI, MAXREL, MINREL, PEAK_ABS, PEAK_IDX, SUM_E2, SUM_ABS, TAIL_ABS,
 SUM_J2, A_PREV, E_FIRST, E_LAST) = range(14)  # fmt: skip
N_ACC = 14
# Per-run settings: y0 and y_final per axis (4 x 2), then threshold, rise limits, tail start.
G_TH, G_LO, G_HI, G_TAIL = range(4)
AXIS_STATE = (0, 1, 2, 5)  # x, y, z, psi in the state vector
AXIS_ACCEL = (0, 1, 2, 5)  # ... in the acceleration vector


def supports(scenario) -> bool:
    """Whether the online accumulators reproduce this scenario's metric settings."""
    m = scenario.metrics
    return (
        m.final_value == "reference"
        and m.jerk_method == "backward"
        and m.jerk_filter_hz is None
        and m.jerk_sample_time is None
    )


def init_accumulators(batch: int) -> np.ndarray:
    acc = np.zeros((batch, 4, N_ACC))
    acc[:, :, LAST_OUT] = -1
    acc[:, :, RISE_LO] = -1
    acc[:, :, RISE_HI] = -1
    acc[:, :, MAXREL] = -np.inf
    acc[:, :, MINREL] = np.inf
    acc[:, :, PEAK_ABS] = -1.0
    return acc


@kernel
def accumulate(acc, ycfg, g, k, s, ref, accel, dt):
    """Fold sample ``k`` (state ``s``, reference ``ref`` (4,), accelerations ``accel`` (6,))
    into the accumulators ``acc`` (4, N_ACC) of one run; ``ycfg`` (4, 2) holds y0, y_final."""
    for a in range(4):
        y = s[AXIS_STATE[a]]
        r = ref[a]
        av = accel[AXIS_ACCEL[a]]
        y0 = ycfg[a, 0]
        yf = ycfg[a, 1]
        change = yf - y0
        e = r - y
        ae = abs(e)
        if change != 0.0:
            sgn = 1.0 if change > 0.0 else -1.0
            rel = sgn * (y - y0)
            if abs(y - yf) >= g[G_TH] * abs(change):
                acc[a, LAST_OUT] = k
            if acc[a, RISE_LO] < 0 and rel >= g[G_LO] * abs(change):
                acc[a, RISE_LO] = k
            if acc[a, RISE_HI] < 0 and rel >= g[G_HI] * abs(change):
                acc[a, RISE_HI] = k
            acc[a, MAXREL] = max(acc[a, MAXREL], rel)
            acc[a, MINREL] = min(acc[a, MINREL], rel)
        if abs(y) > acc[a, PEAK_ABS]:
            acc[a, PEAK_ABS] = abs(y)
            acc[a, PEAK_IDX] = k
        acc[a, SUM_E2] += e * e
        acc[a, SUM_ABS] += ae
        if k >= g[G_TAIL]:
            acc[a, TAIL_ABS] += ae
        if k == 0:
            acc[a, E_FIRST] = ae
        else:
            j = (av - acc[a, A_PREV]) / dt
            acc[a, SUM_J2] += j * j
        acc[a, E_LAST] = ae
        acc[a, A_PREV] = av


def finalize(acc: np.ndarray, ycfg: np.ndarray, g: np.ndarray, n: int, dt: float) -> dict:
    """Metrics of one completed run from its accumulators (same keys as axis_metrics)."""
    out = {}
    for a, name in enumerate(("x", "y", "z", "psi")):
        ac = acc[a]
        change = ycfg[a, 1] - ycfg[a, 0]
        m = {"settling_time": math.nan, "peak_time": float(ac[PEAK_IDX] * dt),
             "overshoot": math.nan, "rise_time": math.nan}  # fmt: skip
        if change != 0:
            settled = int(ac[LAST_OUT]) + 1
            if settled < n:
                m["settling_time"] = settled * dt
            if ac[RISE_LO] >= 0 and ac[RISE_HI] >= 0:
                m["rise_time"] = ac[RISE_HI] * dt - ac[RISE_LO] * dt
            over = ac[MAXREL] - abs(change)
            m["overshoot"] = 100.0 * over / abs(change) if over > 0 else 0.0
        n_tail = n - int(g[G_TAIL])
        m["steady_state_error"] = float(ac[TAIL_ABS] / n_tail)
        m["rms_error"] = float(math.sqrt(ac[SUM_E2] / n))
        m["iae"] = float(dt * (ac[SUM_ABS] - 0.5 * (ac[E_FIRST] + ac[E_LAST])))
        m["ise"] = float(dt * (ac[SUM_E2] - 0.5 * (ac[E_FIRST] ** 2 + ac[E_LAST] ** 2)))
        m["rms_jerk"] = float(math.sqrt(ac[SUM_J2] / n))
        out[name] = m
    return out
