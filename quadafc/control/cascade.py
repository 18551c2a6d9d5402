"""The paper's cascaded PID (section III.A, Fig. 5, Table 4).

Outer loop: x and y PIDs give U_x, U_y; eqs. (26)-(27) turn them into roll and pitch
set-points, clipped to the attitude limit (Table 3: +-20 deg). Inner loops: z gives u_z and
U1 = m (g + u_z) / (cos phi cos theta); phi, theta and psi give U2, U3, U4.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any

import numba as nb
import numpy as np

from quadafc._jit import JIT
from quadafc._layout import (
    C_ATT,
    C_GRAV,
    C_MASS,
    LOOPS,
    N_CPARAM,
    N_CSTATE,
    P_PER_LOOP,
    PHI,
    PSI,
    THETA,
    X,
    Y,
    Z,
)
from quadafc._math import sincos
from quadafc.control.base import Observation
from quadafc.control.pid import PIDGains, _pid_eval, check_derivative, check_filter, pack_loop
from quadafc.errors import ConfigError, require_number
from quadafc.model.params import VehicleParams

__all__ = ["TABLE4_GAINS", "CascadePID", "CascadePIDConfig"]

#: Paper Table 4, gains tuned heuristically by the authors.
TABLE4_GAINS: dict[str, PIDGains] = {
    "x": PIDGains(5.0, 0.0, 1.0),
    "y": PIDGains(5.0, 0.0, 1.0),
    "z": PIDGains(10.0, 4.0, 5.0),
    "phi": PIDGains(0.5, 0.0, 0.5),
    "theta": PIDGains(0.5, 0.0, 0.5),
    "psi": PIDGains(0.1, 0.0, 0.1),
}

_INF = float("inf")


@dataclass(frozen=True)
class CascadePIDConfig:
    """Configuration of the cascaded PID.

    Parameters
    ----------
    gains : dict of loop name -> PIDGains
        Loops x, y, z, phi, theta, psi; Table 4 by default.
    filter_coefficient : float
        Derivative filter coefficient N, 1/s (Simulink default 100).
    derivative : {"error", "measurement"}
        What the D term differentiates. "error" is Simulink's PID block and the only choice
        with which the Table 4 gains give a stable x/y cascade (docs/paper-notes.md).
    anti_windup : bool
        Clamping anti-windup on loops with finite ``output_limits``.
    output_limits : dict of loop name -> (low, high)
        PID output saturation; unlimited by default.
    attitude_limit_deg : float
        Clip of phi_d, theta_d and psi_d, deg (Table 3: 20).
    model_mass, model_gravity : float or None
        The controller's belief of m [kg] and g [m/s^2] in U1 and eqs. (26)-(27); the
        vehicle's values when None.
    """

    gains: dict[str, PIDGains] = field(default_factory=lambda: dict(TABLE4_GAINS))
    filter_coefficient: float = 100.0
    derivative: str = "error"
    anti_windup: bool = False
    output_limits: dict[str, tuple[float, float]] = field(default_factory=dict)
    attitude_limit_deg: float = 20.0
    model_mass: float | None = None
    model_gravity: float | None = None

    def __post_init__(self) -> None:
        gains = dict(TABLE4_GAINS)
        for name, g in self.gains.items():
            if name not in LOOPS:
                raise ConfigError(f"pid.gains.{name}", g, "a loop name: " + ", ".join(LOOPS))
            if not isinstance(g, PIDGains):
                g = PIDGains.from_dict(g, f"pid.gains.{name}")
            gains[name] = g
        object.__setattr__(self, "gains", gains)
        n = require_number("pid.filter_coefficient", self.filter_coefficient, positive=True)
        object.__setattr__(self, "filter_coefficient", n)
        check_derivative(self.derivative)
        if not isinstance(self.anti_windup, bool):
            raise ConfigError("pid.anti_windup", self.anti_windup, "true or false")
        limits = {}
        for name, lim in self.output_limits.items():
            if name not in LOOPS:
                raise ConfigError(
                    f"pid.output_limits.{name}", lim, "a loop name: " + ", ".join(LOOPS)
                )
            if not isinstance(lim, (list, tuple)) or len(lim) != 2:
                raise ConfigError(f"pid.output_limits.{name}", lim, "[low, high]")
            lo = require_number(f"pid.output_limits.{name}", lim[0], finite=False)
            hi = require_number(f"pid.output_limits.{name}", lim[1], finite=False)
            if not lo < hi:
                raise ConfigError(f"pid.output_limits.{name}", lim, "low < high")
            limits[name] = (lo, hi)
        object.__setattr__(self, "output_limits", limits)
        lim = require_number("pid.attitude_limit_deg", self.attitude_limit_deg, positive=True)
        if lim > 90:
            raise ConfigError("pid.attitude_limit_deg", lim, "a number in (0, 90]")
        object.__setattr__(self, "attitude_limit_deg", lim)
        for name in ("model_mass", "model_gravity"):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, require_number(f"pid.{name}", v, positive=True))

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> CascadePIDConfig:
        """Build from a TOML ``[pid]`` table; unknown keys raise ConfigError."""
        if not isinstance(data, dict):
            raise ConfigError("pid", data, "a table")
        names = [f.name for f in fields(cls)]
        for key in data:
            if key not in names:
                raise ConfigError(f"pid.{key}", data[key], "one of " + ", ".join(names))
        data = dict(data)
        if "gains" in data:
            g = data["gains"]
            if not isinstance(g, dict):
                raise ConfigError("pid.gains", g, "a table of loops")
            data["gains"] = {k: PIDGains.from_dict(v, f"pid.gains.{k}") for k, v in g.items()}
        return cls(**data)

    def with_gains(self, **gains: PIDGains) -> CascadePIDConfig:
        """Copy with some loops' gains replaced."""
        import dataclasses

        return dataclasses.replace(self, gains={**self.gains, **gains})

    def pack(self, vehicle: VehicleParams, control_dt: float) -> np.ndarray:
        """Engine parameter vector, shape (N_CPARAM,)."""
        check_filter(self.filter_coefficient, control_dt)
        row: list[float] = []
        for name in LOOPS:
            limits = self.output_limits.get(name, (-_INF, _INF))
            row += pack_loop(
                self.gains[name], self.filter_coefficient, self.derivative, limits, self.anti_windup
            )
        out = np.zeros(N_CPARAM)
        out[: len(row)] = row
        out[C_MASS] = self.model_mass if self.model_mass is not None else vehicle.mass
        out[C_GRAV] = self.model_gravity if self.model_gravity is not None else vehicle.gravity
        out[C_ATT] = math.radians(self.attitude_limit_deg)
        return out

    def __repr__(self) -> str:
        g = ", ".join(f"{k}=({v.kp:g}, {v.ki:g}, {v.kd:g})" for k, v in self.gains.items())
        return (
            f"CascadePIDConfig({g}; N={self.filter_coefficient:g}, derivative={self.derivative!r},"
            f" attitude_limit={self.attitude_limit_deg:g} deg)"
        )


