"""The records a compiled controller reads: the measurement and the reference.

Both are flat float64 arrays so a Numba controller indexes them with these constants.
They are the public contract of the compiled-controller protocol
(:class:`quadafc.control.protocol.CompiledController`); new fields are only ever appended.

Measurement record ``meas`` (``N_MEAS`` slots), filled by the sensor stage at each control
sample:

========== ===== ===========================================================================
name       size  meaning
========== ===== ===========================================================================
M_T        1     time t of this sample, s
M_TS       1     control sample time, s
M_STATE    12    measured state: x, y, z [m], phi, theta, psi [rad], their rates (paper
                 order; ideal sensors: the true state)
M_ACC      6     accelerations x'', y'', z'' [m/s^2], phi'', theta'', psi'' [rad/s^2] at t
                 with the previous command still applied: AFC's measured alpha' (ideal
                 sensors: the model's own derivative, disturbance included)
M_UPREV    4     U1..U4 applied over the previous sample (T' of AFC); at t = 0 the input
                 before the run (zero with ideal actuators, the rotors' initial
                 speeds' with the rotors model)
M_BARO     1     the barometer's altitude z [m] (``[sensors.barometer]``; NaN without one)
========== ===== ===========================================================================

Reference record ``ref`` (``N_REF`` slots), from the reference stage:

========== ===== ===========================================================================
R_POS      4     x, y, z [m], psi [rad] set-points
R_VEL      4     their first time derivatives (m/s, rad/s)
R_ACC      4     their second time derivatives (m/s^2, rad/s^2)
R_JERK     4     their third time derivatives (m/s^3, rad/s^3)
========== ===== ===========================================================================

A step reference has zero derivatives (the jump itself is not differentiated); a
minimum-jerk segment gives the quintic's exact derivatives, the other kinds (prefiltered
step, min_snap, circle, lemniscate) theirs, all exact (:mod:`quadafc.signals.references`).
"""

from __future__ import annotations

__all__ = ["M_ACC", "M_BARO", "M_STATE", "M_T", "M_TS", "M_UPREV", "N_MEAS", "N_REF", "R_ACC",
           "R_JERK", "R_POS", "R_VEL"]  # fmt: skip

M_T = 0
M_TS = 1
M_STATE = 2
M_ACC = M_STATE + 12
M_UPREV = M_ACC + 6
M_BARO = M_UPREV + 4
N_MEAS = M_BARO + 1

R_POS = 0
R_VEL = 4
R_ACC = 8
R_JERK = 12
N_REF = 16
