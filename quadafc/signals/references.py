"""Reference signals for x, y, z [m] and psi [rad].

Every reference packs into a list of segments (the record of :mod:`quadafc._layout`,
``R_*``). A basic segment ``(t0, duration, p0, p1, tau)`` moves from ``p0`` to ``p1`` along
a minimum-jerk quintic over ``duration`` from ``t0`` (duration 0 means a jump), or, when
``tau`` > 0, along the first-order approach p1 + (p0 - p1) exp(-(t - t0) / tau): the step,
prefiltered step, min_jerk and waypoints kinds. A polynomial segment (min_snap) holds per
axis a degree-7 polynomial in the normalised time; a harmonic segment (circle, lemniscate)
per axis a0 + a1 cos(th) + b1 sin(th) + a2 cos(2 th) + b2 sin(2 th) of a phase th(t) whose
rate is ramped in. Before the first segment the reference is its ``p0``.

Every kind has exact derivatives up to the jerk (:func:`evaluate_with_derivatives`); the
compiled loop reads them into the reference record (:mod:`quadafc.records`).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from quadafc._jit import kernel
from quadafc._layout import (
    N_REF_FIELDS,
    R_COEF,
    R_DUR,
    R_KIND,
    R_OMEGA,
    R_P0,
    R_P1,
    R_RAMP,
    R_T0,
    R_TAU,
    SEG_HARMONIC,
    SEG_POLY,
)
from quadafc.errors import (
    ConfigError,
    from_kind_table,
    renamed,
    require_choice,
    require_number,
)
from quadafc.vocabulary import TRACKED

__all__ = [
    "Circle",
    "Lemniscate",
    "MinimumJerk",
    "MinimumSnap",
    "PrefilteredStep",
    "RateLimitedStep",
    "Reference",
    "StepReference",
    "Waypoints",
    "evaluate",
    "evaluate_with_derivatives",
    "reference_from_dict",
]

_AXES = TRACKED


@renamed(time="start_time")
@dataclass(frozen=True)
class StepReference:
    """Set-point step at ``start_time`` [s] from the initial pose to (x, y, z [m], psi [rad])
    (``time``, its old name, is accepted).

    The paper's default scenario: x = y = z = 1 m, psi = 0, from t = 0.
    """

    x: float = 1.0
    y: float = 1.0
    z: float = 1.0
    psi: float = 0.0
    start_time: float = 0.0
    kind: ClassVar[str] = "step"

    def __post_init__(self) -> None:
        for a in (*_AXES, "start_time"):
            v = require_number(f"reference.{a}", getattr(self, a), nonneg=a == "start_time")
            object.__setattr__(self, a, v)

    def segments(self, start: Sequence[float]) -> np.ndarray:
        target = [self.x, self.y, self.z, self.psi]
        rows = [_seg(0.0, 0.0, start, start)] if self.start_time > 0 else []
        rows.append(_seg(self.start_time, 0.0, target, target))
        return np.array(rows)


@renamed(time="start_time")
@dataclass(frozen=True)
class PrefilteredStep:
    """Set-point step at ``start_time`` [s] through a first-order prefilter 1 / (tau s + 1).

    From the initial pose p0 to p1 = (x, y, z [m], psi [rad]), with t0 = ``start_time``:
    r(t) = p1 + (p0 - p1) exp(-(t - t0) / tau) for t >= t0, p0 before; its velocity
    (p1 - p0) exp(-(t - time) / tau) / tau and acceleration -(p1 - p0) exp(...) / tau^2
    are exact. The paper does not describe its reference; a step shaped this way is the
    closest explanation found for its jerk figures (docs/paper-notes.md, "Body jerk").

    Parameters
    ----------
    x, y, z : float
        Target position, m.
    psi : float
        Target yaw, rad.
    start_time : float
        Step time, s (>= 0; ``time``, its old name, is accepted).
    tau : float
        Prefilter time constant, s (> 0; 0.4 s by default).
    """

    x: float = 1.0
    y: float = 1.0
    z: float = 1.0
    psi: float = 0.0
    start_time: float = 0.0
    tau: float = 0.4
    kind: ClassVar[str] = "prefiltered_step"

    def __post_init__(self) -> None:
        for a in (*_AXES, "start_time", "tau"):
            v = require_number(
                f"reference.{a}", getattr(self, a), nonneg=a == "start_time", positive=a == "tau"
            )
            object.__setattr__(self, a, v)

    def segments(self, start: Sequence[float]) -> np.ndarray:
        target = [self.x, self.y, self.z, self.psi]
        rows = [_seg(0.0, 0.0, start, start)] if self.start_time > 0 else []
        rows.append(_seg(self.start_time, 0.0, start, target, self.tau))
        return np.array(rows)


@dataclass(frozen=True)
class RateLimitedStep:
    """Set-point step at ``start_time`` [s] through a rate limiter: each axis ramps from the
    initial pose at ``rate`` (m/s for x, y, z; rad/s for psi) until it reaches (x, y, z, psi),
    then holds, as a Simulink Rate Limiter block on a step would make it. The velocity is
    piecewise constant, so the acceleration is zero between the corners, where the ramp's
    acceleration is an impulse the exact derivatives leave out (the loop sees the corners
    through the position and velocity). One poly segment per interval between the axes'
    corners, linear in each axis.

    Parameters
    ----------
    x, y, z : float
        Target position, m.
    psi : float
        Target yaw, rad.
    start_time : float
        Step time, s (>= 0).
    rate : float
        Slew rate, m/s and rad/s (> 0; 1 by default).
    """

    x: float = 1.0
    y: float = 1.0
    z: float = 1.0
    psi: float = 0.0
    start_time: float = 0.0
    rate: float = 1.0
    kind: ClassVar[str] = "rate_limited_step"

    def __post_init__(self) -> None:
        for a in (*_AXES, "start_time", "rate"):
            v = require_number(
                f"reference.{a}", getattr(self, a), nonneg=a == "start_time", positive=a == "rate"
            )
            object.__setattr__(self, a, v)

    def segments(self, start: Sequence[float]) -> np.ndarray:
        p0 = np.array(start[:4], dtype=float)
        p1 = np.array([self.x, self.y, self.z, self.psi])
        ends = self.start_time + np.abs(p1 - p0) / self.rate
        corners = sorted({self.start_time, *(float(e) for e in ends)})

        def at(t: float) -> np.ndarray:
            frac = np.clip((t - self.start_time) / np.maximum(ends - self.start_time, 1e-300),
                           0.0, 1.0)  # fmt: skip
            return np.where(ends > self.start_time, p0 + (p1 - p0) * frac, p1)

        rows = []
        for ta, tb in itertools.pairwise(corners):
            a, b = at(ta), at(tb)
            r = _seg(ta, tb - ta, a, b)
            r[R_KIND] = SEG_POLY
            coef = np.zeros((4, 8))
            coef[:, 0], coef[:, 1] = a, b - a
            r[R_COEF : R_COEF + 32] = list(coef.ravel())
            rows.append(r)
        rows.append(_seg(corners[-1], 0.0, p1, p1))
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
        clean = _points(self.points, 1)
        times = [p[0] for p in clean]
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


def _point3(field: str, value: Any) -> tuple[float, float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise ConfigError(field, value, "a list [x, y, z] of 3 numbers, m")
    return tuple(require_number(field, v) for v in value)  # type: ignore[return-value]


def _rate_from(kind: str, speed: Any, period: Any, length: float) -> tuple[Any, Any, float]:
    """(speed, period, omega [rad/s]) of a closed path of ``length`` [m] travelled once per
    period: exactly one of ``speed`` (m/s, mean along the path) and ``period`` (s) given;
    neither means speed 1 m/s."""
    if speed is not None and period is not None:
        raise ConfigError("reference.period", period, f"absent when reference.speed is given "
                          f"({kind}: give speed or period, not both)")  # fmt: skip
    if period is not None:
        period = require_number("reference.period", period, positive=True)
        return None, period, 2.0 * math.pi / period
    speed = require_number("reference.speed", 1.0 if speed is None else speed, positive=True)
    return speed, None, 2.0 * math.pi * speed / length


def _check_path_common(obj: Any) -> None:
    """The keys circle and lemniscate share: center, start_time, ramp_time, psi, direction."""
    object.__setattr__(obj, "center", _point3("reference.center", obj.center))
    for name, kw in (("start_time", {"nonneg": True}), ("ramp_time", {"nonneg": True}),
                     ("psi", {})):  # fmt: skip
        object.__setattr__(obj, name, require_number(f"reference.{name}", getattr(obj, name), **kw))
    require_choice("reference.direction", obj.direction, ("ccw", "cw"))


def _harmonic_rows(
    t0: float, omega: float, ramp: float, coef: np.ndarray, psi: float
) -> np.ndarray:
    """A hold of the path's first point from t = 0 (when ``t0`` > 0) then the harmonic
    segment from ``t0``; ``coef`` (3, 5): a0, a1, b1, a2, b2 of x, y, z."""
    first = [*(c[0] + c[1] + c[3] for c in coef), psi]  # th = 0: a0 + a1 + a2
    h = _seg(t0, 0.0, first, first)
    h[R_KIND], h[R_OMEGA], h[R_RAMP] = SEG_HARMONIC, omega, ramp
    for a in range(3):
        h[R_COEF + 8 * a : R_COEF + 8 * a + 5] = list(coef[a])
    h[R_COEF + 24] = psi
    rows = [_seg(0.0, 0.0, first, first)] if t0 > 0 else []
    rows.append(h)
    return np.array(rows)


@dataclass(frozen=True)
class Circle:
    """A horizontal circle: x = cx + R cos(phase + th), y = cy +- R sin(phase + th), z = cz.

    The phase th(t) starts at ``start_time`` from rest and its rate rises to the cruise rate
    omega = speed / radius (or 2 pi / period) over ``ramp_time`` along the minimum-jerk
    profile omega s(tau), s = 10 tau^3 - 15 tau^4 + 6 tau^5, tau = (t - start_time) /
    ramp_time: th = omega ramp_time (2.5 tau^4 - 3 tau^5 + tau^6) during the ramp, omega
    (t - start_time - ramp_time / 2) after it. Velocity, acceleration and jerk are
    continuous (s', s'' vanish at both ends of the ramp; the jerk's derivative, the snap,
    jumps where the ramp starts and ends); all are exact. Before ``start_time`` the
    reference holds the circle's first point, cx + R cos(phase), cy + R sin(phase), cz:
    from an initial pose elsewhere it is a step there at t = 0.

    Parameters
    ----------
    center : (x, y, z), m
    radius : float, m (> 0)
    speed : float, m/s (> 0) along the path after the ramp; or
    period : float, s (> 0) of one lap after the ramp (give one; neither: speed 1 m/s)
    start_time : float, s (>= 0)
    ramp_time : float, s (>= 0; 0: the full rate at once, a velocity step)
    psi : float, rad, constant yaw set-point
    direction : {"ccw", "cw"} seen from above (+z)
    phase : float, rad, the angle of the first point from the center (0: on +x)
    """

    center: tuple[float, float, float] = (0.0, 0.0, 1.0)
    radius: float = 1.0
    speed: float | None = None
    period: float | None = None
    start_time: float = 0.0
    ramp_time: float = 2.0
    psi: float = 0.0
    direction: str = "ccw"
    phase: float = 0.0
    kind: ClassVar[str] = "circle"

    def __post_init__(self) -> None:
        _check_path_common(self)
        r = require_number("reference.radius", self.radius, positive=True)
        object.__setattr__(self, "radius", r)
        object.__setattr__(self, "phase", require_number("reference.phase", self.phase))
        speed, period, _ = _rate_from("circle", self.speed, self.period, 2.0 * math.pi * r)
        object.__setattr__(self, "speed", speed)
        object.__setattr__(self, "period", period)

    @property
    def omega(self) -> float:
        """Cruise rate of the phase, rad/s (positive: ``direction`` flips the y coefficients)."""
        return _rate_from("circle", self.speed, self.period, 2.0 * math.pi * self.radius)[2]

    def segments(self, start: Sequence[float]) -> np.ndarray:
        del start  # the path, not the initial pose, fixes the reference
        r, c, sgn = self.radius, self.center, 1.0 if self.direction == "ccw" else -1.0
        cp, sp = math.cos(self.phase), math.sin(self.phase)
        coef = np.array([
            [c[0], r * cp, -sgn * r * sp, 0.0, 0.0],  # R cos(phase +- th)
            [c[1], r * sp, sgn * r * cp, 0.0, 0.0],  # R sin(phase +- th)
            [c[2], 0.0, 0.0, 0.0, 0.0],
        ])  # fmt: skip
        return _harmonic_rows(self.start_time, self.omega, self.ramp_time, coef, self.psi)


def _gerono_length(size: float) -> float:
    """Length of Gerono's lemniscate x = A sin th, y = (A / 2) sin 2 th over one period: the
    integral of A sqrt(cos^2 th + cos^2 2 th), smooth, periodic and never zero, so the
    trapezoid rule converges geometrically (4096 points: to roundoff)."""
    th = np.linspace(0.0, 2.0 * math.pi, 4096, endpoint=False)
    return float(size * np.sqrt(np.cos(th) ** 2 + np.cos(2 * th) ** 2).mean() * 2.0 * math.pi)


@dataclass(frozen=True)
class Lemniscate:
    """A horizontal figure-8, Gerono's lemniscate: x = cx + A sin th, y = cy -+ (A / 2) sin 2 th,
    z = cz, with A = ``size``.

    The figure spans 2 A along x and A along y and crosses its center at 45 deg, at th = 0
    and pi; it leaves the center towards +x. ``direction`` "ccw" travels the lobe at x > cx
    counter-clockwise (y = cy - (A/2) sin 2 th, leaving towards -y), "cw" clockwise. The
    phase th(t) is ramped in as in :class:`Circle` (minimum-jerk rate ramp over
    ``ramp_time``; velocity, acceleration and jerk continuous and exact); before
    ``start_time`` the reference holds the center.
    ``speed`` is the mean speed along the path (its length / period, the length computed at
    construction: 6.0972 A); the speed varies along the lap, from sqrt(7)/4 A omega (where
    cos^2 th = 3/8) to sqrt(2) A omega at the crossing, omega = 2 pi / period.

    Parameters
    ----------
    center : (x, y, z), m
    size : float, m (> 0), the half-width A
    speed : float, m/s (> 0), mean along the path after the ramp; or
    period : float, s (> 0) of one lap after the ramp (give one; neither: speed 1 m/s)
    start_time : float, s (>= 0)
    ramp_time : float, s (>= 0)
    psi : float, rad, constant yaw set-point
    direction : {"ccw", "cw"}
    """

    center: tuple[float, float, float] = (0.0, 0.0, 1.0)
    size: float = 1.0
    speed: float | None = None
    period: float | None = None
    start_time: float = 0.0
    ramp_time: float = 2.0
    psi: float = 0.0
    direction: str = "ccw"
    kind: ClassVar[str] = "lemniscate"

    def __post_init__(self) -> None:
        _check_path_common(self)
        a = require_number("reference.size", self.size, positive=True)
        object.__setattr__(self, "size", a)
        speed, period, _ = _rate_from("lemniscate", self.speed, self.period, _gerono_length(a))
        object.__setattr__(self, "speed", speed)
        object.__setattr__(self, "period", period)

    @property
    def length(self) -> float:
        """Length of one lap, m."""
        return _gerono_length(self.size)

    @property
    def omega(self) -> float:
        """Cruise rate of the phase, rad/s."""
        return _rate_from("lemniscate", self.speed, self.period, self.length)[2]

    def segments(self, start: Sequence[float]) -> np.ndarray:
        del start
        a, c, sgn = self.size, self.center, 1.0 if self.direction == "cw" else -1.0
        coef = np.array([
            [c[0], 0.0, a, 0.0, 0.0],
            [c[1], 0.0, 0.0, 0.0, sgn * a / 2.0],
            [c[2], 0.0, 0.0, 0.0, 0.0],
        ])  # fmt: skip
        return _harmonic_rows(self.start_time, self.omega, self.ramp_time, coef, self.psi)


def _drow(m: int, s: float, dur: float) -> np.ndarray:
    """d^m/dt^m of sum_k c_k s^k, s = (t - t0) / dur, as a row acting on c_0..c_7."""
    row = np.zeros(8)
    for k in range(m, 8):
        row[k] = math.perm(k, m) * s ** (k - m) / dur**m
    return row


def min_snap_coefficients(times: Sequence[float], values: Sequence[float]) -> np.ndarray:
    """Minimum-snap interpolation of one axis (Mellinger & Kumar 2011), shape (n - 1, 8):
    each segment's c_0..c_7 in the normalised time s = (t - t_i) / (t_{i+1} - t_i).

    The polynomials pass through ``values`` at ``times``, start and end with zero velocity,
    acceleration and jerk, and join with continuous derivatives 1..6 at the interior
    waypoints. That is the minimiser of the integral of the squared snap (its Euler-Lagrange
    equation makes every piece a degree-7 polynomial and the natural conditions make the
    joins C6), and with these 8 (n - 1) conditions the linear system has one solution, so no
    QP is needed: it is solved directly. Each derivative row is scaled by the segment's
    duration to the power of its order (rows of order one).
    """
    t = np.asarray(times, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    n = t.size - 1
    dur = np.diff(t)
    a = np.zeros((8 * n, 8 * n))
    b = np.zeros(8 * n)
    r = 0
    for i in range(n):
        a[r, 8 * i : 8 * i + 8], b[r] = _drow(0, 0.0, dur[i]), v[i]
        a[r + 1, 8 * i : 8 * i + 8], b[r + 1] = _drow(0, 1.0, dur[i]), v[i + 1]
        r += 2
    for m in (1, 2, 3):
        a[r, 0:8] = _drow(m, 0.0, dur[0]) * dur[0] ** m
        a[r + 1, 8 * (n - 1) :] = _drow(m, 1.0, dur[-1]) * dur[-1] ** m
        r += 2
    for i in range(n - 1):
        for m in range(1, 7):
            scale = dur[i] ** m
            a[r, 8 * i : 8 * i + 8] = _drow(m, 1.0, dur[i]) * scale
            a[r, 8 * (i + 1) : 8 * (i + 2)] = -_drow(m, 0.0, dur[i + 1]) * scale
            r += 1
    return np.linalg.solve(a, b).reshape(n, 8)


@dataclass(frozen=True)
class MinimumSnap:
    """Minimum-snap trajectory through waypoints ``[(t, x, y, z, psi), ...]`` (Mellinger &
    Kumar 2011): per axis, degree-7 polynomials between consecutive waypoints, through each
    at its time, with zero velocity, acceleration and jerk at the first and last waypoint and
    continuous derivatives up to the 6th at the interior ones (:func:`min_snap_coefficients`,
    solved at construction). Before the first waypoint's time the reference holds the first
    waypoint (a step from an initial pose elsewhere), after the last it holds the last.

    Parameters
    ----------
    points : sequence of (t [s], x, y, z [m], psi [rad])
        At least two, times >= 0 and strictly increasing.
    """

    points: tuple[tuple[float, float, float, float, float], ...] = (
        (0.0, 0.0, 0.0, 1.0, 0.0),
        (5.0, 1.0, 1.0, 1.0, 0.0),
    )
    kind: ClassVar[str] = "min_snap"

    def __post_init__(self) -> None:
        clean = _points(self.points, 2)
        object.__setattr__(self, "points", tuple(clean))

    def coefficients(self) -> np.ndarray:
        """Per segment and axis (x, y, z, psi), c_0..c_7 in s = (t - t_i) / (t_{i+1} - t_i):
        shape (n - 1, 4, 8)."""
        p = np.array(self.points)
        return np.stack([min_snap_coefficients(p[:, 0], p[:, 1 + a]) for a in range(4)], 1)

    def psi_peak(self) -> float:
        """Largest |psi| the reference reaches, rad (the pieces may overshoot the
        waypoints): the end points and the real roots of each piece's derivative."""
        peak = max(abs(p[4]) for p in self.points)
        for c in self.coefficients()[:, 3]:
            for r in np.roots(np.polyder(c[::-1])):
                if abs(r.imag) < 1e-9 and 0.0 <= r.real <= 1.0:
                    peak = max(peak, abs(float(np.polyval(c[::-1], r.real))))
        return peak

    def segments(self, start: Sequence[float]) -> np.ndarray:
        del start
        coef = self.coefficients()
        pts = self.points
        rows = [_seg(0.0, 0.0, pts[0][1:], pts[0][1:])] if pts[0][0] > 0 else []
        for i in range(len(pts) - 1):
            r = _seg(pts[i][0], pts[i + 1][0] - pts[i][0], pts[i][1:], pts[i + 1][1:])
            r[R_KIND] = SEG_POLY
            r[R_COEF : R_COEF + 32] = list(coef[i].ravel())
            rows.append(r)
        rows.append(_seg(pts[-1][0], 0.0, pts[-1][1:], pts[-1][1:]))
        return np.array(rows)


