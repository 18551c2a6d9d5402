"""quadafc run's outputs: the CSV float format (exact by default, --csv-digits), Parquet,
the recording-memory warning, metrics independent of --save-every, and a short run that
imports and compiles only what it needs."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import textwrap

import numpy as np
import pandas as pd
import pyarrow.csv as pcsv
import pytest

import quadafc.cli
from quadafc import Scenario, simulate
from quadafc.cli import main
from quadafc.io import round_significant, write_csv

RUN = ["run", "--disturbance", "sine", "--duration", "1", "--no-plot", "-q"]


def _run(tmp_path, name, *flags):
    out = tmp_path / name
    assert main([*RUN, "--out", str(out), *flags]) == 0
    return out


def _bits(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64).view(np.int64)


def _read(path) -> pd.DataFrame:
    return pcsv.read_csv(path).to_pandas()


def _significant(token: str) -> int:
    """Significant digits of a decimal as written (``-0.000123``: 3, ``1.5e+16``: 2)."""
    mantissa = re.split(r"[eE]", token.lstrip("+-"))[0].replace(".", "").lstrip("0")
    return len(mantissa.rstrip("0")) if "." not in token else len(mantissa)


def test_write_csv_default_is_exact_for_awkward_floats(tmp_path):
    rng = np.random.default_rng(9)
    x = np.concatenate([
        rng.standard_normal(2000) * 10.0 ** rng.integers(-300, 300, 2000),
        [0.1, 1 / 3, 2 / 3, 5e-324, 2.2250738585072014e-308, 1.7976931348623157e308, -0.0,
         0.0, 1e16, 123456789012345678.0, 0.30000000000000004, 9007199254740993.0],
    ])  # fmt: skip
    write_csv(tmp_path / "a.csv", pd.DataFrame({"x": x, "n": np.arange(x.size)}))
    back = _read(tmp_path / "a.csv")
    assert np.array_equal(_bits(back["x"]), _bits(x))  # every bit, -0.0 and subnormals too
    assert back["n"].tolist() == list(range(x.size))
    text = (tmp_path / "a.csv").read_text().splitlines()
    assert "0.1" in text[1 + 2000].split(",") and "-0" in text[1 + 2006].split(",")


def test_run_csv_holds_the_engine_bits(tmp_path):
    out = _run(tmp_path, "exact")
    csv = _read(out / "timeseries.csv")
    from quadafc.scenario import paper_disturbance

    scn = Scenario(name="default-sine", duration=1.0,
                   disturbances=paper_disturbance("sine", ("z", "phi", "theta"), "Hz"))  # fmt: skip
    df = simulate(scn).to_dataframe(0)
    assert list(csv.columns) == list(df.columns)
    assert np.array_equal(_bits(csv.to_numpy()), _bits(df.to_numpy()))


@pytest.mark.parametrize("digits", [3, 6, 9])
def test_csv_digits_rounds_to_the_stated_digits_and_shrinks_the_file(tmp_path, digits):
    exact = _run(tmp_path, "exact") / "timeseries.csv"
    short = _run(tmp_path, f"d{digits}", "--csv-digits", str(digits)) / "timeseries.csv"
    assert short.stat().st_size < 0.8 * exact.stat().st_size
    e, s = _read(exact), _read(short)
    assert list(e.columns) == list(s.columns)
    want = round_significant(e.to_numpy(), digits)
    assert np.array_equal(_bits(s.to_numpy()), _bits(want))  # float(f"{v:.{digits}g}")
    ok = e.to_numpy() != 0
    rel = np.abs(s.to_numpy()[ok] / e.to_numpy()[ok] - 1)
    assert rel.max() <= 0.5 * 10.0 ** (1 - digits) and rel.max() > 0
    tokens = [t for line in short.read_text().splitlines()[1:] for t in line.split(",")]
    assert max(_significant(t) for t in tokens) == digits
    m = json.loads((short.parent / "metrics.json").read_text())
    assert m["settings"]["timeseries"] == {"format": "csv", "csv_digits": digits}


def test_round_significant_matches_python_formatting():
    x = np.array([1.0, 0.1, 2.5e-7, -123456.789, 1e300, -0.0, np.inf, np.nan, 9.99999e5])
    for d in (1, 4, 9, 17):
        want = [float(f"{v:.{d}g}") for v in x]
        assert np.array_equal(_bits(round_significant(x, d)), _bits(want))
    assert np.array_equal(_bits(round_significant(x, 17)), _bits(x))


def test_parquet_round_trip_equals_the_csv(tmp_path):
    csv = _read(_run(tmp_path, "csv") / "timeseries.csv")
    out = _run(tmp_path, "pq", "--format", "parquet")
    assert sorted(p.name for p in out.iterdir()) == [
        "manifest.json", "metrics.json", "timeseries.parquet"]  # fmt: skip
    pq = pd.read_parquet(out / "timeseries.parquet")
    assert list(pq.columns) == list(csv.columns)
    assert np.array_equal(_bits(pq.to_numpy()), _bits(csv.to_numpy()))
    assert (out / "timeseries.parquet").stat().st_size < 0.7 * (
        tmp_path / "csv" / "timeseries.csv").stat().st_size  # fmt: skip
    from quadafc.export.animate import read_run

    assert np.array_equal(read_run(out).frame["z"].to_numpy(), csv["z"].to_numpy())


@pytest.mark.parametrize(
    ("flags", "needle"),
    [
        (["--csv-digits", "0"], "--csv-digits: got '0'; allowed: an integer from 1 to 17"),
        (["--csv-digits", "18"], "--csv-digits: got '18'; allowed: an integer from 1 to 17"),
        (["--csv-digits", "1.5"], "--csv-digits: got '1.5'; allowed: an integer from 1 to 17"),
        (["--csv-digits", "x"], "--csv-digits: got 'x'; allowed: an integer from 1 to 17"),
        (["--csv-digits"], "--csv-digits: got nothing"),
        (["--format", "xml"], "--format: got 'xml'; allowed: one of 'csv', 'parquet'"),
        (["--format", "parquet", "--csv-digits", "9"],
         "--csv-digits: got 9; allowed: only with --format csv"),
    ],
)  # fmt: skip
def test_bad_output_options_are_one_line_exit_2(tmp_path, capsys, flags, needle):
    out = tmp_path / "o"
    try:
        code = main([*RUN, "--out", str(out), *flags])
    except SystemExit as e:  # argparse's own refusal
        code = e.code
    assert code == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()


def test_sweep_report_refuses_bad_digits(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        main(["sweep-report", str(tmp_path), "--csv-digits", "99"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "--csv-digits: got '99'" in err and len(err.strip().splitlines()) == 1


def test_metrics_do_not_depend_on_save_every(tmp_path):
    every = {}
    for n in (1, 100):
        out = _run(tmp_path, f"e{n}", "--save-every", str(n), "--metrics-from", "0.3")
        every[n] = json.loads((out / "metrics.json").read_text())
    assert every[1]["settings"].pop("save_every") == 1
    assert every[100]["settings"].pop("save_every") == 100
    assert every[1]["axes"] is not None and every[1]["window"]["axes"] is not None
    assert every[1] == every[100]  # every value, to the bit (JSON floats are exact)
    assert len(_read(tmp_path / "e100" / "timeseries.csv")) == 11


def test_a_large_recording_warns_with_a_save_every_that_fits(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(quadafc.cli, "RECORDING_WARN_BYTES", 1 << 20)  # 1 MiB for the test
    _run(tmp_path, "big")  # 1001 samples x 2048 B = 2.05 MB
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("quadafc: warning: ")  # shown under --quiet
    assert "1001 samples x 2048 B = 2.05 MB" in err[0] and "1.05 MB" in err[0]
    n = int(re.search(r"--save-every (\d+) records", err[0]).group(1))
    assert n == 2
    _run(tmp_path, "fits", "--save-every", str(n))  # the suggestion is under the bound
    assert capsys.readouterr().err == ""
    # half the available memory when that is less than the bound
    monkeypatch.setattr(quadafc.cli, "RECORDING_WARN_BYTES", 1 << 30)
    monkeypatch.setattr(quadafc.cli, "available_memory", lambda: 3_000_000)
    _run(tmp_path, "half")
    err = capsys.readouterr().err
    assert "over the warning bound of 1.5 MB" in err and "--save-every 2 records" in err
    monkeypatch.setattr(quadafc.cli, "available_memory", lambda: None)
    _run(tmp_path, "quiet")
    assert capsys.readouterr().err == ""


def test_a_full_rate_recording_warns_without_save_every(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(quadafc.cli, "RECORDING_WARN_BYTES", 1 << 20)
    _run(tmp_path, "py", "--engine", "python", "--duration", "0.4", "--save-every", "10")
    err = capsys.readouterr().err
    assert err == ""  # 0.4 s: 401 samples x 2 kB is under 1 MiB
    _run(tmp_path, "py", "--engine", "python", "--save-every", "10")
    err = capsys.readouterr().err
    assert "1001 samples" in err and "--engine python need every step" in err
    assert "--save-every" not in err


def test_a_short_warm_run_compiles_nothing_and_imports_only_what_it_needs(tmp_path):
    """Two processes: the first may compile (a cold cache); the second must only load."""
    script = textwrap.dedent(f"""
        import json, sys
        from quadafc import _jit
        from quadafc.cli import main
        code = main(["run", "--duration", "0.2", "--no-plot", "-q", "--force",
                     "--out", {str(tmp_path / "o")!r}])
        compiled = [repr(k) for k in _jit._LAZY if k.dispatcher is not None
                    and k.dispatcher.overloads]
        heavy = [m for m in ("matplotlib", "pandas", "scipy.signal", "scipy.stats", "dask")
                 if m in sys.modules]
        print(json.dumps({{"code": code, "compiled": compiled, "heavy": heavy}}))
    """)
    import os
    from pathlib import Path

    root = str(Path(quadafc.cli.__file__).resolve().parents[1])  # this checkout's quadafc
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [root, *filter(None, [os.environ.get("PYTHONPATH")])])}  # fmt: skip
    for _ in range(2):
        proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                              env=env)  # fmt: skip
        assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    assert got == {"code": 0, "compiled": [], "heavy": []}


def test_the_figure_worker_draws_the_same_png_as_this_process(tmp_path):
    """The worker process (a warm 'quadafc run' with the figure) and the in-process drawing
    give the same bytes."""
    import os

    pngs = {}
    for worker in ("1", "0"):
        env = {**os.environ, "QUADAFC_FIGURE_WORKER": worker}
        out = tmp_path / f"w{worker}"
        argv = ["-c", "import sys; from quadafc.cli import main; sys.exit(main())", *RUN[:-2],
                "-v", "--out", str(out)]  # fmt: skip
        proc = subprocess.run([sys.executable, *argv], capture_output=True, text=True, env=env)
        assert proc.returncode == 0, proc.stderr
        assert ("drew the figure in a worker process" in proc.stderr) == (worker == "1")
        pngs[worker] = (out / "response.png").read_bytes()
    assert pngs["1"] == pngs["0"]


def test_a_failing_figure_worker_falls_back_to_drawing_here(tmp_path, capsys, monkeypatch):
    monkeypatch.delitem(sys.modules, "matplotlib.pyplot", raising=False)  # a worker is wanted
    monkeypatch.setenv("QUADAFC_FIGURE_WORKER", "1")  # however busy the machine
    crash = "import sys; sys.stdin.buffer.read(); raise SystemExit('no figure')"
    monkeypatch.setattr(quadafc.cli._FigureWorker, "CODE", crash)
    out = tmp_path / "o"
    assert main([*RUN[:-2], "-v", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "figure worker failed (no figure); drawing here" in err
    assert (out / "response.png").stat().st_size > 10_000
    from quadafc.results_folder import verify

    assert verify(out) == []
    # a worker gone before it was sent the run (the pipe is broken): no files, no error
    monkeypatch.setattr(quadafc.cli._FigureWorker, "CODE", "raise SystemExit(1)")
    w = quadafc.cli._FigureWorker()
    w.proc.wait()
    big = simulate(Scenario(duration=1.0))  # more than a pipe's buffer to send
    w.send(big, 0, tmp_path / "never" / "response", ["png"])
    assert w.result() is None and not (tmp_path / "never").exists()
    w.close()
