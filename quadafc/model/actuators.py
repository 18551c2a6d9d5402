"""Rotors: speed limits, motor lag, rate limit, weak motors and a thrust-coefficient error.

The paper applies U1..U4 exactly as commanded (``model = "ideal"``, the default): a
negative omega^2 from the inverse of eq. (21) is reported as a zero rotor speed, yet the
plant still receives the command, so forces and reported speeds can disagree.

``model = "rotors"`` puts four motors between the controller and the plant:

1. Mixer. The command U1..U4 becomes commanded rotor speeds through the inverse of
   eq. (21) with the vehicle's K_F and K_M (the controller's model of the rotors); each is
   clipped to [omega_min, omega_max]. ``omega_max`` defaults to the speed at which four
   rotors give ``thrust_to_weight`` times the weight, sqrt(TW m g / (4 K_F)). A rotor at a
   limit counts one saturated sample per control sample, per rotor.
2. Motor. Each speed follows its command through a first-order lag,
   tau d(omega)/dt = omega_cmd - omega, discretised exactly for the plant step
   (omega <- omega_cmd + (omega - omega_cmd) exp(-dt / tau)); ``tau = 0`` follows at once.
   An optional rate limit bounds |d omega/dt|. The motor is advanced before it is applied,
   so over the plant step [t, t + dt) the plant sees the speed the lag reaches at t + dt.
3. Forces. The plant receives U1..U4 recomputed by eq. (21) from the actual speeds, with
   rotor i's thrust and drag torque scaled by ``efficiency[i]`` (a weak motor: 0.8) and
   every thrust by ``thrust_coeff_ratio`` (the vehicle's true K_F over the mixer's), so the
   reported ``omega1..4`` always produce the forces applied. The gyroscopic term uses the
   actual speeds.

The rotors start at ``initial_omega`` (default: the hover speed, as the paper's runs start
at rest in the air).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from quadafc._jit import kernel
from quadafc._layout import V_KF, V_KM
from quadafc._math import sqrt
from quadafc.errors import ConfigError, require_choice, require_number
from quadafc.io import from_table
from quadafc.model.params import VehicleParams

__all__ = ["ActuatorConfig", "hover_speed"]

MODELS = ("ideal", "rotors")

# Parameter slots (AP)
AP_WMIN, AP_WMAX, AP_DECAY, AP_RATE, AP_EFF, AP_KFR = 0, 1, 2, 3, 4, 8
N_AP = 9
# State slots (AS): commanded and actual speeds, the mixer's U of the commanded (clipped)
# speeds, saturation counters, the controller's raw command
AS_CMD, AS_W, AS_UMIX, AS_SAT, AS_UCMD = 0, 4, 8, 12, 16
N_AS = 20
#: Recorded columns of the rotors model, in this order.
AUX_NAMES = ("omega_cmd1", "omega_cmd2", "omega_cmd3", "omega_cmd4")


def hover_speed(vehicle: VehicleParams) -> float:
    """Rotor speed at which four rotors carry the weight, sqrt(m g / (4 K_F)), rad/s."""
    return math.sqrt(vehicle.mass * vehicle.gravity / (4.0 * vehicle.thrust_coeff))


@dataclass(frozen=True)
class ActuatorConfig:
    """The actuators between command and plant (the TOML ``[actuators]`` table).

    Parameters
    ----------
    model : {"ideal", "rotors"}
        ``"ideal"``: the paper, U applied as commanded (the other keys must keep their
        defaults). ``"rotors"``: mixer, speed limits, motor lag and forces from the actual
        speeds (module docstring).
    thrust_to_weight : float
        Sets ``omega_max`` when that is not given: four rotors at omega_max give this
        multiple of the weight (> 1; default 2.0, a typical small quadrotor).
    omega_max : float or None, rad/s
        Upper speed limit; must exceed the hover speed.
    omega_min : float, rad/s
        Lower speed limit (idle), >= 0.
    tau : float, s
        First-order motor time constant (0: none; small quadrotors: 0.02-0.07 s).
    rate_limit : float or None, rad/s^2
        Bound on |d omega/dt| (None: none).
    efficiency : 4 floats
        Per-rotor factor on thrust and drag torque (a weak motor: 0.8), in (0, 1.5].
    thrust_coeff_ratio : float
        The vehicle's true K_F over the K_F the mixer assumes (1: no mismatch).
    initial_omega : float or None, rad/s
        Rotor speed at t = 0 (None: the hover speed).
    """

    model: str = "ideal"
    thrust_to_weight: float = 2.0
    omega_max: float | None = None
    omega_min: float = 0.0
    tau: float = 0.0
    rate_limit: float | None = None
    efficiency: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0)
    thrust_coeff_ratio: float = 1.0
    initial_omega: float | None = None

    def __post_init__(self) -> None:
        require_choice("actuators.model", self.model, MODELS)
        tw = require_number("actuators.thrust_to_weight", self.thrust_to_weight, positive=True)
        if tw <= 1.0:
            raise ConfigError("actuators.thrust_to_weight", tw, "a number > 1 (able to hover)")
        object.__setattr__(self, "thrust_to_weight", tw)
        for name in ("omega_min", "tau"):
            v = require_number(f"actuators.{name}", getattr(self, name), nonneg=True)
            object.__setattr__(self, name, v)
        for name in ("omega_max", "rate_limit", "initial_omega"):
            v = getattr(self, name)
            if v is not None:
                pos = name != "initial_omega"
                v = require_number(f"actuators.{name}", v, positive=pos, nonneg=not pos)
                object.__setattr__(self, name, v)
        eff = self.efficiency
        if not isinstance(eff, (list, tuple)) or len(eff) != 4:
            raise ConfigError("actuators.efficiency", eff, "4 numbers in (0, 1.5], one per rotor")
        eff = tuple(require_number(f"actuators.efficiency[{i}]", v, positive=True)
                    for i, v in enumerate(eff))  # fmt: skip
        for i, v in enumerate(eff):
            if v > 1.5:
                raise ConfigError(f"actuators.efficiency[{i}]", v, "a number in (0, 1.5]")
        object.__setattr__(self, "efficiency", eff)
        r = require_number("actuators.thrust_coeff_ratio", self.thrust_coeff_ratio, positive=True)
        object.__setattr__(self, "thrust_coeff_ratio", r)
        if self.omega_max is not None and self.omega_min >= self.omega_max:
            raise ConfigError("actuators.omega_min", self.omega_min,
                              f"a speed below omega_max ({self.omega_max:g} rad/s)")  # fmt: skip
        if self.model == "ideal":
            for f in dataclasses.fields(self):
                if f.name != "model" and getattr(self, f.name) != f.default:
                    raise ConfigError(
                        f"actuators.{f.name}", getattr(self, f.name),
                        f"its default ({f.default!r}) with model = 'ideal' (set "
                        "actuators.model = 'rotors' to use it)",
                    )  # fmt: skip

    @property
    def enabled(self) -> bool:
        return self.model != "ideal"

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ActuatorConfig:
        return from_table(cls, data, "actuators")

    def speed_limits(self, vehicle: VehicleParams) -> tuple[float, float]:
        """(omega_min, omega_max) in rad/s for ``vehicle``."""
        hover = hover_speed(vehicle)
        wmax = self.omega_max if self.omega_max is not None else hover * math.sqrt(
            self.thrust_to_weight)  # fmt: skip
        return self.omega_min, wmax

    def check(self, vehicle: VehicleParams) -> None:
        """Refuse limits the vehicle cannot hover within."""
        if not self.enabled:
            return
        lo, hi = self.speed_limits(vehicle)
        hover = hover_speed(vehicle)
        eff = min(self.efficiency) * self.thrust_coeff_ratio
        need = hover / math.sqrt(eff)
        if hi <= need:
            key = "actuators.omega_max" if self.omega_max is not None else (
                "actuators.thrust_to_weight")  # fmt: skip
            val = self.omega_max if self.omega_max is not None else self.thrust_to_weight
            raise ConfigError(key, val, f"a limit above the hover speed ({need:.4g} rad/s for "
                              "this vehicle, efficiency and thrust_coeff_ratio)")  # fmt: skip
        if lo >= hover:
            raise ConfigError("actuators.omega_min", lo,
                              f"a speed below the hover speed ({hover:.4g} rad/s)")  # fmt: skip
        w0 = self.initial_omega
        if w0 is not None and not lo <= w0 <= hi:
            raise ConfigError("actuators.initial_omega", w0,
                              f"a speed within [{lo:.4g}, {hi:.4g}] rad/s")  # fmt: skip

    def pack(self, vehicle: VehicleParams, dt: float) -> np.ndarray:
        """Parameter slots (AP) for plant step ``dt``."""
        lo, hi = self.speed_limits(vehicle)
        out = np.zeros(N_AP)
        out[AP_WMIN], out[AP_WMAX] = lo, hi
        out[AP_DECAY] = math.exp(-dt / self.tau) if self.tau > 0 else 0.0
        out[AP_RATE] = self.rate_limit * dt if self.rate_limit is not None else np.inf
        out[AP_EFF : AP_EFF + 4] = self.efficiency
        out[AP_KFR] = self.thrust_coeff_ratio
        return out

    def init_state(self, vehicle: VehicleParams) -> np.ndarray:
        """State slots (AS): commanded and actual speeds at t = 0, saturation counters."""
        w0 = self.initial_omega if self.initial_omega is not None else hover_speed(vehicle)
        out = np.zeros(N_AS)
        out[AS_CMD : AS_CMD + 4] = w0
        out[AS_W : AS_W + 4] = w0
        # the command the rotors were holding before t = 0 (eq. 21 of four equal speeds),
        # so AFC's T' from the mixer or the command starts where the plant is
        out[AS_UMIX] = out[AS_UCMD] = 4.0 * vehicle.thrust_coeff * w0 * w0
        return out


@kernel
def rotor_command(ap, as_, u_cmd, vp, aux):
    """Mixer: commanded speeds from U1..U4 (inverse of eq. 21 with the vehicle's K_F, K_M),
    clipped to the limits; counts saturated rotors (returned, and per rotor in ``as_``).
    Keeps, for AFC's T', the command and the U1..U4 the clipped speeds stand for (eq. 21
    with the mixer's model: what the flight controller knows it asked of the rotors). The
    commanded speeds are the model's recorded columns (``aux``: its own block)."""
    kf = vp[V_KF]
    s = u_cmd[0] / kf
    a = u_cmd[3] / vp[V_KM]
    lo = 0.5 * (s - a)
    hi = 0.5 * (s + a)
    w2a = 0.5 * (lo - u_cmd[2] / kf)
    w2b = 0.5 * (lo + u_cmd[2] / kf)
    w2c = 0.5 * (hi + u_cmd[1] / kf)
    w2d = 0.5 * (hi - u_cmd[1] / kf)
    wmin = ap[AP_WMIN]
    wmax = ap[AP_WMAX]
    n = 0
    for i in range(4):
        w2 = w2a if i == 0 else w2b if i == 1 else w2c if i == 2 else w2d
        w = sqrt(max(w2, 0.0))  # (vectorisable sqrt)
        if w2 < wmin * wmin or w > wmax:  # (a negative square counts at omega_min = 0 too)
            n += 1
            as_[AS_SAT + i] += 1.0
        w = min(max(w, wmin), wmax)
        as_[AS_CMD + i] = w
        aux[i] = w
        as_[AS_UCMD + i] = u_cmd[i]
    c0 = as_[AS_CMD] * as_[AS_CMD]
    c1 = as_[AS_CMD + 1] * as_[AS_CMD + 1]
    c2 = as_[AS_CMD + 2] * as_[AS_CMD + 2]
    c3 = as_[AS_CMD + 3] * as_[AS_CMD + 3]
    as_[AS_UMIX] = kf * (c0 + c1 + c2 + c3)
    as_[AS_UMIX + 1] = kf * (c2 - c3)
    as_[AS_UMIX + 2] = kf * (c1 - c0)
    as_[AS_UMIX + 3] = vp[V_KM] * (c2 + c3 - c0 - c1)
    return n


@kernel
def rotor_advance(ap, as_, u, w2, vp):
    """One plant step of the four motors, then U1..U4 from the actual speeds into ``u`` and
    their squares into ``w2``; returns omega_r (eq. 16) of the actual speeds."""
    decay = ap[AP_DECAY]
    dmax = ap[AP_RATE]
    for i in range(4):
        w = as_[AS_W + i]
        c = as_[AS_CMD + i]
        step = (c - w) * (1.0 - decay)
        step = min(max(step, -dmax), dmax)
        w = min(max(w + step, ap[AP_WMIN]), ap[AP_WMAX])
        as_[AS_W + i] = w
        w2[i] = w * w
    kf = vp[V_KF] * ap[AP_KFR]
    km = vp[V_KM]
    t0 = ap[AP_EFF] * w2[0]
    t1 = ap[AP_EFF + 1] * w2[1]
    t2 = ap[AP_EFF + 2] * w2[2]
    t3 = ap[AP_EFF + 3] * w2[3]
    u[0] = kf * (t0 + t1 + t2 + t3)
    u[1] = kf * (t2 - t3)
    u[2] = kf * (t1 - t0)
    u[3] = km * (t2 + t3 - t0 - t1)
    return as_[AS_W] + as_[AS_W + 1] - as_[AS_W + 2] - as_[AS_W + 3]


def initial_forces(ap: np.ndarray, as_: np.ndarray, vp: np.ndarray) -> tuple[np.ndarray, ...]:
    """U1..U4, the squared speeds and omega_r of each lane's rotors at their initial speeds
    (``ap``, ``as_``, ``vp`` with a leading batch axis): what :func:`rotor_advance` gives
    for motors at rest at their command."""
    w = as_[:, AS_W : AS_W + 4]
    w2 = w * w
    t = ap[:, AP_EFF : AP_EFF + 4] * w2
    kf = vp[:, V_KF] * ap[:, AP_KFR]
    u = np.column_stack([kf * t.sum(axis=1), kf * (t[:, 2] - t[:, 3]), kf * (t[:, 1] - t[:, 0]),
                         vp[:, V_KM] * (t[:, 2] + t[:, 3] - t[:, 0] - t[:, 1])])  # fmt: skip
    wr = w[:, 0] + w[:, 1] - w[:, 2] - w[:, 3]
    return u, w2, wr
