"""Disturbance sources (Simulink semantics) and references."""

from __future__ import annotations

import numpy as np
import pytest

from quadafc import ConfigError, MinimumJerk, Pulse, Sine, Step, StepReference, Waypoints
from quadafc.signals.disturbances import evaluate as dist
from quadafc.signals.references import evaluate as ref


def test_paper_pulse_is_on_from_1_to_1_6_every_2_s():
    """Simulink's Pulse Generator: amplitude 1, period 2 s, width 30 %, delay 1 s is 1 on
    [1, 1.6), [3, 3.6), ... and 0 elsewhere, 0 before t = 1 s."""
    t = np.arange(0, 20001) * 1e-3
    d = dist([Pulse(1.0, 2.0, 30.0, 1.0, ("z",))], t)[:, 2]
    k = np.arange(t.size)
    expected = ((k >= 1000) & (((k - 1000) % 2000) < 600)).astype(float)
    np.testing.assert_array_equal(d, expected)


def test_sine_units_and_channels():
    t = np.linspace(0, 3, 301)
    hz = dist([Sine(2.0, 1.0, "Hz", 0.3, 0.5, ("x", "psi"))], t)
    rad = dist([Sine(2.0, 1.0, "rad/s", 0.0, 0.0, ("theta",))], t)
    np.testing.assert_allclose(hz[:, 0], 2 * np.sin(2 * np.pi * t + 0.3) + 0.5, atol=1e-14)
    np.testing.assert_array_equal(hz[:, 0], hz[:, 5])
    assert np.all(hz[:, 1:5] == 0)
    np.testing.assert_allclose(rad[:, 4], 2 * np.sin(t), atol=1e-14)


def test_components_sum_per_channel():
    t = np.array([0.0, 0.5, 1.0, 2.0])
    d = dist([Step(2.0, 1.0, ("z",)), Sine(1.0, 0.25, "Hz", 0, 0, ("z", "y"))], t)
    np.testing.assert_allclose(d[:, 2], (t >= 1) * 2.0 + np.sin(np.pi / 2 * t), atol=1e-14)


@pytest.mark.parametrize(
    "make,field",
    [
        (lambda: Pulse(width=0), "disturbance.width"),
        (lambda: Pulse(width=120), "disturbance.width"),
        (lambda: Pulse(period=-1), "disturbance.period"),
        (lambda: Sine(unit="deg"), "disturbance.unit"),
        (lambda: Sine(channels=("w",)), "disturbance.channels"),
        (lambda: Sine(channels=()), "disturbance.channels"),
    ],
)
def test_bad_disturbances_name_the_field(make, field):
    with pytest.raises(ConfigError) as e:
        make()
    assert e.value.field == field


def test_minimum_jerk_boundary_conditions():
    mj = MinimumJerk(x=2.0, y=-1.0, z=1.0, psi=0.1, duration=4.0, start_time=1.0)
    h = 1e-3
    t = np.arange(0, 7, h)
    r = ref(mj, t)
    assert np.all(r[t <= 1.0] == 0)
    np.testing.assert_allclose(r[t >= 5.0], np.tile([2.0, -1.0, 1.0, 0.1], (np.sum(t >= 5.0), 1)))
    v = np.gradient(r[:, 0], h)
    a = np.gradient(v, h)
    i0, i1 = np.searchsorted(t, [1.0, 5.0])
    assert abs(v[i0]) < 1e-3 and abs(v[i1]) < 1e-3 and abs(a[i0]) < 0.05 and abs(a[i1]) < 0.05
    # Peak velocity of the quintic is 15/8 * distance / duration.
    assert v.max() == pytest.approx(15 / 8 * 2.0 / 4.0, rel=1e-4)


def test_step_and_waypoint_references():
    t = np.array([0.0, 0.99, 1.0, 2.5, 3.0, 10.0])
    s = ref(StepReference(1, 2, 3, 0.1, start_time=1.0), t)
    np.testing.assert_array_equal(s[:2], 0)
    np.testing.assert_array_equal(s[2:], np.tile([1, 2, 3, 0.1], (4, 1)))
    w = Waypoints(((1.0, 1, 0, 1, 0), (3.0, 1, 1, 1, 0)), interpolation="hold")
    got = ref(w, t)
    assert np.all(got[0] == 0) and np.all(got[2] == [1, 0, 1, 0]) and np.all(got[4] == [1, 1, 1, 0])
    wm = Waypoints(((2.0, 1, 0, 1, 0), (4.0, 1, 1, 1, 0)), interpolation="min_jerk")
    got = ref(wm, np.array([0.0, 1.0, 2.0, 3.0, 4.0]))
    np.testing.assert_allclose(got[1], [0.5, 0, 0.5, 0])
    np.testing.assert_allclose(got[2], [1, 0, 1, 0])
    np.testing.assert_allclose(got[3], [1, 0.5, 1, 0])


