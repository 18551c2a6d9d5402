"""Scenario.to_dict / to_toml round-trip every field, over the examples and many built ones."""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from quadafc import (
    AFCConfig,
    CascadePIDConfig,
    ConfigError,
    DivergenceCriteria,
    FuzzyInertiaConfig,
    LearningConfig,
    MamdaniSystem,
    MetricsConfig,
    MinimumJerk,
    PIDGains,
    Pulse,
    Scenario,
    SelfTuningConfig,
    Sine,
    Step,
    StepReference,
    VehicleParams,
    Waypoints,
    load_spec,
    paper_disturbance,
    scheme_names,
)
from quadafc._toml import dumps
from quadafc.control.fis import load_fis
from quadafc.io import json_safe

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _example_scenarios() -> list[tuple[str, Scenario]]:
    out = []
    for p in sorted(EXAMPLES.glob("*.toml")):
        data = tomllib.loads(p.read_text())
        if "objective" in data:  # a tuning spec: the scenario of its first case at mid-bounds
            from quadafc.sweeps.tune import load_tune_spec

            spec = load_tune_spec(p)
            mid = np.array([(lo + hi) / 2 for _, lo, hi in spec.parameters])
            out.append((f"{p.name}[mid]", spec.scenario(mid, 0)))
        elif "parameters" in data:  # a sweep spec: its built samples
            spec = load_spec(p)
            out += [(f"{p.name}[0]", s) for s in spec.scenarios(0)]
        else:
            out.append((p.name, Scenario.from_toml(p)))
    return out


_CUSTOM_FIS = MamdaniSystem(
    input1=((0.0, 0.0, 0.3, 0.6), (0.2, 0.5, 0.8), (0.5, 0.9, 1.0, 1.0)),
    input2=((-1.0, 0.0, 1.0), (0.0, 1.0, 2.0)),
    output=((0.0, 0.1, 0.2), (0.1, 0.3, 0.5), (0.4, 0.5, 0.6), (0.5, 0.7, 0.9), (0.8, 1.0, 1.0)),
    rules=((0, 4), (-1, 2), (3, 1)),
    output_range=(0.0, 1.0),
)


