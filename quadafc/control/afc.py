"""Active force control (Hewit & Burdess 1981): configuration of PID-AFC and its estimated
inertia, paper section III.B, eqs. (28)-(30).

Per channel c, the AFC adds Q* = WF (T' - IN alpha') to the PID command, where T' is the
measured force or torque (net of gravity, which the altitude law already cancels), alpha'
the measured acceleration, both from the previous control sample's command, and IN the
estimated mass or inertia. With IN equal to the true value Q* cancels every force the
command model does not contain: the disturbance, drag, friction and coupling terms.
The kernels are :func:`measured_forces`, :func:`specific_force` and :func:`afc_term` below.

Two formulation choices the paper leaves open are options (``AFCConfig.gravity`` and
``AFCConfig.thrust_for_attitude``, docs/paper-notes.md, "AFC formulation"); the defaults
are what the reproduction has always done.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from quadafc._jit import kernel
from quadafc._layout import LOOPS
from quadafc.control._config import channel_tuple, from_table, per_channel
from quadafc.errors import require_choice, require_number
from quadafc.model.params import VehicleParams
from quadafc.vocabulary import INPUT_CHANNELS

__all__ = ["GRAVITY_FORMS", "THRUST_FOR_ATTITUDE", "AFCConfig", "nominal_inertia"]

#: ``AFCConfig.gravity``: how the z channel's T' and alpha' treat gravity.
GRAVITY_FORMS = ("net", "accelerometer")
#: ``AFCConfig.thrust_for_attitude``: which U1 eqs. (26)-(27) divide by.
THRUST_FOR_ATTITUDE = ("post_afc", "pre_afc")


def nominal_inertia(vehicle: VehicleParams) -> dict[str, float]:
    """The true mass or inertia per channel: m for x, y, z; Ixx, Iyy, Izz for phi, theta, psi."""
    m = vehicle.mass
    return {"x": m, "y": m, "z": m, "phi": vehicle.ixx, "theta": vehicle.iyy, "psi": vehicle.izz}


@dataclass(frozen=True)
class AFCConfig:
    """Active force control settings.

    Parameters
    ----------
    channels : sequence of str
        Channels with AFC: inner loops z, phi, theta, psi by default; add x and y for the
        outer-loop option.
    inertia_factor : float
        "Crude approximation" of the estimated inertia: IN = factor x the vehicle's nominal
        mass or inertia (default 1).
    inertia : dict channel -> float
        Absolute estimated inertia per channel [kg or kg m^2], overriding the factor. It is
        also the controller's model of that channel for the learning bounds and the fuzzy
        range: set it (and ``pid.model_mass``) to keep the controller's model fixed while a
        sweep perturbs the vehicle.
    weight : float or dict channel -> float
        Weighting function WF, a gain per channel (default 1).
    gravity : {"net", "accelerometer"}
        How the z channel treats gravity (x, y and the angles are the same in both).
        ``"net"`` (default, what the reproduction has always done): T'_z = U1 cos(phi)
        cos(theta) - m g with the controller's m and g, and alpha'_z = z'', the kinematic
        acceleration, so Q*_z = WF (T'_z - IN z'') and a wrong IN scales only z''.
        ``"accelerometer"``: T'_z = U1 cos(phi) cos(theta) and alpha'_z = z'' + g (the
        vehicle's g), the specific force an accelerometer reads; Q*_z = WF (T'_z - IN (z'' +
        g)), so with IN wrong the term also carries (m - IN) g, a constant force the z PID's
        integral has to work off. With IN equal to m both give the same Q*_z (to rounding).
    thrust_for_attitude : {"post_afc", "pre_afc"}
        The thrust U1 that the attitude set-points of eqs. (26)-(27) divide by
        (phi_d, theta_d = clip(m / U1 (...))). ``"post_afc"`` (default, what the
        reproduction has always done): U1 from u_z with the AFC term added, the thrust
        actually applied. ``"pre_afc"``: U1 from the z PID's u_z before the AFC term, for
        the set-points only; the applied thrust still includes the AFC term. No effect
        without AFC on z.
    """

    channels: tuple[str, ...] = INPUT_CHANNELS
    inertia_factor: float = 1.0
    inertia: dict[str, float] = field(default_factory=dict)
    weight: Any = 1.0
    gravity: str = "net"
    thrust_for_attitude: str = "post_afc"

    def __post_init__(self) -> None:
        object.__setattr__(self, "channels", channel_tuple("afc.channels", self.channels))
        f = require_number("afc.inertia_factor", self.inertia_factor, positive=True)
        object.__setattr__(self, "inertia_factor", f)
        inertia = (
            per_channel("afc.inertia", self.inertia, {}, positive=True) if self.inertia else {}
        )
        object.__setattr__(self, "inertia", inertia)
        object.__setattr__(self, "weight", per_channel("afc.weight", self.weight, 1.0))
        require_choice("afc.gravity", self.gravity, GRAVITY_FORMS)
        require_choice("afc.thrust_for_attitude", self.thrust_for_attitude, THRUST_FOR_ATTITUDE)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> AFCConfig:
        return from_table(cls, data, "afc")

    def initial_inertia(self, vehicle: VehicleParams) -> dict[str, float]:
        """IN per channel at t = 0."""
        nominal = nominal_inertia(vehicle)
        return {c: self.inertia.get(c, self.inertia_factor * nominal[c]) for c in nominal}


# Parameter slots per channel (x, y, z, phi, theta, psi): AFC on, IN at t = 0, WF.
A_ON, A_IN0, A_WF = range(3)
A_PER = 3
# Then the block-wide options, after the per-channel slots (which :func:`afc_term` alone
# reads, so a controller that packs only those 6 x A_PER keeps working): the gravity form
# (0 "net", 1 "accelerometer"), the gravity an accelerometer reads (the vehicle's g), the
# thrust for the attitude set-points (0 "post_afc", 1 "pre_afc").
A_GRAVITY, A_GACC, A_THRUST = 6 * A_PER, 6 * A_PER + 1, 6 * A_PER + 2
N_PARAM = 6 * A_PER + 3
N_STATE = 6  # the estimated inertia IN per channel


def pack(afc: AFCConfig, vehicle: VehicleParams) -> np.ndarray:
    """Parameter slots of the AFC block for settings ``afc`` on ``vehicle`` (its inertias,
    for the crude approximation, and its g), shape (N_PARAM,)."""
    out = np.zeros(N_PARAM)
    in0 = afc.initial_inertia(vehicle)
    for c, name in enumerate(LOOPS):
        out[c * A_PER + A_ON] = 1.0 if name in afc.channels else 0.0
        out[c * A_PER + A_IN0] = in0[name]
        out[c * A_PER + A_WF] = afc.weight[name]
    out[A_GRAVITY] = float(GRAVITY_FORMS.index(afc.gravity))
    out[A_GACC] = vehicle.gravity
    out[A_THRUST] = float(THRUST_FOR_ATTITUDE.index(afc.thrust_for_attitude))
    return out


@kernel
def measured_forces(up, ou, m, g, arm, cphi, sphi, cth, sth, cpsi, spsi, w, o):
    """AFC's measured forces and torques T' from the previous command ``up[ou:ou+4]``, net
    of gravity (which the altitude law already cancels; the ``"net"`` gravity form, see
    :func:`specific_force` for the other), into ``w[o:o+6]``, and the scale
    turning Q* into each channel's command unit (m for x, y, z; l for phi, theta; 1 for
    psi) into ``w[o+6:o+12]``."""
    w[o] = up[ou] * (cphi * sth * cpsi + sphi * spsi)
    w[o + 1] = up[ou] * (cphi * sth * spsi - sphi * cpsi)
    w[o + 2] = up[ou] * cphi * cth - m * g
    w[o + 3] = arm * up[ou + 1]
    w[o + 4] = arm * up[ou + 2]
    w[o + 5] = up[ou + 3]
    w[o + 6] = m
    w[o + 7] = m
    w[o + 8] = m
    w[o + 9] = arm
    w[o + 10] = arm
    w[o + 11] = 1.0


@kernel
def specific_force(up, ou, cphi, cth, acc, g):
    """The accelerometer form of the z channel (``AFCConfig.gravity = "accelerometer"``):
    returns (T'_z, alpha'_z) = (U1 cos(phi) cos(theta), z'' + g) from the previous command
    ``up[ou]``, the kinematic acceleration ``acc`` and the gravity ``g`` the accelerometer
    reads; gravity is left in both, as in the specific force an accelerometer measures."""
    return up[ou] * cphi * cth, acc + g


@kernel
def afc_term(p, o, c, inertia, t_meas, acc, scale):
    """Active force control (Hewit & Burdess 1981; paper eqs. 28-30) on channel ``c``:
    Q* = WF (T' - IN alpha') in the units of the channel's command (divided by ``scale``).
    ``t_meas`` is the measured force or torque net of what the command model accounts for,
    so only the disturbance and unmodelled dynamics are estimated; ``inertia`` is IN,
    fixed, learned or fuzzy. ``p[o:]`` holds the block's slots."""
    ab = o + c * A_PER
    if p[ab + A_ON] == 0.0:
        return 0.0
    return p[ab + A_WF] * (t_meas - inertia * acc) / scale
