"""The INDI baseline (quadafc.baselines.indi), used as a user would: by import path from a
scenario, in a batch with the built-in schemes, through the shared checker."""

from __future__ import annotations

import math

import numpy as np
import pytest

import quadafc as qa
from quadafc.baselines.indi import DEFAULT_KD_ATT, DEFAULT_KP_ATT, INDI, butterworth2
from quadafc.sim.checker import check_controller

PATH = "quadafc.baselines.indi:INDI"
MOMENT = (qa.Step(amplitude=1.0, start_time=0.5, channels=("phi", "theta")),)  # rad/s^2


def indi(**options) -> qa.Scenario:
    """A 5 s hover at the origin (reference = initial position, so the x, y loops command
    phi_d = theta_d ~ 0) under a constant moment on phi and theta."""
    base = {"duration": 5.0, "reference": qa.StepReference(0.0, 0.0, 0.0), "disturbances": MOMENT}
    return qa.Scenario(**{**base, **options})


def attitude_error(r: qa.SimulationResult, b: int) -> np.ndarray:
    """|phi - phi_d|, |theta - theta_d| over the run (the set-points the outer loop commands,
    probed by the controller)."""
    names = list(r.probe_names[b])
    i = names.index("phi_d")
    n = int(r.n_valid[b])
    return np.abs(r.state[b, :n, 3:5] - r.probes[b, :n, i : i + 2])


def test_defaults_follow_the_documented_rule():
    wn = 2 * math.pi * 30.0 / 10  # a decade below the 30 Hz filter, zeta = 1
    ctl = INDI()
    assert (ctl.filter_hz, ctl.kp_att, ctl.kd_att) == (30.0, DEFAULT_KP_ATT, DEFAULT_KD_ATT)
    assert DEFAULT_KP_ATT == pytest.approx(wn**2) and DEFAULT_KD_ATT == pytest.approx(2 * wn)
    b = butterworth2(30.0, 1e-3)
    assert (b[0] + b[1] + b[2]) / (1 + b[3] + b[4]) == pytest.approx(1.0, abs=1e-14)  # DC gain
    assert not ctl.needs_accel and INDI(acceleration="measured").needs_accel


def test_constant_moment_rejected_in_a_batch_with_builtin_schemes():
    """A constant 1 rad/s^2 moment on phi and theta, perfect effectiveness model, ideal
    sensors and actuators: INDI leaves no steady-state attitude error (its increment
    cancels the measured moment), while the paper's PID, without attitude integrators,
    holds the attitude only by letting x, y drift off until the x, y loops command a
    set-point that balances it. Also: INDI runs in one batch with the built-in schemes by
    import path, with options from the scenario's [controller] table, and with a
    mismatched effectiveness the steady state is still exact (nu = 0 at rest)."""
    mismatched = [{"effectiveness_factor": 0.5}, {"effectiveness_factor": 2.0, "thrust": "indi"}]
    scns = [indi(scheme="pid"), indi(scheme="pid-afc"), indi(scheme=PATH)]
    scns += [indi(scheme=PATH, controller=c) for c in mismatched]
    r = qa.simulate(scns)
    assert all(o.value == "completed" for o in r.outcomes)
    for b in (2, 3, 4):
        final = r.state[b, -1]
        assert np.abs(final[3:5]).max() < 1e-4, (b, final[3:5])
        assert attitude_error(r, b)[-1].max() < 1e-4
        assert np.abs(final[:2]).max() < 1e-3  # the moment never reaches the position
    assert np.abs(r.state[0, -1, :2]).min() > 0.05  # the PID drifts to balance it
    alone = qa.simulate(scns[0])  # a built-in lane is not changed by the batch
    assert np.array_equal(alone.state[0], r.state[0])


def test_outer_loops_are_the_papers_bit_for_bit():
    """A step on z only keeps the attitude level (INDI's U2..U4 stay exactly 0), so with the
    PID thrust the z loop is the paper's: same kernels, same slots, same bits."""
    scn = qa.Scenario(duration=2.0, reference=qa.StepReference(0.0, 0.0, 1.0))
    r = qa.simulate([scn, scn.replace(scheme=PATH)])
    assert np.array_equal(r.state[0], r.state[1])
    assert np.array_equal(r.u[0], r.u[1])


