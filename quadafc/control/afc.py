"""Active force control (Hewit & Burdess 1981): configuration of PID-AFC and its estimated
inertia, paper section III.B, eqs. (28)-(30).

Per channel c, the AFC adds Q* = WF (T' - IN alpha') to the PID command, where T' is the
measured force or torque (net of gravity, which the altitude law already cancels), alpha'
the measured acceleration, both from the previous control sample's command, and IN the
estimated mass or inertia. With IN equal to the true value Q* cancels every force the
command model does not contain: the disturbance, drag, friction and coupling terms.
The kernel is ``quadafc.control.cascade._afc_term``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from quadafc.control._config import channel_tuple, from_table, per_channel
from quadafc.errors import require_number
from quadafc.model.params import VehicleParams

__all__ = ["AFCConfig", "nominal_inertia"]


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
    """

    channels: tuple[str, ...] = ("z", "phi", "theta", "psi")
    inertia_factor: float = 1.0
    inertia: dict[str, float] = field(default_factory=dict)
    weight: Any = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "channels", channel_tuple("afc.channels", self.channels))
        f = require_number("afc.inertia_factor", self.inertia_factor, positive=True)
        object.__setattr__(self, "inertia_factor", f)
        inertia = (
            per_channel("afc.inertia", self.inertia, {}, positive=True) if self.inertia else {}
        )
        object.__setattr__(self, "inertia", inertia)
        object.__setattr__(self, "weight", per_channel("afc.weight", self.weight, 1.0))

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> AFCConfig:
        return from_table(cls, data, "afc")

    def initial_inertia(self, vehicle: VehicleParams) -> dict[str, float]:
        """IN per channel at t = 0."""
        nominal = nominal_inertia(vehicle)
        return {c: self.inertia.get(c, self.inertia_factor * nominal[c]) for c in nominal}
