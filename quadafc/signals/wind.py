"""Wind: a steady component, Dryden turbulence and discrete 1-cosine gusts.

The wind velocity at plant step k (time t = k dt), in m/s in the world frame of the paper
(x, y horizontal, z up), is

    w(k) = steady + turbulence(k) + sum of the gusts at t.

Only the velocity is modelled here; the engine turns it into a force through the drag terms.

Turbulence (MIL-F-8785C; MIL-HDBK-1797)
---------------------------------------
Spectra. The Dryden forms of MIL-F-8785C, in temporal frequency omega = V Omega [rad/s]
(frozen-turbulence hypothesis: a spatial field with wavenumber Omega [rad/m] carried past
the vehicle at speed V):

    Phi_u(omega) = sigma_u^2 (2 L_u / (pi V)) / (1 + (L_u omega / V)^2)
    Phi_v(omega) = sigma_v^2 (L_v / (pi V)) (1 + 3 (L_v omega / V)^2) / (1 + (L_v omega / V)^2)^2

and Phi_w like Phi_v with L_w, sigma_w. PSD convention: these are ONE-SIDED densities per
rad/s, defined for omega >= 0, with integral over [0, inf) equal to sigma^2 (for Phi_v:
the integral of (1 + 3 x^2) / (1 + x^2)^2 over [0, inf) is pi). In cycles per second the
one-sided density per Hz is P(f) = 2 pi Phi(2 pi f), the convention of
``scipy.signal.welch`` (tests/test_wind.py compares the two).

Shaping filters. |H(j omega)|^2 = Phi(omega) with

    H_u(s) = sigma_u sqrt(2 L_u / (pi V)) / (1 + (L_u / V) s)
    H_v(s) = sigma_v sqrt(L_v / (pi V)) (1 + sqrt(3) (L_v / V) s) / (1 + (L_v / V) s)^2

(H_w likewise), driven by white noise of one-sided PSD 1 per rad/s, i.e. of two-sided
intensity pi: E[n(t) n(t + tau)] = pi delta(tau). Equivalently, and as implemented,
sqrt(pi) H(s) is driven by unit-intensity white noise E[n(t) n(t + tau)] = delta(tau):
with T = L / V the filters are

    u:    x' = -x / T + sqrt(2 / T) n,                     u = sigma_u x
    v, w: x' = (A' / T) x + (B' / sqrt(T)) n,              v = sigma_v (x_1 + sqrt(3) x_2) / 2
          A' = [[0, 1], [-1, -2]], B' = [0, 2]

(realisations in the time t / T, scaled so that the stationary state covariance is the
identity: the output variance is sigma^2 exactly, not approximately).

Discretisation: exact for the plant step dt (no Tustin, no Euler). Each filter x' = A x +
B n with unit white noise is sampled as x_k = Ad x_{k-1} + chol(Qd) n_k, n_k ~ N(0, I), with
Ad = expm(A dt) and Qd = int_0^dt expm(A s) B B^T expm(A^T s) ds from Van Loan's method
(C. F. Van Loan, "Computing integrals involving the matrix exponential", IEEE TAC 23, 1978:
expm of [[-A, B B^T], [0, A^T]] dt; Ad = F22^T, Qd = F22^T F12). The samples of the
continuous process are then reproduced exactly in distribution at every dt; the PSD of
the sampled series is the aliased continuous one (negligible well below Nyquist). The
first state is drawn from the stationary distribution N(0, P), P solving the discrete
Lyapunov equation P = Ad P Ad^T + Qd (``scipy.linalg.solve_discrete_lyapunov``; with the
scaled realisations above P is the identity to ~1e-13), so the variance is sigma^2 from
t = 0, with no spin-up transient. All of this is computed in Python at pack time
(scipy.linalg, cached per (sigma, length, airspeed, dt)); per component and step the
compiled kernel does one 2 x 2 multiply-add and one (u) or two (v, w) normal draws.

Noise. Counter-based (:func:`quadafc._random.normal`): the draw driving state i of
component c (u, v, w = 0, 1, 2) at step k is ``normal(key, 64 + 2 c + i, k)``, k >= 1; the
stationary initial state uses streams ``72 + 2 c + i`` at counter 0. Streams 70, 71 and
78, 79 are reserved for the wind; no other stream is used (the sensors have the others).
So the series is a pure function of (key, step): segments, batches and single runs agree.

Axes. The turbulence components map to the world axes: longitudinal u along x, lateral v
along y, vertical w along z (the sign of a zero-mean symmetric process is immaterial, so
MIL's w-positive-down needs no flip). MIL-HDBK-1797 aligns u with the mean wind at low
altitude; a hovering vehicle has no heading-defined along-wind axis, so the axes here are
fixed (point ``steady`` along x to make the two agree).

Presets (MIL-HDBK-1797 / MIL-F-8785C low-altitude model, h < 1000 ft), h in ft:

    L_w = h,  L_u = L_v = h / (0.177 + 0.000823 h)^1.2
    sigma_w = 0.1 W20,  sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4

with W20, the wind speed at 20 ft, 15, 30 and 45 knots for "light", "moderate" and
"severe"; converted to m and m/s (1 ft = 0.3048 m, 1 kn = 1852/3600 m/s). These are
MIL-F-8785C's scale lengths, the ones that go with the transfer functions above;
MIL-HDBK-1797 prints the same spectra with L_w = h / 2 and L_v = L_u / 2 and the factors 2
moved into the formulas, so both describe one model. ``altitude`` must lie in (0, 304.8) m:
the medium/high-altitude model (a probability-of-exceedance table) is not implemented.
:meth:`WindConfig.turbulence_parameters` gives the effective (sigma, length) of any setting.

Airspeed. V (``airspeed``, default 5 m/s, a light breeze) only sets the time scales
T = L / V; the variances do not depend on it. In forward flight it is the airspeed; at hover
it stands for the mean wind carrying the frozen turbulence past the vehicle, so it should
match the mean wind of the case studied (W20 is 7.7, 15.4 and 23.2 m/s for the presets).
The frozen-field hypothesis needs V large against sigma: at hover in a weak wind the model
is a convention, not a physical prediction.

Gusts. Full "1-cosine" discrete gusts (the certification shape of CS-25.341(a) and
FAR 25.341, U = (U_ds / 2) (1 - cos(pi s / H)) over 0 <= s <= 2 H), in time:

    v(t) = A / 2 (1 - cos(2 pi (t - start) / duration))   for start <= t <= start + duration,
    v(t) = 0 otherwise,

along the unit vector ``direction``: zero at both ends, A at start + duration / 2, A / 2 at
a quarter and three quarters of the duration. A gust given by ``length`` [m] instead (the
whole gust, 2 H) lasts length / airspeed. (MIL-F-8785C's discrete gust is a 1-cosine ramp
to a plateau; two opposite gusts build it if needed.)

Arrays. :func:`pack` gives the parameter vector WP, :func:`init_state` the state vector
WS, both 1-D float64 (layouts in the ``WP_*``, ``F_*``, ``G_*`` and ``WS_*`` constants);
:func:`wind_update` is the allocation-free kernel the engine calls once per plant step.
The turbulence is defined at the step instants k dt (hold it within a step); the steady
part and the gusts are evaluated at the ``t`` given.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from quadafc._jit import kernel
from quadafc._random import key_halves, normal, normal_py
from quadafc.errors import (
    ConfigError,
    is_real,
    renamed,
    renamed_keys,
    require_choice,
    require_int,
    require_number,
)

__all__ = [
    "FT",
    "KNOT",
    "N_WS",
    "TURBULENCE",
    "W20_KNOTS",
    "Gust",
    "WindConfig",
    "discretise",
    "init_state",
    "low_altitude_turbulence",
    "pack",
    "wind_gusts",
    "wind_series",
    "wind_steps",
    "wind_turbulence",
    "wind_update",
]

FT = 0.3048  # m
KNOT = 1852.0 / 3600.0  # m/s
#: Wind speed at 20 ft [kn] of the MIL-HDBK-1797 severities.
W20_KNOTS = {"light": 15.0, "moderate": 30.0, "severe": 45.0}
TURBULENCE = ("none", "light", "moderate", "severe", "custom")
_LOW_ALTITUDE_MAX = 1000.0 * FT  # m: the low-altitude model's range

# -- parameter vector WP ------------------------------------------------------------------
WP_KEY_HI, WP_KEY_LO = 0, 1  # the noise key's 32-bit halves
WP_DT = 2  # the plant step the filters are discretised for, s
WP_STEADY = 3  # steady wind x, y, z, m/s (3 slots)
WP_TURB = 6  # 1.0 if any turbulence component is active
WP_NGUST = 7  # number of gust rows
WP_FILTER = 8  # three filter blocks (u, v, w) of N_FILTER slots
#: Offsets in a filter block: Ad (2 x 2, row-major), the lower Cholesky factor of Qd
#: (l00, l10, l11) and the output row C (c0, c1): component = C . x. All zero: inactive.
F_AD, F_LQ, F_C = 0, 4, 7
N_FILTER = 9
WP_GUST = WP_FILTER + 3 * N_FILTER  # gust rows of N_GUST slots follow
#: Gust row: amplitude times the unit direction (x, y, z, m/s), start and duration, s.
G_VX, G_VY, G_VZ, G_START, G_DURATION = range(5)
N_GUST = 5
N_WP_BASE = WP_GUST  # len(WP) = N_WP_BASE + N_GUST * number of gusts

# -- state vector WS ----------------------------------------------------------------------
WS_X = 0  # filter states: component c's two states at WS_X + 2 c, WS_X + 2 c + 1
WS_WIND = 6  # the current wind x, y, z, m/s, written by wind_update
N_WS = 9

#: Noise streams: step draws 64 + 2 c + i, initial draws 72 + 2 c + i (c: u, v, w; i: state).
STREAM_STEP = 64
STREAM_INIT = 72  # (streams 64-79 are the wind's)

_SQRT3 = math.sqrt(3.0)
_TWO_PI = 2.0 * math.pi


def _set(obj: object, name: str, value: Any) -> None:
    object.__setattr__(obj, name, value)


def _vector(field: str, value: Any, *, nonneg: bool = False) -> tuple[float, float, float]:
    words = "three finite numbers" + (" >= 0" if nonneg else "")
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise ConfigError(field, value, words)
    if not all(is_real(v) for v in value):
        raise ConfigError(field, value, words)
    out = tuple(float(v) for v in value)
    if not all(math.isfinite(v) and (v >= 0 or not nonneg) for v in out):
        raise ConfigError(field, value, words)
    return out  # type: ignore[return-value]


def _unknown_keys(field: str, data: dict[str, Any], names: Sequence[str]) -> None:
    for k in data:
        if k not in names:
            raise ConfigError(f"{field}.{k}", data[k], "one of " + ", ".join(names))


@renamed(start="start_time")
@dataclass(frozen=True)
class Gust:
    """A discrete full 1-cosine gust (see the module docstring).

    Parameters
    ----------
    amplitude : float
        Peak speed A, m/s (signed: a negative amplitude blows against ``direction``).
    direction : three floats
        World-frame direction; normalised here (a zero vector is refused).
    start_time : float
        s, >= 0 (``start``, its old name, is accepted).
    duration : float or None
        s, > 0: the whole gust, from zero back to zero.
    length : float or None
        m, > 0, instead of ``duration``: the gust's whole length, swept past at the
        configuration's ``airspeed`` (duration = length / airspeed). Give exactly one.
    """

    amplitude: float
    direction: tuple[float, float, float] = (1.0, 0.0, 0.0)
    start_time: float = 0.0
    duration: float | None = None
    length: float | None = None

    def __post_init__(self) -> None:
        f = "wind.gust"
        _set(self, "amplitude", require_number(f"{f}.amplitude", self.amplitude))
        d = _vector(f"{f}.direction", self.direction)
        norm = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        if not norm > 0 or not math.isfinite(norm):
            raise ConfigError(f"{f}.direction", self.direction, "a non-zero vector")
        if abs(norm - 1.0) > 8e-16:  # a unit vector is kept as given: normalising is idempotent
            d = (d[0] / norm, d[1] / norm, d[2] / norm)
        _set(self, "direction", d)
        _set(self, "start_time", require_number(f"{f}.start_time", self.start_time, nonneg=True))
        if (self.duration is None) == (self.length is None):
            given = "both" if self.duration is not None else "neither"
            raise ConfigError(
                f"{f}.duration", self.duration, f"exactly one of duration, length ({given} given)"
            )
        if self.duration is not None:
            _set(self, "duration", require_number(f"{f}.duration", self.duration, positive=True))
        else:
            _set(self, "length", require_number(f"{f}.length", self.length, positive=True))

    def duration_at(self, airspeed: float | None = None) -> float:
        """The gust's duration, s: ``duration``, or ``length / airspeed`` for a gust given
        by its length (then ``airspeed`` [m/s], the configuration's, is needed)."""
        if self.duration is not None:
            return self.duration
        if airspeed is None:
            raise ValueError("a gust given by its length needs the airspeed")
        return self.length / airspeed

    def at(self, t: float | np.ndarray, airspeed: float | None = None) -> np.ndarray:
        """The gust's velocity at times ``t`` [s], shape (..., 3), m/s: a Python reference
        of what the kernel computes (``airspeed`` as for :meth:`duration_at`)."""
        t = np.asarray(t, dtype=np.float64)
        s = (t - self.start_time) / self.duration_at(airspeed)
        v = np.where((s >= 0) & (s <= 1), 0.5 * self.amplitude * (1 - np.cos(_TWO_PI * s)), 0.0)
        return v[..., None] * np.asarray(self.direction)

    @classmethod
    def from_dict(cls, data: Any, field: str = "wind.gust") -> Gust:
        """Build from one ``[[wind.gust]]`` table; errors name ``field`` (``wind.gust[0]``)."""
        if not isinstance(data, dict):
            raise ConfigError(field, data, "a table (a [[wind.gust]] entry)")
        data = renamed_keys(cls, data, field)
        _unknown_keys(field, data, [f.name for f in fields(cls)])
        if "amplitude" not in data:
            raise ConfigError(f"{field}.amplitude", None, "a finite number (required)")
        try:
            return cls(**data)
        except ConfigError as e:
            raise ConfigError(e.field.replace("wind.gust", field, 1), e.value, e.allowed) from None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "amplitude": self.amplitude,
            "direction": list(self.direction),
            "start_time": self.start_time,
        }
        if self.duration is not None:
            out["duration"] = self.duration
        else:
            out["length"] = self.length
        return out