def _built_scenarios() -> list[tuple[str, Scenario]]:
    """Every kind of every part, with values that test exact float writing."""
    third = 1.0 / 3.0
    cases = [
        ("defaults", Scenario()),
        *((f"scheme-{s}", Scenario(scheme=s)) for s in scheme_names()),
        (
            "vehicle",
            Scenario(
                vehicle=VehicleParams(
                    mass=0.1 + 0.2, ixx=7.123456789012345e-3, k1=0.0, rotor_inertia=1e-300
                )
            ),
        ),
        (
            "pid",
            Scenario(
                pid=CascadePIDConfig(
                    gains={"z": {"kp": third}, "psi": PIDGains(0.2, 0.01, 0.0)},
                    filter_coefficient=50.0,
                    derivative="measurement",
                    anti_windup=True,
                    output_limits={
                        "z": (-5.0, 5.0),
                        "phi": (-math.inf, 0.5),
                        "x": (-1.0, math.inf),
                    },
                    attitude_limit_deg=35.0,
                    model_mass=0.7,
                    model_gravity=9.81,
                )
            ),
        ),
        (
            "afc",
            Scenario(
                scheme="pid-afc",
                afc=AFCConfig(
                    channels=("x", "y", "z"),
                    inertia_factor=0.8,
                    inertia={"z": 0.6, "phi": 8e-3},
                    weight={"z": 0.5, "theta": 2.0},
                    gravity="accelerometer",
                    thrust_for_attitude="pre_afc",
                ),
            ),
        ),
        (
            "learning",
            Scenario(
                scheme="pid-ilafc",
                learning=LearningConfig(
                    phi={"z": -0.01}, psi=0.0, band={"phi": 0.0}, bounds=(0.0, 10.0)
                ),
            ),
        ),
        (
            "fuzzy-rules",
            Scenario(
                scheme="pid-flafc",
                fuzzy_inertia=FuzzyInertiaConfig.from_dict(
                    {
                        "rules": [[0, 1, 2], [-1, 1, 1], [2, 2, 2]],
                        "error_scale": 0.5,
                        "output_scale": {"z": 2.0},
                        "inertia_range": [0.25, 1.75],
                    }
                ),
            ),
        ),
        (
            "fuzzy-fis",
            Scenario(
                scheme="pid-flafc",
                fuzzy_inertia=FuzzyInertiaConfig(load_fis(EXAMPLES / "flafc.fis")),
            ),
        ),
        (
            "self-tuning",
            Scenario(
                scheme="st-fpid-afc",
                self_tuning=SelfTuningConfig(
                    loops=("x", "z"),
                    kp_range=(0.0, 2.0),
                    kd_range=(0.25, 1.0),
                    error_scale=0.2,
                    rate_scale={"x": 1.5},
                    integral="table4",
                    kp_rules=[[1] * 5] * 5,
                    kd_rules=[[0, 1, 0, 1, 0]] * 5,
                    alpha_rules=[[5, 4, 3, 2, 2]] * 5,
                ),
            ),
        ),
        (
            "step-ref",
            Scenario(reference=StepReference(x=-2.5, y=0.0, z=3.0, psi=0.1, start_time=1.5)),
        ),
        (
            "min-jerk",
            Scenario(reference=MinimumJerk(x=2.0, psi=-0.2, duration=3.0, start_time=0.5)),
        ),
        ("waypoints-hold", Scenario(reference=Waypoints(((0.0, 1, 1, 1, 0), (5.0, 2, 0, 1, 0.1))))),
        (
            "waypoints-mj",
            Scenario(
                reference=Waypoints(
                    ((1.0, 1, 1, 1, 0), (4.0, 0, 0, 2, 0)), interpolation="min_jerk"
                )
            ),
        ),
        ("sine", Scenario(disturbances=paper_disturbance("sine", unit="rad/s"))),
        ("pulse", Scenario(disturbances=paper_disturbance("pulse", ("x", "psi")))),
        (
            "mixed",
            Scenario(
                disturbances=(
                    Sine(0.5, 2.0, "Hz", phase=1.0, bias=-0.1, channels=("y",)),
                    Pulse(2.0, 1.0, 50.0, 0.0, ("phi", "theta")),
                    Step(-1.0, 3.0, ("z",)),
                )
            ),
        ),
        ("initial-state", Scenario(initial_state=tuple(np.linspace(-1, 1, 12)))),
        ("timing", Scenario(duration=3.0, dt=5e-4, control_dt=2e-3)),
        ("divergence", Scenario(divergence=DivergenceCriteria(45.0, 100.0, 50.0))),
        (
            "metrics",
            Scenario(
                metrics=MetricsConfig(
                    settling_threshold=0.05,
                    rise_limits=(0.05, 0.95),
                    final_value="last",
                    steady_state_window=0.2,
                    jerk_method="savgol",
                    jerk_filter_hz=20.0,
                    savgol_window=31,
                )
            ),
        ),
        (
            "controller",
            Scenario(
                controller={
                    "kp": 4.0,
                    "n": 3,
                    "on": True,
                    "label": 'say "hi"\\ \t\n\x7f é',
                    "gains": [1, 2.5],
                    "nested": {"a": {"b": [[1, 2], [3]]}, "key with space": "x"},
                    "table_list": [{"a": 1}, {"b": "two"}],
                    "empty": {},
                    "empty_list": [],
                }
            ),
        ),
        ("name", Scenario(name='my "run" #1 [test]')),
    ]
    rng = np.random.default_rng(11)  # property-style: random combinations of the parts above
    parts = [s for _, s in cases]
    names = [f.name for f in dataclasses.fields(Scenario)]
    for i in range(20):
        picks = {n: getattr(parts[int(rng.integers(len(parts)))], n) for n in names}
        picks.update(duration=20.0, dt=1e-3, control_dt=None)  # timing must stay consistent
        picks["vehicle"] = VehicleParams(
            mass=float(rng.uniform(0.3, 1.0)), ixx=float(rng.lognormal(-5, 0.3))
        )
        cases.append((f"random-{i}", Scenario(**picks)))
    return cases


CASES = _example_scenarios() + _built_scenarios()


@pytest.mark.parametrize("scn", [s for _, s in CASES], ids=[n for n, _ in CASES])
def test_round_trip_through_dict_and_toml(scn, tmp_path):
    d = scn.to_dict()
    assert Scenario.from_dict(d) == scn
    text = scn.to_toml()
    assert tomllib.loads(text) == tomllib.loads(dumps(d))
    assert Scenario.from_dict(tomllib.loads(text)) == scn
    path = tmp_path / "written.toml"
    assert scn.to_toml(path) == text
    back = Scenario.from_toml(path)
    assert back == scn
    for f in dataclasses.fields(Scenario):  # field by field, for a readable failure
        assert getattr(back, f.name) == getattr(scn, f.name), f.name
    assert back.to_toml() == text
    json.dumps(json_safe(d), allow_nan=False)  # what metrics.json holds


