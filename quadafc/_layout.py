"""Index constants shared by the compiled kernels and the Python packers.

Everything the compiled loop touches is a float64 array; these names say which slot is which.
"""

# State vector, paper order: position, Euler angles, their rates. Shape (..., 12).
X, Y, Z, PHI, THETA, PSI, XD, YD, ZD, PHID, THETAD, PSID = range(12)
N_STATE = 12
STATE_NAMES = (
    "x", "y", "z", "phi", "theta", "psi",
    "x_dot", "y_dot", "z_dot", "phi_dot", "theta_dot", "psi_dot",
)  # fmt: skip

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
CHANNELS = ("x", "y", "z", "phi", "theta", "psi")

# Disturbance component record, shape (..., N_DIST_FIELDS).
D_KIND, D_CHANNEL, D_AMP, D_OMEGA, D_PHASE, D_BIAS, D_PERIOD, D_WIDTH, D_DELAY = range(9)
N_DIST_FIELDS = 9
KIND_SINE, KIND_PULSE, KIND_STEP, KIND_CONST = 0, 1, 2, 3

# Reference segment record: start time, duration, p0 (x, y, z, psi), p1 (x, y, z, psi).
R_T0, R_DUR = 0, 1
R_P0 = 2
R_P1 = 6
N_REF_FIELDS = 10

# Controller parameter vector. Cascaded PID: six loops (x, y, z, phi, theta, psi) of
# P_PER_LOOP slots each, then the cascade's own constants, then the AFC family's blocks.
LOOPS = ("x", "y", "z", "phi", "theta", "psi")
P_KP, P_KI, P_KD, P_N, P_DMEAS, P_UMIN, P_UMAX, P_AW = range(8)
P_PER_LOOP = 8
C_MASS = 6 * P_PER_LOOP  # controller's model of the mass, kg
C_GRAV = C_MASS + 1  # controller's model of g, m/s^2
C_ATT = C_MASS + 2  # attitude set-point limit, rad
C_ARM = C_MASS + 3  # controller's model of the arm length l, m
C_USE_AFC = C_MASS + 4  # 1: active force control on the channels with A_ON
C_IN_MODE = C_MASS + 5  # estimated inertia: IN_FIXED, IN_LEARNED or IN_FUZZY
C_USE_ST = C_MASS + 6  # 1: fuzzy self-tuning of the loops with S_ON
IN_FIXED, IN_LEARNED, IN_FUZZY = 0, 1, 2
# AFC and learning, per channel (same order as LOOPS).
A_BASE = C_MASS + 7
A_ON, A_IN0, A_WF, A_INMIN, A_INMAX, A_PHI, A_PSI, A_BAND = range(8)
A_PER = 8
# Fuzzy estimated inertia (FLAFC), per channel: input scales and output range.
F_BASE = A_BASE + 6 * A_PER
F_ESCALE, F_YSCALE, F_INLO, F_INHI = range(4)
F_PER = 4
# FLAFC Mamdani system on normalised [0, 1] universes: 3 sets (4 numbers each, triangles
# as trapezoids) for e, y and IN, 3 x 3 rules.
FZ_BASE = F_BASE + 6 * F_PER
FZ_E, FZ_Y, FZ_OUT, FZ_RULES = FZ_BASE, FZ_BASE + 12, FZ_BASE + 24, FZ_BASE + 36
# Self-tuning fuzzy PID (Zhao et al. 1993), per loop.
S_BASE = FZ_BASE + 45
S_ON, S_KPMIN, S_KPMAX, S_KDMIN, S_KDMAX, S_ESCALE, S_DESCALE, S_KIMODE = range(8)
S_PER = 8
# ST tables: 5 input sets on [-1, 1] (shared by e and de/dt), 5 x 5 rules for Kp', Kd'
# (output sets S, B on [0, 1]) and alpha (sets 2, 3, 4, 5 on [2, 5]).
ST_BASE = S_BASE + 6 * S_PER
ST_IN = ST_BASE
ST_KP_RULES = ST_IN + 20
ST_KD_RULES = ST_KP_RULES + 25
ST_AL_RULES = ST_KD_RULES + 25
ST_GAIN_OUT = ST_AL_RULES + 25  # 2 sets x 4
ST_AL_OUT = ST_GAIN_OUT + 8  # 4 sets x 4
N_CPARAM = ST_AL_OUT + 16
# Controller state: integrator and filter per loop, previous error per loop, estimated
# inertia per channel, an initialised flag.
CS_EPREV = 12
CS_IN = 18
CS_INIT = 24
N_CSTATE = 25

# Divergence criteria vector.
B_TILT, B_POS, B_RATE = range(3)

# Outcome codes.
OK, DIVERGED = 0, 1