Reference = (
    StepReference
    | PrefilteredStep
    | RateLimitedStep
    | MinimumJerk
    | Waypoints
    | MinimumSnap
    | Circle
    | Lemniscate
)
_KINDS: dict[str, type] = {
    "step": StepReference,
    "prefiltered_step": PrefilteredStep,
    "rate_limited_step": RateLimitedStep,
    "min_jerk": MinimumJerk,
    "waypoints": Waypoints,
    "circle": Circle,
    "lemniscate": Lemniscate,
    "min_snap": MinimumSnap,
}


def _points(pts: Any, minimum: int) -> list[tuple[float, ...]]:
    """Waypoints ``[[t, x, y, z, psi], ...]`` checked: at least ``minimum``, five numbers
    each, times >= 0 and strictly increasing."""
    if not isinstance(pts, (list, tuple)) or len(pts) < minimum:
        what = "a non-empty list" if minimum == 1 else f"a list of at least {minimum}"
        raise ConfigError("reference.points", pts, f"{what} of [t, x, y, z, psi]")
    clean = []
    for i, p in enumerate(pts):
        if not isinstance(p, (list, tuple)) or len(p) != 5:
            raise ConfigError(f"reference.points[{i}]", p, "a list [t, x, y, z, psi]")
        clean.append(tuple(require_number(f"reference.points[{i}]", v) for v in p))
    times = [p[0] for p in clean]
    if times[0] < 0 or any(b <= a for a, b in itertools.pairwise(times)):
        raise ConfigError("reference.points", times, "times >= 0 and strictly increasing")
    return clean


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
def _phase(segs, j, t):
    """Phase th of harmonic segment ``j`` at ``t`` and its first three time derivatives:
    the rate omega s(tau) ramped in over R_RAMP along s = 10 tau^3 - 15 tau^4 + 6 tau^5, so
    th = omega ramp (2.5 tau^4 - 3 tau^5 + tau^6) during the ramp, omega (t' - ramp / 2)
    after it (t' = t - t0)."""
    dt = max(t - segs[j, R_T0], 0.0)
    w = segs[j, R_OMEGA]
    tr = segs[j, R_RAMP]
    if tr > 0.0 and dt < tr:
        u = dt / tr
        th = w * tr * u * u * u * u * (2.5 + u * (-3.0 + u))
        th1 = w * u * u * u * (10.0 + u * (-15.0 + 6.0 * u))
        th2 = w * u * u * (30.0 + u * (-60.0 + 30.0 * u)) / tr
        th3 = w * u * (60.0 + u * (-180.0 + 120.0 * u)) / (tr * tr)
        return th, th1, th2, th3
    return w * (dt - 0.5 * tr), w, 0.0, 0.0


