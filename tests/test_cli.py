"""The command line: outputs and every error path."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

import quadafc
from quadafc import COLUMNS, Scenario
from quadafc.cli import main


def test_run_writes_the_three_files(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["run", "--disturbance", "pulse", "--duration", "4", "--out", str(out)])
    assert code == 0
    df = pd.read_csv(out / "timeseries.csv")
    assert tuple(df.columns) == COLUMNS
    assert len(df) == 4001 and np.isfinite(df.to_numpy()).all()
    m = json.loads((out / "metrics.json").read_text())
    assert m["outcome"] == "completed" and set(m["axes"]) == {"x", "y", "z", "psi"}
    assert (out / "response.png").stat().st_size > 10_000
    printed = capsys.readouterr().out
    assert "settling_time" in printed and "rms_jerk" in printed
    # The pulse is on z, phi, theta by default, with the paper's timing.
    assert df.loc[df.t == 1.0, "d_z"].item() == 1.0 and df.loc[df.t == 1.6, "d_z"].item() == 0.0


def test_metrics_are_recomputed_from_the_csv(tmp_path):
    from quadafc.analysis.metrics import axis_metrics

    out = tmp_path / "r"
    assert (
        main(["run", "--disturbance", "sine", "--duration", "5", "--out", str(out), "--no-plot"])
        == 0
    )
    df = pd.read_csv(out / "timeseries.csv")
    m = json.loads((out / "metrics.json").read_text())
    got = axis_metrics(
        df.t.to_numpy(), df.z.to_numpy(), df.z_ref.to_numpy(), df.z_ddot.to_numpy(), 0.0
    )
    for k, v in got.items():
        if np.isnan(v):  # undefined (e.g. never settles in 5 s) is written as null
            assert m["axes"]["z"][k] is None, k
        else:
            assert m["axes"]["z"][k] == pytest.approx(v, rel=1e-6), k


def test_scenario_file_and_overrides(tmp_path):
    scn = tmp_path / "s.toml"
    scn.write_text("duration = 10.0\n[vehicle]\nmass = 0.7\n")
    out = tmp_path / "o"
    assert main(["run", str(scn), "--duration", "1", "--out", str(out), "--no-plot"]) == 0
    assert len(pd.read_csv(out / "timeseries.csv")) == 1001
    # metrics.json records the resolved scenario (file, then flags) and the version.
    m = json.loads((out / "metrics.json").read_text())
    assert m["quadafc_version"] == quadafc.__version__
    want = Scenario.from_toml(scn).replace(duration=1.0)
    assert Scenario.from_dict(m["scenario"]) == want
    assert m["scenario"]["vehicle"]["mass"] == 0.7 and m["scenario"]["pid"]["gains"]["z"]["ki"] == 4


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["run", "--scheme", "lqr"], "scheme: got 'lqr'; allowed: one of pid"),
        (["run", "--duration", "abc"], "--duration: got 'abc'; allowed: a finite number > 0"),
        (["run", "--duration", "-3"], "--duration: got '-3'; allowed: a finite number > 0"),
        (["run", "--dt", "5", "--duration", "1"], "dt: got 5.0; allowed: a step no larger"),
        (["run", "--axes", "z,w", "--disturbance", "sine"], "--axes: got 'z,w'"),
        (["run", "--axes", "z"], "--axes: got 'z'; allowed: only together with --disturbance"),
        (["run", "--disturbance", "wind"], "--disturbance: got 'wind'"),
        (["frobnicate"], "got 'frobnicate'; allowed: one of"),
    ],
)
def test_cli_errors_are_one_line_exit_2(argv, needle, capsys, tmp_path):
    with pytest.raises(SystemExit) as e:
        code = main([*argv, "--out", str(tmp_path / "x")] if argv[0] == "run" else argv)
        raise SystemExit(code)
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1, err
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize(
    "text,needle",
    [
        ("[vehicle]\nmass = -0.65\n", "vehicle.mass: got -0.65; allowed: a finite number > 0"),
        ("[vehicle\nmass = 1\n", "allowed: valid TOML"),
        ("[vehicle]\nwingspan = 1.0\n", "vehicle.wingspan: got 1.0; allowed: one of the keys"),
        ("[vehicle]\nmass = 'heavy'\n", "vehicle.mass: got 'heavy'; allowed: a finite number > 0"),
        ("dt = 1.0\nduration = 0.5\n", "dt: got 1.0; allowed: a step no larger than duration"),
    ],
)
def test_bad_scenario_files_exit_2(tmp_path, capsys, text, needle):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    assert main(["run", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1, err


def test_no_traceback_from_the_installed_command(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("[vehicle]\nmass = -1\n")
    proc = subprocess.run(
        [sys.executable, "-m", "quadafc.cli", "run", str(p)], capture_output=True, text=True
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and "vehicle.mass" in proc.stderr


def test_diverging_run_exits_3_and_writes_finite_files(tmp_path, capsys):
    p = tmp_path / "wild.toml"
    p.write_text(
        "duration = 4.0\n[[disturbance]]\nkind = 'step'\namplitude = 400.0\ntime = 0.5\n"
        "channels = ['phi']\n"
    )
    out = tmp_path / "o"
    assert main(["run", str(p), "--out", str(out), "--no-plot"]) == 3
    err = capsys.readouterr().err
    assert re.search(r"diverged at t = 0\.\d+ s: x=", err) and "phi=" in err
    df = pd.read_csv(out / "timeseries.csv")
    assert np.isfinite(df.to_numpy()).all() and df.t.iloc[-1] < 1.0
    m = json.loads((out / "metrics.json").read_text())
    assert m["outcome"] == "diverged" and 0.5 < m["divergence"]["time"] < 1.0


def test_help_is_complete(capsys):
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    text = capsys.readouterr().out
    for flag in ("--scheme", "--disturbance", "--axes", "--duration", "--dt", "--out", "--engine"):
        assert flag in text
    assert main(["schemes"]) == 0
    assert "pid" in capsys.readouterr().out


@pytest.mark.parametrize("scheme", ["pid-afc", "pid-ilafc", "pid-flafc", "st-fpid", "st-fpid-afc"])
def test_every_scheme_runs_from_the_cli(tmp_path, scheme):
    out = tmp_path / scheme
    argv = ["run", "--scheme", scheme, "--disturbance", "sine", "--duration", "2"]
    assert main([*argv, "--out", str(out), "--no-plot"]) == 0
    df = pd.read_csv(out / "timeseries.csv")
    assert np.isfinite(df.to_numpy()).all()
    if scheme != "st-fpid":
        assert "IN_z" in df.columns


def test_warnings_are_one_line(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text("duration = 0.05\n[reference]\npsi = 0.6\n")
    assert main(["run", str(f), "--out", str(tmp_path / "o"), "--no-plot", "-q"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("quadafc: warning: ") and "psi" in err[0], err


def test_the_documented_csv_columns_are_the_columns():
    """docs/architecture.md lists the stable CSV columns; the code's COLUMNS must be them,
    in that order (a rename in either place fails here)."""
    import re
    from pathlib import Path

    from quadafc import COLUMNS

    doc = (Path(__file__).resolve().parents[1] / "docs" / "architecture.md").read_text()
    para = doc[doc.index("CSV columns are stable:") : doc.index("(disturbance channels")]
    names = []
    for chunk in re.findall(r"`([^`]*)`", para):
        for name in (n.strip() for n in chunk.split(",")):
            m = re.fullmatch(r"(\w+?)(\d)\.\.(\w+?)(\d)", name)  # omega1..omega4
            if m:
                names += [f"{m.group(1)}{i}" for i in range(int(m.group(2)), int(m.group(4)) + 1)]
            elif name:
                names.append(name)
    assert tuple(names) == COLUMNS


def test_python_dash_m_quadafc_is_the_command_line():
    out = subprocess.run([sys.executable, "-m", "quadafc", "schemes"], capture_output=True,
                         text=True, check=False)  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert "pid-afc" in out.stdout
