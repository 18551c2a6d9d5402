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
        ({"name": "/../../../x"}, "name"),
        ({"name": ".."}, "name"),
        ({"name": "a\\b"}, "name"),
        ({"on_invalid": "ignore"}, "on_invalid"),
        ({"dask": {"security": {"tls_ca_file": "ca.pem"}}}, "dask.security.tls_client_cert"),
        ({"dask": {"workers": 2}}, "dask.workers"),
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
    journal = [json.loads(line) for line in (out / "journal.jsonl").read_text().splitlines()]
    assert sorted({e["chunk"] for e in journal}) == list(range(24))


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


# -- trustworthy results (issue 11): seeding, validation, ownership, integrity, flags --------

SMALL = {"duration": 1.0}


def _small(**kw) -> SweepSpec:
    mass = {"dist": "uniform", "low": 0.5, "high": 0.8}
    data = {"samples": 3, "seed": 5, "chunk_size": 1, "schemes": ["pid"], "base": SMALL,
            "parameters": {"vehicle.mass": mass}}  # fmt: skip
    data.update(kw)
    return SweepSpec.from_dict(data)


def test_draws_follow_the_documented_seeding_formula():
    """docs/sweeps.md: sample i draws, in the spec's parameter order, from
    default_rng(SeedSequence(seed).spawn(samples)[i]). Recomputed here with NumPy alone."""
    import numpy as np

    spec = _spec(schemes=["pid"], base={**BASE, "duration": 1.0})
    df = run_sweep(spec)
    children = np.random.SeedSequence(7).spawn(6)
    values = [["z"], ["z", "phi", "theta"]]
    for i in (0, 2, 5):
        rng = np.random.default_rng(children[i])
        mass, phase = rng.uniform(0.5, 0.8), rng.normal(0.0, 1.0)
        channels = values[rng.integers(2)]
        row = df[df["sample"] == i].iloc[0]
        assert row["param.vehicle.mass"] == mass
        assert row["param.disturbance[0].phase"] == phase
        assert json.loads(row["param.disturbance[0].channels"]) == channels


NEGATIVE_13 = {  # seed 889: sample 13's normal draw is the only one below zero of 20
    "samples": 20, "seed": 889, "chunk_size": 10,
    "parameters": {"vehicle.mass": {"dist": "normal", "mean": 0.65, "std": 0.3}},
}  # fmt: skip


def test_an_invalid_draw_is_refused_up_front_naming_the_sample(tmp_path):
    spec = _small(**NEGATIVE_13)  # loading checks only sample 0
    out = tmp_path / "never"
    with pytest.raises(ConfigError) as e:
        run_sweep(spec, out)
    assert e.value.field == "vehicle.mass" and e.value.value < 0
    assert "sample 13" in str(e.value)
    assert not out.exists()  # refused before the folder was touched


def test_on_invalid_skip_records_the_sample_and_its_reason():
    df = run_sweep(_small(**NEGATIVE_13, on_invalid="skip"))
    assert len(df) == 20
    bad = df[df.outcome == "invalid"]
    assert list(bad["sample"]) == [13] and "vehicle.mass" in bad.invalid_reason.iloc[0]
    assert bad["z.rms_error"].isna().all() and df.invalid_reason.drop(index=13).isna().all()
    from quadafc.sweeps.report import summarize

    ran = df[df.outcome != "invalid"]  # a skipped sample is not a run that did not diverge
    assert summarize(df).divergence_rate.iloc[0] == (ran.outcome == "diverged").mean()
    with pytest.raises(ConfigError, match="on_invalid"):  # every draw invalid: a mistake
        run_sweep(_small(samples=2, on_invalid="skip", parameters={
            "vehicle.mass": {"dist": "uniform", "low": -2.0, "high": -1.0}}))  # fmt: skip


def test_on_invalid_resample_redraws_from_the_documented_child_seed():
    import numpy as np

    df = run_sweep(_small(**NEGATIVE_13, on_invalid="resample"))
    plain = _small(**NEGATIVE_13, on_invalid="skip")
    assert list(df.redraws) == [1 if i == 13 else 0 for i in range(20)]
    redrawn = np.random.SeedSequence(889).spawn(20)[13].spawn(1)[0]
    assert df["param.vehicle.mass"][13] == np.random.default_rng(redrawn).normal(0.65, 0.3) > 0
    others = [i for i in range(20) if i != 13]
    assert [df["param.vehicle.mass"][i] for i in others] == [
        plain.draws(i)["vehicle.mass"] for i in others
    ]


