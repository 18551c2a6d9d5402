"""Attitude arithmetic for the estimators: unit quaternions, the paper's Euler angles and the
rates between them, as scalar kernels (each returns a tuple, so a lane rewrite calls them
as they are).

Conventions: a quaternion ``(q0, q1, q2, q3)`` (scalar first) rotates the body frame into
the world frame, R(q) v_body = v_world; the Euler angles are the paper's Z-Y-X ones, R =
Rz(psi) Ry(theta) Rx(phi) (:func:`euler_matrix`);
attitude errors are rotation vectors in the body frame, R_true = R_est exp([delta]x).

The paper's gyroscope reads the Euler-angle rates (its eqs. 18-20 stand them for the body
rates); :func:`rate_matrix` is W(phi, theta), which turns them into the body rates omega = W
(phi', theta', psi'), and :func:`euler_rates` turns body rates back.
tests/test_estimators.py checks every function against ``scipy.spatial.transform.Rotation``.
"""

from __future__ import annotations

import math

from quadafc._jit import kernel
from quadafc._math import sincos

__all__ = [
    "euler_matrix",
    "euler_rates",
    "quat_error",
    "quat_from_euler",
    "quat_mul",
    "rate_matrix",
    "rotate",
    "rotate_back",
    "rotate_euler",
]


@kernel
def quat_mul(a0, a1, a2, a3, b0, b1, b2, b3):
    """The Hamilton product a b."""
    return (a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
            a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
            a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
            a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0)  # fmt: skip


@kernel
def quat_from_euler(phi, theta, psi):
    """The quaternion of the Z-Y-X Euler angles, with q0 >= 0."""
    cf, sf = math.cos(0.5 * phi), math.sin(0.5 * phi)
    ct, st = math.cos(0.5 * theta), math.sin(0.5 * theta)
    cp, sp = math.cos(0.5 * psi), math.sin(0.5 * psi)
    q0 = cf * ct * cp + sf * st * sp
    q1 = sf * ct * cp - cf * st * sp
    q2 = cf * st * cp + sf * ct * sp
    q3 = cf * ct * sp - sf * st * cp
    if q0 < 0.0:
        return -q0, -q1, -q2, -q3
    return q0, q1, q2, q3


@kernel
def rotate(q0, q1, q2, q3, x, y, z):
    """R(q) v: a body-frame vector in the world frame."""
    return ((1.0 - 2.0 * (q2 * q2 + q3 * q3)) * x + 2.0 * (q1 * q2 - q0 * q3) * y
            + 2.0 * (q1 * q3 + q0 * q2) * z,
            2.0 * (q1 * q2 + q0 * q3) * x + (1.0 - 2.0 * (q1 * q1 + q3 * q3)) * y
            + 2.0 * (q2 * q3 - q0 * q1) * z,
            2.0 * (q1 * q3 - q0 * q2) * x + 2.0 * (q2 * q3 + q0 * q1) * y
            + (1.0 - 2.0 * (q1 * q1 + q2 * q2)) * z)  # fmt: skip


@kernel
def rotate_back(q0, q1, q2, q3, x, y, z):
    """R(q)^T v: a world-frame vector in the body frame."""
    return rotate(q0, -q1, -q2, -q3, x, y, z)


@kernel
def quat_error(q0, q1, q2, q3, m0, m1, m2, m3):
    """The body-frame error of estimate ``q`` against measurement ``m``: vex of the
    antisymmetric part of R(q)^T R(m), 2 e0 (e1, e2, e3) for e = q* m (Mahony's error; the
    rotation vector to first order)."""
    e0, e1, e2, e3 = quat_mul(q0, -q1, -q2, -q3, m0, m1, m2, m3)
    return 2.0 * e0 * e1, 2.0 * e0 * e2, 2.0 * e0 * e3


@kernel
def euler_matrix(phi, theta, psi):
    """R = Rz(psi) Ry(theta) Rx(phi), row-major (9) (:func:`quadafc.model.sensors._rotation`
    writes it into an array)."""
    sf, cf = sincos(phi)
    st, ct = sincos(theta)
    sp, cp = sincos(psi)
    return (ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp,
            ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp,
            -st, sf * ct, cf * ct)  # fmt: skip


@kernel
def rotate_euler(phi, theta, psi, x, y, z):
    """R v for the Z-Y-X Euler angles: a body-frame vector in the world frame."""
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = euler_matrix(phi, theta, psi)
    return (r0 * x + r1 * y + r2 * z, r3 * x + r4 * y + r5 * z,
            r6 * x + r7 * y + r8 * z)  # fmt: skip


@kernel
def rate_matrix(phi, theta):
    """W(phi, theta), row-major (9): Euler-angle rates to body rates."""
    sf, cf = sincos(phi)
    st, ct = sincos(theta)
    return 1.0, 0.0, -st, 0.0, cf, sf * ct, 0.0, -sf, cf * ct


@kernel
def euler_rates(phi, theta, p, q, r):
    """The Z-Y-X Euler-angle rates of body rates (p, q, r): W(phi, theta)^-1 omega."""
    sf, cf = math.sin(phi), math.cos(phi)
    ct = math.cos(theta)
    tt = math.tan(theta)
    a = q * sf + r * cf
    return p + a * tt, q * cf - r * sf, a / ct
