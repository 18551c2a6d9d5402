"""The lane kernel (template): the loop of :mod:`quadafc.sim._loop_template` for chunks of
``W`` scenarios in lock-step, vectorised across them.

:mod:`quadafc.sim.loop` writes a copy per controller with the block between the ``stages``
markers replaced: the controller's step, and the lane versions :mod:`quadafc.sim._lanify`
writes from the scalar kernels (the plant's derivative, eq. 21's inverse and omega_r, the
online metrics and, where the rewrite applies, the controller's step as ``ctl_lanes``). It
is used for the paper's (ideal) stages and a batch of at least ``LANE_MIN_BATCH`` lanes.

Layout: a chunk's quantities live in one structure-of-arrays buffer ``Z``, row ``r`` of lane
``l`` at ``Z[r * W + l]`` (the ``Z_*`` rows below), the disturbance components in ``DZ``, so
every loop over ``l`` is one LLVM can vectorise. A controller the rewrite cannot take
(``LANE_CTL = False``) is called per lane through the compiled-controller protocol on its
own rows (``P[b]``, ``X[b]``), as in the scalar loop. A reference or disturbance shared by
every lane of a chunk is evaluated once. Lanes that diverge are written back at once and
then masked: their slot keeps computing (harmlessly, on inf/NaN) but is never read again.
The carry, controller state and outputs are those of the scalar loop, so a run may switch
kernels between segments.

It reproduces the scalar loop to roundoff, not to the bit: a disturbance sine of a lane's
own is the package's polynomial ``sincos`` (libm's ``sin`` cannot vectorise), and LLVM
contracts vector code on its own terms; tests/test_lane_kernel.py measures the difference
for every scheme.
"""

# ruff: noqa: I001
import math

import numba
import numpy as np

from quadafc._layout import (
    D_AMP, D_BIAS, D_CHANNEL, D_DELAY, D_KIND, D_OMEGA, D_PERIOD, D_PHASE, D_WIDTH,
    KIND_PULSE, KIND_SINE, KIND_STEP, N_DIST_FIELDS, N_STATE, N_VEHICLE, B_POS, B_RATE, B_TILT,
)  # fmt: skip
from quadafc._math import sincos
from quadafc.analysis.online import N_ACC, N_CFG
from quadafc.records import M_ACC, M_STATE, M_T, M_TS, M_UPREV, N_MEAS, N_REF
from quadafc.signals.disturbances import _EDGE, _disturbance_at
from quadafc.signals.references import _reference_at, _reference_full
from quadafc.sim._loop_template import (
    CA_BAD, CA_CLIP, CA_D, CA_S, CA_STATUS, CA_TFAIL, CA_U, CA_W2, CA_WR,
)  # fmt: skip

# <stages>
from quadafc.control._cascade_step import step as ctl_step

_CACHE = False
NEEDS_ACCEL = True
W = 8
LANE_CTL = False  # the controller's step rewritten for lanes (ctl_lanes), else per lane
NP = 0  # its parameter and state rows (LANE_CTL)
NX = 0


def derivative_lanes(Z, o_s, o_u1, o_u2, o_u3, o_u4, o_omega_r, o_vp, o_d, o_out):
    pass


def ctl_lanes(Z, o_p, o_x, o_meas, o_ref, o_u):
    pass


def accumulate_lanes(Z, o_acc, o_ycfg, o_g, k, o_s, o_ref, o_accel, dt):
    pass


def squares_lanes(Z, o_u1, o_u2, o_u3, o_u4, o_vp, o_w2, o_result):
    pass


def omega_r_lanes(Z, o_w2, o_result):
    pass


# </stages>