@pytest.mark.parametrize("thrust", ["pid", "indi"])
def test_mismatched_effectiveness_stays_stable(thrust):
    """Measured stable range of effectiveness_factor (docs/baselines.md): attitude about
    0.019 to 14 (thrust "indi": 0.12 to 14); asserted well inside it, and the lower edge's
    divergence. An initial tilt, the paper's x, y, z step and a moment step excite it; stable
    = completes and the attitude error shrinks over the last 4 s."""
    factors = (0.05, 0.5, 2.0, 5.0) if thrust == "pid" else (0.5, 2.0, 5.0)
    x0 = (0.0, 0.0, 0.0, 0.1, -0.1, 0.05) + (0.0,) * 6
    base = qa.Scenario(scheme=PATH, duration=8.0, initial_state=x0, disturbances=MOMENT)
    scns = [base.replace(controller={"effectiveness_factor": f, "thrust": thrust})
            for f in (*factors, 0.01)]  # fmt: skip
    r = qa.simulate(scns, save_every=10)
    t = r.t
    for b, f in enumerate(factors):
        assert r.outcomes[b].value == "completed", f
        e = attitude_error(r, b).max(axis=1)
        early, late = e[(t >= 4.0) & (t < 6.0)].max(), e[t >= 6.0].max()
        assert late < early and late < 0.05, (f, early, late)
    assert r.outcomes[-1].value == "diverged"  # f = 0.01: below the range


def test_scenario_dict_and_checker():
    """From a TOML-shaped mapping, and the shared checker (shapes, determinism, batch =
    single runs, compiled engine = Python engine to the bit)."""
    scn = qa.Scenario.from_dict({"scheme": PATH, "duration": 1.0,
                                 "controller": {"filter_hz": 20.0, "kp_att": 100.0,
                                                "kd_att": 20.0, "thrust": "indi"}})  # fmt: skip
    r = qa.simulate(scn)
    assert r.outcomes[0].value == "completed" and np.isfinite(r.state).all()
    report = check_controller(INDI(), make=INDI)
    assert report.ok, str(report)
    assert "compiled equals python engine" in report.passed


def test_runs_with_the_imu_model():
    """Under the realistic IMU (noise, bias, latency), both acceleration sources stay
    bounded over a short hover."""
    scn = qa.Scenario.from_dict({"duration": 2.0, "sensors": {"model": "imu"},
                                 "reference": {"x": 0.0, "y": 0.0, "z": 0.0}})  # fmt: skip
    r = qa.simulate([scn.replace(scheme=PATH, controller={"acceleration": a})
                     for a in ("differentiated", "measured")])  # fmt: skip
    assert all(o.value == "completed" for o in r.outcomes)
    assert np.abs(r.state[:, -1, 3:5]).max() < 0.05


@pytest.mark.parametrize(
    ("key", "value"),
    [("filter_hz", 0.0), ("filter_hz", "30"), ("filter_hz", True), ("kp_att", -1.0),
     ("kd_att", 0.0), ("kd_att", float("nan")), ("effectiveness_factor", 0.0),
     ("effectiveness_factor", float("inf")), ("thrust", "pd"), ("acceleration", "imu")],
)  # fmt: skip
def test_bad_options_name_the_key(key, value):
    with pytest.raises(qa.ConfigError) as e:
        INDI(**{key: value})
    assert e.value.field == f"controller.{key}" and "\n" not in str(e.value)
    with pytest.raises(qa.ConfigError, match=f"controller.{key}"):  # from a scenario too
        qa.simulate(qa.Scenario(scheme=PATH, duration=0.01, controller={key: value}))


def test_filter_above_nyquist_and_unknown_option_refused():
    with pytest.raises(qa.ConfigError, match=r"controller\.filter_hz.*Nyquist"):
        qa.simulate(qa.Scenario(scheme=PATH, duration=0.01, controller={"filter_hz": 600.0}))
    with pytest.raises(qa.ConfigError, match="controller"):
        qa.simulate(qa.Scenario(scheme=PATH, duration=0.01, controller={"kp": 1.0}))
