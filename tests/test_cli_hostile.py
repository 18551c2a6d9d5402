"""Hostile input to the command line: every case gives one line on stderr naming the field,
no traceback, and exit 2 (bad input) or 3 (the run diverged).

Each case is (id, argv, files, exit code, needle): ``files`` are written into the test's
folder first (str as UTF-8, bytes as they are), ``{d}`` in argv is that folder, and the single
stderr line must contain ``needle`` (the field). Runs are 10 ms long and go through
``quadafc.cli.main`` in process; a few at the end go through the installed command.
"""

from __future__ import annotations

import errno
import json
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from quadafc import ConfigError, Scenario, VehicleParams
from quadafc.cli import main

EXAMPLE_FIS = (Path(__file__).resolve().parents[1] / "examples" / "flafc.fis").read_text()
SHORT = ["--duration", "0.01", "--no-plot"]
SECRET = "hunter2-do-not-print"


def _fis(old: str, new: str) -> str:
    assert old in EXAMPLE_FIS, old
    return EXAMPLE_FIS.replace(old, new, 1)


def _flafc(fis_text: str | bytes) -> dict[str, str | bytes]:
    """A pid-flafc scenario whose fis path is relative to the scenario file."""
    toml = "duration = 0.01\nscheme = 'pid-flafc'\n[fuzzy_inertia]\nfis = 'sys.fis'\n"
    return {"s.toml": toml, "sys.fis": fis_text}


def _toml(text: str | bytes) -> dict[str, str | bytes]:
    return {"s.toml": text}


RUN_S = ["run", "{d}/s.toml", "--no-plot", "--out", "{d}/out"]
DEEP_ARRAY = "x = " + "[" * 5000 + "]" * 5000 + "\n"
DEEP_TABLE = "x = " + "{a = " * 3000 + "1" + "}" * 3000 + "\n"

