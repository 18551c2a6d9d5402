"""Index constants shared by the compiled kernels and the Python packers.

Everything the compiled loop touches is a float64 array; these names say which slot is which.
"""

from quadafc.vocabulary import DOF
from quadafc.vocabulary import STATE_NAMES as STATE_NAMES  # (re-exported)

# State vector, paper order: position, Euler angles, their rates. Shape (..., 12).
X, Y, Z, PHI, THETA, PSI, XD, YD, ZD, PHID, THETAD, PSID = range(12)
N_STATE = 12

# Vehicle parameter vector (same order as VehicleParams fields).
(
    V_M, V_L, V_IXX, V_IYY, V_IZZ, V_G, V_KF, V_KM, V_JR,
    V_K1, V_K2, V_K3, V_K4, V_K5, V_K6,
) = range(15)  # fmt: skip
# Derived constants appended by VehicleParams.as_array, so the hot loop multiplies instead
# of dividing: 1/m, l/Ixx, l/Iyy, 1/Izz, Jr/Ixx, Jr/Iyy and the three inertia ratios.
(
    V_INV_M, V_L_IXX, V_L_IYY, V_INV_IZZ, V_JR_IXX, V_JR_IYY, V_RX, V_RY, V_RZ,
) = range(15, 24)  # fmt: skip
N_VEHICLE = 24

# Disturbance / acceleration channels: d1, d2, d3 (m/s^2) and M_dp, M_dq, M_dr (rad/s^2).
CHANNELS = DOF

# Disturbance component record, shape (..., N_DIST_FIELDS).
D_KIND, D_CHANNEL, D_AMP, D_OMEGA, D_PHASE, D_BIAS, D_PERIOD, D_WIDTH, D_START = range(9)
N_DIST_FIELDS = 9
KIND_SINE, KIND_PULSE, KIND_STEP = 0, 1, 2

# Reference segment record: start time, duration, p0 (x, y, z, psi), p1 (x, y, z, psi),
# then the time constant of a first-order approach to p1 (0: none, the segment is a quintic
# or a jump as its duration says). Appended: the segment's kind (SEG_BASIC: the fields
# above, nothing else read; SEG_POLY: per axis a degree-7 polynomial in the normalised time
# s = (t - t0) / duration, coefficients c0..c7 at R_COEF + 8 * axis; SEG_HARMONIC: per axis
# a0 + a1 cos(th) + b1 sin(th) + a2 cos(2 th) + b2 sin(2 th) at R_COEF + 8 * axis, with the
# phase th(t) of rate R_OMEGA ramped in over R_RAMP seconds); p0 and p1 of a poly or
# harmonic segment hold its start and end point, for reading only.
R_T0, R_DUR = 0, 1
R_P0 = 2
R_P1 = 6
R_TAU = 10
R_KIND = 11
R_OMEGA = 12
R_RAMP = 13
R_COEF = 14
N_REF_FIELDS = R_COEF + 4 * 8
SEG_BASIC, SEG_POLY, SEG_HARMONIC = 0, 1, 2

# Loops of the cascade and channels of AFC, in this order everywhere: the same tuple.
LOOPS = DOF

# Divergence criteria vector.
B_TILT, B_POS, B_RATE = range(3)

# Outcome codes.
OK, DIVERGED = 0, 1
