"""The engines: order of accuracy, agreement with solve_ivp, batching, determinism,
divergence handling and the controller interface."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ConstantInput
from scipy.integrate import solve_ivp

from quadafc import (
    CascadePIDConfig,
    ConfigError,
    DivergenceCriteria,
    MinimumJerk,
    Pulse,
    Scenario,
    SimulationDiverged,
    Sine,
    StepReference,
    VehicleParams,
    paper_disturbance,
    simulate,
)
from quadafc.model import state_derivative
from quadafc.signals.disturbances import evaluate as disturbance_at

P = VehicleParams()
U_SMOOTH = (P.mass * P.gravity * 1.05, 2e-3, -1e-3, 5e-5)
SINE = (Sine(amplitude=0.5, frequency=0.7, channels=("x", "phi", "psi")),)


def _exact_final_state(x0, duration):
    def f(t, x):
        d = disturbance_at(SINE, np.array([t]))
        return state_derivative(x[None, :], np.array([U_SMOOTH]), P, d)[0]

    sol = solve_ivp(f, (0, duration), x0, method="DOP853", rtol=1e-13, atol=1e-13)
    return sol.y[:, -1]


def test_rk4_converges_at_fourth_order():
    x0 = np.array([0, 0, 0, 0.05, -0.03, 0.1, 0.2, 0, 0.1, 0.4, -0.3, 0.8])
    duration = 2.0
    exact = _exact_final_state(x0, duration)
    errors = []
    dts = (0.04, 0.02, 0.01)
    for dt in dts:
        scn = Scenario(
            initial_state=tuple(x0),
            duration=duration,
            dt=dt,
            disturbances=SINE,
            pid=CascadePIDConfig(filter_coefficient=10.0),
        )
        r = simulate(scn, controller=ConstantInput(U_SMOOTH))
        errors.append(np.max(np.abs(r.state[0, -1] - exact)))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 3.7) & (orders < 4.3)), (errors, orders)


def test_fixed_step_matches_solve_ivp_on_smooth_pid_scenario():
    """PID, sine disturbance, minimum-jerk reference: the discrete 1 kHz controller with RK4
    and the continuous closed loop under RK45 (rtol 1e-3) agree over the whole state."""
    scn = Scenario(disturbances=paper_disturbance("sine"), reference=MinimumJerk(duration=5.0))
    fixed, ivp = simulate(scn), simulate(scn, engine="ivp")
    assert ivp.outcomes[0] == fixed.outcomes[0] == "completed"
    rms = np.sqrt(np.mean((fixed.state[0] - ivp.state[0]) ** 2))
    assert rms < 1e-3, rms


def test_fixed_step_matches_solve_ivp_on_paper_step_scenario():
    """The paper's raw 1 m steps: the derivative kick (N = 100, 10 ms) makes the angular
    rates of a discrete and a continuous controller differ by up to ~2 rad/s in the first
    50 ms (docs/paper-notes.md), so the whole-state comparison starts after 1 s; the
    outputs the paper reports (x, y, z, psi) agree over the whole run."""
    scn = Scenario(disturbances=paper_disturbance("sine"))
    fixed, ivp = simulate(scn), simulate(scn, engine="ivp")
    diff = fixed.state[0] - ivp.state[0]
    assert np.sqrt(np.mean(diff[:, [0, 1, 2, 5]] ** 2)) < 1e-3
    assert np.sqrt(np.mean(diff[fixed.t >= 1.0] ** 2)) < 1e-3


def _varied_batch():
    return [
        Scenario(name="a"),
        Scenario(name="b", disturbances=paper_disturbance("sine")),
        Scenario(name="c", disturbances=paper_disturbance("pulse"), vehicle=P.replace(mass=0.8)),
        Scenario(name="d", reference=StepReference(-1, 2, 0.5, 0.2), disturbances=SINE),
        Scenario(name="e", pid=CascadePIDConfig(filter_coefficient=50.0)),
    ]


def test_batch_equals_single_runs():
    batch = _varied_batch()
    rb = simulate(batch)
    for i, s in enumerate(batch):
        r1 = simulate(s)
        for name in ("state", "u", "accel", "reference", "disturbance", "rotor_speed"):
            np.testing.assert_allclose(
                getattr(rb, name)[i], getattr(r1, name)[0], rtol=0, atol=1e-12
            )


def test_same_input_same_bits():
    batch = _varied_batch()
    a, b = simulate(batch), simulate(batch)
    assert np.array_equal(a.state, b.state) and np.array_equal(a.u, b.u)


def test_python_engine_equals_compiled_engine():
    scn = Scenario(disturbances=paper_disturbance("pulse"), duration=5.0)
    c = simulate(scn, engine="compiled")
    p = simulate(scn, engine="python")
    # Same kernels, compiled in two contexts: fastmath reassociation may order sums
    # differently (~1e-16 relative per operation), which the closed loop carries along.
    for name in ("state", "u", "accel", "reference", "disturbance", "rotor_speed"):
        np.testing.assert_allclose(getattr(c, name), getattr(p, name), rtol=1e-9, atol=1e-12)
    assert c.clipped_rotors[0] == p.clipped_rotors[0]


def test_control_sample_time_holds_inputs():
    scn = Scenario(duration=1.0, control_dt=0.005)
    r = simulate(scn)
    u = r.u[0]
    blocks = u[:1000].reshape(200, 5, 4)
    assert np.all(blocks == blocks[:, :1, :])
    assert not np.all(u[0] == u[5])


def test_divergence_stops_and_reports_without_nan():
    huge = (Pulse(amplitude=500.0, period=1.0, width=50.0, start_time=0.2, channels=("phi",)),)
    scn = Scenario(disturbances=huge, duration=5.0)
    r = simulate(scn)
    assert r.outcomes[0] == "diverged"
    div = r.divergences[0]
    assert 0.2 < div.time < 5.0
    assert abs(div.state[3]) > np.pi / 2 or not np.all(np.isfinite(div.state))
    assert np.all(np.isfinite(r.state)) and np.all(np.isfinite(r.u))
    assert r.n_valid[0] < r.t.size
    df = r.to_dataframe()
    assert len(df) == r.n_valid[0] and np.isfinite(df.to_numpy()).all()
    m = r.metrics()
    assert m["outcome"] == "diverged" and m["axes"] is None
    with pytest.raises(SimulationDiverged, match="diverged at t ="):
        simulate(scn, raise_on_divergence=True)


def test_user_bound_triggers_divergence():
    scn = Scenario(divergence=DivergenceCriteria(max_position=0.5), duration=3.0)
    r = simulate(scn)
    assert r.outcomes[0] == "diverged"
    assert 0.0 < r.divergences[0].time < 3.0


def test_divergence_in_one_lane_leaves_the_others():
    bad = Scenario(disturbances=(Pulse(500.0, 1.0, 50.0, 0.2, ("phi",)),), duration=3.0)
    good = Scenario(duration=3.0)
    for engine in ("compiled", "python"):
        r = simulate([good, bad, good], engine=engine)
        assert [o.value for o in r.outcomes] == ["completed", "diverged", "completed"]
        np.testing.assert_array_equal(r.state[0], r.state[2])


def test_batch_must_share_timing():
    with pytest.raises(ConfigError, match=r"scenarios\[1\]\.dt"):
        simulate([Scenario(), Scenario(dt=0.002)])


def test_user_controller_with_wrong_output_shape_is_told():
    class Bad:
        def init(self, batch):
            return np.zeros((batch, 0))

        def step(self, state, obs):
            return np.zeros(3), state

    with pytest.raises(TypeError, match=r"Bad\.step returned u of shape \(3,\)"):
        simulate(Scenario(duration=0.01), controller=Bad())


def test_observation_accel_is_the_measurement_before_the_new_command():
    seen = []

    class Spy(ConstantInput):
        def step(self, state, obs):
            seen.append((obs.t, obs.accel.copy(), obs.u_prev.copy()))
            return super().step(state, obs)

    hover = (P.mass * P.gravity, 0, 0, 0)
    simulate(Scenario(duration=0.01, vehicle=P), controller=Spy(hover))
    t0, acc0, u0 = seen[0]
    assert t0 == 0 and np.all(u0 == 0) and acc0[0, 2] == pytest.approx(-P.gravity)
    _, acc1, u1 = seen[1]
    np.testing.assert_allclose(u1[0], hover)
    assert abs(acc1[0, 2]) < 1e-9  # hovering after the first command
