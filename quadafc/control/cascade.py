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

from quadafc._jit import JIT, KERNEL
from quadafc._layout import (
    A_BAND,
    A_BASE,
    A_IN0,
    A_INMAX,
    A_INMIN,
    A_ON,
    A_PER,
    A_PHI,
    A_PSI,
    A_WF,
    C_ARM,
    C_ATT,
    C_GRAV,
    C_IN_MODE,
    C_MASS,
    C_USE_AFC,
    C_USE_ST,
    CS_EPREV,
    CS_IN,
    CS_INIT,
    F_BASE,
    F_ESCALE,
    F_INHI,
    F_INLO,
    F_PER,
    F_YSCALE,
    FZ_E,
    FZ_OUT,
    FZ_RULES,
    FZ_Y,
    IN_FUZZY,
    IN_LEARNED,
    LOOPS,
    N_CPARAM,
    N_CSTATE,
    P_KD,
    P_KI,
    P_KP,
    P_PER_LOOP,
    PHI,
    PSI,
    S_BASE,
    S_DESCALE,
    S_ESCALE,
    S_KDMAX,
    S_KDMIN,
    S_KIMODE,
    S_KPMAX,
    S_KPMIN,
    S_ON,
    S_PER,
    ST_AL_OUT,
    ST_AL_RULES,
    ST_GAIN_OUT,
    ST_IN,
    ST_KD_RULES,
    ST_KP_RULES,
    THETA,
)
from quadafc._math import sincos
from quadafc.control.base import Observation
from quadafc.control.fuzzy import _MAX_CAND, centroid, fire_memberships, infer, memberships
from quadafc.control.pid import PIDGains, _pid_eval, check_derivative, check_filter, pack_loop
from quadafc.errors import ConfigError, require_number
from quadafc.model.params import VehicleParams

__all__ = ["TABLE4_GAINS", "CascadePID", "CascadePIDConfig", "SchemeController"]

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
        out[C_ARM] = vehicle.arm_length
        return out

    def __repr__(self) -> str:
        g = ", ".join(f"{k}=({v.kp:g}, {v.ki:g}, {v.kd:g})" for k, v in self.gains.items())
        return (
            f"CascadePIDConfig({g}; N={self.filter_coefficient:g}, derivative={self.derivative!r},"
            f" attitude_limit={self.attitude_limit_deg:g} deg)"
        )


# Scratch layout of the controller kernel's ``work`` array (no allocation or array view is
# made inside the loop: both cost more than the arithmetic here).
W_ERR = 0  # the six loop errors of this sample
W_ATT = 6  # phi_d, theta_d, psi_d
W_OUT = 9  # U_x, U_y, u_z
W_TM = 12  # measured forces / torques T' per channel (AFC)
W_SC = 18  # command-unit scale per channel (AFC)
W_MU = 24  # fuzzy input memberships (2 x 5)
W_CLIP = 34  # fuzzy rule strengths (<= 5 output sets)
W_CAND = 39  # fuzzy centroid candidates
N_WORK = W_CAND + _MAX_CAND


@nb.njit(**KERNEL)
def _loop_gains(cp, cs, i, e, ts, first, work):
    """Gains (kp, ki, kd) of loop ``i``: Table 4, or the fuzzy schedule (:func:`_st_gains`).
    The schedule is a separate, not-inlined function so the plain PID path stays small."""
    if cp[C_USE_ST] != 0.0 and cp[S_BASE + i * S_PER + S_ON] != 0.0:
        return _st_gains(cp, cs, i, e, ts, first, work)
    base = i * P_PER_LOOP
    return cp[base + P_KP], cp[base + P_KI], cp[base + P_KD]


