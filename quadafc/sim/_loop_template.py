"""The compiled time loop (template): reference -> sensors -> controller -> actuators ->
plant (RK4) -> record / online metrics.

:mod:`quadafc.sim.loop` writes a copy of this file per controller and pipeline
(:mod:`quadafc.sim.pipeline`) with the block between the ``stages`` markers replaced: the
controller's ``step`` (a scheme's generated step or a user's own function) and every
role's kernel bound under the role's name. Each generated copy is cached on disk. The loop
advances a batch from step ``k0`` to ``k1`` and keeps everything it needs to continue in
``carry`` and the controller state ``X``, so a run in segments equals the run in one go to
the bit. The lane loop (:mod:`quadafc.sim._lane_template`) is generated from this module's
own bindings and :func:`plant_step`, so the two never drift apart; they call the stages in
the same order (tests/test_pipeline.py compares the two call sequences).

Stage signatures: :data:`quadafc.sim.pipeline.ROLES` (all arrays float64, one lane):

- ``wind_step(wp, ws, k, t, vp, d, dtot, aux)``, every plant step: the total disturbance
  ``dtot`` (6) the plant sees at step ``k``: ``d`` (the disturbance signals at ``t``) and
  the wind's drag (parameters ``wp``, state ``ws``).
- ``sensor_step(sp, ss, as_, c, t, ts, s, u, wr, vp, d, meas, scratch, aux)``, every control
  sample ``c``: fills the measurement record ``meas`` (:mod:`quadafc.records`) from the
  true state ``s`` (12,), the input ``u`` (4,) applied over the last plant step, the
  rotor-speed sum ``wr``, the vehicle ``vp``, the total disturbance ``d`` at ``t`` and the
  actuator state ``as_``; ``sp``/``ss`` are its parameters and state, ``scratch`` (48,).
- ``estimator_step(ep, es, sp, saux, c, t, ts, s, meas, aux)``, every control sample after
  the sensors: replaces the measured state in ``meas`` by the estimate, from the readings
  (``saux``: the sensors' recorded columns) and the pose in ``meas``; ``sp`` the sensors'
  parameters, ``ep``/``es`` its own (:mod:`quadafc.model.estimator`); the true state ``s``
  only to record the estimate's consistency.
- ``ctl_step(p, x, meas, ref, u)``: the controller (:mod:`quadafc.control.protocol`).
- ``actuator_step(ap, as_, u_cmd, ts, u, w2, vp, aux)``, every control sample: turns the
  command into the input applied to the plant ``u`` (4,) and the squared rotor speeds
  ``w2`` (4,), or into the motors' commands; returns how many rotors were clipped.
- ``motor_step(ap, as_, u, w2, vp, wr)``, every plant step: advances the motors (if any),
  updating ``u`` and ``w2``; returns omega_r.
- ``disturbance_at(table, n, t, out)``, ``wind_force(ws, vp, d, dtot)``, ``derivative(s,
  u1, u2, u3, u4, omega_r, vp, d, out)``: what :func:`plant_step` integrates.
- ``bad_accel(f)``, ``diverged(s, bounds)``: the divergence tests.

Each stage writes the columns it records into ``aux``: its own block of the lane's recorded
columns, which starts at the constant ``AUX_ACTUATORS``, ``AUX_SENSORS``, ``AUX_ESTIMATOR``
or ``AUX_WIND`` (:func:`quadafc.sim.stages.aux_blocks`).
"""

# ruff: noqa: I001
import math

import numba
import numpy as np

from quadafc._layout import N_STATE
from quadafc.analysis.online import accumulate
from quadafc.records import M_STATE, M_TS, N_MEAS, N_REF
from quadafc.signals.references import _reference_at, _reference_full

# <stages>
from quadafc._jit import JIT, KERNEL
from quadafc.control._cascade_step import step as ctl_step
from quadafc.model.dynamics import _derivative as derivative
from quadafc.model.dynamics import _relative_rotor_speed as omega_r
from quadafc.signals.disturbances import _disturbance_at as disturbance_at
from quadafc.sim.kernels import _bad_accel as bad_accel
from quadafc.sim.kernels import _diverged as diverged
from quadafc.sim.stages import ideal_actuators as actuator_step
from quadafc.sim.stages import ideal_sensors as sensor_step
from quadafc.sim.stages import no_estimator as estimator_step
from quadafc.sim.stages import no_motors as motor_step
from quadafc.sim.stages import no_wind as wind_step
from quadafc.sim.stages import no_wind_force as wind_force

_CACHE = False
_KERNEL = KERNEL  # the package kernels' options (the generated copy holds them as text)
_JIT = JIT
NEEDS_ACCEL = False
ctl_evaluate = None
AUX_ACTUATORS, AUX_SENSORS, AUX_ESTIMATOR, AUX_WIND = 0, 0, 0, 0
# </stages>