def test_two_sweeps_on_one_folder_exactly_one_wins(tmp_path, monkeypatch):
    """Two threads start sweeps of different specs on one folder at a barrier; the first to
    take the folder holds it (its first chunk waits) until the other has been refused."""
    import threading

    from quadafc.sweeps import runner

    out = tmp_path / "race"
    specs = [_small(seed=1), _small(seed=2)]
    barrier, refused = threading.Barrier(2), threading.Event()
    real = runner.run_chunk

    def held(spec, chunk):
        assert refused.wait(timeout=300), "the second sweep was never refused"
        return real(spec, chunk)

    monkeypatch.setattr(runner, "run_chunk", held)
    results: list = [None, None]

    def go(k: int) -> None:
        barrier.wait()
        try:
            results[k] = run_sweep(specs[k], out)
        except ConfigError as e:
            results[k] = e
            refused.set()

    threads = [threading.Thread(target=go, args=(k,)) for k in (0, 1)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    errors = [r for r in results if isinstance(r, ConfigError)]
    winners = [k for k, r in enumerate(results) if isinstance(r, pd.DataFrame)]
    assert len(errors) == 1 and len(winners) == 1, results
    assert errors[0].field == "--out" and errors[0].value == str(out)
    monkeypatch.setattr(runner, "run_chunk", real)
    expected = run_sweep(specs[winners[0]])
    pd.testing.assert_frame_equal(read_sweep(out), expected, check_exact=True)
    pd.testing.assert_frame_equal(results[winners[0]], expected, check_exact=True)


def test_the_manifest_is_created_exclusively(tmp_path):
    """Without the lock (a file system without flock), the header's exclusive creation
    still lets only one sweep own the folder."""
    from quadafc.sweeps.runner import _Folder

    spec = _small()
    folder = _Folder(tmp_path)
    folder.create_header(_Folder.header_of(spec))
    with pytest.raises(ConfigError) as e:
        _Folder(tmp_path).create_header(_Folder.header_of(_small(seed=9)))
    assert e.value.value == str(tmp_path)
    assert json.loads((tmp_path / "manifest.json").read_text())["spec_sha256"] == spec.digest()
    assert [p.name for p in tmp_path.iterdir()] == ["manifest.json"]  # no temporary left


@pytest.fixture(scope="module")
def clean_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("clean") / "s"
    other = tmp_path_factory.mktemp("other") / "s"
    table = run_sweep(_small(), out)
    run_sweep(_small(seed=6), other)
    return out, other, table


def _forge_journal(out: Path, chunk: int) -> None:
    """Journal part ``chunk`` as it now is (checksum and schema): as if the journal had
    been edited along with the part, so the schema and sample checks must catch it."""
    import hashlib

    import pyarrow.parquet as pq

    from quadafc.sweeps.runner import _schema_digest

    part = out / "parts" / f"part-{chunk:05d}.parquet"
    lines = (out / "journal.jsonl").read_text().splitlines()
    entry = [json.loads(x) for x in lines if json.loads(x)["chunk"] == chunk][-1]
    entry["sha256"] = hashlib.sha256(part.read_bytes()).hexdigest()
    entry["schema_sha256"] = _schema_digest(pq.read_schema(part))
    with open(out / "journal.jsonl", "a") as f:
        f.write(json.dumps(entry) + "\n")


def _flip_byte(out: Path, other: Path) -> None:
    part = out / "parts" / "part-00001.parquet"
    data = bytearray(part.read_bytes())
    data[len(data) // 2] ^= 0xFF
    part.write_bytes(bytes(data))


def _duplicate(out: Path, other: Path) -> None:
    import shutil

    shutil.copy(out / "parts" / "part-00000.parquet", out / "parts" / "part-00001.parquet")
    _forge_journal(out, 1)


def _stray(out: Path, other: Path) -> None:
    import shutil

    shutil.copy(out / "parts" / "part-00000.parquet", out / "parts" / "part-00099.parquet")
    shutil.copy(out / "parts" / "part-00000.parquet", out / "parts" / "part-00000 (1).parquet")


def _other_spec(out: Path, other: Path) -> None:
    import shutil

    shutil.copy(other / "parts" / "part-00001.parquet", out / "parts" / "part-00001.parquet")
    line = [x for x in (other / "journal.jsonl").read_text().splitlines() if '"chunk": 1,' in x]
    with open(out / "journal.jsonl", "a") as f:
        f.write(line[0] + "\n")  # its journal line too: refused for its spec's SHA-256


def _other_columns(out: Path, other: Path) -> None:
    import pyarrow.parquet as pq

    part = out / "parts" / "part-00001.parquet"
    table = pq.read_table(part)
    pq.write_table(table.append_column("z.extra", table.column("z.iae")), part)
    _forge_journal(out, 1)


@pytest.mark.parametrize(
    "corrupt", [_flip_byte, _duplicate, _stray, _other_spec, _other_columns],
    ids=["flipped-byte", "duplicated-part", "stray-parts", "other-spec", "other-columns"],
)  # fmt: skip
def test_resume_never_accepts_a_corrupt_part(corrupt, clean_sweep, tmp_path):
    import shutil

    src, other, table = clean_sweep
    out = tmp_path / "s"
    shutil.copytree(src, out)
    corrupt(out, other)
    if corrupt is _stray:  # not in the journal: ignored
        pd.testing.assert_frame_equal(read_sweep(out), table, check_exact=True)
    else:
        with pytest.raises(ConfigError, match="part-00001"):
            read_sweep(out)
    resumed = run_sweep(_small(), out, resume=True)
    pd.testing.assert_frame_equal(resumed, table, check_exact=True)
    pd.testing.assert_frame_equal(read_sweep(out), table, check_exact=True)


def test_an_unfinished_sweep_is_not_read_as_a_finished_one(clean_sweep, tmp_path):
    import shutil

    src, _, table = clean_sweep
    out = tmp_path / "s"
    shutil.copytree(src, out)
    lines = (out / "journal.jsonl").read_text().splitlines()
    (out / "journal.jsonl").write_text("\n".join(lines[:2]) + "\n" + lines[2][:20])  # torn
    with pytest.raises(ConfigError, match="2 of 3 parts"):
        read_sweep(out)
    assert len(read_sweep(out, partial=True)) == 2
    pd.testing.assert_frame_equal(run_sweep(_small(), out, resume=True), table, check_exact=True)


def test_the_journal_costs_the_same_per_chunk(tmp_path, monkeypatch):
    """One header written once and one journal line per part: bytes per chunk do not grow
    with the chunk index (the old manifest was rewritten whole: quadratic)."""
    from quadafc.sweeps import runner

    appended: list[int] = []
    headers: list[dict] = []
    real_append, real_header = runner._append_line, runner._Folder.create_header

    def append(path, line):
        appended.append(len(line))
        real_append(path, line)

    def header(self, h):
        headers.append(h)
        real_header(self, h)

    monkeypatch.setattr(runner, "_append_line", append)
    monkeypatch.setattr(runner._Folder, "create_header", header)
    spec = _small(samples=12)
    run_sweep(spec, tmp_path / "s")
    assert len(headers) == 1 and len(appended) == 12
    assert max(appended) - min(appended) <= 3  # only the digits of chunk and samples differ
    assert [json.loads(x)["chunk"] for x in (tmp_path / "s" / "journal.jsonl").open()] == list(
        range(12)
    )
    run_sweep(spec, tmp_path / "s", resume=True)  # nothing left to do: nothing written
    assert len(headers) == 1 and len(appended) == 12


@pytest.mark.parametrize(
    "flags,field",
    [
        ({"workers": 0}, "--workers"),
        ({"workers": True}, "--workers"),
        ({"scheduler": "localhost:8786"}, "--scheduler"),
        ({"scheduler": "tcp://localhost"}, "--scheduler"),
        ({"scheduler": "tcp://localhost:99999"}, "--scheduler"),
        ({"scheduler": "http://localhost:8786"}, "--scheduler"),
        ({"scheduler": "tcp://localhost:8786/x"}, "--scheduler"),
        ({"scheduler": "tls://localhost:8786"}, "--scheduler"),  # tls:// needs [dask] security
        ({"scheduler": "tcp://localhost:8786", "workers": 2}, "--workers"),
    ],
)
def test_bad_flags_are_refused_before_anything_is_written(flags, field, tmp_path):
    out = tmp_path / "never"
    with pytest.raises(ConfigError) as e:
        run_sweep(_small(), out, **flags)
    assert e.value.field == field
    assert not out.exists()


def test_an_unreachable_scheduler_is_refused_at_once(tmp_path, capsys):
    import socket

    with socket.socket() as s:  # a port nothing listens on: the connection is refused
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    spec_file = _toml(tmp_path / "s.toml", "samples = 1\n[base]\nduration = 1.0\n")
    out = tmp_path / "never"
    code = main(["sweep", str(spec_file), "--out", str(out), "--scheduler",
                 f"tcp://127.0.0.1:{port}"])  # fmt: skip
    assert code == 2 and "reachable Dask scheduler" in capsys.readouterr().err
    assert not out.exists()
    with pytest.raises(SystemExit) as e:  # argparse refuses the flag itself
        main(["sweep", str(spec_file), "--out", str(out), "--workers", "0"])
    assert e.value.code == 2
    assert not out.exists()


def test_a_config_error_on_a_dask_worker_is_not_retried(tmp_path, monkeypatch, capfd):
    """A real scheduler and worker (threads of this process, so the patch reaches them):
    the deterministic ConfigError comes back once, with no worker traceback."""
    from dask.distributed import LocalCluster

    from quadafc.sweeps import runner

    calls = []

    def fails(spec, chunk):
        calls.append(chunk)
        raise ConfigError("vehicle.mass", -1.0, "a finite number > 0")

    monkeypatch.setattr(runner, "run_chunk", fails)
    with LocalCluster(n_workers=1, processes=False, protocol="tcp://",
                      dashboard_address=None) as cluster:  # fmt: skip
        with pytest.raises(ConfigError) as e:
            run_sweep(_small(samples=1), tmp_path / "s", scheduler=cluster.scheduler_address)
    assert e.value.field == "vehicle.mass" and calls == [0]
    assert "Traceback" not in capfd.readouterr().err


def test_dask_security_table_is_parsed_relative_to_the_spec(tmp_path):
    for name in ("ca.pem", "client.pem", "client.key"):
        (tmp_path / name).write_text("")
    spec_file = _toml(tmp_path / "s.toml", """
samples = 1
[base]
duration = 1.0
[dask]
security = { tls_ca_file = "ca.pem", tls_client_cert = "client.pem", tls_client_key = "client.key" }
""")  # fmt: skip
    spec = load_spec(spec_file)
    sec = spec.dask_security()
    assert sec.require_encryption
    assert sec.tls_ca_file == str(tmp_path / "ca.pem")
    assert sec.tls_client_cert == str(tmp_path / "client.pem")
    assert sec.tls_client_key == str(tmp_path / "client.key")
    assert spec.digest() == _toml_spec_digest(tmp_path)  # security does not change results
    with pytest.raises(ConfigError) as e:
        run_sweep(spec, tmp_path / "o", scheduler="tcp://127.0.0.1:8786")
    assert e.value.field == "--scheduler" and "tls://" in str(e.value)
    (tmp_path / "ca.pem").unlink()
    with pytest.raises(ConfigError) as e:
        load_spec(spec_file)
    assert e.value.field == "dask.security.tls_ca_file"
    assert load_spec(_toml(tmp_path / "n.toml", "[base]\nduration = 1.0\n")).dask_security() is None


def _toml_spec_digest(folder: Path) -> str:
    return load_spec(_toml(folder / "plain.toml", "samples = 1\n[base]\nduration = 1.0\n")).digest()


def test_a_port_that_is_not_dask_is_refused_within_seconds(tmp_path, capsys):
    """A listening socket that never answers as Dask (here: one that accepts and stays
    silent) must not hang the sweep: one line naming --scheduler, nothing written."""
    import socket
    import threading

    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(4)
    port = server.getsockname()[1]
    conns = []
    stop = threading.Event()

    def accept():
        server.settimeout(0.2)
        while not stop.is_set():
            try:
                conns.append(server.accept()[0])
            except OSError:
                continue

    th = threading.Thread(target=accept, daemon=True)
    th.start()
    try:
        spec_file = _toml(tmp_path / "s.toml", "samples = 1\n[base]\nduration = 1.0\n")
        out = tmp_path / "never"
        code = main(["sweep", str(spec_file), "--out", str(out), "--scheduler",
                     f"tcp://127.0.0.1:{port}"])  # fmt: skip
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1 and "--scheduler" in err[0], err
        assert not out.exists()
    finally:
        stop.set()
        th.join()
        server.close()
        for c in conns:
            c.close()


@pytest.mark.parametrize(
    "change,field",
    [
        ({"samples": 10**15}, "samples"),
        ({"base": {"duration": 1e9}}, "base.duration"),
        ({"base": {"duration": 2e5, "metrics": {"jerk_method": "central"}}}, "base.metrics"),
        ({"base": {"password": "hunter2"}}, "base.password"),
    ],
)  # fmt: skip
def test_oversized_or_broken_bases_are_refused_up_front(change, field):
    with pytest.raises(ConfigError) as e:
        _spec(**change)
    assert e.value.field == field, str(e.value)
    assert "sample 0's draw" not in str(e.value)  # the base's fault, not a draw's