@nb.njit(**KERNEL)
def _st_gains(cp, cs, i, e, ts, first, work):
    """Fuzzy self-tuning schedule of Zhao, Tomizuka & Isaka (1993) from the normalised error
    and its rate (paper III.D.2): Kp = Kp_min + (Kp_max - Kp_min) Kp', Kd likewise,
    Ki = Kp^2 / (alpha Kd) (eq. 35)."""
    sb = S_BASE + i * S_PER
    de = 0.0 if first else (e - cs[CS_EPREV + i]) / ts
    en = min(max(e / cp[sb + S_ESCALE], -1.0), 1.0)
    dn = min(max(de / cp[sb + S_DESCALE], -1.0), 1.0)
    # One fuzzification of (e, de/dt), three rule tables, three exact centroids.
    memberships(en, cp, ST_IN, 5, work, W_MU)
    memberships(dn, cp, ST_IN, 5, work, W_MU + 5)
    fire_memberships(work, W_MU, 5, W_MU + 5, 5, cp, ST_KP_RULES, W_CLIP, 2)
    kpn = centroid(cp, ST_GAIN_OUT, 2, work, W_CLIP, 0.0, 1.0, W_CAND)
    fire_memberships(work, W_MU, 5, W_MU + 5, 5, cp, ST_KD_RULES, W_CLIP, 2)
    kdn = centroid(cp, ST_GAIN_OUT, 2, work, W_CLIP, 0.0, 1.0, W_CAND)
    fire_memberships(work, W_MU, 5, W_MU + 5, 5, cp, ST_AL_RULES, W_CLIP, 4)
    alpha = centroid(cp, ST_AL_OUT, 4, work, W_CLIP, 2.0, 5.0, W_CAND)
    kp = cp[sb + S_KPMIN] + (cp[sb + S_KPMAX] - cp[sb + S_KPMIN]) * kpn
    kd = cp[sb + S_KDMIN] + (cp[sb + S_KDMAX] - cp[sb + S_KDMIN]) * kdn
    ki = 0.0
    if cp[sb + S_KIMODE] != 0.0 and kd > 0.0:
        ki = kp * kp / (alpha * kd)
    return kp, ki, kd


@nb.njit(**KERNEL)
def _afc_term(cp, cs, c, t_meas, acc, scale):
    """Active force control (Hewit & Burdess 1981; paper eqs. 28-30) on channel ``c``:
    Q* = WF (T' - IN alpha'), returned in the units of the channel's command (divided by
    ``scale``: m for x, y, z; l for phi, theta; 1 for psi). ``t_meas`` is the measured
    force or torque net of what the command model already accounts for (gravity), so
    only the disturbance and unmodelled dynamics are estimated. IN is ``cs[CS_IN + c]``:
    fixed, learned (:func:`_learn`) or set by :func:`_fuzzy_inertia` for this sample."""
    ab = A_BASE + c * A_PER
    if cp[ab + A_ON] == 0.0:
        return 0.0
    inertia = cs[CS_IN + c]
    return cp[ab + A_WF] * (t_meas - inertia * acc) / scale


@nb.njit(**KERNEL)
def _thrust_and_attitude(cp, uz, ux, uy, cphi, cth, spsi, cpsi, psi_ref, work):
    """U1 = m (g + u_z) / (cos phi cos theta) and the attitude set-points of eqs. (26)-(27),
    clipped to the attitude limit, into ``work[W_ATT:W_ATT+3]``; returns U1."""
    m = cp[C_MASS]
    lim = cp[C_ATT]
    u1 = m * (cp[C_GRAV] + uz) / (cphi * cth)
    k = m / u1
    work[W_ATT] = min(max(k * (ux * spsi - uy * cpsi), -lim), lim)  # eq. (26)
    work[W_ATT + 1] = min(max(k * (ux * cpsi + uy * spsi), -lim), lim)  # eq. (27)
    work[W_ATT + 2] = min(max(psi_ref, -lim), lim)
    return u1


@nb.njit(**KERNEL)
def _fuzzy_inertia(cp, cs, s, first, work):
    """FLAFC (paper III.D.1, Table 1): IN per channel from |e| and |y| through the Mamdani
    system, into ``cs[CS_IN:CS_IN+6]``. The error is the previous sample's (the current
    attitude errors need this sample's set-points, which need the AFC terms): the same
    one-sample delay as the AFC measurements, evaluated in one place."""
    for c in range(6):
        fb = F_BASE + c * F_PER
        if cp[A_BASE + c * A_PER + A_ON] == 0.0:
            continue
        e = 0.0 if first else cs[CS_EPREV + c]
        en = min(abs(e) / cp[fb + F_ESCALE], 1.0)
        yn = min(abs(s[c]) / cp[fb + F_YSCALE], 1.0)
        n = infer(en, yn, cp, FZ_E, 3, FZ_Y, 3, FZ_RULES, FZ_OUT, 3, 0.0, 1.0, work, W_CLIP,
                  W_CAND)  # fmt: skip
        cs[CS_IN + c] = cp[fb + F_INLO] + (cp[fb + F_INHI] - cp[fb + F_INLO]) * n


