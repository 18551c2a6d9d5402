"""The study's figures drawn in worker processes: the same files as drawn in process, errors
that name the figure, a dead worker replaced, no pool where forking is unsafe."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import numpy as np
import pytest

from quadafc import plots
from quadafc.signals.disturbances import evaluate
from quadafc.study import StudyConfig, run_study
from quadafc.study.figures import ORDER, FigureJob, FigurePool, StudyFigures, draw

ROOT = Path(__file__).resolve().parents[1]
#: 10.5 s covers Fig. 11's 10 s, so it is drawn from the recorded disturbance
CONFIG = StudyConfig(duration=10.5)


def _python(code: str, *args: str) -> subprocess.CompletedProcess:
    """``python -c code args`` in a fresh interpreter (no threads yet: the pool can fork)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("QUADAFC_FIGURE_WORKERS", None)
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code), *args], env=env,
                          capture_output=True, text=True, timeout=600)  # fmt: skip


@pytest.fixture(scope="module")
def study():
    return run_study(CONFIG)


@pytest.fixture(scope="module")
def in_process(study, tmp_path_factory):
    out = tmp_path_factory.mktemp("in-process")
    figs = StudyFigures(CONFIG, svg=True, workers=0)
    assert not figs.pool.parallel
    written = figs.write(study, out)
    return out, written


def test_workers_draw_the_same_files_as_in_process(in_process, tmp_path):
    out, written = in_process
    assert [stem for stem, _ in written] == list(ORDER)
    proc = _python(
        """
        import sys
        from quadafc.study import StudyConfig, run_study
        from quadafc.study.figures import StudyFigures
        cfg = StudyConfig(duration=10.5)
        with StudyFigures(cfg, svg=True, workers=2) as figs:
            assert figs.pool.parallel, figs.pool.reason
            res = run_study(cfg, on_simulated=figs.simulated)
            figs.write(res, sys.argv[1])
        """,
        str(tmp_path),
    )
    assert proc.returncode == 0, proc.stderr
    for stem in ORDER:
        for fmt in ("png", "svg"):
            a = (out / "figures" / f"{stem}.{fmt}").read_bytes()
            b = (tmp_path / "figures" / f"{stem}.{fmt}").read_bytes()
            assert a == b, f"{stem}.{fmt}"
    assert not list((tmp_path / "figures").glob(".*")), "a temporary file was left"


def test_one_draw_png_is_what_savefig_writes(study, tmp_path):
    figs = StudyFigures(CONFIG, workers=0)
    figs.submit_all(study)
    for stem in ORDER:
        job = figs._pending[stem].job
        saved = plots.save_figure(job.build(*job.args), tmp_path / f"{stem}.png")[0]
        assert draw(job)["png"] == saved.read_bytes(), stem


def test_fig11_from_the_recorded_disturbance_equals_evaluating_it(study, tmp_path):
    t = np.arange(0, 10.0005, 1e-3)
    for dist in ("sine", "pulse"):
        s = study.result.series(study.index(f"jerk_pid_{dist}"))
        want = evaluate(CONFIG.disturbance(dist, ("z",)), t)[:, 2]
        np.testing.assert_array_equal(s["disturbance"][: t.size, 2], want)
    figs = StudyFigures(CONFIG, workers=0)
    figs.simulated(study.result, study.names)
    recorded = figs._pending["fig11_disturbances"].job
    assert recorded.build is plots.disturbances_figure  # not the fallback below
    short = StudyFigures(StudyConfig(duration=6.0), workers=0)  # too short: evaluated instead
    short.simulated(run_study(StudyConfig(duration=6.0)).result, study.names)
    evaluated = short._pending["fig11_disturbances"].job
    assert evaluated.build is not plots.disturbances_figure
    assert draw(recorded) == draw(evaluated)


_FAILING = """
    import multiprocessing, os, sys
    from quadafc import plots
    from quadafc.study.figures import FigureError, FigureJob, FigurePool

    def broken():
        raise ValueError("no such axis")

    def dies_in_worker():
        if multiprocessing.parent_process() is not None:
            os._exit(3)
        return plots.tuning_figure([{"generation": 0, "best": 1.0, "mean": 2.0}], "x")

    with FigurePool(2) as pool:
        assert pool.parallel, pool.reason
        {body}
"""


def test_a_figure_failing_in_a_worker_is_an_error_naming_it():
    proc = _python(
        _FAILING.replace(
            "{body}",
            """
        try:
            pool.result(pool.submit(FigureJob("fig99_broken", "Fig. 99", broken)))
        except FigureError as e:
            assert isinstance(e.__cause__, ValueError), repr(e.__cause__)
            print(e)
        else:
            sys.exit("no error")
        """,
        )
    )
    assert proc.returncode == 0, proc.stderr
    assert "fig99_broken" in proc.stdout and "ValueError: no such axis" in proc.stdout


def test_a_dead_worker_is_replaced_by_drawing_in_process():
    proc = _python(
        _FAILING.replace(
            "{body}",
            """
        files = pool.result(pool.submit(FigureJob("tuning", "tuning", dies_in_worker)))
        assert files["png"].startswith(b"\\x89PNG"), files
        assert not pool.parallel
        print("drawn")
        """,
        )
    )
    assert proc.returncode == 0, proc.stderr
    assert "drawn" in proc.stdout and "figure workers stopped" in proc.stderr


def test_no_workers_are_forked_while_threads_run(tmp_path):
    stop = threading.Event()
    thread = threading.Thread(target=stop.wait)
    thread.start()
    try:
        pool = FigurePool(2)
    finally:
        stop.set()
        thread.join()
    assert not pool.parallel and "threads" in (pool.reason or "")
    with pytest.raises(ValueError, match="no such axis"):  # in process: the error itself

        def broken():
            raise ValueError("no such axis")

        pool.result(pool.submit(FigureJob("x", "x", broken)))


def test_workers_env_zero_draws_in_process(monkeypatch):
    monkeypatch.setenv("QUADAFC_FIGURE_WORKERS", "0")
    pool = FigurePool()
    assert not pool.parallel and pool.reason == "no workers asked for"