CASES = [
    # -- flags ---------------------------------------------------------------------------
    ("duration-negative", ["run", "--duration", "-1"], {}, 2, "--duration: got '-1'"),
    ("duration-text", ["run", "--duration", "abc"], {}, 2, "--duration: got 'abc'"),
    ("duration-nan", ["run", "--duration", "nan"], {}, 2, "--duration"),
    ("duration-inf", ["run", "--duration", "inf"], {}, 2, "--duration"),
    ("duration-zero", ["run", "--duration", "0"], {}, 2, "--duration"),
    ("duration-missing-value", ["run", "--duration"], {}, 2, "--duration: got nothing"),
    ("duration-not-multiple", ["run", "--duration", "0.0105"], {}, 2, "duration"),
    ("dt-zero", ["run", "--dt", "0"], {}, 2, "--dt"),
    ("dt-negative", ["run", "--dt", "-1e-3"], {}, 2, "--dt"),
    ("dt-text", ["run", "--dt", "fast"], {}, 2, "--dt"),
    ("dt-above-duration", ["run", "--dt", "5", "--duration", "1"], {}, 2, "dt: got 5.0"),
    ("control-dt-zero", ["run", "--control-dt", "0"], {}, 2, "--control-dt"),
    ("control-dt-not-multiple", ["run", *SHORT, "--control-dt", "0.0015"], {}, 2, "control_dt"),
    ("scheme-unknown", ["run", "--scheme", "lqr"], {}, 2, "--scheme: got 'lqr'"),
    ("disturbance-unknown", ["run", "--disturbance", "wind"], {}, 2, "--disturbance"),
    ("axes-unknown", ["run", "--disturbance", "sine", "--axes", "z,w"], {}, 2, "--axes"),
    ("axes-repeated", ["run", "--disturbance", "sine", "--axes", "z,z"], {}, 2, "--axes"),
    ("axes-alone", ["run", *SHORT, "--axes", "z"], {}, 2, "--axes"),
    ("engine-unknown", ["run", "--engine", "warp"], {}, 2, "--engine"),
    ("seed-negative", ["run", *SHORT, "--seed", "-1"], {}, 2, "--seed: got '-1'"),
    ("seed-text", ["run", *SHORT, "--seed", "x"], {}, 2, "--seed: got 'x'"),
    (
        "motor-tau-negative",
        ["run", "{d}/s.toml", "--no-plot"],
        {"s.toml": "duration = 0.01\n[actuators]\nmodel = 'rotors'\ntau = -0.02\n"},
        2,
        "actuators.tau",
    ),
    (
        "omega-max-below-hover",
        ["run", "{d}/s.toml", "--no-plot"],
        {"s.toml": "duration = 0.01\n[actuators]\nmodel = 'rotors'\nomega_max = 100.0\n"},
        2,
        "actuators.omega_max",
    ),
    (
        "imu-latency-fraction",
        ["run", "{d}/s.toml", "--no-plot"],
        {
            "s.toml": "duration = 0.01\n[sensors]\nmodel = 'imu'\n[sensors.accelerometer]\n"
            "latency = 0.0015\n"
        },
        2,
        "sensors.accelerometer.latency",
    ),
    (
        "imu-noise-negative",
        ["run", "{d}/s.toml", "--no-plot"],
        {
            "s.toml": "duration = 0.01\n[sensors]\nmodel = 'imu'\n[sensors.gyroscope]\n"
            "noise_density = -1e-4\n"
        },
        2,
        "sensors.gyroscope.noise_density",
    ),
    (
        "sensor-keys-without-imu",
        ["run", "{d}/s.toml", "--no-plot"],
        {"s.toml": "duration = 0.01\n[sensors.pose]\nlatency = 0.002\n"},
        2,
        "sensors.pose",
    ),
    (
        "wind-sigma-negative",
        ["run", "{d}/s.toml", "--no-plot"],
        {
            "s.toml": "duration = 0.01\n[wind]\nturbulence = 'custom'\nsigma = [1, -1, 1]\n"
            "length = [10, 10, 10]\n"
        },
        2,
        "wind.sigma",
    ),
    (
        "wind-unknown-key",
        ["run", "{d}/s.toml", "--no-plot"],
        {"s.toml": "duration = 0.01\n[wind]\ngustiness = 3\n"},
        2,
        "wind.gustiness",
    ),
    ("frequency-unit", ["run", "--frequency-unit", "kHz"], {}, 2, "--frequency-unit"),
    ("save-every-zero", ["run", "--save-every", "0"], {}, 2, "--save-every"),
    ("save-every-text", ["run", "--save-every", "x"], {}, 2, "--save-every"),
    ("unknown-flag", ["run", "--foo"], {}, 2, "--foo"),
    ("unknown-command", ["frobnicate"], {}, 2, "frobnicate"),
    ("study-reference", ["study", "--reference", "wiggle"], {}, 2, "--reference"),
    ("sweep-workers-zero", ["sweep", "x.toml", "--workers", "0"], {}, 2, "--workers"),
    ("sweep-workers-text", ["sweep", "x.toml", "--workers", "many"], {}, 2, "--workers"),
    # -- sizes too large for memory: refused before running, with the number --------------
    ("dt-1e-9", ["run", "--dt", "1e-9"], {}, 2, "--dt: got 1e-09"),
    ("duration-1e7", ["run", "--duration", "1e7"], {}, 2, "--duration"),
    ("duration-1e9-file", RUN_S, _toml("duration = 1e9\n"), 2, "duration: got 1000000000.0"),
    # -- scenario files ------------------------------------------------------------------
    ("scenario-missing", ["run", "{d}/nope.toml"], {}, 2, "scenario"),
    ("scenario-is-folder", ["run", "{d}"], {}, 2, "scenario"),
    ("scenario-latin1", RUN_S, _toml(b"name = 'caf\xe9'\n"), 2, "UTF-8"),
    ("scenario-utf16", RUN_S, _toml("duration = 0.01\n".encode("utf-16")), 2, "UTF-8"),
    ("scenario-bom-then-bad-key", RUN_S, _toml("\ufeffwingspan = 1.0\n"), 2, "wingspan"),
    ("scenario-not-toml", RUN_S, _toml("[vehicle\nmass = 1\n"), 2, "valid TOML"),
    ("scenario-deep-arrays", RUN_S, _toml(DEEP_ARRAY), 2, "nested"),
    ("scenario-deep-tables", RUN_S, _toml(DEEP_TABLE), 2, "nested"),
    ("scenario-oversized", RUN_S, _toml("# x\n" * 300_000), 2, "at most"),
    ("scenario-binary", RUN_S, _toml(bytes(range(256))), 2, "scenario"),
    ("unknown-key", RUN_S, _toml("wingspan = 3\n"), 2, "wingspan"),
    ("scheme-number", RUN_S, _toml("scheme = 5\n"), 2, "scheme"),
    ("duration-string", RUN_S, _toml("duration = 'long'\n"), 2, "duration"),
    ("dt-bool", RUN_S, _toml("dt = true\n"), 2, "dt"),
    ("mass-negative", RUN_S, _toml("[vehicle]\nmass = -0.65\n"), 2, "vehicle.mass"),
    ("mass-string", RUN_S, _toml("[vehicle]\nmass = 'heavy'\n"), 2, "vehicle.mass"),
    ("mass-nan", RUN_S, _toml("[vehicle]\nmass = nan\n"), 2, "vehicle.mass"),
    ("mass-inf", RUN_S, _toml("[vehicle]\nmass = inf\n"), 2, "vehicle.mass"),
    ("vehicle-not-table", RUN_S, _toml("vehicle = 3\n"), 2, "vehicle"),
    ("vehicle-unknown-key", RUN_S, _toml("[vehicle]\nwingspan = 1.0\n"), 2, "vehicle.wingspan"),
    ("initial-state-short", RUN_S, _toml("initial_state = [0, 0]\n"), 2, "initial_state"),
    ("initial-state-name", RUN_S, _toml("[initial_state]\nw = 1\n"), 2, "initial_state.w"),
    (
        "initial-state-text",
        RUN_S,
        _toml("initial_state = [0,0,0,0,0,0,0,0,0,0,0,'a']\n"),
        2,
        "initial_state.psi_dot",
    ),
    ("disturbance-not-array", RUN_S, _toml("disturbance = 3\n"), 2, "disturbance"),
    ("disturbance-kind", RUN_S, _toml("[[disturbance]]\nkind = 'wind'\n"), 2, "kind"),
    (
        "disturbance-nan",
        RUN_S,
        _toml("[[disturbance]]\nkind = 'sine'\namplitude = nan\n"),
        2,
        "amplitude",
    ),
    ("reference-kind", RUN_S, _toml("[reference]\nkind = 'zigzag'\n"), 2, "reference.kind"),
    (
        "divergence-negative",
        RUN_S,
        _toml("[divergence]\nmax_tilt_deg = -1\n"),
        2,
        "divergence.max_tilt_deg",
    ),
    ("metrics-not-table", RUN_S, _toml("metrics = 3\n"), 2, "metrics"),
    ("control-dt-file", RUN_S, _toml("duration = 0.01\ncontrol_dt = 0.0015\n"), 2, "control_dt"),
    # -- fuzzy rule tables ---------------------------------------------------------------
    (
        "rules-ragged",
        RUN_S,
        _toml("[fuzzy_inertia]\nrules = [[2, 2, 1], [2, 1], [1, 1, 0]]\n"),
        2,
        "fuzzy_inertia.rules",
    ),
    ("rules-text", RUN_S, _toml("[fuzzy_inertia]\nrules = 'abc'\n"), 2, "fuzzy_inertia.rules"),
    ("rules-flat", RUN_S, _toml("[fuzzy_inertia]\nrules = [1, 2, 3]\n"), 2, "fuzzy_inertia.rules"),
    (
        "rules-float",
        RUN_S,
        _toml("[fuzzy_inertia]\nrules = [[2.0, 2, 1], [2, 1, 1], [1, 1, 0]]\n"),
        2,
        "fuzzy_inertia.rules",
    ),
    (
        "rules-4x4",
        RUN_S,
        _toml("[fuzzy_inertia]\nrules = [[1,1,1,1],[1,1,1,1],[1,1,1,1],[1,1,1,1]]\n"),
        2,
        "rules",
    ),
    (
        "rules-index",
        RUN_S,
        _toml("[fuzzy_inertia]\nrules = [[2, 2, 7], [2, 1, 1], [1, 1, 0]]\n"),
        2,
        "rules",
    ),
    (
        "self-tuning-ragged",
        RUN_S,
        _toml("[self_tuning]\nkp_rules = [[0, 1], [1]]\n"),
        2,
        "self_tuning.kp_rules",
    ),
    # -- .fis files (the path is relative to the scenario file) ---------------------------
    ("fis-path-number", RUN_S, _toml("[fuzzy_inertia]\nfis = 3\n"), 2, "fuzzy_inertia.fis"),
    ("fis-missing", RUN_S, _toml("[fuzzy_inertia]\nfis = 'none.fis'\n"), 2, "fis"),
    ("fis-range-one-number", RUN_S, _flafc(_fis("Range=[0 1]", "Range=[0]")), 2, "Input1.Range"),
    (
        "fis-range-inverted",
        RUN_S,
        _flafc(_fis("Name='inertia'\nRange=[0 1]", "Name='inertia'\nRange=[1 0]")),
        2,
        "Output1.Range",
    ),
    ("fis-range-nan", RUN_S, _flafc(_fis("Range=[0 1]", "Range=[0 nan]")), 2, "Input1.Range"),
    ("fis-nummfs-text", RUN_S, _flafc(_fis("NumMFs=3", "NumMFs=abc")), 2, "Input1.NumMFs"),
    ("fis-nummfs-huge", RUN_S, _flafc(_fis("NumMFs=3", "NumMFs=100000")), 2, "Input1.NumMFs"),
    ("fis-nummfs-fraction", RUN_S, _flafc(_fis("NumMFs=3", "NumMFs=2.5")), 2, "Input1.NumMFs"),
    ("fis-param-nan", RUN_S, _flafc(_fis("[-0.5 0 0.5]", "[-0.5 nan 0.5]")), 2, "Input1.MF1"),
    ("fis-param-inf", RUN_S, _flafc(_fis("[0 0.5 1]", "[0 0.5 inf]")), 2, "Input1.MF2"),
    ("fis-param-unordered", RUN_S, _flafc(_fis("[-0.5 0 0.5]", "[0.5 0 -0.5]")), 2, "Input1.MF1"),
    (
        "fis-sets-fewer-than-rules",
        RUN_S,
        _flafc(_fis("NumMFs=3\nMF1", "NumMFs=2\nMF1")),
        2,
        "fis.Rules (line",
    ),
    (
        "fis-two-sets",
        RUN_S,
        _flafc(
            _fis("NumMFs=3\nMF1", "NumMFs=2\nMF1").split("[Rules]")[0] + "[Rules]\n1 1, 1 (1) : 1\n"
        ),
        2,
        "fuzzy_inertia.system",
    ),
    ("fis-rule-index", RUN_S, _flafc(_fis("1 1, 3 (1) : 1", "4 1, 3 (1) : 1")), 2, "fis.Rules"),
    ("fis-rule-conflict", RUN_S, _flafc(EXAMPLE_FIS + "0 0, 1 (1) : 1\n"), 2, "fis.Rules"),
    ("fis-rule-garbage", RUN_S, _flafc(EXAMPLE_FIS + "1 1 1 1\n"), 2, "fis.Rules"),
    ("fis-inputs-text", RUN_S, _flafc(_fis("NumInputs=2", "NumInputs=abc")), 2, "NumInputs"),
    ("fis-no-input2", RUN_S, _flafc(EXAMPLE_FIS.replace("[Input2]", "[Other]")), 2, "Input2"),
    ("fis-empty", RUN_S, _flafc(""), 2, "fis"),
    ("fis-latin1", RUN_S, _flafc(EXAMPLE_FIS.encode() + b"% caf\xe9\n"), 2, "UTF-8"),
    ("fis-oversized", RUN_S, _flafc(EXAMPLE_FIS + "1 1, 3 (1) : 1\n" * 20_000), 2, "at most"),
    ("fis-not-a-fis", RUN_S, _flafc(f"password = {SECRET}\n"), 2, "fis"),
    # -- output folders --------------------------------------------------------------------
    ("out-is-file", ["run", *SHORT, "--out", "{d}/f"], {"f": "x"}, 2, "--out"),
    ("out-under-file", ["run", *SHORT, "--out", "{d}/f/run"], {"f": "x"}, 2, "--out"),
    ("out-name-too-long", ["run", *SHORT, "--out", "{d}/" + "n" * 300], {}, 2, "--out"),
    ("scenario-name-too-long", ["run", "{d}/" + "n" * 300 + ".toml"], {}, 2, "scenario"),
    ("study-out-is-file", ["study", "--out", "{d}/f"], {"f": "x"}, 2, "--out"),
    # -- sweeps: the spec file's own faults ---------------------------------------------------
    ("sweep-spec-missing", ["sweep", "{d}/nope.toml"], {}, 2, "spec"),
    ("sweep-spec-latin1", ["sweep", "{d}/s.toml"], _toml(b"name = 'caf\xe9'\n"), 2, "UTF-8"),
    ("sweep-spec-deep", ["sweep", "{d}/s.toml"], _toml(DEEP_ARRAY), 2, "nested"),
    ("sweep-report-missing", ["sweep-report", "{d}/none"], {}, 2, "none"),
    # -- divergence: exit 3 -----------------------------------------------------------------
    ("mass-denormal", RUN_S, _toml("duration = 0.01\n[vehicle]\nmass = 5e-324\n"), 3, "diverged"),
    (
        "mass-denormal-python",
        [*RUN_S, "--engine", "python"],
        _toml("duration = 0.01\n[vehicle]\nmass = 5e-324\n"),
        3,
        "diverged",
    ),
]