def test_waypoints_must_increase():
    with pytest.raises(ConfigError, match="strictly increasing"):
        Waypoints(((2.0, 0, 0, 0, 0), (1.0, 0, 0, 0, 0)))


def test_prefiltered_step_is_the_closed_form_with_exact_derivatives():
    from quadafc import PrefilteredStep
    from quadafc.signals.references import evaluate_with_derivatives

    tau, t0 = 0.4, 0.5
    p0, p1 = np.array([0.2, -0.1, 0.0, 0.05]), np.array([1.0, 2.0, -1.0, 0.3])
    r = PrefilteredStep(*p1, start_time=t0, tau=tau)
    t = np.linspace(0.0, 4.0, 4001)
    full = evaluate_with_derivatives(r, t, p0)
    decay = np.exp(-np.clip(t - t0, 0.0, None) / tau)[:, None]
    expect = p1 + (p0 - p1) * decay
    np.testing.assert_allclose(full[:, :4], expect, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(full[:, :4], ref(r, t, p0))  # the two kernels agree
    assert np.all(full[t < t0, 4:] == 0)  # at rest before the step
    # Each derivative against central differences of the kernel's own lower derivative,
    # away from the kink at t0.
    h = 1e-4
    tt = np.linspace(t0 + 0.01, 4.0, 50)
    got = evaluate_with_derivatives(r, tt, p0)
    up, down = (evaluate_with_derivatives(r, tt + s, p0) for s in (h, -h))
    np.testing.assert_allclose(got[:, 4:8], (up[:, :4] - down[:, :4]) / (2 * h), rtol=1e-7)
    np.testing.assert_allclose(got[:, 8:], (up[:, 4:8] - down[:, 4:8]) / (2 * h), rtol=1e-7)
    # Velocity jumps to (p1 - p0) / tau at the step, as a first-order filter's output does.
    np.testing.assert_allclose(evaluate_with_derivatives(r, [t0], p0)[0, 4:8], (p1 - p0) / tau)


def test_prefiltered_step_loads_from_toml_and_refuses_a_bad_tau(tmp_path):
    from quadafc import PrefilteredStep, Scenario

    p = tmp_path / "s.toml"
    p.write_text('[reference]\nkind = "prefiltered_step"\nz = 2.0\ntau = 0.45\n')
    assert Scenario.from_toml(p).reference == PrefilteredStep(z=2.0, tau=0.45)
    assert PrefilteredStep().tau == 0.4  # the default
    for bad in ("0.0", "-0.4", "'slow'"):
        p.write_text(f'[reference]\nkind = "prefiltered_step"\ntau = {bad}\n')
        with pytest.raises(ConfigError) as e:
            Scenario.from_toml(p)
        assert e.value.field == "reference.tau", str(e.value)


def test_rate_limited_step_ramps_each_axis_at_the_rate_then_holds(tmp_path):
    from quadafc import RateLimitedStep, Scenario
    from quadafc.signals.references import evaluate_with_derivatives

    p0 = np.array([0.5, 0.0, 0.0, 0.0])
    r = RateLimitedStep(x=1.0, y=-1.0, z=2.0, psi=0.2, start_time=0.5, rate=0.8)
    t = np.linspace(0.0, 5.0, 5001)
    full = evaluate_with_derivatives(r, t, p0, order=2)
    p1 = np.array([1.0, -1.0, 2.0, 0.2])
    # what a Simulink Rate Limiter on a step gives: a clipped ramp per axis
    ramp = np.clip((t[:, None] - 0.5) * 0.8, 0.0, np.abs(p1 - p0))
    expect = p0 + np.sign(p1 - p0) * ramp
    np.testing.assert_allclose(full[:, :4], expect, rtol=0, atol=1e-12)
    # the ramp starts at the step (right derivative there) and stops at its corner
    moving = (t[:, None] >= 0.5 - 1e-12) & (ramp < np.abs(p1 - p0) - 1e-9)
    np.testing.assert_allclose(full[:, 4:8], np.where(moving, 0.8 * np.sign(p1 - p0), 0.0),
                               atol=1e-12)  # fmt: skip
    np.testing.assert_array_equal(full[:, 8:12], 0.0)  # no acceleration between corners
    p = tmp_path / "s.toml"
    p.write_text('[reference]\nkind = "rate_limited_step"\nz = 2.0\nrate = 0.5\n')
    assert Scenario.from_toml(p).reference == RateLimitedStep(z=2.0, rate=0.5)
    for bad in ("0.0", "-1", "'fast'"):
        p.write_text(f'[reference]\nkind = "rate_limited_step"\nrate = {bad}\n')
        with pytest.raises(ConfigError) as e:
            Scenario.from_toml(p)
        assert e.value.field == "reference.rate", str(e.value)
