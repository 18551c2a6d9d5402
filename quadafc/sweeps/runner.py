"""Running a sweep: chunks of samples through the batched engine, in process or on Dask,
streamed to Parquet parts with a manifest so an interrupted sweep resumes."""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import pandas as pd

from quadafc.analysis.online import supports
from quadafc.errors import ConfigError
from quadafc.io import atomic_write, write_json
from quadafc.sim.engine import simulate, simulate_metrics
from quadafc.sweeps.spec import SweepSpec

__all__ = ["read_sweep", "run_chunk", "run_sweep"]

_SUB_BATCH = 32  # runs simulated together; bounds memory at full-rate recording (~7 MB each)
_AXES = ("x", "y", "z", "psi")


def _cell(v: Any) -> Any:
    """Parquet-friendly value: scalars as they are, anything else as JSON text."""
    if isinstance(v, (bool, int, float, str)) or v is None:
        return v
    return json.dumps(v)


def run_chunk(spec: SweepSpec, chunk: int) -> pd.DataFrame:
    """Every (sample, scheme) run of chunk ``chunk``: drawn parameters, outcome, metrics."""
    lo = chunk * spec.chunk_size
    hi = min(spec.samples, lo + spec.chunk_size)
    jobs = []
    for i in range(lo, hi):
        draws = spec.draws(i)
        for scn in spec.scenarios(i):
            jobs.append((i, draws, scn))
    # Group runs that can share a batch (same dt, duration, control sample time).
    groups: dict[tuple, list[int]] = {}
    for k, (_, _, scn) in enumerate(jobs):
        groups.setdefault((scn.dt, scn.n_steps, scn.control_every), []).append(k)
    rows: list[dict | None] = [None] * len(jobs)
    for idx in groups.values():
        # Metrics accumulated in the compiled loop when the settings allow (no time series
        # recorded); otherwise record at 1 kHz in sub-batches and compute them afterwards.
        online = all(supports(jobs[k][2]) for k in idx)
        step = len(idx) if online else _SUB_BATCH
        for s in range(0, len(idx), step):
            part = idx[s : s + step]
            scns = [jobs[k][2] for k in part]
            if online:
                mets = simulate_metrics(scns)
            else:
                r = simulate(scns)
                mets = [r.metrics(b) for b in range(len(part))]
            for b, k in enumerate(part):
                i, draws, scn = jobs[k]
                m = mets[b]
                row: dict[str, Any] = {"sample": i, "scheme": scn.scheme, "outcome": m["outcome"]}
                row.update({f"param.{p}": _cell(v) for p, v in draws.items()})
                div = m.get("divergence")
                row["divergence_time"] = div["time"] if div is not None else math.nan
                for axis in _AXES:
                    for key, val in ((m["axes"] or {}).get(axis) or {}).items():
                        row[f"{axis}.{key}"] = math.nan if val is None else val
                rows[k] = row
    df = pd.DataFrame(rows)
    metric_cols = [
        f"{a}.{k}"
        for a in _AXES
        for k in (
            "settling_time",
            "peak_time",
            "overshoot",
            "rise_time",
            "steady_state_error",
            "rms_error",
            "iae",
            "ise",
            "rms_jerk",
        )
    ]
    for c in metric_cols:
        if c not in df:
            df[c] = math.nan
    return df


def _run_chunk_task(spec: SweepSpec, chunk: int) -> tuple[int, pd.DataFrame]:
    return chunk, run_chunk(spec, chunk)


def _part_path(out: Path, chunk: int) -> Path:
    return out / "parts" / f"part-{chunk:05d}.parquet"


def _expected_rows(spec: SweepSpec, chunk: int) -> int:
    lo = chunk * spec.chunk_size
    return (min(spec.samples, lo + spec.chunk_size) - lo) * len(spec.schemes)


def _valid_part(spec: SweepSpec, out: Path, chunk: int) -> bool:
    import pyarrow.parquet as pq

    p = _part_path(out, chunk)
    try:
        return pq.read_metadata(p).num_rows == _expected_rows(spec, chunk)
    except Exception:  # a missing, partial or corrupt file: recompute it
        return False


def _write_part(out: Path, chunk: int, df: pd.DataFrame) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(df, preserve_index=False)
    atomic_write(_part_path(out, chunk), lambda p: pq.write_table(table, p))


