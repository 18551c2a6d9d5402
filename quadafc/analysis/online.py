"""Metrics accumulated inside the compiled loop, at every plant step.

Each of the axes x, y, z, psi keeps a handful of running sums and indices that give exactly
the offline metrics of :func:`quadafc.analysis.metrics.axis_metrics` and, over the metrics
window, of :func:`~quadafc.analysis.metrics.window_metrics` (stepinfo definitions with the
settling rule of that module, y_final = the final reference, backward-difference jerk);
tests/test_online_metrics.py checks the two agree. Because they see every plant step, the
metrics do not depend on how often the run is recorded. Other metric settings
(y_final = "last", another jerk method, a jerk filter, a jerk sample time) need a
recorded series:
:func:`supports` says which.
"""

from __future__ import annotations

import math

import numpy as np

from quadafc._jit import kernel
from quadafc.analysis.metrics import WINDOW_METRICS, tail_samples
from quadafc.vocabulary import TRACKED

__all__ = ["N_ACC", "N_CFG", "finalize", "finalize_window", "init_accumulators", "run_config",
           "supports"]  # fmt: skip

# Whole run, then the same sums over the metrics window (W_*).
(LAST_OUT, RISE_LO, RISE_HI, MAXREL, MINREL, PEAK_ABS, PEAK_IDX, SUM_E2, SUM_ABS, TAIL_ABS,
 SUM_J2, A_PREV, E_FIRST, E_LAST,
 W_SUM_E2, W_SUM_ABS, W_TAIL_ABS, W_SUM_J2, W_E_FIRST, W_E_LAST) = range(20)  # fmt: skip
N_ACC = 20
# Per-run settings (``g``): threshold, rise limits, tail start (whole run), then the window's
# first and last step and its tail start (no window: first = -1, last = -2; a window that
# holds no sample: first > last >= 0). y0 and y_final per axis
# are in ``ycfg`` (4, 2).
G_TH, G_LO, G_HI, G_TAIL, G_W0, G_W1, G_WTAIL = range(7)
N_CFG = 7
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


def run_config(metrics, n_steps: int, dt: float) -> np.ndarray:
    """The per-run settings ``g`` (N_CFG,) of a run of ``n_steps`` steps of ``dt`` [s] from a
    :class:`~quadafc.analysis.metrics.MetricsConfig`: the same sample selection as the
    offline :func:`~quadafc.analysis.metrics.window_samples` on the grid k dt."""
    n = n_steps + 1
    g = np.zeros(N_CFG)
    g[G_TH] = metrics.settling_threshold
    g[G_LO], g[G_HI] = metrics.rise_limits
    g[G_TAIL] = n - tail_samples(n, metrics.steady_state_window)
    g[G_W0], g[G_W1] = -1, -2
    if metrics.window is not None:
        t0, t1 = metrics.window
        k0 = max(0, math.ceil(t0 / dt - 1e-9))
        k1 = n_steps if t1 == math.inf else min(n_steps, math.floor(t1 / dt + 1e-9))
        g[G_W0], g[G_W1] = (k0, k1) if k0 <= k1 else (1, 0)
        g[G_WTAIL] = k1 + 1 - tail_samples(max(k1 - k0 + 1, 1), metrics.steady_state_window)
    return g


@kernel
def accumulate(acc, ycfg, g, k, s, ref, accel, dt):
    """Fold sample ``k`` (state ``s``, reference ``ref`` (4,), accelerations ``accel`` (6,))
    into the accumulators ``acc`` (4, N_ACC) of one run; ``ycfg`` (4, 2) holds y0, y_final,
    ``g`` (N_CFG,) the run's settings (:func:`run_config`)."""
    in_window = k >= g[G_W0] and k <= g[G_W1]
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
        j2 = 0.0
        if k == 0:
            acc[a, E_FIRST] = ae
        else:
            j = (av - acc[a, A_PREV]) / dt
            j2 = j * j
            acc[a, SUM_J2] += j2
        acc[a, E_LAST] = ae
        acc[a, A_PREV] = av
        if in_window:
            acc[a, W_SUM_E2] += e * e
            acc[a, W_SUM_ABS] += ae
            acc[a, W_SUM_J2] += j2
            if k >= g[G_WTAIL]:
                acc[a, W_TAIL_ABS] += ae
            if k == g[G_W0]:
                acc[a, W_E_FIRST] = ae
            acc[a, W_E_LAST] = ae


def finalize(acc: np.ndarray, ycfg: np.ndarray, g: np.ndarray, n: int, dt: float) -> dict:
    """Whole-run metrics of one completed run from its accumulators (same keys as
    axis_metrics), per axis."""
    out = {}
    for a, name in enumerate(TRACKED):
        ac = acc[a]
        change = ycfg[a, 1] - ycfg[a, 0]
        m = {"settling_time": math.nan, "peak_time": float(ac[PEAK_IDX] * dt),
             "overshoot": math.nan, "rise_time": math.nan}  # fmt: skip
        if change != 0:
            settled = int(ac[LAST_OUT]) + 1
            if settled <= g[G_TAIL]:  # inside the band over the whole steady-state window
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


def finalize_window(acc: np.ndarray, g: np.ndarray, dt: float) -> dict | None:
    """Metrics over the window of one completed run (same keys as window_metrics), per
    axis; None when the run has no window, NaN for a window that holds no sample."""
    k0, k1 = int(g[G_W0]), int(g[G_W1])
    if k0 < 0:
        return None
    if k0 > k1:
        return {a: dict.fromkeys(WINDOW_METRICS, math.nan) for a in TRACKED}
    n = k1 - k0 + 1
    n_tail = k1 + 1 - int(g[G_WTAIL])
    out = {}
    for a, name in enumerate(TRACKED):
        ac = acc[a]
        out[name] = {
            "steady_state_error": float(ac[W_TAIL_ABS] / n_tail),
            "rms_error": float(math.sqrt(ac[W_SUM_E2] / n)),
            "iae": float(dt * (ac[W_SUM_ABS] - 0.5 * (ac[W_E_FIRST] + ac[W_E_LAST]))),
            "ise": float(dt * (ac[W_SUM_E2] - 0.5 * (ac[W_E_FIRST] ** 2 + ac[W_E_LAST] ** 2))),
            "rms_jerk": float(math.sqrt(ac[W_SUM_J2] / n)),
        }
    return out
