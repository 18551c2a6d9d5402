"""The quadrotor plant: parameters (Table 3) and dynamics (eqs. 10-21)."""

from quadafc.model.dynamics import rotor_speeds, state_derivative
from quadafc.model.params import VehicleParams

__all__ = ["VehicleParams", "rotor_speeds", "state_derivative"]
