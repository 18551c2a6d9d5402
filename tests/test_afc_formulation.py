"""The two AFC formulation options (``afc.gravity``, ``afc.thrust_for_attitude``): the
defaults are today's arithmetic, the alternatives change what docs/paper-notes.md says they
change ("AFC formulation: gravity and the thrust for the attitude set-points")."""

from __future__ import annotations

import numpy as np
import pytest

import quadafc as qa
from quadafc import AFCConfig, ConfigError, Scenario, paper_disturbance, simulate
from quadafc.control import afc as afc_block
from quadafc.control import unregister_scheme

SINE = paper_disturbance("sine")


def _z_rms_after(r, b, after=5.0):
    sel = r.t >= after
    return float(np.sqrt(np.mean((r.reference[b, sel, 2] - r.state[b, sel, 2]) ** 2)))


def _afc(scheme="pid-afc", duration=3.0, **afc):
    return Scenario(scheme=scheme, disturbances=SINE, duration=duration, afc=AFCConfig(**afc))


def test_defaults_are_the_net_form_and_the_post_afc_thrust():
    c = AFCConfig()
    assert (c.gravity, c.thrust_for_attitude) == ("net", "post_afc")
    s = _afc()
    p = afc_block.pack(s.afc, s.vehicle)
    assert p.shape == (afc_block.N_PARAM,)
    assert p[afc_block.A_GRAVITY] == 0.0 and p[afc_block.A_THRUST] == 0.0
    s = _afc(gravity="accelerometer", thrust_for_attitude="pre_afc")
    p = afc_block.pack(s.afc, s.vehicle)
    assert p[afc_block.A_GRAVITY] == 1.0 and p[afc_block.A_THRUST] == 1.0
    assert p[afc_block.A_GACC] == Scenario().vehicle.gravity


def test_accelerometer_equals_net_when_the_estimated_inertia_is_true():
    # IN = m: Q*_z = WF (U1 cc - m (z'' + g)) = WF (U1 cc - m g - m z''), the same force
    # computed in another order, so equal to rounding, not bit for bit (measured, over 3 s
    # as over 20 s: at most 5e-14 in the state and 2e-13 N in U1).
    r = simulate([_afc(gravity="net"), _afc(gravity="accelerometer")])
    np.testing.assert_allclose(r.state[1], r.state[0], rtol=0, atol=1e-11)
    np.testing.assert_allclose(r.u[1], r.u[0], rtol=0, atol=1e-10)


def test_accelerometer_form_loses_the_robustness_to_a_wrong_inertia():
    # With IN = rho m the accelerometer form adds (1 - rho) g to u_z, a constant the z PID's
    # integral (ki = 4) works off over some 10 s: z is off by a slowly decaying offset
    # (below the reference for rho < 1) that the net form never has. Measured over 8 s,
    # z RMS error after 5 s: rho = 0.5: net 0.00105, accelerometer 0.0352 (33x); rho = 1.5:
    # net 0.00276, accelerometer 0.0380 (14x); PID 0.0175. Asserted with a margin of ~3x.
    batch = [Scenario(disturbances=SINE, duration=8.0)] + [
        _afc(duration=8.0, inertia_factor=f, gravity=g)
        for f in (0.5, 1.5)
        for g in ("net", "accelerometer")
    ]
    r = simulate(batch)
    assert r.outcomes == ["completed"] * len(batch)
    pid, net05, acc05, net15, acc15 = (_z_rms_after(r, b) for b in range(len(batch)))
    assert acc05 > 10 * net05, (acc05, net05)
    assert acc15 > 5 * net15, (acc15, net15)
    assert net05 < 0.2 * pid and net15 < 0.2 * pid  # the default rejects the disturbance
    late = r.t >= 5.0
    e = r.reference[:, late, 2] - r.state[:, late, 2]
    assert e[2].mean() < -0.01 < 0.01 < e[4].mean()  # IN < m overshoots, IN > m lags


@pytest.fixture
def composed():
    """A CascadeScheme composition the paper does not have, registered for the test only."""
    mix = qa.CascadeScheme(gains="fuzzy", afc=True, inertia="learned", name="st-fpid-ilafc")
    qa.register_scheme("st-fpid-ilafc", lambda: mix, "fuzzy schedule + learned AFC",
                       overwrite=True)  # fmt: skip
    yield "st-fpid-ilafc"
    unregister_scheme("st-fpid-ilafc")