def test_every_field_is_written():
    d = Scenario(control_dt=2e-3, pid=CascadePIDConfig(model_mass=0.7)).to_dict()
    want = {f.name for f in dataclasses.fields(Scenario)} - {"disturbances"} | {"disturbance"}
    assert set(d) == want
    assert set(d["pid"]) == {f.name for f in dataclasses.fields(CascadePIDConfig)} - {
        "model_gravity"  # None: left out
    }
    assert d["pid"]["gains"]["z"] == {"kp": 10.0, "ki": 4.0, "kd": 5.0}
    assert set(d["afc"]) == {f.name for f in dataclasses.fields(AFCConfig)}
    assert (d["afc"]["gravity"], d["afc"]["thrust_for_attitude"]) == ("net", "post_afc")
    assert d["fuzzy_inertia"]["system"]["rules"] == [[2, 2, 1], [2, 1, 1], [1, 1, 0]]
    assert d["reference"]["kind"] == "step"


def test_a_custom_fuzzy_system_is_written_whole():
    scn = Scenario(
        scheme="pid-flafc",
        fuzzy_inertia=FuzzyInertiaConfig(
            MamdaniSystem(
                _CUSTOM_FIS.input1,
                _CUSTOM_FIS.input1,
                _CUSTOM_FIS.output[:3],
                ((0, 1, 2), (2, -1, 1), (1, 1, 0)),
                (0.0, 1.0),
            )
        ),
    )
    text = scn.to_toml()
    assert "[fuzzy_inertia.system]" in text
    assert Scenario.from_dict(tomllib.loads(text)).fuzzy_inertia.system == scn.fuzzy_inertia.system
    # A system with other set counts (3 x 2 rules, 5 output sets) round-trips as a table too.
    back = MamdaniSystem.from_dict(tomllib.loads(dumps({"s": _CUSTOM_FIS.to_dict()}))["s"])
    assert back == _CUSTOM_FIS


@pytest.mark.parametrize(
    "table,field",
    [
        ({"system": {"input1": [[0, 1, 2]]}}, "fuzzy_inertia.system.input2"),
        (
            {"system": {**_CUSTOM_FIS.to_dict(), "rules": [[0, 1], [1]]}},
            "fuzzy_inertia.system.rules",
        ),
        ({"system": {**_CUSTOM_FIS.to_dict(), "colour": 1}}, "fuzzy_inertia.system.colour"),
        ({"system": "big"}, "fuzzy_inertia.system"),
        ({"rules": [[0, 1, 2]], "system": {}}, "fuzzy_inertia.system"),
        ({"rules": [[0, 1, 2], [0, 1], [0]]}, "fuzzy_inertia.rules"),
        ({"fis": 3}, "fuzzy_inertia.fis"),
        ({"fis": "/nonexistent/x.fis"}, "fuzzy_inertia.fis"),
    ],
)
def test_bad_fuzzy_tables_name_the_field(table, field):
    with pytest.raises(ConfigError) as e:
        FuzzyInertiaConfig.from_dict(table)
    assert e.value.field == field, str(e.value)


def test_toml_writer_refuses_what_toml_cannot_hold():
    with pytest.raises(ConfigError) as e:
        Scenario(controller={"opts": {"gain": None}}).to_toml()
    assert e.value.field == "controller.opts.gain"
    with pytest.raises(ConfigError) as e:
        dumps({"t": {1: 2}})
    assert e.value.field == "t.1"


@pytest.mark.parametrize(
    "value",
    [
        0.1,
        1e-300,
        5e-324,
        1.7976931348623157e308,
        -0.0,
        math.inf,
        -math.inf,
        123456789012345678,
        -7,
        2**63 - 1,
        "",
        "\\",
        '"""',
        "'",
        "\x00\x1f",
        "日本",
        True,
        False,
        [],
        [[]],
        {},
    ],
)
def test_toml_writer_scalars_read_back_exactly(value):
    got = tomllib.loads(dumps({"v": value, "t": {"v": value}, "a": [{"v": value}]}))
    assert got == {"v": value, "t": {"v": value}, "a": [{"v": value}]}
    assert type(got["v"]) is type(value)
    if isinstance(value, float):
        assert math.copysign(1.0, got["v"]) == math.copysign(1.0, value)


def test_numpy_scalars_are_written_as_numbers():
    got = tomllib.loads(dumps({"a": np.float32(0.5), "b": np.int64(3), "c": np.bool_(True)}))
    assert got == {"a": 0.5, "b": 3, "c": True} and type(got["b"]) is int
