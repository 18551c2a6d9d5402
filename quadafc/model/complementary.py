"""The complementary estimator (``[estimator] model = "complementary"``): Mahony's explicit
complementary filter for the attitude and a linear Kalman filter per axis for position and
velocity, run at every control sample after the sensors.

Attitude (Mahony, Hamel & Pflimlin 2008, on a unit quaternion). The gyroscope's reading g
(the paper's Euler-angle rates) becomes body rates omega = W(phi, theta) g - b with the
estimated attitude and bias b (body frame); the quaternion turns by the mean of the last two
samples' rates over the sample time (the trapezoid: a second-order hold). At a new pose
sample (and at a new accelerometer sample, if ``accel_weight > 0``) the error

    e = pose_weight * vex(Pa(R^T R_pose)) + accel_weight * (f / |f|) x (R^T e_z)

(the pose attitude against the estimate; the measured gravity direction against the
estimated one) turns the quaternion by kp e h and moves the bias by -ki e h, where h is the
sensor's sample time (so a slower sensor corrects as strongly per second).

Position and velocity, per world axis (x_k = (p, v)): prediction with the world-frame
acceleration a = R(q) f - g e_z, the mean of the last two samples' (u),

    x <- F x + B u,  P <- F P F^T + q_a B B^T,  F = [[1, Ts], [0, 1]],  B = [Ts^2 / 2, Ts],

q_a the accelerometer's per-reading variance; at a new pose sample the update with z =
(position, velocity) (or the position alone), H = I, R = diag(r_p, r_v), the covariance in
Joseph form; at a new barometer sample (``[sensors.barometer]``) the z filter's update
with that altitude alone. tests/test_estimators.py checks these two steps against ``filterpy``'s
``KalmanFilter`` on the same inputs.

The first sample starts the filter at the first pose reading (attitude, position,
velocity; covariance R). The pose reading's latency is not compensated here.
"""

from __future__ import annotations

from quadafc._jit import kernel
from quadafc.model.attitude import (
    euler_rates,
    quat_error,
    quat_from_euler,
    rotate_back,
    rotate_euler,
)
from quadafc.model.estimator import (
    EP_AFC,
    EP_G,
    EP_KI,
    EP_KP,
    EP_QA,
    EP_RB,
    EP_RP,
    EP_RV,
    EP_USEV,
    EP_WACC,
    EP_WPOSE,
    ES_B,
    ES_E,
    ES_G,
    ES_P,
    ES_P00,
    ES_P01,
    ES_P11,
    ES_V,
)
from quadafc.model.sensors import _B_LAT, _B_N, SP_ACC, SP_BARO, SP_POSE, SP_POSE_N, delivered
from quadafc.records import M_ACC, M_BARO, M_STATE

__all__ = ["complementary_step", "pv_predict", "pv_update"]


@kernel
def pv_predict(es, i, ts, u, qa):
    """Axis ``i``'s position and velocity filter over one sample ``ts`` with input
    acceleration ``u`` and input variance ``qa``."""
    p = es[ES_P + i]
    v = es[ES_V + i]
    h2 = 0.5 * ts * ts
    es[ES_P + i] = p + ts * v + h2 * u
    es[ES_V + i] = v + ts * u
    a = es[ES_P00 + i]
    b = es[ES_P01 + i]
    d = es[ES_P11 + i]
    es[ES_P00 + i] = a + 2.0 * ts * b + ts * ts * d + qa * h2 * h2
    es[ES_P01 + i] = b + ts * d + qa * h2 * ts
    es[ES_P11 + i] = d + qa * ts * ts


@kernel
def pv_update(es, i, zp, zv, rp, rv, use_v):
    """Axis ``i``'s filter updated with the measured position ``zp`` (variance ``rp``) and,
    if ``use_v``, velocity ``zv`` (variance ``rv``); the covariance in Joseph form."""
    a = es[ES_P00 + i]
    b = es[ES_P01 + i]
    d = es[ES_P11 + i]
    yp = zp - es[ES_P + i]
    if use_v:
        yv = zv - es[ES_V + i]
        s00 = a + rp
        s11 = d + rv
        det = s00 * s11 - b * b
        # K = P S^-1
        k00 = (a * s11 - b * b) / det
        k01 = (b * s00 - a * b) / det
        k10 = (b * s11 - d * b) / det
        k11 = (d * s00 - b * b) / det
        es[ES_P + i] += k00 * yp + k01 * yv
        es[ES_V + i] += k10 * yp + k11 * yv
        # (I - K) P (I - K)^T + K R K^T
        m00 = 1.0 - k00
        m01 = -k01
        m10 = -k10
        m11 = 1.0 - k11
        t00 = m00 * a + m01 * b
        t01 = m00 * b + m01 * d
        t10 = m10 * a + m11 * b
        t11 = m10 * b + m11 * d
        es[ES_P00 + i] = t00 * m00 + t01 * m01 + k00 * k00 * rp + k01 * k01 * rv
        es[ES_P01 + i] = t00 * m10 + t01 * m11 + k00 * k10 * rp + k01 * k11 * rv
        es[ES_P11 + i] = t10 * m10 + t11 * m11 + k10 * k10 * rp + k11 * k11 * rv
    else:
        s = a + rp
        k0 = a / s
        k1 = b / s
        es[ES_P + i] += k0 * yp
        es[ES_V + i] += k1 * yp
        m0 = 1.0 - k0
        es[ES_P00 + i] = m0 * m0 * a + k0 * k0 * rp
        es[ES_P01 + i] = m0 * (b - k1 * a) + k0 * k1 * rp
        es[ES_P11 + i] = d - 2.0 * k1 * b + k1 * k1 * a + k1 * k1 * rp


