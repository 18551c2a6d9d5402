"""Command-line interface: ``quadafc run``, ``study``, ``sweep``, ``sweep-report``, ``schemes``.

The error contract: bad input -- a flag, a scenario file, a path, an output folder that
cannot be written, a run too large for memory -- prints ONE line on stderr naming the field,
the value and what is allowed, and exits 2; never a traceback, never a line of a file it
read. A run that diverges (the engine's criteria, or any non-finite value in what it
recorded) writes what it computed up to that time -- timeseries.csv holds only finite rows,
metrics.json says where it stopped -- and exits 3. Anything else is a bug: one line naming
the exception, exit 1, and ``QUADAFC_TRACEBACK=1`` shows the traceback.

Output: a command's results (the metrics table, the study's verdicts) go to stdout; progress
lines and notes (the files written, the kernel compile notice, sweep progress) go through
the ``quadafc`` logger to stderr. ``--quiet`` keeps only the results, warnings and errors;
``--verbose`` adds the resolved settings, timings and every file written with its size.
Errors are printed directly, whatever the level.

Results folders: ``run``, ``study``, ``benchmark``, ``analyze-loops`` and ``tune`` write into a
temporary folder and replace ``--out`` as a whole, with a manifest
(:mod:`quadafc.results_folder`); an ``--out`` that the same command did not write, or that
holds anything its manifest does not list, is refused unless ``--force``; ``sweep`` writes
only into a new or empty folder; no command writes inside another command's results.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import logging
import math
import os
import re
import shutil
import sys
import tempfile
import warnings
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from quadafc.vocabulary import DOF

EXIT_OK, EXIT_BUG, EXIT_USAGE, EXIT_DIVERGED = 0, 1, 2, 3

#: Memory a recorded sample costs while ``run`` builds its outputs: the engine's arrays
#: (43 floats), the DataFrame and the Arrow table written as CSV (44 columns each), measured
#: with tracemalloc at 1.7 kB and rounded up.
BYTES_PER_SAMPLE = 2048
#: timeseries.csv bytes per sample (about 600 measured; more for AFC schemes' IN columns).
CSV_BYTES_PER_SAMPLE = 700
#: ``run`` warns (before running) when its recording would take more memory than this,
#: 1 GiB, or than half the memory available when that is less, and names a --save-every N
#: that keeps it under: a long run's memory grows with what it records, its metrics do not
#: (they are computed at every step whatever --save-every).
RECORDING_WARN_BYTES = 1 << 30

_CHANNELS = DOF

log = logging.getLogger("quadafc")


class _StderrHandler(logging.Handler):
    """Writes to the ``sys.stderr`` of the moment (a redirect, pytest's capture), one line
    per record: ``quadafc: message`` (``quadafc: warning: message`` at WARNING and above)."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            tag = "warning: " if record.levelno >= logging.WARNING else ""
            sys.stderr.write(f"quadafc: {tag}{record.getMessage()}\n")
            sys.stderr.flush()
        except Exception:  # pragma: no cover - a closed stream
            self.handleError(record)


@contextlib.contextmanager
def _console(args: argparse.Namespace) -> Iterator[None]:
    """Route the ``quadafc`` logger to stderr at the level ``--quiet`` / ``--verbose`` ask
    for, for the duration of one command; the logger is left as it was found."""
    if getattr(args, "quiet", False):
        level = logging.WARNING
    elif getattr(args, "verbose", False):
        level = logging.DEBUG
    else:
        level = logging.INFO
    handler = _StderrHandler(level)
    saved = log.level, log.propagate
    log.addHandler(handler)
    log.setLevel(level)
    log.propagate = False  # an application's root handlers would print each line twice
    try:
        yield
    finally:
        log.removeHandler(handler)
        log.setLevel(saved[0])
        log.propagate = saved[1]


def _formats(args: argparse.Namespace) -> list[str]:
    """The figure formats asked for: PNG always, SVG and PDF on request."""
    return ["png"] + (["svg"] if args.svg else []) + (["pdf"] if args.pdf else [])


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, no usage dump, exit 2
        self.exit(EXIT_USAGE, f"{self.prog}: error: {_argparse_message(message)}\n")


def _argparse_message(message: str) -> str:
    """argparse's wording in the ConfigError form: ``--flag: got 'v'; allowed: ...``."""
    unknown = re.fullmatch(r"unrecognized arguments: (.*)", message, re.DOTALL)
    if unknown:
        return (f"{unknown.group(1)}: got an unknown argument; allowed: the arguments "
                "'quadafc COMMAND --help' lists")  # fmt: skip
    m = re.fullmatch(r"argument ([^:]+): (.*)", message, re.DOTALL)
    if not m:
        return " ".join(message.split())
    flag, rest = m.group(1).split("/")[-1], m.group(2)
    choice = re.fullmatch(r"invalid choice: (.*) \(choose from (.*)\)", rest, re.DOTALL)
    if choice:
        rest = f"got {choice.group(1)}; allowed: one of {choice.group(2)}"
    kind = re.fullmatch(r"invalid (\w+) value: (.*)", rest, re.DOTALL)
    if kind:
        words = {"int": "an integer", "float": "a number"}.get(kind.group(1), kind.group(1))
        rest = f"got {kind.group(2)}; allowed: {words}"
    if rest == "expected one argument":
        rest = "got nothing; allowed: a value after the flag"
    return " ".join(f"{flag}: {rest}".split())


def _number(name: str, positive: bool = True):
    """An argparse type: a finite float (> 0 when ``positive``); argparse prefixes the flag."""

    def parse(text: str) -> float:
        words = "a finite number" + (" > 0" if positive else "")
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"got {text!r}; allowed: {words}") from None
        if not math.isfinite(v) or (positive and v <= 0):
            raise argparse.ArgumentTypeError(f"got {text!r}; allowed: {words}")
        return v

    return parse


