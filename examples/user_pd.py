"""A cascaded PD written against quadafc's compiled-controller protocol (docs/controllers.md).

Use it from Python (``simulate(scn, controller=CascadedPD())``), from a scenario file
(``scheme = "user_pd:CascadedPD"`` with this folder on the Python path, options in a
``[controller]`` table) or register it (``quadafc.register_scheme("pd", CascadedPD)``).
"""

import numba
import numpy as np

import quadafc as qa
from quadafc.blocks import sincos
from quadafc.records import M_STATE, R_ACC, R_POS, R_VEL


@numba.njit
def pd_step(p, x, meas, ref, u):
    """Position PD -> tilt set-points -> attitude PD; no integrators, no state."""
    m, g, kp, kd, kpa, kda, lim = p[0], p[1], p[2], p[3], p[4], p[5], p[6]
    s = meas[M_STATE:]  # x, y, z, phi, theta, psi, then their rates
    ax = kp * (ref[R_POS] - s[0]) + kd * (ref[R_VEL] - s[6]) + ref[R_ACC]
    ay = kp * (ref[R_POS + 1] - s[1]) + kd * (ref[R_VEL + 1] - s[7]) + ref[R_ACC + 1]
    az = kp * (ref[R_POS + 2] - s[2]) + kd * (ref[R_VEL + 2] - s[8]) + ref[R_ACC + 2]
    _, cphi = sincos(s[3])
    _, cth = sincos(s[4])
    spsi, cpsi = sincos(s[5])
    u[0] = m * (g + az) / (cphi * cth)
    phi_d = min(max((ax * spsi - ay * cpsi) / (g + az), -lim), lim)
    theta_d = min(max((ax * cpsi + ay * spsi) / (g + az), -lim), lim)
    u[1] = kpa * (phi_d - s[3]) - kda * s[9]
    u[2] = kpa * (theta_d - s[4]) - kda * s[10]
    u[3] = kpa * (ref[R_POS + 3] - s[5]) - kda * s[11]


class CascadedPD(qa.NumbaController):
    """Cascaded PD with reference feed-forward (user example)."""

    step = staticmethod(pd_step)
    needs_accel = False  # reads no acceleration: the loop skips computing it

    def __init__(self, kp: float = 4.0, kd: float = 3.0, kp_att: float = 2.0,
                 kd_att: float = 0.6, tilt_limit: float = 0.35) -> None:  # fmt: skip
        self.gains = (kp, kd, kp_att, kd_att, tilt_limit)

    def params(self, scenario: qa.Scenario) -> np.ndarray:
        v = scenario.vehicle
        return np.array([v.mass, v.gravity, *self.gains])
