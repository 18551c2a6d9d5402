"""Monte Carlo sweeps: specs, reproducibility, Dask, resuming after SIGKILL, corrupt parts,
divergence, the report. Real components: a real Dask LocalCluster, a real killed process."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from quadafc import ConfigError
from quadafc.cli import main
from quadafc.sweeps import SweepSpec, load_spec, read_sweep, run_sweep

ROOT = Path(__file__).resolve().parents[1]

BASE = {
    "duration": 3.0,
    "disturbance": [{"kind": "sine", "amplitude": 1.0, "channels": ["z", "phi", "theta"]}],
}
PARAMS = {
    "vehicle.mass": {"dist": "uniform", "low": 0.5, "high": 0.8},
    "disturbance[0].phase": {"dist": "normal", "mean": 0.0, "std": 1.0},
    "disturbance[0].channels": {"dist": "list", "values": [["z"], ["z", "phi", "theta"]]},
}


def _spec(**kw) -> SweepSpec:
    data = {"samples": 6, "seed": 7, "chunk_size": 2, "schemes": ["pid", "pid-afc"],
            "base": BASE, "parameters": PARAMS}  # fmt: skip
    data.update(kw)
    return SweepSpec.from_dict(data)


def _toml(path: Path, spec_text: str) -> Path:
    path.write_text(spec_text)
    return path


@pytest.mark.parametrize(
    "change,field",
    [
        ({"parameters": {"vehicle.wingspan": {"dist": "uniform", "low": 0, "high": 1}}},
         "vehicle.wingspan"),
        ({"parameters": {"vehicle.mass": {"dist": "normal", "mean": 0.65, "std": -0.1}}},
         "parameters.vehicle.mass.std"),
        ({"parameters": {"vehicle.mass": {"dist": "list", "values": []}}},
         "parameters.vehicle.mass.values"),
        ({"parameters": {"vehicle.mass": {"dist": "beta"}}}, "parameters.vehicle.mass.dist"),
        ({"samples": 0}, "samples"),
        ({"schemes": ["lqr"]}, "schemes"),
        ({"colour": 1}, "colour"),
        ({"parameters": {"disturbance[3].amplitude": {"dist": "list", "values": [1]}}},
         "parameters.disturbance[3].amplitude"),
    ],
)  # fmt: skip
def test_invalid_specs_name_the_field(change, field):
    with pytest.raises(ConfigError) as e:
        _spec(**change)
    assert e.value.field == field, str(e.value)


def test_draws_depend_on_seed_and_index_only():
    a, b = _spec(chunk_size=1), _spec(chunk_size=4)
    assert [a.draws(i) for i in range(6)] == [b.draws(i) for i in range(6)]
    assert _spec(seed=8).draws(0) != a.draws(0)
    pd.testing.assert_frame_equal(run_sweep(a), run_sweep(b), check_exact=True)


def test_grid_is_a_full_factorial():
    spec = _spec(samples=4, parameters={
        "vehicle.mass": {"dist": "grid", "values": [0.6, 0.7]},
        "disturbance[0].amplitude": {"dist": "grid", "values": [1.0, 2.0]},
    })  # fmt: skip
    pairs = {(d["vehicle.mass"], d["disturbance[0].amplitude"]) for d in map(spec.draws, range(4))}
    assert pairs == {(0.6, 1.0), (0.6, 2.0), (0.7, 1.0), (0.7, 2.0)}
    with pytest.raises(ConfigError, match="grid size"):
        _spec(samples=3, parameters={"vehicle.mass": {"dist": "grid", "values": [0.6, 0.7]}})


def test_dask_local_cluster_matches_in_process_bit_for_bit(tmp_path):
    spec = _spec()
    local = run_sweep(spec)
    dask = run_sweep(spec, tmp_path / "d", workers=2)
    pd.testing.assert_frame_equal(local, dask, check_exact=True)
    assert len(local) == 12 and set(local.outcome) == {"completed"}


def test_sigkill_then_resume_equals_uninterrupted(tmp_path):
    spec_file = _toml(
        tmp_path / "s.toml",
        """
