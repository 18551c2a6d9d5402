"""Export: the .mat files of run, study and sweep-report read back with scipy.io.loadmat and
compared bit for bit with the CSVs; the animation's frames, formats and atomic writing."""

from __future__ import annotations

import functools
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from PIL import Image
from scipy.io import loadmat

from quadafc.cli import main
from quadafc.export import animate as anim
from quadafc.export.matlab import MAX_NAME, Names, matlab_name, table_struct, write_mat
from quadafc.results_folder import verify


def _csv(path: Path) -> pd.DataFrame:
    return pd.read_csv(path, engine="pyarrow")  # correctly rounded: the CSV's exact floats


def _same_series(struct: dict, df: pd.DataFrame) -> None:
    assert list(struct["columns"]) == list(df.columns)
    for c in df.columns:
        got = np.atleast_1d(struct[c])
        assert got.dtype == np.float64 and got.shape == (len(df),), c
        assert np.array_equal(got, df[c].to_numpy(float), equal_nan=True), c


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("export") / "run"
    argv = ["run", "--scheme", "pid-afc", "--disturbance", "sine", "--duration", "0.4",
            "--no-plot", "--mat", "--out", str(out), "-q"]  # fmt: skip
    assert main(argv) == 0
    return out


def test_run_mat_holds_every_series_exactly(run_dir):
    m = loadmat(run_dir / "run.mat", simplify_cells=True)
    run = m["run"]
    df = _csv(run_dir / "timeseries.csv")
    assert {"IN_x", "d_phi", "omega1", "U1"} <= set(df.columns)  # probes and every series
    _same_series(run, df)
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert run["name"] == metrics["scenario"]["name"]
    scn = run["scenario"]
    assert scn["scheme"] == "pid-afc" and scn["vehicle"]["mass"] == 0.65
    assert list(scn["disturbance"]["channels"]) == ["z", "phi", "theta"]
    assert np.array_equal(scn["initial_state"], np.zeros(12))
    assert "control_dt" not in scn  # None is left out of the scenario
    assert "scenario" not in run["metrics"]  # it is run.scenario
    for axis, values in metrics["axes"].items():
        for k, v in values.items():
            got = run["metrics"]["axes"][axis][k]
            assert np.isnan(got) if v is None else got == v, (axis, k)  # null is NaN
    assert len(m["renamed"]) == 0
    assert verify(run_dir) == []  # run.mat is in the manifest, written in the same swap


def test_matlab_names_are_valid_unique_and_recorded(tmp_path):
    assert matlab_name("z.rms_error") == "z_rms_error"
    assert matlab_name("pid-afc_sine") == "pid_afc_sine"
    assert matlab_name("1st") == "x1st" and matlab_name("_a") == "x_a"
    assert matlab_name("end") == "end_"
    assert matlab_name("disturbance[0].phase") == "disturbance_0__phase"
    long = "a" * 70
    renamed: list[tuple[str, str]] = []
    names = Names("t", renamed)
    got = [names(n) for n in ("z.a", "z_a", long, long + "b", "ok")]
    assert got == ["z_a", "z_a_2", "a" * MAX_NAME, "a" * (MAX_NAME - 2) + "_2", "ok"]
    assert renamed[0] == ("t.z_a", "z.a") and ("t.z_a_2", "z_a") in renamed
    assert all(len(g) <= MAX_NAME for g in got)
    df = pd.DataFrame({"z.rms_error": [1.5, np.nan], "scheme": ["pid", None], "n": [3, 4],
                       long: [True, False]})  # fmt: skip
    ren: list[tuple[str, str]] = []
    write_mat(tmp_path / "t.mat", {"tab": table_struct(df, "tab", ren)})
    t = loadmat(tmp_path / "t.mat", simplify_cells=True)["tab"]
    assert list(t) == ["z_rms_error", "scheme", "n", "a" * MAX_NAME]
    assert np.array_equal(t["z_rms_error"], [1.5, np.nan], equal_nan=True)
    assert t["scheme"][0] == "pid" and t["scheme"][1].size == 0  # missing text: '' (0x0 char)
    assert t["n"].dtype == np.float64
    assert list(t["a" * MAX_NAME]) == [1, 0]  # logical in MATLAB (loadmat reads it as uint8)
    assert not list(tmp_path.glob(".t.mat.*"))  # no temporary file left


