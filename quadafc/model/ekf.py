"""The error-state extended Kalman filter (``[estimator] model = "ekf"``), run at every
control sample after the sensors.

Nominal state: position p, velocity v (world frame), the attitude as the paper's Z-Y-X
Euler angles e, the gyroscope bias b_g (in the Euler-angle rates the paper's gyroscope
reads) and the accelerometer bias b_a (body frame). Error state (15): dp, dv, dtheta (the
attitude error as a body-frame rotation vector, R_true = R_est exp([dtheta]x): the
quaternion error to first order), db_g, db_a.

Prediction (IMU mechanisation, every control sample Ts; readings f, specific force, and g):

    e <- e + Ts (g_k + g_(k-1)) / 2 - Ts b_g        (the plant's kinematics, trapezoid)
    a = R(e) (f - b_a) - grav e_z,   p <- p + Ts v + Ts^2 / 2 a,   v <- v + Ts a
    P <- F P F^T + Q,  F = I + Ts A:
        dp' = dv,  dv' = -R [f - b_a]x dtheta - R db_a,
        dtheta' = -[omega]x dtheta - W db_g      (omega = W(e) (g - b_g), the body rates)
    Q = Ts diag(0, N_a^2 I, N_g^2 W W^T, K_g^2 I, K_a^2 I)

(N: the noise densities, K: the bias random-walk densities the filter assumes). F P F^T is
computed as (F P) F^T on the blocks of A, exactly. The nominal state is predicted at every
sample; the covariance every ``covariance_period`` (PX4 EKF2's 10 ms by default) and just
before each update, over the samples since its last prediction in one step: Ts above is then
that interval, A taken at its last sample (the cost of a 15 x 15 prediction is most of the
filter's; its error is second order in the interval).

Update at each new pose sample: position, velocity and the Euler angles, each component a
scalar update in turn (the pose noises are independent per component), the attitude ones
with H = the row of W^-1 that maps dtheta to that angle; the covariance in Joseph form
(P <- (I - K H) P (I - K H)^T + K R K^T, symmetric by construction); after each, the error
is folded into the nominal state. The normalised innovations squared add up to the pose
update's NIS (for independent components the sum of the sequential ones equals the joint
y^T S^-1 y). The Joseph form is evaluated on the upper triangle and mirrored, so P stays
exactly symmetric.

Barometer (``[sensors.barometer]``): at each of its samples a scalar update of z (H = e_3
on dp), fused on the filter's horizon like the pose: the ring keeps each sample's barometer
reading, and the reading taken at the horizon's sample is fused when the horizon reaches
it. The filter assumes an unbiased barometer (no bias state: a barometer's offset goes
into z, weighed against the pose sensor's z by the two variances).

Latency (``latency = "compensate"``, the default): the filter runs ``L`` samples behind,
on the time horizon of the late pose reading (as PX4's EKF2 does): each sample it predicts
with the IMU readings of L samples ago (kept in a ring of LMAX + 2), fuses the pose reading
that arrives now, which was taken then, and the controller reads the output state replayed
forward through the buffered readings to now (after an update; in between the output
advances one sample with the newest reading, which is the same arithmetic). ``"ignore"``:
the late reading is fused as if it were current.

In the lane kernel the filter runs per lane on strided views of the lane's rows
(``kernel(lane_view=True)``): its covariance arithmetic, unrolled for lanes, was more
source than Numba compiles in ten minutes.

NEES: the normalised estimation error squared of position, velocity and attitude (9
degrees of freedom) at the filter's horizon after each update (pose or barometer; held in
between), against the true state (which the simulator passes for this record only; the
filter never reads it); NIS: that of the last pose update (``est_update`` is 1 at the
samples with one).
"""

from __future__ import annotations

import math

