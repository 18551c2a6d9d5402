"""PID with Simulink PID-block semantics: parallel form, discrete at the control sample time.

``u = Kp e + I + D``, ``I = Ki * integral(e)``, ``D = Kd N s / (s + N)`` applied to the error
(default, Simulink's behaviour) or to minus the measurement. Discretised by forward Euler,
Simulink's default for both the integrator and the derivative filter. Optional output
limits with clamping anti-windup (off by default: the paper has none).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from quadafc._jit import kernel
from quadafc.errors import ConfigError, require_choice, require_number

__all__ = ["PIDGains", "pid_eval"]

# Parameter slots of one loop.
P_KP, P_KI, P_KD, P_N, P_DMEAS, P_UMIN, P_UMAX, P_AW = range(8)
P_PER_LOOP = 8


@dataclass(frozen=True)
class PIDGains:
    """Gains of one PID loop: ``u = kp e + ki integral(e) + kd de/dt`` (filtered)."""

    kp: float = 0.0
    ki: float = 0.0
    kd: float = 0.0

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd"):
            object.__setattr__(
                self, name, require_number(f"gains.{name}", getattr(self, name), nonneg=True)
            )

    @classmethod
    def from_dict(cls, data: Any, field: str, defaults: PIDGains | None = None) -> PIDGains:
        """Gains from a table of some of kp, ki, kd; the missing ones are ``defaults``' (0
        when None), so ``{"kp": 10}`` changes only Kp."""
        if not isinstance(data, dict):
            raise ConfigError(field, data, "a table with kp, ki, kd")
        for k in data:
            if k not in ("kp", "ki", "kd"):
                raise ConfigError(f"{field}.{k}", data[k], "one of kp, ki, kd")
        base = {} if defaults is None else defaults.to_dict()
        try:
            return cls(**{**base, **data})
        except ConfigError as e:
            raise ConfigError(f"{field}.{e.field.split('.')[-1]}", e.value, e.allowed) from None

    def to_dict(self) -> dict[str, float]:
        return {"kp": self.kp, "ki": self.ki, "kd": self.kd}

    def __repr__(self) -> str:
        return f"PIDGains(kp={self.kp:g}, ki={self.ki:g}, kd={self.kd:g})"


def pack_loop(
    gains: PIDGains,
    n: float,
    derivative: str,
    limits: tuple[float, float],
    anti_windup: bool,
) -> list[float]:
    """Parameter slots of one loop in the engine layout."""
    row = [0.0] * P_PER_LOOP
    row[P_KP], row[P_KI], row[P_KD], row[P_N] = gains.kp, gains.ki, gains.kd, n
    row[P_DMEAS] = 1.0 if derivative == "measurement" else 0.0
    row[P_UMIN], row[P_UMAX] = limits
    row[P_AW] = 1.0 if anti_windup else 0.0
    return row


def check_filter(n: float, ts: float, field: str = "pid.filter_coefficient") -> None:
    """Forward-Euler derivative filter is stable only for N Ts < 2 (pole at 1 - N Ts)."""
    if not n * ts < 2.0:
        raise ConfigError(
            field, n, f"N * control_dt < 2 for the forward-Euler filter (N < {2 / ts:g})"
        )


def check_derivative(value: str) -> str:
    return require_choice("pid.derivative", value, ("error", "measurement"))


@kernel
def pid_eval(p, base, x, xo, e, y, kp, ki, kd, r, ro):
    """Output of one PID loop with gains ``kp, ki, kd`` and the rates of its two states.

    ``p[base:base+P_PER_LOOP]`` holds the loop's filter, derivative mode and limits;
    ``x[xo]`` is the integrator output I, ``x[xo+1]`` the derivative filter state f with
    D = N (Kd s - f), f' = D, where s is the error ``e`` or minus the measurement ``y``.
    The rates go to ``r[ro]`` and ``r[ro+1]``; the caller advances the states: forward
    Euler ``x += Ts * rates`` (discrete) or an ODE solver. Gains come in as arguments so a
    scheduler (ST-FPID) can change them every sample.
    """
    sig = e
    if p[base + P_DMEAS] != 0.0:
        sig = -y
    d = p[base + P_N] * (kd * sig - x[xo + 1])
    u = kp * e + x[xo] + d
    usat = min(max(u, p[base + P_UMIN]), p[base + P_UMAX])
    ri = ki * e
    # Clamping (Simulink): stop integrating while saturated and the error pushes further out.
    if p[base + P_AW] != 0.0 and usat != u and ri * (u - usat) > 0.0:
        ri = 0.0
    r[ro] = ri
    r[ro + 1] = d
    return usat