@kernel
def complementary_step(ep, es, sp, saux, c, ts, meas, aux):
    """One control sample ``c`` of the filter (module docstring): the readings in ``saux``
    (accelerometer 0-2, gyroscope 3-5, the IMU model's recorded columns) and the pose in
    ``meas``; the estimate replaces the measured state in ``meas`` and fills ``aux`` (the
    ``est_*`` columns)."""
    fx = saux[0]
    fy = saux[1]
    fz = saux[2]
    mphi = meas[M_STATE + 3]
    mtheta = meas[M_STATE + 4]
    mpsi = meas[M_STATE + 5]
    n_p = sp[SP_POSE_N]
    n_a = sp[SP_ACC + _B_N]
    new_p = delivered(c, int(sp[SP_POSE + 3]), int(n_p))
    new_a = delivered(c, int(sp[SP_ACC + _B_LAT]), int(n_a))
    if c == 0:  # start at the first pose reading
        for i in range(3):
            es[ES_E + i] = meas[M_STATE + 3 + i]
            es[ES_B + i] = 0.0
            es[ES_P + i] = meas[M_STATE + i]
            es[ES_V + i] = meas[M_STATE + 6 + i]
            es[ES_P00 + i] = ep[EP_RP]
            es[ES_P01 + i] = 0.0
            es[ES_P11 + i] = ep[EP_RV]
    else:
        # the gyroscope's Euler-angle rates, unbiased, integrated over the sample (trapezoid)
        h = 0.5 * ts
        for i in range(3):
            es[ES_E + i] += h * (saux[3 + i] + es[ES_G + i]) - ts * es[ES_B + i]
        phi = es[ES_E]
        theta = es[ES_E + 1]
        psi = es[ES_E + 2]
        # the corrections (body frame), each weighted by its sensor's sample time
        ex = 0.0
        ey = 0.0
        ez = 0.0
        if (new_p and ep[EP_WPOSE] != 0.0) or (new_a and ep[EP_WACC] != 0.0):
            q0, q1, q2, q3 = quat_from_euler(phi, theta, psi)
            if new_p and ep[EP_WPOSE] != 0.0:
                m0, m1, m2, m3 = quat_from_euler(mphi, mtheta, mpsi)
                dx, dy, dz = quat_error(q0, q1, q2, q3, m0, m1, m2, m3)
                wgt = ep[EP_WPOSE] * n_p * ts
                ex += wgt * dx
                ey += wgt * dy
                ez += wgt * dz
            nf = (fx * fx + fy * fy + fz * fz) ** 0.5
            if new_a and ep[EP_WACC] != 0.0 and nf > 0.0:
                vx, vy, vz = rotate_back(q0, q1, q2, q3, 0.0, 0.0, 1.0)
                ux = fx / nf
                uy = fy / nf
                uz = fz / nf
                wgt = ep[EP_WACC] * n_a * ts
                ex += wgt * (uy * vz - uz * vy)
                ey += wgt * (uz * vx - ux * vz)
                ez += wgt * (ux * vy - uy * vx)
            # a body-frame turn delta is the Euler-angle change W^-1 delta
            de0, de1, de2 = euler_rates(phi, theta, ex, ey, ez)
            kp = ep[EP_KP]
            ki = ep[EP_KI]
            es[ES_E] = phi + kp * de0
            es[ES_E + 1] = theta + kp * de1
            es[ES_E + 2] = psi + kp * de2
            es[ES_B] -= ki * de0
            es[ES_B + 1] -= ki * de1
            es[ES_B + 2] -= ki * de2
    # the specific force in the world frame with the (corrected) attitude: the position
    # filter's input and, with EP_AFC, AFC's alpha'
    ax, ay, az = rotate_euler(es[ES_E], es[ES_E + 1], es[ES_E + 2], fx, fy, fz)
    n_b = int(sp[SP_BARO + 3])
    if c != 0:
        # position and velocity, driven by the latest acceleration (the one the last
        # command produced: the reading before it belongs to the command before)
        qa = ep[EP_QA]
        pv_predict(es, 0, ts, ax, qa)
        pv_predict(es, 1, ts, ay, qa)
        pv_predict(es, 2, ts, az - ep[EP_G], qa)
        if new_p:
            use_v = ep[EP_USEV] != 0.0
            for i in range(3):
                pv_update(es, i, meas[M_STATE + i], meas[M_STATE + 6 + i], ep[EP_RP],
                          ep[EP_RV], use_v)  # fmt: skip
        if n_b > 0 and c % n_b == 0:  # a barometer reading: z (no latency)
            pv_update(es, 2, meas[M_BARO], 0.0, ep[EP_RB], 0.0, False)
    for i in range(3):
        es[ES_G + i] = saux[3 + i]
        meas[M_STATE + i] = es[ES_P + i]
        meas[M_STATE + 3 + i] = es[ES_E + i]
        meas[M_STATE + 6 + i] = es[ES_V + i]
        # the rates the controller reads: the gyroscope's, unbiased
        meas[M_STATE + 9 + i] = saux[3 + i] - es[ES_B + i]
    if ep[EP_AFC] != 0.0:  # AFC's force-channel alpha': the acceleration in the world frame
        meas[M_ACC] = ax
        meas[M_ACC + 1] = ay
        meas[M_ACC + 2] = az - ep[EP_G]
        for i in range(3):
            saux[6 + i] = meas[M_ACC + i]  # the alpha' AFC used, recorded
    for i in range(12):
        aux[i] = meas[M_STATE + i]
    for i in range(3):
        aux[12 + i] = es[ES_B + i]
        aux[15 + i] = es[ES_P00 + i]
        aux[18 + i] = es[ES_P11 + i]
    if n_b > 0:  # the column is there with a barometer only
        aux[21] = meas[M_BARO]