#: In ``files``: make a FIFO (named pipe) there; a reader that opened it would wait forever.
FIFO = object()
TUNE = ('scheme = "pid"\n[base]\nduration = 0.2\n[parameters]\n"pid.gains.z.kp" = [1.0, 2.0]\n'
        "[objective]\nwindow = [0.1, 0.2]\n[optimizer]\npopsize = 2\nmaxiter = 1\n")  # fmt: skip
TUNE_S = ["tune", "{d}/t.toml", "--out", "{d}/o"]
COLUMNS = "t,x,y,z,phi,theta,psi,x_ref,y_ref,z_ref,U1\n"
ROW = "{t},0,0,{z},0,0,0,1,1,1,6.4\n"
METRICS = json.dumps({"scenario": {"vehicle": {"arm_length": 0.23, "mass": 0.65,
                                               "gravity": 9.81}}})  # fmt: skip


def _run_dir(z: str = "0.5", metrics: str | None = METRICS, t1: str = "0.1") -> dict:
    """A run folder for animate: three samples, z of the middle one as given."""
    files = {"r/timeseries.csv": COLUMNS + ROW.format(t=0, z=0) + ROW.format(t=0.05, z=z)
             + ROW.format(t=t1, z=1)}  # fmt: skip
    if metrics is not None:
        files["r/metrics.json"] = metrics
    return files


