"""Rigid-body dynamics of the quadrotor as printed in the paper, eqs. (10)-(12), (18)-(21).

The plant knows physics only: it takes the four control inputs U1..U4 and the six
disturbance accelerations and returns the state derivative. All kernels are Numba-compiled
scalar functions used inside the engine's loop; :func:`state_derivative` is the batched
NumPy-facing wrapper.
"""

from __future__ import annotations

import numpy as np

from quadafc._jit import kernel
from quadafc._layout import (
    N_STATE,
    PHI,
    PHID,
    PSI,
    PSID,
    THETA,
    THETAD,
    V_G,
    V_INV_IZZ,
    V_INV_M,
    V_JR_IXX,
    V_JR_IYY,
    V_K1,
    V_K2,
    V_K3,
    V_K4,
    V_K5,
    V_K6,
    V_KF,
    V_KM,
    V_L_IXX,
    V_L_IYY,
    V_RX,
    V_RY,
    V_RZ,
    XD,
    YD,
    ZD,
)
from quadafc._math import sincos, sqrt
from quadafc.model.params import VehicleParams

__all__ = ["rotor_speeds", "state_derivative"]


@kernel
def _rotor_speed_squares(u1, u2, u3, u4, vp, w2):
    """Invert eq. (21): squared rotor speeds from U1..U4. Negative squares are clipped to 0.

    Returns the number of rotors clipped (0..4); writes omega_i^2 into ``w2`` (shape (4,)).
    """
    kf = vp[V_KF]
    s = u1 / kf
    a = u4 / vp[V_KM]
    lo = 0.5 * (s - a)  # omega_1^2 + omega_2^2
    hi = 0.5 * (s + a)  # omega_3^2 + omega_4^2
    w2[0] = 0.5 * (lo - u3 / kf)
    w2[1] = 0.5 * (lo + u3 / kf)
    w2[2] = 0.5 * (hi + u2 / kf)
    w2[3] = 0.5 * (hi - u2 / kf)
    clipped = 0
    for i in range(4):
        if w2[i] < 0.0:
            w2[i] = 0.0
            clipped += 1
    return clipped


@kernel
def _relative_rotor_speed(w2):
    """omega_r = omega_1 + omega_2 - omega_3 - omega_4 (eq. 16), rad/s."""
    return sqrt(w2[0]) + sqrt(w2[1]) - sqrt(w2[2]) - sqrt(w2[3])  # (vectorisable sqrt)


@kernel
def _derivative(s, u1, u2, u3, u4, omega_r, vp, d, out):
    """State derivative of eqs. (10)-(12) and (18)-(20), written into ``out`` (shape (12,)).

    Parameters
    ----------
    s : state (12,): x, y, z [m], phi, theta, psi [rad], their rates.
    u1..u4 : control inputs: thrust [N], roll and pitch inputs [N] (moment l*U2, l*U3),
        yaw moment [N m].
    omega_r : relative rotor speed [rad/s] for the gyroscopic term.
    vp : vehicle parameters with derived constants (24,), VehicleParams.as_array().
    d : disturbance accelerations (6,): d1..d3 [m/s^2], M_dp, M_dq, M_dr [rad/s^2].
    """
    phi = s[PHI]
    theta = s[THETA]
    psi = s[PSI]
    p = s[PHID]
    q = s[THETAD]
    r = s[PSID]
    sphi, cphi = sincos(phi)
    sth, cth = sincos(theta)
    spsi, cpsi = sincos(psi)
    a = u1 * vp[V_INV_M]
    for i in range(6):
        out[i] = s[i + 6]
    out[6] = a * (cphi * sth * cpsi + sphi * spsi) - vp[V_K1] * s[XD] + d[0]  # (10)
    out[7] = a * (cphi * sth * spsi - sphi * cpsi) - vp[V_K2] * s[YD] + d[1]  # (11)
    out[8] = a * (cphi * cth) - vp[V_G] - vp[V_K3] * s[ZD] + d[2]  # (12)
    # (18)-(20): l U/I, gyroscopic -/+ rate Jr omega_r / I, inertia coupling, friction.
    out[9] = d[3] + vp[V_L_IXX] * u2 - q * omega_r * vp[V_JR_IXX] + r * q * vp[V_RX] - vp[V_K4] * p
    out[10] = d[4] + vp[V_L_IYY] * u3 + p * omega_r * vp[V_JR_IYY] + r * p * vp[V_RY] - vp[V_K5] * q
    out[11] = d[5] + u4 * vp[V_INV_IZZ] + p * q * vp[V_RZ] - vp[V_K6] * r