def _integer(minimum: int) -> Callable[[str], int]:
    """An argparse type: an integer >= ``minimum``."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            v = minimum - 1
        if v < minimum:
            raise argparse.ArgumentTypeError(f"got {text!r}; allowed: an integer >= {minimum}")
        return v

    return parse


_count = _integer(1)


def _seed(text: str) -> int:
    """An argparse type: a seed, 0 <= seed < 2**64 (2**64 would wrap to seed 0's noise)."""
    try:
        v = int(text)
    except ValueError:
        v = -1
    if not 0 <= v < 1 << 64:
        raise argparse.ArgumentTypeError(f"got {text!r}; allowed: an integer with 0 <= seed "
                                         "< 2**64")  # fmt: skip
    return v


def _digits(text: str) -> int:
    """An argparse type: significant digits of the CSV's floats, 1 to 17."""
    from quadafc.io import CSV_DIGITS

    try:
        v = int(text)
    except ValueError:
        v = 0
    if v not in CSV_DIGITS:
        raise argparse.ArgumentTypeError(
            f"got {text!r}; allowed: an integer from {CSV_DIGITS[0]} to {CSV_DIGITS[-1]} "
            "(significant digits; 17 keeps every float64 exactly)"
        )
    return v


def _axes(text: str) -> tuple[str, ...]:
    parts = tuple(p.strip() for p in text.split(",") if p.strip())
    bad = [p for p in parts if p not in _CHANNELS]
    if not parts or bad or len(set(parts)) != len(parts):
        raise argparse.ArgumentTypeError(
            f"got {text!r}; allowed: a comma-separated list of distinct channels from "
            + ", ".join(_CHANNELS)
        )
    return parts


def build_parser() -> argparse.ArgumentParser:
    from quadafc import __version__
    from quadafc.io import TIMESERIES_FORMATS

    p = _Parser(
        prog="quadafc",
        description="Simulate a quadrotor under disturbance with PID and AFC-based controllers "
        "(Abdelmaksoud, Mailah & Abdallah, IEEE Access 2020).",
    )
    p.add_argument("--version", action="version", version=f"quadafc {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    talk = argparse.ArgumentParser(add_help=False)
    level = talk.add_mutually_exclusive_group()
    level.add_argument(
        "-q",
        "--quiet",
        action="store_true",
        help="print only results, warnings and errors: no progress or notes",
    )
    level.add_argument(
        "-v",
        "--verbose",
        action="store_true",
        help="also print the resolved settings, timings and every file written",
    )
    trust = argparse.ArgumentParser(add_help=False)
    trust.add_argument(
        "--allow-import",
        type=_names,
        default=(),
        metavar="MODULE,...",
        help="let the files this command reads name import-path schemes (module:Class) of "
        "these modules ('*': any); an import runs the module's code, so files may otherwise "
        "name only built-in and entry-point schemes or modules under their own folder "
        "(also QUADAFC_ALLOW_IMPORT; README, Security)",
    )
    figs = argparse.ArgumentParser(add_help=False)
    figs.add_argument("--svg", action="store_true", help="also write each figure as SVG")
    figs.add_argument("--pdf", action="store_true", help="also write each figure as PDF")

    r = sub.add_parser(
        "run",
        parents=[talk, figs, trust],
        help="simulate one scenario and write timeseries.csv, metrics.json, response.png",
        description="Simulate one scenario. Options given here override the scenario file. "
        "Writes DIR/timeseries.csv (--format parquet: timeseries.parquet), DIR/metrics.json and "
        "DIR/response.png and prints a metrics table (--svg, --pdf: response.svg, "
        "response.pdf too). The files are written "
        "into a temporary folder beside DIR, with DIR/manifest.json (every file's SHA-256) "
        "last, and then replace DIR as a whole: a killed run leaves the old DIR or the new, "
        "never a mix. An existing DIR is replaced only when 'quadafc run' wrote it; anything "
        "else is refused unless --force. Exit status: 0 completed, 2 bad input, 3 the run "
        "diverged.",
    )
    r.add_argument(
        "scenario",
        nargs="?",
        type=Path,
        metavar="SCENARIO.toml",
        help="scenario file (default: the paper's scenario, steps to x = y = z = 1 m)",
    )
    r.add_argument(
        "--scheme",
        metavar="NAME",
        help="control scheme: a name from 'quadafc schemes' or module:Class (default: pid)",
    )
    r.add_argument(
        "--disturbance",
        choices=("none", "sine", "pulse"),
        help="replace the scenario's disturbances with one of the paper's: sine "
        "(amplitude 1, 1 Hz) or pulse (amplitude 1, period 2 s, width 30 %%, delay 1 s)",
    )
    r.add_argument(
        "--axes",
        type=_axes,
        default=None,
        help="channels the --disturbance acts on, comma-separated from "
        "x,y,z,phi,theta,psi (default: z,phi,theta)",
    )
    r.add_argument(
        "--frequency-unit",
        choices=("Hz", "rad/s"),
        default="Hz",
        help="unit of the paper's '1 Hz' sine (default Hz; rad/s is Simulink's field)",
    )
    r.add_argument("--duration", type=_number("--duration"), help="simulated time, s (default 20)")
    r.add_argument("--dt", type=_number("--dt"), help="plant step, s (default 0.001)")
    r.add_argument(
        "--seed",
        type=_seed,
        help="seed of the sensor noise and turbulence (the scenario's seed, default 0)",
    )
    r.add_argument(
        "--control-dt",
        type=_number("--control-dt"),
        help="controller sample time, s, a multiple of --dt (default: --dt)",
    )
    r.add_argument(
        "--engine",
        choices=("compiled", "python", "ivp"),
        default="compiled",
        help="compiled fixed-step RK4 (default), python, or solve_ivp RK45 rtol 1e-3",
    )
    r.add_argument(
        "--out",
        type=Path,
        default=Path("results-run"),
        metavar="DIR",
        help="output folder (default results-run, beside the study's results), replaced as "
        "a whole; if it exists it must be one 'quadafc run' wrote (it has a manifest.json), "
        "or empty, or --force",
    )
    r.add_argument(
        "--force",
        action="store_true",
        help="replace --out even when quadafc run did not write it: everything in it is deleted",
    )
    r.add_argument(
        "--save-every",
        type=_count,
        default=1,
        metavar="N",
        help="record every N-th plant step (default 1); for long runs or small --dt. A "
        "recording over 1 GiB (or half the available memory) draws a warning naming an N; "
        "the metrics are computed at every step whatever N",
    )
    r.add_argument(
        "--format",
        dest="series_format",
        choices=TIMESERIES_FORMATS,
        default="csv",
        help="file of the time series: csv (default, timeseries.csv) or parquet "
        "(timeseries.parquet: every float64 exact, Snappy-compressed, about half the CSV's "
        "size; pandas.read_parquet reads it)",
    )
    r.add_argument(
        "--csv-digits",
        type=_digits,
        default=None,
        metavar="N",
        help="round timeseries.csv's floats to N significant digits (1-17) for a smaller "
        "file; default: each float's shortest exact form, which reads back bit for bit",
    )
    r.add_argument(
        "--metrics-from",
        type=_number("--metrics-from", positive=False),
        metavar="T",
        help="also compute the error and jerk metrics from T s on (metrics.window = [T, end "
        "of the scenario's window or of the run]): the after-transient figures, printed and "
        "in metrics.json under 'window'",
    )
    r.add_argument("--no-plot", action="store_true", help="skip response.png")

    st = sub.add_parser(
        "study",
        parents=[talk],
        help="run the paper's whole comparative study and write tables, figures and a report",
        description="Every scheme under the sinusoidal and the pulsating disturbance, the "
        "body-jerk study (Tables 5, 6) and the paper's claims checked. Writes "
        "DIR/timeseries/*.csv, characteristics.csv, table5.csv, table6.csv, claims.csv, "
        "figures/*.png, report.md, report.html and manifest.json, into a temporary folder "
        "that then replaces DIR as a whole (as 'quadafc run' does; see its --help). With "
        "--realism, the realism study instead: where AFC stops helping under sensor noise, "
        "latency, filters, motor lag, rotor limits, a wrong IN, turbulence and combined "
        "settings (realism.csv, realism_runs.csv, figures/realism_*.png, report.md, "
        "report.html, manifest.json). With --design, the design study; with --fit-paper, "
        "the search for the setting closest to Tables 5 and 6.",
    )
    st.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="DIR",
        help="output folder (default results, with --realism results-realism), replaced as a "
        "whole; if it exists it must be one the same 'quadafc study' (or 'quadafc study "
        "--realism') wrote (manifest.json) holding no other results, or empty, or --force",
    )
    st.add_argument(
        "--force",
        action="store_true",
        help="replace --out even when quadafc study did not write it: everything in it is deleted",
    )
    st.add_argument("--svg", action="store_true", help="also write every figure as SVG")
    st.add_argument(
        "--csv-digits",
        type=_digits,
        default=None,
        metavar="N",
        help="round the time series' floats (timeseries/*.csv) to N significant digits "
        "(1-17) for smaller files; default: each float's shortest exact form. The tables, "
        "the figures and the report are computed from the full-precision runs either way",
    )
    st.add_argument(
        "--sensitivity",
        action="store_true",
        help="repeat the claims over the unstated choices and write sensitivity.csv",
    )
    st.add_argument(
        "--frequency-unit",
        choices=("Hz", "rad/s"),
        default=None,
        help="unit of the paper's '1 Hz' sine (default Hz)",
    )
    st.add_argument(
        "--reference",
        choices=("step", "min_jerk"),
        default=None,
        help="raw set-point steps (the paper, default) or a 5 s minimum-jerk move",
    )
    st.add_argument(
        "--realism",
        action="store_true",
        help="run the realism study instead: every scheme under sensor noise, latency and "
        "filters, motor lag, rotor limits, a wrong IN, turbulence and combined settings, one "
        "at a time from the paper's ideal (quadafc/study/realism.py); writes realism.csv, "
        "realism_runs.csv, figures/realism_*.png, report.md and report.html",
    )
    st.add_argument(
        "--design",
        action="store_true",
        help="run the design study instead: every scheme's z-loop design tuned for z error "
        "and z jerk (NSGA-II) under the ideal and typical realistic settings, then "
        "evaluated on held-out cases (quadafc/study/design.py); writes design*.csv, "
        "tunings/, figures/design_*.png, report.md and report.html",
    )
    st.add_argument(
        "--fit-paper",
        action="store_true",
        help="search the settings the paper leaves open (reference shaping, set-points, the "
        "PID's derivative and sample time, the disturbance's reading, ILAFC's learning, the "
        "jerk estimator) for the one that reproduces Tables 5 and 6 and the stated "
        "improvements (quadafc/study/paper_fit.py); writes numbers.csv, settings.csv, "
        "subsets.csv, profiles.csv, complexity.csv, candidates.csv, setting.toml, "
        "figures/fit_*.png, report.md and report.html",
    )
    st.add_argument(
        "--flight-code",
        action="store_true",
        help="export every scheme as C (double and float), run each in the loop beside its "
        "Numba step under the paper's disturbances and the typical realistic setting, time "
        "the steps and size them for a Cortex-M4F (quadafc/study/flight_code.py); writes "
        "precision.csv, timing.csv, mcu.csv, libraries/, figures/flight_code.png, report.md "
        "and report.html",
    )
    st.add_argument(
        "--setting",
        type=Path,
        default=None,
        metavar="FILE",
        help="run the paper's study under a study setting file (a [study] table, e.g. the "
        "setting.toml that --fit-paper writes) instead of quadafc's defaults",
    )
    st.add_argument(
        "--seed",
        type=_seed,
        default=None,
        metavar="N",
        help="with --fit-paper: the search's seed (default 0); the same seed gives the same fit",
    )
    st.add_argument(
        "--quick",
        action="store_true",
        help="with --realism: 2 s runs, one seed, two levels per factor; with --design: PID "
        "and PID-AFC, one setting, a tiny search; with --fit-paper: a tiny search (smoke "
        "tests, not for conclusions)",
    )
    st.add_argument(
        "--seeds",
        type=_count,
        default=None,
        metavar="N",
        help="with --realism: seeds per stochastic setting (default 5; 1 with --quick); "
        "with --design: drawn conditions per training case (default 4)",
    )

    sw = sub.add_parser(
        "sweep",
        parents=[talk, trust],
        help="Monte Carlo sweep over perturbed scenarios (docs/sweeps.md)",
        description="Run every sample of SPEC.toml under every scheme, streaming one Parquet "
        "part per chunk to DIR/parts with DIR/manifest.json. In process by default; "
        "--workers N starts a Dask LocalCluster, --scheduler joins an existing cluster. "
        "The same spec gives the same table whichever way it runs.",
    )
    sw.add_argument("spec", type=Path, metavar="SPEC.toml")
    sw.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="DIR",
        help="output folder (default results-sweep-NAME), new or empty",
    )
    sw.add_argument(
        "--resume",
        type=Path,
        default=None,
        metavar="DIR",
        help="finish an interrupted sweep in DIR (same spec only)",
    )
    sw.add_argument("--workers", type=_count, default=None, help="Dask LocalCluster of N processes")
    sw.add_argument(
        "--scheduler",
        default=None,
        metavar="tcp://HOST:PORT",
        help="address of a running Dask scheduler",
    )
    sr = sub.add_parser(
        "sweep-report",
        parents=[talk, figs],
        help="summary statistics and figures of a sweep folder",
        description="Write DIR/summary.csv, DIR/summary.md and DIR/figures/ (PNG; --svg and "
        "--pdf add those formats).",
    )
    sr.add_argument("dir", type=Path, metavar="DIR")
    sr.add_argument("--csv-digits", type=_digits, default=None, metavar="N",
                    help="round summary.csv's floats to N significant digits (1-17); default: "
                    "each float's shortest exact form")  # fmt: skip

    bm = sub.add_parser(
        "benchmark",
        parents=[talk],
        help="every scheme on the seeded disturbance-rejection benchmark suite",
        description="Run every scheme on every scenario of a benchmark suite "
        "(quadafc/benchmarks/) in one batch, and write leaderboard.csv/.md, runs.csv, "
        "ranks.csv, figures/ (heat map, a response per scenario), report.md and report.html.",
    )
    bm.add_argument(
        "--schemes",
        type=_names,
        default=None,
        metavar="A,B,...",
        help="schemes, comma-separated: registered names, entry points or import paths "
        "(default: every registered scheme and entry point, quadafc schemes)",
    )
    bm.add_argument("--suite", default="default", metavar="NAME",
                    help="suite: default (9 scenarios, 20 s) or quick (3, 6 s)")  # fmt: skip
    bm.add_argument(
        "--out",
        type=Path,
        default=Path("results-benchmark"),
        metavar="DIR",
        help="output folder (default results-benchmark), replaced as a whole; if it exists it "
        "must be one 'quadafc benchmark' wrote, or empty, or --force",
    )
    bm.add_argument("--force", action="store_true",
                    help="replace --out even when quadafc benchmark did not write it")  # fmt: skip
    bm.add_argument("--svg", action="store_true", help="also write every figure as SVG")

    tn = sub.add_parser(
        "tune",
        parents=[talk, trust],
        help="tune scenario parameters on the batch engine (DE, CMA-ES, NSGA-II/III)",
        description="Tune the parameters of a tuning spec (quadafc/sweeps/tune_spec.py, "
        "docs/tuning.md) for one objective or a Pareto front over an ensemble of cases: one "
        "batch per generation; writes best.toml, history.csv, convergence.png, result.json, "
        "population.npz (for --resume), and pareto.csv, front.png, holdout.csv when the "
        "spec asks, into --out. Progress (generation, front, runs/s, ETA) on stderr; -q "
        "silences it.",
    )
    tn.add_argument("spec", type=Path, metavar="SPEC.toml")
    tn.add_argument("--out", type=Path, default=None, metavar="DIR",
                    help="output folder (default results-tune-NAME), replaced as a whole "
                    "after every generation, with a manifest.json; it must be new or empty, "
                    "or --resume, or --force")  # fmt: skip
    tn.add_argument("--resume", action="store_true",
                    help="continue the tuning in DIR (same spec only; a raised "
                    "optimizer.maxiter runs more generations), or finish one killed after "
                    "its last generation")  # fmt: skip
    tn.add_argument("--force", action="store_true",
                    help="start afresh in DIR: an earlier tuning, or anything else, is "
                    "replaced (deleted) at the first generation")  # fmt: skip

    sub.add_parser("schemes", parents=[talk], help="list the control schemes",
                   description="List the schemes.")  # fmt: skip

    al = sub.add_parser(
        "analyze-loops",
        parents=[talk, trust],
        help="margins, bandwidths and poles of the cascade linearised about hover",
        description="Linearise the scenario's cascaded PID about hover (python-control, the "
        "[analysis] extra) and write DIR/loops.csv, DIR/loops.md, DIR/poles.csv and Bode and "
        "Nyquist figures DIR/loop_<loop>.png, DIR/poles.png, for both pid.derivative forms "
        "(docs/linear.md).",
    )
    al.add_argument("scenario", nargs="?", type=Path, metavar="SCENARIO.toml",
                    help="scenario file (default: the paper's scenario)")  # fmt: skip
    al.add_argument("--out", type=Path, default=Path("results-loops"), metavar="DIR",
                    help="output folder (default results-loops), replaced as a whole, with "
                    "a manifest.json; if it exists it must be one 'quadafc analyze-loops' "
                    "wrote, or empty, or --force")  # fmt: skip
    al.add_argument("--force", action="store_true",
                    help="replace --out even when analyze-loops did not write it")  # fmt: skip
    # -- export: --mat on run, study and sweep-report; the animate command (docs/export.md)
    mat_help = {
        r: "also write DIR/run.mat: the run as a MATLAB struct (docs/export.md)",
        st: "also write DIR/study.mat: one MATLAB struct per case and the tables",
        sr: "also write DIR/summary.mat: the summary and the runs as MATLAB structs",
    }
    for cmd, text in mat_help.items():
        cmd.add_argument("--mat", action="store_true", help=text)
    an = sub.add_parser(
        "animate",
        parents=[talk],
        help="a 3-D animation (MP4 with ffmpeg, else GIF) of a run or of a study's cases",
        description="Animate the vehicle (arms at its attitude, rotor discs, the thrust "
        "vector), its trail and the reference from DIR/timeseries.csv of a 'quadafc run' "
        "folder, or side by side from DIR/timeseries/CASE.csv of a 'quadafc study' folder "
        "(--cases). MP4 through ffmpeg when it is installed, else GIF through Pillow; "
        "written to a temporary file and renamed into place (docs/export.md).",
    )
    an.add_argument("dir", type=Path, metavar="DIR", help="a run or a study results folder")
    an.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="FILE",
        help="the animation, .mp4 or .gif (default DIR-animation.mp4 beside DIR, .gif "
        "without ffmpeg; not inside DIR, whose manifest lists what the command wrote)",
    )
    an.add_argument("--fps", type=_number("--fps"), default=25.0,
                    help="frames per second of video (default 25)")  # fmt: skip
    pace = an.add_mutually_exclusive_group()
    pace.add_argument("--speed", type=_number("--speed"), default=1.0,
                      help="simulated seconds per second of video (default 1)")  # fmt: skip
    pace.add_argument("--every", type=_count, default=None, metavar="K",
                      help="one frame every K recorded samples (in place of --speed)")  # fmt: skip
    an.add_argument("--cases", type=_names, default=None, metavar="A,B,...",
                    help="study folder: the cases to show, one subplot each (default "
                    "pid_sine,pid-afc_sine; '-' and '_' alike)")  # fmt: skip
    an.add_argument("--overlay", action="store_true",
                    help="all cases in one 3-D axes instead of one subplot each")  # fmt: skip
    an.add_argument("--frame", type=_number("--frame", positive=False), default=None,
                    metavar="T",
                    help="write only the frame at T s, as a PNG (--out FILE.png)")  # fmt: skip
    ec = sub.add_parser(
        "export-c",
        parents=[talk, trust],
        help="the controller as a self-contained C99 library (flight code)",
        description="Write SCHEME's step as C99 into DIR: NAME.h, NAME.c (the scenario's "
        'parameters baked in), NAME_sil.c (for scheme "c"), a Crazyflie out-of-tree '
        "wrapper, README.md and export.json, generated from the controller's own Python "
        'source. Run it in the loop with scheme = "c" and [controller] library = "DIR" '
        "(docs/flight-code.md).",
    )
    ec.add_argument("scheme", metavar="SCHEME", help="a scheme (quadafc schemes lists them)")
    ec.add_argument("scenario", nargs="?", type=Path, metavar="SCENARIO.toml",
                    help="scenario whose vehicle and gains the parameters come from (default: "
                    "the paper's)")  # fmt: skip
    ec.add_argument("--out", type=Path, default=None, metavar="DIR",
                    help="output folder (default export-NAME), replaced as a whole, with a "
                    "manifest.json; if it exists it must be one 'quadafc export-c' wrote, or "
                    "empty, or --force")  # fmt: skip
    ec.add_argument(
        "--float32",
        action="store_true",
        help="single precision: float arithmetic, literals and math functions",
    )
    ec.add_argument("--name", default=None,
                    help="the C prefix (default: the scheme's name, - as _)")  # fmt: skip
    ec.add_argument("--force", action="store_true",
                    help="replace --out even when export-c did not write it")  # fmt: skip
    return p