from quadafc._jit import kernel
from quadafc.model.attitude import (
    euler_matrix,
    euler_rates,
    quat_error,
    quat_from_euler,
    rate_matrix,
    rotate_euler,
)
from quadafc.model.estimator import (
    EK_AFC,
    EK_CPN,
    EK_G,
    EK_LAG,
    EK_P0BA,
    EK_P0BG,
    EK_QA,
    EK_QBA,
    EK_QBG,
    EK_QG,
    EK_RA,
    EK_RB,
    EK_RP,
    EK_RV,
    EK_USEA,
    EK_USEV,
    EKS_CH,
    EKS_COL,
    EKS_NEES,
    EKS_NIS,
    EKS_P,
    EKS_PEND,
    EKS_RING,
    EKS_RW,
    EKS_T,
    EKS_UPD,
    EKS_XD,
    EKS_XO,
    N_RING,
)
from quadafc.model.sensors import SP_BARO, SP_POSE, SP_POSE_N, delivered
from quadafc.records import M_ACC, M_BARO, M_STATE

__all__ = ["ekf_step"]

N = 15  # the error state
RW = EKS_RW  # a ring entry: f (3), g (3), the true p, v, e (9), the barometer (2)


@kernel
def _nominal(es, o, f0, f1, f2, g0, g1, g2, h0, h1, h2, ts, grav):
    """One prediction of the nominal p, v, e at ``es[o:]`` (biases from the horizon state)
    with readings f, g and the previous gyroscope reading h."""
    xd = EKS_XD
    for i in range(3):
        gi = g0 if i == 0 else g1 if i == 1 else g2
        hi = h0 if i == 0 else h1 if i == 1 else h2
        es[o + 6 + i] += 0.5 * ts * (gi + hi) - ts * es[xd + 9 + i]
    ax, ay, az = rotate_euler(es[o + 6], es[o + 7], es[o + 8], f0 - es[xd + 12],
                              f1 - es[xd + 13], f2 - es[xd + 14])  # fmt: skip
    az -= grav
    h = 0.5 * ts * ts
    es[o] += ts * es[o + 3] + h * ax
    es[o + 1] += ts * es[o + 4] + h * ay
    es[o + 2] += ts * es[o + 5] + h * az
    es[o + 3] += ts * ax
    es[o + 4] += ts * ay
    es[o + 5] += ts * az


@kernel
def _rows(es, dst, src, m0, m1, m2, m3, m4, m5, m6, m7, m8, h):
    """Rows dst..dst+2 (of the 15 x 15 at their offsets) += h M rows src..src+2."""
    for c in range(N):
        a = es[src + c]
        b = es[src + N + c]
        d = es[src + 2 * N + c]
        es[dst + c] += h * (m0 * a + m1 * b + m2 * d)
        es[dst + N + c] += h * (m3 * a + m4 * b + m5 * d)
        es[dst + 2 * N + c] += h * (m6 * a + m7 * b + m8 * d)


@kernel
def _cols(es, dst, src, m0, m1, m2, m3, m4, m5, m6, m7, m8, h):
    """Columns dst..dst+2 += h (columns src..src+2) M^T."""
    for r in range(N):
        a = es[src + r * N]
        b = es[src + r * N + 1]
        d = es[src + r * N + 2]
        es[dst + r * N] += h * (m0 * a + m1 * b + m2 * d)
        es[dst + r * N + 1] += h * (m3 * a + m4 * b + m5 * d)
        es[dst + r * N + 2] += h * (m6 * a + m7 * b + m8 * d)