@kernel(nrt=True)
def _derivative_batch(states, u, vp, d, out, clipped):
    w2 = np.empty(4)
    for b in range(states.shape[0]):
        clipped[b] = _rotor_speed_squares(u[b, 0], u[b, 1], u[b, 2], u[b, 3], vp[b], w2)
        wr = _relative_rotor_speed(w2)
        _derivative(states[b], u[b, 0], u[b, 1], u[b, 2], u[b, 3], wr, vp[b], d[b], out[b])


def _vehicle_rows(vehicle: VehicleParams | np.ndarray, batch: int) -> np.ndarray:
    vp = vehicle.as_array() if isinstance(vehicle, VehicleParams) else np.asarray(vehicle, float)
    return np.ascontiguousarray(np.broadcast_to(vp, (batch, vp.shape[-1])), dtype=np.float64)


def state_derivative(
    state: np.ndarray,
    u: np.ndarray,
    vehicle: VehicleParams | np.ndarray | None = None,
    disturbance: np.ndarray | None = None,
) -> np.ndarray:
    """Time derivative of the state, eqs. (10)-(12) and (18)-(20), for a batch.

    Parameters
    ----------
    state : array, shape (B, 12)
        x, y, z [m], phi, theta, psi [rad], then their time derivatives.
    u : array, shape (B, 4)
        U1 [N], U2 [N], U3 [N], U4 [N m] (eqs. 9, 17).
    vehicle : VehicleParams or array (15,) or (B, 15), optional
        Table 3 parameters by default.
    disturbance : array, shape (B, 6), optional
        d1, d2, d3 [m/s^2] and M_dp, M_dq, M_dr [rad/s^2]; zero by default.

    Returns
    -------
    array, shape (B, 12)
    """
    state = np.ascontiguousarray(np.atleast_2d(state), dtype=np.float64)
    batch = state.shape[0]
    if state.shape[1] != N_STATE:
        raise ValueError(f"state: shape {state.shape}; expected (B, 12)")
    u = np.ascontiguousarray(np.broadcast_to(u, (batch, 4)), dtype=np.float64)
    vp = _vehicle_rows(vehicle if vehicle is not None else VehicleParams(), batch)
    d = np.zeros((batch, 6)) if disturbance is None else disturbance
    d = np.ascontiguousarray(np.broadcast_to(d, (batch, 6)), dtype=np.float64)
    out = np.empty((batch, N_STATE))
    clipped = np.empty(batch, dtype=np.int64)
    _derivative_batch(state, u, vp, d, out, clipped)
    return out


def rotor_speeds(u: np.ndarray, vehicle: VehicleParams | None = None) -> np.ndarray:
    """Rotor speeds omega_1..omega_4 [rad/s] from U1..U4 by inverting eq. (21).

    Parameters
    ----------
    u : array, shape (B, 4)

    Returns
    -------
    array, shape (B, 4); a negative omega_i^2 is clipped to 0.
    """
    u = np.ascontiguousarray(np.atleast_2d(u), dtype=np.float64)
    vp = (vehicle or VehicleParams()).as_array()
    out = np.empty_like(u)
    w2 = np.empty(4)
    for b in range(u.shape[0]):
        _rotor_speed_squares(u[b, 0], u[b, 1], u[b, 2], u[b, 3], vp, w2)
        out[b] = np.sqrt(w2)
    return out