class _Progress:
    """tqdm on a terminal, plain lines otherwise."""

    def __init__(self, total: int, done: int, enabled: bool) -> None:
        self.total, self.done, self.t0, self.enabled = total, done, time.perf_counter(), enabled
        self.start_done = done
        self.bar = None
        if enabled and sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=done, unit="sample", dynamic_ncols=True)

    def update(self, n: int) -> None:
        self.done += n
        if self.bar is not None:
            self.bar.update(n)
        elif self.enabled:
            dt = time.perf_counter() - self.t0
            rate = (self.done - self.start_done) / dt if dt > 0 else 0.0
            eta = (self.total - self.done) / rate if rate > 0 else float("inf")
            print(
                f"{self.done}/{self.total} samples, {rate:.1f} samples/s, ETA {eta:.0f} s",
                file=sys.stderr,
                flush=True,
            )

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _manifest(out: Path) -> dict | None:
    p = out / "manifest.json"
    if not p.exists():
        return None
    try:
        return json.loads(p.read_text())
    except json.JSONDecodeError:
        raise ConfigError(
            "--resume", str(out), "a sweep folder with a readable manifest.json"
        ) from None


def run_sweep(
    spec: SweepSpec,
    out: str | Path | None = None,
    *,
    resume: bool = False,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = False,
) -> pd.DataFrame:
    """Run ``spec``; with ``out``, stream parts there (resumable). Returns every row,
    sorted by sample then scheme, the same whichever way it ran."""
    n = spec.n_chunks
    outp = Path(out) if out is not None else None
    todo = list(range(n))
    if outp is not None:
        man = _manifest(outp)
        if man is not None and not resume:
            raise ConfigError(
                "--out", str(outp), "an empty folder (it holds a sweep: use --resume)"
            )
        if resume and man is None:
            raise ConfigError("--resume", str(outp), "a folder written by quadafc sweep")
        if man is not None and man.get("spec_sha256") != spec.digest():
            raise ConfigError(
                "--resume", str(outp), "the spec that started this sweep (its SHA-256 differs)"
            )
        todo = [c for c in range(n) if not (resume and _valid_part(spec, outp, c))]
        write_json(
            outp / "manifest.json",
            {
                "spec_sha256": spec.digest(),
                "name": spec.name,
                "n_chunks": n,
                "done": sorted(set(range(n)) - set(todo)),
            },
        )
    done_samples = sum(_expected_rows(spec, c) for c in range(n) if c not in todo) // len(
        spec.schemes
    )
    bar = _Progress(spec.samples, done_samples, progress)
    frames: dict[int, pd.DataFrame] = {}

    def finish(chunk: int, df: pd.DataFrame) -> None:
        frames[chunk] = df
        if outp is not None:
            _write_part(outp, chunk, df)
            man = _manifest(outp) or {}
            man["done"] = sorted(set(man.get("done", [])) | {chunk})
            write_json(outp / "manifest.json", man)
        bar.update(_expected_rows(spec, chunk) // len(spec.schemes))

    try:
        if workers is None and scheduler is None:
            for c in todo:
                finish(c, run_chunk(spec, c))
        else:
            _run_dask(spec, todo, workers, scheduler, finish)
    finally:
        bar.close()
    if outp is not None:
        return read_sweep(outp)
    return _combine(frames.values())


def _run_dask(spec, todo, workers, scheduler, finish) -> None:
    from dask.distributed import Client, LocalCluster, as_completed

    if scheduler is not None:
        client, cluster = Client(scheduler), None
    else:
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ConfigError("--workers", workers, "an integer >= 1")
        cluster = LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            env={"NUMBA_NUM_THREADS": "1"},
        )
        client = Client(cluster)
    try:
        futures = [client.submit(_run_chunk_task, spec, c, pure=False, retries=3) for c in todo]
        for fut in as_completed(futures):
            chunk, df = fut.result()
            finish(chunk, df)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _combine(frames: Iterable[pd.DataFrame]) -> pd.DataFrame:
    frames = list(frames)
    if not frames:
        return pd.DataFrame()
    df = pd.concat(frames, ignore_index=True)
    df["scheme_order"] = df.scheme.map({s: k for k, s in enumerate(dict.fromkeys(df.scheme))})
    df = df.sort_values(["sample", "scheme_order"], kind="stable").drop(columns="scheme_order")
    return df.reset_index(drop=True)


def read_sweep(out: str | Path) -> pd.DataFrame:
    """Every row of a sweep folder's parts, sorted by sample then scheme."""
    import pyarrow.parquet as pq

    outp = Path(out)
    parts = sorted((outp / "parts").glob("part-*.parquet"))
    if not parts:
        raise ConfigError("sweep folder", str(outp), "a folder with parts/part-*.parquet")
    return _combine(pq.read_table(p).to_pandas() for p in parts)