# Rows of the chunk buffer Z (each W wide). Offsets handed to a kernel are named constants:
# Numba specialises a call on literal ints, which lets LLVM prove the rows apart (an
# expression such as Z_U + 1 arrives as a plain int64, and the derivative then ran 3x slower).
Z_S = 0  # plant state (12)
Z_K1 = 12  # RK4 stages (4 x 12); K2 also holds the sensors' derivative
Z_ACCEL = 18  # the accelerations in K1
Z_K2 = 24
Z_K3 = 36
Z_K4 = 48
Z_TMP = 60  # the RK4 stage's state (12)
Z_U = 72  # input applied to the plant (4)
Z_U1, Z_U2, Z_U3 = 73, 74, 75
Z_W2 = 76  # squared rotor speeds (4)
Z_WR = 80  # omega_r
Z_D = 81  # disturbance at the current step (6)
Z_VP = 87  # vehicle (24)
Z_BOUND = 111  # divergence bounds (3)
Z_LIVE = 114  # 1 running, 0 masked (diverged, finished before, or padding)
Z_FLAG = 115  # set this step when the lane diverges
Z_CLIP = 116  # clipped rotor-samples in this call
Z_NCLIP = 117  # rotors clipped at this sample
Z_MEAS = 118  # the controller's measurement, reference and command records
Z_REF = Z_MEAS + N_MEAS
Z_UC = Z_REF + N_REF
Z_ACC = Z_UC + 4  # the online metrics' accumulators (4 x N_ACC), settings (4 x 2, N_CFG)
Z_YCFG = Z_ACC + 4 * N_ACC
Z_G = Z_YCFG + 8
Z_P = Z_G + N_CFG  # the controller's parameters (NP) and state (NX) (LANE_CTL)
Z_X = Z_P + NP
Z_END = Z_X + NX
Z_PER_DIST = N_DIST_FIELDS + 6  # rows of a disturbance component in DZ: fields, 6 weights


@numba.njit(cache=_CACHE, nogil=True, error_model="numpy",
            fastmath={"nsz", "arcp", "contract", "reassoc"}, _nrt=False)  # fmt: skip
def _disturbance_lanes(Z, DZ, ndmax, t, o_out):
    """The disturbance of every lane at ``t`` into rows ``o_out`` (6) of Z: the scalar loop's
    ``_disturbance_at`` without branches (each component's value selected by its kind,
    added to a channel through a 0/1 weight), with ``sincos`` for the sine. The components
    are in their own buffer ``DZ`` (rows ``j * Z_PER_DIST + field``): their row offsets are
    not constants, and within Z that hid from LLVM that they never overlap the output."""
    for i in range(6):
        for l in range(W):
            Z[(o_out + i) * W + l] = 0.0
    for j in range(ndmax):
        o = j * Z_PER_DIST
        for l in range(W):
            kind = DZ[(o + D_KIND) * W + l]
            amp = DZ[(o + D_AMP) * W + l]
            sv, _ = sincos(DZ[(o + D_OMEGA) * W + l] * t + DZ[(o + D_PHASE) * W + l])
            v_sine = amp * sv + DZ[(o + D_BIAS) * W + l]
            delay = DZ[(o + D_DELAY) * W + l]
            tau = (t - delay) / DZ[(o + D_PERIOD) * W + l]
            kk = np.floor(tau + _EDGE)
            on = (kk >= 0.0) & (tau - kk < DZ[(o + D_WIDTH) * W + l] - _EDGE)  # (no branch)
            v_pulse = amp if on else 0.0
            v_step = amp if t >= delay - _EDGE else 0.0
            v = v_sine if kind == KIND_SINE else 0.0
            v = v_pulse if kind == KIND_PULSE else v
            Z[Z_FLAG * W + l] = v_step if kind == KIND_STEP else v  # (Z_FLAG as scratch)
        for c in range(6):  # the lane loop innermost (LLVM vectorises innermost loops only)
            for l in range(W):
                Z[(o_out + c) * W + l] += Z[Z_FLAG * W + l] * DZ[(o + N_DIST_FIELDS + c) * W + l]


@numba.njit(cache=_CACHE, nogil=True, error_model="numpy",
            fastmath={"nsz", "arcp", "contract", "reassoc"}, _nrt=False)  # fmt: skip
