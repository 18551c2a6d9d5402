"""Running a sweep: chunks of samples through the batched engine, in process or on Dask,
streamed to Parquet parts with a manifest so an interrupted sweep resumes.

A sweep folder holds (docs/sweeps.md, "Integrity"):

- ``.lock``: held with ``flock`` by the one sweep writing the folder (released when that
  process ends, even by SIGKILL);
- ``manifest.json``: the header, written once and created exclusively (``link``, which fails
  if the file exists): spec SHA-256, sizes, schemes, the table's columns;
- ``journal.jsonl``: one fsynced JSON line appended per finished part (its SHA-256, row
  count, sample range, spec SHA-256, schema SHA-256), so the cost per chunk is constant;
- ``parts/part-NNNNN.parquet``: one per chunk, each written atomically.

Only parts the journal lists, whose bytes, schema and samples match, are ever read.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import math
import os
import re
import socket
import sys
import tempfile
import threading
import time
from collections.abc import Iterable
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pandas as pd

from quadafc.analysis.metrics import AFTER_TRANSIENT, METRIC_NAMES, WINDOW_METRICS, WINDOW_SUFFIX
from quadafc.analysis.online import supports
from quadafc.errors import ConfigError
from quadafc.io import atomic_write
from quadafc.results_folder import clean_leftovers
from quadafc.sim.engine import simulate, simulate_metrics
from quadafc.sweeps.spec import _SUB_BATCH, SweepSpec
from quadafc.vocabulary import TRACKED

_log = logging.getLogger(__name__)

try:
    import fcntl
except ImportError:  # not POSIX: the exclusive manifest creation alone guards the folder
    fcntl = None

__all__ = ["read_sweep", "run_chunk", "run_sweep", "table_columns"]

_AXES = TRACKED
_METRICS = METRIC_NAMES
#: The same figures over the metrics window (docs/sweeps.md, "The table"): AXIS.NAME_window.
_WINDOW_METRICS = tuple(k + WINDOW_SUFFIX for k in WINDOW_METRICS)
_FORMAT = 2  # of the sweep folder; 1 had manifest.json's "done" list and no checksums
_MANIFEST, _JOURNAL, _LOCK = "manifest.json", "journal.jsonl", ".lock"
_CONNECT_TIMEOUT = 3.0  # s, to reach a --scheduler before anything is written
_SCHEDULER = re.compile(r"(tcp|tls)://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):([0-9]{1,5})")


def _cell(v: Any) -> Any:
    """Parquet-friendly value: scalars as they are, anything else as JSON text."""
    if isinstance(v, (bool, int, float, str)) or v is None:
        return v
    return json.dumps(v)


def table_columns(spec: SweepSpec) -> list[str]:
    """The columns of ``spec``'s table, in order (docs/sweeps.md, "The table")."""
    cols = ["sample", "scheme", "outcome"]
    cols += {"skip": ["invalid_reason"], "resample": ["redraws"]}.get(spec.on_invalid, [])
    cols += [f"param.{p.path}" for p in spec.parameters]
    cols += ["divergence_time"] + [f"{a}.{k}" for a in _AXES for k in _METRICS]
    cols += [f"{a}.{k}" for a in _AXES for k in _WINDOW_METRICS]
    return cols


def _with_window(scenario):
    """The scenario a sweep runs: its own ``metrics.window``, else the after-transient window
    from :data:`~quadafc.analysis.metrics.AFTER_TRANSIENT` (5 s) to the end of the run (none
    for a run no longer than that: its ``_window`` columns are missing values)."""
    m = scenario.metrics
    if m.window is not None or scenario.duration <= AFTER_TRANSIENT:
        return scenario
    return scenario.replace(metrics=dataclasses.replace(m, window=(AFTER_TRANSIENT, math.inf)))


def _fixed_types() -> dict[str, str]:
    """Arrow type of every column whose type does not depend on the drawn values."""
    t = {"sample": "int64", "scheme": "string", "outcome": "string"}
    t.update({"invalid_reason": "string", "redraws": "int64", "divergence_time": "double"})
    t.update({f"{a}.{k}": "double" for a in _AXES for k in _METRICS + _WINDOW_METRICS})
    return t