@kernel
def _curve_at(segs, j, t, out):
    """Position (x, y, z, psi) of polynomial or harmonic segment ``j`` at ``t`` into ``out``."""
    if segs[j, R_KIND] == SEG_POLY:
        s = min(max((t - segs[j, R_T0]) / segs[j, R_DUR], 0.0), 1.0)
        for a in range(4):
            o = R_COEF + 8 * a
            v = segs[j, o + 7]
            for k in range(6, -1, -1):
                v = v * s + segs[j, o + k]
            out[a] = v
        return
    th = _phase(segs, j, t)[0]
    c1, s1 = np.cos(th), np.sin(th)
    c2, s2 = np.cos(2.0 * th), np.sin(2.0 * th)
    for a in range(4):
        o = R_COEF + 8 * a
        out[a] = (segs[j, o] + segs[j, o + 1] * c1 + segs[j, o + 2] * s1 + segs[j, o + 3] * c2
                  + segs[j, o + 4] * s2)  # fmt: skip


@kernel
def _curve_rates(segs, j, t, out):
    """Velocity, acceleration and jerk of polynomial or harmonic segment ``j`` at ``t`` into
    ``out[4:16]`` (the record's R_VEL, R_ACC, R_JERK), exact: the polynomial's derivatives,
    or the chain rule through the phase, with f1, f2, f3 the derivatives of the harmonic
    sum in th: velocity f1 th1, acceleration f2 th1^2 + f1 th2, jerk f3 th1^3 +
    3 f2 th1 th2 + f1 th3 (th1..th3 the phase's time derivatives)."""
    if segs[j, R_KIND] == SEG_POLY:
        dur = segs[j, R_DUR]
        s = min(max((t - segs[j, R_T0]) / dur, 0.0), 1.0)
        for a in range(4):
            o = R_COEF + 8 * a
            v1 = 7.0 * segs[j, o + 7]
            v2 = 42.0 * segs[j, o + 7]
            v3 = 210.0 * segs[j, o + 7]
            for k in range(6, 0, -1):
                v1 = v1 * s + k * segs[j, o + k]
            for k in range(6, 1, -1):
                v2 = v2 * s + k * (k - 1) * segs[j, o + k]
            for k in range(6, 2, -1):
                v3 = v3 * s + k * (k - 1) * (k - 2) * segs[j, o + k]
            out[4 + a] = v1 / dur
            out[8 + a] = v2 / (dur * dur)
            out[12 + a] = v3 / (dur * dur * dur)
        return
    th, th1, th2, th3 = _phase(segs, j, t)
    c1, s1 = np.cos(th), np.sin(th)
    c2, s2 = np.cos(2.0 * th), np.sin(2.0 * th)
    for a in range(4):
        o = R_COEF + 8 * a
        a1, b1, a2, b2 = segs[j, o + 1], segs[j, o + 2], segs[j, o + 3], segs[j, o + 4]
        f1 = -a1 * s1 + b1 * c1 - 2.0 * a2 * s2 + 2.0 * b2 * c2
        f2 = -a1 * c1 - b1 * s1 - 4.0 * a2 * c2 - 4.0 * b2 * s2
        f3 = a1 * s1 - b1 * c1 + 8.0 * a2 * s2 - 8.0 * b2 * c2
        out[4 + a] = f1 * th1
        out[8 + a] = f2 * th1 * th1 + f1 * th2
        out[12 + a] = f3 * th1 * th1 * th1 + 3.0 * f2 * th1 * th2 + f1 * th3