@kernel
def _cov_predict(ep, es, ts, f0, f1, f2, g0, g1, g2, h0, h1, h2):
    """P <- F P F^T + Q over one sample (module docstring), at the horizon state."""
    xd = EKS_XD
    p_ = EKS_P
    t_ = EKS_T
    phi = es[xd + 6]
    theta = es[xd + 7]
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = euler_matrix(phi, theta, es[xd + 8])
    w0, w1, w2, w3, w4, w5, w6, w7, w8 = rate_matrix(phi, theta)
    fx = f0 - es[xd + 12]
    fy = f1 - es[xd + 13]
    fz = f2 - es[xd + 14]
    # M1 = -R [f]x
    a0 = -(r1 * fz - r2 * fy)
    a1 = -(r2 * fx - r0 * fz)
    a2 = -(r0 * fy - r1 * fx)
    a3 = -(r4 * fz - r5 * fy)
    a4 = -(r5 * fx - r3 * fz)
    a5 = -(r3 * fy - r4 * fx)
    a6 = -(r7 * fz - r8 * fy)
    a7 = -(r8 * fx - r6 * fz)
    a8 = -(r6 * fy - r7 * fx)
    # omega = W (g_mean - b_g)
    u0 = 0.5 * (g0 + h0) - es[xd + 9]
    u1 = 0.5 * (g1 + h1) - es[xd + 10]
    u2 = 0.5 * (g2 + h2) - es[xd + 11]
    ox = w0 * u0 + w1 * u1 + w2 * u2
    oy = w3 * u0 + w4 * u1 + w5 * u2
    oz = w6 * u0 + w7 * u1 + w8 * u2
    # T = F P
    for i in range(N * N):
        es[t_ + i] = es[p_ + i]
    for c in range(N):
        for r in range(3):
            es[t_ + r * N + c] += ts * es[p_ + (3 + r) * N + c]
    _rows(es, t_ + 3 * N, p_ + 6 * N, a0, a1, a2, a3, a4, a5, a6, a7, a8, ts)
    _rows(es, t_ + 3 * N, p_ + 12 * N, -r0, -r1, -r2, -r3, -r4, -r5, -r6, -r7, -r8, ts)
    _rows(es, t_ + 6 * N, p_ + 6 * N, 0.0, oz, -oy, -oz, 0.0, ox, oy, -ox, 0.0, ts)
    _rows(es, t_ + 6 * N, p_ + 9 * N, -w0, -w1, -w2, -w3, -w4, -w5, -w6, -w7, -w8, ts)
    # P = T F^T
    for i in range(N * N):
        es[p_ + i] = es[t_ + i]
    for r in range(N):
        for c in range(3):
            es[p_ + r * N + c] += ts * es[t_ + r * N + 3 + c]
    _cols(es, p_ + 3, t_ + 6, a0, a1, a2, a3, a4, a5, a6, a7, a8, ts)
    _cols(es, p_ + 3, t_ + 12, -r0, -r1, -r2, -r3, -r4, -r5, -r6, -r7, -r8, ts)
    _cols(es, p_ + 6, t_ + 6, 0.0, oz, -oy, -oz, 0.0, ox, oy, -ox, 0.0, ts)
    _cols(es, p_ + 6, t_ + 9, -w0, -w1, -w2, -w3, -w4, -w5, -w6, -w7, -w8, ts)
    # + Q
    qa = ep[EK_QA] * ts
    qg = ep[EK_QG] * ts
    for i in range(3):
        es[p_ + (3 + i) * (N + 1)] += qa
        es[p_ + (9 + i) * (N + 1)] += ep[EK_QBG] * ts
        es[p_ + (12 + i) * (N + 1)] += ep[EK_QBA] * ts
    # W W^T
    es[p_ + 6 * N + 6] += qg * (w0 * w0 + w1 * w1 + w2 * w2)
    es[p_ + 6 * N + 7] += qg * (w0 * w3 + w1 * w4 + w2 * w5)
    es[p_ + 6 * N + 8] += qg * (w0 * w6 + w1 * w7 + w2 * w8)
    es[p_ + 7 * N + 6] += qg * (w0 * w3 + w1 * w4 + w2 * w5)
    es[p_ + 7 * N + 7] += qg * (w3 * w3 + w4 * w4 + w5 * w5)
    es[p_ + 7 * N + 8] += qg * (w3 * w6 + w4 * w7 + w5 * w8)
    es[p_ + 8 * N + 6] += qg * (w0 * w6 + w1 * w7 + w2 * w8)
    es[p_ + 8 * N + 7] += qg * (w3 * w6 + w4 * w7 + w5 * w8)
    es[p_ + 8 * N + 8] += qg * (w6 * w6 + w7 * w7 + w8 * w8)
    # rounding keeps P symmetric only to the last bits: make it exactly so
    for r in range(N):
        for c in range(r + 1, N):
            m = 0.5 * (es[p_ + r * N + c] + es[p_ + c * N + r])
            es[p_ + r * N + c] = m
            es[p_ + c * N + r] = m


