"""Tracking references (circle, lemniscate, min_snap), the reference record's jerk and the
cascade's feed-forward option."""

from __future__ import annotations

import math
from pathlib import Path

import numba
import numpy as np
import pytest

import quadafc as qa
from quadafc import (
    CascadePIDConfig,
    Circle,
    ConfigError,
    Lemniscate,
    MinimumJerk,
    MinimumSnap,
    PrefilteredStep,
    Scenario,
    simulate,
)
from quadafc.records import N_REF, R_ACC, R_JERK, R_POS, R_VEL
from quadafc.signals.references import evaluate, evaluate_with_derivatives, min_snap_coefficients

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
H = 1e-4  # s, grid step of the numerical derivatives
HOVER = (0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

SNAP = MinimumSnap(
    ((0.5, 0.0, 0.0, 1.0, 0.0), (2.0, 1.0, 2.0, 1.5, 0.2), (4.0, 2.0, 0.0, 1.0, -0.2),
     (6.0, 0.0, 0.0, 1.0, 0.0))
)  # fmt: skip
CASES = {
    # reference, the times where a derivative above the jerk jumps (snap kinks), grid end
    "circle": (Circle(center=(1.0, -1.0, 2.0), radius=2.0, speed=2.0, start_time=1.0,
                      ramp_time=2.0, psi=0.2, phase=0.7), (1.0, 3.0), 10.0),
    "circle-cw-period": (Circle(radius=1.5, period=4.0, direction="cw", ramp_time=1.0),
                         (0.0, 1.0), 6.0),
    "lemniscate": (Lemniscate(center=(0.5, 0.0, 1.0), size=2.0, speed=2.0, start_time=0.5,
                              ramp_time=2.0), (0.5, 2.5), 10.0),
    "lemniscate-cw": (Lemniscate(size=1.0, period=3.0, direction="cw", ramp_time=0.5),
                      (0.0, 0.5), 5.0),
    "min_snap": (SNAP, tuple(p[0] for p in SNAP.points), 7.0),
    "min_jerk": (MinimumJerk(x=2.0, y=-1.0, psi=0.3, duration=3.0, start_time=0.5),
                 (0.5, 3.5), 5.0),
    "prefiltered_step": (PrefilteredStep(x=0.5, z=2.0, start_time=0.5, tau=0.3), (0.5,), 4.0),
}  # fmt: skip


@pytest.mark.parametrize("name", CASES)
def test_analytic_derivatives_match_numerical_differentiation(name):
    """Velocity, acceleration and jerk against np.gradient (second-order central
    differences, step 1e-4 s) of the kernel's position, velocity and acceleration, away
    from the instants (3 steps either side) where a higher derivative jumps: the error is
    then h^2/6 times the next derivative, < 1e-6 of the quantity's scale."""
    ref, kinks, t_end = CASES[name]
    t = np.arange(0.0, t_end, H)
    f = evaluate_with_derivatives(ref, t, (0.1, -0.2, 0.0, 0.05), order=3)
    assert f.shape == (t.size, 16)
    np.testing.assert_array_equal(f[:, :4], evaluate(ref, t, (0.1, -0.2, 0.0, 0.05)))
    keep = np.ones(t.size, dtype=bool)
    keep[[0, 1, 2, -3, -2, -1]] = False
    for k in kinks:
        keep &= np.abs(t - k) > 3.5 * H
    for order in (1, 2, 3):
        analytic = f[:, 4 * order : 4 * order + 4]
        numeric = np.gradient(f[:, 4 * (order - 1) : 4 * order], H, axis=0)
        scale = max(1.0, float(np.abs(analytic).max()))
        err = float(np.abs(numeric - analytic)[keep].max())
        assert err < 1e-6 * scale, (name, order, err, scale)


def test_derivatives_are_continuous_up_to_the_jerk_at_the_kinks():
    """Across the ramp's ends, the start and the interior waypoints of the new kinds only
    the snap jumps; the min-jerk quintic's jerk jumps at its ends (it is C2), the
    prefiltered step's velocity at the step."""
    for name, (ref, kinks, _) in CASES.items():
        order = {"min_jerk": 2, "prefiltered_step": 0}.get(name, 3)
        for k in kinks:
            lo, hi = evaluate_with_derivatives(ref, [k - 1e-9, k + 1e-9], order=order)
            scale = max(1.0, float(np.abs(hi).max()))
            assert np.abs(hi - lo).max() < 1e-5 * scale, (name, k, hi - lo)  # 2e-9 x snap


def test_min_snap_passes_its_waypoints_and_rests_at_the_ends():
    pts = np.array(SNAP.points)
    f = evaluate_with_derivatives(SNAP, pts[:, 0], order=3)
    np.testing.assert_allclose(f[:, :4], pts[:, 1:], rtol=0, atol=1e-12)
    for end in (0, -1):
        np.testing.assert_allclose(f[end, 4:], 0.0, rtol=0, atol=1e-12)
    # held before the first waypoint (a step from the initial pose) and after the last
    out = evaluate_with_derivatives(SNAP, [0.0, 0.3, 6.5, 100.0], (5, 5, 5, 0), order=3)
    np.testing.assert_array_equal(out[:2, :4], np.tile(pts[0, 1:], (2, 1)))
    np.testing.assert_array_equal(out[2:, :4], np.tile(pts[-1, 1:], (2, 1)))
    assert np.all(out[:, 4:] == 0.0)


def test_min_snap_pieces_join_with_six_continuous_derivatives():
    """The polynomials themselves (numpy, not the kernel): derivatives 0..6 agree at every
    interior waypoint, and the 7th does not (it is the spline of minimum snap, C6 and no
    more)."""
    coef = SNAP.coefficients()  # (segments, axes, 8) in s = (t - t_i) / T_i
    dur = np.diff([p[0] for p in SNAP.points])
    for i in range(coef.shape[0] - 1):
        for a in range(4):
            left = np.polynomial.Polynomial(coef[i, a])
            right = np.polynomial.Polynomial(coef[i + 1, a])
            for m in range(7):
                dl = left.deriv(m)(1.0) / dur[i] ** m if m else left(1.0)
                dr = right.deriv(m)(0.0) / dur[i + 1] ** m if m else right(0.0)
                assert dl == pytest.approx(dr, rel=1e-8, abs=1e-8), (i, a, m)
            d7 = left.deriv(7)(1.0) / dur[i] ** 7 - right.deriv(7)(0.0) / dur[i + 1] ** 7
            assert abs(d7) > 1e-6


def test_min_snap_of_one_segment_is_the_rest_to_rest_septic():
    c = min_snap_coefficients([0.0, 2.0], [1.0, 3.0])[0]
    np.testing.assert_allclose(c, [1, 0, 0, 0, 2 * 35, -2 * 84, 2 * 70, -2 * 20], atol=1e-10)


def test_min_snap_yaw_peak_counts_the_overshoot():
    s = MinimumSnap(((0.0, 0, 0, 1, 0.0), (1.0, 0, 0, 1, 0.3), (2.0, 0, 0, 1, 0.3)))
    psi = evaluate(s, np.linspace(0.0, 2.0, 20001))[:, 3]
    assert s.psi_peak() == pytest.approx(np.abs(psi).max(), rel=1e-6)
    assert s.psi_peak() > 0.3  # the middle waypoint is passed moving: it overshoots


def test_circle_speed_and_radius():
    c = CASES["circle"][0]
    t = np.linspace(3.0, 12.0, 9001)  # after the ramp
    f = evaluate_with_derivatives(c, t, order=3)
    center = np.array(c.center)
    np.testing.assert_allclose(np.linalg.norm(f[:, :2] - center[:2], axis=1), 2.0, rtol=1e-13)
    np.testing.assert_allclose(f[:, 2], 2.0, rtol=0, atol=0)
    np.testing.assert_allclose(f[:, 3], 0.2, rtol=0, atol=0)
    np.testing.assert_allclose(np.linalg.norm(f[:, 4:6], axis=1), 2.0, rtol=1e-13)
    np.testing.assert_allclose(np.linalg.norm(f[:, 8:10], axis=1), 2.0**2 / 2.0, rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(f[:, 12:14], axis=1), 2.0**3 / 4.0, rtol=1e-12)
    assert np.all(f[:, [6, 7, 10, 11, 14, 15]] == 0.0)
    # before start_time: at rest on the first point, at angle `phase` from the center
    first = center[:2] + 2.0 * np.array([math.cos(0.7), math.sin(0.7)])
    before = evaluate_with_derivatives(c, [0.0, 0.5, 1.0], order=3)
    np.testing.assert_allclose(before[:, :2], np.tile(first, (3, 1)), atol=1e-15)
    assert np.all(before[:, 4:] == 0.0)
    # direction: the z component of r x v is positive counter-clockwise, negative clockwise
    for ref, sign in ((c, 1.0), (CASES["circle-cw-period"][0], -1.0)):
        g = evaluate_with_derivatives(ref, [4.0])[0]
        r = g[:2] - np.array(ref.center[:2])
        assert sign * (r[0] * g[5] - r[1] * g[4]) > 0
    cw = CASES["circle-cw-period"][0]
    assert cw.omega == pytest.approx(2 * math.pi / 4.0)
    np.testing.assert_allclose(evaluate(cw, [2.0])[0], evaluate(cw, [6.0])[0], atol=1e-12)


def test_lemniscate_period_length_and_mean_speed():
    lem = CASES["lemniscate"][0]
    assert lem.length == pytest.approx(6.097223470104915 * 2.0, rel=1e-12)
    period = lem.length / 2.0
    assert lem.omega == pytest.approx(2 * math.pi / period, rel=1e-14)
    t = np.linspace(3.0, 3.0 + period, 200001)
    f = evaluate_with_derivatives(lem, t, order=1)
    later = evaluate(lem, t + period)
    np.testing.assert_allclose(later, f[:, :4], rtol=0, atol=1e-11)  # one lap per period
    speed = np.linalg.norm(f[:, 4:6], axis=1)
    assert np.trapezoid(speed, t) / period == pytest.approx(2.0, rel=1e-9)  # mean speed
    w = lem.omega
    assert speed.max() == pytest.approx(math.sqrt(2) * 2.0 * w, rel=1e-6)  # at the crossing
    # slowest where cos^2 th = 3/8: A omega sqrt(cos^2 th + cos^2 2 th) = A omega sqrt(7) / 4
    assert speed.min() == pytest.approx(2.0 * w * math.sqrt(7) / 4, rel=1e-6)
    # the figure spans 2 A x A around its center, and crosses the center twice per lap
    xy = f[:, :2] - np.array(lem.center[:2])
    assert np.abs(xy[:, 0]).max() == pytest.approx(2.0, rel=1e-8)
    assert np.abs(xy[:, 1]).max() == pytest.approx(1.0, rel=1e-8)
    # before the start: at rest at the center
    np.testing.assert_array_equal(evaluate(lem, [0.0, 0.4])[:, :3], [lem.center] * 2)
    # "ccw" goes round the x > cx lobe counter-clockwise, "cw" clockwise; both leave the
    # center at 45 deg towards +x, "ccw" towards -y
    for ref, sign in ((lem, 1.0), (CASES["lemniscate-cw"][0], -1.0)):
        start = evaluate_with_derivatives(ref, [ref.start_time + 1e-3])[0]
        assert start[4] > 0 and -sign * start[5] == pytest.approx(start[4], rel=1e-6)
        lap = evaluate(ref, np.linspace(ref.start_time, 40.0, 40001))
        lobe = lap[lap[:, 0] > ref.center[0] + 0.1 * ref.size]  # inside the x > cx lobe
        rel = lobe[:, :2] - [ref.center[0] + 0.5 * ref.size, ref.center[1]]
        ang = np.unwrap(np.arctan2(rel[:, 1], rel[:, 0]))
        assert sign * (ang[200] - ang[0]) > 0  # round the lobe's middle


@pytest.mark.parametrize(
    "table,field",
    [
        ({"kind": "circle", "radius": -1.0}, "reference.radius"),
        ({"kind": "circle", "radius": "big"}, "reference.radius"),
        ({"kind": "circle", "speed": 1.0, "period": 3.0}, "reference.period"),
        ({"kind": "circle", "speed": 0.0}, "reference.speed"),
        ({"kind": "circle", "period": -2.0}, "reference.period"),
        ({"kind": "circle", "center": [0.0, 1.0]}, "reference.center"),
        ({"kind": "circle", "center": [0.0, 1.0, "z"]}, "reference.center"),
        ({"kind": "circle", "direction": "up"}, "reference.direction"),
        ({"kind": "circle", "ramp_time": -1.0}, "reference.ramp_time"),
        ({"kind": "circle", "start_time": -1.0}, "reference.start_time"),
        ({"kind": "circle", "size": 2.0}, "reference.size"),
        ({"kind": "lemniscate", "size": 0.0}, "reference.size"),
        ({"kind": "lemniscate", "radius": 1.0}, "reference.radius"),
        ({"kind": "lemniscate", "phase": 1.0}, "reference.phase"),
        ({"kind": "lemniscate", "psi": float("nan")}, "reference.psi"),
        ({"kind": "min_snap", "points": [[0, 0, 0, 1, 0]]}, "reference.points"),
        ({"kind": "min_snap", "points": [[1, 0, 0, 1, 0], [1, 1, 0, 1, 0]]}, "reference.points"),
        ({"kind": "min_snap", "points": [[0, 0, 0, 1, 0], [1, 1, 0, 1]]}, "reference.points[1]"),
        ({"kind": "min_snap", "interpolation": "hold"}, "reference.interpolation"),
    ],
)
def test_bad_values_are_refused_naming_the_key(table, field):
    with pytest.raises(ConfigError) as e:
        Scenario.from_dict({"reference": table})
    assert e.value.field == field
    assert "\n" not in str(e.value)


def test_bad_feedforward_is_refused_naming_the_key():
    with pytest.raises(ConfigError) as e:
        Scenario.from_dict({"pid": {"feedforward": "yes"}})
    assert e.value.field == "pid.feedforward"


@pytest.mark.parametrize(
    "ref",
    [CASES["circle"][0], CASES["circle-cw-period"][0], CASES["lemniscate"][0],
     CASES["lemniscate-cw"][0], SNAP],
    ids=lambda r: r.kind,
)  # fmt: skip
def test_to_dict_round_trip(ref, tmp_path):
    s = Scenario(reference=ref, pid=CascadePIDConfig(feedforward=True))
    d = s.to_dict()
    assert d["reference"]["kind"] == ref.kind
    assert d["pid"]["feedforward"] is True
    assert Scenario.from_dict(d) == s
    p = tmp_path / "s.toml"
    s.to_toml(p)
    assert Scenario.from_toml(p).replace(name=s.name) == s


def test_figure8_example_loads():
    s = Scenario.from_toml(EXAMPLES / "figure8.toml")
    assert s.scheme == "pid-afc" and s.pid.feedforward
    assert isinstance(s.reference, Lemniscate) and s.reference.speed == 2.0
    assert s.initial_state[2] == s.reference.center[2]  # starts on the path, hovering
    assert Scenario().pid.feedforward is False  # the paper's default stays off


def _rms_tracking(res, b, t_from):
    m = res.t >= t_from
    e = res.state[b, m, :3] - res.reference[b, m, :3]
    return float(np.sqrt((e**2).sum(axis=1).mean()))


def test_feedforward_lowers_the_figure8_tracking_error():
    """Scheme pid on a 2 m/s figure-8 (half-width 3 m, 12 s), RMS position error after the
    ramp. Measured: 2.95 m without feed-forward (the Table 4 gains saturate the tilt limit
    and fall behind), 0.054 m with it. One batch: the option is a parameter slot, so lanes
    differ; the lane with it off equals a run without the key."""
    ref = Lemniscate(size=3.0, speed=2.0, center=(0.0, 0.0, 1.0), start_time=1.0, ramp_time=2.0)
    base = Scenario(reference=ref, initial_state=HOVER, duration=12.0)
    on = base.replace(pid=CascadePIDConfig(feedforward=True))
    res = simulate([base, on], save_every=10)
    assert [o.value for o in res.outcomes] == ["completed", "completed"]
    off_err, on_err = (_rms_tracking(res, b, 3.0) for b in (0, 1))
    assert on_err < 0.1 * off_err, (on_err, off_err)
    assert on_err < 0.2, on_err
    alone = simulate(base, save_every=10)
    np.testing.assert_array_equal(alone.state[0], res.state[0])


def test_feedforward_of_a_step_changes_nothing():
    """A step reference has zero acceleration: the option's branch adds exactly 0.0."""
    s = Scenario(duration=2.0, disturbances=qa.paper_disturbance("sine"))
    a, b = simulate([s, s.replace(pid=CascadePIDConfig(feedforward=True))]).state
    np.testing.assert_array_equal(a, b)


@numba.njit
def _probe_step(p, x, meas, ref, u):
    """Hover thrust, and a copy of the reference record into the state (its probes)."""
    for i in range(N_REF):
        x[i] = ref[i]
    u[0] = p[0]


class _RecordProbe(qa.NumbaController):
    step = staticmethod(_probe_step)
    state_size = N_REF
    needs_accel = False
    probes = {f"ref{i}": i for i in range(N_REF)}  # noqa: RUF012

    def params(self, scenario):
        return np.array([scenario.vehicle.mass * scenario.vehicle.gravity])


class _DeclaresInertia(_RecordProbe):
    inertia_probes = tuple(f"ref{i}" for i in (5, 4, 3, 2, 1, 0))


def test_a_controller_declares_which_probes_are_its_inertia():
    """``SimulationResult.inertia`` holds the probes a controller declares as its estimated
    inertia (``inertia_probes``), whatever their names; without a declaration it is zero;
    a declaration that names no probe of the controller is refused by name."""
    from quadafc.errors import ConfigError
    from quadafc.sim.loop import Simulation

    s = Scenario(reference=Circle(radius=1.0, speed=1.5, ramp_time=0.5), duration=0.3)
    r = simulate(s, controller=_DeclaresInertia(), engine="python", save_every=1)
    np.testing.assert_array_equal(r.inertia[0], r.probes[0][:, [5, 4, 3, 2, 1, 0]])
    assert np.abs(r.inertia[0]).max() > 0.1  # the reference's values, not zeros
    plain = simulate(s, controller=_RecordProbe(), engine="python", save_every=1)
    assert not plain.inertia.any()
    bad = _DeclaresInertia()
    bad.inertia_probes = ("ref0", "IN_x")
    with pytest.raises(ConfigError) as e:
        Simulation([s], bad)
    assert e.value.field == "controller.inertia_probes" and "IN_x" in str(e.value)


@pytest.mark.parametrize("engine", ["compiled", "python"])
def test_a_user_controller_reads_the_jerk(engine):
    """The probe copies ``ref`` at each control sample; the recorded sample k holds what
    the step saw at sample k (the state after the step)."""
    ref = Circle(radius=1.0, speed=1.5, ramp_time=0.5)
    s = Scenario(reference=ref, duration=1.0, control_dt=0.002)
    res = simulate(s, controller=_RecordProbe(), engine=engine, save_every=2)
    probes = res.probes[0]
    want = evaluate_with_derivatives(ref, res.t, s.initial_state, order=3)
    np.testing.assert_allclose(probes, want, rtol=0, atol=1e-12)
    jerk = probes[:, R_JERK : R_JERK + 4]
    assert np.abs(jerk).max() > 1.0  # filled, not zero
    for slot in (R_POS, R_VEL, R_ACC):
        assert np.abs(probes[:, slot : slot + 2]).max() > 0.1