def _disturbances(Z, DZ, ndmax, t, o_out, shared, table, n, dbuf):
    """The disturbance of every lane at ``t`` into rows ``o_out``: when the chunk's lanes
    share one (``shared``: a sweep over gains or vehicles, a tuning population), the scalar
    loop's own ``_disturbance_at`` once, broadcast (libm's sine: those lanes then see the
    scalar loop's very numbers); else :func:`_disturbance_lanes`."""
    if shared:
        _disturbance_at(table, n, t, dbuf)
        for i in range(6):
            v = dbuf[i]
            for l in range(W):
                Z[(o_out + i) * W + l] = v
    else:
        _disturbance_lanes(Z, DZ, ndmax, t, o_out)


@numba.njit(cache=_CACHE, nogil=True, error_model="numpy",
            fastmath={"nsz", "arcp", "contract", "reassoc"}, _nrt=False)  # fmt: skip
def _nonfinite_accel(Z):
    """Z_FLAG: a non-finite acceleration in K1 (the scalar loop's first divergence test)."""
    for l in range(W):
        ok = True
        for i in range(N_STATE - 6):
            ok = ok and math.isfinite(Z[(Z_ACCEL + i) * W + l])
        Z[Z_FLAG * W + l] = 0.0 if ok else 1.0


@numba.njit(cache=_CACHE, nogil=True, error_model="numpy",
            fastmath={"nsz", "arcp", "contract", "reassoc"}, _nrt=False)  # fmt: skip
def _diverged_lanes(Z):
    """Z_FLAG: the scalar loop's ``_diverged`` test of the state, per lane."""
    for l in range(W):
        bad = 0.0
        for i in range(N_STATE):
            bad = 1.0 if not math.isfinite(Z[(Z_S + i) * W + l]) else bad
        tilt = Z[(Z_BOUND + B_TILT) * W + l]
        bad = 1.0 if abs(Z[(Z_S + 3) * W + l]) > tilt else bad
        bad = 1.0 if abs(Z[(Z_S + 4) * W + l]) > tilt else bad
        for i in range(3):
            bad = 1.0 if abs(Z[(Z_S + i) * W + l]) > Z[(Z_BOUND + B_POS) * W + l] else bad
            bad = 1.0 if abs(Z[(Z_S + 9 + i) * W + l]) > Z[(Z_BOUND + B_RATE) * W + l] else bad
        Z[Z_FLAG * W + l] = bad


@numba.njit(cache=_CACHE, nogil=True, error_model="numpy",
            fastmath={"nsz", "arcp", "contract", "reassoc"}, _nrt=False)  # fmt: skip
def _rk4_lanes(Z, DZ, ndmax, t, t1, dt, shared, table, n, dbuf):
    """One RK4 step of every lane (the scalar ``_rk4_step``'s arithmetic); K1 holds f(t, s)
    on entry; leaves Z_D the disturbance at ``t1``."""
    h2 = 0.5 * dt
    for i in range(N_STATE):
        for l in range(W):
            Z[(Z_TMP + i) * W + l] = Z[(Z_S + i) * W + l] + h2 * Z[(Z_K1 + i) * W + l]
    _disturbances(Z, DZ, ndmax, t + h2, Z_D, shared, table, n, dbuf)
    derivative_lanes(Z, Z_TMP, Z_U, Z_U1, Z_U2, Z_U3, Z_WR, Z_VP, Z_D, Z_K2)
    for i in range(N_STATE):
        for l in range(W):
            Z[(Z_TMP + i) * W + l] = Z[(Z_S + i) * W + l] + h2 * Z[(Z_K2 + i) * W + l]
    derivative_lanes(Z, Z_TMP, Z_U, Z_U1, Z_U2, Z_U3, Z_WR, Z_VP, Z_D, Z_K3)
    for i in range(N_STATE):
        for l in range(W):
            Z[(Z_TMP + i) * W + l] = Z[(Z_S + i) * W + l] + dt * Z[(Z_K3 + i) * W + l]
    _disturbances(Z, DZ, ndmax, t1, Z_D, shared, table, n, dbuf)
    derivative_lanes(Z, Z_TMP, Z_U, Z_U1, Z_U2, Z_U3, Z_WR, Z_VP, Z_D, Z_K4)
    h6 = dt / 6.0
    for i in range(N_STATE):
        for l in range(W):
            Z[(Z_S + i) * W + l] += h6 * (
                Z[(Z_K1 + i) * W + l] + 2.0 * Z[(Z_K2 + i) * W + l]
                + 2.0 * Z[(Z_K3 + i) * W + l] + Z[(Z_K4 + i) * W + l]
            )  # fmt: skip


