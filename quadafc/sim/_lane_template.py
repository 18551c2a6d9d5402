"""The lane kernel (template): the loop of :mod:`quadafc.sim._loop_template` for chunks of
``W`` scenarios in lock-step, vectorised across them.

:mod:`quadafc.sim.loop` writes a copy per controller and pipeline with the block between
the ``stages`` markers replaced by: the import of the pipeline's lane stages (a module of
its own, :mod:`quadafc.sim._lane_stages_template`: every role of the pipeline, the plant
step, the disturbance signals, the online metrics, the reference, and the rows of ``Z``
they use; compiled once for all controllers) and, where the rewrite applies, the
controller's step rewritten for lanes as ``ctl_lanes``. Nothing of the physics, the stages
or the controller is written here: this file keeps the gather, the time loop and the
scatter.

Layout: a chunk's quantities live in one structure-of-arrays buffer ``Z``, row ``r`` of lane
``l`` at ``Z[r * W + l]``: the stages' fixed rows and the stage arrays whose widths the
stages fix (all at constant rows), the controller's rows, the sensors' state, and the
wind's parameters and
the disturbance table, whose widths are the batch's (their offsets are computed in
:func:`run_batch`). Every loop over ``l`` is one LLVM can vectorise where the
stage allows. A controller the rewrite cannot take (``LANE_CTL = False``) is called per
lane through the compiled-controller protocol on its own rows (``P[b]``, ``X[b]``), as in
the scalar loop. A reference or disturbance shared by every lane of a chunk is evaluated
once (for lane 0, by the same code) and broadcast. Lanes that diverge are written back at
once and then masked: their slot keeps computing (harmlessly, on inf/NaN) but is never read
again. The carry, controller and stage states and outputs are those of the scalar loop, so
a run may switch kernels between segments.

It reproduces the scalar loop to roundoff, not to the bit: LLVM contracts and reassociates
vector code on its own terms; tests/test_lane_kernel.py measures the difference for every
scheme and stage combination.
"""

# ruff: noqa: I001, F403, F405
# (F403, F405: the stages, W and their rows come from the stage module's star import)
import math

import numba
import numpy as np

from quadafc._layout import N_DIST_FIELDS, N_STATE, N_VEHICLE
from quadafc.analysis.online import N_ACC, N_CFG
from quadafc.records import N_MEAS, N_REF
from quadafc.sim._loop_template import (
    CA_BAD, CA_CLIP, CA_D, CA_S, CA_STATUS, CA_TFAIL, CA_U, CA_W2, CA_WR,
)  # fmt: skip

# <stages>
from quadafc._jit import JIT, KERNEL
from quadafc.control._cascade_step import step as ctl_step
from quadafc.sim._lane_stages_template import *

_CACHE = False
_KERNEL = KERNEL  # the package kernels' options (the generated copy holds them as text)
_JIT = JIT
LANE_CTL = False  # the controller's step rewritten for lanes (ctl_lanes), else per lane
NP = 0  # its parameter and state rows (LANE_CTL)
NX = 0


def ctl_lanes(Z, o_p, o_x, o_meas, o_ref, o_u):
    pass


# </stages>

# Rows of the chunk buffer Z (each W wide) after the stages' (quadafc.sim._lane_stages_template,
# up to Z_CTL). Offsets handed to a kernel are named constants: Numba specialises a call on
# literal ints, which lets LLVM prove the rows apart (an expression such as Z_U + 1 arrives as
# a plain int64, and the derivative then ran 3x slower).
Z_P = Z_CTL  # the controller's parameters (NP) and state (NX) (LANE_CTL)
Z_X = Z_P + NP
Z_END = Z_X + NX
# The sensors' state (its delay lines' length is the batch's) starts at a constant row and
# ends where the batch says.
Z_SS = Z_END
# off: the rows whose start depends on the batch: the wind's parameters, the disturbance
# table, and its end
O_WP, O_DIST, O_END = 0, 1, 2


