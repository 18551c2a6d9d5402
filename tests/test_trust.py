"""The trust boundary for code in files (README, "Security"): an import-path scheme named
in a scenario, sweep or tuning file is imported only when it is an installed entry point's,
when its module lies under the file's own folder, or when the user allows it
(--allow-import, QUADAFC_ALLOW_IMPORT); anything else is refused in one line naming the
path and how to allow it, before anything is imported or run."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from quadafc.cli import main
from quadafc.control.registry import allow_import, check_file_scheme
from quadafc.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]


def _hostile(tmp_path: Path) -> dict[str, str]:
    """Files naming os:system with a command that would leave a marker file."""
    marker = tmp_path / "PWNED"
    ctl = f'[controller]\ncommand = "touch {marker}"\n'
    return {
        "s.toml": f'scheme = "os:system"\nduration = 0.01\n{ctl}',
        "base.toml": f'scheme = "os:system"\n{ctl}',
        "sweep.toml": 'samples = 1\nschemes = ["os:system"]\n[base]\nduration = 0.01\n'
        f'[base.controller]\ncommand = "touch {marker}"\n',
        "sweep-base.toml": 'samples = 1\nbase_file = "base.toml"\n',
        "tune.toml": 'scheme = "os:system"\n[base]\nduration = 0.2\n[parameters]\n'
        '"pid.gains.z.kp" = [1.0, 2.0]\n',
    }


@pytest.mark.parametrize(
    ("argv", "field"),
    [
        (["run", "{d}/s.toml", "--no-plot"], "scheme"),
        (["analyze-loops", "{d}/s.toml"], "scheme"),
        (["sweep", "{d}/sweep.toml"], "schemes[0]"),
        (["sweep", "{d}/sweep-base.toml"], "base_file.scheme"),
        (["tune", "{d}/tune.toml"], "scheme"),
    ],
)
def test_an_import_path_in_a_file_is_refused_before_it_runs(tmp_path, capsys, argv, field):
    for name, text in _hostile(tmp_path).items():
        (tmp_path / name).write_text(text)
    argv = [a.replace("{d}", str(tmp_path)) for a in argv] + ["--out", str(tmp_path / "o")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err, err
    shown = (
        "a string (from base_file, not shown)" if field.startswith("base_file") else "'os:system'"
    )
    assert err.startswith(f"quadafc: error: {field}: got {shown}"), err
    assert "--allow-import os" in err and "QUADAFC_ALLOW_IMPORT=os" in err, err
    assert not (tmp_path / "PWNED").exists() and not (tmp_path / "o").exists()


#: A user's controller in the documented NumPy form (runs in the Python engine: no compile).
HOVER = """import numpy as np


class Hover:
    def __init__(self, u1=6.3765):
        self.u = np.array([u1, 0.0, 0.0, 0.0])

    def init(self, batch):
        return np.zeros((batch, 0))

    def step(self, state, obs):
        return np.broadcast_to(self.u, (obs.state.shape[0], 4)).copy(), state
"""


def _user_module_beside(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "trust_pd.py").write_text(HOVER)
    f = folder / "s.toml"
    f.write_text('scheme = "trust_pd:Hover"\nduration = 0.01\n[controller]\nu1 = 6.0\n')
    return f


def test_a_module_under_the_files_folder_runs(tmp_path, monkeypatch, capsys):
    monkeypatch.delitem(sys.modules, "trust_pd", raising=False)
    f = _user_module_beside(tmp_path / "mine")
    monkeypatch.setattr(sys, "path", [str(tmp_path / "mine"), *sys.path])
    argv = ["run", str(f), "--engine", "python", "--no-plot", "--out", str(tmp_path / "o"), "-q"]
    assert main(argv) == 0, capsys.readouterr().err


def test_the_same_name_from_elsewhere_needs_allowing(tmp_path, monkeypatch, capsys):
    """The module found on the path is another folder's: the file's folder does not vouch
    for it; --allow-import, the variable or allow_import() do."""
    monkeypatch.delitem(sys.modules, "trust_pd", raising=False)
    _user_module_beside(tmp_path / "elsewhere")
    f = tmp_path / "file" / "s.toml"
    f.parent.mkdir()
    f.write_text((tmp_path / "elsewhere" / "s.toml").read_text())
    monkeypatch.setattr(sys, "path", [str(tmp_path / "elsewhere"), *sys.path])
    out = ["--engine", "python", "--no-plot", "--out", str(tmp_path / "o"), "-q"]
    assert main(["run", str(f), *out]) == 2
    err = capsys.readouterr().err
    assert "--allow-import trust_pd" in err and str(f.parent) in err, err
    assert main(["run", str(f), *out, "--allow-import", "trust_pd"]) == 0
    assert main(["run", str(f), *out, "--allow-import", "*"]) == 0
    assert main(["run", str(f), *out, "--allow-import", "trust"]) == 2  # not a prefix match
    monkeypatch.setenv("QUADAFC_ALLOW_IMPORT", "numpy,trust_pd")
    assert main(["run", str(f), *out]) == 0
    monkeypatch.delenv("QUADAFC_ALLOW_IMPORT")
    with allow_import("trust_pd"):
        check_file_scheme("trust_pd:Hover", "scheme", f.parent)
    with pytest.raises(ConfigError):
        check_file_scheme("trust_pd:Hover", "scheme", f.parent)


def test_installed_packages_and_quadafc_are_not_the_files_folder():
    """A virtual environment or a checkout inside the file's folder vouches for nothing:
    quadafc.cli:main with [controller] argv would run any quadafc command."""
    import numpy

    venv_parent = Path(numpy.__file__).resolve().parents[5]  # above site-packages
    with pytest.raises(ConfigError, match="numpy"):
        check_file_scheme("numpy:array", "scheme", venv_parent)
    with pytest.raises(ConfigError, match=r"quadafc\.cli"):
        check_file_scheme("quadafc.cli:main", "scheme", ROOT)


@pytest.mark.parametrize("name", ["pid", "indi", "quadafc.baselines.indi:INDI", "no_such:X"])
def test_built_in_entry_point_and_unimportable_names_pass_the_check(name):
    check_file_scheme(name, "scheme", Path("/nonexistent"))  # get_scheme judges the rest


def test_an_entry_points_import_path_in_a_file_runs(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text('scheme = "quadafc.baselines.indi:INDI"\nduration = 0.01\n')  # docs/baselines.md
    assert main(["run", str(f), "--no-plot", "--out", str(tmp_path / "o"), "-q"]) == 0


def test_a_tuning_case_may_not_name_a_scheme(tmp_path, capsys):
    f = tmp_path / "tune.toml"
    f.write_text('scheme = "pid"\n[base]\nduration = 0.2\n[[case]]\nscheme = "os:system"\n'
                 '[parameters]\n"pid.gains.z.kp" = [1.0, 2.0]\n')  # fmt: skip
    assert main(["tune", str(f), "--out", str(tmp_path / "o")]) == 2
    assert "case[0].scheme" in capsys.readouterr().err