def run_chunk(spec: SweepSpec, chunk: int) -> pd.DataFrame:
    """Every (sample, scheme) run of chunk ``chunk``: drawn parameters, outcome, metrics."""
    lo = chunk * spec.chunk_size
    hi = min(spec.samples, lo + spec.chunk_size)
    rows: list[dict] = []
    jobs = []  # (row index, scenario)
    for i in range(lo, hi):
        s = spec.sample(i)
        for k, scheme in enumerate(spec.schemes):
            row: dict[str, Any] = {"sample": i, "scheme": scheme, "outcome": "invalid"}
            if spec.on_invalid == "skip":
                row["invalid_reason"] = s.invalid
            elif spec.on_invalid == "resample":
                row["redraws"] = s.redraws
            row.update({f"param.{p}": _cell(v) for p, v in s.draws.items()})
            row["divergence_time"] = math.nan
            if s.invalid is None:
                jobs.append((len(rows), _with_window(s.scenarios[k])))
            rows.append(row)
    # Group runs that can share a batch (same dt, duration, control sample time).
    groups: dict[tuple, list[int]] = {}
    for k, (_, scn) in enumerate(jobs):
        groups.setdefault((scn.dt, scn.n_steps, scn.control_every), []).append(k)
    for idx in groups.values():
        # Metrics accumulated in the compiled loop when the settings allow (no time series
        # recorded); otherwise record at 1 kHz in sub-batches and compute them afterwards.
        online = all(supports(jobs[k][1]) for k in idx)
        step = len(idx) if online else _SUB_BATCH
        for s in range(0, len(idx), step):
            part = idx[s : s + step]
            scns = [jobs[k][1] for k in part]
            if online:
                mets = simulate_metrics(scns)
            else:
                r = simulate(scns)
                mets = [r.metrics(b) for b in range(len(part))]
            for b, k in enumerate(part):
                row, m = rows[jobs[k][0]], mets[b]
                row["outcome"] = m["outcome"]
                div = m.get("divergence")
                row["divergence_time"] = div["time"] if div is not None else math.nan
                window = (m.get("window") or {}).get("axes") or {}
                for axis in _AXES:
                    for key, val in ((m["axes"] or {}).get(axis) or {}).items():
                        if key not in _METRICS:  # a new metric must be added to the table
                            raise RuntimeError(f"metric {key!r} is not in sweeps' _METRICS")
                        row[f"{axis}.{key}"] = math.nan if val is None else val
                    for key, val in (window.get(axis) or {}).items():
                        key += WINDOW_SUFFIX
                        if key not in _WINDOW_METRICS:
                            raise RuntimeError(f"metric {key!r} is not in sweeps' _WINDOW_METRICS")
                        row[f"{axis}.{key}"] = math.nan if val is None else val
    return pd.DataFrame(rows).reindex(columns=table_columns(spec))


def _run_chunk_task(spec: SweepSpec, chunk: int) -> tuple[int, pd.DataFrame | None, Any]:
    """A Dask task: a ConfigError comes back as a value (field, value, allowed), so Dask
    neither retries it (it is deterministic) nor logs a worker traceback."""
    try:
        return chunk, run_chunk(spec, chunk), None
    except ConfigError as e:
        return chunk, None, (e.field, e.value, e.allowed)


def _part_name(chunk: int) -> str:
    return f"parts/part-{chunk:05d}.parquet"


def _sample_range(samples: int, chunk_size: int, chunk: int) -> tuple[int, int]:
    lo = chunk * chunk_size
    return lo, min(samples, lo + chunk_size)


def _schema_digest(schema) -> str:
    fields = [[f.name, str(f.type)] for f in schema]
    return hashlib.sha256(json.dumps(fields).encode()).hexdigest()


def _to_table(df: pd.DataFrame):
    """The chunk as an Arrow table, fixed-type columns cast to their type (an all-missing
    column would otherwise be typed null in one part and string in another)."""
    import pyarrow as pa

    table = pa.Table.from_pandas(df, preserve_index=False)
    fixed = _fixed_types()
    for k, f in enumerate(table.schema):
        if f.name in fixed and str(f.type) != fixed[f.name]:
            table = table.set_column(k, f.name, table.column(k).cast(fixed[f.name]))
    return table


