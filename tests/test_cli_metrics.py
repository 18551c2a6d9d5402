"""quadafc run: metrics at the full rate with --save-every, --metrics-from, clipped rotors."""

from __future__ import annotations

import json
import re

import pandas as pd
import pytest

from quadafc import Scenario
from quadafc.cli import main


def _run(tmp_path, name, *flags):
    out = tmp_path / name
    argv = ["run", "--disturbance", "sine", "--duration", "2", "--out", str(out), "--no-plot"]
    assert main([*argv, *flags]) == 0
    return out, json.loads((out / "metrics.json").read_text())


def test_save_every_thins_the_csv_not_the_metrics(tmp_path, capsys):
    _, full = _run(tmp_path, "full", "--metrics-from", "0.5")
    out, thin = _run(tmp_path, "thin", "--metrics-from", "0.5", "--save-every", "50")
    assert len(pd.read_csv(out / "timeseries.csv")) == 41
    assert thin["axes"] == full["axes"] and thin["window"] == full["window"]
    assert thin["window"]["start"] == 0.5 and thin["window"]["end"] == 2.0
    assert thin["scenario"]["metrics"]["window"] == [0.5, None]  # JSON: inf as null
    assert Scenario.from_dict(thin["scenario"]).metrics.window == (0.5, float("inf"))
    printed = capsys.readouterr().out
    assert "from 0.5 s to 2 s (metrics window)" in printed
    assert re.search(r"clipped rotor samples: [0-9]+ ", printed)


def test_metrics_from_beyond_the_run_is_refused(tmp_path, capsys):
    code = main(["run", "--duration", "1", "--metrics-from", "3", "--out", str(tmp_path / "x")])
    assert code == 2
    err = capsys.readouterr().err
    assert "metrics.window" in err and "Traceback" not in err


@pytest.mark.parametrize("bad", ["-1", "inf", "abc"])
def test_metrics_from_must_be_a_time(tmp_path, capsys, bad):
    try:
        code = main(["run", "--metrics-from", bad, "--out", str(tmp_path / "x")])
    except SystemExit as e:  # argparse's own refusal
        code = e.code
    assert code == 2
    err = capsys.readouterr().err
    assert "--metrics-from" in err and "Traceback" not in err