@numba.njit(cache=_CACHE, **_KERNEL)
def _control_lanes(Z, lanes, nl, a, ts, MEAS, REF, UC, off):
    """The controller and the actuators at a control sample of every live lane: the
    controller rewritten for lanes (LANE_CTL) or called per lane on its own rows; the
    measurement and the reference are in their rows already."""
    for i in range(4):
        for l in range(W):
            Z[(Z_UC + i) * W + l] = 0.0  # an output the step leaves unwritten is zero
    if LANE_CTL:
        ctl_lanes(Z, Z_P, Z_X, Z_MEAS, Z_REF, Z_UC)
    else:
        for l in range(nl):
            if Z[Z_LIVE * W + l] == 0.0:
                continue
            b = lanes[l]
            uc = UC[l]
            meas = MEAS[l]
            for i in range(N_MEAS):
                meas[i] = Z[(Z_MEAS + i) * W + l]
            for i in range(4):
                uc[i] = 0.0
            ref = REF[l]
            for i in range(N_REF):
                ref[i] = Z[(Z_REF + i) * W + l]
            ctl_step(a.P[b], a.X[b], meas, ref, uc)
            for i in range(4):
                Z[(Z_UC + i) * W + l] = uc[i]
    actuator_lanes(Z, Z_AP, Z_AS, Z_UC, ts, Z_U, Z_W2, Z_VP, Z_AUX_A, Z_NCLIP)
    omega_r_lanes(Z, Z_W2, Z_WR)
    for l in range(W):
        Z[Z_CLIP * W + l] += Z[Z_NCLIP * W + l]


@numba.njit(cache=_CACHE, **_KERNEL)
def _rows_in(Z, o, A, b, l):
    """Row ``b`` of a (B, n) array into rows ``o``.. of lane ``l``."""
    for i in range(A.shape[1]):
        Z[(o + i) * W + l] = A[b, i]


@numba.njit(cache=_CACHE, **_KERNEL)
def _rows_out(Z, o, A, b, l):
    """Rows ``o``.. of lane ``l`` back into row ``b`` of a (B, n) array."""
    for i in range(A.shape[1]):
        A[b, i] = Z[(o + i) * W + l]


@numba.njit(cache=_CACHE, **_KERNEL)
def _write_back(Z, l, b, a, off):
    """Lane ``l``'s state into the batch's row ``b``: its carry, its metric accumulators,
    the stages' states and recorded columns and, with LANE_CTL, its controller state."""
    c = a.carry[b]
    for i in range(N_STATE):
        c[CA_S + i] = Z[(Z_S + i) * W + l]
    for i in range(4):
        c[CA_U + i] = Z[(Z_U + i) * W + l]
        c[CA_W2 + i] = Z[(Z_W2 + i) * W + l]
    for i in range(6):
        c[CA_D + i] = Z[(Z_D + i) * W + l]
    c[CA_WR] = Z[Z_WR * W + l]
    c[CA_CLIP] += Z[Z_CLIP * W + l]
    for m in range(4):
        for i in range(N_ACC):
            a.acc[b, m, i] = Z[(Z_ACC + m * N_ACC + i) * W + l]
    _rows_out(Z, Z_SS, a.SS, b, l)
    _rows_out(Z, Z_AS, a.AS, b, l)
    _rows_out(Z, Z_WS, a.WS, b, l)
    _rows_out(Z, Z_ES, a.ES, b, l)
    _rows_out(Z, Z_AUX, a.AUX, b, l)
    if LANE_CTL:
        for i in range(NX):
            a.X[b, i] = Z[(Z_X + i) * W + l]


@numba.njit(cache=_CACHE, **_KERNEL)
def _fail(Z, lanes, nl, a, off, t_fail, j):
    """Lanes flagged in Z_FLAG this step: written back as diverged at ``t_fail``, masked.
    Returns how many lanes were lost."""
    lost = 0
    for l in range(nl):
        if Z[Z_LIVE * W + l] != 0.0 and Z[Z_FLAG * W + l] != 0.0:
            b = lanes[l]
            _write_back(Z, l, b, a, off)
            c = a.carry[b]
            c[CA_STATUS] = 1.0
            c[CA_TFAIL] = t_fail
            for i in range(N_STATE):
                c[CA_BAD + i] = Z[(Z_S + i) * W + l]
            a.n_valid[b] = j
            Z[Z_LIVE * W + l] = 0.0
            lost += 1
    return lost