@numba.njit(cache=_CACHE, nogil=True, error_model="numpy",
            fastmath={"nsz", "arcp", "contract", "reassoc"}, _nrt=False)  # fmt: skip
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


@numba.njit(cache=_CACHE, nogil=True, error_model="numpy",
            fastmath={"nsz", "arcp", "contract", "reassoc"}, _nrt=False)  # fmt: skip
def _control_lanes(Z, lanes, nl, P, X, t, ts, MEAS, REF, UC):
    """One control sample of every live lane: the ideal sensors' record (alpha' in K2),
    the controller (rewritten for lanes with LANE_CTL, else called per lane on its own
    rows), then the actuators per lane. The reference is in REF / Z_REF already."""
    for l in range(W):
        Z[(Z_MEAS + M_T) * W + l] = t
        Z[(Z_MEAS + M_TS) * W + l] = ts
    for i in range(N_STATE):
        for l in range(W):
            Z[(Z_MEAS + M_STATE + i) * W + l] = Z[(Z_S + i) * W + l]
    if NEEDS_ACCEL:
        for i in range(6):
            for l in range(W):
                Z[(Z_MEAS + M_ACC + i) * W + l] = Z[(Z_K2 + 6 + i) * W + l]
    for i in range(4):
        for l in range(W):
            Z[(Z_MEAS + M_UPREV + i) * W + l] = Z[(Z_U + i) * W + l]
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
            ctl_step(P[b], X[b], meas, ref, uc)
            for i in range(4):
                Z[(Z_UC + i) * W + l] = uc[i]
    # the ideal actuators (quadafc.sim.stages.ideal_actuators) across the chunk: the plant
    # receives the command; the rotor speeds invert eq. (21), negative squares clipped
    for i in range(4):
        for l in range(W):
            Z[(Z_U + i) * W + l] = Z[(Z_UC + i) * W + l]
    squares_lanes(Z, Z_U, Z_U1, Z_U2, Z_U3, Z_VP, Z_W2, Z_NCLIP)
    omega_r_lanes(Z, Z_W2, Z_WR)
    for l in range(W):
        Z[Z_CLIP * W + l] += Z[Z_NCLIP * W + l]


@numba.njit(cache=_CACHE, nogil=True, error_model="numpy",
            fastmath={"nsz", "arcp", "contract", "reassoc"}, _nrt=False)  # fmt: skip
def _write_back(Z, l, c, x, acc):
    """Lane ``l``'s state into its carry row ``c``, its metric accumulators into ``acc``
    and, with LANE_CTL, its controller state into ``x``."""
    for i in range(N_STATE):
        c[CA_S + i] = Z[(Z_S + i) * W + l]
    for i in range(4):
        c[CA_U + i] = Z[(Z_U + i) * W + l]
        c[CA_W2 + i] = Z[(Z_W2 + i) * W + l]
    for i in range(6):
        c[CA_D + i] = Z[(Z_D + i) * W + l]
    c[CA_WR] = Z[Z_WR * W + l]
    c[CA_CLIP] += Z[Z_CLIP * W + l]
    for a in range(4):
        for i in range(N_ACC):
            acc[a, i] = Z[(Z_ACC + a * N_ACC + i) * W + l]
    if LANE_CTL:
        for i in range(NX):
            x[i] = Z[(Z_X + i) * W + l]


@numba.njit(cache=_CACHE, nogil=True, error_model="numpy",
            fastmath={"nsz", "arcp", "contract", "reassoc"}, _nrt=False)  # fmt: skip
