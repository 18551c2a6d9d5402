"""Sweep spec and base files are read like scenario files: one-line errors, relative paths."""

from __future__ import annotations

from pathlib import Path

import pytest

from quadafc import ConfigError, load_spec
from quadafc.cli import main
from quadafc.control.fis import load_fis

FIS = Path(__file__).resolve().parents[1] / "examples" / "flafc.fis"
SPEC = 'samples = 1\nschemes = ["pid-flafc"]\nbase_file = "cases/base.toml"\n'
SECRET = "s3cr3t-passw0rd"


def _tree(tmp_path: Path, base: bytes | str, spec: str = SPEC) -> Path:
    (tmp_path / "cases").mkdir()
    raw = base.encode() if isinstance(base, str) else base
    (tmp_path / "cases" / "base.toml").write_bytes(raw)
    (tmp_path / "spec.toml").write_text(spec)
    return tmp_path / "spec.toml"


def test_fis_in_a_base_file_is_relative_to_that_file(tmp_path, monkeypatch):
    spec = _tree(tmp_path, "duration = 1.0\n[fuzzy_inertia]\nfis = 'sys.fis'\n")
    (tmp_path / "cases" / "sys.fis").write_text(FIS.read_text())
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)  # neither the spec's folder nor the base file's
    (scn,) = load_spec(spec).scenarios(0)
    assert scn.fuzzy_inertia.system == load_fis(FIS) and scn.duration == 1.0


def test_fis_in_the_spec_base_table_is_relative_to_the_spec(tmp_path, monkeypatch):
    spec = tmp_path / "spec.toml"
    spec.write_text('samples = 1\nschemes = ["pid-flafc"]\n[base.fuzzy_inertia]\nfis = "s.fis"\n')
    (tmp_path / "s.fis").write_text(FIS.read_text())
    monkeypatch.chdir(tmp_path.parent)
    (scn,) = load_spec(spec).scenarios(0)
    assert scn.fuzzy_inertia.system == load_fis(FIS)


@pytest.mark.parametrize(
    "base,needle",
    [
        (b"duration = 1.0\n# caf\xe9\n", "UTF-8"),
        ("[vehicle\nmass = 1\n", "valid TOML"),
        (f"root:{SECRET}:0:0\n", "valid TOML"),
        ("[fuzzy_inertia]\nrules = [[0, 1], [1]]\n", "fuzzy_inertia.rules"),
        ("[fuzzy_inertia]\nfis = 'missing.fis'\n", "fuzzy_inertia.fis"),
    ],
)
def test_bad_base_files_are_one_line_exit_2(tmp_path, capsys, base, needle):
    spec = _tree(tmp_path, base)
    with pytest.raises(ConfigError):
        load_spec(spec)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and needle in err and "Traceback" not in err, err
    assert SECRET not in err


@pytest.mark.parametrize(
    "spec,field",
    [
        ("samples = 1\nbase_file = 3\n", "base_file"),
        ('samples = 1\nbase_file = "cases/nope.toml"\n', "base_file"),
        ("samples = 1\nbase = 3\n", "base"),
    ],
)
def test_bad_base_file_keys_name_the_field(tmp_path, spec, field):
    p = _tree(tmp_path, "duration = 1.0\n", spec)
    with pytest.raises(ConfigError) as e:
        load_spec(p)
    assert e.value.field == field, str(e.value)


def test_a_non_utf8_spec_is_a_config_error(tmp_path):
    p = tmp_path / "spec.toml"
    p.write_bytes(b"samples = 1\nname = 'caf\xe9'\n")
    with pytest.raises(ConfigError, match="UTF-8") as e:
        load_spec(p)
    assert e.value.field == "spec"


def test_a_drawn_gain_keeps_the_loops_other_gains():
    from quadafc import SweepSpec

    spec = SweepSpec.from_dict({
        "samples": 2, "schemes": ["pid"],
        "parameters": {"pid.gains.z.kp": {"dist": "grid", "values": [8.0, 12.0]}},
    })  # fmt: skip
    z = [spec.scenarios(i)[0].pid.gains["z"] for i in range(2)]
    assert [(g.kp, g.ki, g.kd) for g in z] == [(8.0, 4.0, 5.0), (12.0, 4.0, 5.0)]