def _names(text: str) -> tuple[str, ...]:
    """An argparse type: comma-separated names, at least one."""
    parts = tuple(p.strip() for p in text.split(",") if p.strip())
    if not parts:
        raise argparse.ArgumentTypeError(f"got {text!r}; allowed: names separated by commas")
    return parts


def _scenario(args: argparse.Namespace):
    from quadafc.scenario import Scenario, paper_disturbance

    if args.scheme is not None:  # named as the flag, before the scenario is rebuilt with it
        from quadafc.control.registry import get_scheme

        get_scheme(args.scheme, "--scheme")
    scn = Scenario.from_toml(args.scenario) if args.scenario else Scenario(name="default")
    changes = {}
    for key in ("scheme", "duration", "dt", "seed"):
        v = getattr(args, key, None)
        if v is not None:
            changes[key] = v
    if args.control_dt is not None:
        changes["control_dt"] = args.control_dt
    if getattr(args, "metrics_from", None) is not None:
        import dataclasses

        from quadafc.errors import ConfigError

        if args.metrics_from < 0:
            raise ConfigError("--metrics-from", args.metrics_from, "a time >= 0 in s")
        end = scn.metrics.window[1] if scn.metrics.window is not None else math.inf
        if not args.metrics_from < end:
            raise ConfigError("--metrics-from", args.metrics_from,
                              f"a time before the window's end ({end:g} s)")  # fmt: skip
        window = (args.metrics_from, end)
        changes["metrics"] = dataclasses.replace(scn.metrics, window=window)
    if args.disturbance is not None:
        axes = args.axes or ("z", "phi", "theta")
        changes["disturbances"] = paper_disturbance(args.disturbance, axes, args.frequency_unit)
        if not args.scenario:
            changes["name"] = f"default-{args.disturbance}"
    elif args.axes is not None:
        from quadafc.errors import ConfigError

        raise ConfigError("--axes", ",".join(args.axes), "only together with --disturbance")
    return scn.replace(**changes) if changes else scn


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def metrics_table(metrics: dict) -> str:
    """A plain-text table of per-axis metrics: a header of names, a header of units (those
    of a position axis; an angle's rows read rad in place of m, as the last line says)."""
    from quadafc.analysis.metrics import METRIC_NAMES, metric_unit

    axes = metrics["axes"]
    lines = _table(axes, METRIC_NAMES, metric_unit)
    window = metrics.get("window")
    if window is not None and window["axes"] is not None:
        from quadafc.analysis.metrics import WINDOW_METRICS

        lines.append(f"from {window['start']:g} s to {window['end']:g} s (metrics window):")
        lines += _table(window["axes"], WINDOW_METRICS, metric_unit)
    angles = [a for a in axes if a in ("phi", "theta", "psi")]
    if angles:
        lines.append(f"({', '.join(angles)}: rad in place of m; '-' never reached)")
    return "\n".join(lines)