@nb.njit(**KERNEL)
def _scheme_eval(cp, cs, s, ref, acc, up, ts, u, rates, work, discrete):
    """The cascade of every built-in scheme: U1..U4 into ``u`` (4,), PID-state rates into
    ``rates`` (first 12 of N_CSTATE).

    ``s`` state (12,); ``ref`` set-points (x, y, z, psi); ``acc`` (6,) measured
    accelerations and ``up`` (4,) the inputs of the previous sample, used by AFC. When
    ``discrete``, the sample's discrete states (estimated inertia, previous errors) are
    advanced here; the caller advances the PID states with ``rates``.

    The six loops run in one loop (x, y, z, then the attitude set-points, then phi, theta,
    psi) so the gain schedule and the AFC term each appear once in the compiled code.
    """
    first = cs[CS_INIT] == 0.0
    if first and discrete:
        for c in range(6):
            cs[CS_IN + c] = cp[A_BASE + c * A_PER + A_IN0]
    afc = cp[C_USE_AFC] != 0.0
    sphi, cphi = sincos(s[PHI])
    sth, cth = sincos(s[THETA])
    spsi, cpsi = sincos(s[PSI])
    if afc and cp[C_IN_MODE] == IN_FUZZY:
        _fuzzy_inertia(cp, cs, s, first, work)
    if afc:
        # Measured forces and torques T' of the previous command, net of gravity, and the
        # scale that turns Q* into each channel's command unit.
        m = cp[C_MASS]
        arm = cp[C_ARM]
        work[W_TM] = up[0] * (cphi * sth * cpsi + sphi * spsi)
        work[W_TM + 1] = up[0] * (cphi * sth * spsi - sphi * cpsi)
        work[W_TM + 2] = up[0] * cphi * cth - m * cp[C_GRAV]
        work[W_TM + 3] = arm * up[1]
        work[W_TM + 4] = arm * up[2]
        work[W_TM + 5] = up[3]
        work[W_SC] = m
        work[W_SC + 1] = m
        work[W_SC + 2] = m
        work[W_SC + 3] = arm
        work[W_SC + 4] = arm
        work[W_SC + 5] = 1.0
    for i in range(6):
        if i == 3:
            u[0] = _thrust_and_attitude(cp, work[W_OUT + 2], work[W_OUT], work[W_OUT + 1], cphi,
                                        cth, spsi, cpsi, ref[3], work)  # fmt: skip
        e = ref[i] - s[i] if i < 3 else work[W_ATT + i - 3] - s[i]
        work[W_ERR + i] = e
        kp, ki, kd = _loop_gains(cp, cs, i, e, ts, first, work)
        v = _pid_eval(cp, i * P_PER_LOOP, cs, i, e, s[i], kp, ki, kd, rates)
        if afc:
            v += _afc_term(cp, cs, i, work[W_TM + i], acc[i], work[W_SC + i])
        if i < 3:
            work[W_OUT + i] = v
        else:
            u[i - 2] = v
    for i in range(12, N_CSTATE):
        rates[i] = 0.0
    if discrete:
        if afc and cp[C_IN_MODE] == IN_LEARNED:
            _learn(cp, cs, work, ts, first)
        for i in range(6):
            cs[CS_EPREV + i] = work[W_ERR + i]
        cs[CS_INIT] = 1.0


