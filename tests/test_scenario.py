"""Scenario construction and TOML loading."""

from __future__ import annotations

import dataclasses
import warnings
from pathlib import Path

import pytest

from quadafc import (
    CascadePIDConfig,
    ConfigError,
    MinimumJerk,
    PIDGains,
    Pulse,
    Scenario,
    Sine,
    StepReference,
    VehicleParams,
    Waypoints,
    paper_disturbance,
    simulate,
)
from quadafc.control.cascade import TABLE4_GAINS
from quadafc.errors import QuadafcWarning, ReferenceClippedWarning

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "default.toml"


def test_default_example_is_exactly_the_defaults():
    s = Scenario.from_toml(EXAMPLE)
    d = Scenario()
    assert s.name == "paper-default"
    for f in dataclasses.fields(Scenario):
        if f.name != "name":
            assert getattr(s, f.name) == getattr(d, f.name), f.name
    assert dataclasses.replace(s, name=d.name) == d


def test_sine_example_is_the_defaults_with_the_paper_sine():
    s = Scenario.from_toml(EXAMPLE.parent / "sine.toml")
    assert s.disturbances == (Sine(1.0, 1.0, "Hz", 0.0, 0.0, ("z", "phi", "theta")),)
    assert s.disturbances == paper_disturbance("sine")
    assert s.replace(name="scenario", disturbances=()) == Scenario()


def _load(tmp_path, text):
    p = tmp_path / "s.toml"
    p.write_text(text)
    return Scenario.from_toml(p)


@pytest.mark.parametrize(
    "text,field",
    [
        ("[vehicle]\nmass = -1.0\n", "vehicle.mass"),
        ("[vehicle]\nmas = 1.0\n", "vehicle.mas"),
        ("[vehicle]\nmass = 'heavy'\n", "vehicle.mass"),
        ("colour = 'red'\n", "colour"),
        ("dt = 0.5\nduration = 0.1\n", "dt"),
        ("dt = 0.003\nduration = 1.0\n", "duration"),
        ("control_dt = 0.0015\n", "control_dt"),
        ("scheme = 'lqr'\n", "scheme"),
        ("[pid]\nderivative = 'both'\n", "pid.derivative"),
        ("[pid.gains]\nz = { kp = -1 }\n", "pid.gains.z.kp"),
        ("[pid.gains]\nw = { kp = 1 }\n", "pid.gains.w"),
        ("[reference]\nkind = 'helix'\n", "reference.kind"),
        ("[[disturbance]]\nkind = 'pulse'\nwidth = 300\n", "disturbance.width"),
        ("[[disturbance]]\nkind = 'sine'\nfreq = 1\n", "disturbance[0].freq"),
        ("[metrics]\njerk_method = 'magic'\n", "metrics.jerk_method"),
        ("initial_state = [0, 0]\n", "initial_state"),
        ("[initial_state]\nzz = 1\n", "initial_state.zz"),
    ],
)
def test_bad_files_name_the_field(tmp_path, text, field):
    with pytest.raises(ConfigError) as e:
        _load(tmp_path, text)
    assert e.value.field == field, str(e.value)
    assert "allowed" in str(e.value)


def test_malformed_toml(tmp_path):
    with pytest.raises(ConfigError, match="valid TOML"):
        _load(tmp_path, "[vehicle\nmass = 1")


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="readable TOML"):
        Scenario.from_toml(tmp_path / "nope.toml")


def test_partial_file_overrides_and_runs(tmp_path):
    s = _load(
        tmp_path,
        "duration = 2.0\n[vehicle]\nmass = 0.8\n[[disturbance]]\nkind = 'pulse'\n"
        "channels = ['x']\n[initial_state]\nz = 0.5\n",
    )
    assert s.vehicle == VehicleParams(mass=0.8)
    assert s.disturbances == (Pulse(channels=("x",)),)
    assert s.initial_state[2] == 0.5
    r = simulate(s)
    assert r.t[-1] == pytest.approx(2.0) and r.state[0, 0, 2] == 0.5


def test_afc_example_file_loads_with_the_defaults():
    from quadafc import AFCConfig, FuzzyInertiaConfig, LearningConfig, SelfTuningConfig

    s = Scenario.from_toml(EXAMPLE.parent / "afc.toml")
    assert s.scheme == "pid-ilafc"
    assert s.afc == AFCConfig() and s.learning == LearningConfig()
    assert s.fuzzy_inertia == FuzzyInertiaConfig() and s.self_tuning == SelfTuningConfig()