@numba.njit(cache=_CACHE, **_KERNEL)
def _gather(Z, lanes, nl, a, off):
    """A chunk's lanes into Z (padding lanes repeat lanes[0], masked). Returns the number
    of live lanes and whether every lane has lane 0's reference; Z_DSHARED of lane 0 says
    whether they have its disturbance."""
    ndmax = a.dist.shape[1]
    nlive = 0
    shared = True  # every lane has lane 0's reference (a sweep's usual case)
    dshared = True  # ... and its disturbance
    b0 = lanes[0]
    for l in range(W):
        b = lanes[l]
        c = a.carry[b]
        live = l < nl and c[CA_STATUS] == 0.0
        if l < nl and not live:
            a.n_valid[b] = 0
        nlive += 1 if live else 0
        Z[Z_LIVE * W + l] = 1.0 if live else 0.0
        Z[Z_CLIP * W + l] = 0.0
        for i in range(N_STATE):
            Z[(Z_S + i) * W + l] = c[CA_S + i]
        for i in range(4):
            Z[(Z_U + i) * W + l] = c[CA_U + i]
            Z[(Z_W2 + i) * W + l] = c[CA_W2 + i]
        for i in range(6):
            Z[(Z_D + i) * W + l] = c[CA_D + i]
        Z[Z_WR * W + l] = c[CA_WR]
        for i in range(N_VEHICLE):
            Z[(Z_VP + i) * W + l] = a.vp[b, i]
        for i in range(3):
            Z[(Z_BOUND + i) * W + l] = a.bounds[b, i]
        for m in range(4):
            for i in range(N_ACC):
                Z[(Z_ACC + m * N_ACC + i) * W + l] = a.acc[b, m, i]
            Z[(Z_YCFG + 2 * m) * W + l] = a.ycfg[b, m, 0]
            Z[(Z_YCFG + 2 * m + 1) * W + l] = a.ycfg[b, m, 1]
        for i in range(N_CFG):
            Z[(Z_G + i) * W + l] = a.gcfg[b, i]
        if LANE_CTL:
            for i in range(NP):
                Z[(Z_P + i) * W + l] = a.P[b, i]
            for i in range(NX):
                Z[(Z_X + i) * W + l] = a.X[b, i]
        _rows_in(Z, Z_SP, a.SP, b, l)
        _rows_in(Z, Z_SS, a.SS, b, l)
        _rows_in(Z, Z_AP, a.AP, b, l)
        _rows_in(Z, Z_AS, a.AS, b, l)
        _rows_in(Z, off[O_WP], a.WP, b, l)
        _rows_in(Z, Z_WS, a.WS, b, l)
        _rows_in(Z, Z_EP, a.EP, b, l)
        _rows_in(Z, Z_ES, a.ES, b, l)
        _rows_in(Z, Z_AUX, a.AUX, b, l)
        Z[Z_ND * W + l] = a.nd[b]
        for r in range(ndmax):
            for i in range(N_DIST_FIELDS):
                Z[(off[O_DIST] + r * N_DIST_FIELDS + i) * W + l] = a.dist[b, r, i]
                if a.dist[b, r, i] != a.dist[b0, r, i]:
                    dshared = False
        dshared = dshared and a.nd[b] == a.nd[b0]
        shared = shared and _same_reference(a.segs, a.nseg, b, b0)
    Z[Z_DSHARED * W] = 1.0 if dshared else 0.0
    return nlive, shared


@numba.njit(cache=_CACHE, **_KERNEL)
def _same_reference(segs, nseg, b, b0):
    if nseg[b] != nseg[b0]:
        return False
    for r in range(segs.shape[1]):
        for i in range(segs.shape[2]):
            if segs[b, r, i] != segs[b0, r, i]:
                return False
    return True


@numba.njit(cache=_CACHE, **_KERNEL)
def _record(Z, lanes, nl, a, jj, off):
    """Sample ``jj`` of every live lane into the outputs."""
    for l in range(nl):
        if Z[Z_LIVE * W + l] == 0.0:
            continue
        b = lanes[l]
        for i in range(4):
            a.o_ref[b, jj, i] = Z[(Z_REF + i) * W + l]
        for i in range(N_STATE):
            a.o_x[b, jj, i] = Z[(Z_S + i) * W + l]
        for i in range(4):
            a.o_u[b, jj, i] = Z[(Z_U + i) * W + l]
            a.o_w[b, jj, i] = math.sqrt(Z[(Z_W2 + i) * W + l])
        for i in range(6):
            a.o_acc[b, jj, i] = Z[(Z_K1 + 6 + i) * W + l]
            a.o_d[b, jj, i] = Z[(Z_D + i) * W + l]
        for i in range(a.probe_idx.shape[0]):
            if LANE_CTL:
                a.o_probe[b, jj, i] = Z[(Z_X + a.probe_idx[i]) * W + l]
            else:
                a.o_probe[b, jj, i] = a.X[b, a.probe_idx[i]]
        for i in range(a.o_aux.shape[2]):
            a.o_aux[b, jj, i] = Z[(Z_AUX + i) * W + l]


