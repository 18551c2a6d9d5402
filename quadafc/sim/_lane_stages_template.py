"""The lane kernel's stages (template): every part of :mod:`quadafc.sim._lane_template`
that does not depend on the controller, generated once per pipeline and lane width.

:mod:`quadafc.sim.loop` writes a copy per pipeline with the block between the ``stages``
markers replaced by the lane versions :mod:`quadafc.sim._lanify` writes from the scalar
loop module's kernels: every role of the pipeline (:mod:`quadafc.sim.pipeline`: sensors,
actuators, motors, wind, the divergence tests, omega_r), the plant step, the disturbance
signals and the online metrics; with them the rows of the chunk buffer ``Z`` they use and
the reference of every lane. A lane kernel (one per controller) imports all of it, so the
stages compile once per pipeline, not once per controller: they were about two thirds of
a lane kernel's compile time.
"""

# ruff: noqa: I001
import numba

from quadafc.analysis.online import N_ACC, N_CFG
from quadafc.records import N_MEAS, N_REF
from quadafc.signals.references import _reference_at, _reference_full

# <stages>
from quadafc._jit import KERNEL

_CACHE = False
_KERNEL = KERNEL  # the package kernels' options (the generated copy holds them as text)
W = 8
# the widths of the stage arrays that are fixed by the stages (quadafc.sim.stages.fixed_widths)
N_SPW, N_APW, N_ASW, N_WSW, N_EPW, N_ESW, N_AUXW = 0, 0, 0, 0, 0, 0, 0
# where each stage's recorded columns start (quadafc.sim.stages.aux_blocks)
AUX_ACTUATORS, AUX_SENSORS, AUX_ESTIMATOR, AUX_WIND = 0, 0, 0, 0


def derivative_lanes(Z, o_s, o_u1, o_u2, o_u3, o_u4, o_omega_r, o_vp, o_d, o_out):
    pass


def accumulate_lanes(Z, o_acc, o_ycfg, o_g, k, o_s, o_ref, o_accel, dt):
    pass


def signals_lanes(Z, o_dist, o_nd, t, o_d):
    pass


def wind_lanes(Z, o_wp, o_ws, k, t, o_vp, o_d, o_dtot, o_aux):
    pass


def sensor_lanes(Z, o_sp, o_ss, o_as_, c, t, ts, o_s, o_u, o_wr, o_vp, o_d, o_meas, o_scratch,
                 o_aux):  # fmt: skip
    pass


def estimator_lanes(Z, o_ep, o_es, o_sp, o_saux, c, t, ts, o_s, o_meas, o_aux):
    pass


def actuator_lanes(Z, o_ap, o_as_, o_u_cmd, ts, o_u, o_w2, o_vp, o_aux, o_result):
    pass


def motor_lanes(Z, o_ap, o_as_, o_u, o_w2, o_vp, o_wr, o_result):
    pass


def omega_r_lanes(Z, o_w2, o_result):
    pass


def bad_accel_lanes(Z, o_f, o_result):
    pass


def diverged_lanes(Z, o_s, o_bounds, o_result):
    pass


def plant_lanes(Z, o_s, o_u, o_wr, o_vp, o_dist, o_nd, t, t1, dt, o_d, o_k1, o_k2, o_k3, o_k4,
                o_tmp, o_ws, o_dtot):  # fmt: skip
    pass


# </stages>

__all__ = [
    "N_APW",
    "N_ASW",
    "N_AUXW",
    "N_EPW",
    "N_ESW",
    "N_SPW",
    "N_WSW",
    "Z_ACC",
    "Z_ACCEL",
    "Z_AP",
    "Z_AS",
    "Z_AUX",
    "Z_AUX_A",
    "Z_AUX_E",
    "Z_AUX_S",
    "Z_AUX_W",
    "Z_BOUND",
    "Z_CLIP",
    "Z_CTL",
    "Z_D",
    "Z_DSHARED",
    "Z_DTOT",
    "Z_EP",
    "Z_ES",
    "Z_FLAG",
    "Z_G",
    "Z_K1",
    "Z_K2",
    "Z_K3",
    "Z_K4",
    "Z_LIVE",
    "Z_MEAS",
    "Z_NCLIP",
    "Z_ND",
    "Z_REF",
    "Z_S",
    "Z_SBUF",
    "Z_SP",
    "Z_TMP",
    "Z_U",
    "Z_U1",
    "Z_U2",
    "Z_U3",
    "Z_UC",
    "Z_VP",
    "Z_W2",
    "Z_WR",
    "Z_WS",
    "Z_YCFG",
    "W",
    "_reference_lanes",
    "accumulate_lanes",
    "actuator_lanes",
    "bad_accel_lanes",
    "derivative_lanes",
    "diverged_lanes",
    "estimator_lanes",
    "motor_lanes",
    "omega_r_lanes",
    "plant_lanes",
    "sensor_lanes",
    "signals_lanes",
    "wind_lanes",
]

