"""Linear active disturbance rejection control (LADRC), a baseline beside AFC.

Source: Z. Gao, "Scaling and bandwidth-parameterization based controller tuning", Proc.
American Control Conference 2003, pp. 4989-4996 (the linear ESO and its bandwidth
parameterisation), discretised after R. Miklosovic, A. Radke and Z. Gao, "Discrete
implementation and generalization of the extended state observer", Proc. ACC 2006, pp.
2209-2214 (the current discrete ESO, "CDESO", with the ZOH model).

Written against the public compiled-controller protocol only (docs/controllers.md):
``scheme = "quadafc.baselines.adrc:ADRC"``, options in the ``[controller]`` table.

Plant, per channel (the paper's eqs. 12, 18-20 as a second-order chain)
------------------------------------------------------------------------
Each channel y in (z, phi, theta, psi) is written ``y'' = f + a``, where ``a`` is the part
the controller knows and ``f`` the *total disturbance* (everything else: drag and friction,
gyroscopic and inertia coupling, the external disturbance, model error):

- z:     ``a = b0_z U1 - g`` with ``b0_z = cos(phi) cos(theta) / m`` (eq. 12). Gravity is
  handled explicitly (it is known), not absorbed by the ESO: the observer then starts at
  ``z3 = 0`` without a 9.8 m/s^2 transient to learn, and at hover ``z3`` is the external
  disturbance itself, ``f = d3 - k3 z'``, in m/s^2 (the unit of the paper's disturbance).
- phi:   ``a = b0 U2``, ``b0 = l / Ixx`` (eq. 18); theta: ``b0 = l / Iyy`` (eq. 19);
  psi: ``b0 = 1 / Izz`` (eq. 20). ``f`` is in rad/s^2, the disturbance's unit again.

b0 comes from the scenario's vehicle (Table 3); the z channel's cos(phi) cos(theta) is the
measured tilt at each sample, m and g the cascade's (``[pid] model_mass``/``model_gravity``
when set, else the vehicle's).

Extended state observer (third order, one per channel)
------------------------------------------------------
Continuous model: ``z1' = z2``, ``z2' = z3 + a``, ``z3' = 0``, output ``y = z1``; z1 ~ y,
z2 ~ y', z3 ~ f. Gao's bandwidth parameterisation puts the three observer poles at
``-wo``: continuous gains ``beta = (3 wo, 3 wo^2, wo^3)``.

Discretised exactly (ZOH, ``a`` held over the sample, as the engine holds U) in the
*current* form of Miklosovic, Radke & Gao (2006), with ``h`` the control sample time:

    predict  zbar(k) = Phi zhat(k-1) + Gamma a(k-1),
             Phi = [[1, h, h^2/2], [0, 1, h], [0, 0, 1]],  Gamma = (h^2/2, h, 0)
    correct  zhat(k) = zbar(k) + L (y(k) - zbar1(k))
             L = (1 - beta^3, 3 (1 - beta)^2 (1 + beta) / (2 h), (1 - beta)^3 / h^2),
             beta = exp(-wo h)

so the estimation error obeys ``e(k) = (I - L C) Phi e(k-1)`` whose three eigenvalues are
``beta = exp(-wo h)``, the exact image of the continuous triple pole at ``-wo`` (checked
in tests/test_adrc.py). That observer is stable for every ``wo > 0``; the estimate uses
y(k) itself (no one-sample delay). ``a(k-1)`` is rebuilt from the measurement record's
applied input ``M_UPREV`` and the b0 of the previous sample (kept as controller state).
At the first sample the ESO starts at ``z1 = y``, ``z2 = y'`` (the measured rate), ``z3 = 0``.

Control law
-----------
``u = (kp (r - z1) + kd (r' - z2) + r'' - z3) / b0`` with ``kp = wc^2``, ``kd = 2 wc``
(Gao 2003: closed-loop poles at ``-wc``, double). For a step set-point (``r' = r'' = 0``)
this is Gao's ``u = (kp (r - z1) - kd z2 - z3) / b0``; for a smooth reference the
reference record's derivatives are fed forward. On z, ``U1 = m (g + v - z3) / (cos phi cos
theta)``, with ``v`` the PD part. The attitude set-points phi_d, theta_d come from the
outer loop (below) with ``r' = r'' = 0``; psi_d is the reference's psi clipped to the
attitude limit (its rates fed forward while it is not clipped).

Since the ESO is a current estimator, separation holds for the nominal model: the discrete
closed loop's poles are the observer's (``beta``, always stable) and those of the sampled
double integrator under ``u = -(kp, kd) x``, whose characteristic polynomial
``z^2 + (kd h + kp h^2/2 - 2) z + (1 - kd h + kp h^2/2)`` is Schur (Jury test) if and only
if ``wc h < 1``. ``wc * control_dt >= 1`` is refused with a one-line error.

Outer x/y loop
--------------
x and y are *not* ADRC channels: they keep the paper's outer loop (the scenario's ``[pid]``
x and y loops, Table 4 by default: PD kp = 5, kd = 1 on the error with the filter N = 100,
forward Euler, through the built-in ``pid_eval``), and eqs. (26)-(27) turn ``U_x, U_y`` into
phi_d, theta_d clipped to the attitude limit (the built-in ``thrust_and_attitude``). The
comparison with PID and PID-AFC then differs only in the z and attitude loops.

Tuning rule (the defaults)
--------------------------
- translational bandwidth: the paper's x/y outer loop is ``x'' ~ U_x = kp e + kd e'``, natural
  frequency ``sqrt(kp_x) = sqrt(5) = 2.24 rad/s`` (Table 4). z gets the same bandwidth:
  ``wc_z = sqrt(5)`` (2 % settling time of the critically damped double pole
  ``5.83 / wc = 2.6 s``; ``(1 + x) exp(-x) = 0.02`` at ``x = wc t = 5.83``).
- attitude: ten times the translational bandwidth, ``wc_phi = wc_theta = wc_psi =
  10 sqrt(5) = 22.4 rad/s`` (settling 0.26 s). The rule comes from the outer loop: its
  open loop ``(kd s + kp) / s^2`` (Table 4, lightly damped: zeta = 0.22) crosses over at
  2.35 rad/s with a 25 deg phase margin (filter N neglected); the inner loop, ``wc^2 /
  (s + wc)^2`` under separation, may take at most half of it, ``2 atan(2.35 / wc) <= 12.5
  deg``, i.e. ``wc >= 21.3 rad/s``.
- observer: ``wo = wo_ratio * wc`` with ``wo_ratio = 4``, the middle of Gao's 3-5.

The attitude factor was first the common rule of thumb of 5 (11.2 rad/s): that inner loop
takes 24 deg of the outer loop's 25 and x, y rang for the whole run, which the phase-margin
rule above explains; it replaced it. No number was set by comparing with another scheme.
Any ``wc_<ch>`` (rad/s) sets the
channel's bandwidth; ``wo_<ch>`` overrides its observer bandwidth; from a desired 2 %
settling time ``ts`` take ``wc = 5.83 / ts``.

The ESO's total-disturbance estimates are recorded as probes ``f_z`` [m/s^2], ``f_phi``,
``f_theta``, ``f_psi`` [rad/s^2] (``result.probes``, CSV columns).
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np

from quadafc.baselines._outer import outer_xy
from quadafc.blocks import (
    N_CASCADE,
    P_PER_LOOP,
    sincos,
    thrust_and_attitude,
)
from quadafc.control import NumbaController
from quadafc.control.cascade import TABLE4_GAINS
from quadafc.errors import ConfigError, require_number
from quadafc.records import M_STATE, M_TS, M_UPREV, R_ACC, R_POS, R_VEL
from quadafc.vocabulary import INPUT_CHANNELS

__all__ = ["ADRC", "CHANNELS", "WC_ATTITUDE", "WC_TRANSLATION", "WO_RATIO", "eso_gains"]

#: The ADRC channels, in the order of U1..U4.
CHANNELS = INPUT_CHANNELS
#: Default bandwidths of the rule (module docstring), rad/s.
WC_TRANSLATION = math.sqrt(TABLE4_GAINS["x"].kp)
WC_ATTITUDE = 10.0 * WC_TRANSLATION
WO_RATIO = 4.0
#: 2 % settling time of a critically damped double pole at -wc is SETTLING / wc.
SETTLING = 5.834

# Parameter layout.
P_CASC = 0  # the cascade block (N_CASCADE slots: m, g, attitude limit, l, feed-forward)
P_LOOPS = N_CASCADE  # the x and y PID loops (2 x P_PER_LOOP slots)
P_CH = P_LOOPS + 2 * P_PER_LOOP  # per ADRC channel: L1, L2, L3, kp, kd, b0, 1/b0
P_PER_CH = 7
N_PARAM = P_CH + 4 * P_PER_CH

# State layout.
X_PID = 0  # I, filter state of the x and y loops
X_RATES = 4  # their rates (scratch)
X_INIT = 8  # 0 before the first sample
X_ESO = 9  # z1, z2, z3 per channel
X_B0 = X_ESO + 12  # b0 of the previous sample, per channel
X_ATT = X_B0 + 4  # phi_d, theta_d, psi_d (scratch)
N_STATE = X_ATT + 3


@numba.njit
def adrc_step(p, x, meas, ref, u):
    """One control sample: the four ESOs (current form), the outer x/y PID, U1..U4."""
    h = meas[M_TS]
    s = meas[M_STATE:]
    first = x[X_INIT] == 0.0
    g = p[P_CASC + 1]
    for c in range(4):  # ESO update of z, phi, theta, psi (state indices 2..5)
        o = X_ESO + 3 * c
        y = s[2 + c]
        if first:
            x[o] = y
            x[o + 1] = s[8 + c]
            x[o + 2] = 0.0
            continue
        a = x[X_B0 + c] * meas[M_UPREV + c]
        if c == 0:
            a -= g
        z3 = x[o + 2]
        z1 = x[o] + h * x[o + 1] + 0.5 * h * h * (z3 + a)
        z2 = x[o + 1] + h * (z3 + a)
        q = P_CH + P_PER_CH * c
        e = y - z1
        x[o] = z1 + p[q] * e
        x[o + 1] = z2 + p[q + 1] * e
        x[o + 2] = z3 + p[q + 2] * e
    _, cphi = sincos(s[3])
    _, cth = sincos(s[4])
    spsi, cpsi = sincos(s[5])
    ux, uy = outer_xy(p, P_LOOPS, P_CASC, x, X_PID, X_RATES, s, ref)  # the paper's x/y loops
    lim = p[P_CASC + 2]
    for c in range(4):
        o = X_ESO + 3 * c
        q = P_CH + P_PER_CH * c
        kp, kd = p[q + 3], p[q + 4]
        if c == 0:
            r, rd, rdd = ref[R_POS + 2], ref[R_VEL + 2], ref[R_ACC + 2]
        elif c < 3:
            r, rd, rdd = x[X_ATT + c - 1], 0.0, 0.0
        else:
            r = x[X_ATT + 2]
            rd, rdd = 0.0, 0.0
            if abs(ref[R_POS + 3]) <= lim:
                rd, rdd = ref[R_VEL + 3], ref[R_ACC + 3]
        v = kp * (r - x[o]) + kd * (rd - x[o + 1]) + rdd - x[o + 2]
        if c == 0:  # U1 = m (g + v) / (cos phi cos theta); also phi_d, theta_d, psi_d
            u[0] = thrust_and_attitude(p, P_CASC, v, ux, uy, cphi, cth, spsi, cpsi,
                                       ref[R_POS + 3], x, X_ATT)  # fmt: skip
            x[X_B0] = cphi * cth / p[P_CASC]
        else:
            u[c] = v * p[q + 6]  # 1 / b0 from params
            x[X_B0 + c] = p[q + 5]
    for i in range(4):
        x[X_PID + i] += h * x[X_RATES + i]
    x[X_INIT] = 1.0


def eso_gains(wo: float, h: float) -> tuple[float, float, float]:
    """The current discrete ESO's gains L (Miklosovic, Radke & Gao 2006) for observer
    bandwidth ``wo`` [rad/s] at sample time ``h`` [s]: the error poles at exp(-wo h)."""
    beta = math.exp(-wo * h)
    return (1.0 - beta**3, 1.5 * (1.0 - beta) ** 2 * (1.0 + beta) / h,
            (1.0 - beta) ** 3 / h**2)  # fmt: skip


class ADRC(NumbaController):
    """Linear ADRC on z, phi, theta, psi (Gao 2003) with the paper's outer x/y loop.

    Parameters (keyword; the scenario's ``[controller]`` table)
    ----------
    wc_z, wc_phi, wc_theta, wc_psi : float or None
        Controller bandwidth per channel, rad/s (closed-loop double pole at -wc). None:
        the rule, ``sqrt(5)`` on z and ``10 sqrt(5)`` on the attitude (module docstring).
        ``wc * control_dt < 1`` is required (stability of the sampled loop).
    wo_z, wo_phi, wo_theta, wo_psi : float or None
        Observer bandwidth per channel, rad/s. None: ``wo_ratio * wc``.
    wo_ratio : float
        ``wo / wc`` for the channels without an explicit ``wo_<ch>`` (default 4, Gao's 3-5).
    """

    step = staticmethod(adrc_step)
    state_size = N_STATE
    needs_accel = False
    probes = {f"f_{c}": X_ESO + 3 * i + 2 for i, c in enumerate(CHANNELS)}  # noqa: RUF012

    def __init__(
        self,
        *,
        wc_z: float | None = None,
        wc_phi: float | None = None,
        wc_theta: float | None = None,
        wc_psi: float | None = None,
        wo_z: float | None = None,
        wo_phi: float | None = None,
        wo_theta: float | None = None,
        wo_psi: float | None = None,
        wo_ratio: float = WO_RATIO,
    ) -> None:
        ratio = require_number("controller.wo_ratio", wo_ratio, positive=True)
        given_wc = dict(zip(CHANNELS, (wc_z, wc_phi, wc_theta, wc_psi), strict=True))
        given_wo = dict(zip(CHANNELS, (wo_z, wo_phi, wo_theta, wo_psi), strict=True))
        self.wc: dict[str, float] = {}
        self.wo: dict[str, float] = {}
        for c in CHANNELS:
            wc = given_wc[c]
            default = WC_TRANSLATION if c == "z" else WC_ATTITUDE
            wc = default if wc is None else require_number(f"controller.wc_{c}", wc, positive=True)
            wo = given_wo[c]
            wo = ratio * wc if wo is None else require_number(f"controller.wo_{c}", wo,
                                                              positive=True)  # fmt: skip
            self.wc[c], self.wo[c] = wc, wo

    def params(self, scenario: Any) -> np.ndarray:
        h = scenario.control_sample_time
        v = scenario.vehicle
        p = np.zeros(N_PARAM)
        p[P_CASC:P_LOOPS] = scenario.pid.pack_cascade(v)
        p[P_LOOPS:P_CH] = scenario.pid.pack_loops(h)[: 2 * P_PER_LOOP]  # x, y loops
        b0 = {"z": 1.0 / p[P_CASC], "phi": v.arm_length / v.ixx, "theta": v.arm_length / v.iyy,
              "psi": 1.0 / v.izz}  # fmt: skip
        for i, c in enumerate(CHANNELS):
            wc = self.wc[c]
            if not wc * h < 1.0:
                limit = f"wc * control_dt < 1 (wc < {1.0 / h:g} rad/s at control_dt = {h:g} s)"
                raise ConfigError(f"controller.wc_{c}", wc, limit)
            q = P_CH + P_PER_CH * i
            p[q : q + 3] = eso_gains(self.wo[c], h)
            p[q + 3 : q + 7] = (wc * wc, 2.0 * wc, b0[c], 1.0 / b0[c])
        return p

    def __repr__(self) -> str:
        bw = ", ".join(f"{c}=({self.wc[c]:.3g}, {self.wo[c]:.3g})" for c in CHANNELS)
        return f"ADRC(wc, wo: {bw} rad/s)"