def _table(axes: dict, names, unit) -> list[str]:
    head = ["axis", *names]
    units = ["", *(f"[{unit(k)}]" for k in names)]
    rows = [[a] + [_fmt(axes[a].get(k)) for k in names] for a in axes]
    table = [head, units, *rows]
    widths = [max(len(r[i]) for r in table) for i in range(len(head))]
    return ["  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) for r in table]


def _size(n: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if n < 1000 or unit == "PB":
            return f"{n:.3g} {unit}"
        n /= 1000
    return f"{n:.3g} PB"  # pragma: no cover


def available_memory() -> int | None:
    """Bytes this process can still allocate, as far as Linux says (MemAvailable, bounded by
    a cgroup v2 ``memory.max``); None where neither is known."""
    known = []
    with contextlib.suppress(OSError, ValueError):
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                known.append(int(line.split()[1]) * 1024)
    with contextlib.suppress(OSError, ValueError):
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        if limit != "max":
            used = int(Path("/sys/fs/cgroup/memory.current").read_text())
            known.append(int(limit) - used)
    if not known:
        with contextlib.suppress(OSError, ValueError, AttributeError):
            known.append(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    return min(known) if known else None


def _check_recording(scn, args: argparse.Namespace) -> None:
    """Refuse, before running, a recording that cannot fit in memory (``--dt 1e-9`` asks
    for 2e10 samples), naming the number and the remedy."""
    from quadafc.errors import ConfigError
    from quadafc.sim.engine import records_full_rate

    # The metrics need every step in memory where the loop cannot accumulate them.
    full = records_full_rate(scn, args.engine)
    samples = scn.n_steps // (1 if full else args.save_every) + 1
    need = samples * BYTES_PER_SAMPLE
    have = available_memory()
    if have is None or need <= have:
        _warn_recording(scn, args, full, samples, need, have)
        return
    need_every = math.ceil(scn.n_steps / max(have // BYTES_PER_SAMPLE - 1, 1))
    field, value = ("--dt", args.dt) if args.dt else ("--duration", args.duration)
    if value is None:
        field, value = "duration", scn.duration
    n = str(samples) if samples < 1e9 else f"{samples:.3g}"
    allowed = (
        f"a run whose recording fits in memory: {scn.duration:g} s / {scn.dt:g} s gives "
        f"{n} samples x {BYTES_PER_SAMPLE} B = {_size(need)} needed, "
        f"{_size(have)} available; "
        + (
            f"record every N-th step with --save-every N (N >= {need_every}), or "
            if not full
            else "the metric settings or --engine need every step recorded (docs/metrics.md); "
        )
        + "use a larger dt or a shorter duration"
    )
    raise ConfigError(field, value, allowed)


def _warn_recording(scn, args: argparse.Namespace, full: bool, samples: int, need: int,
                    have: int | None) -> None:  # fmt: skip
    """Warn, before running, when the recording needs more than :data:`RECORDING_WARN_BYTES`
    (or half of ``have``, the available memory), with a --save-every N that fits."""
    half = None if have is None else have // 2
    bound = RECORDING_WARN_BYTES if half is None else min(RECORDING_WARN_BYTES, half)
    if need <= bound:
        return
    head = (f"this run records {samples} samples x {BYTES_PER_SAMPLE} B = {_size(need)} of "
            f"memory, over the warning bound of {_size(bound)} (1 GiB or half the available "
            "memory, whichever is less)")  # fmt: skip
    if full:
        log.warning("%s; the metric settings or --engine %s need every step recorded "
                    "(docs/metrics.md), so only a larger --dt or a shorter --duration makes "
                    "it smaller", head, args.engine)  # fmt: skip
        return
    every = math.ceil(scn.n_steps / max(bound // BYTES_PER_SAMPLE - 1, 1))
    fewer = scn.n_steps // every + 1
    log.warning("%s; --save-every %d records %d samples (%s), and the metrics do not change "
                "(they are computed at every step)", head, every, fewer,
                _size(fewer * BYTES_PER_SAMPLE))  # fmt: skip


def check_output_folder(out: Path, flag: str = "--out", need_bytes: int = 0) -> None:
    """Refuse an output folder that cannot be written, before any work: a file, a path under
    a file, a read-only folder, or too little free space for ``need_bytes``. Nothing is
    created."""
    from quadafc.errors import ConfigError

    probe = out
    try:
        while not probe.exists() and probe.parent != probe:
            probe = probe.parent  # the nearest folder that exists; the rest is created later
    except OSError as e:  # a name too long, a loop of symbolic links
        raise ConfigError(flag, str(out), f"a usable folder path ({e.strerror})") from None
    if probe == out and not out.is_dir():
        raise ConfigError(flag, str(out), "a folder (this is a file)")
    if not probe.is_dir():
        raise ConfigError(flag, str(out), f"a folder path ({probe} is a file)")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ConfigError(flag, str(out), f"a writable folder ({probe} is read-only)")
    if need_bytes:
        with contextlib.suppress(OSError):
            free = shutil.disk_usage(probe).free
            if free < need_bytes:
                raise ConfigError(flag, str(out), f"a folder with room for the results "
                                  f"({_size(need_bytes)} needed, {_size(free)} free)")  # fmt: skip


@contextlib.contextmanager
def _writing(flag: str, out: Path) -> Iterator[None]:
    """Turn a failed write (full disk, permissions changed mid-run) into a ConfigError."""
    from quadafc.errors import ConfigError

    try:
        yield
    except OSError as e:
        what = os.strerror(e.errno) if e.errno else str(e)
        raise ConfigError(flag, str(out), f"a writable folder with free space ({what})") from None


def _finite_prefix(cols: dict) -> tuple[dict, float | None]:
    """The rows of the columns ``cols`` before the first one holding a non-finite value,
    and that row's time (None when every value is finite)."""
    import numpy as np

    ok = np.isfinite(np.column_stack(list(cols.values()))).all(axis=1)
    if ok.all():
        return cols, None
    first = int(np.argmin(ok))
    return {k: v[:first] for k, v in cols.items()}, float(cols["t"][first])


class _FigureWorker:
    """``quadafc run``'s response figure, drawn in a second Python process.

    Started before the simulation, the worker imports matplotlib (about 0.35 s) while this
    process loads the kernels and simulates; it then draws and saves the figure (about
    0.6 s) while this process writes the time series and metrics.json. The figure is the
    same file as one drawn here (the same code, :func:`quadafc.plots.serve_response_figure`).
    Whatever goes wrong in the worker (it cannot start, crashes, prints a traceback), the
    figure is drawn here instead, as without a worker.
    """

    #: What the worker runs (``python -c``).
    CODE = "from quadafc.plots import serve_response_figure as s; s()"

    def __init__(self) -> None:
        import subprocess

        # This quadafc, however it was found (a checkout on sys.path, an install): its folder
        # first on the worker's path unless it is there already (site-packages).
        root = str(Path(__file__).resolve().parents[1])
        code = f"import sys\nif {root!r} not in sys.path: sys.path.insert(0, {root!r})\n"
        self.err = tempfile.TemporaryFile()  # a file, not a pipe: it never blocks the worker
        self.proc = subprocess.Popen([sys.executable, "-c", code + self.CODE],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=self.err)  # fmt: skip
        self.sent = False

    def send(self, result, b: int, stem: Path, formats: list[str]) -> None:
        """Hand run ``b`` to the worker to draw into ``stem`` + each format's suffix."""
        import pickle

        from quadafc.plots import ResponseRun

        try:
            pickle.dump((ResponseRun(result, b), stem, formats), self.proc.stdin, protocol=5)
            self.proc.stdin.close()
            self.sent = True
        except Exception as e:  # a worker that died: the caller draws the figure itself
            log.debug("figure worker: %s; drawing here", type(e).__name__)

    def result(self) -> list[Path] | None:
        """The files the worker wrote, or None when it did not (draw them here)."""
        if not self.sent:
            return None
        out = self.proc.stdout.read()  # the worker's few lines: its files, at its end
        self.proc.wait()
        self.err.seek(0)
        text = self.err.read().decode(errors="replace").strip()
        if self.proc.returncode != 0 or not out.strip():
            last = text.splitlines()[-1] if text else f"exit status {self.proc.returncode}"
            log.debug("figure worker failed (%s); drawing here", last)
            return None
        if text:  # its warnings (matplotlib's), as this process would have shown them
            for line in text.splitlines():
                log.warning("%s", line)
        log.debug("drew the figure in a worker process")
        return [Path(line) for line in out.decode().splitlines()]

    def close(self) -> None:
        if self.proc.poll() is None:  # not needed any more (an error, an interrupt)
            self.proc.kill()
        self.proc.wait()
        for f in (self.proc.stdin, self.proc.stdout, self.err):
            if f is not None:
                with contextlib.suppress(OSError):
                    f.close()


def _spare_core() -> bool:
    """Whether a second process would run beside this one: more usable cores than the
    runnable processes (the 1-minute load average) fill. On a busy machine a worker only
    adds its own start-up (measured: a warm 1 s run 2.2 s drawn here, 2.6 s with a worker
    at load 4 on 2 cores)."""
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):  # not on this platform: trust the core count
        load = 0.0
    return cores >= 2 and load <= cores - 1


@contextlib.contextmanager
def _figure_worker(args: argparse.Namespace) -> Iterator[_FigureWorker | None]:
    """A :class:`_FigureWorker` when one saves time: a figure is wanted and matplotlib is
    not loaded in this process yet (a program calling ``main`` repeatedly draws faster
    here) and a core is free (:func:`_spare_core`); ``QUADAFC_FIGURE_WORKER=1`` always,
    ``=0`` never. Never under the test hook
    (``QUADAFC_TEST_HOOK_FD``), whose checkpoints must all come from this process."""
    setting = os.environ.get("QUADAFC_FIGURE_WORKER", "")
    wanted = (not args.no_plot and "matplotlib.pyplot" not in sys.modules and setting != "0"
              and not os.environ.get("QUADAFC_TEST_HOOK_FD")
              and (setting == "1" or _spare_core()))  # fmt: skip
    worker = None
    if wanted:
        try:
            worker = _FigureWorker()
        except OSError as e:  # no process to spare: draw here
            log.debug("figure worker not started (%s)", e)
    try:
        yield worker
    finally:
        if worker is not None:
            worker.close()


def cmd_run(args: argparse.Namespace) -> int:
    from quadafc.errors import ConfigError
    from quadafc.results_folder import check_replaceable

    if args.csv_digits is not None and args.series_format != "csv":
        raise ConfigError("--csv-digits", args.csv_digits, "only with --format csv (Parquet "
                          "keeps every float64 exactly)")  # fmt: skip
    scn = _scenario(args)
    out: Path = args.out
    _check_recording(scn, args)
    samples = scn.n_steps // args.save_every + 1
    check_output_folder(out, "--out", samples * CSV_BYTES_PER_SAMPLE)
    check_replaceable(out, "run", force=args.force)  # before the work, as well as after it
    log.debug("%s: scheme %s, duration %g s, dt %g s, control dt %g s, %d steps, recording "
              "every %d (%d samples), engine %s", scn.name, scn.scheme, scn.duration, scn.dt,
              scn.control_sample_time, scn.n_steps, args.save_every, samples,
              args.engine)  # fmt: skip
    for d in scn.disturbances:
        log.debug("disturbance %s: %s", d.kind, ", ".join(f"{k} = {v}" for k, v in vars(d).items()))
    with _figure_worker(args) as worker:
        return _simulate_and_write(args, scn, worker)


def _simulate_and_write(args: argparse.Namespace, scn, worker: _FigureWorker | None) -> int:
    """The rest of ``quadafc run``, once its input is checked: simulate, write, print."""
    import time

    from quadafc import __version__
    from quadafc.io import json_safe, write_csv, write_json, write_parquet
    from quadafc.results_folder import replacing
    from quadafc.sim.engine import simulate

    out: Path = args.out
    t0 = time.perf_counter()
    result = simulate(scn, engine=args.engine, save_every=args.save_every)
    log.debug("simulated %d steps in %.2f s", scn.n_steps, time.perf_counter() - t0)
    metrics = result.metrics(0)
    df, bad_t = _finite_prefix(result.columns(0))  # (no pandas: ~0.2 s of a short run)
    divergence = str(result.divergences[0]) if result.divergences[0] is not None else None
    if bad_t is not None and divergence is None:
        # The engine checks the state; a non-finite input or acceleration it recorded is a
        # divergence too (a CSV of inf is not a result).
        divergence = f"diverged at t = {bad_t:.4f} s: a recorded value is not finite"
        metrics.update(outcome="diverged", divergence={"time": bad_t}, axes=None)
    if bad_t is not None:
        metrics["divergence"]["recorded_until"] = float(df["t"][-1]) if len(df["t"]) else None
    metrics["settings"] = {
        "dt": scn.dt,
        "control_dt": scn.control_sample_time,
        "duration": scn.duration,
        "save_every": args.save_every,
        "engine": args.engine,
        "timeseries": {"format": args.series_format, "csv_digits": args.csv_digits},
        "jerk_method": scn.metrics.jerk_method,
        "disturbances": [
            {"kind": d.kind, **{k: v for k, v in vars(d).items()}} for d in scn.disturbances
        ],
    }
    # Provenance: every setting the run used, as a table Scenario.from_dict reads back.
    metrics["quadafc_version"] = __version__
    metrics["scenario"] = scn.to_dict()
    with _writing("--out", out), replacing(out, "run", args.argv, force=args.force) as tmp:
        if worker is not None:  # it draws while this process writes the time series
            worker.send(result, 0, tmp / "response", _formats(args))
        if args.series_format == "parquet":
            series = write_parquet(tmp / "timeseries.parquet", df)
        else:
            series = write_csv(tmp / "timeseries.csv", df, digits=args.csv_digits)
        written = [series, write_json(tmp / "metrics.json", json_safe(metrics))]
        if args.mat:
            written.append(_write_run_mat(tmp / "run.mat", df, metrics))
        if not args.no_plot:
            figures = worker.result() if worker is not None else None
            if figures is None:  # no worker, or it failed: draw here
                from quadafc.plots import response_figure, save_figure

                figures = save_figure(response_figure(result, 0), tmp / "response",
                                      _formats(args))  # fmt: skip
            written += figures
        written = [out / p.relative_to(tmp) for p in written]
    if scn.actuators.enabled:
        sat = metrics["saturated_rotor_samples"]
        limits = (f"control samples at a rotor speed limit: {sum(sat)} (rotors 1-4: "
                  f"{', '.join(str(v) for v in sat)})")  # fmt: skip
    else:
        limits = (f"clipped rotor samples: {metrics['clipped_rotor_samples']} (omega^2 < 0 "
                  "set to 0)")  # fmt: skip
    print(f"{scn.name}: scheme {scn.scheme}, {scn.duration:g} s at dt = {scn.dt:g} s "
          f"({args.engine}); outcome: {metrics['outcome']}; {limits}")  # fmt: skip
    if metrics["axes"] is not None:
        print(metrics_table(metrics))
    if divergence is not None:  # the one line on stderr says where the partial results are
        print(
            f"quadafc: {scn.name}: {divergence}; what was computed until then is in {out}",
            file=sys.stderr,
        )
    else:
        log.info("wrote %s", ", ".join(str(p) for p in written))
    for path in written:
        log.debug("  %s: %s", path.name, _size(path.stat().st_size))
    return EXIT_OK if divergence is None else EXIT_DIVERGED


def cmd_study(args: argparse.Namespace) -> int:
    import time

    from quadafc.errors import ConfigError
    from quadafc.results_folder import check_replaceable, replacing
    from quadafc.study.figures import StudyFigures
    from quadafc.study.paper import (
        StudyConfig,
        load_setting,
        paper_fit_setting,
        run_sensitivity,
        run_study,
    )
    from quadafc.study.report import write_study

    if args.realism and args.mat:
        raise ConfigError("--mat", True, "no value with --realism (the realism study has no "
                          ".mat export yet; its CSVs load with readtable)")  # fmt: skip
    studies = [f for f, v in (("--realism", args.realism), ("--design", args.design),
                               ("--fit-paper", args.fit_paper),
                               ("--flight-code", args.flight_code)) if v]  # fmt: skip
    if len(studies) > 1:
        raise ConfigError(studies[1], True, f"not with {studies[0]} (one study per folder)")
    if args.seed is not None and not args.fit_paper:
        raise ConfigError("--seed", args.seed, "only with --fit-paper")
    if args.setting is not None and studies:
        raise ConfigError("--setting", str(args.setting), f"not with {studies[0]} (a "
                          "setting is for the paper's study)")  # fmt: skip
    if args.fit_paper and args.mat:
        raise ConfigError("--mat", True, "no value with --fit-paper (its CSVs load with "
                          "readtable)")  # fmt: skip
    if args.design and args.mat:
        raise ConfigError("--mat", True, "no value with --design (its CSVs load with "
                          "readtable)")  # fmt: skip
    if args.realism:
        return cmd_study_realism(args)
    if args.design:
        return cmd_study_design(args)
    if args.fit_paper:
        return cmd_study_fit(args)
    if args.flight_code:
        return cmd_study_flight_code(args)
    for flag, value in (("--quick", args.quick), ("--seeds", args.seeds)):
        if value:
            raise ConfigError(flag, value, "no value without --realism, --design or "
                              "--fit-paper (the paper's study runs each case once)")  # fmt: skip
    args.out = args.out or Path("results")
    t0 = time.perf_counter()

    def say(msg: str) -> None:
        log.info("[%6.1f s] %s", time.perf_counter() - t0, msg)

    check_output_folder(args.out)
    check_replaceable(args.out, "study", force=args.force)  # before the work, as well as after it
    if args.setting is not None:
        for flag, value in (("--frequency-unit", args.frequency_unit),
                            ("--reference", args.reference)):  # fmt: skip
            if value:
                raise ConfigError(flag, value, "not with --setting (set it in the file)")
        cfg = load_setting(args.setting)
    else:
        cfg = StudyConfig(
            frequency_unit=args.frequency_unit or "Hz", reference=args.reference or "step"
        )
    closest = paper_fit_setting()
    with StudyFigures(cfg, svg=args.svg) as figs:  # workers forked now: before any thread
        res = run_study(cfg, progress=say, on_simulated=figs.simulated,
                        closest=None if cfg == closest else closest)  # fmt: skip
        sens = run_sensitivity(progress=say) if args.sensitivity else None
        with (
            _writing("--out", args.out),
            replacing(args.out, "study", args.argv, force=args.force) as tmp,
        ):
            write_study(res, tmp, sensitivity=sens, progress=say, mat=args.mat, figures=figs,
                        csv_digits=args.csv_digits)  # fmt: skip
    print()
    for _, c in res.claims.iterrows():
        print(f"{c.verdict:>15}  {c.claim}: {c.ours}")
    print()
    t5 = res.tables["table5"]
    print("Table 5 (sine on z), RMS body jerk x, y, z [m/s^3]  (ours | paper)")
    for case in t5.case.unique():
        rows = t5[t5.case == case]
        ours = ", ".join(f"{v:.2f}" for v in rows.rms_jerk)
        paper = ", ".join(f"{v:.2f}" for v in rows.paper_rms_jerk)
        print(f"  {case:<28} {ours:<28} | {paper}")
    log.info("wrote %s and %s in %.1f s", args.out / "report.md", args.out / "report.html",
             time.perf_counter() - t0)  # fmt: skip
    return EXIT_OK


def _refuse_paper_flags(args: argparse.Namespace, study: str, runs: str) -> None:
    """The paper study's own flags are refused by the other studies, in one line."""
    from quadafc.errors import ConfigError

    for flag, value in (("--sensitivity", args.sensitivity),
                        ("--frequency-unit", args.frequency_unit),
                        ("--reference", args.reference)):  # fmt: skip
        if value:
            raise ConfigError(flag, value, f"no value with {study} (it runs {runs})")


def _run_variant(
    args: argparse.Namespace,
    command: str,
    default_out: str,
    run: Callable[[Callable[[str], None]], Any],
    write: Callable[..., Any],
    summary: Callable[[Any], list[str]],
) -> int:
    """The shape every study other than the paper's shares: check ``--out`` (a new folder,
    or one ``quadafc command`` wrote), ``run(say)``, then write into a temporary folder that
    replaces ``--out`` whole (``write(res, tmp, command=..., svg=..., progress=...)``), then
    print ``summary(res)``."""
    import shlex
    import time

    from quadafc.results_folder import check_replaceable, replacing

    out: Path = args.out or Path(default_out)
    t0 = time.perf_counter()

    def say(msg: str) -> None:
        log.info("[%6.1f s] %s", time.perf_counter() - t0, msg)

    check_output_folder(out)
    check_replaceable(out, command, force=args.force)
    res = run(say)
    with _writing("--out", out), replacing(out, command, args.argv, force=args.force) as tmp:
        write(res, tmp, command="quadafc " + shlex.join(args.argv), svg=args.svg, progress=say)
    print()
    for line in summary(res):
        print(line)
    log.info("wrote %s and %s in %.1f s", out / "report.md", out / "report.html",
             time.perf_counter() - t0)  # fmt: skip
    return EXIT_OK


#: The command a realism study's manifest names: its folder is not a paper study's.
REALISM_COMMAND = "study --realism"


def cmd_study_realism(args: argparse.Namespace) -> int:
    """``quadafc study --realism``: the realism study (quadafc/study/realism.py) into --out."""
    from quadafc.study.realism import RealismConfig, run_realism
    from quadafc.study.realism_report import main_table, write_realism

    _refuse_paper_flags(args, "--realism", "the paper's 1 Hz sine and step reference")
    cfg = RealismConfig.quick_config() if args.quick else RealismConfig()

    def run(say: Callable[[str], None]) -> Any:
        c = cfg if args.seeds is None else dataclasses.replace(cfg, seeds=args.seeds)
        return run_realism(c, progress=say)

    def summary(res: Any) -> list[str]:
        c = res.config
        late = c.duration - c.late
        lines = [f"{res.n_runs} runs in {res.timing['simulate']:.1f} s (simulation); z RMS "
                 f"error, PID's from {c.transient:g} s [mm] and each scheme's over PID's, from "
                 f"{c.transient:g} s / over the last {late:g} s:",
                 main_table(res).to_string(index=False)]  # fmt: skip
        if not res.table.empty and (res.table.diverged_runs > 0).any():
            lines.append("div k/N: k of N seeds diverged; *: some did (mean over the others)")
        return lines

    return _run_variant(args, REALISM_COMMAND, "results-realism", run, write_realism, summary)


#: The command a flight-code study's manifest names.
FLIGHT_COMMAND = "study --flight-code"


def cmd_study_flight_code(args: argparse.Namespace) -> int:
    """``quadafc study --flight-code``: the exported C in the loop, float32 and a
    microcontroller's budget (quadafc/study/flight_code.py) into --out."""
    from quadafc.errors import ConfigError
    from quadafc.study.flight_code import FlightCodeConfig, run_flight_code
    from quadafc.study.flight_code_report import summary_lines, write_flight_code

    _refuse_paper_flags(args, "--flight-code", "the exported schemes")
    for flag, value in (("--seeds", args.seeds), ("--mat", args.mat)):
        if value:
            raise ConfigError(flag, value, "no value with --flight-code")
    cfg = FlightCodeConfig.quick_config() if args.quick else FlightCodeConfig()

    build = Path(tempfile.mkdtemp(prefix="quadafc-flight-"))  # the libraries, until copied

    def run(say: Callable[[str], None]) -> Any:
        return run_flight_code(cfg, build, progress=say)

    try:
        return _run_variant(args, FLIGHT_COMMAND, "results-flight-code", run, write_flight_code,
                            summary_lines)  # fmt: skip
    finally:
        shutil.rmtree(build, ignore_errors=True)


#: The command a design study's manifest names.
DESIGN_COMMAND = "study --design"
#: The command a paper fit's manifest names.
FIT_COMMAND = "study --fit-paper"


def cmd_study_fit(args: argparse.Namespace) -> int:
    """``quadafc study --fit-paper``: the paper fit (quadafc/study/paper_fit.py) into --out."""
    from quadafc.errors import ConfigError
    from quadafc.study.paper_fit import FitConfig, run_fit
    from quadafc.study.paper_fit_report import verdict, write_fit

    _refuse_paper_flags(args, "--fit-paper", "its own settings")
    for flag, value in (("--csv-digits", args.csv_digits), ("--seeds", args.seeds)):
        if value is not None:
            raise ConfigError(flag, value, "no value with --fit-paper")
    cfg = FitConfig.quick() if args.quick else FitConfig()
    if args.seed is not None:
        cfg = dataclasses.replace(cfg, seed=args.seed)

    def run(say: Callable[[str], None]) -> Any:
        n_dims = len(cfg.dims)
        log.info("budget: %d settings, DE population %d x %d, %d generations; subsets %s at "
                 "%d; complexity 1-%d at %d; profiles %d points, up to %d rounds; 5 runs of %g "
                 "s per candidate; seed %d",
                 n_dims, cfg.popsize, n_dims, cfg.generations, ", ".join(cfg.subsets),
                 cfg.subset_generations, cfg.complexity, cfg.complexity_generations,
                 cfg.profile_points, cfg.profile_rounds, cfg.base.duration, cfg.seed)  # fmt: skip
        return run_fit(cfg, progress=say)

    def summary(res: Any) -> list[str]:
        return [f"{len(res.candidates):,} settings, {res.runs:,} runs in "
                f"{res.timing['total']:.1f} s", verdict(res)]  # fmt: skip

    return _run_variant(args, FIT_COMMAND, "results-fit", run, write_fit, summary)


def cmd_study_design(args: argparse.Namespace) -> int:
    """``quadafc study --design``: the design study (quadafc/study/design.py) into --out."""
    from quadafc.errors import ConfigError
    from quadafc.study.design import DesignConfig, run_design
    from quadafc.study.design_report import answer, headline, write_design

    _refuse_paper_flags(args, "--design", "the paper's 1 Hz sine, pulse and step reference")
    if args.csv_digits is not None:
        raise ConfigError("--csv-digits", args.csv_digits, "no value with --design (it "
                          "writes no time series)")  # fmt: skip
    cfg = DesignConfig.quick_config() if args.quick else DesignConfig()

    def run(say: Callable[[str], None]) -> Any:
        c = cfg if args.seeds is None else dataclasses.replace(cfg, samples=args.seeds)
        return run_design(c, progress=say)

    def summary(res: Any) -> list[str]:
        head = f"{res.runs:,} runs in {res.timing['total']:.1f} s ({len(res.tunings)} tunings)"
        return [head, headline(res), *("- " + a.replace("**", "") for a in answer(res))]

    return _run_variant(args, DESIGN_COMMAND, "results-design", run, write_design, summary)


def cmd_benchmark(args: argparse.Namespace) -> int:
    """``quadafc benchmark``: every scheme on a suite (quadafc/study/benchmark.py)."""
    import shlex
    import time

    from quadafc.results_folder import check_replaceable, replacing
    from quadafc.study.benchmark import normalised, rank_table, run_benchmark
    from quadafc.study.benchmark_report import write_benchmark

    t0 = time.perf_counter()

    def say(msg: str) -> None:
        log.info("[%6.1f s] %s", time.perf_counter() - t0, msg)

    check_output_folder(args.out)
    check_replaceable(args.out, "benchmark", force=args.force)
    res = run_benchmark(args.suite, args.schemes, progress=say)
    with (
        _writing("--out", args.out),
        replacing(args.out, "benchmark", args.argv, force=args.force) as tmp,
    ):
        write_benchmark(res, tmp, command="quadafc " + shlex.join(args.argv), svg=args.svg,
                        progress=say)  # fmt: skip
    norm = normalised(res.board)
    print(f"suite {res.suite} v{res.version}: {len(res.runs)} runs in "
          f"{res.timing['simulate']:.1f} s; RMS position error after the transient, x PID "
          "(nan: diverged):")  # fmt: skip
    print(norm.to_string(float_format=lambda v: f"{v:.3g}"))
    print()
    print("rank by RMS position error (1 = best):")
    print(rank_table(res.board).round(2).to_string())
    log.info("wrote %s in %.1f s", args.out / "report.html", time.perf_counter() - t0)
    return EXIT_OK


def cmd_tune(args: argparse.Namespace) -> int:
    """``quadafc tune``: differential evolution over a tuning spec (quadafc/sweeps/tune.py)."""
    import json

    from quadafc.sweeps.tune import load_tune_spec, tune

    spec = load_tune_spec(args.spec)
    out: Path = args.out or Path(f"results-tune-{spec.name}")
    check_output_folder(out)
    with _writing("--out", out):
        res = tune(spec, out, resume=args.resume, force=args.force, argv=args.argv,
                   source=str(args.spec), progress=lambda m: log.info("%s", m))  # fmt: skip
    if not res.feasible:
        why = (
            "every candidate diverged on some case"
            if not spec.constraint_names
            else f"no candidate met the constraints ({', '.join(spec.constraint_names)})"
        )
        print(f"quadafc: {spec.name}: {why}; nothing tuned, see {out}", file=sys.stderr)
        return EXIT_DIVERGED
    goals = ", ".join(f"{n} {v:.6g}" for n, v in zip(spec.objective_names, res.objectives,
                                                      strict=True))  # fmt: skip
    what = f"knee of the front: {goals}" if spec.n_obj > 1 else goals
    cases = f"{spec.n_cases} case{'s' if spec.n_cases != 1 else ''}"
    print(f"{spec.name}: {what} ({spec.aggregate} over {cases}) after {res.generations} "
          f"generations ({res.evaluations} candidates, {res.seconds:.1f} s)"
          + (f"; front of {len(res.front_f)}" if spec.n_obj > 1 else ""))  # fmt: skip
    print(json.dumps(dict(zip((p[0] for p in spec.parameters), map(float, res.best),
                              strict=True)), indent=1))  # fmt: skip
    if res.holdout is not None:
        log.info(
            "held-out evaluation of %d points: %s", len(res.holdout.table), out / "holdout.csv"
        )
    log.info("wrote %s", out / "best.toml")
    return EXIT_OK


def cmd_analyze_loops(args: argparse.Namespace) -> int:
    """``quadafc analyze-loops``: the loop margins into --out, replaced as a whole."""
    from quadafc.linear import loop_analysis
    from quadafc.results_folder import check_replaceable, replacing
    from quadafc.scenario import Scenario

    scn = Scenario.from_toml(args.scenario) if args.scenario else None
    check_output_folder(args.out)
    check_replaceable(args.out, "analyze-loops", force=args.force)
    with (
        _writing("--out", args.out),
        replacing(args.out, "analyze-loops", args.argv, force=args.force) as tmp,
    ):
        res = loop_analysis(scn, tmp)
    print(res.markdown(), end="")
    log.info("wrote %s", ", ".join(str(args.out / f.relative_to(tmp)) for f in res.files))
    return EXIT_OK


def cmd_export_c(args: argparse.Namespace) -> int:
    """``quadafc export-c``: the controller as C into --out, replaced as a whole."""
    import json

    from quadafc.control.registry import make_controller
    from quadafc.errors import ConfigError
    from quadafc.export.c_emit import NotExportable
    from quadafc.export.c_library import c_name, library_files, write_library
    from quadafc.results_folder import check_replaceable, locked, replacing
    from quadafc.scenario import Scenario

    scn = Scenario.from_toml(args.scenario) if args.scenario else Scenario()
    if args.name is not None and not re.fullmatch(r"[A-Za-z_]\w{0,40}", args.name):
        raise ConfigError("--name", args.name, "a C identifier (letters, digits, _)")
    if args.scheme == "c":
        raise ConfigError("SCHEME", "c", "a scheme with Python source (scheme c runs a library "
                          "exported already: export the scheme it came from)")  # fmt: skip
    options = scn.controller if scn.scheme == args.scheme else None
    ctrl = make_controller(args.scheme, options)
    name = c_name(args.name or args.scheme)
    out = args.out or Path(f"export-{name}")
    check_output_folder(out)
    check_replaceable(out, "export-c", force=args.force)
    try:
        files = library_files(ctrl, scn, real="float" if args.float32 else "double", name=name,
                              scheme=args.scheme,
                              scenario_label=args.scenario.name if args.scenario else
                              "the paper's scenario")  # fmt: skip
    except NotExportable as e:
        raise ConfigError(
            "SCHEME", args.scheme, f"a controller the C emitter can write: {e}"
        ) from None
    with (
        locked(out),  # a second export into the same folder is refused, not interleaved
        _writing("--out", out),
        replacing(out, "export-c", args.argv, force=args.force) as tmp,
    ):
        write_library(tmp, files)
    print(
        f"{args.scheme}: {out / (name + '.h')}, {out / (name + '.c')} "
        f"({'float' if args.float32 else 'double'}; {len(files)} files)"
    )
    for w in json.loads(files["export.json"])["float_warnings"]:
        log.warning("float changes a constant: %s", w)
    log.info("wrote %s", out)
    return EXIT_OK


def cmd_sweep(args: argparse.Namespace) -> int:
    from quadafc.errors import ConfigError
    from quadafc.io import read_toml
    from quadafc.sweeps import load_spec, run_sweep

    read_toml(args.spec, "spec", "TOML sweep spec")  # the file's own faults, in one line
    spec = load_spec(args.spec)
    if args.resume is not None and args.out is not None and args.out != args.resume:
        raise ConfigError("--out", str(args.out), "the same folder as --resume, or nothing")
    out = args.resume or args.out or Path(f"results-sweep-{spec.name}")
    check_output_folder(out, "--resume" if args.resume is not None else "--out")
    log.debug("%s: %d samples x %d schemes (%s), seed %s, chunks of %d, into %s", spec.name,
              spec.samples, len(spec.schemes), ", ".join(spec.schemes), spec.seed,
              spec.chunk_size, out)  # fmt: skip
    with _writing("--out", out):
        df = run_sweep(spec, out, resume=args.resume is not None, workers=args.workers,
                       scheduler=args.scheduler, progress=not args.quiet)  # fmt: skip
    div = int((df.outcome == "diverged").sum())
    print(f"{spec.name}: {len(df)} runs ({spec.samples} samples x {len(spec.schemes)} schemes), "
          f"{div} diverged")  # fmt: skip
    log.info("wrote %s and %s", out / "manifest.json", out / "parts")
    return EXIT_OK


def cmd_sweep_report(args: argparse.Namespace) -> int:
    from quadafc.results_folder import clean_leftovers
    from quadafc.sweeps import read_sweep
    from quadafc.sweeps.report import write_sweep_report

    clean_leftovers(args.dir)  # files a killed sweep-report left half-written
    with _writing("DIR", args.dir):
        write_sweep_report(read_sweep(args.dir), args.dir, formats=_formats(args), mat=args.mat,
                           csv_digits=args.csv_digits)  # fmt: skip
    log.info("wrote %s, %s and %s", args.dir / "summary.csv", args.dir / "summary.md",
             args.dir / "figures")  # fmt: skip
    return EXIT_OK


# -- export: the .mat writers behind --mat and the animate command (docs/export.md)
def _write_run_mat(path: Path, df, metrics: dict) -> Path:
    """``quadafc run --mat``: the recorded frame (what timeseries.csv holds), the resolved
    scenario and metrics.json as the MATLAB struct ``run``."""
    import pandas as pd

    from quadafc.export.matlab import renamed_cell, run_struct, write_mat
    from quadafc.io import json_safe

    renamed: list[tuple[str, str]] = []
    run = run_struct(pd.DataFrame(df), name=metrics["scenario"]["name"],
                     scenario=metrics["scenario"], metrics=json_safe(metrics), path="run",
                     renamed=renamed)  # fmt: skip
    return write_mat(path, {"run": run, "renamed": renamed_cell(renamed)})


#: The cases ``quadafc animate STUDY_DIR`` shows without --cases.
ANIMATE_CASES = ("pid_sine", "pid-afc_sine")


def cmd_animate(args: argparse.Namespace) -> int:
    """``quadafc animate DIR``: a 3-D animation of a run folder or of a study's cases."""
    import time

    from quadafc.errors import ConfigError
    from quadafc.export import animate as anim
    from quadafc.results_folder import check_outside_results

    d: Path = args.dir
    if not d.is_dir():
        raise ConfigError("DIR", str(d), "a run folder (timeseries.csv) or a study folder "
                          "(timeseries/*.csv)")  # fmt: skip
    if (d / "timeseries").is_dir() and not (d / "timeseries.csv").is_file():
        tracks = anim.read_study(d, args.cases or ANIMATE_CASES)
    elif args.cases is not None:
        raise ConfigError("--cases", ",".join(args.cases), f"only for a study folder ({d} has "
                          "no timeseries/ folder)")  # fmt: skip
    else:
        tracks = [anim.read_run(d)]
    stem = d.resolve().name
    if args.frame is not None:
        t0, t1 = (float(tracks[0].frame["t"].iloc[k]) for k in (0, -1))
        if not t0 <= args.frame <= t1:
            raise ConfigError("--frame", args.frame, f"a time within the recording, "
                              f"{t0:g} to {t1:g} s")  # fmt: skip
        out = args.out or d.parent / f"{stem}-frame.png"
        if out.suffix.lower() != ".png":
            raise ConfigError("--out", str(out), "a .png file name with --frame")
        check_output_folder(out.parent, "--out")
        check_outside_results(out)
        with _writing("--out", out):
            anim.render_frame(tracks, out, args.frame, overlay=args.overlay)
        print(f"wrote {out}: the frame at t = {args.frame:g} s")
        return EXIT_OK
    if args.out is None:
        out = d.parent / f"{stem}-animation.{'mp4' if anim.ffmpeg_available() else 'gif'}"
    else:
        out = args.out
    check_output_folder(out.parent, "--out")
    check_outside_results(out)
    log.debug("%s: %s, %g fps, %s", d, ", ".join(t.name for t in tracks), args.fps,
              f"every {args.every} samples" if args.every else f"speed {args.speed:g}")  # fmt: skip

    def progress(k: int, n: int) -> None:
        if k % 100 == 0 or k == n:
            log.debug("frame %d of %d", k, n)

    t0 = time.perf_counter()
    with _writing("--out", out):
        path, n, writer = anim.animate(tracks, out, fps=args.fps, speed=args.speed,
                                       every=args.every, overlay=args.overlay,
                                       progress=progress)  # fmt: skip
    if writer == "ffmpeg":
        kind = "MP4 (ffmpeg)"
    else:
        kind = "GIF (Pillow" + ("" if anim.ffmpeg_available() else "; no ffmpeg for MP4") + ")"
    print(f"wrote {path}: {kind}, {n} frames at {args.fps:g} fps, rendered in "
          f"{time.perf_counter() - t0:.1f} s")  # fmt: skip
    return EXIT_OK


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Warnings as one line on stderr (``quadafc: warning: ...``), not Python's
    file:line format with a source excerpt."""
    text = " ".join(str(message).split())
    print(f"quadafc: warning: {text}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``quadafc`` command (see the module docstring for exit codes)."""
    from quadafc.errors import ConfigError

    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)  # for a results folder's manifest
    from quadafc.control.registry import allow_import

    try:
        with (
            _console(args),
            warnings.catch_warnings(),
            allow_import(*getattr(args, "allow_import", ())),
        ):
            warnings.showwarning = _one_line_warning  # the CLI's one-line style
            return _dispatch(parser, args)
    except ConfigError as e:
        print(f"quadafc: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except MemoryError:
        print("quadafc: error: out of memory; allowed: a smaller run (a larger --dt, a shorter "
              "--duration or --save-every N)", file=sys.stderr)  # fmt: skip
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("quadafc: interrupted", file=sys.stderr)
        return 130
    except Exception as e:
        if os.environ.get("QUADAFC_TRACEBACK"):
            raise
        msg = " ".join(str(e).split())[:200]
        print(f"quadafc: internal error: {type(e).__name__}: {msg} (a bug: please report it; "
              "QUADAFC_TRACEBACK=1 shows the traceback)", file=sys.stderr)  # fmt: skip
        return EXIT_BUG


def _dispatch(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    if args.command == "run":
        return cmd_run(args)
    if args.command == "study":
        return cmd_study(args)
    if args.command == "sweep":
        return cmd_sweep(args)
    if args.command == "sweep-report":
        return cmd_sweep_report(args)
    if args.command == "benchmark":
        return cmd_benchmark(args)
    if args.command == "tune":
        return cmd_tune(args)
    if args.command == "analyze-loops":
        return cmd_analyze_loops(args)
    if args.command == "animate":
        return cmd_animate(args)
    if args.command == "export-c":
        return cmd_export_c(args)
    if args.command == "schemes":
        from quadafc.control.registry import describe_schemes

        print(describe_schemes())
        return EXIT_OK
    parser.print_help()
    return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
