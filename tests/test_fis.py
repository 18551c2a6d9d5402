"""Loading MATLAB .fis files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from quadafc import ConfigError, FuzzyInertiaConfig, Scenario
from quadafc.control.fis import load_fis, parse_fis

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "flafc.fis"


def test_example_fis_is_the_table1_system():
    assert load_fis(EXAMPLE) == FuzzyInertiaConfig().system


def test_fis_from_scenario_toml(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(f"scheme = 'pid-flafc'\n[fuzzy_inertia]\nfis = '{EXAMPLE}'\n")
    assert Scenario.from_toml(p).fuzzy_inertia == FuzzyInertiaConfig()


def _edit(old: str, new: str) -> str:
    text = EXAMPLE.read_text()
    assert old in text
    return text.replace(old, new)


def test_trapmf_and_dont_care():
    old_out = "[Input2]\nName='response'\nRange=[0 1]\nNumMFs=3\nMF1='S':'trimf',[-0.5 0 0.5]"
    new_out = "[Input2]\nName='response'\nRange=[0 1]\nNumMFs=3\nMF1='S':'trapmf',[-1 -0.5 0 0.5]"
    system = parse_fis(_edit(old_out, new_out))
    assert system.input2[0] == (-1.0, -0.5, 0.0, 0.5)
    head = EXAMPLE.read_text().split("[Rules]")[0]
    dont_care = parse_fis(head + "[Rules]\n0 1, 2 (1) : 1\n")
    assert [row[0] for row in dont_care.rules] == [1, 1, 1]
    assert all(v == -1 for row in dont_care.rules for v in row[1:])
    assert np.isfinite(dont_care(np.array([0.2]), np.array([0.1]))).all()


@pytest.mark.parametrize(
    "old,new,needle",
    [
        ("Type='mamdani'", "Type='sugeno'", "fis.System.Type"),
        ("DefuzzMethod='centroid'", "DefuzzMethod='bisector'", "fis.System.DefuzzMethod"),
        ("AndMethod='min'", "AndMethod='prod'", "fis.System.AndMethod"),
        ("MF1='S':'trimf',[-0.5 0 0.5]", "MF1='S':'gaussmf',[0.2 0]", "gaussmf"),
        ("1 1, 3 (1) : 1", "1 1, 3 (0.5) : 1", "rule weight"),
        ("1 1, 3 (1) : 1", "1 1, 3 (1) : 2", "OR connection"),
        ("1 1, 3 (1) : 1", "-1 1, 3 (1) : 1", "NOT"),
        ("NumInputs=2", "NumInputs=3", "2 inputs and 1 output"),
    ],
)
def test_unsupported_features_are_named(old, new, needle):
    with pytest.raises(ConfigError, match=needle) as e:
        parse_fis(_edit(old, new))
    assert "unsupported" in str(e.value) or needle.startswith("fis.System")


def test_repeated_rules_merge_before_expanding():
    """Thousands of repeated don't-care lines (a 250 kB file) give the system one line gives:
    the parser merges them first, so its work grows with the file, not with lines x sets."""
    head = EXAMPLE.read_text().split("[Rules]")[0]
    once = parse_fis(head + "[Rules]\n0 0, 2 (1) : 1\n")
    many = parse_fis(head + "[Rules]\n" + "0 0, 2 (1) : 1\n" * 16_000)
    assert many == once and all(v == 1 for row in many.rules for v in row)


def test_oversized_systems_are_refused_before_their_sets_are_read():
    from quadafc.control.fis import MAX_FIS_BYTES, MAX_INPUT_SETS

    text = EXAMPLE.read_text().replace("NumMFs=3", f"NumMFs={MAX_INPUT_SETS + 1}", 1)
    with pytest.raises(ConfigError, match=r"fis\.Input1\.NumMFs"):
        parse_fis(text)  # MF4.. are absent: the count is refused first
    with pytest.raises(ConfigError, match=f"at most {MAX_FIS_BYTES}"):
        parse_fis(EXAMPLE.read_text() + "%" * MAX_FIS_BYTES)


def test_output_range_is_honoured_by_the_compiled_scheme(tmp_path):
    """The output's Range maps onto inertia_range: a file on [0 2] with every output set
    doubled gives the same run as the [0 1] file (compiled FLAFC, AFC on z)."""
    from quadafc import paper_disturbance, simulate

    text = EXAMPLE.read_text()
    head, out = text.split("[Output1]")
    out_sets, rules = out.split("[Rules]")
    doubled = out_sets.replace("Range=[0 1]", "Range=[0 2]")
    for old, new in (("[-0.5 0 0.5]", "[-1 0 1]"), ("[0 0.5 1]", "[0 1 2]"),
                     ("[0.5 1 1.5]", "[1 2 3]")):  # fmt: skip
        assert old in doubled
        doubled = doubled.replace(old, new)
    wide = tmp_path / "wide.fis"
    wide.write_text(head + "[Output1]" + doubled + "[Rules]" + rules)
    runs = []
    for f in (EXAMPLE, wide):
        scn = Scenario(scheme="pid-flafc", duration=2.0, disturbances=paper_disturbance("sine"),
                       fuzzy_inertia=FuzzyInertiaConfig(system=load_fis(f)))  # fmt: skip
        runs.append(simulate(scn))
    np.testing.assert_allclose(runs[1].inertia, runs[0].inertia, rtol=1e-12, atol=1e-15)
    assert np.ptp(runs[0].inertia[0, :, 2]) > 0  # the fuzzy estimate moves
