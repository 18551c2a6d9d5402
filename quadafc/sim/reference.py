"""A plain-Python reference implementation of the paper's PID scenario.

Written straight from the equations with the ``math`` module, scalar by scalar, with no
packing and no Numba: the readable specification the compiled engine is tested against
(tests/test_reference.py) and the baseline its speed is measured against (benchmarks/).
About 10,000 times slower than the engine.
"""

from __future__ import annotations

import math

import numpy as np

from quadafc.scenario import Scenario
from quadafc.signals.disturbances import Pulse, Sine, Step
from quadafc.vocabulary import DOF

__all__ = ["simulate_reference"]

_LOOPS = DOF


def _disturbance(scn: Scenario, t: float) -> list[float]:
    d = [0.0] * 6
    names = DOF
    for c in scn.disturbances:
        if isinstance(c, Sine):
            v = c.amplitude * math.sin(c.omega * t + c.phase) + c.bias
        elif isinstance(c, Pulse):
            tau = (t - c.start_time) / c.period
            k = math.floor(tau + 1e-9)
            v = c.amplitude if k >= 0 and tau - k < c.width / 100 - 1e-9 else 0.0
        elif isinstance(c, Step):
            v = c.amplitude if t >= c.start_time - 1e-9 else 0.0
        else:  # pragma: no cover - guarded by Scenario
            raise TypeError(c)
        for ch in c.channels:
            d[names.index(ch)] += v
    return d


def _f(scn: Scenario, s: list[float], u: list[float], wr: float, d: list[float]) -> list[float]:
    v = scn.vehicle
    _, _, _, phi, th, psi, xd, yd, zd, p, q, r = s
    u1, u2, u3, u4 = u
    return [
        xd, yd, zd, p, q, r,
        u1 / v.mass * (math.cos(phi) * math.sin(th) * math.cos(psi) + math.sin(phi) * math.sin(psi))
        - v.k1 * xd + d[0],
        u1 / v.mass * (math.cos(phi) * math.sin(th) * math.sin(psi) - math.sin(phi) * math.cos(psi))
        - v.k2 * yd + d[1],
        u1 / v.mass * math.cos(phi) * math.cos(th) - v.gravity - v.k3 * zd + d[2],
        d[3] + v.arm_length * u2 / v.ixx - q * v.rotor_inertia * wr / v.ixx
        + r * q * (v.iyy - v.izz) / v.ixx - v.k4 * p,
        d[4] + v.arm_length * u3 / v.iyy + p * v.rotor_inertia * wr / v.iyy
        + r * p * (v.izz - v.ixx) / v.iyy - v.k5 * q,
        d[5] + u4 / v.izz + p * q * (v.ixx - v.iyy) / v.izz - v.k6 * r,
    ]  # fmt: skip


def _omega_r(scn: Scenario, u: list[float]) -> float:
    v = scn.vehicle
    kf, km = v.thrust_coeff, v.moment_coeff
    s, a = u[0] / kf, u[3] / km
    w = [
        0.5 * (0.5 * (s - a) - u[2] / kf),
        0.5 * (0.5 * (s - a) + u[2] / kf),
        0.5 * (0.5 * (s + a) + u[1] / kf),
        0.5 * (0.5 * (s + a) - u[1] / kf),
    ]
    w = [math.sqrt(max(x, 0.0)) for x in w]
    return w[0] + w[1] - w[2] - w[3]


def simulate_reference(scn: Scenario, duration: float | None = None) -> np.ndarray:
    """Simulate ``scn`` (scheme pid, step reference at t = 0, no output limits) for
    ``duration`` seconds; returns the state at every step, shape (n + 1, 12)."""
    if scn.scheme != "pid" or scn.pid.output_limits or scn.reference.kind != "step":
        raise ValueError("the reference implementation covers the PID step scenario only")
    if scn.reference.start_time != 0:
        raise ValueError("the reference implementation covers a step at t = 0 only")
    dt, ts = scn.dt, scn.control_sample_time
    n = round((duration if duration is not None else scn.duration) / dt)
    cfg = scn.pid
    m = cfg.model_mass or scn.vehicle.mass
    g = cfg.model_gravity or scn.vehicle.gravity
    lim = math.radians(cfg.attitude_limit_deg)
    nf = cfg.filter_coefficient
    ref = (scn.reference.x, scn.reference.y, scn.reference.z, scn.reference.psi)
    integ = dict.fromkeys(_LOOPS, 0.0)
    filt = dict.fromkeys(_LOOPS, 0.0)
    s = list(scn.initial_state)
    out = [list(s)]
    u = [0.0] * 4
    wr = 0.0

    def pid(name: str, e: float, y: float) -> float:
        gains = cfg.gains[name]
        sig = e if cfg.derivative == "error" else -y
        dterm = nf * (gains.kd * sig - filt[name])
        val = gains.kp * e + integ[name] + dterm
        integ[name] += ts * gains.ki * e
        filt[name] += ts * dterm
        return val

    every = scn.control_every
    for k in range(n):
        t = k * dt
        if k % every == 0:
            ux = pid("x", ref[0] - s[0], s[0])
            uy = pid("y", ref[1] - s[1], s[1])
            uz = pid("z", ref[2] - s[2], s[2])
            u1 = m * (g + uz) / (math.cos(s[3]) * math.cos(s[4]))
            phi_d = min(max(m / u1 * (ux * math.sin(s[5]) - uy * math.cos(s[5])), -lim), lim)
            th_d = min(max(m / u1 * (ux * math.cos(s[5]) + uy * math.sin(s[5])), -lim), lim)
            psi_d = min(max(ref[3], -lim), lim)
            u = [u1, pid("phi", phi_d - s[3], s[3]), pid("theta", th_d - s[4], s[4]),
                 pid("psi", psi_d - s[5], s[5])]  # fmt: skip
            wr = _omega_r(scn, u)
        d0, dh, d1 = _disturbance(scn, t), _disturbance(scn, t + dt / 2), _disturbance(scn, t + dt)
        k1 = _f(scn, s, u, wr, d0)
        k2 = _f(scn, [a + dt / 2 * b for a, b in zip(s, k1, strict=True)], u, wr, dh)
        k3 = _f(scn, [a + dt / 2 * b for a, b in zip(s, k2, strict=True)], u, wr, dh)
        k4 = _f(scn, [a + dt * b for a, b in zip(s, k3, strict=True)], u, wr, d1)
        s = [a + dt / 6 * (b + 2 * c + 2 * e + f)
             for a, b, c, e, f in zip(s, k1, k2, k3, k4, strict=True)]  # fmt: skip
        out.append(list(s))
    return np.array(out)
