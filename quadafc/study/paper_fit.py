"""Settle Tables 5 and 6: a documented search over every setting the paper leaves open for
the setting that reproduces its body-jerk numbers, or the evidence that none does.

**The numbers** (:func:`targets`): the body-jerk tables' cells (x, y, z RMS jerk of PID
without disturbance, PID and PID-ILAFC under the sine and under the pulse; the PID row
without disturbance is printed in both tables, so it weighs 2) and the six improvements the
text states (59, 60, 17 % under the sine, 63, 65, 18 % under the pulse), each as the
fraction of PID's jerk that ILAFC keeps (1 - improvement). Every number enters the misfit
as its log-ratio, ours over the paper's, so a number twice too large weighs what one half
too large does and the tables' units and sizes do not matter:

    misfit = sqrt( sum_i w_i ln(ours_i / paper_i)^2 / sum_i w_i )

(exp(misfit) - 1 is a typical relative error). A setting reproduces the tables when every
number is within 10 % (|ln ratio| <= ln 1.1).

**The settings** (:data:`DIMENSIONS`): each is a field of
:class:`~quadafc.study.paper.StudyConfig`, searched over the range given with the reason it
is plausible for a Simulink model of 2020. The search (:func:`run_fit`) is differential
evolution through :func:`quadafc.optimize.search.run` (the machinery ``quadafc tune`` uses),
seeded, every candidate five 20 s runs (PID without disturbance, PID and PID-ILAFC under
each disturbance); the jerk estimator's settings change no run. Then:

- the same search on subsets of the numbers (z only, x and y only, the improvements only),
  each started from the best candidates of every search before it, and every subset's best
  judged on the others: numbers that cannot hold together show as a subset fitted well
  whose best misfits the rest; then the whole fit again from the best of all of them;
- a profile per setting: the misfit as that setting alone moves over its range from the
  best fit (and its value at quadafc's default), so a reader sees what the fit depends on;
- the fit's complexity: the settings ordered by how much the best fit needs them, and a
  search with only the first 1, 2, 3 of them free (the others at quadafc's defaults).

Nothing here changes a default: the best setting is written as a study setting file that
``quadafc study --setting FILE`` runs.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from quadafc.control.learning import DEFAULT_PHI, DEFAULT_PSI
from quadafc.errors import ConfigError
from quadafc.optimize.search import Batch, Problem
from quadafc.optimize.search import run as run_search
from quadafc.scenario import Scenario
from quadafc.sim.engine import simulate
from quadafc.study.paper import (
    CASES,
    PAPER_IMPROVEMENT,
    PAPER_TABLE5,
    PAPER_TABLE6,
    REFERENCES,
    StudyConfig,
    jerk_rms,
)
from quadafc.vocabulary import DOF, POSITIONS

__all__ = [
    "DIMENSIONS",
    "RUNS",
    "SUBSETS",
    "Dimension",
    "FitConfig",
    "FitResult",
    "Target",
    "misfit",
    "residuals",
    "run_fit",
    "setting_numbers",
    "targets",
]

#: The five runs behind every candidate: (name, scheme, disturbance).
RUNS = (
    ("pid_none", "pid", "none"),
    ("pid_sine", "pid", "sine"),
    ("ilafc_sine", "pid-ilafc", "sine"),
    ("pid_pulse", "pid", "pulse"),
    ("ilafc_pulse", "pid-ilafc", "pulse"),
)
#: A number is reproduced within this ratio (10 %).
WITHIN = 1.1
#: The misfit of a candidate whose runs diverged or whose settings cannot be built.
PENALTY = 10.0
#: Candidates simulated per batch (5 runs each, recorded at every 1 ms step: ~6 MB a run).
CHUNK = 12
#: A setting counts as used by a fit when resetting it to quadafc's default raises the
#: misfit by at least this much (0.01: one per cent in the typical ratio).
USED = 0.01


@dataclass(frozen=True)
class Target:
    """One published number: a table cell (m/s^3) or a stated improvement (kept as the
    fraction ``paper`` of PID's jerk that ILAFC keeps)."""

    key: str
    kind: str  # "cell" or "improvement"
    disturbance: str  # "none", "sine" or "pulse"
    scheme: str  # "pid" or "pid-ilafc" (an improvement: ILAFC over PID)
    axis: str
    paper: float
    weight: float
    label: str


def targets() -> tuple[Target, ...]:
    """The numbers the fit is judged on, in a fixed order (module docstring)."""
    out = []
    tables = {"sine": PAPER_TABLE5, "pulse": PAPER_TABLE6}
    for i, a in enumerate(POSITIONS):
        out.append(Target(f"none/pid/{a}", "cell", "none", "pid", a, PAPER_TABLE5[CASES[0]][i],
                          2.0, f"PID without disturbance, {a} (Tables 5 and 6)"))  # fmt: skip
    for dist, table in tables.items():
        n = 5 if dist == "sine" else 6
        for scheme, case in (("pid", CASES[1]), ("pid-ilafc", CASES[2])):
            name = "PID" if scheme == "pid" else "PID-ILAFC"
            for i, a in enumerate(POSITIONS):
                out.append(Target(f"{dist}/{scheme}/{a}", "cell", dist, scheme, a, table[case][i],
                                  1.0, f"{name}, {dist}, {a} (Table {n})"))  # fmt: skip
    for dist, imps in PAPER_IMPROVEMENT.items():
        for a, pct in zip(POSITIONS, imps, strict=True):
            out.append(Target(f"improvement/{dist}/{a}", "improvement", dist, "pid-ilafc", a,
                              1.0 - pct / 100.0, 1.0,
                              f"ILAFC's improvement, {dist}, {a}: {pct:g} % (text)"))  # fmt: skip
    return tuple(out)


TARGETS = targets()
#: Subsets of the numbers a search can be judged on.
SUBSETS: dict[str, Callable[[Target], bool]] = {
    "all": lambda t: True,
    "z": lambda t: t.axis == "z",
    "xy": lambda t: t.axis in ("x", "y"),
    "improvements": lambda t: t.kind == "improvement",
}
SUBSET_LABELS = {
    "all": "all numbers",
    "z": "z only",
    "xy": "x and y only",
    "improvements": "the six improvements only",
}


def setting_numbers(jerks: dict[str, np.ndarray]) -> np.ndarray:
    """The model's value of every target from the five runs' RMS jerk (x, y, z) by run name:
    a cell's value, or ILAFC's jerk over PID's for an improvement."""
    out = np.empty(len(TARGETS))
    for i, t in enumerate(TARGETS):
        k = POSITIONS.index(t.axis)
        if t.kind == "cell":
            run = "pid_none" if t.disturbance == "none" else _run_name(t.scheme, t.disturbance)
            out[i] = jerks[run][k]
        else:
            d = t.disturbance
            out[i] = jerks[_run_name("pid-ilafc", d)][k] / jerks[_run_name("pid", d)][k]
    return out


def _run_name(scheme: str, dist: str) -> str:
    return f"{'pid' if scheme == 'pid' else 'ilafc'}_{dist}"


def residuals(values: np.ndarray, paper: np.ndarray | None = None) -> np.ndarray:
    """ln(ours / paper) per target; ``values`` (..., n_targets) in :func:`targets`' order.
    ``paper``: other reference values in that order (a planted optimum)."""
    p = np.array([t.paper for t in TARGETS]) if paper is None else np.asarray(paper, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.log(np.asarray(values, dtype=float) / p)


def misfit(values: np.ndarray, subset: str = "all",
           paper: np.ndarray | None = None) -> np.ndarray:  # fmt: skip
    """The weighted RMS log-ratio (module docstring) of ``values`` (..., n_targets) over the
    targets of ``subset``; :data:`PENALTY` where a value is missing or not positive.
    ``paper``: other reference values in the targets' order (a planted optimum)."""
    if subset not in SUBSETS:
        raise ConfigError("subset", subset, "one of " + ", ".join(SUBSETS))
    sel = np.array([SUBSETS[subset](t) for t in TARGETS])
    w = np.array([t.weight for t in TARGETS])[sel]
    r = residuals(values, paper)[..., sel]
    with np.errstate(invalid="ignore"):
        m = np.sqrt(np.sum(w * r * r, axis=-1) / w.sum())
    return np.where(np.isfinite(m), m, PENALTY)


@dataclass(frozen=True)
class Dimension:
    """One searched setting: its :class:`StudyConfig` meaning, range and reason.

    ``scale``: "linear" or "log" (a number in [lo, hi]), "int_log" (an integer in [lo, hi],
    searched in log space) or "choice" (one of ``choices``). The search sees a number:
    the value itself, its log10, or a choice's index in [0, n).
    """

    name: str
    scale: str
    lo: float = 0.0
    hi: float = 1.0
    choices: tuple[Any, ...] = ()
    unit: str = ""
    why: str = ""

    @property
    def bounds(self) -> tuple[float, float]:
        if self.scale == "choice":
            return 0.0, float(len(self.choices))
        if self.scale in ("log", "int_log"):
            return math.log10(self.lo), math.log10(self.hi)
        return self.lo, self.hi

    def decode(self, u: float) -> Any:
        lo, hi = self.bounds
        u = min(max(float(u), lo), hi)
        if self.scale == "choice":
            return self.choices[min(int(u), len(self.choices) - 1)]
        if self.scale == "log":
            return 10.0**u
        if self.scale == "int_log":
            return int(min(max(round(10.0**u), self.lo), self.hi))
        return u

    def encode(self, value: Any) -> float:
        if self.scale == "choice":
            return self.choices.index(value) + 0.5
        if self.scale in ("log", "int_log"):
            return math.log10(value)
        return float(value)

    def grid(self, n: int) -> list[Any]:
        """``n`` values over the range (every choice for a choice)."""
        if self.scale == "choice":
            return list(self.choices)
        lo, hi = self.bounds
        vals = [self.decode(u) for u in np.linspace(lo, hi, n)]
        return list(dict.fromkeys(vals))  # int_log may repeat


_CHANNELS = (("z",), ("z", "phi", "theta"), DOF)
#: Every setting the search may move, in the order the report lists them.
DIMENSIONS: tuple[Dimension, ...] = (
    Dimension(
        "reference",
        "choice",
        choices=REFERENCES,
        why="The paper shows no reference. A Simulink model steps a Constant or Step "
        "block; a careful one shapes it by a Transfer Fcn (first-order prefilter), a "
        "Rate Limiter, or a smooth move.",
    ),
    Dimension(
        "shaping_time",
        "log",
        0.02,
        5.0,
        unit="s",
        why="The shaping's time scale: the prefilter's tau, the rate limiter's ramp "
        "time for a 1 m step (slew rate 1/T m/s) or the minimum-jerk duration; from "
        "20 ms (almost a step) to 5 s (the settling the paper's Table 4 gains give).",
    ),
    Dimension(
        "setpoint_x",
        "linear",
        0.25,
        2.0,
        unit="m",
        why="The step's size in x: the paper's x and y jerk differ (1.12 against "
        "0.92) where equal steps give equal jerk, so unequal steps are allowed.",
    ),
    Dimension("setpoint_y", "linear", 0.25, 2.0, unit="m", why="As setpoint_x, in y."),
    Dimension(
        "setpoint_z",
        "linear",
        0.25,
        2.0,
        unit="m",
        why="The z step (the paper's figures suggest about 1 m).",
    ),
    Dimension(
        "filter_coefficient",
        "log",
        5.0,
        1000.0,
        why="The PID's derivative filter N: Simulink's PID block defaults to 100; 5-1000 "
        "spans the values in use (N times the control step stays below 2).",
    ),
    Dimension(
        "derivative",
        "choice",
        choices=("error", "measurement"),
        why="Derivative on the error (Simulink's PID block) or on the measurement "
        "(no derivative kick from a step).",
    ),
    Dimension(
        "control_ms",
        "choice",
        choices=(1, 2, 5, 10),
        unit="ms",
        why="The controller's sample time: 1 ms (quadafc's default) to 10 ms (100 Hz, "
        "a slow flight controller).",
    ),
    Dimension(
        "frequency_unit",
        "choice",
        choices=("Hz", "rad/s"),
        why="The paper prints '1 Hz'; Simulink's Sine Wave block takes rad/s.",
    ),
    Dimension(
        "amplitude",
        "log",
        0.1,
        10.0,
        unit="N",
        why="The disturbance's amplitude: printed as 1 without a unit.",
    ),
    Dimension(
        "jerk_channels",
        "choice",
        choices=_CHANNELS,
        why="The jerk study's disturbance channels: the paper says z; its comparison "
        "used forces and moments.",
    ),
    Dimension(
        "learning_phi",
        "linear",
        -0.03,
        0.03,
        why="ILAFC's learning rate phi (eq. 32; not given): the range of quadafc's "
        "own tuning grid.",
    ),
    Dimension("learning_psi", "linear", -1e-3, 1e-3, why="ILAFC's psi (eq. 32), as phi."),
    Dimension(
        "inertia_factor",
        "log",
        0.3,
        3.0,
        why="ILAFC's initial IN over the true inertia: the paper calls it a 'crude "
        "approximation'; the learning's own bounds are 0.1-3 times.",
    ),
    Dimension(
        "jerk_method",
        "choice",
        choices=("backward", "central"),
        why="How the jerk was differentiated: Simulink's Derivative block (backward) "
        "or a central difference offline.",
    ),
    Dimension(
        "jerk_filter",
        "choice",
        choices=("none", "zero_phase", "causal"),
        why="A low-pass on the jerk: none, zero-phase offline (filtfilt) or causal, a "
        "filter block in the model.",
    ),
    Dimension(
        "jerk_filter_hz",
        "log",
        0.5,
        200.0,
        unit="Hz",
        why="Its cut-off (at most 0.9 of the log's Nyquist frequency).",
    ),
    Dimension(
        "jerk_log_ms",
        "int_log",
        1,
        100,
        unit="ms",
        why="The interval the signals were logged at (a To Workspace block's sample "
        "time): 1 ms (every step) to 100 ms.",
    ),
    Dimension(
        "jerk_decimation",
        "choice",
        choices=("pick", "mean"),
        why="Whether the log keeps one sample per interval or its mean.",
    ),
    Dimension(
        "jerk_from",
        "linear",
        0.0,
        5.0,
        unit="s",
        why="The RMS window's start: the paper says RMS over the run; a window after "
        "a start-up transient is a common choice.",
    ),
)
DIM = {d.name: d for d in DIMENSIONS}


def dimension_values(cfg: StudyConfig) -> dict[str, Any]:
    """The searched settings' values in a study setting (the inverse of :func:`apply`)."""
    shaping = {"prefiltered_step": cfg.prefilter_tau, "rate_limited_step": 1.0 / cfg.slew_rate,
               "min_jerk": cfg.min_jerk_duration}.get(cfg.reference, cfg.prefilter_tau)  # fmt: skip
    return {
        "reference": cfg.reference,
        "shaping_time": shaping,
        "setpoint_x": cfg.setpoint[0],
        "setpoint_y": cfg.setpoint[1],
        "setpoint_z": cfg.setpoint[2],
        "filter_coefficient": cfg.filter_coefficient,
        "derivative": cfg.derivative,
        "control_ms": round((cfg.control_dt or 1e-3) * 1000),
        "frequency_unit": cfg.frequency_unit,
        "amplitude": cfg.amplitude,
        "jerk_channels": cfg.jerk_channels,
        "learning_phi": _learning(cfg, "phi"),
        "learning_psi": _learning(cfg, "psi"),
        "inertia_factor": cfg.inertia_factor,
        "jerk_method": cfg.jerk_method,
        "jerk_filter": "none" if cfg.jerk_filter_hz is None else cfg.jerk_filter_type,
        "jerk_filter_hz": cfg.jerk_filter_hz or 20.0,
        "jerk_log_ms": round((cfg.jerk_sample_time or 1e-3) * 1000),
        "jerk_decimation": cfg.jerk_decimation,
        "jerk_from": cfg.jerk_from,
    }


def _learning(cfg: StudyConfig, name: str) -> float:
    v = getattr(cfg, f"learning_{name}")
    return float({"phi": DEFAULT_PHI, "psi": DEFAULT_PSI}[name] if v is None else v)


def apply(values: dict[str, Any], base: StudyConfig) -> StudyConfig:
    """``base`` with the searched settings in ``values`` set (a :class:`ConfigError` for a
    combination that cannot be built)."""
    v = {**dimension_values(base), **values}
    ref, shaping = v["reference"], float(v["shaping_time"])
    log_s = int(v["jerk_log_ms"]) / 1000.0
    cut = None
    if v["jerk_filter"] != "none":
        cut = min(float(v["jerk_filter_hz"]), 0.9 * 0.5 / log_s)
    changes = {
        "reference": ref,
        "setpoint": (float(v["setpoint_x"]), float(v["setpoint_y"]), float(v["setpoint_z"])),
        "filter_coefficient": float(v["filter_coefficient"]),
        "derivative": v["derivative"],
        "control_dt": None if int(v["control_ms"]) == 1 else int(v["control_ms"]) / 1000.0,
        "frequency_unit": v["frequency_unit"],
        "amplitude": float(v["amplitude"]),
        "jerk_channels": tuple(v["jerk_channels"]),
        "learning_phi": float(v["learning_phi"]),
        "learning_psi": float(v["learning_psi"]),
        "inertia_factor": float(v["inertia_factor"]),
        "jerk_method": v["jerk_method"],
        "jerk_filter_hz": cut,
        "jerk_filter_type": "zero_phase" if v["jerk_filter"] == "none" else v["jerk_filter"],
        "jerk_sample_time": None if int(v["jerk_log_ms"]) == 1 else log_s,
        "jerk_decimation": v["jerk_decimation"],
        "jerk_from": float(v["jerk_from"]),
    }
    if ref == "prefiltered_step":
        changes["prefilter_tau"] = shaping
    elif ref == "rate_limited_step":
        changes["slew_rate"] = 1.0 / shaping
    elif ref == "min_jerk":
        changes["min_jerk_duration"] = shaping
    return dataclasses.replace(base, **changes)


@dataclass(frozen=True)
class FitConfig:
    """The fit's budget and what it searches.

    ``base``: the setting of everything not searched (quadafc's defaults), and its
    ``duration``; ``dims``: the settings searched (:data:`DIMENSIONS` names);
    ``popsize``: DE's population per searched setting; ``generations``: after the first;
    ``subset_generations`` for each subset's search, ``complexity_generations`` for each of
    the 1..``complexity`` settings' searches; ``profile_points`` per numeric setting, in at
    most ``profile_rounds`` rounds (a round that finds a better setting starts another);
    ``paper``: other reference numbers in :func:`targets`' order (a planted optimum, for
    testing the search), the paper's by default.
    """

    base: StudyConfig = field(default_factory=StudyConfig)
    dims: tuple[str, ...] = tuple(d.name for d in DIMENSIONS)
    popsize: int = 5
    generations: int = 40
    subsets: tuple[str, ...] = ("z", "xy", "improvements")
    subset_generations: int = 14
    complexity: int = 3
    complexity_generations: int = 12
    profile_points: int = 9
    profile_rounds: int = 8
    seed: int = 0
    paper: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        for d in self.dims:
            if d not in DIM:
                raise ConfigError("fit.dims", d, "one of " + ", ".join(DIM))
        if not self.dims:
            raise ConfigError("fit.dims", self.dims, "at least one setting")
        for s in self.subsets:
            if s not in SUBSETS or s == "all":
                raise ConfigError("fit.subsets", s, "one of z, xy, improvements")
        for name in ("popsize", "generations", "subset_generations", "complexity_generations",
                     "profile_points", "profile_rounds"):  # fmt: skip
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(f"fit.{name}", v, "an integer >= 1")
        if self.paper is not None and len(self.paper) != len(TARGETS):
            raise ConfigError("fit.paper", len(self.paper), f"{len(TARGETS)} numbers")

    @classmethod
    def quick(cls) -> FitConfig:
        """A smoke test's budget (about 1,300 runs; not for conclusions)."""
        return cls(popsize=1, generations=3, subset_generations=1, complexity=2,
                   complexity_generations=1, profile_points=3, profile_rounds=1)  # fmt: skip


@dataclass
class FitResult:
    """Everything the fit computed (:func:`run_fit`); the report reads only this."""

    config: FitConfig
    candidates: pd.DataFrame  # every evaluated candidate: search, generation, settings, numbers
    best: dict[str, int]  # subset -> row of candidates
    setting: StudyConfig  # the best setting (all numbers)
    profiles: pd.DataFrame
    importance: pd.DataFrame
    complexity: pd.DataFrame
    timing: dict[str, float]
    runs: int

    def numbers(self, row: int | None = None) -> pd.DataFrame:
        """The targets beside a candidate's numbers (default the best fit's)."""
        r = self.candidates.loc[self.best["all"] if row is None else row]
        paper = self.config.paper
        out = []
        for i, t in enumerate(TARGETS):
            ours = float(r[t.key])
            p = t.paper if paper is None else paper[i]
            out.append({"number": t.label, "kind": t.kind, "weight": t.weight, "paper": p,
                        "ours": ours, "ratio": ours / p, "log_ratio": math.log(ours / p)
                        if ours > 0 else math.nan})  # fmt: skip
        return pd.DataFrame(out)


class _Evaluator:
    """The five runs of each candidate setting, simulated CHUNK candidates at a time, and
    the numbers read from them."""

    def __init__(self) -> None:
        self.runs = 0
        self.seconds = 0.0

    def numbers(
        self, settings: Sequence[StudyConfig | None]
    ) -> tuple[np.ndarray, list[str | None]]:
        """(n, n_targets) numbers, NaN rows for a setting that cannot be built (None, or its
        scenarios refused) or whose runs diverged; and per candidate the runs that diverged
        (comma-separated, "" for none; None: not built). A batch shares one control rate, so
        the candidates go by control rate, CHUNK at a time."""
        out = np.full((len(settings), len(TARGETS)), np.nan)
        diverged: list[str | None] = [None] * len(settings)
        groups: dict[float | None, list[tuple[int, StudyConfig, list[Scenario]]]] = {}
        for i, s in enumerate(settings):
            try:
                scns = None if s is None else _scenarios(s)
            except ConfigError:  # e.g. the derivative filter unstable at the control rate
                scns = None
            if scns is not None:
                diverged[i] = ""
                groups.setdefault(s.control_dt, []).append((i, s, scns))
        for part in groups.values():
            for lo in range(0, len(part), CHUNK):
                self._chunk(part[lo : lo + CHUNK], out, diverged)
        return out, diverged

    def _chunk(self, part: list[tuple[int, StudyConfig, list[Scenario]]], out: np.ndarray,
               diverged: list[str | None]) -> None:  # fmt: skip
        scns = [sc for *_, group in part for sc in group]
        t0 = time.perf_counter()
        r = simulate(scns, metrics=False)
        self.seconds += time.perf_counter() - t0
        self.runs += len(scns)
        for j, (i, s, _) in enumerate(part):
            idx = range(j * len(RUNS), (j + 1) * len(RUNS))
            bad = [name for (name, *_), b in zip(RUNS, idx, strict=True)
                   if r.outcomes[b] != "completed"]  # fmt: skip
            if bad:
                diverged[i] = ",".join(bad)
                continue
            jerks = {}
            for (name, *_), b in zip(RUNS, idx, strict=True):
                ser = r.series(b)
                jerks[name] = jerk_rms(ser["t"], ser["accel"][:, :3], s)
            out[i] = setting_numbers(jerks)


def _scenarios(cfg: StudyConfig) -> list[Scenario]:
    base = cfg.base()
    out = []
    for name, scheme, dist in RUNS:
        d = () if dist == "none" else cfg.disturbance(dist, cfg.jerk_channels)
        out.append(base.replace(scheme=scheme, disturbances=d, name=name))
    return out


class _Fit:
    """The searches of one fit, sharing one archive of candidates."""

    def __init__(self, cfg: FitConfig, say: Callable[[str], None]) -> None:
        self.cfg = cfg
        self.say = say
        self.ev = _Evaluator()
        self.default = dimension_values(cfg.base)
        self.rows: list[dict[str, Any]] = []
        self.values: list[np.ndarray] = []
        self.paper = None if cfg.paper is None else np.array(cfg.paper, dtype=float)

    def evaluate(self, settings: list[dict[str, Any]], search: str, generation: int) -> np.ndarray:
        built: list[StudyConfig | None] = []
        for v in settings:
            try:
                built.append(apply(v, self.cfg.base))
            except ConfigError:
                built.append(None)
        vals, diverged = self.ev.numbers(built)
        for v, row, dv in zip(settings, vals, diverged, strict=True):
            full = self.default | v
            rec = {"search": search, "generation": generation,
                   "buildable": dv is not None, "diverged": dv or "",
                   **{d.name: _cell(full[d.name]) for d in DIMENSIONS}}  # fmt: skip
            rec.update({t.key: float(x) for t, x in zip(TARGETS, row, strict=True)})
            for sub in SUBSETS:
                rec[f"misfit_{sub}"] = float(misfit(row, sub, self.paper))
            self.rows.append(rec)
            self.values.append(row)
        return vals

    def search(self, name: str, subset: str, dims: Sequence[str], generations: int,
               fixed: dict[str, Any], init_from: list[str] | None = None) -> int:  # fmt: skip
        """One DE search over ``dims`` (the others at ``fixed``) minimising ``subset``'s
        misfit; returns the best row. ``init_from``: start from the best earlier rows."""
        cfg = self.cfg
        dd = [DIM[n] for n in dims]
        lo = np.array([d.bounds[0] for d in dd])
        hi = np.array([d.bounds[1] for d in dd])
        popsize = max(cfg.popsize, math.ceil(6 / len(dd)))
        n_pop = popsize * len(dd)
        t_start = time.perf_counter()
        runs0 = self.ev.runs

        def evaluate(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            settings = [fixed | {d.name: d.decode(u) for d, u in zip(dd, row, strict=True)}
                        for row in x]  # fmt: skip
            vals = self.evaluate(settings, name, self._gen)
            f = misfit(vals, subset, self.paper).reshape(-1, 1)
            return f, np.zeros((len(x), 0))

        def on_batch(k: int, b: Batch, _replayed: bool) -> None:
            self._gen = k + 1
            el = time.perf_counter() - t_start
            rate = (self.ev.runs - runs0) / el if el > 0 else 0.0
            left = el / (k + 1) * (generations - k)
            self.say(f"fit {name}: generation {k}/{generations}, best misfit "
                     f"{self.best_misfit(name, subset):.4f}, {rate:.0f} runs/s, "
                     f"ETA {left:.0f} s")  # fmt: skip

        init = None
        if init_from:
            init = self.seed_population(init_from, subset, dd, n_pop, lo, hi)
        self._gen = 0
        run_search(Problem(lo, hi, 1, 0, evaluate), "de", popsize, generations, cfg.seed,
                   on_batch=on_batch, init=init)  # fmt: skip
        return self.best_row(name, subset)

    def seed_population(self, searches: list[str], subset: str, dd: list[Dimension], n: int,
                        lo: np.ndarray, hi: np.ndarray) -> np.ndarray | None:  # fmt: skip
        """The ``n`` best distinct earlier candidates for ``subset``, encoded (DE's init)."""
        df = self.frame()
        df = df[df.search.isin(searches)].sort_values(f"misfit_{subset}", kind="stable")
        pop, seen = [], set()
        for _, r in df.iterrows():
            x = np.clip([d.encode(_uncell(d, r[d.name])) for d in dd], lo, hi)
            key = tuple(np.round(x, 12))
            if key in seen:
                continue
            seen.add(key)
            pop.append(x)
            if len(pop) == n:
                break
        if len(pop) < max(5, n // 2):
            return None
        rng = np.random.default_rng(self.cfg.seed)
        while len(pop) < n:  # fill with uniform draws
            pop.append(lo + rng.random(len(dd)) * (hi - lo))
        return np.array(pop)

    def frame(self) -> pd.DataFrame:
        return pd.DataFrame(self.rows)

    def best_row(self, search: str | None, subset: str) -> int:
        col = np.array([r[f"misfit_{subset}"] for r in self.rows])
        ok = np.array([search is None or r["search"] == search for r in self.rows])
        col = np.where(ok, col, np.inf)
        return int(np.argmin(col))

    def best_misfit(self, search: str, subset: str) -> float:
        return float(self.rows[self.best_row(search, subset)][f"misfit_{subset}"])

    def settings_of(self, row: int) -> dict[str, Any]:
        r = self.rows[row]
        return {d.name: _uncell(d, r[d.name]) for d in DIMENSIONS}


def _cell(v: Any) -> Any:
    """A setting's value as a table cell (channels as 'z,phi,theta')."""
    return ",".join(v) if isinstance(v, tuple) else v


def _uncell(d: Dimension, v: Any) -> Any:
    if d.name == "jerk_channels":
        return tuple(v.split(","))
    if d.scale == "choice":
        for c in d.choices:
            if str(c) == str(v):
                return c
    if d.scale == "int_log":
        return int(v)
    return v


def run_fit(config: FitConfig | None = None,
            progress: Callable[[str], None] | None = None) -> FitResult:  # fmt: skip
    """The whole fit (module docstring); writes no file (:mod:`quadafc.study.paper_fit_report`)."""
    cfg = config or FitConfig()
    fit = _Fit(cfg, progress or (lambda _msg: None))
    timing: dict[str, float] = {}
    t0 = time.perf_counter()
    default = fit.default
    fixed = {k: v for k, v in default.items() if k not in cfg.dims}

    # quadafc's default, the first candidate: its misfit is every later table's baseline
    fit.evaluate([default], "default", 0)
    fit.search("all", "all", cfg.dims, cfg.generations, fixed)
    timing["search"] = time.perf_counter() - t0

    t1 = time.perf_counter()
    done = ["default", "all"]
    for sub in cfg.subsets:
        fit.search(sub, sub, cfg.dims, cfg.subset_generations, fixed, init_from=list(done))
        done.append(sub)
    # the whole fit again, started from the best candidates of every search so far (a
    # subset's search may have found a region the first search missed)
    if cfg.subsets:
        fit.search("all, restarted", "all", cfg.dims, cfg.subset_generations, fixed,
                   init_from=list(done))  # fmt: skip
    timing["subsets"] = time.perf_counter() - t1

    t2 = time.perf_counter()
    profiles, importance = _profiles(fit, fit.settings_of(fit.best_row(None, "all")), default)
    timing["profiles"] = time.perf_counter() - t2

    t3 = time.perf_counter()
    complexity = _complexity(fit, importance, default, fit.best_row(None, "all"))
    timing["complexity"] = time.perf_counter() - t3
    timing["total"] = time.perf_counter() - t0
    timing["simulate"] = fit.ev.seconds
    # each subset's best over every candidate of every search (a search for another subset,
    # the profiles or the complexity searches may have found a better one)
    best = {sub: fit.best_row(None, sub) for sub in ("all", *cfg.subsets)}
    setting = apply(fit.settings_of(best["all"]), cfg.base)
    return FitResult(cfg, fit.frame(), best, setting, profiles, importance, complexity,
                     timing, fit.ev.runs)  # fmt: skip


def _profiles(fit: _Fit, best: dict[str, Any],
              default: dict[str, Any]) -> tuple[pd.DataFrame, pd.DataFrame]:  # fmt: skip
    """Each searched setting moved alone from the best fit over its range, and reset to
    quadafc's default; the importance table orders them by what the reset costs. When a
    profile finds a better setting, the fit moves there and the profiles are drawn again
    (a coordinate search polishing the evolution's best; at most ``profile_rounds``
    rounds); the last round's are returned."""
    for _ in range(fit.cfg.profile_rounds):
        m0 = fit.rows[fit.best_row(None, "all")]["misfit_all"]
        prof, imp = _profile_round(fit, best, default)
        r = fit.best_row(None, "all")
        if fit.rows[r]["misfit_all"] >= m0:
            break
        best = fit.settings_of(r)
        fit.say(f"fit profiles: a better setting found (misfit {fit.rows[r]['misfit_all']:.4f}),"
                " profiling again from it")  # fmt: skip
    return prof, imp


def _profile_round(fit: _Fit, best: dict[str, Any],
                   default: dict[str, Any]) -> tuple[pd.DataFrame, pd.DataFrame]:  # fmt: skip
    cfg = fit.cfg
    cands, meta = [], []
    for name in cfg.dims:
        d = DIM[name]
        vals = d.grid(cfg.profile_points)
        if d.scale != "choice":
            vals = sorted({*vals, best[name], default[name]}, key=float)
        for v in vals:
            cands.append(best | {name: v})
            meta.append((name, v))
    start = len(fit.rows)
    fit.evaluate(cands, "profile", 0)
    rows = []
    for (name, v), rec in zip(meta, fit.rows[start:], strict=True):
        rows.append({"setting": name, "value": _cell(v), "misfit": rec["misfit_all"],
                     "is_best": _cell(v) == _cell(best[name]),
                     "is_default": _cell(v) == _cell(default[name])})  # fmt: skip
    prof = pd.DataFrame(rows)
    # the profiles' origin, evaluated in each profile (its own value of each setting)
    origin = prof[prof.is_best].misfit
    m_best = float(origin.min())
    imp = []
    for name in cfg.dims:
        p = prof[(prof.setting == name) & prof.is_default]
        reset = float(p.misfit.iloc[0]) if len(p) else math.nan
        imp.append({"setting": name, "best": _cell(best[name]), "default": _cell(default[name]),
                    "misfit_reset": reset, "cost": reset - m_best,
                    "used": bool(reset - m_best >= USED)})  # fmt: skip
    importance = pd.DataFrame(imp).sort_values("cost", ascending=False, kind="stable")
    return prof, importance.reset_index(drop=True)


def _complexity(fit: _Fit, importance: pd.DataFrame, default: dict[str, Any],
                best_row: int) -> pd.DataFrame:  # fmt: skip
    """Fits with only the first k settings (by importance) free, k = 0 (quadafc's default)
    .. ``complexity``, and the whole fit."""
    cfg = fit.cfg
    order = list(importance.setting)
    rows = []

    def row(k: Any, names: list[str], r: int) -> dict[str, Any]:
        res = np.abs(residuals(fit.values[r], fit.paper))
        return {"free_settings": k, "settings": ", ".join(names) or "(none: quadafc's default)",
                "misfit": fit.rows[r]["misfit_all"],
                "worst_pct": 100 * (math.exp(np.nanmax(res)) - 1) if np.isfinite(res).all()
                else math.nan,
                "within_10pct": int(np.sum(res <= math.log(WITHIN))), "of": len(TARGETS),
                "row": r}  # fmt: skip

    rows.append(row(0, [], 0))
    for k in range(1, min(cfg.complexity, len(order)) + 1):
        names = order[:k]
        fixed = {n: v for n, v in default.items() if n not in names}
        r = fit.search(f"complexity_{k}", "all", names, cfg.complexity_generations, fixed)
        rows.append(row(k, names, r))
    rows.append(row(len(cfg.dims), list(cfg.dims), best_row))
    return pd.DataFrame(rows)
