"""Vehicle parameters: paper Table 3 (Abdelmaksoud, Mailah & Abdallah 2020, after [17], [33])."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from quadafc.errors import ConfigError, require_number

__all__ = ["VehicleParams"]


@dataclass(frozen=True)
class VehicleParams:
    """Physical parameters of the quadrotor.

    Defaults are the paper's Table 3. Every field is validated on construction; a bad value
    raises :class:`~quadafc.errors.ConfigError` naming the field.

    The drag and friction coefficients enter eqs. (10)-(12) and (18)-(20) as printed: they
    multiply the velocities directly and give accelerations, i.e. they act per unit mass
    (units 1/s) although Table 3 quotes N s/m and N s/rad. See docs/paper-notes.md.
    """

    mass: float = 0.65  # m, kg
    arm_length: float = 0.23  # l, m, centre of mass to each motor
    ixx: float = 7.5e-3  # I_xx, kg m^2
    iyy: float = 7.5e-3  # I_yy, kg m^2
    izz: float = 1.3e-2  # I_zz, kg m^2
    gravity: float = 9.8  # g, m/s^2
    thrust_coeff: float = 3.13e-5  # K_F, N s^2
    moment_coeff: float = 7.5e-7  # K_M, N m s^2
    rotor_inertia: float = 6e-5  # J_r, kg m^2
    k1: float = 0.01  # translational drag, x, 1/s (Table 3: N s/m)
    k2: float = 0.01  # translational drag, y, 1/s
    k3: float = 0.01  # translational drag, z, 1/s
    k4: float = 0.012  # rotational friction, roll, 1/s (Table 3: N s/rad)
    k5: float = 0.012  # rotational friction, pitch, 1/s
    k6: float = 0.012  # rotational friction, yaw, 1/s

    _POSITIVE = ("mass", "arm_length", "ixx", "iyy", "izz", "thrust_coeff", "moment_coeff")

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            positive = f.name in self._POSITIVE
            object.__setattr__(
                self,
                f.name,
                require_number(f"vehicle.{f.name}", v, positive=positive, nonneg=not positive),
            )

    @classmethod
    def from_dict(cls, data: dict[str, Any], prefix: str = "vehicle") -> VehicleParams:
        """Build from a mapping of field names (as in a TOML ``[vehicle]`` table).

        Unknown keys raise :class:`ConfigError`.
        """
        if not isinstance(data, dict):
            raise ConfigError(prefix, data, "a table of vehicle parameters")
        names = [f.name for f in fields(cls)]
        for key in data:
            if key not in names:
                raise ConfigError(
                    f"{prefix}.{key}", data[key], "one of the keys " + ", ".join(names)
                )
        return cls(**data)

    def replace(self, **changes: float) -> VehicleParams:
        """Return a copy with some fields changed (validated)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, float]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @property
    def hover_thrust(self) -> float:
        """U1 that balances gravity, N."""
        return self.mass * self.gravity

    def as_array(self) -> np.ndarray:
        """Pack in the engine's order (see :mod:`quadafc._layout`), shape (24,): the 15 fields,
        then derived constants (1/m, l/Ixx, l/Iyy, 1/Izz, Jr/Ixx, Jr/Iyy, inertia ratios)."""
        base = [getattr(self, f.name) for f in fields(self)]
        ixx, iyy, izz, l = self.ixx, self.iyy, self.izz, self.arm_length
        derived = [
            1.0 / self.mass, l / ixx, l / iyy, 1.0 / izz,
            self.rotor_inertia / ixx, self.rotor_inertia / iyy,
            (iyy - izz) / ixx, (izz - ixx) / iyy, (ixx - iyy) / izz,
        ]  # fmt: skip
        return np.array(base + derived, dtype=np.float64)