def low_altitude_turbulence(
    severity: str, altitude: float
) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """MIL-HDBK-1797 low-altitude (sigma_u, sigma_v, sigma_w) [m/s] and (L_u, L_v, L_w) [m]
    for ``severity`` light, moderate or severe at ``altitude`` [m] in (0, 304.8)."""
    require_choice("wind.turbulence", severity, tuple(W20_KNOTS))
    h = require_number("wind.altitude", altitude, positive=True)
    if not h < _LOW_ALTITUDE_MAX:
        raise ConfigError("wind.altitude", altitude, "a height in (0, 304.8) m (below 1000 ft)")
    h_ft = h / FT
    base = 0.177 + 0.000823 * h_ft
    l_uv = h_ft / base**1.2 * FT
    sigma_w = 0.1 * W20_KNOTS[severity] * KNOT
    sigma_uv = sigma_w / base**0.4
    return (sigma_uv, sigma_uv, sigma_w), (l_uv, l_uv, h)


@dataclass(frozen=True)
class WindConfig:
    """The wind of a scenario (see the module docstring for the model).

    Parameters
    ----------
    steady : three floats
        Constant wind, world frame (x, y, z up), m/s.
    turbulence : str
        "none", "light", "moderate", "severe" (MIL-HDBK-1797 low altitude at ``altitude``)
        or "custom" (``sigma`` and ``length``).
    sigma : three floats
        sigma_u, sigma_v, sigma_w, m/s, >= 0; only with "custom" (else left at zero).
    length : three floats
        L_u, L_v, L_w, m, > 0 with "custom" (else left at zero).
    airspeed : float
        V of the frozen-turbulence hypothesis, m/s, > 0 (at hover: the mean wind).
    altitude : float
        Height above ground for the presets, m, in (0, 304.8).
    gusts : tuple of Gust
        Discrete 1-cosine gusts (TOML: ``[[wind.gust]]``).
    """

    steady: tuple[float, float, float] = (0.0, 0.0, 0.0)
    turbulence: str = "none"
    sigma: tuple[float, float, float] = (0.0, 0.0, 0.0)
    length: tuple[float, float, float] = (0.0, 0.0, 0.0)
    airspeed: float = 5.0
    altitude: float = 10.0
    gusts: tuple[Gust, ...] = ()

    def __post_init__(self) -> None:
        _set(self, "steady", _vector("wind.steady", self.steady))
        require_choice("wind.turbulence", self.turbulence, TURBULENCE)
        _set(self, "sigma", _vector("wind.sigma", self.sigma, nonneg=True))
        length = _vector("wind.length", self.length, nonneg=True)
        _set(self, "length", length)
        if self.turbulence == "custom":
            if not all(v > 0 for v in length):
                raise ConfigError("wind.length", self.length, "three finite numbers > 0")
        else:
            for name in ("sigma", "length"):
                if any(getattr(self, name)):
                    raise ConfigError(
                        f"wind.{name}", getattr(self, name),
                        f"[0, 0, 0] unless turbulence = 'custom' (it is {self.turbulence!r})",
                    )  # fmt: skip
        _set(self, "airspeed", require_number("wind.airspeed", self.airspeed, positive=True))
        h = require_number("wind.altitude", self.altitude, positive=True)
        if not h < _LOW_ALTITUDE_MAX:
            raise ConfigError("wind.altitude", self.altitude, "a height in (0, 304.8) m")
        _set(self, "altitude", h)
        gusts = self.gusts
        if isinstance(gusts, Gust) or not isinstance(gusts, (list, tuple)):
            raise ConfigError("wind.gust", gusts, "a sequence of Gust")
        for i, g in enumerate(gusts):
            if not isinstance(g, Gust):
                raise ConfigError(f"wind.gust[{i}]", g, "a Gust")
        _set(self, "gusts", tuple(gusts))

    def turbulence_parameters(
        self,
    ) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """Effective (sigma_u, sigma_v, sigma_w) [m/s] and (L_u, L_v, L_w) [m]: the preset's
        values at ``altitude``, the custom ones, or zeros for "none"."""
        if self.turbulence == "none":
            return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        if self.turbulence == "custom":
            return self.sigma, self.length
        return low_altitude_turbulence(self.turbulence, self.altitude)

    @property
    def enabled(self) -> bool:
        """Whether there is any wind at all (steady, turbulence or a gust non-zero)."""
        return (
            any(self.steady)
            or any(self.turbulence_parameters()[0])
            or any(g.amplitude != 0 for g in self.gusts)
        )

    @classmethod
    def from_dict(cls, data: Any) -> WindConfig:
        """Build from a TOML ``[wind]`` table (gusts as ``[[wind.gust]]``), refusing unknown
        keys; every error names its key (``wind.sigma``, ``wind.gust[0].duration``)."""
        if not isinstance(data, dict):
            raise ConfigError("wind", data, "a table")
        names = [f.name for f in fields(cls) if f.name != "gusts"] + ["gust"]
        _unknown_keys("wind", data, names)
        kw = {k: (tuple(v) if isinstance(v, list) else v) for k, v in data.items() if k != "gust"}
        if "gust" in data:
            g = data["gust"]
            if isinstance(g, dict):
                g = [g]
            if not isinstance(g, list):
                raise ConfigError("wind.gust", g, "an array of tables: [[wind.gust]]")
            kw["gusts"] = tuple(Gust.from_dict(x, f"wind.gust[{i}]") for i, x in enumerate(g))
        return cls(**kw)

    def to_dict(self) -> dict[str, Any]:
        """The ``[wind]`` table :meth:`from_dict` reads back to an equal config: every key,
        defaults included."""
        return {
            "steady": list(self.steady),
            "turbulence": self.turbulence,
            "sigma": list(self.sigma),
            "length": list(self.length),
            "airspeed": self.airspeed,
            "altitude": self.altitude,
            "gust": [g.to_dict() for g in self.gusts],
        }