def test_options_reach_every_afc_composition_and_lanes_may_mix(composed):
    schemes = ("pid-afc", "pid-ilafc", "pid-flafc", "st-fpid-afc", composed)
    opts = [{}, {"gravity": "accelerometer"}, {"thrust_for_attitude": "pre_afc"}]
    batch = [_afc(s, 2.0, inertia_factor=0.5, **o) for s in schemes for o in opts]
    r = simulate(batch)
    assert r.outcomes == ["completed"] * len(batch)
    for k, s in enumerate(schemes):
        base, acc, pre = (3 * k + j for j in range(3))
        assert not np.array_equal(r.state[acc], r.state[base]), s
        assert not np.array_equal(r.state[pre], r.state[base]), s
    # a lane of a mixed batch is the run alone
    alone = simulate(batch[1])
    assert np.array_equal(alone.state[0], r.state[1])


def test_pre_afc_changes_the_set_points_not_the_applied_thrust_law():
    # pre_afc takes eqs. (26)-(27) from the PID's own U1: with AFC on z the attitude
    # set-points, hence x, y, differ (measured at IN = m over 3 s: x by up to 0.037 m, with
    # |x| up to 1.5 m); z barely moves (1e-5 m: the applied thrust is still post-AFC).
    r = simulate([_afc(), _afc(thrust_for_attitude="pre_afc")])
    dx = np.max(np.abs(r.state[1, :, 0] - r.state[0, :, 0]))
    dz = np.max(np.abs(r.state[1, :, 2] - r.state[0, :, 2]))
    assert dx > 0.01 and dz < 1e-3, (dx, dz)
    # Without AFC on z, u_z has no AFC term and both thrusts are the same number; the
    # set-points then agree to rounding, not bit for bit: the second evaluation of eqs.
    # (26)-(27) is compiled on its own and fastmath may reassociate m / U1 there (measured
    # over 20 s: 4e-14 in the state, 2e-13 in U1..U3).
    no_z = [_afc(channels=("phi", "theta", "psi"), thrust_for_attitude=t)
            for t in ("post_afc", "pre_afc")]  # fmt: skip
    r = simulate(no_z)
    np.testing.assert_allclose(r.state[1], r.state[0], rtol=0, atol=1e-11)
    np.testing.assert_allclose(r.u[1], r.u[0], rtol=0, atol=1e-10)


@pytest.mark.parametrize("scheme", ["pid", "st-fpid"])
def test_options_are_ignored_without_afc(scheme):
    base = Scenario(scheme=scheme, disturbances=SINE, duration=2.0)
    batch = [base] + [
        base.replace(afc=AFCConfig(inertia_factor=0.5, gravity=g, thrust_for_attitude=t))
        for g in ("net", "accelerometer")
        for t in ("post_afc", "pre_afc")
    ]
    r = simulate(batch)
    for b in range(1, len(batch)):
        assert np.array_equal(r.state[b], r.state[0]) and np.array_equal(r.u[b], r.u[0])


@pytest.mark.parametrize(
    ("key", "value", "allowed"),
    [
        ("gravity", "Net", "'net', 'accelerometer'"),
        ("gravity", 1, "'net', 'accelerometer'"),
        ("thrust_for_attitude", "pre-afc", "'post_afc', 'pre_afc'"),
    ],
)
def test_bad_values_are_refused_naming_the_key(key, value, allowed):
    with pytest.raises(ConfigError) as info:
        AFCConfig(**{key: value})
    msg = str(info.value)
    assert info.value.field == f"afc.{key}" and "\n" not in msg
    assert msg.startswith(f"afc.{key}: got {value!r}") and allowed in msg
    with pytest.raises(ConfigError, match=f"^afc.{key}: "):
        Scenario.from_dict({"scheme": "pid-afc", "afc": {key: value}})


def test_options_round_trip_through_toml(tmp_path):
    s = _afc(gravity="accelerometer", thrust_for_attitude="pre_afc")
    path = tmp_path / "s.toml"
    s.to_toml(path)
    back = Scenario.from_toml(path)
    assert back.afc == s.afc
    assert (back.afc.gravity, back.afc.thrust_for_attitude) == ("accelerometer", "pre_afc")