def _append_line(path: Path, line: bytes) -> None:
    """Append one line with a single O_APPEND write, then fsync: a crash leaves at most a
    torn last line, which readers skip and the next writer cuts off."""
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
    try:
        view = memoryview(line)
        while view:
            view = view[os.write(fd, view) :]
        os.fsync(fd)
    finally:
        os.close(fd)


class _Folder:
    """A sweep folder: its header, journal and parts, and the checks on them."""

    def __init__(self, out: Path) -> None:
        self.out = out

    # -- header --------------------------------------------------------------------------
    @staticmethod
    def header_of(spec: SweepSpec) -> dict:
        return {
            "format": _FORMAT,
            "spec_sha256": spec.digest(),
            "name": spec.name,
            "samples": spec.samples,
            "chunk_size": spec.chunk_size,
            "n_chunks": spec.n_chunks,
            "schemes": list(spec.schemes),
            "columns": table_columns(spec),
        }

    def header(self, field: str) -> dict | None:
        p = self.out / _MANIFEST
        try:
            man = json.loads(p.read_text(encoding="utf-8"))
        except FileNotFoundError:
            return None
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            raise ConfigError(
                field, str(self.out), "a sweep folder with a readable manifest.json"
            ) from None
        if not isinstance(man, dict) or man.get("format") != _FORMAT:
            raise ConfigError(
                field,
                str(self.out),
                f"a sweep folder of format {_FORMAT} (this one was written by an older quadafc "
                "without part checksums: run the sweep into a new folder)",
            )
        return man

    def create_header(self, header: dict) -> None:
        """Create manifest.json exclusively, complete: a second sweep that got this far on
        the same folder (no flock, e.g. on some network file systems) fails here."""
        data = (json.dumps(header, indent=2) + "\n").encode()
        dest = self.out / _MANIFEST
        fd, tmp = tempfile.mkstemp(prefix=".manifest.", dir=self.out)
        try:
            os.write(fd, data)
            os.fsync(fd)
            os.close(fd)
            try:
                os.link(tmp, dest)  # atomic, and fails if dest exists
            except FileExistsError:
                raise self.busy() from None
            except OSError:  # no hard links here: O_EXCL, then the content
                try:
                    fd2 = os.open(dest, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
                except FileExistsError:
                    raise self.busy() from None
                try:
                    os.write(fd2, data)
                    os.fsync(fd2)
                finally:
                    os.close(fd2)
        finally:
            Path(tmp).unlink(missing_ok=True)

    def busy(self) -> ConfigError:
        return ConfigError(
            "--out", str(self.out), "a folder no other sweep is writing (another one holds it)"
        )

    # -- journal -------------------------------------------------------------------------
    def entries(self) -> dict[int, dict]:
        """The journal's last entry per chunk; unreadable lines (a torn last line) skipped."""
        out: dict[int, dict] = {}
        try:
            data = (self.out / _JOURNAL).read_bytes()
        except FileNotFoundError:
            return out
        for line in data.split(b"\n"):
            try:
                e = json.loads(line)
                out[int(e["chunk"])] = e
            except (ValueError, KeyError, TypeError):
                continue
        return out

    def cut_torn_line(self) -> None:
        p = self.out / _JOURNAL
        if p.exists():
            data = p.read_bytes()
            if data and not data.endswith(b"\n"):
                with open(p, "r+b") as f:
                    f.truncate(data.rfind(b"\n") + 1)

    def add(self, header: dict, chunk: int, df: pd.DataFrame) -> None:
        """Write the part atomically (fsynced), then journal it."""
        import pyarrow.parquet as pq

        table = _to_table(df)

        def write(p: Path) -> None:
            pq.write_table(table, p)
            fd = os.open(p, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)

        path = atomic_write(self.out / _part_name(chunk), write)
        entry = {
            "chunk": chunk,
            "part": _part_name(chunk),
            "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
            "rows": table.num_rows,
            "samples": list(_sample_range(header["samples"], header["chunk_size"], chunk)),
            "spec_sha256": header["spec_sha256"],
            "schema_sha256": _schema_digest(table.schema),
        }
        _append_line(self.out / _JOURNAL, (json.dumps(entry, sort_keys=True) + "\n").encode())

    # -- parts ---------------------------------------------------------------------------
    def verify(self, header: dict, chunk: int, entry: dict | None, columns: list[str] | None):
        """Chunk ``chunk``'s part as an Arrow table if its journal entry, checksum, schema
        and samples all match ``header``; otherwise a string saying what differs.
        ``columns``: read only these (None: all)."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        if entry is None:
            return "not finished"
        lo, hi = _sample_range(header["samples"], header["chunk_size"], chunk)
        schemes = header["schemes"]
        rows = (hi - lo) * len(schemes)
        if entry.get("spec_sha256") != header["spec_sha256"]:
            return "journaled for another spec"
        if entry.get("samples") != [lo, hi] or entry.get("rows") != rows:
            return "journaled with another sample range"
        if entry.get("part") != _part_name(chunk):
            return "journaled under another name"
        try:
            data = (self.out / _part_name(chunk)).read_bytes()
        except OSError:
            return "missing"
        if hashlib.sha256(data).hexdigest() != entry.get("sha256"):
            return "its SHA-256 differs from the journal's"
        try:
            f = pq.ParquetFile(pa.BufferReader(data))
            schema = f.schema_arrow
            table = f.read(columns=columns)
            ids = f.read(columns=["sample", "scheme"])
        except Exception:  # any unreadable file is recomputed, never trusted
            return "unreadable"
        if schema.names != header["columns"]:
            return "other columns than the manifest's"
        fixed = _fixed_types()
        if any(str(f.type) != fixed[f.name] for f in schema if f.name in fixed):
            return "other column types"
        if _schema_digest(schema) != entry.get("schema_sha256"):
            return "another schema than the journal's"
        want = [i for i in range(lo, hi) for _ in schemes]
        if ids.column("sample").to_pylist() != want:
            return f"other samples than {lo}..{hi - 1}"
        if ids.column("scheme").to_pylist() != schemes * (hi - lo):
            return "other schemes than the manifest's"
        return table

    def done(self, header: dict) -> set[int]:
        """The chunks whose parts pass every check (the others are recomputed)."""
        entries = self.entries()
        return {
            c
            for c in range(header["n_chunks"])
            if not isinstance(self.verify(header, c, entries.get(c), ["sample"]), str)
        }


def _check_folder(out: Path, field: str, resume: bool) -> None:
    """Refuse an ``out`` a sweep must not write into: inside another command's results
    folder, or (unless ``resume``) an existing folder holding anything; with ``resume``, a
    folder that is not a sweep's. A sweep adds files to its folder and never deletes one."""
    from quadafc.results_folder import check_outside_results, owner

    check_outside_results(out, field)
    kind = owner(out) if out.is_dir() else None
    if resume:
        if kind != "sweep":
            raise ConfigError("--resume", str(out), "a folder written by quadafc sweep")
        return
    if out.is_dir() and any(out.iterdir()):
        why = (
            "it holds a sweep: use --resume to continue it"
            if kind == "sweep"
            else f"it holds the results of 'quadafc {kind}'"
            if kind
            else "it holds other files"
        )
        raise ConfigError("--out", str(out), f"a new or empty folder ({why}; a sweep adds its "
                          "files to the folder, so it never shares one)")  # fmt: skip


@contextmanager
def _owned(out: Path):
    """Hold ``out`` exclusively (a flock on out/.lock) for the duration of the block."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd = os.open(out / _LOCK, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError as e:
        raise ConfigError("--out", str(out), f"a writable folder ({e.strerror})") from None
    try:
        if fcntl is not None:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise _Folder(out).busy() from None
        yield
    finally:
        os.close(fd)  # releases the flock


class _Progress:
    """tqdm on a terminal, otherwise plain lines through the ``quadafc`` logger at INFO
    (the CLI shows them unless ``--quiet``)."""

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
            _log.info("%d/%d samples, %.1f samples/s, ETA %.0f s", self.done, self.total, rate, eta)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _check_flags(spec: SweepSpec, workers: Any, scheduler: Any) -> None:
    """Refuse bad --workers / --scheduler values, and an unreachable scheduler, before any
    file is written."""
    bad = isinstance(workers, bool) or not isinstance(workers, int) or workers < 1
    if workers is not None and bad:
        raise ConfigError("--workers", workers, "an integer >= 1")
    if scheduler is None:
        return
    if workers is not None:
        raise ConfigError("--workers", workers, "nothing together with --scheduler")
    m = _SCHEDULER.fullmatch(scheduler) if isinstance(scheduler, str) else None
    if m is None or not 1 <= int(m.group(3)) <= 65535:
        raise ConfigError("--scheduler", scheduler, "an address tcp://HOST:PORT (or tls://)")
    if (m.group(1) == "tls") != bool(spec.security):
        raise ConfigError(
            "--scheduler",
            scheduler,
            "tls:// with the spec's [dask] security table, tcp:// without it",
        )
    try:  # Dask would retry for 30 s; a refused or silent port is reported at once
        socket.create_connection(
            (m.group(2).strip("[]"), int(m.group(3))), _CONNECT_TIMEOUT
        ).close()
    except OSError as e:
        why = e.strerror or f"no answer within {_CONNECT_TIMEOUT:g} s"
        raise ConfigError("--scheduler", scheduler, f"a reachable Dask scheduler ({why})") from None
    from dask.distributed import Client

    _connect(Client, scheduler, spec.dask_security()).close()  # it answers as Dask


def _connect(client_cls: Any, scheduler: str, security: Any) -> Any:
    """A Client of ``scheduler``, or a one-line ConfigError. Dask's own timeout does not
    cover a port that accepts the connection but does not speak Dask (it waited forever
    on a web server), so the connection is made on a thread with a deadline."""
    result: dict[str, Any] = {}

    def connect() -> None:
        try:
            result["client"] = client_cls(
                scheduler, timeout=f"{_CONNECT_TIMEOUT}s", security=security
            )
        except BaseException as e:  # reported below, in this thread's caller
            result["error"] = e

    th = threading.Thread(target=connect, daemon=True, name="quadafc-dask-connect")
    th.start()
    th.join(3 * _CONNECT_TIMEOUT)
    if th.is_alive():
        raise ConfigError(
            "--scheduler", scheduler,
            f"a Dask scheduler answering within {3 * _CONNECT_TIMEOUT:g} s (this port "
            "accepted the connection but did not answer as Dask)",
        )  # fmt: skip
    if "error" in result:
        e = result["error"]
        why = type(e).__name__ if isinstance(e, MemoryError) else str(e)[:200]
        raise ConfigError("--scheduler", scheduler, f"a reachable Dask scheduler ({why})")
    return result["client"]


@contextmanager
def _dask_client(spec: SweepSpec, workers: int | None, scheduler: str | None):
    from dask.distributed import Client, LocalCluster

    if scheduler is not None:
        client = _connect(Client, scheduler, spec.dask_security())
        cluster = None
    else:
        cluster = LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            env={"NUMBA_NUM_THREADS": "1"},
        )
        client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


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
    sorted by sample then scheme, the same whichever way it ran.

    Before anything is written: the flags are checked, every sample's scenarios are built
    (:meth:`SweepSpec.check`), and ``out`` is taken exclusively (a second sweep on it fails
    with a :class:`ConfigError` naming the folder). ``progress``: a tqdm bar on a terminal,
    else a line per chunk through the ``quadafc`` logger at INFO."""
    _check_flags(spec, workers, scheduler)
    spec.check()
    dask = workers is not None or scheduler is not None
    if out is None:
        frames: list[pd.DataFrame] = []
        bar = _Progress(spec.samples, 0, progress)

        def keep(chunk: int, df: pd.DataFrame) -> None:
            frames.append(df)
            bar.update(len(df) // len(spec.schemes))

        try:
            if dask:
                with _dask_client(spec, workers, scheduler) as client:
                    _run_dask(client, spec, range(spec.n_chunks), keep)
            else:
                for c in range(spec.n_chunks):
                    keep(c, run_chunk(spec, c))
        finally:
            bar.close()
        return _combine(frames)

    outp = Path(out)
    folder = _Folder(outp)
    field = "--resume" if resume else "--out"
    header = _Folder.header_of(spec)
    _check_folder(outp, field, resume)  # before the lock file is created in it
    with _owned(outp):
        man = folder.header(field)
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
        if man is not None and man != header:
            raise ConfigError(
                "--resume", str(outp), "a folder written by this quadafc version (other columns)"
            )
        folder.cut_torn_line()
        clean_leftovers(outp / "parts")  # parts a killed sweep left half-written
        done = folder.done(header) if man is not None else set()
        todo = [c for c in range(spec.n_chunks) if c not in done]
        done_samples = sum(
            len(range(*_sample_range(spec.samples, spec.chunk_size, c))) for c in done
        )

        def finish(chunk: int, df: pd.DataFrame) -> None:
            folder.add(header, chunk, df)
            bar.update(len(df) // len(spec.schemes))

        bar = _Progress(spec.samples, done_samples, progress)
        try:
            if dask:
                with _dask_client(spec, workers, scheduler) as client:
                    if man is None:
                        folder.create_header(header)
                    _run_dask(client, spec, todo, finish)
            else:
                if man is None:
                    folder.create_header(header)
                for c in todo:
                    finish(c, run_chunk(spec, c))
        finally:
            bar.close()
    return read_sweep(outp)


def _run_dask(client, spec: SweepSpec, todo: Iterable[int], finish) -> None:
    from dask.distributed import as_completed

    # retries: a transient failure (a lost file system, say); a worker's death is rescheduled
    # by Dask itself, and a ConfigError comes back as a value, not retried.
    futures = [client.submit(_run_chunk_task, spec, c, pure=False, retries=3) for c in todo]
    try:
        for fut in as_completed(futures):
            chunk, df, err = fut.result()
            if err is not None:
                raise ConfigError(*err)
            finish(chunk, df)
    finally:
        client.cancel(futures)


def _combine(frames: Iterable[pd.DataFrame]) -> pd.DataFrame:
    frames = list(frames)
    if not frames:
        return pd.DataFrame()
    df = pd.concat(frames, ignore_index=True)
    df["scheme_order"] = df.scheme.map({s: k for k, s in enumerate(dict.fromkeys(df.scheme))})
    df = df.sort_values(["sample", "scheme_order"], kind="stable").drop(columns="scheme_order")
    return df.reset_index(drop=True)


def read_sweep(out: str | Path, *, partial: bool = False) -> pd.DataFrame:
    """Every row of a sweep folder, sorted by sample then scheme.

    Reads only the parts the journal lists, each checked against its SHA-256, the
    manifest's columns and its sample range. A part that fails a check, or an unfinished
    sweep, is refused with a :class:`ConfigError` (``partial=True``: return the finished,
    valid parts only)."""
    outp = Path(out)
    folder = _Folder(outp)
    man = folder.header("sweep folder")
    if man is None:
        raise ConfigError("sweep folder", str(outp), "a folder written by quadafc sweep")
    entries = folder.entries()
    tables, missing = [], []
    for c in range(man["n_chunks"]):
        t = folder.verify(man, c, entries.get(c), None)
        if not isinstance(t, str):
            tables.append(t.to_pandas())
        elif t == "not finished" or partial:
            missing.append(c)
        else:
            raise ConfigError(
                "sweep folder",
                str(outp),
                f"parts that match its manifest ({_part_name(c)}: {t}; "
                "quadafc sweep SPEC --resume DIR recomputes it)",
            )
    if missing and not partial:
        raise ConfigError(
            "sweep folder",
            str(outp),
            f"a finished sweep ({man['n_chunks'] - len(missing)} of {man['n_chunks']} parts "
            "done; quadafc sweep SPEC --resume DIR finishes it)",
        )
    return _combine(tables)
