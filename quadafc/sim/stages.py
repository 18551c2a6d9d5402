"""Sensor and actuator stages of the compiled loop (signatures in
:mod:`quadafc.sim._loop_template`). Today both are the paper's ideal ones: the controller
measures the true state and the model's own acceleration, and the plant receives exactly
the commanded inputs."""

from __future__ import annotations

from quadafc._jit import kernel
from quadafc.model.dynamics import _derivative, _rotor_speed_squares
from quadafc.records import M_ACC, M_STATE, M_T, M_TS, M_UPREV

__all__ = ["ideal_actuators", "ideal_sensors", "ideal_sensors_no_accel"]


@kernel
def ideal_sensors(sp, ss, t, ts, s, u, wr, vp, d, meas, scratch):
    """The paper's measurement: the true state, and as alpha' the model's accelerations
    at t with the previous input ``u`` still applied (AFC's one-sample delay, which breaks
    the algebraic loop), and that input as T'."""
    meas[M_T] = t
    meas[M_TS] = ts
    for i in range(12):
        meas[M_STATE + i] = s[i]
    _derivative(s, u[0], u[1], u[2], u[3], wr, vp, d, scratch)
    for i in range(6):
        meas[M_ACC + i] = scratch[6 + i]
    for i in range(4):
        meas[M_UPREV + i] = u[i]


@kernel
def ideal_sensors_no_accel(sp, ss, t, ts, s, u, wr, vp, d, meas, scratch):
    """As :func:`ideal_sensors` without the acceleration (left at zero), for controllers
    that declare ``needs_accel = False``: saves one model evaluation per sample."""
    meas[M_T] = t
    meas[M_TS] = ts
    for i in range(12):
        meas[M_STATE + i] = s[i]
    for i in range(4):
        meas[M_UPREV + i] = u[i]


@kernel
def ideal_actuators(ap, as_, u_cmd, ts, u, w2, vp):
    """The paper's actuators: the plant receives the command as it is; the rotor speeds
    (for the gyroscopic term and the records) invert eq. (21), a negative square clipped
    to zero. Returns how many rotors were clipped."""
    for i in range(4):
        u[i] = u_cmd[i]
    return _rotor_speed_squares(u[0], u[1], u[2], u[3], vp, w2)