@kernel
def _update(es, j, h0, h1, h2, y, rv):
    """A scalar update with H = (h0, h1, h2) at error-state columns j..j+2, innovation y and
    noise variance rv (Joseph form), the error folded into the nominal state. Returns
    y^2 / S."""
    p_ = EKS_P
    col = EKS_COL
    k_ = EKS_COL + N
    for r in range(N):
        es[col + r] = (h0 * es[p_ + r * N + j] + h1 * es[p_ + r * N + j + 1]
                       + h2 * es[p_ + r * N + j + 2])  # fmt: skip
    s = h0 * es[col + j] + h1 * es[col + j + 1] + h2 * es[col + j + 2] + rv
    for r in range(N):
        es[k_ + r] = es[col + r] / s
    for r in range(N):  # the upper triangle, mirrored: P stays exactly symmetric
        kr = es[k_ + r]
        cr = es[col + r]
        for c in range(r, N):
            v = es[p_ + r * N + c] + s * kr * es[k_ + c] - kr * es[col + c] - cr * es[k_ + c]
            es[p_ + r * N + c] = v
            es[p_ + c * N + r] = v
    xd = EKS_XD
    for i in range(6):
        es[xd + i] += es[k_ + i] * y
    d0, d1, d2 = euler_rates(es[xd + 6], es[xd + 7], es[k_ + 6] * y, es[k_ + 7] * y,
                             es[k_ + 8] * y)  # fmt: skip
    es[xd + 6] += d0
    es[xd + 7] += d1
    es[xd + 8] += d2
    for i in range(9, N):
        es[xd + i] += es[k_ + i] * y
    return y * y / s


@kernel
def _nees(es, e0, e1, e2, e3, e4, e5, e6, e7, e8):
    """e^T P9^-1 e for the 9 x 9 position-velocity-attitude block of P (Cholesky)."""
    p_ = EKS_P
    ch = EKS_CH
    for r in range(9):
        for c in range(r + 1):
            v = es[p_ + r * N + c]
            for k in range(c):
                v -= es[ch + r * 9 + k] * es[ch + c * 9 + k]
            if r == c:
                es[ch + r * 9 + r] = math.sqrt(max(v, 1e-300))
            else:
                es[ch + r * 9 + c] = v / es[ch + c * 9 + c]
    es[ch + 81] = e0
    es[ch + 82] = e1
    es[ch + 83] = e2
    es[ch + 84] = e3
    es[ch + 85] = e4
    es[ch + 86] = e5
    es[ch + 87] = e6
    es[ch + 88] = e7
    es[ch + 89] = e8
    out = 0.0
    for r in range(9):  # forward substitution L z = e
        v = es[ch + 81 + r]
        for k in range(r):
            v -= es[ch + r * 9 + k] * es[ch + 81 + k]
        z = v / es[ch + r * 9 + r]
        es[ch + 81 + r] = z
        out += z * z
    return out


@kernel
def _replay(ep, es, ts, j0, j1, stride):
    """The output state: the horizon's p, v, e, predicted through the buffered readings of
    samples j0 + 1 .. j1."""
    for i in range(9):
        es[EKS_XO + i] = es[EKS_XD + i]
    for j in range(j0 + 1, j1 + 1):
        o = EKS_RING + (j % stride) * RW
        q = EKS_RING + ((j - 1) % stride) * RW
        _nominal(es, EKS_XO, es[o], es[o + 1], es[o + 2], es[o + 3], es[o + 4], es[o + 5],
                 es[q + 3], es[q + 4], es[q + 5], ts, ep[EK_G])  # fmt: skip