ANIM = ["animate", "{d}/r", "--out", "{d}/a.gif"]
FRAME = ["animate", "{d}/r", "--frame", "0.05", "--out", "{d}/f.png"]

CASES += [
    # -- tune: the whole spec checked before anything runs or is written -----------------
    (
        "tune-path",
        TUNE_S,
        {"t.toml": TUNE.replace("z.kp", "z.kpp")},
        2,
        "parameters.pid.gains.z.kpp",
    ),
    (
        "tune-path-syntax",
        TUNE_S,
        {"t.toml": TUNE.replace("pid.gains.z.kp", "pid..kp")},
        2,
        "parameters.pid..kp",
    ),
    (
        "tune-window-reversed",
        TUNE_S,
        {"t.toml": TUNE.replace("[0.1, 0.2]", "[0.2, 0.1]")},
        2,
        "objective.window",
    ),
    (
        "tune-window-late",
        TUNE_S,
        {"t.toml": TUNE.replace("[0.1, 0.2]", "[5.0, 9.0]")},
        2,
        "objective.window",
    ),
    (
        "tune-window-nan",
        TUNE_S,
        {"t.toml": TUNE.replace("[0.1, 0.2]", "[nan, 0.2]")},
        2,
        "objective.window[0]",
    ),
    ("tune-case-key", TUNE_S, {"t.toml": TUNE + "[[case]]\nbogus = 1\n"}, 2, "case[0].bogus"),
    (
        "tune-case-scheme",
        TUNE_S,
        {"t.toml": TUNE + "[[case]]\nscheme = 'pid-afc'\n"},
        2,
        "case[0].scheme",
    ),
    (
        "tune-bound-invalid",
        TUNE_S,
        {"t.toml": TUNE.replace("[1.0, 2.0]", "[-1.0, 2.0]")},
        2,
        "parameters.pid.gains.z.kp",
    ),
    (
        "tune-bound-inf",
        TUNE_S,
        {"t.toml": TUNE.replace("[1.0, 2.0]", "[1.0, inf]")},
        2,
        "parameters.pid.gains.z.kp[1]",
    ),
    ("tune-name-escape", TUNE_S, {"t.toml": 'name = "/../../esc"\n' + TUNE}, 2, "name"),
    ("tune-name-dots", TUNE_S, {"t.toml": 'name = ".."\n' + TUNE}, 2, "name"),
    (
        "tune-seed-2-64",
        TUNE_S,
        {"t.toml": TUNE + "seed = 18446744073709551616\n"},
        2,
        "optimizer.seed",
    ),
    (
        "tune-popsize-text",
        TUNE_S,
        {"t.toml": TUNE.replace("popsize = 2", "popsize = 'x'")},
        2,
        "optimizer.popsize",
    ),
    ("tune-resume-nothing", [*TUNE_S, "--resume"], {"t.toml": TUNE}, 2, "--resume"),
    ("tune-spec-fifo", TUNE_S, {"t.toml": FIFO}, 2, "spec"),
    (
        "tune-value-inside-bounds",
        TUNE_S,  # dt = 0.0035 does not divide the duration
        {"t.toml": TUNE.replace('"pid.gains.z.kp" = [1.0, 2.0]', '"dt" = [0.0001, 0.01]')},
        2,
        "parameters: got {'dt'",
    ),
    # -- animate --------------------------------------------------------------------------
    ("animate-nan", ANIM, _run_dir(z="nan"), 2, "not finite"),
    ("animate-inf", FRAME, _run_dir(z="inf"), 2, "not finite"),
    ("animate-text", ANIM, _run_dir(z="high"), 2, "numbers"),
    ("animate-t-backwards", ANIM, _run_dir(t1="0.01"), 2, "t increasing"),
    ("animate-metrics-corrupt", ANIM, _run_dir(metrics='{"scenario": '), 2, "metrics.json"),
    ("animate-metrics-no-vehicle", ANIM, _run_dir(metrics="{}"), 2, "metrics.json"),
    (
        "animate-metrics-mass",
        ANIM,
        _run_dir(metrics=METRICS.replace("0.65", "-1")),
        2,
        "metrics.json",
    ),
    ("animate-metrics-fifo", ANIM, {**_run_dir(), "r/metrics.json": FIFO}, 2, "metrics.json"),
    ("animate-csv-fifo", ANIM, {"r/timeseries.csv": FIFO}, 2, "DIR"),
    (
        "animate-study-csv-fifo",
        ["animate", "{d}/s", "--cases", "a", "--out", "{d}/a.gif"],
        {"s/timeseries/a.csv": FIFO},
        2,
        "--cases",
    ),
    (
        "animate-out-in-results",
        ["animate", "{d}/r", "--out", "{d}/r/a.gif"],
        {
            **_run_dir(),
            "r/manifest.json": json.dumps(
                {"format": "quadafc-results", "command": "run", "files": {}}
            ),
        },
        2,
        "--out",
    ),
    ("animate-fps-zero", [*ANIM, "--fps", "0"], _run_dir(), 2, "--fps"),
    ("animate-fps-huge", [*ANIM, "--fps", "1e9"], _run_dir(), 2, "--fps"),
    ("animate-speed-tiny", [*ANIM, "--speed", "1e-9"], _run_dir(), 2, "--speed"),
    ("animate-frame-before", [*FRAME[:3], "-1", *FRAME[4:]], _run_dir(), 2, "--frame"),
    ("animate-frame-after", [*FRAME[:3], "1e9", *FRAME[4:]], _run_dir(), 2, "--frame"),
    ("animate-frame-suffix", [*FRAME[:-1], "{d}/f.gif"], _run_dir(), 2, "--out"),
    # -- analyze-loops --------------------------------------------------------------------
    (
        "loops-kp-huge",
        ["analyze-loops", "{d}/s.toml", "--out", "{d}/o"],
        _toml("[pid.gains]\nz = { kp = 1e300 }\n"),
        2,
        "pid.gains.z",
    ),
    (
        "loops-kp-nan",
        ["analyze-loops", "{d}/s.toml", "--out", "{d}/o"],
        _toml("[pid.gains]\nz = { kp = nan }\n"),
        2,
        "pid.gains.z",
    ),
    (
        "loops-scheme",
        ["analyze-loops", "{d}/s.toml", "--out", "{d}/o"],
        _toml("scheme = 'pid-afc'\n"),
        2,
        "scheme",
    ),
    (
        "loops-scenario-fifo",
        ["analyze-loops", "{d}/s.toml", "--out", "{d}/o"],
        {"s.toml": FIFO},
        2,
        "scenario",
    ),
    # -- special files: refused without blocking -----------------------------------------
    ("scenario-fifo", RUN_S, {"s.toml": FIFO}, 2, "FIFO"),
    ("scenario-device", ["run", "/dev/zero", "--no-plot"], {}, 2, "character device"),
    ("scenario-null", ["run", "/dev/null", "--no-plot"], {}, 2, "character device"),
    ("fis-fifo", RUN_S, {**_flafc(""), "sys.fis": FIFO}, 2, "fuzzy_inertia.fis"),
    ("sweep-spec-fifo", ["sweep", "{d}/sw.toml"], {"sw.toml": FIFO}, 2, "spec"),
    (
        "base-file-fifo",
        ["sweep", "{d}/sw.toml"],
        {"sw.toml": "samples = 1\nbase_file = 'b.toml'\n", "b.toml": FIFO},
        2,
        "base_file",
    ),
    # -- seeds: 0 <= seed < 2**64 ---------------------------------------------------------
    ("seed-2-64", ["run", *SHORT, "--seed", str(2**64)], {}, 2, "--seed"),
    ("seed-file-2-64", RUN_S, _toml(f"duration = 0.01\nseed = {2**64}\n"), 2, "seed"),
    ("sweep-seed-2-64", ["sweep", "{d}/sw.toml"], {"sw.toml": f"seed = {2**64}\n"}, 2, "seed"),
]