@pytest.fixture(scope="module")
def study_dir(tmp_path_factory):
    """A 6 s study (the study's own settings otherwise) through the CLI with --mat."""
    import quadafc.study.paper as paper

    out = tmp_path_factory.mktemp("export") / "study"
    mp = pytest.MonkeyPatch()
    mp.setattr(paper, "StudyConfig", functools.partial(paper.StudyConfig, duration=6.0))
    # Figures drawn in this process: forked figure workers cannot unpickle the patched
    # StudyConfig (the fixture failed whenever no earlier test had loaded matplotlib).
    mp.setenv("QUADAFC_FIGURE_WORKERS", "0")
    try:
        assert main(["study", "--mat", "--out", str(out), "-q"]) == 0
    finally:
        mp.undo()
    return out


def test_study_mat_one_struct_per_case_and_the_tables(study_dir, capsys):
    m = loadmat(study_dir / "study.mat", simplify_cells=True)
    csvs = sorted((study_dir / "timeseries").glob("*.csv"))
    assert len(m["cases"]) == len(csvs) == 17
    for path in csvs:
        field = matlab_name(path.stem)
        case = m["cases"][field]
        assert case["name"] == path.stem
        _same_series(case, _csv(path))
    assert ["cases.pid_afc_sine", "pid-afc_sine"] in [list(r) for r in m["renamed"]]
    t5 = _csv(study_dir / "table5.csv")
    for c in t5.columns:
        got = m["tables"]["table5"][matlab_name(c)]
        if not pd.api.types.is_numeric_dtype(t5[c]):
            assert list(got) == list(t5[c])
        else:
            assert np.array_equal(got, t5[c].to_numpy(float), equal_nan=True), c
    assert list(m["tables"]["claims"]["verdict"]) == list(_csv(study_dir / "claims.csv").verdict)
    assert verify(study_dir) == []


def test_sweep_report_mat_is_the_summary_and_the_runs(tmp_path):
    from quadafc.sweeps import read_sweep

    spec = tmp_path / "s.toml"
    spec.write_text('name = "tiny"\nsamples = 2\nchunk_size = 2\nschemes = ["pid"]\n'
                    '[base]\nduration = 1.0\n[parameters]\n'
                    '"vehicle.mass" = { dist = "uniform", low = 0.6, high = 0.7 }\n')  # fmt: skip
    out = tmp_path / "sw"
    assert main(["sweep", str(spec), "--out", str(out), "-q"]) == 0
    assert main(["sweep-report", str(out), "--mat", "-q"]) == 0
    m = loadmat(out / "summary.mat", simplify_cells=True)
    summary = _csv(out / "summary.csv")
    renamed = dict((b, a) for a, b in m["renamed"])
    for c in summary.columns:
        got = m["summary"][c]  # summary.csv's columns are identifiers already
        if not pd.api.types.is_numeric_dtype(summary[c]):
            assert list(got) == list(summary[c])
        else:
            assert np.array_equal(np.atleast_1d(got), summary[c].to_numpy(float), equal_nan=True)
    runs = read_sweep(out)
    assert renamed["z.rms_error"] == "runs.z_rms_error"
    assert renamed["param.vehicle.mass"] == "runs.param_vehicle_mass"
    assert np.array_equal(
        m["runs"]["param_vehicle_mass"], runs["param.vehicle.mass"].to_numpy(float)
    )
    assert np.array_equal(m["runs"]["z_rms_error"], runs["z.rms_error"].to_numpy(float))


def _frames(path: Path) -> int:
    with Image.open(path) as im:
        return im.n_frames


