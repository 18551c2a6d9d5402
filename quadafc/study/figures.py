"""The study's figures, drawn in worker processes while the study goes on.

Each figure is a :class:`FigureJob`: a module-level function that builds it and the small
data it draws (the runs and series it shows, not the whole batch). Drawing a job gives the
figure's files as bytes (:func:`quadafc.plots.render_figure`); the study's own process
writes them with :func:`quadafc.io.atomic_write`, so a worker never leaves a file behind,
whole or half-written.

Workers (:class:`FigurePool`) are forked, and only while the process has no threads of its
own: no Python threads besides the main one and Numba's parallel threads not started (a
fork copies locks other threads may hold, and forking is the one start method that does not
import the caller's ``__main__`` again, which a script without an ``if __name__ ==
"__main__"`` guard cannot survive). ``quadafc study`` makes its pool before the simulation,
so the workers import matplotlib while the batch runs and draw the figures as soon as the
batch is done, while this process computes the tables and writes the time series. Where a
pool cannot be made (not Linux, a process that runs threads,
``QUADAFC_FIGURE_WORKERS=0``), every figure is drawn in process, with the same result:
the same bytes either way (tests/test_study_figures.py).

A figure that fails to draw raises :class:`FigureError` naming it, with the worker's
exception chained; a worker that dies or stops answering is replaced by drawing the
remaining figures in process (with a warning), so the study never hangs on a worker nor
writes a report without its figures.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import sys
import threading
import warnings
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from quadafc.io import atomic_write

if TYPE_CHECKING:
    from quadafc.sim.result import SimulationResult
    from quadafc.study.paper import StudyConfig, StudyResult

__all__ = [
    "WORKERS_ENV",
    "FigureError",
    "FigureJob",
    "FigurePool",
    "StudyFigures",
    "draw",
]

log = logging.getLogger("quadafc")

#: Environment variable: the number of figure worker processes (0: draw in process).
WORKERS_ENV = "QUADAFC_FIGURE_WORKERS"
#: s; a worker that has not delivered a figure this long after it was asked for is given
#: up on (the figure is drawn in process instead). A figure takes about a second.
WORKER_TIMEOUT = 120.0


class FigureError(RuntimeError):
    """A figure could not be drawn (the message names it; the cause is chained)."""


@dataclass(frozen=True)
class FigureJob:
    """One figure: ``build(*args)`` returns it; it is saved in ``formats``."""

    stem: str
    caption: str
    build: Callable[..., Any]
    args: tuple = ()
    formats: tuple[str, ...] = ("png",)


def draw(job: FigureJob) -> dict[str, bytes]:
    """Build ``job``'s figure and return its files' bytes per format (in any process)."""
    from quadafc import plots

    return plots.render_figure(job.build(*job.args), job.formats)


def _worker_init() -> None:
    """In a fresh worker: leave Ctrl-C to the parent (which stops the workers), exit when
    the parent does, and import matplotlib now, while the parent is busy, rather than with
    the first figure."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent = multiprocessing.parent_process()
    if parent is not None:  # a parent killed outright: do not linger waiting for jobs
        threading.Thread(target=_exit_with, args=(parent,), daemon=True).start()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot

    import quadafc.plots  # noqa: F401


def _exit_with(parent: Any) -> None:
    parent.join()
    os._exit(1)


def _no_fork_reason() -> str | None:
    """Why this process should not fork figure workers now, or None when it may."""
    if (
        not sys.platform.startswith("linux")
        or "fork" not in multiprocessing.get_all_start_methods()
    ):
        # macOS has fork, but system libraries (Accelerate, the Objective-C runtime) are not
        # safe in a forked child: Python itself stopped forking there by default
        return "forking is safe only on Linux"
    if threading.active_count() > 1:
        return "the process runs threads"
    par = sys.modules.get("numba.np.ufunc.parallel")
    if par is not None and getattr(par, "_is_initialized", False):
        return "Numba's parallel threads are running"
    return None


def _workers(workers: int | None) -> int:
    if workers is not None:
        return max(0, int(workers))
    env = os.environ.get(WORKERS_ENV, "").strip()
    if env:
        try:
            return max(0, int(env))
        except ValueError:
            log.warning("%s=%r is not a whole number: drawing figures in process", WORKERS_ENV,
                        env)  # fmt: skip
            return 0
    return min(2, os.cpu_count() or 1)


