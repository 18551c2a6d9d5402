"""Disturbance sources with Simulink block semantics, applied to any of the six channels.

Channels ``x, y, z`` are the force disturbances d1, d2, d3 of eqs. (10)-(12), entered as
accelerations [m/s^2]; ``phi, theta, psi`` are the moment disturbances M_dp, M_dq, M_dr of
eqs. (18)-(20), entered as angular accelerations [rad/s^2] -- both exactly as printed.
A scenario's disturbance is the sum of its components.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from quadafc._jit import kernel
from quadafc._layout import (
    CHANNELS,
    D_AMP,
    D_BIAS,
    D_CHANNEL,
    D_KIND,
    D_OMEGA,
    D_PERIOD,
    D_PHASE,
    D_START,
    D_WIDTH,
    KIND_PULSE,
    KIND_SINE,
    KIND_STEP,
    N_DIST_FIELDS,
)
from quadafc.errors import (
    ConfigError,
    from_kind_table,
    renamed,
    require_choice,
    require_number,
)

__all__ = ["Disturbance", "Pulse", "Sine", "Step", "disturbance_from_dict", "evaluate"]

_EDGE = 1e-9  # relative tolerance on pulse edges so t = k*dt lands on the intended side


def _channels(field: str, value: Any) -> tuple[str, ...]:
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, (list, tuple)) or not value:
        raise ConfigError(field, value, "a non-empty list of channels from " + ", ".join(CHANNELS))
    for c in value:
        require_choice(field, c, CHANNELS)
    if len(set(value)) != len(value):
        raise ConfigError(field, value, "each channel at most once")
    return tuple(value)


@dataclass(frozen=True)
class Sine:
    """Simulink Sine Wave: ``amplitude * sin(omega t + phase) + bias``.

    Parameters
    ----------
    amplitude : float
        m/s^2 on force channels, rad/s^2 on moment channels.
    frequency : float
        In ``unit``: ``"Hz"`` (omega = 2 pi f) or ``"rad/s"`` (Simulink's field).
    phase : float
        rad.
    bias : float
        Same unit as ``amplitude``.
    channels : sequence of str
        Any of x, y, z, phi, theta, psi.
    """

    amplitude: float = 1.0
    frequency: float = 1.0
    unit: str = "Hz"
    phase: float = 0.0
    bias: float = 0.0
    channels: tuple[str, ...] = ("z",)
    kind: ClassVar[str] = "sine"

    def __post_init__(self) -> None:
        _set(self, "amplitude", require_number("disturbance.amplitude", self.amplitude))
        _set(
            self, "frequency", require_number("disturbance.frequency", self.frequency, nonneg=True)
        )
        require_choice("disturbance.unit", self.unit, ("Hz", "rad/s"))
        _set(self, "phase", require_number("disturbance.phase", self.phase))
        _set(self, "bias", require_number("disturbance.bias", self.bias))
        _set(self, "channels", _channels("disturbance.channels", self.channels))

    @property
    def omega(self) -> float:
        """Angular frequency, rad/s."""
        return 2.0 * math.pi * self.frequency if self.unit == "Hz" else self.frequency

    def _row(self) -> list[float]:
        r = [0.0] * N_DIST_FIELDS
        r[D_KIND], r[D_AMP], r[D_OMEGA] = KIND_SINE, self.amplitude, self.omega
        r[D_PHASE], r[D_BIAS] = self.phase, self.bias
        return r


@renamed(delay="start_time")
@dataclass(frozen=True)
class Pulse:
    """Simulink Pulse Generator (time based).

    Output is ``amplitude`` on ``[start_time + k period, start_time + k period + width%
    period)`` for k = 0, 1, ... and 0 elsewhere, including before ``start_time``.

    Parameters
    ----------
    amplitude : float
    period : float, s
    width : float, percent of the period, in (0, 100]
    start_time : float, s (Simulink's "phase delay"; ``delay``, its old name, is accepted)
    channels : sequence of str
    """

    amplitude: float = 1.0
    period: float = 2.0
    width: float = 30.0
    start_time: float = 1.0
    channels: tuple[str, ...] = ("z",)
    kind: ClassVar[str] = "pulse"

    def __post_init__(self) -> None:
        _set(self, "amplitude", require_number("disturbance.amplitude", self.amplitude))
        _set(self, "period", require_number("disturbance.period", self.period, positive=True))
        w = require_number("disturbance.width", self.width, positive=True)
        if w > 100:
            raise ConfigError("disturbance.width", self.width, "a percentage in (0, 100]")
        _set(self, "width", w)
        st = require_number("disturbance.start_time", self.start_time, nonneg=True)
        _set(self, "start_time", st)
        _set(self, "channels", _channels("disturbance.channels", self.channels))

    def _row(self) -> list[float]:
        r = [0.0] * N_DIST_FIELDS
        r[D_KIND], r[D_AMP], r[D_PERIOD] = KIND_PULSE, self.amplitude, self.period
        r[D_WIDTH], r[D_START] = self.width / 100.0, self.start_time
        return r


@renamed(time="start_time")
@dataclass(frozen=True)
class Step:
    """Simulink Step: 0 before ``start_time``, ``amplitude`` from ``start_time`` on
    (``time``, its old name, is accepted)."""

    amplitude: float = 1.0
    start_time: float = 0.0
    channels: tuple[str, ...] = ("z",)
    kind: ClassVar[str] = "step"

    def __post_init__(self) -> None:
        _set(self, "amplitude", require_number("disturbance.amplitude", self.amplitude))
        st = require_number("disturbance.start_time", self.start_time, nonneg=True)
        _set(self, "start_time", st)
        _set(self, "channels", _channels("disturbance.channels", self.channels))

    def _row(self) -> list[float]:
        r = [0.0] * N_DIST_FIELDS
        r[D_KIND], r[D_AMP], r[D_START] = KIND_STEP, self.amplitude, self.start_time
        return r


Disturbance = Sine | Pulse | Step
_KINDS: dict[str, type] = {"sine": Sine, "pulse": Pulse, "step": Step}


def _set(obj: object, name: str, value: Any) -> None:
    object.__setattr__(obj, name, value)


def disturbance_from_dict(data: dict[str, Any], field: str = "disturbance") -> Disturbance:
    """Build one component from a TOML table with a ``kind`` key."""
    cls, data = from_kind_table(data, field, _KINDS)
    if "channels" in data and isinstance(data["channels"], list):
        data["channels"] = tuple(data["channels"])
    return cls(**data)


def pack(components: Sequence[Disturbance]) -> np.ndarray:
    """Engine table, one row per component, shape (n, N_DIST_FIELDS)."""
    rows = []
    for c in components:
        r = c._row()
        # One row per component; the channel field is a bit mask, so a source acting on
        # several channels is evaluated once per time.
        r[D_CHANNEL] = float(sum(1 << CHANNELS.index(ch) for ch in c.channels))
        rows.append(r)
    return np.array(rows, dtype=np.float64).reshape(-1, N_DIST_FIELDS)


@kernel
def _disturbance_at(table, n, t, out):
    """Sum of the ``n`` first components of ``table`` at time ``t`` [s] into ``out`` (6,)."""
    for i in range(6):
        out[i] = 0.0
    for j in range(n):
        kind = int(table[j, D_KIND])
        v = 0.0
        if kind == KIND_SINE:
            v = (
                table[j, D_AMP] * math.sin(table[j, D_OMEGA] * t + table[j, D_PHASE])
                + table[j, D_BIAS]
            )
        elif kind == KIND_PULSE:
            tau = (t - table[j, D_START]) / table[j, D_PERIOD]
            k = math.floor(tau + _EDGE)
            if k >= 0.0 and tau - k < table[j, D_WIDTH] - _EDGE:
                v = table[j, D_AMP]
        elif kind == KIND_STEP:
            if t >= table[j, D_START] - _EDGE:
                v = table[j, D_AMP]
        mask = int(table[j, D_CHANNEL])
        for c in range(6):
            if mask & (1 << c):
                out[c] += v


@kernel(nrt=True)
def _evaluate_many(table, n, t, out):
    for k in range(t.shape[0]):
        _disturbance_at(table, n, t[k], out[k])


def evaluate(components: Sequence[Disturbance], t: np.ndarray) -> np.ndarray:
    """Disturbance at times ``t`` [s], shape (len(t), 6), channel order x, y, z, phi, theta, psi."""
    t = np.ascontiguousarray(np.atleast_1d(t), dtype=np.float64)
    table = pack(components)
    out = np.empty((t.shape[0], 6))
    _evaluate_many(table, table.shape[0], t, out)
    return out
