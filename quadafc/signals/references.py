"""Reference signals for x, y, z [m] and psi [rad].

Every reference packs into a list of segments ``(t0, duration, p0, p1, tau)``: from ``t0``
the reference moves from ``p0`` to ``p1`` along a minimum-jerk quintic over ``duration``
(duration 0 means a jump), or, when ``tau`` > 0, along the first-order approach
p1 + (p0 - p1) exp(-(t - t0) / tau). Before the first segment the reference is its ``p0``.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from quadafc._jit import kernel
from quadafc._layout import N_REF_FIELDS, R_DUR, R_P0, R_P1, R_T0, R_TAU
from quadafc.errors import ConfigError, from_kind_table, require_choice, require_number

__all__ = [
    "MinimumJerk",
    "PrefilteredStep",
    "Reference",
    "StepReference",
    "Waypoints",
    "evaluate",
    "evaluate_with_derivatives",
    "reference_from_dict",
]

_AXES = ("x", "y", "z", "psi")


@dataclass(frozen=True)
class StepReference:
    """Set-point step at ``time`` [s] from the initial pose to (x, y, z [m], psi [rad]).

    The paper's default scenario: x = y = z = 1 m, psi = 0, from t = 0.
    """

    x: float = 1.0
    y: float = 1.0
    z: float = 1.0
    psi: float = 0.0
    time: float = 0.0
    kind: ClassVar[str] = "step"

    def __post_init__(self) -> None:
        for a in (*_AXES, "time"):
            object.__setattr__(
                self, a, require_number(f"reference.{a}", getattr(self, a), nonneg=a == "time")
            )

    def segments(self, start: Sequence[float]) -> np.ndarray:
        target = [self.x, self.y, self.z, self.psi]
        rows = [_seg(0.0, 0.0, start, start)] if self.time > 0 else []
        rows.append(_seg(self.time, 0.0, target, target))
        return np.array(rows)


@dataclass(frozen=True)
class PrefilteredStep:
    """Set-point step at ``time`` [s] through a first-order prefilter 1 / (tau s + 1).

    From the initial pose p0 to p1 = (x, y, z [m], psi [rad]):
    r(t) = p1 + (p0 - p1) exp(-(t - time) / tau) for t >= time, p0 before; its velocity
    (p1 - p0) exp(-(t - time) / tau) / tau and acceleration -(p1 - p0) exp(...) / tau^2
    are exact. The paper does not describe its reference; a step shaped this way is the
    closest explanation found for its jerk figures (docs/paper-notes.md, "Body jerk").

    Parameters
    ----------
    x, y, z : float
        Target position, m.
    psi : float
        Target yaw, rad.
    time : float
        Step time, s (>= 0).
    tau : float
        Prefilter time constant, s (> 0; 0.4 s by default).
    """

    x: float = 1.0
    y: float = 1.0
    z: float = 1.0
    psi: float = 0.0
    time: float = 0.0
    tau: float = 0.4
    kind: ClassVar[str] = "prefiltered_step"

    def __post_init__(self) -> None:
        for a in (*_AXES, "time", "tau"):
            v = require_number(
                f"reference.{a}", getattr(self, a), nonneg=a == "time", positive=a == "tau"
            )
            object.__setattr__(self, a, v)

    def segments(self, start: Sequence[float]) -> np.ndarray:
        target = [self.x, self.y, self.z, self.psi]
        rows = [_seg(0.0, 0.0, start, start)] if self.time > 0 else []
        rows.append(_seg(self.time, 0.0, start, target, self.tau))
        return np.array(rows)


@dataclass(frozen=True)
class MinimumJerk:
    """Minimum-jerk quintic from the initial pose to (x, y, z, psi) over ``duration`` [s].

    s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 (Flash & Hogan 1985): zero velocity and
    acceleration at both ends, so the reference itself contributes a smooth, bounded jerk.
    """

    x: float = 1.0
    y: float = 1.0
    z: float = 1.0
    psi: float = 0.0
    duration: float = 5.0
    start_time: float = 0.0
    kind: ClassVar[str] = "min_jerk"

    def __post_init__(self) -> None:
        for a in _AXES:
            object.__setattr__(self, a, require_number(f"reference.{a}", getattr(self, a)))
        d = require_number("reference.duration", self.duration, positive=True)
        object.__setattr__(self, "duration", d)
        st = require_number("reference.start_time", self.start_time, nonneg=True)
        object.__setattr__(self, "start_time", st)

    def segments(self, start: Sequence[float]) -> np.ndarray:
        target = [self.x, self.y, self.z, self.psi]
        return np.array([_seg(self.start_time, self.duration, start, target)])


@dataclass(frozen=True)
class Waypoints:
    """Waypoints ``[(t, x, y, z, psi), ...]`` with times increasing.

    ``interpolation="hold"`` jumps to each waypoint at its time; ``"min_jerk"`` arrives at
    each waypoint at its time, leaving the previous one (the initial pose at t = 0 for the
    first) along a minimum-jerk quintic.
    """

    points: tuple[tuple[float, float, float, float, float], ...] = ((0.0, 1.0, 1.0, 1.0, 0.0),)
    interpolation: str = "hold"
    kind: ClassVar[str] = "waypoints"

    def __post_init__(self) -> None:
        require_choice("reference.interpolation", self.interpolation, ("hold", "min_jerk"))
        pts = self.points
        if not isinstance(pts, (list, tuple)) or len(pts) == 0:
            raise ConfigError("reference.points", pts, "a non-empty list of [t, x, y, z, psi]")
        clean = []
        for i, p in enumerate(pts):
            if not isinstance(p, (list, tuple)) or len(p) != 5:
                raise ConfigError(f"reference.points[{i}]", p, "a list [t, x, y, z, psi]")
            clean.append(tuple(require_number(f"reference.points[{i}]", v) for v in p))
        times = [p[0] for p in clean]
        if times[0] < 0 or any(b <= a for a, b in itertools.pairwise(times)):
            raise ConfigError("reference.points", times, "times >= 0 and strictly increasing")
        if self.interpolation == "min_jerk" and times[0] <= 0:
            raise ConfigError(
                "reference.points[0]", clean[0], "a first time > 0 with min_jerk interpolation"
            )
        object.__setattr__(self, "points", tuple(clean))

    def segments(self, start: Sequence[float]) -> np.ndarray:
        rows = []
        if self.interpolation == "hold":
            if self.points[0][0] > 0:
                rows.append(_seg(0.0, 0.0, start, start))
            for p in self.points:
                rows.append(_seg(p[0], 0.0, p[1:], p[1:]))
        else:
            t_prev, prev = 0.0, list(start)
            for p in self.points:
                rows.append(_seg(t_prev, p[0] - t_prev, prev, p[1:]))
                t_prev, prev = p[0], list(p[1:])
        return np.array(rows)


Reference = StepReference | PrefilteredStep | MinimumJerk | Waypoints
_KINDS: dict[str, type] = {
    "step": StepReference,
    "prefiltered_step": PrefilteredStep,
    "min_jerk": MinimumJerk,
    "waypoints": Waypoints,
}


def _seg(
    t0: float, dur: float, p0: Sequence[float], p1: Sequence[float], tau: float = 0.0
) -> list[float]:
    r = [0.0] * N_REF_FIELDS
    r[R_T0], r[R_DUR], r[R_TAU] = t0, dur, tau
    r[R_P0 : R_P0 + 4] = list(p0)
    r[R_P1 : R_P1 + 4] = list(p1)
    return r


def reference_from_dict(data: dict[str, Any]) -> Reference:
    """Build a reference from a TOML ``[reference]`` table with a ``kind`` key."""
    cls, data = from_kind_table(data, "reference", _KINDS, default="step")
    if "points" in data and isinstance(data["points"], list):
        data["points"] = tuple(tuple(p) if isinstance(p, list) else p for p in data["points"])
    return cls(**data)


@kernel
def _segment(segs, n, t):
    """Index of the segment in force at ``t`` [s] (the last that has started), -1 before
    the first."""
    j = -1
    for i in range(n):
        if segs[i, R_T0] <= t + 1e-12:
            j = i
    return j


@kernel
def _reference_at(segs, n, t, out):
    """Reference (x, y, z, psi) at time ``t`` [s] into ``out`` (4,)."""
    j = _segment(segs, n, t)
    if j < 0:
        for a in range(4):
            out[a] = segs[0, R_P0 + a]
        return
    tf = segs[j, R_TAU]
    if tf > 0.0:  # first-order approach; a separate path, so the others stay bit-identical
        decay = np.exp(-max(t - segs[j, R_T0], 0.0) / tf)
        for a in range(4):
            p1 = segs[j, R_P1 + a]
            out[a] = p1 + (segs[j, R_P0 + a] - p1) * decay
        return
    dur = segs[j, R_DUR]
    tau = 1.0
    if dur > 0.0:
        tau = min(max((t - segs[j, R_T0]) / dur, 0.0), 1.0)
    s = tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau))
    for a in range(4):
        p0 = segs[j, R_P0 + a]
        out[a] = p0 + (segs[j, R_P1 + a] - p0) * s


@kernel
def _reference_full(segs, n, t, out):
    """Reference at ``t`` with its derivatives into ``out`` (12,): x, y, z [m], psi [rad],
    then their first and second time derivatives (the layout of
    :mod:`quadafc.records`). Positions equal :func:`_reference_at` to the bit."""
    _reference_at(segs, n, t, out)
    for a in range(4, 12):
        out[a] = 0.0
    j = _segment(segs, n, t)
    if j < 0:
        return
    tf = segs[j, R_TAU]
    if tf > 0.0:
        dt = t - segs[j, R_T0]
        if dt < 0.0:  # within the 1e-12 s tolerance before the step: still at rest
            return
        decay = np.exp(-dt / tf)
        for a in range(4):
            delta = segs[j, R_P1 + a] - segs[j, R_P0 + a]
            out[4 + a] = delta * decay / tf
            out[8 + a] = -delta * decay / (tf * tf)
        return
    dur = segs[j, R_DUR]
    if dur <= 0.0:
        return
    tau = (t - segs[j, R_T0]) / dur
    if tau <= 0.0 or tau >= 1.0:
        return
    # s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5; d/dt = s'(tau) / dur, d2/dt2 = s''(tau) / dur^2
    ds = tau * tau * (30.0 + tau * (-60.0 + 30.0 * tau)) / dur
    dds = tau * (60.0 + tau * (-180.0 + 120.0 * tau)) / (dur * dur)
    for a in range(4):
        delta = segs[j, R_P1 + a] - segs[j, R_P0 + a]
        out[4 + a] = delta * ds
        out[8 + a] = delta * dds


@kernel(nrt=True)
def _evaluate_many(segs, n, t, out):
    for k in range(t.shape[0]):
        _reference_at(segs, n, t[k], out[k])


@kernel(nrt=True)
def _evaluate_full_many(segs, n, t, out):
    for k in range(t.shape[0]):
        _reference_full(segs, n, t[k], out[k])


def evaluate(ref: Reference, t: np.ndarray, start: Sequence[float] = (0, 0, 0, 0)) -> np.ndarray:
    """Reference at times ``t`` [s], shape (len(t), 4): x, y, z [m], psi [rad]."""
    t = np.ascontiguousarray(np.atleast_1d(t), dtype=np.float64)
    segs = np.ascontiguousarray(ref.segments(start), dtype=np.float64)
    out = np.empty((t.shape[0], 4))
    _evaluate_many(segs, segs.shape[0], t, out)
    return out


def evaluate_with_derivatives(
    ref: Reference, t: np.ndarray, start: Sequence[float] = (0, 0, 0, 0)
) -> np.ndarray:
    """Reference and its first two derivatives at times ``t``, shape (len(t), 12):
    positions (x, y, z [m], psi [rad]), velocities, accelerations."""
    t = np.ascontiguousarray(np.atleast_1d(t), dtype=np.float64)
    segs = np.ascontiguousarray(ref.segments(start), dtype=np.float64)
    out = np.empty((t.shape[0], 12))
    _evaluate_full_many(segs, segs.shape[0], t, out)
    return out
