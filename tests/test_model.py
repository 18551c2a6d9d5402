"""Physics invariants of the plant, eqs. (10)-(21)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ConstantInput

from quadafc import Scenario, StepReference, VehicleParams, simulate
from quadafc.model import rotor_speeds, state_derivative
from quadafc.model.dynamics import _rotor_speed_squares

P = VehicleParams()


def test_hover_is_an_equilibrium_of_the_plant():
    x = np.zeros((1, 12))
    f = state_derivative(x, np.array([[P.mass * P.gravity, 0, 0, 0]]), P)
    assert np.max(np.abs(f)) < 1e-12


def test_closed_loop_hover_holds():
    # Set-point at the start pose: U1 = m g exactly, nothing else moves.
    scn = Scenario(reference=StepReference(0, 0, 0, 0), duration=5.0)
    r = simulate(scn)
    assert r.outcomes[0] == "completed"
    assert np.max(np.abs(r.state)) < 1e-12


def test_free_fall_matches_g_t2_over_2():
    v = P.replace(k1=0, k2=0, k3=0)
    scn = Scenario(vehicle=v, duration=2.0, dt=0.01)
    r = simulate(scn, controller=ConstantInput((0, 0, 0, 0)))
    t = r.t
    # RK4 integrates a quadratic exactly, so only rounding remains.
    np.testing.assert_allclose(r.state[0, :, 2], -0.5 * P.gravity * t**2, rtol=0, atol=1e-10)
    np.testing.assert_allclose(r.state[0, :, 8], -P.gravity * t, rtol=0, atol=1e-10)


def test_axisymmetric_torque_free_rates():
    """Ixx = Iyy, no friction, no input: psi_dot and p^2 + q^2 stay constant (Euler's
    equations of an axisymmetric body; p and q precess at r (Izz - I)/I)."""
    v = P.replace(k4=0, k5=0, k6=0)
    assert v.ixx == v.iyy
    x0 = (0, 0, 0, 0, 0, 0, 0, 0, 0, 0.3, -0.2, 1.5)
    scn = Scenario(vehicle=v, initial_state=x0, duration=2.0, dt=1e-3)
    r = simulate(scn, controller=ConstantInput((0, 0, 0, 0)))
    p, q, rr = r.state[0, :, 9], r.state[0, :, 10], r.state[0, :, 11]
    np.testing.assert_allclose(rr, 1.5, rtol=0, atol=1e-12)
    np.testing.assert_allclose(p**2 + q**2, 0.3**2 + 0.2**2, rtol=1e-10)
    # ... and they really do precess (the test would be vacuous otherwise).
    assert np.ptp(p) > 0.2


def test_rotor_speed_inverse_matches_eq21_solve():
    rng = np.random.default_rng(7)
    kf, km = P.thrust_coeff, P.moment_coeff
    a = np.array([[kf, kf, kf, kf], [0, 0, kf, -kf], [-kf, kf, 0, 0], [-km, -km, km, km]])
    for _ in range(50):
        w2 = rng.uniform(1e5, 5e6, 4)
        u = a @ w2
        got = rotor_speeds(u[None, :], P)[0]
        np.testing.assert_allclose(got**2, np.linalg.solve(a, u), rtol=1e-9)
        np.testing.assert_allclose(got**2, w2, rtol=1e-9)


def test_negative_rotor_speed_squares_are_clipped_and_counted():
    w2 = np.empty(4)
    # U1 = 0 with a roll input needs omega_4^2 < 0; add a pitch input and omega_1^2 < 0 too.
    assert _rotor_speed_squares(0.0, 1.0, 0.0, 0.0, P.as_array(), w2) == 1
    assert _rotor_speed_squares(0.0, 1.0, 1.0, 0.0, P.as_array(), w2) == 2
    assert np.all(w2 >= 0)


def test_gyroscopic_term_follows_eq_18_19():
    # Rotors 1, 2 faster than 3, 4 (yaw input) -> omega_r > 0; with theta_dot = 0.5 eq. (18)
    # gives phi'' = -theta_dot Jr omega_r / Ixx (all other terms zero).
    u = np.array([[P.mass * P.gravity, 0, 0, -1e-3]])
    w = rotor_speeds(u, P)[0]
    omega_r = w[0] + w[1] - w[2] - w[3]
    assert omega_r > 0
    x = np.zeros((1, 12))
    x[0, 10] = 0.5
    v = P.replace(k5=0)
    f = state_derivative(x, u, v)
    assert f[0, 9] == pytest.approx(-0.5 * v.rotor_inertia * omega_r / v.ixx, rel=1e-12)