# Carry: what a lane keeps between steps and between segments.
CA_S = 0  # plant state (12)
CA_U = 12  # input applied to the plant (4)
CA_W2 = 16  # squared rotor speeds (4)
CA_WR = 20  # relative rotor speed omega_r
CA_D = 21  # disturbance at the current step (6), reused from the last RK4 stage
CA_CLIP = 27  # clipped rotor-samples so far
CA_STATUS = 28  # 0 running, 1 diverged
CA_TFAIL = 29  # time of divergence, s
CA_BAD = 30  # state at divergence (12)
N_CARRY = 42
# Per-lane scratch (nothing persists): k1..k4, tmp, the sensors' scratch, meas, ref, the
# command, the total disturbance.
_SCRATCH = 10 * N_STATE + N_MEAS + N_REF + 4 + 6


@numba.njit(cache=_CACHE, **_KERNEL)
def plant_step(s, u, wr, vp, dist, nd, t, t1, dt, d, k1, k2, k3, k4, tmp, ws, dtot):
    """One classical RK4 step of the plant from ``t`` to ``t1`` with U and the wind held;
    ``k1`` holds f(t, s) on entry; leaves ``d`` the disturbance signals at ``t1``."""
    h2 = 0.5 * dt
    for i in range(N_STATE):
        tmp[i] = s[i] + h2 * k1[i]
    disturbance_at(dist, nd, t + h2, d)
    wind_force(ws, vp, d, dtot)
    derivative(tmp, u[0], u[1], u[2], u[3], wr, vp, dtot, k2)
    for i in range(N_STATE):
        tmp[i] = s[i] + h2 * k2[i]
    derivative(tmp, u[0], u[1], u[2], u[3], wr, vp, dtot, k3)
    for i in range(N_STATE):
        tmp[i] = s[i] + dt * k3[i]
    disturbance_at(dist, nd, t1, d)
    wind_force(ws, vp, d, dtot)
    derivative(tmp, u[0], u[1], u[2], u[3], wr, vp, dtot, k4)
    h6 = dt / 6.0
    for i in range(N_STATE):
        s[i] += h6 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@numba.njit(cache=_CACHE, **_KERNEL)
def signals_at(dist, nd, t, d):
    """The disturbance signals at ``t`` (the first step's; later steps reuse the RK4's)."""
    disturbance_at(dist, nd, t, d)