@numba.njit(cache=_CACHE, **_KERNEL)
def _run_chunk(lanes, nl, a, k0, k1, save_every, do_metrics, Z, MEAS, REF, UC, off):
    nlive, shared = _gather(Z, lanes, nl, a, off)
    if nlive == 0:
        return
    dt = a.dt
    n_steps = a.n_steps
    ts = dt * a.n_sub
    j0 = (k0 + save_every - 1) // save_every if save_every > 0 else 0
    j = 0
    for k in range(k0, min(k1, n_steps + 1)):
        t = k * dt
        if k == 0:
            signals_lanes(Z, off[O_DIST], Z_ND, t, Z_D)  # later steps reuse the RK4's
        wind_lanes(Z, off[O_WP], Z_WS, k, t, Z_VP, Z_D, Z_DTOT, Z_AUX_W)
        rec = save_every > 0 and k % save_every == 0
        if k % a.n_sub == 0:
            sensor_lanes(Z, Z_SP, Z_SS, Z_AS, k // a.n_sub, t, ts, Z_S, Z_U,
                         Z_WR, Z_VP, Z_DTOT, Z_MEAS, Z_SBUF, Z_AUX_S)  # fmt: skip
            estimator_lanes(Z, Z_EP, Z_ES, Z_SP, Z_AUX_S, k // a.n_sub, t, ts, Z_S, Z_MEAS,
                            Z_AUX_E)  # fmt: skip
            _reference_lanes(Z, lanes, nl, a.segs, a.nseg, t, REF, True, shared)
            _control_lanes(Z, lanes, nl, a, ts, MEAS, REF, UC, off)
        elif do_metrics or rec:
            # between control samples only the positions are wanted, once for both uses
            _reference_lanes(Z, lanes, nl, a.segs, a.nseg, t, REF, False, shared)
        motor_lanes(Z, Z_AP, Z_AS, Z_U, Z_W2, Z_VP, Z_WR, Z_WR)
        derivative_lanes(Z, Z_S, Z_U, Z_U1, Z_U2, Z_U3, Z_WR, Z_VP, Z_DTOT, Z_K1)
        bad_accel_lanes(Z, Z_K1, Z_FLAG)
        nlive -= _fail(Z, lanes, nl, a, off, t, j)
        if nlive == 0:
            return
        if do_metrics:
            accumulate_lanes(Z, Z_ACC, Z_YCFG, Z_G, k, Z_S, Z_REF, Z_ACCEL, dt)
        if rec:
            jj = k // save_every - j0
            _record(Z, lanes, nl, a, jj, off)
            j = jj + 1
        if k == n_steps:
            break
        plant_lanes(Z, Z_S, Z_U, Z_WR, Z_VP, off[O_DIST], Z_ND, t, (k + 1) * dt, dt, Z_D, Z_K1,
                    Z_K2, Z_K3, Z_K4, Z_TMP, Z_WS, Z_DTOT)  # fmt: skip
        diverged_lanes(Z, Z_S, Z_BOUND, Z_FLAG)
        nlive -= _fail(Z, lanes, nl, a, off, (k + 1) * dt, j)
        if nlive == 0:
            return
    for l in range(nl):
        if Z[Z_LIVE * W + l] != 0.0:
            b = lanes[l]
            _write_back(Z, l, b, a, off)
            a.n_valid[b] = j


@numba.njit(cache=_CACHE, **_JIT)
def run_batch(lo, hi, a, k0, k1, save_every, do_metrics):
    """The scalar loop's ``run_batch`` (same arguments and results) in chunks of ``W``
    lanes; releases the GIL."""
    if (a.SP.shape[1] != N_SPW or a.AP.shape[1] != N_APW or a.AS.shape[1] != N_ASW
            or a.WS.shape[1] != N_WSW or a.EP.shape[1] != N_EPW or a.ES.shape[1] != N_ESW
            or a.AUX.shape[1] != N_AUXW):  # fmt: skip
        raise ValueError("stage arrays of other widths than this lane kernel's stages")
    off = np.zeros(O_END + 1, dtype=np.int64)
    off[O_WP] = Z_SS + a.SS.shape[1]
    off[O_DIST] = off[O_WP] + a.WP.shape[1]
    off[O_END] = off[O_DIST] + a.dist.shape[1] * N_DIST_FIELDS
    Z = np.zeros(off[O_END] * W)
    MEAS = np.zeros((W, N_MEAS))
    REF = np.zeros((W, N_REF))
    UC = np.zeros((W, 4))
    lanes = np.zeros(W, dtype=np.int64)
    for c0 in range(lo, hi, W):
        nl = min(W, hi - c0)
        for l in range(W):
            lanes[l] = c0 + l if l < nl else c0
        _run_chunk(lanes, nl, a, k0, k1, save_every, do_metrics, Z, MEAS, REF, UC, off)