def _fail(Z, lanes, nl, carry, X, o_met, t_fail, j, n_valid):
    """Lanes flagged in Z_FLAG this step: written back as diverged at ``t_fail``, masked.
    Returns how many lanes were lost."""
    lost = 0
    for l in range(nl):
        if Z[Z_LIVE * W + l] != 0.0 and Z[Z_FLAG * W + l] != 0.0:
            b = lanes[l]
            c = carry[b]
            _write_back(Z, l, c, X[b], o_met[b])
            c[CA_STATUS] = 1.0
            c[CA_TFAIL] = t_fail
            for i in range(N_STATE):
                c[CA_BAD + i] = Z[(Z_S + i) * W + l]
            n_valid[b] = j
            Z[Z_LIVE * W + l] = 0.0
            lost += 1
    return lost


@numba.njit(cache=_CACHE, nogil=True, error_model="numpy",
            fastmath={"nsz", "arcp", "contract", "reassoc"}, _nrt=False)  # fmt: skip
def _run_chunk(
    lanes, nl, P, X, vp, dist, nd, segs, nseg, bounds, dt, n_steps, n_sub, save_every, k0, k1,
    carry, o_x, o_ref, o_u, o_w, o_acc, o_d, o_probe, probe_idx, n_valid, do_metrics, ycfg,
    gcfg, o_met, Z, DZ, MEAS, REF, UC, dbuf,
):  # fmt: skip
    ndmax = dist.shape[1]
    nlive = 0
    shared = True  # every lane has lane 0's reference (a sweep's usual case)
    dshared = True  # ... and its disturbance
    b0 = lanes[0]
    for l in range(W):  # gather (padding lanes repeat lanes[0], masked)
        b = lanes[l]
        c = carry[b]
        live = l < nl and c[CA_STATUS] == 0.0
        if l < nl and not live:
            n_valid[b] = 0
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
            Z[(Z_VP + i) * W + l] = vp[b, i]
        for i in range(3):
            Z[(Z_BOUND + i) * W + l] = bounds[b, i]
        for a in range(4):
            for i in range(N_ACC):
                Z[(Z_ACC + a * N_ACC + i) * W + l] = o_met[b, a, i]
            Z[(Z_YCFG + 2 * a) * W + l] = ycfg[b, a, 0]
            Z[(Z_YCFG + 2 * a + 1) * W + l] = ycfg[b, a, 1]
        for i in range(N_CFG):
            Z[(Z_G + i) * W + l] = gcfg[b, i]
        if LANE_CTL:
            for i in range(NP):
                Z[(Z_P + i) * W + l] = P[b, i]
            for i in range(NX):
                Z[(Z_X + i) * W + l] = X[b, i]
        for j in range(ndmax):
            o = j * Z_PER_DIST
            use = j < nd[b]
            for f in range(N_DIST_FIELDS):
                DZ[(o + f) * W + l] = dist[b, j, f] if use else 0.0
            mask = int(dist[b, j, D_CHANNEL]) if use else 0
            for ch in range(6):
                DZ[(o + N_DIST_FIELDS + ch) * W + l] = 1.0 if mask & (1 << ch) else 0.0
        if nd[b] != nd[b0]:
            dshared = False
        else:
            for r in range(ndmax):
                for i in range(N_DIST_FIELDS):
                    if dist[b, r, i] != dist[b0, r, i]:
                        dshared = False
        if nseg[b] != nseg[b0]:
            shared = False
        else:
            for r in range(segs.shape[1]):
                for i in range(segs.shape[2]):
                    if segs[b, r, i] != segs[b0, r, i]:
                        shared = False
    if nlive == 0:
        return
    ts = dt * n_sub
    j0 = (k0 + save_every - 1) // save_every if save_every > 0 else 0
    j = 0
    for k in range(k0, min(k1, n_steps + 1)):
        t = k * dt
        if k == 0:
            _disturbances(Z, DZ, ndmax, t, Z_D, dshared, dist[b0], nd[b0], dbuf)  # (reused later)
        rec = save_every > 0 and k % save_every == 0
        if k % n_sub == 0:
            if NEEDS_ACCEL:  # the ideal sensors' alpha': the previous input still applied
                derivative_lanes(Z, Z_S, Z_U, Z_U1, Z_U2, Z_U3, Z_WR, Z_VP, Z_D, Z_K2)
            _reference_lanes(Z, lanes, nl, segs, nseg, t, REF, True, shared)
            _control_lanes(Z, lanes, nl, P, X, t, ts, MEAS, REF, UC)
        elif do_metrics or rec:
            # between control samples only the positions are wanted, once for both uses
            _reference_lanes(Z, lanes, nl, segs, nseg, t, REF, False, shared)
        derivative_lanes(Z, Z_S, Z_U, Z_U1, Z_U2, Z_U3, Z_WR, Z_VP, Z_D, Z_K1)
        _nonfinite_accel(Z)
        nlive -= _fail(Z, lanes, nl, carry, X, o_met, t, j, n_valid)
        if nlive == 0:
            return
        if do_metrics:
            accumulate_lanes(Z, Z_ACC, Z_YCFG, Z_G, k, Z_S, Z_REF, Z_ACCEL, dt)
        if rec:
            jj = k // save_every - j0
            for l in range(nl):
                if Z[Z_LIVE * W + l] == 0.0:
                    continue
                b = lanes[l]
                for i in range(4):
                    o_ref[b, jj, i] = Z[(Z_REF + i) * W + l]
                for i in range(N_STATE):
                    o_x[b, jj, i] = Z[(Z_S + i) * W + l]
                for i in range(4):
                    o_u[b, jj, i] = Z[(Z_U + i) * W + l]
                    o_w[b, jj, i] = math.sqrt(Z[(Z_W2 + i) * W + l])
                for i in range(6):
                    o_acc[b, jj, i] = Z[(Z_K1 + 6 + i) * W + l]
                    o_d[b, jj, i] = Z[(Z_D + i) * W + l]
                if LANE_CTL:
                    for i in range(probe_idx.shape[0]):
                        o_probe[b, jj, i] = Z[(Z_X + probe_idx[i]) * W + l]
                else:
                    x = X[b]
                    for i in range(probe_idx.shape[0]):
                        o_probe[b, jj, i] = x[probe_idx[i]]
            j = jj + 1
        if k == n_steps:
            break
        _rk4_lanes(Z, DZ, ndmax, t, (k + 1) * dt, dt, dshared, dist[b0], nd[b0], dbuf)
        _diverged_lanes(Z)
        nlive -= _fail(Z, lanes, nl, carry, X, o_met, (k + 1) * dt, j, n_valid)
        if nlive == 0:
            return
    for l in range(nl):
        if Z[Z_LIVE * W + l] != 0.0:
            b = lanes[l]
            _write_back(Z, l, carry[b], X[b], o_met[b])
            n_valid[b] = j