@numba.njit(cache=_CACHE, **_KERNEL)
def run_lane(b, a, k0, k1, save_every, do_metrics, buf):
    """Advance lane ``b`` of the batch ``a`` (a :class:`~quadafc.sim.loop_record.LoopRecord`)
    from step ``k0`` to ``k1`` (exclusive), recording every ``save_every``-th step and
    accumulating the online metrics when ``do_metrics``; ``buf`` is ``_SCRATCH`` floats of
    scratch. The per-lane entry of the loop (the Gymnasium driver calls it with each
    lane's own step counter)."""
    c = a.carry[b]
    if c[CA_STATUS] != 0.0:
        a.n_valid[b] = 0
        return
    o = 0
    f1 = buf[o : o + N_STATE]
    o += N_STATE
    f2 = buf[o : o + N_STATE]
    o += N_STATE
    f3 = buf[o : o + N_STATE]
    o += N_STATE
    f4 = buf[o : o + N_STATE]
    o += N_STATE
    tmp = buf[o : o + N_STATE]
    o += 2 * N_STATE
    sbuf = buf[o : o + 4 * N_STATE]
    o += 4 * N_STATE
    meas = buf[o : o + N_MEAS]
    o += N_MEAS
    ref = buf[o : o + N_REF]
    o += N_REF
    ucmd = buf[o : o + 4]
    o += 4
    dtot = buf[o : o + 6]
    for i in range(_SCRATCH):  # nothing of another lane (or of np.empty) reaches the stages
        buf[i] = 0.0
    s = c[CA_S : CA_S + N_STATE]
    u = c[CA_U : CA_U + 4]
    w2 = c[CA_W2 : CA_W2 + 4]
    d = c[CA_D : CA_D + 6]
    p = a.P[b]
    x = a.X[b]
    sp = a.SP[b]
    ss = a.SS[b]
    ap = a.AP[b]
    as_ = a.AS[b]
    wp = a.WP[b]
    ws = a.WS[b]
    ep = a.EP[b]
    es = a.ES[b]
    auxb = a.AUX[b]
    aux_a = auxb[AUX_ACTUATORS:]  # each stage's own block of the recorded columns
    aux_s = auxb[AUX_SENSORS:]
    aux_e = auxb[AUX_ESTIMATOR:]
    aux_w = auxb[AUX_WIND:]
    n_aux = a.o_aux.shape[2]
    vpb = a.vp[b]
    distb = a.dist[b]
    segb = a.segs[b]
    ndb = a.nd[b]
    nsb = a.nseg[b]
    dt = a.dt
    n_steps = a.n_steps
    n_sub = a.n_sub
    ts = dt * n_sub
    wr = c[CA_WR]
    clipped = 0
    j0 = (k0 + save_every - 1) // save_every if save_every > 0 else 0
    j = 0
    for k in range(k0, min(k1, n_steps + 1)):
        t = k * dt
        if k == 0:
            signals_at(distb, ndb, t, d)  # later steps reuse d(t) from the RK4 stage
        wind_step(wp, ws, k, t, vpb, d, dtot, aux_w)
        if k % n_sub == 0:
            sensor_step(sp, ss, as_, k // n_sub, t, ts, s, u, wr, vpb, dtot, meas, sbuf, aux_s)
            estimator_step(ep, es, sp, aux_s, k // n_sub, t, ts, s, meas, aux_e)
            _reference_full(segb, nsb, t, ref)
            for i in range(4):  # an output the step leaves unwritten is zero, as in NumPy
                ucmd[i] = 0.0
            ctl_step(p, x, meas, ref, ucmd)
            clipped += actuator_step(ap, as_, ucmd, ts, u, w2, vpb, aux_a)
            wr = omega_r(w2)
        wr = motor_step(ap, as_, u, w2, vpb, wr)
        derivative(s, u[0], u[1], u[2], u[3], wr, vpb, dtot, f1)
        if bad_accel(f1):
            c[CA_STATUS] = 1.0
            c[CA_TFAIL] = t
            for i in range(N_STATE):
                c[CA_BAD + i] = s[i]
            break
        rec = save_every > 0 and k % save_every == 0
        if k % n_sub != 0 and (do_metrics or rec):
            # between control samples only the positions are wanted, once for both uses
            # (the controller reads ref only at its samples, where the stage refills it)
            _reference_at(segb, nsb, t, ref)
        if do_metrics:
            accumulate(a.acc[b], a.ycfg[b], a.gcfg[b], k, s, ref, f1[6:], dt)
        if rec:
            jj = k // save_every - j0
            for i in range(4):
                a.o_ref[b, jj, i] = ref[i]
            for i in range(N_STATE):
                a.o_x[b, jj, i] = s[i]
            for i in range(4):
                a.o_u[b, jj, i] = u[i]
                a.o_w[b, jj, i] = math.sqrt(w2[i])
            for i in range(6):
                a.o_acc[b, jj, i] = f1[6 + i]
                a.o_d[b, jj, i] = d[i]
            for i in range(a.probe_idx.shape[0]):
                a.o_probe[b, jj, i] = x[a.probe_idx[i]]
            for i in range(n_aux):
                a.o_aux[b, jj, i] = auxb[i]
            j = jj + 1
        if k == n_steps:
            break
        plant_step(s, u, wr, vpb, distb, ndb, t, (k + 1) * dt, dt, d, f1, f2, f3, f4, tmp, ws,
                   dtot)  # fmt: skip
        if diverged(s, a.bounds[b]):
            c[CA_STATUS] = 1.0
            c[CA_TFAIL] = (k + 1) * dt
            for i in range(N_STATE):
                c[CA_BAD + i] = s[i]
            break
    c[CA_WR] = wr
    c[CA_CLIP] += clipped
    a.n_valid[b] = j


@numba.njit(cache=_CACHE, **_JIT)
def run_batch(lo, hi, a, k0, k1, save_every, do_metrics):
    """Advance lanes ``lo``..``hi - 1`` of the batch ``a`` (a
    :class:`~quadafc.sim.loop_record.LoopRecord`) from step ``k0`` to ``k1`` (exclusive);
    its outputs are preallocated for the samples this call records. It releases the GIL:
    the caller runs chunks of lanes on threads (quadafc.sim.loop), which costs none of the
    compile time of Numba's ``parallel=True`` (measured: 2.4 s of 6 s per loop)."""
    buf = np.empty(_SCRATCH)
    for b in range(lo, hi):
        run_lane(b, a, k0, k1, save_every, do_metrics, buf)


@numba.njit(cache=_CACHE, **_JIT)
def ivp_rhs(t, y, vp, p, x, o_rates, dist, nd, segs, nseg, meas, ref, out, u, w2, d, empty):
    """Continuous-time closed loop for solve_ivp: plant (12) + the cascade's 12 PID
    integrator and filter states (at the start of ``x``; their rates at ``x[o_rates:]``)
    -> dy/dt into ``out``. Needs a controller module with ``evaluate(p, x, meas, ref, u,
    discrete)``; no measured acceleration or previous command (AFC is not continuous)."""
    for i in range(12):
        x[i] = y[N_STATE + i]
        meas[M_STATE + i] = y[i]
    meas[M_TS] = 1.0
    _reference_full(segs, nseg, t, ref)
    ctl_evaluate(p, x, meas, ref, u, False)
    actuator_step(empty, empty, u, 1.0, u, w2, vp, empty)
    wr = omega_r(w2)
    disturbance_at(dist, nd, t, d)
    derivative(y, u[0], u[1], u[2], u[3], wr, vp, d, out)
    for i in range(12):
        out[N_STATE + i] = x[o_rates + i]