def _hang_guard(signum, frame):
    raise TimeoutError("blocked on a special file")  # a failure, not a suite that hangs


def _run(argv: list[str], tmp_path: Path, files: dict[str, str | bytes]) -> int:
    if any(c is FIFO for c in files.values()):
        signal.signal(signal.SIGALRM, _hang_guard)
        signal.alarm(30)
    try:
        return _run_files(argv, tmp_path, files)
    finally:
        signal.alarm(0)


def _run_files(argv: list[str], tmp_path: Path, files: dict[str, str | bytes]) -> int:
    for name, content in files.items():
        p = tmp_path / name
        p.parent.mkdir(parents=True, exist_ok=True)
        if content is FIFO:
            os.mkfifo(p)
        elif isinstance(content, bytes):
            p.write_bytes(content)
        else:
            p.write_text(content, encoding="utf-8")
    argv = [a.replace("{d}", str(tmp_path)) for a in argv]
    if argv[0] == "run" and "--out" not in argv:
        argv += ["--out", str(tmp_path / "out")]
    try:
        return main(argv)
    except SystemExit as e:  # argparse's own refusals
        return int(e.code)


_COMPILE_NOTE = re.compile(r"quadafc: compiling kernels for .* \(first run only\)$")


def _one_line(capsys) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    # the first-compile notice comes before the message when this process compiles the
    # kernel first (which test does depends on the order and on the worker)
    lines = [x for x in err.strip().splitlines() if not _COMPILE_NOTE.match(x)]
    assert len(lines) == 1, err
    return lines[0]