samples = 24
seed = 3
chunk_size = 1
schemes = ["st-fpid"]
[base]
duration = 10.0
[parameters]
"vehicle.mass" = { dist = "uniform", low = 0.5, high = 0.8 }
""",
    )
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "quadafc.cli", "sweep", str(spec_file), "--out", str(out)],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT,
    )  # fmt: skip
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(list((out / "parts").glob("*.parquet"))) < 2:
        time.sleep(0.01)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    n_before = len(list((out / "parts").glob("*.parquet")))
    assert 2 <= n_before < 24, "the kill must land mid-sweep"
    assert main(["sweep", str(spec_file), "--resume", str(out)]) == 0
    full = run_sweep(load_spec(spec_file))
    pd.testing.assert_frame_equal(read_sweep(out), full, check_exact=True)
    man = json.loads((out / "manifest.json").read_text())
    assert man["done"] == list(range(24))


def test_corrupt_part_is_recomputed_and_other_spec_refused(tmp_path):
    spec = _spec()
    out = tmp_path / "s"
    first = run_sweep(spec, out)
    part = out / "parts" / "part-00001.parquet"
    part.write_bytes(b"not parquet")
    mtime0 = (out / "parts" / "part-00000.parquet").stat().st_mtime_ns
    again = run_sweep(spec, out, resume=True)
    pd.testing.assert_frame_equal(first, again, check_exact=True)
    assert (out / "parts" / "part-00000.parquet").stat().st_mtime_ns == mtime0  # not redone
    with pytest.raises(ConfigError, match="SHA-256"):
        run_sweep(_spec(seed=99), out, resume=True)
    with pytest.raises(ConfigError, match="use --resume"):
        run_sweep(spec, out)


def test_diverging_sample_is_recorded_and_does_not_stop_the_sweep():
    spec = _spec(samples=4, chunk_size=4, schemes=["pid"], parameters={
        "disturbance[0].amplitude": {"dist": "grid", "values": [1.0, 400.0]},
    })  # fmt: skip
    df = run_sweep(spec)
    assert list(df.outcome) == ["completed", "diverged", "completed", "diverged"]
    div = df[df.outcome == "diverged"]
    assert div.divergence_time.between(0.0, 3.0).all()
    assert div["z.rms_error"].isna().all()  # no metrics for a diverged run, and no NaN metric
    assert df[df.outcome == "completed"]["z.rms_error"].notna().all()  # where it completed


def test_cli_sweep_and_report(tmp_path, capsys):
    spec_file = _toml(
        tmp_path / "s.toml",
        """
name = "tiny"
samples = 4
chunk_size = 2
schemes = ["pid", "pid-afc"]
[base]
duration = 2.0
[parameters]
"vehicle.mass" = { dist = "uniform", low = 0.5, high = 0.8 }
""",
    )
    out = tmp_path / "o"
    assert main(["sweep", str(spec_file), "--out", str(out)]) == 0
    assert main(["sweep-report", str(out)]) == 0
    summary = pd.read_csv(out / "summary.csv")
    assert set(summary.scheme) == {"pid", "pid-afc"}
    assert (out / "figures" / "box_z.rms_error.png").exists()
    assert (out / "figures" / "scatter_vehicle.mass.png").exists()
    bad = _toml(tmp_path / "bad.toml", "samples = 0\n")
    assert main(["sweep", str(bad)]) == 2
    assert "samples: got 0" in capsys.readouterr().err


def test_example_spec_is_valid():
    spec = load_spec(ROOT / "examples" / "robustness_sweep.toml")
    assert len(spec.schemes) == 6 and spec.samples >= 20


def test_a_worker_killed_mid_sweep_is_retried(tmp_path):
    """A real LocalCluster; one worker process gets SIGKILL while chunks are running; the
    nanny restarts it, Dask retries its chunk, and the table equals the in-process one."""
    import threading

    from dask.distributed import Client, LocalCluster

    spec = _spec(samples=12, chunk_size=1, schemes=["st-fpid"],
                 base={**BASE, "duration": 10.0})  # fmt: skip
    out = tmp_path / "k"
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client:  # fmt: skip
        result = {}
        worker = threading.Thread(
            target=lambda: result.setdefault(
                "df", run_sweep(spec, out, scheduler=cluster.scheduler_address)
            )
        )
        worker.start()
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not list((out / "parts").glob("*.parquet")):
            time.sleep(0.02)
        pids = list(client.run(os.getpid).values())
        os.kill(pids[0], signal.SIGKILL)
        n_at_kill = len(list((out / "parts").glob("*.parquet")))
        worker.join(timeout=300)
    assert n_at_kill < 12, "the kill must land mid-sweep"
    assert not worker.is_alive()
    pd.testing.assert_frame_equal(result["df"], run_sweep(spec), check_exact=True)


def test_python_api_runs_and_reads_back(tmp_path):
    import quadafc

    spec = _spec(samples=2, chunk_size=1, schemes=["pid"])
    df = quadafc.sweep(spec, tmp_path / "api")
    pd.testing.assert_frame_equal(df, quadafc.read_sweep(tmp_path / "api"), check_exact=True)
    assert list(df.columns[:3]) == ["sample", "scheme", "outcome"] and len(df) == 2
