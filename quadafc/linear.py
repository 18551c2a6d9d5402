"""Linear analysis with python-control: the plant and the Table 4 cascade about hover.

What is linearised (docs/linear.md):

* the plant, eqs. (10)-(21): a complex-capable NumPy copy of the Numba kernels in
  :mod:`quadafc.model.dynamics` (tests/test_linear.py checks it against them), whose
  Jacobians A (12 x 12) and B (12 x 4) come by complex step (exact to rounding);
* the cascade's linear parts: the six parallel-form PID loops with the derivative filter
  N s / (s + N) on the error or on minus the measurement (:mod:`quadafc.control.pid`), and
  the thrust and attitude law U1 = m (g + u_z) / (cos phi cos theta) with eqs. (26)-(27),
  linearised at the hover trim (at psi = 0: phi_d = -U_y / g, theta_d = U_x / g, U1 = m g +
  m u_z). Continuous time: the engine's forward-Euler PID at the control sample time and
  its zero-order hold are left out (1 ms by default, far above every loop's bandwidth).

Importing this module does not import python-control; each function does.
"""

from __future__ import annotations

import contextlib
import csv
import math
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from quadafc._layout import LOOPS, STATE_NAMES
from quadafc.errors import ConfigError, QuadafcWarning
from quadafc.model.params import VehicleParams

if TYPE_CHECKING:
    from quadafc.scenario import Scenario

__all__ = [
    "INPUT_NAMES",
    "REFERENCE_NAMES",
    "LoopAnalysis",
    "closed_loop",
    "hover_trim",
    "jacobians",
    "linearize",
    "loop_analysis",
    "loop_transfer",
    "margins",
    "plant_rhs",
]

INPUT_NAMES = ("U1", "U2", "U3", "U4")
REFERENCE_NAMES = ("x_ref", "y_ref", "z_ref", "psi_ref")
# Per loop: the set-point signal, the measured state, the PID output.
_SETPOINT = {"x": "x_ref", "y": "y_ref", "z": "z_ref", "phi": "phi_d", "theta": "theta_d",
             "psi": "psi_d"}  # fmt: skip
_OUTPUT = {"x": "U_x", "y": "U_y", "z": "u_z", "phi": "U2", "theta": "U3", "psi": "U4"}
#: The order of :func:`loop_analysis`: inner loops, then the outer ones (inner loops closed).
ANALYSIS_LOOPS = ("phi", "theta", "psi", "z", "x", "y")
_DERIVATIVES = ("error", "measurement")
_H = 1e-30  # complex step: no subtraction, so any tiny step is exact to rounding


def plant_rhs(state, u, vehicle: VehicleParams | None = None, disturbance=None) -> np.ndarray:
    """State derivative of eqs. (10)-(12), (16), (18)-(21) for one state, in NumPy.

    The same arithmetic as the engine's kernel (:func:`quadafc.model.dynamics.state_derivative`)
    but accepting complex arrays, for complex-step derivatives. ``state`` (12,), ``u`` (4,):
    U1..U4; ``disturbance`` (6,) accelerations, zero by default. Returns (12,).
    """
    vp = (vehicle or VehicleParams()).as_array()
    s = np.asarray(state)
    u1, u2, u3, u4 = np.asarray(u)
    d = np.zeros(6) if disturbance is None else np.asarray(disturbance)
    m, l, ixx, iyy, izz, g, kf, km, jr, k1, k2, k3, k4, k5, k6 = vp[:15]
    # eq. (21) inverted; a negative square is clipped to 0 as in the kernel.
    lo = 0.5 * (u1 / kf - u4 / km)
    hi = 0.5 * (u1 / kf + u4 / km)
    w2 = [0.5 * (lo - u3 / kf), 0.5 * (lo + u3 / kf), 0.5 * (hi + u2 / kf), 0.5 * (hi - u2 / kf)]
    w = [np.sqrt(v) if np.real(v) > 0 else 0.0 * v for v in w2]
    omega_r = w[0] + w[1] - w[2] - w[3]  # eq. (16)
    phi, theta, psi, p, q, r = s[3], s[4], s[5], s[9], s[10], s[11]
    sphi, cphi, sth, cth = np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta)
    spsi, cpsi = np.sin(psi), np.cos(psi)
    a = u1 / m
    out = np.empty(12, dtype=np.result_type(s, u1, d, float))
    out[:6] = s[6:]
    out[6] = a * (cphi * sth * cpsi + sphi * spsi) - k1 * s[6] + d[0]  # (10)
    out[7] = a * (cphi * sth * spsi - sphi * cpsi) - k2 * s[7] + d[1]  # (11)
    out[8] = a * cphi * cth - g - k3 * s[8] + d[2]  # (12)
    out[9] = d[3] + l / ixx * u2 - q * omega_r * jr / ixx + r * q * (iyy - izz) / ixx - k4 * p
    out[10] = d[4] + l / iyy * u3 + p * omega_r * jr / iyy + r * p * (izz - ixx) / iyy - k5 * q
    out[11] = d[5] + u4 / izz + p * q * (ixx - iyy) / izz - k6 * r  # (18)-(20)
    return out


