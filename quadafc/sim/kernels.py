"""The compiled time loop: RK4 plant, zero-order-hold controller, recording, divergence.

One scenario per ``prange`` iteration; each iteration keeps its state in small local arrays.
Time is ``t = k * dt`` from the integer step ``k``.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from quadafc._jit import JIT, KERNEL
from quadafc._layout import (
    B_POS,
    B_RATE,
    B_TILT,
    C_USE_AFC,
    CS_IN,
    DIVERGED,
    N_CSTATE,
    N_STATE,
    OK,
    PHI,
    THETA,
)
from quadafc.analysis.online import accumulate
from quadafc.control.cascade import N_WORK, _controller_step, _scheme_eval
from quadafc.model.dynamics import _derivative, _relative_rotor_speed, _rotor_speed_squares
from quadafc.signals.disturbances import _disturbance_at
from quadafc.signals.references import _reference_at


@nb.njit(**KERNEL)
def _diverged(s, bounds):
    for i in range(N_STATE):
        if not math.isfinite(s[i]):
            return True
    if abs(s[PHI]) > bounds[B_TILT] or abs(s[THETA]) > bounds[B_TILT]:
        return True
    for i in range(3):
        if abs(s[i]) > bounds[B_POS] or abs(s[9 + i]) > bounds[B_RATE]:
            return True
    return False


@nb.njit(**KERNEL)
def _rk4_step(s, u, wr, vp, dist, nd, t, t_next, dt, d, k1, k2, k3, k4, tmp):
    """One classical RK4 step of the plant with U held; ``k1`` must hold f(t, s) on entry.

    ``t_next`` is (k + 1) dt computed from the integer step; on return ``d`` holds the
    disturbance at ``t_next``, which the caller may reuse as the next step's d(t).
    """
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


# One scenario's scratch space, carved out of one buffer that run_batch allocates, so the
# time loop itself allocates nothing and runs without the Numba runtime.
_SCRATCH = 5 * N_STATE + N_STATE + 2 * N_CSTATE + N_WORK + 4 * 4 + 6 + 6 + 4


@nb.njit(**KERNEL)
def _run_one(
    b, x0, vp, cp, dist, nd, segs, nseg, bounds, dt, n_steps, n_sub, save_every,
    o_x, o_ref, o_u, o_w, o_acc, o_d, o_in, status, n_valid, t_fail, bad_state, clip_count,
    buf, do_metrics, ycfg, gcfg, o_met,
):  # fmt: skip
    """One scenario. ``save_every`` = 0 records nothing; ``do_metrics`` folds every sample
    into the online metric accumulators ``o_met[b]`` (quadafc.analysis.online)."""
    record = save_every > 0
    o = 0
    s = buf[o : o + N_STATE]
    o += N_STATE
    k1 = buf[o : o + N_STATE]
    o += N_STATE
    k2 = buf[o : o + N_STATE]
    o += N_STATE
    k3 = buf[o : o + N_STATE]
    o += N_STATE
    k4 = buf[o : o + N_STATE]
    o += N_STATE
    tmp = buf[o : o + N_STATE]
    o += N_STATE
    cs = buf[o : o + N_CSTATE]
    o += N_CSTATE
    rates = buf[o : o + N_CSTATE]
    o += N_CSTATE
    work = buf[o : o + N_WORK]
    o += N_WORK
    u = buf[o : o + 4]
    o += 4
    up = buf[o : o + 4]
    o += 4
    ref = buf[o : o + 4]
    o += 4
    w2 = buf[o : o + 4]
    o += 4
    acc = buf[o : o + 6]
    o += 6
    d = buf[o : o + 6]
    for i in range(N_STATE):
        s[i] = x0[b, i]
    for i in range(N_CSTATE):
        cs[i] = 0.0
    for i in range(4):
        u[i] = 0.0
        w2[i] = 0.0
    for i in range(6):
        acc[i] = 0.0
    vpb = vp[b]
    cpb = cp[b]
    distb = dist[b]
    segb = segs[b]
    ndb = nd[b]
    nsb = nseg[b]
    ts = dt * n_sub
    afc = cpb[C_USE_AFC] != 0.0
    wr = 0.0
    j = 0
    clipped = 0
    status[b] = OK
    for k in range(n_steps + 1):
        t = k * dt
        if k == 0:
            _disturbance_at(distb, ndb, t, d)  # later steps reuse d(t) from the RK4 stage
        if k % n_sub == 0:
            if afc:  # measured acceleration at t with the previous command still applied
                _derivative(s, u[0], u[1], u[2], u[3], wr, vpb, d, tmp)
                for i in range(6):
                    acc[i] = tmp[6 + i]
            for i in range(4):
                up[i] = u[i]
            _reference_at(segb, nsb, t, ref)
            _controller_step(cpb, cs, s, ref, acc, up, ts, u, rates, work)
            clipped += _rotor_speed_squares(u[0], u[1], u[2], u[3], vpb, w2)
            wr = _relative_rotor_speed(w2)
        _derivative(s, u[0], u[1], u[2], u[3], wr, vpb, d, k1)
        if do_metrics:
            if k % n_sub == 0:  # the controller's reference is this sample's
                accumulate(o_met[b], ycfg[b], gcfg[b], k, s, ref, k1[6:], dt)
            else:
                _reference_at(segb, nsb, t, tmp)
                accumulate(o_met[b], ycfg[b], gcfg[b], k, s, tmp, k1[6:], dt)
        if record and k % save_every == 0:
            _reference_at(segb, nsb, t, tmp)
            for i in range(4):
                o_ref[b, j, i] = tmp[i]
            for i in range(N_STATE):
                o_x[b, j, i] = s[i]
            for i in range(4):
                o_u[b, j, i] = u[i]
                o_w[b, j, i] = math.sqrt(w2[i])
            for i in range(6):
                o_acc[b, j, i] = k1[6 + i]
                o_d[b, j, i] = d[i]
                o_in[b, j, i] = cs[CS_IN + i]
            j += 1
        if k == n_steps:
            break
        _rk4_step(s, u, wr, vpb, distb, ndb, t, (k + 1) * dt, dt, d, k1, k2, k3, k4, tmp)
        if _diverged(s, bounds[b]):
            status[b] = DIVERGED
            t_fail[b] = (k + 1) * dt
            for i in range(N_STATE):
                bad_state[b, i] = s[i]
            break
    n_valid[b] = j
    clip_count[b] = clipped


@nb.njit(**JIT, parallel=True)
def run_batch(
    x0, vp, cp, dist, nd, segs, nseg, bounds, dt, n_steps, n_sub, save_every,
    o_x, o_ref, o_u, o_w, o_acc, o_d, o_in, status, n_valid, t_fail, bad_state, clip_count,
    do_metrics, ycfg, gcfg, o_met,
):  # fmt: skip
    """Simulate B scenarios of any built-in scheme; all outputs are preallocated."""
    for b in nb.prange(x0.shape[0]):
        buf = np.empty(_SCRATCH)
        _run_one(
            b, x0, vp, cp, dist, nd, segs, nseg, bounds, dt, n_steps, n_sub, save_every,
            o_x, o_ref, o_u, o_w, o_acc, o_d, o_in, status, n_valid, t_fail, bad_state,
            clip_count, buf, do_metrics, ycfg, gcfg, o_met,
        )  # fmt: skip


@nb.njit(**JIT)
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


@nb.njit(**JIT)
def diverged_batch(s, bounds, out):
    for b in range(s.shape[0]):
        out[b] = _diverged(s[b], bounds[b])


@nb.njit(**JIT)
def signals_batch(dist, nd, segs, nseg, t, d_out, ref_out):
    """Disturbance (B, 6) and reference (B, 4) of every lane at time ``t``."""
    for b in range(dist.shape[0]):
        _disturbance_at(dist[b], nd[b], t, d_out[b])
        _reference_at(segs[b], nseg[b], t, ref_out[b])


@nb.njit(**JIT)
def ivp_rhs(t, y, vp, cp, dist, nd, segs, nseg, out, u):
    """Continuous-time closed loop for solve_ivp: plant (12) + the PID integrator and filter
    states (12). Scheme pid only (its other controller states stay zero, and are left out
    of the ODE so they do not dilute the solver's error norm). Writes dy/dt into ``out``
    (24,) and U into ``u``."""
    ref = np.empty(4)
    d = np.empty(6)
    w2 = np.empty(4)
    rates = np.empty(N_CSTATE)
    work = np.empty(N_WORK)
    s = y[:N_STATE]
    cs = np.zeros(N_CSTATE)
    for i in range(12):
        cs[i] = y[N_STATE + i]
    _reference_at(segs, nseg, t, ref)
    zeros = np.zeros(6)
    _scheme_eval(cp, cs, s, ref, zeros, zeros[:4], 1.0, u, rates, work, False)
    _rotor_speed_squares(u[0], u[1], u[2], u[3], vp, w2)
    wr = _relative_rotor_speed(w2)
    _disturbance_at(dist, nd, t, d)
    _derivative(s, u[0], u[1], u[2], u[3], wr, vp, d, out[:N_STATE])
    for i in range(12):
        out[N_STATE + i] = rates[i]