@kernel(lane_view=True)
def ekf_step(ep, es, sp, saux, c, ts, s, meas, aux):
    """One control sample ``c`` of the filter (module docstring): readings in ``saux``, the
    pose in ``meas`` (its latency, rate in ``sp``), the truth ``s`` for the NEES record; the
    estimate replaces the measured state in ``meas`` and fills ``aux``."""
    stride = N_RING
    lag = int(ep[EK_LAG])
    grav = ep[EK_G]
    # the readings of this sample, and the truth, into the ring
    o = EKS_RING + (c % stride) * RW
    for i in range(6):
        es[o + i] = saux[i]
    for i in range(3):
        es[o + 6 + i] = s[i]
        es[o + 9 + i] = s[6 + i]
        es[o + 12 + i] = s[3 + i]
    n_b = int(sp[SP_BARO + 3])
    es[o + 15] = meas[M_BARO]
    es[o + 16] = 1.0 if n_b > 0 and c % n_b == 0 else 0.0
    new_p = delivered(c, int(sp[SP_POSE + 3]), int(sp[SP_POSE_N]))
    hz = c - lag if c > lag else 0  # the filter's horizon
    xd = EKS_XD
    p_ = EKS_P
    updated = False
    es[EKS_UPD] = 0.0
    if c == 0:  # start at the first pose reading
        for i in range(3):
            es[xd + i] = meas[M_STATE + i]
            es[xd + 3 + i] = meas[M_STATE + 6 + i]
            es[xd + 6 + i] = meas[M_STATE + 3 + i]
            es[xd + 9 + i] = 0.0
            es[xd + 12 + i] = 0.0
        for i in range(N * N):
            es[p_ + i] = 0.0
        es[EKS_NIS] = 0.0
        es[EKS_PEND] = 0.0
        for i in range(3):
            es[p_ + i * (N + 1)] = ep[EK_RP]
            es[p_ + (3 + i) * (N + 1)] = ep[EK_RV]
            es[p_ + (6 + i) * (N + 1)] = ep[EK_RA]
            es[p_ + (9 + i) * (N + 1)] = ep[EK_P0BG]
            es[p_ + (12 + i) * (N + 1)] = ep[EK_P0BA]
        updated = True
    elif c > lag:  # the horizon advances one sample, with its readings
        a = EKS_RING + (hz % stride) * RW
        b = EKS_RING + ((hz - 1) % stride) * RW
        _nominal(es, xd, es[a], es[a + 1], es[a + 2], es[a + 3], es[a + 4], es[a + 5],
                 es[b + 3], es[b + 4], es[b + 5], ts, grav)  # fmt: skip
        # the covariance every EK_CPN samples, and before every update, over the samples
        # since its last prediction
        pend = es[EKS_PEND] + 1.0
        if new_p or es[a + 16] != 0.0 or pend >= ep[EK_CPN]:
            _cov_predict(ep, es, pend * ts, es[a], es[a + 1], es[a + 2], es[a + 3], es[a + 4],
                         es[a + 5], es[b + 3], es[b + 4], es[b + 5])  # fmt: skip
            pend = 0.0
        es[EKS_PEND] = pend
        if new_p:  # the pose reading arriving now was taken at the horizon
            nis = 0.0
            for i in range(3):
                nis += _update(es, i, 1.0, 0.0, 0.0, meas[M_STATE + i] - es[xd + i], ep[EK_RP])
            if ep[EK_USEV] != 0.0:
                for i in range(3):
                    nis += _update(es, 3 + i, 1.0, 0.0, 0.0, meas[M_STATE + 6 + i] - es[xd + 3 + i],
                                   ep[EK_RV])  # fmt: skip
            if ep[EK_USEA] != 0.0:
                for i in range(3):  # the angle i: row i of W^-1 maps dtheta to it
                    phi = es[xd + 6]
                    theta = es[xd + 7]
                    m0, m1, m2 = euler_rates(phi, theta, 1.0, 0.0, 0.0)
                    n0, n1, n2 = euler_rates(phi, theta, 0.0, 1.0, 0.0)
                    k0, k1, k2 = euler_rates(phi, theta, 0.0, 0.0, 1.0)
                    h0 = m0 if i == 0 else m1 if i == 1 else m2
                    h1 = n0 if i == 0 else n1 if i == 1 else n2
                    h2 = k0 if i == 0 else k1 if i == 1 else k2
                    nis += _update(es, 6, h0, h1, h2, meas[M_STATE + 3 + i] - es[xd + 6 + i],
                                   ep[EK_RA])  # fmt: skip
            es[EKS_NIS] = nis
            es[EKS_UPD] = 1.0
            updated = True
        if es[a + 16] != 0.0:  # a barometer reading taken at the horizon: z
            _update(es, 0, 0.0, 0.0, 1.0, es[a + 15] - es[xd + 2], ep[EK_RB])
            updated = True
    if updated:  # NEES after each update, against the truth at the horizon (held between)
        t = EKS_RING + (hz % stride) * RW
        q0, q1, q2, q3 = quat_from_euler(es[xd + 6], es[xd + 7], es[xd + 8])
        m0, m1, m2, m3 = quat_from_euler(es[t + 12], es[t + 13], es[t + 14])
        d0, d1, d2 = quat_error(q0, q1, q2, q3, m0, m1, m2, m3)
        es[EKS_NEES] = _nees(es, es[t + 6] - es[xd], es[t + 7] - es[xd + 1],
                             es[t + 8] - es[xd + 2], es[t + 9] - es[xd + 3],
                             es[t + 10] - es[xd + 4], es[t + 11] - es[xd + 5], d0, d1,
                             d2)  # fmt: skip
    # the output state, now
    if updated:
        _replay(ep, es, ts, hz, c, stride)
    else:
        a = EKS_RING + (c % stride) * RW
        b = EKS_RING + ((c - 1) % stride) * RW
        _nominal(es, EKS_XO, es[a], es[a + 1], es[a + 2], es[a + 3], es[a + 4], es[a + 5],
                 es[b + 3], es[b + 4], es[b + 5], ts, grav)  # fmt: skip
    for i in range(3):
        meas[M_STATE + i] = es[EKS_XO + i]
        meas[M_STATE + 6 + i] = es[EKS_XO + 3 + i]
        meas[M_STATE + 3 + i] = es[EKS_XO + 6 + i]
        meas[M_STATE + 9 + i] = saux[3 + i] - es[xd + 9 + i]
    if ep[EK_AFC] != 0.0:  # AFC's force-channel alpha': R (f - b_a) - g e_z, now
        ax, ay, az = rotate_euler(es[EKS_XO + 6], es[EKS_XO + 7], es[EKS_XO + 8],
                                  saux[0] - es[xd + 12], saux[1] - es[xd + 13],
                                  saux[2] - es[xd + 14])  # fmt: skip
        meas[M_ACC] = ax
        meas[M_ACC + 1] = ay
        meas[M_ACC + 2] = az - grav
        for i in range(3):
            saux[6 + i] = meas[M_ACC + i]  # the alpha' AFC used, recorded
    for i in range(12):
        aux[i] = meas[M_STATE + i]
    for i in range(3):
        aux[12 + i] = es[xd + 9 + i]
        aux[15 + i] = es[xd + 12 + i]
        aux[18 + i] = es[p_ + i * (N + 1)]
        aux[21 + i] = es[p_ + (3 + i) * (N + 1)]
        aux[24 + i] = es[p_ + (6 + i) * (N + 1)]
    aux[27] = es[EKS_NEES]
    aux[28] = es[EKS_NIS]
    aux[29] = es[EKS_UPD]
    if n_b > 0:  # the column is there with a barometer only
        aux[30] = meas[M_BARO]