class FigurePool:
    """Worker processes that draw :class:`FigureJob` s; in process when none can be made.

    ``workers``: how many (default ``$QUADAFC_FIGURE_WORKERS``, else 2 or the number of
    cores if fewer; 0 draws in process). :attr:`reason` says why there are none, if so.
    Use as a context manager, or call :meth:`close`.
    """

    def __init__(self, workers: int | None = None) -> None:
        self._pool: ProcessPoolExecutor | None = None
        n = _workers(workers)
        self.reason: str | None = None if n > 0 else "no workers asked for"
        if n > 0:
            self.reason = _no_fork_reason()
        if self.reason is None:
            try:
                self._start(n)
            except (OSError, ValueError, RuntimeError) as e:  # no processes to be had
                self._pool = None
                self.reason = f"workers could not be started ({type(e).__name__}: {e})"
        if self.reason is not None:
            log.debug("drawing figures in process: %s", self.reason)

    def _start(self, n: int) -> None:
        # what is buffered now would be written again by each child when it exits
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (AttributeError, OSError, ValueError):
                pass
        pool = ProcessPoolExecutor(n, mp_context=multiprocessing.get_context("fork"),
                                   initializer=_worker_init)  # fmt: skip
        with warnings.catch_warnings():  # Python >= 3.12 warns of native (BLAS) threads
            warnings.simplefilter("ignore", DeprecationWarning)
            # the first submit forks every worker, before the pool starts its own threads
            pool.submit(int)
        self._pool = pool

    @property
    def parallel(self) -> bool:
        """Whether figures are drawn in worker processes."""
        return self._pool is not None

    def submit(self, job: FigureJob) -> _Pending:
        """Start drawing ``job`` (in process: drawn when its result is asked for)."""
        fut = None
        if self._pool is not None:
            try:
                fut = self._pool.submit(draw, job)
            except (BrokenProcessPool, RuntimeError) as e:
                self._give_up(f"{type(e).__name__}: {e}")
        return _Pending(job, fut)

    def result(self, pending: _Pending) -> dict[str, bytes]:
        """The files of a submitted job; :class:`FigureError` if it failed to draw."""
        if pending.future is None or self._pool is None:
            return draw(pending.job)
        try:
            return pending.future.result(timeout=WORKER_TIMEOUT)
        except BrokenProcessPool as e:
            self._give_up(f"a worker process died ({e})")
        except FutureTimeout:
            self._give_up(f"no figure from the workers in {WORKER_TIMEOUT:g} s")
        except Exception as e:
            job = pending.job
            raise FigureError(f"figure {job.stem} ({job.caption}): drawing failed in a "
                              f"worker process: {type(e).__name__}: {e}") from e  # fmt: skip
        return draw(pending.job)

    def _give_up(self, why: str) -> None:
        log.warning("figure workers stopped (%s): drawing the remaining figures in process", why)
        self.close(cancel=True)

    def close(self, cancel: bool = False) -> None:
        """Stop the workers: after their jobs, or at once with ``cancel``."""
        pool, self._pool = self._pool, None
        if pool is None:
            return
        if cancel:
            procs = list((getattr(pool, "_processes", None) or {}).values())
            pool.shutdown(wait=False, cancel_futures=True)
            for p in procs:
                p.terminate()
            for p in procs:
                p.join(timeout=5)
        else:
            pool.shutdown(wait=True)

    def __enter__(self) -> FigurePool:
        return self

    def __exit__(self, exc_type: Any, *exc: Any) -> None:
        self.close(cancel=exc_type is not None)


@dataclass
class _Pending:
    job: FigureJob
    future: Future | None = field(default=None, repr=False)


class _Runs:
    """What a figure reads of a :class:`~quadafc.sim.result.SimulationResult`: the series
    ``keys`` of runs ``runs`` (``series(b)``), the time grid ``t`` and ``sample_time``;
    a few MB to send to a worker instead of the whole batch."""

    def __init__(self, r: SimulationResult, runs: Sequence[int], keys: Sequence[str]) -> None:
        self.t = r.t
        self.sample_time = r.sample_time
        self._series = {}
        for b in runs:
            s = r.series(b)
            self._series[b] = {k: np.ascontiguousarray(s[k]) for k in ("t", *keys)}

    def series(self, b: int) -> dict[str, np.ndarray]:
        return self._series[b]


def _disturbances(cfg: StudyConfig) -> Any:
    """Paper Fig. 11 (computed where it is drawn: it needs only the configuration)."""
    from quadafc import plots
    from quadafc.signals.disturbances import evaluate

    t = np.arange(0, 10.0005, 1e-3)
    sine = evaluate(cfg.disturbance("sine", ("z",)), t)[:, 2]
    pulse = evaluate(cfg.disturbance("pulse", ("z",)), t)[:, 2]
    return plots.disturbances_figure(t, sine, pulse, cfg.frequency_unit)


#: The study's figures in the report's order.
ORDER = (
    "fig11_disturbances",
    "fig12_responses_sine",
    "fig13_responses_pulse",
    "fig14_characteristics_sine",
    "fig15_characteristics_pulse",
    "fig16_jerk_sine",
    "fig17_jerk_pulse",
    "ilafc_inertia",
)