@numba.njit(cache=_CACHE, nogil=True, error_model="numpy",
            fastmath={"nsz", "arcp", "contract", "reassoc"})  # fmt: skip
def run_batch(
    lo, hi, P, X, SP, SS, AP, AS, WP, WS, AUX, vp, dist, nd, segs, nseg, bounds, dt, n_steps,
    n_sub, save_every, k0, k1, carry, o_x, o_ref, o_u, o_w, o_acc, o_d, o_probe, o_aux,
    probe_idx, n_valid, do_metrics, ycfg, gcfg, o_met,
):  # fmt: skip
    """The scalar loop's ``run_batch`` (same arguments and results) in chunks of ``W``
    lanes; releases the GIL."""
    ndmax = dist.shape[1]
    Z = np.zeros(Z_END * W)
    DZ = np.zeros(ndmax * Z_PER_DIST * W)
    MEAS = np.zeros((W, N_MEAS))
    REF = np.zeros((W, N_REF))
    UC = np.zeros((W, 4))
    dbuf = np.zeros(6)
    lanes = np.zeros(W, dtype=np.int64)
    for c0 in range(lo, hi, W):
        nl = min(W, hi - c0)
        for l in range(W):
            lanes[l] = c0 + l if l < nl else c0
        _run_chunk(
            lanes, nl, P, X, vp, dist, nd, segs, nseg, bounds, dt, n_steps, n_sub, save_every,
            k0, k1, carry, o_x, o_ref, o_u, o_w, o_acc, o_d, o_probe, probe_idx, n_valid,
            do_metrics, ycfg, gcfg, o_met, Z, DZ, MEAS, REF, UC, dbuf,
        )  # fmt: skip