@pytest.mark.parametrize(
    "argv,files,code,needle", [c[1:] for c in CASES], ids=[c[0] for c in CASES]
)
def test_hostile_input(argv, files, code, needle, tmp_path, capsys):
    got = _run(argv, tmp_path, files)
    line = _one_line(capsys)
    assert got == code, line
    assert needle in line, line
    assert SECRET not in line


def test_the_table_is_large():
    assert len(CASES) >= 60
    assert len({c[0] for c in CASES}) == len(CASES)


def test_a_bom_is_accepted(tmp_path, capsys):
    code = _run(RUN_S, tmp_path, _toml("\ufeffduration = 0.01\n[vehicle]\nmass = 0.7\n"))
    assert code == 0, capsys.readouterr().err
    assert len(pd.read_csv(tmp_path / "out" / "timeseries.csv")) == 11


def test_fis_path_is_relative_to_the_scenario_file(tmp_path, capsys, monkeypatch):
    sub = tmp_path / "cases"
    sub.mkdir()
    (sub / "s.toml").write_text(_flafc(EXAMPLE_FIS)["s.toml"])
    (sub / "sys.fis").write_text(EXAMPLE_FIS)
    monkeypatch.chdir(tmp_path)  # the working directory has no sys.fis
    assert main(["run", "cases/s.toml", "--no-plot", "--out", str(tmp_path / "o")]) == 0


def test_private_files_are_not_quoted(tmp_path, capsys):
    """A key pointed at a file that is not what it should be names the key and the path."""
    secret = tmp_path / "secret.txt"
    secret.write_text(f"root:{SECRET}:0:0\nline two\n")
    (tmp_path / "s.toml").write_text(f"scheme = 'pid-flafc'\n[fuzzy_inertia]\nfis = '{secret}'\n")
    assert _run(RUN_S, tmp_path, {}) == 2
    line = _one_line(capsys)
    assert "fis" in line and str(secret) in line and SECRET not in line and "root:" not in line


def test_long_values_are_cut(tmp_path, capsys):
    assert _run(RUN_S, tmp_path, _toml(f"wingspan = '{'x' * 5000}'\n")) == 2
    line = _one_line(capsys)
    assert "wingspan" in line and len(line) < 400


def test_read_only_output_folder(tmp_path, capsys, monkeypatch):
    """Root ignores permission bits, so the read-only folder is simulated where the CLI asks."""
    ro = tmp_path / "ro"
    ro.mkdir()
    real = os.access
    monkeypatch.setattr(os, "access", lambda p, mode: False if Path(p) == ro else real(p, mode))
    assert main(["run", *SHORT, "--out", str(ro / "run")]) == 2
    line = _one_line(capsys)
    assert "--out" in line and "read-only" in line
    assert list(ro.iterdir()) == []


def test_too_little_free_space_is_refused_before_running(tmp_path, capsys, monkeypatch):
    import shutil

    monkeypatch.setattr(shutil, "disk_usage", lambda p: shutil._ntuple_diskusage(10, 10, 10))
    assert main(["run", *SHORT, "--out", str(tmp_path / "o")]) == 2
    line = _one_line(capsys)
    assert "--out" in line and "free" in line and not (tmp_path / "o").exists()