class StudyFigures:
    """The study's figures (paper Figs. 11-17 and the ILAFC inertia), each submitted to a
    :class:`FigurePool` as soon as its data exist: the figures of the runs by
    :meth:`simulated` (``run_study``'s ``on_simulated``), the rest by :meth:`submit_all`;
    :meth:`write` saves them. ``svg``: an SVG beside each PNG."""

    def __init__(self, config: StudyConfig, svg: bool = False,
                 workers: int | None = None) -> None:  # fmt: skip
        self.config = config
        self.svg = svg
        self.formats = ("png", "svg") if svg else ("png",)
        self.pool = FigurePool(workers)
        self._pending: dict[str, _Pending] = {}

    def _submit(self, stem: str, caption: str, build: Callable[..., Any], *args: Any) -> None:
        if stem not in self._pending:
            job = FigureJob(stem, caption, build, args, self.formats)
            self._pending[stem] = self.pool.submit(job)

    def simulated(self, r: SimulationResult, names: list[str]) -> None:
        """Submit the figures drawn from the runs (the longest first)."""
        from quadafc import plots
        from quadafc.control.afc import nominal_inertia
        from quadafc.control.registry import SCHEMES
        from quadafc.study.paper import CASES, DISTURBANCES

        cfg = self.config
        for num, dist in ((16, "sine"), (17, "pulse")):
            runs = {
                CASES[0]: names.index("pid_none"),
                CASES[1]: names.index(f"jerk_pid_{dist}"),
                CASES[2]: names.index(f"jerk_pid-ilafc_{dist}"),
            }
            self._submit(f"fig{num}_jerk_{dist}", f"Fig. {num}: body jerk, {dist} disturbance on z",
                         plots.jerk_figure, _Runs(r, list(runs.values()), ("accel",)), runs,
                         cfg.jerk_method, f"Body jerk, {dist} disturbance on z")  # fmt: skip
        for num, dist in ((12, "sine"), (13, "pulse")):
            runs = {s: names.index(f"{s}_{dist}") for s in SCHEMES}
            title = f"All schemes, {dist} disturbance on " + ", ".join(cfg.channels)
            self._submit(f"fig{num}_responses_{dist}", f"Fig. {num}: responses, {dist} disturbance",
                         plots.responses_figure,
                         _Runs(r, list(runs.values()), ("reference", "state")), runs,
                         title)  # fmt: skip
        runs = {f"PID-ILAFC, {d} disturbance": names.index(f"pid-ilafc_{d}") for d in DISTURBANCES}
        self._submit("ilafc_inertia", "ILAFC estimated inertia over time", plots.inertia_figure,
                     _Runs(r, list(runs.values()), ("inertia",)), runs,
                     nominal_inertia(r.scenarios[0].vehicle))  # fmt: skip
        # Fig. 11 from the disturbance the jerk runs record (z, the same function at the same
        # times: equal to evaluating it, tests/test_study_figures.py), else evaluated where
        # it is drawn
        t = np.arange(0, 10.0005, 1e-3)
        signals = []
        for dist in DISTURBANCES:
            s = r.series(names.index(f"jerk_pid_{dist}"))
            if "z" in cfg.jerk_channels and np.array_equal(s["t"][: t.size], t):
                signals.append(np.ascontiguousarray(s["disturbance"][: t.size, 2]))
        caption = "Fig. 11: the two disturbances"
        if len(signals) == 2:
            self._submit("fig11_disturbances", caption, plots.disturbances_figure, t, *signals,
                         cfg.frequency_unit)  # fmt: skip
        else:
            self._submit("fig11_disturbances", caption, _disturbances, cfg)

    def submit_all(self, res: StudyResult) -> None:
        """Submit every figure not submitted yet."""
        from quadafc import plots

        self.simulated(res.result, res.names)
        for num, dist in ((14, "sine"), (15, "pulse")):
            self._submit(f"fig{num}_characteristics_{dist}",
                         f"Fig. {num}: characteristics, {dist} disturbance",
                         plots.characteristics_figure, res.characteristics, dist,
                         f"Characteristics, {dist} disturbance")  # fmt: skip

    def write(self, res: StudyResult, out: str | Path) -> list[tuple[str, str]]:
        """Write every figure under ``out``/figures (atomically); return (stem, caption) in
        the report's order."""
        self.submit_all(res)
        written = []
        for stem in ORDER:
            pending = self._pending[stem]
            files = self.pool.result(pending)
            for fmt in self.formats:
                data = files[fmt]
                atomic_write(Path(out) / "figures" / f"{stem}.{fmt}",
                             lambda p, data=data: p.write_bytes(data))  # fmt: skip
            written.append((stem, pending.job.caption))
        return written

    def close(self, cancel: bool = False) -> None:
        """Stop the workers (see :meth:`FigurePool.close`)."""
        self.pool.close(cancel)

    def __enter__(self) -> StudyFigures:
        return self

    def __exit__(self, exc_type: Any, *exc: Any) -> None:
        self.close(cancel=exc_type is not None)