def test_animate_a_run_as_gif_with_the_expected_frames(run_dir, tmp_path, capsys):
    out = tmp_path / "a.gif"
    assert main(["animate", str(run_dir), "--out", str(out), "--fps", "10"]) == 0
    assert _frames(out) == 5  # 0, 0.1, ..., 0.4 s
    assert "GIF (Pillow" in capsys.readouterr().out
    assert main(["animate", str(run_dir), "--out", str(out), "--every", "100"]) == 0
    assert _frames(out) == 5  # samples 0, 100, ..., 400 of 401
    assert main(["animate", str(run_dir), "--out", str(out), "--fps", "10", "--speed", "2"]) == 0
    assert _frames(out) == 3
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.gif"]  # no temporary files


def test_without_ffmpeg_the_default_is_a_gif_beside_the_folder(run_dir, monkeypatch, capsys):
    monkeypatch.setattr(anim, "ffmpeg_available", lambda: False)
    assert main(["animate", str(run_dir), "--fps", "5"]) == 0
    out = run_dir.parent / "run-animation.gif"
    assert _frames(out) == 3 and "no ffmpeg for MP4" in capsys.readouterr().out
    assert verify(run_dir) == []  # nothing written inside the run folder
    assert main(["animate", str(run_dir), "--out", str(run_dir.parent / "a.mp4")]) == 2
    assert "apt-get install ffmpeg" in capsys.readouterr().err


@pytest.mark.skipif(
    not anim.ffmpeg_available(), reason="ffmpeg is not installed (.ci/run installs it)"
)
def test_animate_mp4_with_ffmpeg(run_dir, tmp_path, capsys):
    out = tmp_path / "a.mp4"
    assert main(["animate", str(run_dir), "--out", str(out), "--fps", "10"]) == 0
    assert out.read_bytes()[4:8] == b"ftyp" and "MP4 (ffmpeg)" in capsys.readouterr().out


def test_animate_study_cases_side_by_side_and_overlaid(study_dir, tmp_path, capsys):
    out = tmp_path / "s.gif"
    argv = ["animate", str(study_dir), "--cases", "pid-sine,pid-afc-sine", "--out", str(out),
            "--fps", "2", "--speed", "3"]  # fmt: skip
    assert main(argv) == 0
    assert _frames(out) == 5  # 0, 1.5, ..., 6 s
    with Image.open(out) as im:
        assert im.size[0] > 1.8 * im.size[1]  # two subplots side by side
    assert main([*argv, "--overlay"]) == 0
    assert main(["animate", str(study_dir), "--cases", "nope", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--cases: got 'nope'" in err and "pid-afc_sine" in err


def test_animate_refuses_a_folder_without_timeseries_in_one_line(tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    out = tmp_path / "a.gif"
    assert main(["animate", str(empty), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(empty / "timeseries.csv") in err
    assert not out.exists()


def test_a_render_that_fails_leaves_no_file(run_dir, tmp_path, monkeypatch):
    calls = []

    def broken(self, k):
        calls.append(k)
        if len(calls) > 3:
            raise RuntimeError("boom")
        return original(self, k)

    original = anim._Scene.update
    monkeypatch.setattr(anim._Scene, "update", broken)
    out = tmp_path / "a.gif"
    out.write_bytes(b"old")
    with pytest.raises(RuntimeError):
        anim.animate([anim.read_run(run_dir)], out, fps=10)
    assert out.read_bytes() == b"old"  # the old file stays whole; no temporary file is left
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.gif"]


def test_one_frame_as_png(run_dir, tmp_path):
    out = tmp_path / "f.png"
    assert main(["animate", str(run_dir), "--frame", "0.2", "--out", str(out)]) == 0
    with Image.open(out) as im:
        assert im.format == "PNG" and im.size == (500, 450)


def test_run_mat_carries_each_columns_unit(run_dir):
    from scipy.io import loadmat

    run = loadmat(run_dir / "run.mat", simplify_cells=True)["run"]
    units = run["units"]
    assert (units["t"], units["z"], units["phi_dot"], units["U4"], units["jerk_z"]) == (
        "s", "m", "rad/s", "N m", "m/s^3")  # fmt: skip
    assert set(units) == set(run["columns"])