@pytest.mark.parametrize("which", ["csv", "json"])
def test_full_disk_while_writing(tmp_path, capsys, monkeypatch, which):
    """ENOSPC from the writer: one line, no partial or temporary file or folder left."""
    import pyarrow.csv

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    if which == "csv":
        monkeypatch.setattr(pyarrow.csv, "write_csv", full)
    else:
        monkeypatch.setattr(Path, "write_text", full)
    out = tmp_path / "o"
    assert main(["run", *SHORT, "--out", str(out)]) == 2
    line = _one_line(capsys)
    assert "--out" in line and "No space left on device" in line
    assert not out.exists()  # the run writes into a temporary folder, removed on failure
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_memory_estimate_names_the_numbers_and_the_remedy(tmp_path, capsys, monkeypatch):
    import quadafc.cli

    monkeypatch.setattr(quadafc.cli, "available_memory", lambda: 10_000_000)
    # 20 s at 1 ms: 20001 samples x 2 kB = 41 MB > 10 MB; --save-every 5 fits.
    assert main(["run", "--duration", "20", "--no-plot", "--out", str(tmp_path / "o")]) == 2
    line = _one_line(capsys)
    assert "--duration" in line and "20001 samples" in line and "41 MB needed" in line
    assert "--save-every N (N >= 5)" in line
    argv = ["run", "--duration", "20", "--save-every", "5", "--no-plot", "--out"]
    assert main([*argv, str(tmp_path / "o")]) == 0
    assert len(pd.read_csv(tmp_path / "o" / "timeseries.csv")) == 4001


def test_divergence_to_nan_writes_metrics_and_finite_csv(tmp_path, capsys):
    files = _toml("duration = 0.01\n[vehicle]\nmass = 5e-324\n")
    assert _run([*RUN_S[:-3], "--out", "{d}/out"], tmp_path, files) == 3  # with the plot
    # The state at t = 0 is finite but its accelerations are not (1/m overflows): the
    # engine stops there, before recording the sample, with the finite state it had.
    assert "diverged at t = 0.0000 s" in _one_line(capsys)
    m = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert m["outcome"] == "diverged" and m["divergence"]["time"] == 0.0
    assert m["divergence"]["state"]["x"] == 0.0
    df = pd.read_csv(tmp_path / "out" / "timeseries.csv")
    assert np.isfinite(df.to_numpy(dtype=float)).all()  # no row: the first one held inf
    assert "inf" not in (tmp_path / "out" / "timeseries.csv").read_text()


# -- the Python API -------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs,field",
    [
        ({"vehicle": {"mass": 0.65}}, "vehicle"),
        ({"pid": {"z": 1}}, "pid"),
        ({"reference": "step"}, "reference"),
        ({"disturbances": [1.0]}, "disturbances"),
        ({"divergence": None}, "divergence"),
        ({"metrics": {}}, "metrics"),
        ({"name": 3}, "name"),
        ({"duration": np.array([1.0, 2.0])}, "duration"),
        ({"dt": np.bool_(True)}, "dt"),
    ],
)
def test_api_errors_name_the_argument(kwargs, field):
    with pytest.raises(ConfigError) as e:
        Scenario(**kwargs)
    assert e.value.field == field


@pytest.fixture(scope="module")
def envs():
    from quadafc.envs import QuadAFCEnv, QuadAFCVectorEnv

    one, many = QuadAFCEnv(), QuadAFCVectorEnv(num_envs=2)
    one.reset(seed=0)
    many.reset(seed=0)
    yield one, many
    one.close()
    many.close()


@pytest.mark.parametrize(
    ("call", "field"),
    [
        (lambda e, v: e.step([np.nan, 0, 0, 0]), "action"),
        (lambda e, v: e.step([np.inf, 0, 0, 0]), "action"),
        (lambda e, v: e.step([0, 0, 0]), "action.shape"),
        (lambda e, v: e.step(np.zeros((1, 4))), "action.shape"),
        (lambda e, v: e.step("up"), "action"),
        (lambda e, v: e.step(None), "action.shape"),
        (lambda e, v: v.step(np.zeros((3, 4))), "actions.shape"),
        (lambda e, v: v.step(np.full((2, 4), np.nan)), "actions"),
        (lambda e, v: e.reset(options={"reset_mask": [True]}), "options.reset_mask"),
        (lambda e, v: v.reset(options={"bogus": 1}), "options.bogus"),
        (lambda e, v: v.reset(options={"reset_mask": [np.nan, 1]}), "options.reset_mask"),
        (lambda e, v: e.reset(seed=2**64), "seed"),
        (lambda e, v: e.reset(seed=-1), "seed"),
        (lambda e, v: v.reset(seed=[1, 2**64]), "seed[1]"),
    ],
    ids=["nan", "inf", "short", "batched", "text", "none", "vector-shape", "vector-nan",
         "options-single", "options-vector", "mask-nan", "seed-2-64", "seed-negative",
         "seeds-2-64"],
)  # fmt: skip
def test_envs_refuse_bad_actions_options_and_seeds(envs, call, field):
    one, many = envs
    with pytest.raises(ConfigError) as e:
        call(one, many)
    assert e.value.field == field
    obs, rew, *_ = one.step(np.zeros(4))  # the env still steps afterwards
    assert np.isfinite(obs).all() and np.isfinite(rew)


@pytest.mark.parametrize("scale", [np.nan, -1.0, 0.0, [1.0, 2.0], "big", [1, 1, 1, np.inf]])
def test_envs_refuse_bad_action_scales(scale):
    from quadafc.envs import QuadAFCEnv, QuadAFCVectorEnv

    for cls in (QuadAFCEnv, QuadAFCVectorEnv):
        with pytest.raises(ConfigError) as e:
            cls(action_scale=scale)
        assert e.value.field == "action_scale"


@pytest.mark.parametrize(
    "at",
    [np.full(12, np.nan), (np.zeros(12), [np.nan, 0, 0, 0]), (np.zeros(12), [np.inf, 0, 0, 0]),
     np.r_[0, 0, 0, np.pi / 2, np.zeros(8)], np.zeros(11), ("a", "b"), "cruise"],
    ids=["nan-state", "nan-input", "inf-input", "sideways", "short", "text", "name"],
)  # fmt: skip
@pytest.mark.parametrize("closed", [False, True])
def test_linearize_refuses_non_finite_points(at, closed):
    from quadafc.linear import linearize

    with pytest.raises(ConfigError) as e:
        linearize(at=at, closed_loop=closed)
    assert e.value.field == "at"