@nb.njit(**KERNEL)
def _learn(cp, cs, work, ts, first):
    """PD-type iterative learning of the estimated inertia, paper eq. (32) after Arimoto et
    al. (1984): IN <- IN + phi e + psi de/dt, applied on line every sample; frozen while
    |e| is inside the band (the stopping criterion), clipped to [IN_min, IN_max]."""
    for c in range(6):
        ab = A_BASE + c * A_PER
        e = work[W_ERR + c]
        if cp[ab + A_ON] == 0.0 or abs(e) < cp[ab + A_BAND]:
            continue
        de = 0.0 if first else (e - cs[CS_EPREV + c]) / ts
        v = cs[CS_IN + c] + cp[ab + A_PHI] * e + cp[ab + A_PSI] * de
        cs[CS_IN + c] = min(max(v, cp[ab + A_INMIN]), cp[ab + A_INMAX])


@nb.njit(**KERNEL)
def _controller_step(cp, cs, s, ref, acc, up, ts, u, rates, work):
    """One discrete control sample: outputs into ``u``, all states advanced (forward Euler
    for the PID states, Simulink's default discretisation)."""
    _scheme_eval(cp, cs, s, ref, acc, up, ts, u, rates, work, True)
    for i in range(12):
        cs[i] += ts * rates[i]


@nb.njit(**JIT)
def _controller_step_batch(cp, cs, states, refs, accs, ups, ts, u):
    """Discrete control sample for a batch (the Python-facing path)."""
    rates = np.empty(N_CSTATE)
    work = np.empty(N_WORK)
    for b in range(states.shape[0]):
        _controller_step(cp[b], cs[b], states[b], refs[b], accs[b], ups[b], ts, u[b], rates, work)


class SchemeController:
    """Any built-in scheme as a batched explicit-state :class:`~quadafc.control.Controller`.

    The compiled engine runs the same kernel (``_controller_step``) inside its loop; this
    class exposes it step by step, for tests, for the Python engine and as a model of the
    interface.

    Parameters
    ----------
    scenario : Scenario
        Supplies the scheme, its settings, the vehicle model and the control sample time.
    """

    def __init__(self, scenario) -> None:
        from quadafc.control.registry import pack_controller

        self.scenario = scenario
        self.control_dt = scenario.control_sample_time
        self._cp = pack_controller(scenario)

    def init(self, batch: int) -> np.ndarray:
        return np.zeros((batch, N_CSTATE))

    def step(self, state: np.ndarray, obs: Observation) -> tuple[np.ndarray, np.ndarray]:
        batch = obs.state.shape[0]
        cp = np.ascontiguousarray(np.broadcast_to(self._cp, (batch, N_CPARAM)))
        new = np.array(state, dtype=np.float64, copy=True)
        u = np.empty((batch, 4))
        _controller_step_batch(
            cp,
            new,
            np.ascontiguousarray(obs.state, dtype=np.float64),
            np.ascontiguousarray(obs.reference, dtype=np.float64),
            np.ascontiguousarray(obs.accel, dtype=np.float64),
            np.ascontiguousarray(obs.u_prev, dtype=np.float64),
            obs.dt,
            u,
        )
        return u, new

    def components(self, state: np.ndarray) -> dict[str, np.ndarray]:
        """Integrator outputs I, derivative-filter states per loop and the estimated inertia
        per channel, shape (B,) each."""
        out = {}
        for i, name in enumerate(LOOPS):
            out[f"{name}.I"] = state[:, 2 * i]
            out[f"{name}.filter"] = state[:, 2 * i + 1]
            out[f"{name}.IN"] = state[:, CS_IN + i]
        return out

    def __repr__(self) -> str:
        return f"SchemeController({self.scenario.scheme!r}, control_dt={self.control_dt:g})"


class CascadePID(SchemeController):
    """The cascaded PID of ``config`` on ``vehicle`` at ``control_dt`` (scheme ``pid``)."""

    def __init__(
        self,
        config: CascadePIDConfig | None = None,
        vehicle: VehicleParams | None = None,
        control_dt: float = 1e-3,
    ) -> None:
        from quadafc.scenario import Scenario

        cdt = require_number("control_dt", control_dt, positive=True)
        scn = Scenario(pid=config or CascadePIDConfig(), vehicle=vehicle or VehicleParams(),
                       dt=cdt, duration=max(1.0, cdt))  # fmt: skip
        super().__init__(scn)
        self.config = scn.pid

    def __repr__(self) -> str:
        return f"CascadePID({self.config!r}, control_dt={self.control_dt:g})"