# -- packing ------------------------------------------------------------------------------


def _factor(m: np.ndarray) -> tuple[float, float, float]:
    """Lower factor (l00, l10, l11) of a symmetric positive semi-definite 2 x 2 matrix,
    singular ones included (the padded first-order filter)."""
    l00 = math.sqrt(max(m[0, 0], 0.0))
    l10 = m[1, 0] / l00 if l00 > 0 else 0.0
    l11 = math.sqrt(max(m[1, 1] - l10 * l10, 0.0))
    return l00, l10, l11


def _continuous(component: int, sigma: float, length: float, airspeed: float):
    """(A, B, C) of the unit-white-noise realisation of component u (0), v (1) or w (2)."""
    T = length / airspeed
    if component == 0:
        return np.array([[-1.0 / T]]), np.array([[math.sqrt(2.0 / T)]]), np.array([sigma])
    A = np.array([[0.0, 1.0], [-1.0, -2.0]]) / T
    B = np.array([[0.0], [2.0]]) / math.sqrt(T)
    return A, B, np.array([0.5 * sigma, 0.5 * _SQRT3 * sigma])


def discretise(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact sampling of x' = A x + B n (unit white noise) at step dt: (Ad, Qd) by Van
    Loan's method."""
    from scipy.linalg import expm

    n = A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -A
    M[:n, n:] = B @ B.T
    M[n:, n:] = A.T
    F = expm(M * dt)
    Ad = F[n:, n:].T
    Qd = Ad @ F[:n, n:]
    return Ad, 0.5 * (Qd + Qd.T)


@functools.lru_cache(maxsize=256)
def _filters(
    sigma: tuple[float, ...], length: tuple[float, ...], airspeed: float, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """Filter blocks (3 * N_FILTER,) and stationary factors (3, 3) (s00, s10, s11) for the
    turbulence (sigma, length) at ``airspeed``, sampled at ``dt``. Read-only arrays."""
    from scipy.linalg import solve_discrete_lyapunov

    blocks = np.zeros(3 * N_FILTER)
    s0 = np.zeros((3, 3))
    for c in range(3):
        if sigma[c] == 0.0:
            continue  # inactive: all zero, the state stays at 0
        A, B, C = _continuous(c, sigma[c], length[c], airspeed)
        Ad, Qd = discretise(A, B, dt)
        P = solve_discrete_lyapunov(Ad, Qd)
        n = A.shape[0]
        Ad2, Qd2, P2, C2 = np.zeros((2, 2)), np.zeros((2, 2)), np.zeros((2, 2)), np.zeros(2)
        Ad2[:n, :n], Qd2[:n, :n], P2[:n, :n], C2[:n] = Ad, Qd, 0.5 * (P + P.T), C
        b = c * N_FILTER
        blocks[b + F_AD : b + F_AD + 4] = Ad2.ravel()
        blocks[b + F_LQ : b + F_LQ + 3] = _factor(Qd2)
        blocks[b + F_C : b + F_C + 2] = C2
        s0[c] = _factor(P2)
    blocks.flags.writeable = False
    s0.flags.writeable = False
    return blocks, s0


def _check_dt_key(dt: Any, key: Any) -> tuple[float, tuple[float, float]]:
    dt = require_number("dt", dt, positive=True)
    ok = isinstance(key, (tuple, list)) and len(key) == 2
    ok = ok and all(is_real(v) and float(v) == int(v) and 0 <= v < 2**32 for v in key)
    if not ok:
        raise ConfigError("key", key, "two 32-bit halves, as key_halves returns")
    return dt, (float(key[0]), float(key[1]))


def pack(cfg: WindConfig, dt: float, key: tuple[float, float]) -> np.ndarray:
    """The parameter vector WP of ``cfg`` for plant step ``dt`` [s] and noise ``key``
    (:func:`quadafc._random.key_halves`), shape (N_WP_BASE + N_GUST * len(cfg.gusts),).
    A disabled config packs to a valid vector whose wind is zero."""
    dt, key = _check_dt_key(dt, key)
    sigma, length = cfg.turbulence_parameters()
    wp = np.zeros(N_WP_BASE + N_GUST * len(cfg.gusts))
    wp[WP_KEY_HI], wp[WP_KEY_LO] = key
    wp[WP_DT] = dt
    wp[WP_STEADY : WP_STEADY + 3] = cfg.steady
    if any(sigma):
        blocks, _ = _filters(sigma, length, cfg.airspeed, dt)
        wp[WP_FILTER:WP_GUST] = blocks
        wp[WP_TURB] = 1.0
    wp[WP_NGUST] = len(cfg.gusts)
    for j, g in enumerate(cfg.gusts):
        b = WP_GUST + j * N_GUST
        wp[b + G_VX : b + G_VZ + 1] = [g.amplitude * d for d in g.direction]
        wp[b + G_START] = g.start_time
        wp[b + G_DURATION] = g.duration_at(cfg.airspeed)
    return wp


def init_state(cfg: WindConfig, dt: float, key: tuple[float, float]) -> np.ndarray:
    """The state vector WS at step 0, shape (N_WS,): filter states drawn from their
    stationary distribution (streams 72..77, counter 0), so the turbulence has its variance
    from t = 0. The current-wind slots are zero until the first :func:`wind_update`."""
    dt, key = _check_dt_key(dt, key)
    sigma, length = cfg.turbulence_parameters()
    ws = np.zeros(N_WS)
    if any(sigma):
        _, s0 = _filters(sigma, length, cfg.airspeed, dt)
        for c in range(3):
            s00, s10, s11 = s0[c]
            if s00 == 0.0 and s11 == 0.0:
                continue
            n0 = normal_py(key[0], key[1], STREAM_INIT + 2 * c, 0)
            n1 = normal_py(key[0], key[1], STREAM_INIT + 2 * c + 1, 0)
            ws[WS_X + 2 * c] = s00 * n0
            ws[WS_X + 2 * c + 1] = s10 * n0 + s11 * n1
    return ws


# -- kernels ------------------------------------------------------------------------------


@kernel
def wind_update(wp, ws, k, t, out):
    """Wind at step ``k`` (time ``t`` = k dt, s) into ``out[0:3]`` and ws[WS_WIND:+3], m/s,
    world frame: :func:`wind_turbulence` then :func:`wind_gusts`. For k > 0 the filter
    states in ``ws`` are first advanced from step k - 1 to k; at k == 0 they are the
    stationary initial draw of :func:`init_state`. A pure function of (wp, ws, k, t): the
    calls k = 0, 1, 2, ... give one series however they are split. Allocates nothing."""
    wind_turbulence(wp, ws, k, out)
    wind_gusts(wp, ws, t, out)


@kernel
def wind_turbulence(wp, ws, k, out):
    """The steady wind plus the turbulence at step ``k`` into ``out[0:3]`` (the filter
    states advanced from step k - 1 first, for k > 0). The same work in every lane: the
    lane loop runs it vectorised."""
    if k > 0 and wp[WP_TURB] != 0.0:
        k_hi = wp[WP_KEY_HI]
        k_lo = wp[WP_KEY_LO]
        for c in range(3):
            b = WP_FILTER + c * N_FILTER
            l00 = wp[b + F_LQ]
            if l00 == 0.0:
                continue  # inactive component
            i = WS_X + 2 * c
            x0 = ws[i]
            x1 = ws[i + 1]
            n0 = normal(k_hi, k_lo, STREAM_STEP + 2 * c, k)
            y0 = wp[b + F_AD] * x0 + wp[b + F_AD + 1] * x1 + l00 * n0
            y1 = wp[b + F_AD + 2] * x0 + wp[b + F_AD + 3] * x1 + wp[b + F_LQ + 1] * n0
            l11 = wp[b + F_LQ + 2]
            if l11 != 0.0:  # zero for the first-order u filter: no draw
                y1 += l11 * normal(k_hi, k_lo, STREAM_STEP + 2 * c + 1, k)
            ws[i] = y0
            ws[i + 1] = y1
    for c in range(3):
        b = WP_FILTER + c * N_FILTER
        i = WS_X + 2 * c
        out[c] = wp[WP_STEADY + c] + wp[b + F_C] * ws[i] + wp[b + F_C + 1] * ws[i + 1]


@kernel
def wind_gusts(wp, ws, t, out):
    """Add the gusts acting at time ``t`` to ``out[0:3]`` and hold the result in
    ws[WS_WIND:+3]. A loop over the lane's own gusts (none: no work)."""
    for j in range(int(wp[WP_NGUST])):
        b = WP_GUST + j * N_GUST
        s = (t - wp[b + G_START]) / wp[b + G_DURATION]
        if s >= 0.0 and s <= 1.0:
            f = 0.5 - 0.5 * math.cos(_TWO_PI * s)
            out[0] += wp[b + G_VX] * f
            out[1] += wp[b + G_VY] * f
            out[2] += wp[b + G_VZ] * f
    ws[WS_WIND] = out[0]
    ws[WS_WIND + 1] = out[1]
    ws[WS_WIND + 2] = out[2]


@kernel(nrt=True)
def wind_steps(wp, ws, k0, dt, out):
    """Steps k0, k0 + 1, ..., k0 + len(out) - 1 of :func:`wind_update` (t = k dt) into
    ``out`` (n, 3), advancing ``ws`` in place: a later call from k0 + n continues it."""
    for i in range(out.shape[0]):
        k = k0 + i
        wind_update(wp, ws, k, k * dt, out[i])


def wind_series(cfg: WindConfig, dt: float, n: int, seed: int = 0) -> np.ndarray:
    """The wind of ``cfg`` at t = 0, dt, ..., (n - 1) dt, shape (n, 3), m/s, world frame,
    with the noise key ``key_halves(seed, (1,))``."""
    n = require_int("n", n, minimum=0)
    key = key_halves(seed, (1,))
    wp = pack(cfg, dt, key)
    ws = init_state(cfg, dt, key)
    out = np.empty((n, 3))
    if n:
        wind_steps(wp, ws, 0, float(dt), out)
    return out
