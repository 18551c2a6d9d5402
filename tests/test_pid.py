"""The PID loop and the cascade against linear theory (python-control as oracle)."""

from __future__ import annotations

import control
import numpy as np
import pytest

from quadafc import CascadePIDConfig, Scenario, StepReference, VehicleParams, simulate

P = VehicleParams()
TS = 1e-3


def _discrete_pid(kp, ki, kd, n, ts):
    """Simulink discrete PID, forward Euler for I and for the derivative filter:
    C(z) = Kp + Ki Ts/(z-1) + Kd N (z-1)/(z-1+N Ts). Built as a sum of state-space parts:
    multiplying polynomials with roots near z = 1 loses ~1e-6 to conditioning."""
    z = control.tf([1, 0], [1], ts)
    p = control.ss(control.tf([kp], [1], ts))
    return p + control.ss(ki * ts / (z - 1)) + control.ss(kd * n * (z - 1) / (z - 1 + n * ts))


def test_z_loop_matches_discrete_linearisation():
    """With x = y = psi = 0 set-points the attitude stays zero and z'' = u_z - k3 z' exactly
    (U1 cancels gravity and the cos terms), so the closed loop is linear: ZOH plant
    1/(s(s+k3)) with the discrete PID. python-control gives the reference response."""
    g = CascadePIDConfig().gains["z"]
    scn = Scenario(reference=StepReference(0, 0, 1, 0), duration=10.0, dt=TS)
    r = simulate(scn)
    assert np.max(np.abs(r.state[0, :, 3:6])) == 0.0
    plant = control.c2d(control.ss(control.tf([1], [1, P.k3, 0])), TS, "zoh")
    loop = control.feedback(_discrete_pid(g.kp, g.ki, g.kd, 100.0, TS) * plant, 1)
    t = r.t
    _, y = control.step_response(loop, T=t)
    # RK4 at 1 ms against the exact ZOH discretisation: agreement to integration error.
    np.testing.assert_allclose(r.state[0, :, 2], y, rtol=0, atol=1e-10)


def test_z_loop_close_to_continuous_linearisation():
    """The same loop against the continuous-time PID (the paper's ode45 model): the 1 ms
    discretisation changes the response by far less than its 25 % overshoot."""
    g = CascadePIDConfig().gains["z"]
    scn = Scenario(reference=StepReference(0, 0, 1, 0), duration=10.0)
    r = simulate(scn)
    s = control.tf("s")
    c = g.kp + g.ki / s + g.kd * 100 * s / (s + 100)
    loop = control.feedback(c * control.tf([1], [1, P.k3, 0]), 1)
    _, y = control.step_response(loop, T=r.t)
    assert np.max(np.abs(r.state[0, :, 2] - y)) < 5e-3


def _x_loop_poles(derivative: str) -> np.ndarray:
    """Poles of the linearised x cascade about hover (psi = 0, U1 = m g):
    x'' = g theta - k1 x', theta'' = (l/Iyy) U3 - k5 theta', theta_d = U_x / g."""
    s = control.tf("s")
    n = 100.0
    gx, gt = CascadePIDConfig().gains["x"], CascadePIDConfig().gains["theta"]
    att = control.tf([P.arm_length / P.iyy], [1, P.k5, 0])
    dfilt = n * s / (s + n)
    if derivative == "error":
        inner = control.feedback((gt.kp + gt.kd * dfilt) * att, 1)
    else:  # D on the measurement: a rate feedback inside, P on the error
        inner = control.feedback(gt.kp * control.feedback(att, gt.kd * dfilt), 1)
    x_plant = control.tf([P.gravity], [1, P.k1, 0])
    outer = (gx.kp + gx.kd * dfilt) * (1 / P.gravity) * inner * x_plant
    return control.poles(control.feedback(outer, 1))


def test_table4_cascade_is_stable_only_with_derivative_of_error():
    """With Table 4 gains the x/y cascade is stable when the attitude loop
    differentiates the error, unstable when it differentiates the measurement."""
    assert np.all(_x_loop_poles("error").real < 0)
    assert np.any(_x_loop_poles("measurement").real > 0)
    # The nonlinear simulation agrees.
    ok = simulate(Scenario(duration=20.0))
    assert ok.outcomes[0] == "completed"
    assert abs(ok.state[0, -1, 0] - 1.0) < 0.01
    bad = simulate(Scenario(duration=20.0, pid=CascadePIDConfig(derivative="measurement")))
    if bad.outcomes[0] == "completed":
        assert np.max(np.abs(bad.state[0, -2000:, 0] - 1.0)) > 1.0
    else:
        assert bad.outcomes[0] == "diverged"


def test_anti_windup_clamps_the_integrator():
    lim = {"z": (-2.0, 2.0)}
    base = Scenario(duration=6.0, reference=StepReference(0, 0, 3, 0))
    wound = simulate(base.replace(pid=CascadePIDConfig(output_limits=lim)))
    clamped = simulate(base.replace(pid=CascadePIDConfig(output_limits=lim, anti_windup=True)))
    z_w, z_c = wound.state[0, :, 2], clamped.state[0, :, 2]
    # Without clamping the integrator winds up during saturation and overshoots more.
    assert z_w.max() - 3 > (z_c.max() - 3) + 0.05
    # Saturation really happened: U1 stays within m (g +- 2) / cos... at the limits.
    u1 = clamped.u[0, :, 0]
    assert u1.max() == pytest.approx(P.mass * (P.gravity + 2.0), rel=1e-9)


def test_derivative_filter_stability_is_checked():
    from quadafc import ConfigError

    with pytest.raises(ConfigError, match=r"pid\.filter_coefficient"):
        Scenario(pid=CascadePIDConfig(filter_coefficient=100.0), dt=0.01, control_dt=0.03)