# Rows of the chunk buffer Z (each W wide). Offsets handed to a kernel are named constants:
# Numba specialises a call on literal ints, which lets LLVM prove the rows apart (an
# expression such as Z_U + 1 arrives as a plain int64, and the derivative then ran 3x slower).
Z_S = 0  # plant state (12)
Z_K1 = 12  # RK4 stages (4 x 12)
Z_ACCEL = 18  # the accelerations in K1
Z_K2 = 24
Z_K3 = 36
Z_K4 = 48
Z_TMP = 60  # the RK4 stage's state (12)
Z_U = 72  # input applied to the plant (4)
Z_U1, Z_U2, Z_U3 = 73, 74, 75
Z_W2 = 76  # squared rotor speeds (4)
Z_WR = 80  # omega_r
Z_D = 81  # disturbance signals at the current step (6), reused from the last RK4 stage
Z_VP = 87  # vehicle (24)
Z_BOUND = 111  # divergence bounds (3)
Z_LIVE = 114  # 1 running, 0 masked (diverged, finished before, or padding)
Z_FLAG = 115  # set this step when the lane diverges
Z_CLIP = 116  # clipped rotor-samples in this call
Z_NCLIP = 117  # rotors clipped at this sample
Z_ND = 118  # the number of disturbance components
Z_DSHARED = 119  # (lane 0) every lane of the chunk has lane 0's disturbance
Z_DTOT = 120  # total disturbance the plant sees (6)
Z_SBUF = 126  # the sensors' scratch (48)
Z_MEAS = 174  # the controller's measurement, reference and command records
Z_REF = Z_MEAS + N_MEAS
Z_UC = Z_REF + N_REF
Z_ACC = Z_UC + 4  # the online metrics' accumulators (4 x N_ACC), settings (4 x 2, N_CFG)
Z_YCFG = Z_ACC + 4 * N_ACC
Z_G = Z_YCFG + 8
# The stage arrays whose widths the stages fix start at constant rows, so that a stage's
# loop over the lanes reads and writes rows LLVM can tell apart. They come before the
# controller's rows (Z_CTL on, the lane kernel's), so that no row a stage reads depends on
# the controller: one compiled copy of these functions serves every controller.
Z_SP = Z_G + N_CFG  # the sensors' parameters
Z_AP = Z_SP + N_SPW  # the actuators' parameters
Z_AS = Z_AP + N_APW  # and state
Z_WS = Z_AS + N_ASW  # the wind's state
Z_EP = Z_WS + N_WSW  # the estimator's parameters
Z_ES = Z_EP + N_EPW  # and state
Z_AUX = Z_ES + N_ESW  # the stages' recorded columns
Z_AUX_A = Z_AUX + AUX_ACTUATORS  # each stage's own block of the recorded columns
Z_AUX_S = Z_AUX + AUX_SENSORS
Z_AUX_E = Z_AUX + AUX_ESTIMATOR
Z_AUX_W = Z_AUX + AUX_WIND
Z_CTL = Z_AUX + N_AUXW  # the first row the lane kernel lays out (the controller's)


@numba.njit(cache=_CACHE, **_KERNEL)
def _reference_lanes(Z, lanes, nl, segs, nseg, t, REF, full, shared):
    """The reference of every live lane at ``t`` into the Z_REF rows: with derivatives
    (``full``) or the positions only. ``shared``: every lane of the chunk has lane 0's
    reference, evaluated once and broadcast."""
    n = N_REF if full else 4
    if shared:
        ref = REF[0]
        if full:
            _reference_full(segs[lanes[0]], nseg[lanes[0]], t, ref)
        else:
            _reference_at(segs[lanes[0]], nseg[lanes[0]], t, ref)
        for i in range(n):
            v = ref[i]
            for l in range(W):
                Z[(Z_REF + i) * W + l] = v
        return
    for l in range(nl):
        if Z[Z_LIVE * W + l] == 0.0:
            continue
        b = lanes[l]
        ref = REF[l]
        if full:
            _reference_full(segs[b], nseg[b], t, ref)
        else:
            _reference_at(segs[b], nseg[b], t, ref)
        for i in range(n):
            Z[(Z_REF + i) * W + l] = ref[i]