def test_scenario_replace_names_an_unknown_field():
    with pytest.raises(ConfigError) as e:
        Scenario().replace(bogus=1)
    assert e.value.field == "bogus" and "a Scenario field" in e.value.allowed
    assert Scenario().replace(duration=2.0).duration == 2.0


def test_a_killed_render_leaves_a_partial_file_the_next_command_removes(tmp_path):
    """The render stops (deterministically, at the hook) with the movie in its temporary
    file; SIGKILLed there, the file stays; the next animate (or run) into that folder
    removes it, and only it."""
    from test_atomic_output import Writer

    for name, content in _run_dir().items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text(content)
    (tmp_path / ".mine.part-x").write_text("not ours: another pattern")
    w = Writer(["animate", str(tmp_path / "r"), "--out", str(tmp_path / "a.gif")],
               tmp_path / "stderr.txt")  # fmt: skip
    w.run_to("rendered a.gif")  # the whole movie written, not yet renamed onto a.gif
    left = [p.name for p in tmp_path.iterdir() if ".a.gif.part-" in p.name]
    assert len(left) == 1 and (tmp_path / left[0]).stat().st_size > 0
    w.kill()
    assert not (tmp_path / "a.gif").exists()
    assert main(["animate", str(tmp_path / "r"), "--frame", "0.05", "--out",
                 str(tmp_path / "f.png")]) == 0  # fmt: skip
    assert not any(".a.gif.part-" in p.name for p in tmp_path.iterdir())
    assert (tmp_path / ".mine.part-x").exists() and (tmp_path / "f.png").is_file()


def test_numpy_scalars_are_numbers():
    s = Scenario(duration=np.float32(2.0), dt=np.float64(1e-3), control_dt=np.int64(0) + 0.002)
    assert s.duration == 2.0 and isinstance(s.duration, float) and s.control_every == 2
    assert Scenario(duration=np.int64(1)).n_steps == 1000
    assert VehicleParams(mass=np.float32(0.7)).mass == pytest.approx(0.7)


# -- the installed command: no traceback reaches a terminal -----------------------------------


@pytest.mark.parametrize(
    "argv,files,code,needle",
    [
        (RUN_S, _toml(b"\xff\xfe\x00"), 2, "UTF-8"),
        (RUN_S, _toml(DEEP_ARRAY), 2, "nested"),
        (RUN_S, _toml("duration = 0.01\n[vehicle]\nmass = 5e-324\n"), 3, "diverged"),
    ],
    ids=["latin1", "deep", "denormal-mass"],
)
def test_installed_command(argv, files, code, needle, tmp_path):
    for name, content in files.items():
        (tmp_path / name).write_bytes(content if isinstance(content, bytes) else content.encode())
    argv = [a.replace("{d}", str(tmp_path)) for a in argv]
    proc = subprocess.run([sys.executable, "-m", "quadafc.cli", *argv], capture_output=True,
                          text=True)  # fmt: skip
    assert proc.returncode == code, proc.stderr
    assert "Traceback" not in proc.stderr and needle in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr


# -- values read through base_file are never echoed -----------------------------------------

CREDS = {
    "registry": f'[registry]\ntoken = "{SECRET}"\n',
    "vehicle": f'[vehicle]\nmass = "{SECRET}"\n',
    "rules": f'[fuzzy_inertia]\nrules = [["{SECRET}"]]\n',
    "disturbance": f'[[disturbance]]\nkind = "{SECRET}"\n',
}


@pytest.mark.parametrize("command", ["sweep", "tune"])
@pytest.mark.parametrize("kind", list(CREDS))
def test_a_base_file_value_is_named_by_key_and_type_only(tmp_path, capsys, command, kind):
    (tmp_path / "creds.toml").write_text(CREDS[kind])
    spec = 'base_file = "creds.toml"\n'
    if command == "tune":
        spec = f'scheme = "pid"\n{spec}[parameters]\n"pid.gains.z.kp" = [1.0, 2.0]\n'
    (tmp_path / "spec.toml").write_text(spec)
    assert main([command, str(tmp_path / "spec.toml"), "--out", str(tmp_path / "o")]) == 2
    line = _one_line(capsys)
    assert SECRET not in line and "base_file." in line and "not shown" in line, line
    want = {"registry": "a table", "vehicle": "a string", "rules": "a string",
            "disturbance": "a string"}  # fmt: skip
    assert f"got {want[kind]}" in line, line


def test_the_users_own_file_keeps_its_values(tmp_path, capsys):
    """A key of the spec itself, or of the scenario file given to run, is the user's own."""
    (tmp_path / "s.toml").write_text('[vehicle]\nmass = "heavy"\n')
    assert main(["run", str(tmp_path / "s.toml"), "--out", str(tmp_path / "o")]) == 2
    assert "vehicle.mass: got 'heavy'" in _one_line(capsys)
    (tmp_path / "spec.toml").write_text('samples = 1\n[base.vehicle]\nmass = "heavy"\n')
    assert main(["sweep", str(tmp_path / "spec.toml"), "--out", str(tmp_path / "o")]) == 2
    assert "base.vehicle.mass: got 'heavy'" in _one_line(capsys)
