"""Batch kernels the Python and ``solve_ivp`` engines call step by step from Python.

The compiled engine does not use these: its loop is generated per controller
(:mod:`quadafc.sim.loop`). These are entry points, each disk-cached through
:mod:`quadafc._jit`.
"""

from __future__ import annotations

import math

import numpy as np

from quadafc._jit import kernel
from quadafc._layout import B_POS, B_RATE, B_TILT, N_STATE, PHI, THETA
from quadafc.model.dynamics import _derivative, _relative_rotor_speed, _rotor_speed_squares
from quadafc.signals.disturbances import _disturbance_at
from quadafc.signals.references import _reference_full

__all__ = ["diverged_batch", "plant_step_batch", "signals_batch"]


@kernel
def _diverged(s, bounds):
    """Whether state ``s`` has left the divergence bounds (non-finite, tilt, position or
    rate): one flag, no early exit, so the lane kernel runs it as it is."""
    bad = False
    for i in range(N_STATE):
        bad = bad | (not math.isfinite(s[i]))
    tilt = bounds[B_TILT]
    bad = bad | (abs(s[PHI]) > tilt) | (abs(s[THETA]) > tilt)
    for i in range(3):
        bad = bad | (abs(s[i]) > bounds[B_POS]) | (abs(s[9 + i]) > bounds[B_RATE])
    return bad


@kernel
def _bad_accel(f):
    """Whether the accelerations in a state derivative ``f`` (12) are non-finite: a finite
    state with non-finite accelerations (a vanishing mass) is divergence too."""
    bad = False
    for i in range(6, N_STATE):
        bad = bad | (not math.isfinite(f[i]))
    return bad


@kernel
def _rk4_step(s, u, wr, vp, dist, nd, t, t_next, dt, d, k1, k2, k3, k4, tmp):
    """One classical RK4 step of the plant with U held; ``k1`` must hold f(t, s) on entry."""
    h2 = 0.5 * dt
    for i in range(N_STATE):
        tmp[i] = s[i] + h2 * k1[i]
    _disturbance_at(dist, nd, t + h2, d)
    _derivative(tmp, u[0], u[1], u[2], u[3], wr, vp, d, k2)
    for i in range(N_STATE):
        tmp[i] = s[i] + h2 * k2[i]
    _derivative(tmp, u[0], u[1], u[2], u[3], wr, vp, d, k3)
    for i in range(N_STATE):
        tmp[i] = s[i] + dt * k3[i]
    _disturbance_at(dist, nd, t_next, d)
    _derivative(tmp, u[0], u[1], u[2], u[3], wr, vp, d, k4)
    h6 = dt / 6.0
    for i in range(N_STATE):
        s[i] += h6 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@kernel(nrt=True)
def plant_step_batch(s, u, vp, dist, nd, t, t_next, dt, active, acc, dvals, w, clipped):
    """RK4 step of every active lane with U held (Python engine). Also returns, per lane,
    the accelerations and disturbance at ``t`` and the rotor speeds used."""
    w2 = np.empty(4)
    d = np.empty(6)
    k1 = np.empty(N_STATE)
    k2 = np.empty(N_STATE)
    k3 = np.empty(N_STATE)
    k4 = np.empty(N_STATE)
    tmp = np.empty(N_STATE)
    for b in range(s.shape[0]):
        clipped[b] = _rotor_speed_squares(u[b, 0], u[b, 1], u[b, 2], u[b, 3], vp[b], w2)
        wr = _relative_rotor_speed(w2)
        for i in range(4):
            w[b, i] = math.sqrt(w2[i])
        _disturbance_at(dist[b], nd[b], t, d)
        _derivative(s[b], u[b, 0], u[b, 1], u[b, 2], u[b, 3], wr, vp[b], d, k1)
        for i in range(6):
            acc[b, i] = k1[6 + i]
            dvals[b, i] = d[i]
        if active[b] and dt > 0.0:
            _rk4_step(s[b], u[b], wr, vp[b], dist[b], nd[b], t, t_next, dt, d, k1, k2, k3, k4, tmp)


@kernel(nrt=True)
def diverged_batch(s, bounds, out):
    for b in range(s.shape[0]):
        out[b] = _diverged(s[b], bounds[b])


@kernel(nrt=True)
def signals_batch(dist, nd, segs, nseg, t, d_out, ref_out):
    """Disturbance (B, 6) and reference with derivatives (B, 16: the record of
    :mod:`quadafc.records`) of every lane at ``t``."""
    for b in range(dist.shape[0]):
        _disturbance_at(dist[b], nd[b], t, d_out[b])
        _reference_full(segs[b], nseg[b], t, ref_out[b])