def _complex_step(f, x0: np.ndarray) -> np.ndarray:
    """Jacobian of ``f`` at ``x0`` by complex step: Im f(x0 + i h e_j) / h."""
    x0 = np.asarray(x0, dtype=np.float64)
    cols = []
    for j in range(x0.size):
        x = x0.astype(np.complex128)
        x[j] += 1j * _H
        cols.append(np.imag(f(x)) / _H)
    return np.array(cols).T


def jacobians(
    state, u, vehicle: VehicleParams | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A = df/dx (12, 12), B = df/du (12, 4) and f(x0, u0) (12,) of the plant at (state, u)."""
    x0, u0 = np.asarray(state, float), np.asarray(u, float)
    a = _complex_step(lambda x: plant_rhs(x, u0, vehicle), x0)
    b = _complex_step(lambda v: plant_rhs(x0, v, vehicle), u0)
    return a, b, plant_rhs(x0, u0, vehicle)


def hover_trim(vehicle: VehicleParams | None = None, state=None) -> tuple[np.ndarray, np.ndarray]:
    """Hover: the given position and yaw (from ``state``, zero by default), level, at rest;
    U1 = m g, U2 = U3 = U4 = 0. Returns (state (12,), u (4,))."""
    vehicle = vehicle or VehicleParams()
    x0 = np.zeros(12)
    if state is not None:
        s = np.asarray(state, float)
        x0[[0, 1, 2, 5]] = s[[0, 1, 2, 5]]
    return x0, np.array([vehicle.hover_thrust, 0.0, 0.0, 0.0])


def _operating_point(vehicle: VehicleParams, at: Any) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(at, str):
        if at != "hover":
            raise ConfigError("at", at, '"hover", a state (12 numbers) or (state, u)')
        return hover_trim(vehicle)
    if isinstance(at, tuple) and len(at) == 2:
        try:
            x0, u0 = np.asarray(at[0], float), np.asarray(at[1], float)
        except (TypeError, ValueError):
            raise ConfigError("at", at, "a state of 12 numbers, or (state (12), u (4))") from None
    else:
        try:
            x0 = np.asarray(at, float)
        except (TypeError, ValueError):
            raise ConfigError("at", at, "a state of 12 numbers, or (state (12), u (4))") from None
        if x0.shape != (12,):
            raise ConfigError("at", at, "a state of 12 numbers, or (state (12), u (4))")
        # U1 that holds the height at this attitude; no moments.
        c = math.cos(x0[3]) * math.cos(x0[4]) if np.isfinite(x0[3:5]).all() else math.nan
        u0 = np.array([vehicle.hover_thrust / c if c > 1e-12 else math.inf, 0.0, 0.0, 0.0])
    if x0.shape != (12,) or u0.shape != (4,):
        raise ConfigError("at", at, "a state of 12 numbers, or (state (12), u (4))")
    if not (np.isfinite(x0).all() and np.isfinite(u0).all()):
        why = ("a state and input of finite numbers (and an attitude with cos(phi) cos(theta) "
               "> 0, where U1 can hold the height)")  # fmt: skip
        raise ConfigError("at", at, why)
    return x0, u0


def _check_scenario(scenario: Any, cascade: bool) -> Any:
    if scenario is None:
        from quadafc.scenario import Scenario

        scenario = Scenario()
    left_out = [n for n in ("actuators", "sensors") if getattr(scenario, n).enabled]
    if left_out:
        warnings.warn(
            f"linearize: the {' and '.join(left_out)} model is left out (ideal assumed)",
            QuadafcWarning,
            stacklevel=3,
        )
    if cascade and scenario.scheme != "pid":
        raise ConfigError(
            "scheme", scenario.scheme, '"pid" (the closed loop is the cascaded PID alone)'
        )
    return scenario


def linearize(scenario: Scenario | None = None, at: Any = "hover", *, closed_loop: bool = False):
    """The plant linearised at an operating point, as a ``control.StateSpace``.

    Parameters
    ----------
    scenario : Scenario, optional
        Its vehicle (and, with ``closed_loop``, its ``pid`` table); the default scenario
        when None.
    at : "hover", array (12,) or (state (12,), u (4,))
        ``"hover"``: level, at rest, U1 = m g. A state: U1 = m g / (cos phi cos theta),
        no moments (not an equilibrium unless level and at rest: A, B are the Jacobians
        there all the same; ``sys.f0`` holds f(x0, u0)). A pair: that state and input.
    closed_loop : bool
        Return :func:`closed_loop` instead (references to states, hover at the yaw of
        ``at``).

    Returns
    -------
    control.StateSpace with states and outputs x, y, z, phi, theta, psi, x_dot, ...,
    psi_dot (C = I, D = 0) and inputs U1..U4 (deviations from the operating point). The
    operating point is in ``sys.x0``, ``sys.u0``.
    """
    import control

    if closed_loop:
        if isinstance(at, str) and at != "hover":
            raise ConfigError("at", at, '"hover", a state (12 numbers) or (state, u)')
        vehicle = (scenario.vehicle if scenario is not None else None) or VehicleParams()
        psi = 0.0 if isinstance(at, str) else float(_operating_point(vehicle, at)[0][5])
        return _cascade(_check_scenario(scenario, cascade=True), None, psi)
    scenario = _check_scenario(scenario, cascade=False)
    x0, u0 = _operating_point(scenario.vehicle, at)
    a, b, f0 = jacobians(x0, u0, scenario.vehicle)
    sys = control.ss(a, b, np.eye(12), np.zeros((12, 4)), states=list(STATE_NAMES),
                     inputs=list(INPUT_NAMES), outputs=list(STATE_NAMES),
                     name="plant")  # fmt: skip
    sys.x0, sys.u0, sys.f0 = x0, u0, f0
    return sys


def _pid_block(cfg: Any, loop: str, derivative: str, output: str):
    """One PID loop as a StateSpace: inputs (set-point, measurement), output u, states
    (I, f): I' = Ki e, f' = D = N (Kd s - f), u = Kp e + I + D, s = e or -y."""
    import control

    g, n = cfg.gains[loop], cfg.filter_coefficient
    kp, ki, kd = g.kp, g.ki, g.kd
    ds_r = 1.0 if derivative == "error" else 0.0  # d s / d r
    ds_y = -1.0  # d s / d y, both forms
    a = np.array([[0.0, 0.0], [0.0, -n]])
    b = np.array([[ki, -ki], [n * kd * ds_r, n * kd * ds_y]])
    c = np.array([[1.0, -n]])
    d = np.array([[kp + n * kd * ds_r, -kp + n * kd * ds_y]])
    keep = [0, 1] if ki != 0.0 else [1]  # Ki = 0: I stays 0, an uncontrollable pole at 0
    return control.ss(a[np.ix_(keep, keep)], b[keep], c[:, keep], d,
                      inputs=[_SETPOINT[loop], loop], outputs=[output],
                      states=[[f"{loop}_I", f"{loop}_f"][k] for k in keep],
                      name=f"pid_{loop}")  # fmt: skip


def _attitude_law(m: float, g: float, uz, ux, uy, phi, theta, psi, psi_ref):
    """U1 and eqs. (26)-(27) (cascade.thrust_and_attitude), unclipped, complex-capable."""
    u1 = m * (g + uz) / (np.cos(phi) * np.cos(theta))
    k = m / u1
    return np.array([u1, k * (ux * np.sin(psi) - uy * np.cos(psi)),
                     k * (ux * np.cos(psi) + uy * np.sin(psi)), psi_ref])  # fmt: skip


def _mixer_block(scenario: Any, psi: float):
    """The thrust and attitude law linearised at the hover trim with yaw ``psi``."""
    import control

    cfg, v = scenario.pid, scenario.vehicle
    m = cfg.model_mass if cfg.model_mass is not None else v.mass
    g = cfg.model_gravity if cfg.model_gravity is not None else v.gravity
    uz0 = v.mass * v.gravity / m - g  # the z integrator's hover value: U1 = m_vehicle g
    p0 = np.array([uz0, 0.0, 0.0, 0.0, 0.0, psi, psi])
    jac = _complex_step(lambda p: _attitude_law(m, g, *p), p0)
    return control.ss(
        np.zeros((0, 0)), np.zeros((0, 7)), np.zeros((4, 0)), jac,
        inputs=["u_z", "U_x", "U_y", "phi", "theta", "psi", "psi_ref"],
        outputs=["U1", "phi_d", "theta_d", "psi_d"], name="thrust_attitude",
    )  # fmt: skip


def _assemble(scenario: Any, derivative: str, psi: float, cut=(), inputs=None, outputs=None):
    """Interconnect plant, mixer and PIDs by signal name (states: the plant's, then each
    PID's, named as in the blocks). Each signal in ``cut`` is taken
    from its producer (renamed ``<signal>_out``) so that it can be an external input."""
    import control

    plant = linearize(scenario, (hover_trim(scenario.vehicle, [0, 0, 0, 0, 0, psi] + [0] * 6)))
    blocks = [plant, _mixer_block(scenario, psi)]
    blocks += [_pid_block(scenario.pid, lp, derivative, _OUTPUT[lp]) for lp in LOOPS]
    for sig in cut:
        for i, blk in enumerate(blocks):
            if sig in blk.output_labels:
                names = [o + "_out" if o == sig else o for o in blk.output_labels]
                blocks[i] = control.ss(blk, outputs=names, inputs=blk.input_labels,
                                       states=blk.state_labels, name=blk.name)  # fmt: skip
    _state_names = [st for blk in blocks for st in blk.state_labels]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # unused signals of a cut loop
        return control.interconnect(
            blocks,
            inplist=list(inputs or REFERENCE_NAMES),
            outlist=list(outputs or STATE_NAMES),
            check_unused=False,
            inputs=list(inputs or REFERENCE_NAMES),
            outputs=list(outputs or STATE_NAMES),
            states=_state_names,
            name="closed_loop",
        )


def _derivative(scenario: Any, derivative: str | None) -> str:
    d = scenario.pid.derivative if derivative is None else derivative
    if d not in _DERIVATIVES:
        raise ConfigError("derivative", d, "error or measurement")
    return d


def closed_loop(scenario: Scenario | None = None, *, derivative: str | None = None,
                psi: float = 0.0):  # fmt: skip
    """The cascade about hover as a StateSpace from x_ref, y_ref, z_ref, psi_ref to the 12
    states (deviations from hover at yaw ``psi``); its states are the plant's and each
    loop's integrator and derivative filter (``x_I``, ``x_f``, ...). ``derivative``
    overrides ``scenario.pid.derivative``. Scheme ``pid`` only."""
    return _cascade(_check_scenario(scenario, cascade=True), derivative, psi)


def _cascade(scenario: Any, derivative: str | None, psi: float):
    return _assemble(scenario, _derivative(scenario, derivative), psi)


def loop_transfer(scenario: Scenario | None = None, loop: str = "x", *,
                  derivative: str | None = None):  # fmt: skip
    """Open-loop transfer function L(s) of one loop, broken at its PID's output (U_x, U_y,
    u_z, U2, U3, U4), sign such that the loop closes as L / (1 + L). phi and theta alone
    (the outer x, y loops open); z, psi and the outer x, y loops with every other loop
    closed (at hover they decouple: x sees the closed theta loop, y the phi loop). For an
    inner loop L is C(s) G(s) whichever ``derivative``; for x and y it contains the closed
    attitude loop, which does depend on it."""
    import control

    scenario = _check_scenario(scenario, cascade=True)
    if loop not in LOOPS:
        raise ConfigError("loop", loop, "one of " + ", ".join(LOOPS))
    sig = _OUTPUT[loop]
    # An inner loop alone: its set-point from the outer loop is cut (held at 0).
    cut = [sig, _SETPOINT[loop]] if loop in ("phi", "theta") else [sig]
    sys = _assemble(scenario, _derivative(scenario, derivative), 0.0, cut=cut,
                    inputs=[sig], outputs=[sig + "_out"])  # fmt: skip
    tf = control.ss2tf(_structural_reduction(-sys))
    num, den = (np.atleast_1d(np.squeeze(v)) for v in (tf.num[0][0], tf.den[0][0]))
    num = np.where(np.abs(num) < 1e-9 * np.abs(num).max(), 0.0, num)  # ss2tf's rounding
    return control.tf(np.trim_zeros(num, "f"), den, name=f"L_{loop}")


def _structural_reduction(sys):
    """Drop the states that no input reaches or that reach no output through nonzero
    entries of A, B, C: at hover the axes decouple exactly (the Jacobians' zeros are exact),
    so this leaves the loop's own chain, a minimal realisation without slycot's minreal."""
    import control

    a, b, c = (np.asarray(m) != 0 for m in (sys.A, sys.B, sys.C))

    def closure(seed, adj):
        seen = set(np.flatnonzero(seed))
        todo = list(seen)
        while todo:
            j = todo.pop()
            for i in np.flatnonzero(adj[:, j]):
                if i not in seen:
                    seen.add(i)
                    todo.append(i)
        return seen

    keep = sorted(closure(b.any(axis=1), a) & closure(c.any(axis=0), a.T))
    ix = np.ix_(keep, keep)
    return control.ss(sys.A[ix], sys.B[keep], sys.C[:, keep], sys.D, inputs=sys.input_labels,
                      outputs=sys.output_labels,
                      states=[sys.state_labels[k] for k in keep])  # fmt: skip


def _setpoint_response(scenario: Any, loop: str, derivative: str):
    """Closed loop from the loop's set-point (phi_d for phi, ...) to its variable."""
    sp = _SETPOINT[loop]
    cut = [sp] if sp.endswith("_d") else []
    return _structural_reduction(
        _assemble(scenario, derivative, 0.0, cut=cut, inputs=[sp], outputs=[loop])
    )


def margins(loop_tf) -> dict[str, float]:
    """Gain margin (ratio and dB) at the phase crossover wpc [rad/s], phase margin [deg] at
    the gain crossover wgc [rad/s] and stability margin (distance of L(jw) to -1) of an
    open loop, from ``control.stability_margins``; inf where there is no crossover."""
    import control

    gm, pm, sm, wpc, wgc, _ = control.stability_margins(loop_tf)
    return {
        "gm": float(gm),
        "gm_db": 20 * math.log10(gm) if 0 < gm < math.inf else math.copysign(math.inf, gm),
        "pm_deg": float(pm),
        "wpc": float(wpc),
        "wgc": float(wgc),
        "sm": float(sm),
    }


@dataclass
class LoopAnalysis:
    """What :func:`loop_analysis` found: one row per loop and derivative form, the
    closed-loop poles of the whole cascade per derivative form, and the files written."""

    rows: list[dict[str, Any]]
    poles: dict[str, np.ndarray]
    files: list[Path] = field(default_factory=list)

    def stable(self, derivative: str) -> bool:
        return bool(np.all(self.poles[derivative].real < 0))

    def markdown(self) -> str:
        head = ("| loop | D on | GM [dB] | at [rad/s] | PM [deg] | at [rad/s] | "
                "Nyquist N | bandwidth [rad/s] | closed loop stable |")  # fmt: skip
        lines = [head, "|" + "---|" * 9]
        for r in self.rows:
            lines.append(
                f"| {r['loop']} | {r['derivative']} | {_g(r['gm_db'])} | {_g(r['wpc'])} | "
                f"{_g(r['pm_deg'])} | {_g(r['wgc'])} | {r['encirclements']} | "
                f"{_g(r['bandwidth'])} | {'yes' if r['stable'] else 'no'} |"
            )
        lines += ["", _TABLE_NOTE]
        lines += ["", "| D on | closed-loop poles, largest real part first | stable |",
                  "|---|---|---|"]  # fmt: skip
        for d, p in self.poles.items():
            top = sorted(p, key=lambda z: -z.real)[:6]
            txt = ", ".join(_pole(z) for z in top if z.imag >= 0)
            lines.append(f"| {d} | {txt}, ... | {'yes' if self.stable(d) else 'no'} |")
        return "\n".join(lines) + "\n"


_TABLE_NOTE = (
    "GM < 0 dB: the loop is conditionally stable and the margin is a gain *reduction*; "
    "a loop whose closed loop is unstable has a negative PM here and no stability margin "
    "(loops.csv: sm NaN); "
    "Nyquist N: clockwise encirclements of -1 (no L has poles in the right half plane, so N "
    "is the number of unstable closed-loop poles); bandwidth: -3 dB of the closed loop from "
    "the loop's set-point to its variable."
)


def _g(v: float) -> str:
    return "inf" if v == math.inf else ("-inf" if v == -math.inf else f"{v:.3g}")


def _pole(z: complex) -> str:
    return f"{z.real:.4g}" if abs(z.imag) < 1e-9 else f"{z.real:.4g} ± {abs(z.imag):.4g}j"


@contextlib.contextmanager
def _numerically(scenario: Any, loop: str | None) -> Iterator[None]:
    """Turn the linear algebra failing on extreme gains (kp = 1e300 makes the loop's
    matrices overflow) into a :class:`ConfigError` naming the loop's gains."""
    try:
        with np.errstate(over="ignore", invalid="ignore"):
            yield
    except (np.linalg.LinAlgError, ValueError, ZeroDivisionError, OverflowError) as e:
        if isinstance(e, ConfigError):
            raise
        field = "pid.gains" if loop is None else f"pid.gains.{loop}"
        g = scenario.pid.gains.get(loop) if loop is not None else None
        value = {"kp": g.kp, "ki": g.ki, "kd": g.kd} if g is not None else "the gains"
        why = ("gains (with the vehicle) whose loop the linear analysis can compute (its "
               f"matrices are not finite: {type(e).__name__})")  # fmt: skip
        raise ConfigError(field, value, why) from None


def loop_analysis(scenario: Scenario | None = None, out: str | Path | None = None,
                  *, figures: bool = True) -> LoopAnalysis:  # fmt: skip
    """Per loop (phi, theta, psi, z; x, y with the inner loops closed) and for both
    ``pid.derivative`` forms: L(s), margins, the closed-loop bandwidth from the loop's
    set-point, whether the loop's closed loop is stable; and the whole cascade's poles.
    With ``out``: ``loops.csv``, ``loops.md``, ``poles.csv`` and, with ``figures``, a
    Bode and Nyquist figure per loop (``loop_<name>.png``) and the pole map
    (``poles.png``)."""
    import control

    scenario = _check_scenario(scenario, cascade=True)
    rows: list[dict[str, Any]] = []
    tfs: dict[tuple[str, str], Any] = {}
    for loop in ANALYSIS_LOOPS:
        for d in _DERIVATIVES:
            with _numerically(scenario, loop):
                lt = loop_transfer(scenario, loop, derivative=d)
                tfs[loop, d] = lt
                t = _setpoint_response(scenario, loop, d)
                stable = bool(np.all(control.poles(t).real < 0))
                bw = float(control.bandwidth(t)) if stable else math.nan
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    nq = control.nyquist_response(lt)
                m = margins(lt)
                if not stable:  # |1 + L|'s minimum measures the distance to instability, and an
                    m["sm"] = math.nan  # unstable loop has none (GM, PM keep their signs)
                row = {"loop": loop, "derivative": d, **m, "bandwidth": bw,
                       "encirclements": int(nq.count), "stable": stable}  # fmt: skip
            rows.append(row)
    with _numerically(scenario, None):
        poles = {d: control.poles(closed_loop(scenario, derivative=d)) for d in _DERIVATIVES}
    res = LoopAnalysis(rows, poles)
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        with open(out / "loops.csv", "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        with open(out / "poles.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["derivative", "real", "imag"])
            for d, p in poles.items():
                w.writerows([d, f"{z.real:.10g}", f"{z.imag:.10g}"] for z in p)
        (out / "loops.md").write_text(res.markdown())
        res.files += [out / "loops.csv", out / "poles.csv", out / "loops.md"]
        if figures:
            res.files += _figures(tfs, res, out)
    return res


_COLORS = {"error": "tab:blue", "measurement": "tab:red"}


def _figures(tfs: dict, res: LoopAnalysis, out: Path) -> list[Path]:
    import control
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    w = np.logspace(-2, 3, 800)
    for loop in ANALYSIS_LOOPS:
        fig = plt.figure(figsize=(12, 5.5))
        ax_m = fig.add_subplot(2, 2, 1)
        ax_p = fig.add_subplot(2, 2, 3, sharex=ax_m)
        ax_n = fig.add_subplot(1, 2, 2)
        for d in _DERIVATIVES:
            lt = tfs[loop, d]
            row = next(r for r in res.rows if r["loop"] == loop and r["derivative"] == d)
            resp = control.frequency_response(lt, w)
            mag = np.abs(resp.complex).ravel()
            ph = np.degrees(np.unwrap(np.angle(resp.complex).ravel()))
            # unwrap from the low-frequency end and put it in (-360, 0] there
            ph -= 360.0 * math.ceil(ph[0] / 360.0)
            lab = (f"D on {d}: GM {_g(row['gm_db'])} dB, PM {_g(row['pm_deg'])} deg"
                   f" at {_g(row['wgc'])} rad/s")  # fmt: skip
            ls = "-" if d == "error" else "--"
            ax_m.semilogx(w, 20 * np.log10(mag), ls, color=_COLORS[d], label=lab)
            ax_p.semilogx(w, ph, ls, color=_COLORS[d])
            if math.isfinite(row["wgc"]):
                ax_m.axvline(row["wgc"], color=_COLORS[d], lw=0.6, ls=":")
                ax_p.axvline(row["wgc"], color=_COLORS[d], lw=0.6, ls=":")
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                nq = control.nyquist_response(lt, omega_num=4000)
            z = np.asarray(nq.response).ravel()
            ax_n.plot(z.real, z.imag, ls, color=_COLORS[d], label=f"D on {d}")
            ax_n.plot(z.real, -z.imag, ls, color=_COLORS[d], alpha=0.35)
        ax_m.axhline(0, color="k", lw=0.6)
        ax_p.axhline(-180, color="k", lw=0.6)
        ax_m.set_ylabel("|L(jw)| [dB]")
        ax_p.set_ylabel("phase of L [deg]")
        ax_p.set_xlabel("w [rad/s]")
        ax_m.legend(fontsize=8, loc="lower left")
        ax_m.grid(True, which="both", alpha=0.3)
        ax_p.grid(True, which="both", alpha=0.3)
        ax_n.plot([-1], [0], "k+", ms=12, mew=2)
        th = np.linspace(0, 2 * np.pi, 200)
        ax_n.plot(np.cos(th), np.sin(th), color="0.7", lw=0.6)
        ax_n.set_xlim(-4, 2)
        ax_n.set_ylim(-3, 3)
        ax_n.set_aspect("equal")
        ax_n.set_xlabel("Re L")
        ax_n.set_ylabel("Im L")
        ax_n.set_title("Nyquist (zoomed on -1; faint: w < 0)")
        ax_n.legend(fontsize=8, loc="upper left")
        ax_n.grid(True, alpha=0.3)
        where = "broken at " + _OUTPUT[loop]
        where += {"x": ", theta loop closed", "y": ", phi loop closed",
                  "phi": ", y loop open", "theta": ", x loop open"}.get(loop, "")  # fmt: skip
        fig.suptitle(f"Loop {loop}: L(s) {where} (Table 4 gains, hover)")
        fig.tight_layout()
        path = out / f"loop_{loop}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        files.append(path)
    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    for ax, zoom in zip(axes, (False, True), strict=True):
        for d in _DERIVATIVES:
            p = res.poles[d]
            mk = "o" if d == "error" else "x"
            ax.plot(p.real, p.imag, mk, color=_COLORS[d], mfc="none",
                    label=f"D on {d} ({'stable' if res.stable(d) else 'unstable'})")  # fmt: skip
        ax.axvline(0, color="k", lw=0.6)
        ax.grid(True, alpha=0.3)
        ax.set_xlabel("Re s [1/s]")
        ax.set_ylabel("Im s [rad/s]")
        if zoom:
            ax.set_xlim(-6, 2)
            ax.set_ylim(-6, 6)
            ax.set_title("near the imaginary axis")
        else:
            ax.set_xscale("symlog", linthresh=1.0)
            ax.set_xlim(-300, 3)
            ax.set_title("all poles (symlog real axis)")
        ax.legend(fontsize=8)
    fig.suptitle("Closed-loop poles of the linearised cascade about hover")
    fig.tight_layout()
    path = out / "poles.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    files.append(path)
    return files