@pytest.mark.parametrize(
    "text,field",
    [
        ("[afc]\nchannels = ['w']\n", "afc.channels"),
        ("[afc]\ninertia_factor = 0\n", "afc.inertia_factor"),
        ("[learning]\nbounds = [2.0, 1.0]\n", "learning.bounds"),
        ("[learning]\nrate = 1\n", "learning.rate"),
        ("[fuzzy_inertia]\nrules = [[0, 1], [1, 0]]\n", "fuzzy_inertia.rules"),
        ("[self_tuning]\nkp_rules = [[0, 1]]\n", "self_tuning.kp_rules"),
        ("[self_tuning]\nintegral = 'none'\n", "self_tuning.integral"),
    ],
)
def test_bad_afc_family_keys_name_the_field(tmp_path, text, field):
    with pytest.raises(ConfigError) as e:
        _load(tmp_path, text)
    assert e.value.field == field, str(e.value)


@pytest.mark.parametrize(
    "table,want",
    [
        ("z = { kp = 12.0 }", PIDGains(12.0, 4.0, 5.0)),
        ("z = { ki = 0.0 }", PIDGains(10.0, 0.0, 5.0)),
        ("phi = { kd = 0.7, kp = 0.6 }", PIDGains(0.6, 0.0, 0.7)),
        ("x = {}", TABLE4_GAINS["x"]),
    ],
)
def test_partial_gains_keep_table4_for_the_rest(tmp_path, table, want):
    s = _load(tmp_path, f"[pid.gains]\n{table}\n")
    loop = table.split()[0]
    assert s.pid.gains[loop] == want
    assert {k: v for k, v in s.pid.gains.items() if k != loop} == {
        k: v for k, v in TABLE4_GAINS.items() if k != loop
    }
    assert CascadePIDConfig(gains={loop: want.to_dict()}) == s.pid


def test_partial_gains_in_the_api():
    assert CascadePIDConfig(gains={"z": {"kp": 10.5}}).gains["z"] == PIDGains(10.5, 4.0, 5.0)
    # A PIDGains object is the whole loop: its unset gains are 0.
    assert CascadePIDConfig(gains={"z": PIDGains(kp=10.5)}).gains["z"] == PIDGains(10.5)
    base = CascadePIDConfig(gains={"z": {"kd": 6.0}})
    assert base.with_gains(z={"kp": 9.0}).gains["z"] == PIDGains(9.0, 4.0, 6.0)
    assert base.with_gains(z=PIDGains(1.0)).gains["z"] == PIDGains(1.0)
    with pytest.raises(ConfigError) as e:
        base.with_gains(w={"kp": 1.0})
    assert e.value.field == "pid.gains.w"
    with pytest.raises(ConfigError) as e:
        CascadePIDConfig(gains={"z": {"kp": -1.0}})
    assert e.value.field == "pid.gains.z.kp"
    with pytest.raises(ConfigError) as e:
        CascadePIDConfig(gains=[("z", 1.0)])
    assert e.value.field == "pid.gains"


@pytest.mark.parametrize(
    "kw",
    [
        {"reference": StepReference(psi=0.5)},
        {"reference": MinimumJerk(psi=-0.4)},
        {"reference": Waypoints(((0.0, 1, 1, 1, 0.0), (5.0, 1, 1, 1, 1.0)))},
        # The reference holds the initial pose (psi = 0.6 rad) until the step at 2 s.
        {
            "initial_state": (0.0,) * 5 + (0.6,) + (0.0,) * 6,
            "reference": StepReference(start_time=2.0),
        },
        {"pid": CascadePIDConfig(attitude_limit_deg=10.0), "reference": StepReference(psi=0.2)},
    ],
)
def test_a_yaw_reference_beyond_the_attitude_limit_is_warned_about(kw):
    with pytest.warns(ReferenceClippedWarning, match="pid.attitude_limit_deg") as rec:
        Scenario(**kw)
    assert issubclass(rec[0].category, QuadafcWarning)
    assert rec[0].filename == __file__  # points at the caller, not at quadafc


@pytest.mark.parametrize(
    "kw",
    [
        {},
        {"reference": StepReference(psi=0.34)},  # 19.5 deg
        {"reference": StepReference(psi=0.5), "pid": CascadePIDConfig(attitude_limit_deg=30.0)},
        {"reference": StepReference(x=50.0, y=-50.0)},  # x/y steps: eqs. (26)-(27) clip, by design
    ],
)
def test_no_warning_within_the_limit(kw):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        Scenario(**kw)


def test_a_scenario_file_with_a_clipped_yaw_warns(tmp_path):
    with pytest.warns(ReferenceClippedWarning, match="57.3 deg"):
        _load(tmp_path, "[reference]\npsi = 1.0\n")
