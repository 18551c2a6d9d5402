"""One word for "when it starts": every reference, disturbance and gust takes ``start_time``;
the keys it replaced (``time``, ``delay``, ``start``) are still read from tables (TOML files,
saved manifests) silently, and from Python with a DeprecationWarning (docs/scenarios.md)."""

from __future__ import annotations

import dataclasses
import warnings

import pytest

from quadafc import ConfigError, PrefilteredStep, Pulse, Scenario, Step, StepReference
from quadafc.errors import renamed
from quadafc.signals.disturbances import disturbance_from_dict
from quadafc.signals.references import reference_from_dict
from quadafc.signals.wind import Gust, WindConfig

# (build from a table, the table without its start key, the old key)
CASES = {
    "reference step": (reference_from_dict, {"kind": "step", "x": 2.0}, "time"),
    "reference prefiltered_step": (
        reference_from_dict, {"kind": "prefiltered_step", "z": 3.0, "tau": 0.2}, "time"),
    "disturbance pulse": (
        disturbance_from_dict, {"kind": "pulse", "period": 0.5, "channels": ["x"]}, "delay"),
    "disturbance step": (disturbance_from_dict, {"kind": "step", "amplitude": -2.0}, "time"),
    "gust": (Gust.from_dict, {"amplitude": 2.0, "duration": 1.5}, "start"),
}  # fmt: skip


@pytest.mark.parametrize("case", sorted(CASES))
def test_old_key_in_a_table_builds_the_same_part_silently(case: str) -> None:
    build, table, old = CASES[case]
    new = build({**table, "start_time": 0.75})
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a file or a saved manifest loads without a warning
        was = build({**table, old: 0.75})
    assert was == new and new.start_time == 0.75


@pytest.mark.parametrize("case", sorted(CASES))
def test_both_keys_in_a_table_are_refused_naming_both(case: str) -> None:
    build, table, old = CASES[case]
    with pytest.raises(ConfigError) as e:
        build({**table, old: 1.0, "start_time": 2.0})
    assert e.value.field.endswith("." + old) and "start_time" in e.value.allowed


@pytest.mark.parametrize(
    ("cls", "old"),
    [
        (StepReference, "time"),
        (PrefilteredStep, "time"),
        (Pulse, "delay"),
        (Step, "time"),
        (Gust, "start"),
    ],
)
def test_old_keyword_and_attribute_warn_and_mean_start_time(cls: type, old: str) -> None:
    extra = {"amplitude": 1.0, "duration": 1.0} if cls is Gust else {}
    with pytest.warns(DeprecationWarning, match=f"{old}=.*start_time="):
        part = cls(**{old: 0.4}, **extra)
    assert part == cls(start_time=0.4, **extra)
    with pytest.warns(DeprecationWarning, match=f"{cls.__name__}.{old} is now"):
        assert getattr(part, old) == 0.4
    with pytest.raises(TypeError, match="both"):
        cls(**{old: 0.4, "start_time": 0.4}, **extra)
    # dataclasses.replace and the positional form know only the new name
    assert dataclasses.replace(part, start_time=0.9).start_time == 0.9


def test_a_manifest_written_with_the_old_keys_loads_as_the_same_scenario() -> None:
    """A scenario table as an earlier version saved it (old keys everywhere) is the scenario
    this version saves with ``start_time``; the saved table has no old key left."""
    scn = Scenario(
        reference=PrefilteredStep(x=0.5, start_time=0.3),
        disturbances=(Pulse(start_time=0.2, channels=("z",)), Step(start_time=1.0)),
        wind=WindConfig(gusts=(Gust(amplitude=2.0, start_time=0.5, duration=1.0),)),
    )
    table = scn.to_dict()
    assert table["reference"]["start_time"] == 0.3 and "time" not in table["reference"]
    assert [d.get("start_time") for d in table["disturbance"]] == [0.2, 1.0]
    old = {**table, "reference": _rename(table["reference"], "time")}
    old["disturbance"] = [_rename(table["disturbance"][0], "delay"),
                          _rename(table["disturbance"][1], "time")]  # fmt: skip
    old["wind"] = {**table["wind"], "gust": [_rename(table["wind"]["gust"][0], "start")]}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert Scenario.from_dict(old, name=scn.name) == scn


def _rename(d: dict, old: str) -> dict:
    out = {k: v for k, v in d.items() if k != "start_time"}
    out[old] = d["start_time"]
    return out


def test_renamed_refuses_a_mapping_that_is_not_a_rename() -> None:
    @dataclasses.dataclass(frozen=True)
    class Part:
        start_time: float = 0.0

    with pytest.raises(TypeError, match="not a renamed field"):
        renamed(delay="begin")(Part)
    with pytest.raises(TypeError, match="not a renamed field"):
        renamed(start_time="start_time")(Part)


def test_a_sweep_path_with_the_old_name_sets_the_key_the_base_has() -> None:
    """``disturbance[0].delay`` over a base table written with ``start_time`` (the bundled
    scenarios are) replaces it, and the new name over an old base too."""
    from quadafc.io import set_path

    for base_key, path_key in (("start_time", "delay"), ("delay", "start_time")):
        d = {"disturbance": [{"kind": "pulse", base_key: 1.0}]}
        set_path(d, f"disturbance[0].{path_key}", 0.25)
        assert d == {"disturbance": [{"kind": "pulse", base_key: 0.25}]}
        assert Scenario.from_dict(d).disturbances[0].start_time == 0.25