@kernel
def _reference_at(segs, n, t, out):
    """Reference (x, y, z, psi) at time ``t`` [s] into ``out`` (4,)."""
    j = _segment(segs, n, t)
    if j < 0:
        for a in range(4):
            out[a] = segs[0, R_P0 + a]
        return
    if segs[j, R_KIND] != 0.0:  # polynomial or harmonic: its own path, the basic one intact
        _curve_at(segs, j, t, out)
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
def _prefilter_jerk(segs, j, dt, out):
    """Third derivative of the first-order approach into ``out[12:16]``. Reads its inputs
    again after the other slots are stored (``out`` may alias ``segs`` as far as the compiler
    knows): written inline, sharing delta exp(-dt / tau) with them let fastmath regroup the
    velocity and acceleration, 1 ulp off their values before the jerk existed (measured)."""
    tf = segs[j, R_TAU]
    decay = np.exp(-dt / tf)
    for a in range(4):
        out[12 + a] = (segs[j, R_P1 + a] - segs[j, R_P0 + a]) * decay / (tf * tf * tf)


@kernel
def _reference_full(segs, n, t, out):
    """Reference at ``t`` with its derivatives into ``out`` (16,): x, y, z [m], psi [rad],
    then their first, second and third time derivatives (the layout of
    :mod:`quadafc.records`). Positions equal :func:`_reference_at` to the bit."""
    _reference_at(segs, n, t, out)
    for a in range(4, 16):
        out[a] = 0.0
    j = _segment(segs, n, t)
    if j < 0:
        return
    if segs[j, R_KIND] != 0.0:
        _curve_rates(segs, j, t, out)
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
        _prefilter_jerk(segs, j, dt, out)
        return
    dur = segs[j, R_DUR]
    if dur <= 0.0:
        return
    tau = (t - segs[j, R_T0]) / dur
    if tau <= 0.0 or tau >= 1.0:
        return
    # s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5; d/dt = s'(tau) / dur, d2/dt2 = s''(tau) / dur^2,
    # d3/dt3 = s'''(tau) / dur^3
    ds = tau * tau * (30.0 + tau * (-60.0 + 30.0 * tau)) / dur
    dds = tau * (60.0 + tau * (-180.0 + 120.0 * tau)) / (dur * dur)
    ddds = (60.0 + tau * (-360.0 + 360.0 * tau)) / (dur * dur * dur)
    for a in range(4):
        delta = segs[j, R_P1 + a] - segs[j, R_P0 + a]
        out[4 + a] = delta * ds
        out[8 + a] = delta * dds
        out[12 + a] = delta * ddds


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
    ref: Reference, t: np.ndarray, start: Sequence[float] = (0, 0, 0, 0), order: int = 2
) -> np.ndarray:
    """Reference and its first ``order`` derivatives at times ``t``, shape
    (len(t), 4 (order + 1)): positions (x, y, z [m], psi [rad]), velocities, accelerations
    and, with ``order=3``, jerks (the reference record's R_POS, R_VEL, R_ACC, R_JERK)."""
    if isinstance(order, bool) or order not in (0, 1, 2, 3):
        raise ConfigError("order", order, "0, 1, 2 or 3")
    t = np.ascontiguousarray(np.atleast_1d(t), dtype=np.float64)
    segs = np.ascontiguousarray(ref.segments(start), dtype=np.float64)
    out = np.empty((t.shape[0], 16))
    _evaluate_full_many(segs, segs.shape[0], t, out)
    return out[:, : 4 * (order + 1)].copy()