@nb.njit(**JIT)
def _cascade_eval(cp, cs, s, ref, u, rates):
    """Cascaded PID: writes U1..U4 into ``u`` (4,) and the controller-state rates (12,).

    ``s`` is the state (12,), ``ref`` the set-point (x, y, z, psi), ``cs`` the controller
    state (12,): integrator and derivative-filter state of loops x, y, z, phi, theta, psi.
    """
    ux = _pid_eval(cp, 0 * P_PER_LOOP, cs, 0, ref[0] - s[X], s[X], rates)
    uy = _pid_eval(cp, 1 * P_PER_LOOP, cs, 1, ref[1] - s[Y], s[Y], rates)
    uz = _pid_eval(cp, 2 * P_PER_LOOP, cs, 2, ref[2] - s[Z], s[Z], rates)
    m = cp[C_MASS]
    lim = cp[C_ATT]
    phi = s[PHI]
    theta = s[THETA]
    psi = s[PSI]
    cphi = sincos(phi)[1]
    cth = sincos(theta)[1]
    u1 = m * (cp[C_GRAV] + uz) / (cphi * cth)
    spsi, cpsi = sincos(psi)
    k = m / u1
    phi_d = min(max(k * (ux * spsi - uy * cpsi), -lim), lim)  # eq. (26)
    theta_d = min(max(k * (ux * cpsi + uy * spsi), -lim), lim)  # eq. (27)
    psi_d = min(max(ref[3], -lim), lim)
    u[0] = u1
    u[1] = _pid_eval(cp, 3 * P_PER_LOOP, cs, 3, phi_d - phi, phi, rates)
    u[2] = _pid_eval(cp, 4 * P_PER_LOOP, cs, 4, theta_d - theta, theta, rates)
    u[3] = _pid_eval(cp, 5 * P_PER_LOOP, cs, 5, psi_d - psi, psi, rates)


@nb.njit(**JIT)
def _cascade_step_batch(cp, cs, states, refs, ts, u):
    """Discrete update for a batch: ``u`` (B, 4) from the state, then ``cs += ts * rates``."""
    rates = np.empty(N_CSTATE)
    for b in range(states.shape[0]):
        _cascade_eval(cp[b], cs[b], states[b], refs[b], u[b], rates)
        for i in range(N_CSTATE):
            cs[b, i] += ts * rates[i]


class CascadePID:
    """The cascaded PID as a batched explicit-state :class:`~quadafc.control.Controller`.

    The compiled engine runs the same kernel (``_cascade_eval``) inside its loop; this class
    exposes it step by step, for tests and as a model of the interface.

    Parameters
    ----------
    config : CascadePIDConfig
    vehicle : VehicleParams
        Supplies the model mass and gravity when the config leaves them unset.
    control_dt : float
        Control sample time, s.
    """

    def __init__(
        self,
        config: CascadePIDConfig | None = None,
        vehicle: VehicleParams | None = None,
        control_dt: float = 1e-3,
    ) -> None:
        self.config = config or CascadePIDConfig()
        self.vehicle = vehicle or VehicleParams()
        self.control_dt = require_number("control_dt", control_dt, positive=True)
        self._cp = self.config.pack(self.vehicle, self.control_dt)

    def init(self, batch: int) -> np.ndarray:
        return np.zeros((batch, N_CSTATE))

    def step(self, state: np.ndarray, obs: Observation) -> tuple[np.ndarray, np.ndarray]:
        batch = obs.state.shape[0]
        cp = np.ascontiguousarray(np.broadcast_to(self._cp, (batch, N_CPARAM)))
        new = np.array(state, dtype=np.float64, copy=True)
        u = np.empty((batch, 4))
        _cascade_step_batch(
            cp,
            new,
            np.ascontiguousarray(obs.state, dtype=np.float64),
            np.ascontiguousarray(obs.reference, dtype=np.float64),
            obs.dt,
            u,
        )
        return u, new

    def components(self, state: np.ndarray) -> dict[str, np.ndarray]:
        """Integrator outputs I and derivative-filter states per loop, shape (B,) each."""
        out = {}
        for i, name in enumerate(LOOPS):
            out[f"{name}.I"] = state[:, 2 * i]
            out[f"{name}.filter"] = state[:, 2 * i + 1]
        return out

    def __repr__(self) -> str:
        return f"CascadePID({self.config!r}, control_dt={self.control_dt:g})"
