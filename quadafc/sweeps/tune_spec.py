"""The tuning spec: what ``quadafc tune`` searches, over which cases, for which goals.

A spec names a base scenario, the parameters to tune (any dotted scenario path, with
bounds), the cases each candidate runs on, what is minimised and how, and the search::

    name = "ilafc"
    scheme = "pid-ilafc"
    [base]                          # scenario keys (or base_file = "scenario.toml")
    duration = 20.0
    [[case]]                        # each candidate runs on every case (default: the base)
    disturbance = [{ kind = "sine", amplitude = 1.0, frequency = 1.0,
                     channels = ["z", "phi", "theta"] }]
    [ensemble]                      # optional: every case under `samples` drawn conditions
    samples = 8
    seed = 1
    parameters = { "vehicle.mass" = { dist = "uniform", low = 0.6, high = 0.7 } }
    [parameters]                    # path = [low, high]
    "pid.gains.z.kp" = [2.0, 30.0]
    [objective]
    window = [5.0, 20.0]            # s: the metrics window
    terms = { "z.rms_error" = 1.0, "z.rms_jerk" = 1e-4 }   # one weighted sum, or
    # goals = ["z.rms_error", "z.rms_jerk"]                # a Pareto search
    aggregate = "mean"              # over the cases: mean | quantile(q) | cvar(alpha)
    diverged = 1e3                  # a penalty, or "infeasible" (a constraint)
    [constraints]
    saturation = 0.05               # largest fraction of rotor samples at a limit, any case
    tilt_deg = 30                   # largest |phi|, |theta| after the window's start, any case
    [optimizer]
    method = "de"                   # de | cmaes (one objective) | nsga2 | nsga3 (goals)
    popsize = 10                    # candidates per parameter
    maxiter = 30                    # generations after the initial population
    seed = 1
    [holdout]                       # optional: the result evaluated on cases not tuned on
    case = [{ disturbance = [{ kind = "pulse", amplitude = 1.0, channels = ["z"] }] }]
    ensemble = { samples = 8, seed = 99 }
    points = 12                     # front members evaluated (the knee always among them)

docs/tuning.md lists every key; :meth:`TuneSpec.check` builds every scenario the search can
make before anything runs.
"""

from __future__ import annotations

import copy
import functools
import hashlib
import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quadafc.analysis.metrics import WINDOW_METRICS
from quadafc.control.registry import check_file_scheme, get_scheme, make_controller
from quadafc.draws import Parameter
from quadafc.errors import (
    SEED_LIMIT,
    ConfigError,
    hide_value,
    require_int,
    require_number,
    require_seed,
)
from quadafc.io import read_toml, set_path
from quadafc.optimize import METHODS, MULTI, Aggregate
from quadafc.scenario import Scenario
from quadafc.sweeps.spec import _top, load_base, private_error
from quadafc.vocabulary import TRACKED

__all__ = ["GOALS", "Ensemble", "Holdout", "TuneSpec", "load_tune_spec"]

#: One generation is one batch: beyond this the batch's memory and time are a mistake.
MAX_RUNS_PER_GENERATION = 100_000
MAX_GENERATIONS = 100_000
MAX_SAMPLES = 10_000
#: A parameter path: dotted names, each with at most one [index].
_PATH = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\[\d+\])?(\.[A-Za-z_][A-Za-z0-9_]*(\[\d+\])?)*")
#: Goals beside "axis.metric": the fraction of rotor samples at a limit (clipped without
#: rotor dynamics), over the whole run.
RUN_GOALS = ("saturation",)
GOALS = tuple(f"{a}.{m}" for a in TRACKED for m in WINDOW_METRICS) + RUN_GOALS
_ENSEMBLE_DISTS = ("uniform", "normal", "list")


def _table(field: str, value: Any) -> dict:
    if not isinstance(value, dict):
        raise ConfigError(field, value, "a table")
    return value


def _keys(field: str, table: dict, allowed: tuple[str, ...]) -> None:
    for k in table:
        if k not in allowed:
            raise ConfigError(f"{field}.{k}", table[k], "one of " + ", ".join(allowed))


def _cases(field: str, cases: Any) -> tuple[dict, ...]:
    if not isinstance(cases, list) or not cases or not all(isinstance(c, dict) for c in cases):
        raise ConfigError(field, cases, "a non-empty array of tables of scenario keys")
    for c, case in enumerate(cases):
        if "scheme" in case:  # the spec's scheme is the one tuned: a case's would be lost
            why = "no scheme in a case (the spec's top-level scheme is tuned on every case)"
            raise ConfigError(f"{field}[{c}].scheme", case["scheme"], why)
    return tuple(cases)


@dataclass(frozen=True)
class Ensemble:
    """``samples`` conditions drawn for every case: draw i from
    ``default_rng(SeedSequence(seed, spawn_key=(i,)))`` over ``parameters``; each draw also
    gets its own noise and turbulence seed, from ``seed``, the case's own seed and the case's
    index (unless ``seed`` is among the parameters), the same for every candidate (common
    random numbers)."""

    samples: int = 1
    seed: int = 0
    parameters: tuple[Parameter, ...] = ()

    @classmethod
    def parse(cls, field: str, table: Any) -> Ensemble:
        t = _table(field, table)
        _keys(field, t, ("samples", "seed", "parameters"))
        params = _table(f"{field}.parameters", t.get("parameters", {}))
        return cls(
            samples=require_int(f"{field}.samples", t.get("samples", 1), minimum=1),
            seed=require_seed(f"{field}.seed", t.get("seed", 0)),
            parameters=tuple(Parameter.parse(k, v, f"{field}.parameters", _ENSEMBLE_DISTS)
                             for k, v in params.items()),
        )  # fmt: skip

    def draws(self, i: int) -> dict[str, Any]:
        rng = np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(i,)))
        return {p.path: p.draw(rng, 0) for p in self.parameters}

    def member_seed(self, i: int, base_seed: int, case: int) -> int | None:
        trivial = self.samples == 1 and not self.parameters
        if trivial or any(p.path == "seed" for p in self.parameters):
            return None
        ss = np.random.SeedSequence([self.seed, base_seed, case], spawn_key=(i,))
        return int(ss.generate_state(1, np.uint32)[0]) % SEED_LIMIT

    def digest_data(self) -> list:
        return [self.samples, self.seed, [[p.path, p.dist, p.args] for p in self.parameters]]


@dataclass(frozen=True)
class Member:
    """One case of the ensemble: ``case`` (the index of its ``[[case]]``) under ``draws``,
    with ``seed`` (None: the case's own)."""

    case: int
    sample: int
    draws: dict[str, Any]
    seed: int | None


def members(base: dict, cases: tuple[dict, ...], ens: Ensemble) -> tuple[Member, ...]:
    out = []
    for c, case in enumerate(cases):
        base_seed = int(_merged(base, case).get("seed", 0))
        for i in range(ens.samples):
            out.append(Member(c, i, ens.draws(i), ens.member_seed(i, base_seed, c)))
    return tuple(out)


@dataclass(frozen=True)
class Holdout:
    """Held-out cases (``[holdout]``): the tuned result is evaluated on them after the
    search, never during it; ``points`` front members at most (the knee always)."""

    cases: tuple[dict, ...]
    ensemble: Ensemble
    points: int = 12


_MEAN = Aggregate()
_ONE = Ensemble()


@dataclass(frozen=True)
class TuneSpec:
    """A parsed tuning spec (module docstring)."""

    name: str
    scheme: str
    base: dict
    cases: tuple[dict, ...]
    parameters: tuple[tuple[str, float, float], ...]
    window: tuple[float, float]
    terms: tuple[tuple[str, str, float], ...]
    diverged: float
    popsize: int
    maxiter: int
    seed: int
    #: The base's keys read from base_file: errors show their type, not their value.
    private: tuple[str, ...] = ()
    #: The goals of a Pareto search ("axis.metric" or "saturation"); empty: ``terms``.
    goals: tuple[str, ...] = ()
    aggregate: Aggregate = _MEAN
    #: True: a candidate that diverges on any case is infeasible, not penalised.
    infeasible_divergence: bool = False
    #: The largest fraction of rotor samples at a limit on any case (None: no constraint).
    saturation: float | None = None
    #: The largest |phi| or |theta| after the window's start on any case, degrees, from the
    #: state recorded every TILT_EVERY plant steps (None: no constraint).
    tilt_deg: float | None = None
    method: str = "de"
    ensemble: Ensemble = _ONE
    holdout: Holdout | None = None

    @classmethod
    def from_dict(cls, data: dict, base_dir: Path | None = None) -> TuneSpec:
        allowed = {"name", "scheme", "base", "base_file", "case", "ensemble", "parameters",
                   "objective", "constraints", "optimizer", "holdout"}  # fmt: skip
        for k in data:
            if k not in allowed:
                raise ConfigError(k, data[k], "a tuning key: " + ", ".join(sorted(allowed)))
        name = data.get("name", "tune")
        # The name becomes a folder name (results-tune-NAME): it must not leave that folder.
        if not isinstance(name, str) or not name or any(c in name for c in "/\\\0") or ".." in name:
            raise ConfigError("name", name, "a non-empty name without '/', '\\' or '..'")
        base, private = load_base(data, base_dir)
        scheme = data.get("scheme", base.get("scheme", "pid"))
        if base_dir is not None:  # read from a file: its import path must be trusted
            check_file_scheme(scheme, "scheme", base_dir)
        get_scheme(scheme, "scheme")
        cases = _cases("case", data.get("case", [{}]))
        ensemble = Ensemble.parse("ensemble", data.get("ensemble", {}))
        params = data.get("parameters")
        if not isinstance(params, dict) or not params:
            raise ConfigError("parameters", params, 'a table of path = [low, high], e.g. '
                              '"pid.gains.z.kp" = [2.0, 20.0]')  # fmt: skip
        bounds = []
        for path, b in params.items():
            f = f"parameters.{path}"
            if not isinstance(b, list) or len(b) != 2:
                raise ConfigError(f, b, "[low, high]")
            if not _PATH.fullmatch(path):
                raise ConfigError(f, b, 'a dotted scenario path such as "pid.gains.z.kp" or '
                                  '"disturbance[0].amplitude"')  # fmt: skip
            lo, hi = require_number(f"{f}[0]", b[0]), require_number(f"{f}[1]", b[1])
            if not lo < hi:
                raise ConfigError(f, b, "low < high")
            bounds.append((path, lo, hi))
        obj = _table("objective", data.get("objective", {}))
        _keys("objective", obj, ("window", "terms", "goals", "aggregate", "diverged"))
        dur = float(base.get("duration", 20.0))
        window = obj.get("window", [min(5.0, dur / 2), dur])
        if not isinstance(window, list) or len(window) != 2:
            raise ConfigError("objective.window", window, "[start, end] in s")
        for w in (0, 1):
            require_number(f"objective.window[{w}]", window[w], nonneg=True)
        if not 0 <= window[0] < window[1]:
            raise ConfigError("objective.window", window, "[t0, t1] in s with 0 <= t0 < t1")
        goals = _goals(obj)
        terms = _terms(obj) if not goals else ()
        opt = _table("optimizer", data.get("optimizer", {}))
        _keys("optimizer", opt, ("method", "popsize", "maxiter", "seed"))
        method = opt.get("method", "nsga2" if len(goals) > 1 else "de")
        if method not in METHODS:
            raise ConfigError("optimizer.method", method, "one of " + ", ".join(METHODS))
        n_obj = max(len(goals), 1)
        if method in MULTI and n_obj < 2:
            raise ConfigError("optimizer.method", method, "de or cmaes for one objective "
                              f"({method} needs objective.goals with two or more)")  # fmt: skip
        if method not in MULTI and n_obj > 1:
            raise ConfigError("optimizer.method", method, f"{' or '.join(MULTI)} for "
                              f"{n_obj} goals (de and cmaes minimise one objective)")  # fmt: skip
        div = obj.get("diverged", "infeasible" if method in MULTI else 1e3)
        infeasible = div == "infeasible"
        penalty = 1e3 if infeasible else require_number("objective.diverged", div,
                                                        positive=True)  # fmt: skip
        aggregate = Aggregate.parse("objective.aggregate", obj.get("aggregate", "mean"))
        if aggregate.robust and len(cases) * ensemble.samples < 2:
            raise ConfigError("objective.aggregate", str(aggregate), '"mean" for one case (a '
                              "quantile or CVaR of one case is that case: add [[case]] "
                              "tables or ensemble.samples)")  # fmt: skip
        con = _table("constraints", data.get("constraints", {}))
        _keys("constraints", con, ("saturation", "tilt_deg"))
        tilt = con.get("tilt_deg")
        if tilt is not None:
            tilt = require_number("constraints.tilt_deg", tilt, positive=True)
            if tilt >= 90:
                raise ConfigError("constraints.tilt_deg", tilt, "an angle in (0, 90) degrees")
        sat = con.get("saturation")
        if sat is not None:
            sat = require_number("constraints.saturation", sat, nonneg=True)
            if sat > 1:
                raise ConfigError("constraints.saturation", sat, "a fraction in [0, 1]")
        holdout = _holdout(data.get("holdout"))
        if (holdout is not None and holdout.cases == cases
                and holdout.ensemble.seed == ensemble.seed):  # fmt: skip
            raise ConfigError("holdout.ensemble.seed", holdout.ensemble.seed, "another seed than "
                              "ensemble.seed, or other cases: held-out conditions are ones the "
                              "search never saw")  # fmt: skip
        return cls(
            name=name, scheme=scheme, base=base, cases=cases,
            parameters=tuple(bounds),
            window=(require_number("objective.window[0]", window[0], nonneg=True),
                    require_number("objective.window[1]", window[1], positive=True)),
            terms=terms, diverged=penalty,
            popsize=require_int("optimizer.popsize", opt.get("popsize", 10), minimum=2),
            maxiter=require_int("optimizer.maxiter", opt.get("maxiter", 30), minimum=1),
            seed=require_seed("optimizer.seed", opt.get("seed", 0)), private=private,
            goals=goals, aggregate=aggregate, infeasible_divergence=infeasible,
            saturation=sat, tilt_deg=tilt, method=method, ensemble=ensemble,
            holdout=holdout,
        )  # fmt: skip

    # -- sizes and names -------------------------------------------------------------------
    @functools.cached_property
    def members(self) -> tuple[Member, ...]:
        """Every case under every ensemble draw, case by case."""
        return members(self.base, self.cases, self.ensemble)

    @property
    def n_cases(self) -> int:
        return len(self.cases) * self.ensemble.samples

    @property
    def n_obj(self) -> int:
        return max(len(self.goals), 1)

    @property
    def objective_names(self) -> tuple[str, ...]:
        """The goals, or "objective" for a weighted sum."""
        return self.goals or ("objective",)

    @property
    def constraint_names(self) -> tuple[str, ...]:
        out = ("diverged",) if self.infeasible_divergence else ()
        out += ("saturation",) if self.saturation is not None else ()
        return out + (("tilt",) if self.tilt_deg is not None else ())

    @property
    def population(self) -> int:
        return self.popsize * len(self.parameters)

    @property
    def runs_per_generation(self) -> int:
        """Candidates (popsize x parameters) times cases: one batch per generation."""
        return self.population * self.n_cases

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return (np.array([b[1] for b in self.parameters]),
                np.array([b[2] for b in self.parameters]))  # fmt: skip

    # -- scenarios ---------------------------------------------------------------------------
    def check(self) -> None:
        """Build every scenario the search can make before anything runs or is written: each
        case (and held-out case) under every ensemble draw, then each parameter at its low and
        at its high bound (the others at their midpoints) on every case, and the scheme's
        controller on the first; the objective window inside every case's run. Raises
        :class:`ConfigError` naming the spec's own key (``case[1].bogus``,
        ``parameters.pid.gains.z.kpp``, ``objective.window``)."""
        if self.runs_per_generation > MAX_RUNS_PER_GENERATION:
            raise ConfigError("optimizer.popsize", self.popsize, f"at most "
                              f"{MAX_RUNS_PER_GENERATION:,} runs per generation (popsize x "
                              f"{len(self.parameters)} parameters x {self.n_cases} "
                              "cases)")  # fmt: skip
        if self.maxiter > MAX_GENERATIONS:
            raise ConfigError("optimizer.maxiter", self.maxiter, f"at most {MAX_GENERATIONS:,}")
        for field, ens in (
            ("ensemble", self.ensemble),
            ("holdout.ensemble", self.holdout and self.holdout.ensemble),
        ):
            if ens and ens.samples > MAX_SAMPLES:
                raise ConfigError(f"{field}.samples", ens.samples, f"at most {MAX_SAMPLES:,}")
        lo, hi = self.bounds()
        mid = (lo + hi) / 2
        sets = [("case", self.cases, self.members)]
        if self.holdout is not None:
            sets.append(("holdout.case", self.holdout.cases, self.holdout_members))
        for label, cases, mems in sets:
            for k, mem in enumerate(mems):
                case = cases[mem.case]
                where = f"{label}[{mem.case}]"
                try:
                    scn = self._scenario(None, case, mem, f"{self.name}-{k}")
                except ConfigError as e:
                    if e.field in mem.draws:
                        raise ConfigError(f"{label.split('.')[0].replace('case', 'ensemble')}"
                                          f".parameters.{e.field}", e.value,
                                          e.allowed) from None  # fmt: skip
                    if _top(e.field) in case:
                        raise ConfigError(f"{where}.{e.field}", e.value, e.allowed) from None
                    raise private_error(e, self.private) from None
                if self.window[1] > scn.duration:
                    why = (f"[t0, t1] inside every case's run ({where} lasts "
                           f"{scn.duration:g} s)")  # fmt: skip
                    raise ConfigError("objective.window", list(self.window), why)
                if label != "case" or mem.sample > 0:
                    continue
                for i, (path, plo, phi) in enumerate(self.parameters):
                    for v in (plo, phi):
                        x = mid.copy()
                        x[i] = v
                        try:
                            scn = self._scenario(x, case, mem, self.name)
                        except ConfigError as e:
                            if e.field != path and _top(e.field) in self.private:
                                e = hide_value(e, "base_file")
                            why = (f"bounds every case takes (at {v:g} on case {mem.case}: "
                                   f"{e.field}: got {e.value!r}; allowed: "
                                   f"{e.allowed})")  # fmt: skip
                            raise ConfigError(f"parameters.{path}", [plo, phi], why) from None
                if k == 0:
                    make_controller(scn.scheme, scn.controller).params(scn)

    @functools.cached_property
    def holdout_members(self) -> tuple[Member, ...]:
        if self.holdout is None:
            return ()
        return members(self.base, self.holdout.cases, self.holdout.ensemble)

    def digest(self) -> str:
        """SHA-256 of what the search depends on, which ``--resume`` must match: not the
        ``name`` (a label), ``optimizer.maxiter`` (raised to run more generations) nor the
        ``[holdout]`` (evaluated after the search)."""
        data: dict[str, Any] = {
            "scheme": self.scheme,
            "base": self.base,
            "cases": list(self.cases),
            "parameters": [list(p) for p in self.parameters],
            "window": list(self.window),
            "terms": [list(t) for t in self.terms],
            "diverged": self.diverged,
            "popsize": self.popsize,
            "seed": self.seed,
        }
        # Keys added with the robust search: present only when set, so a spec without them
        # keeps its digest.
        extra = {"goals": list(self.goals), "aggregate": str(self.aggregate),
                 "infeasible": self.infeasible_divergence, "saturation": self.saturation,
                 "tilt_deg": self.tilt_deg, "method": self.method,
                 "ensemble": self.ensemble.digest_data()}  # fmt: skip
        default = {"goals": [], "aggregate": "mean", "infeasible": False, "saturation": None,
                   "tilt_deg": None, "method": "de",
                   "ensemble": Ensemble().digest_data()}  # fmt: skip
        data.update({k: v for k, v in extra.items() if v != default[k]})
        text = json.dumps(data, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()

    def _scenario(self, values: np.ndarray | None, case: dict, mem: Member,
                  name: str) -> Scenario:  # fmt: skip
        d = _merged(self.base, case)
        for path, v in mem.draws.items():
            set_path(d, path, v, "ensemble.parameters")
        if mem.seed is not None:
            d["seed"] = mem.seed
        d["scheme"] = self.scheme
        if values is not None:  # None: the case as given (its own errors, checked first)
            d["metrics"] = {**d.get("metrics", {}), "window": list(self.window)}
            for (path, _, _), v in zip(self.parameters, values, strict=True):
                set_path(d, path, float(v))
        return Scenario.from_dict(d, name=name)

    def scenario(self, values: np.ndarray, case: int, holdout: bool = False) -> Scenario:
        """The scenario of candidate ``values`` on member ``case`` of the ensemble (of the
        held-out ensemble with ``holdout``)."""
        mems = self.holdout_members if holdout else self.members
        cases = self.holdout.cases if holdout and self.holdout else self.cases
        mem = mems[case]
        tag = "holdout-" if holdout else ""
        return self._scenario(values, cases[mem.case], mem, f"{self.name}-{tag}{case}")

    def fragment(self, values: np.ndarray) -> dict:
        """The tuned values as a nested scenario table."""
        out: dict = {}
        for (path, _, _), v in zip(self.parameters, values, strict=True):
            set_path(out, path, float(v))
        return out


def _goals(obj: dict) -> tuple[str, ...]:
    if "goals" not in obj:
        return ()
    goals = obj["goals"]
    if "terms" in obj:
        raise ConfigError("objective.goals", goals, "goals or terms, not both (terms: one "
                          "weighted sum; goals: a Pareto search over each)")  # fmt: skip
    if not isinstance(goals, list) or not goals:
        raise ConfigError("objective.goals", goals, 'a list such as ["z.rms_error", '
                          '"z.rms_jerk"]')  # fmt: skip
    for i, g in enumerate(goals):
        if g not in GOALS:
            raise ConfigError(f"objective.goals[{i}]", g, "axis.metric with axis in "
                              f"{', '.join(TRACKED)} and metric in {', '.join(WINDOW_METRICS)}"
                              f", or {', '.join(RUN_GOALS)}")  # fmt: skip
    if len(set(goals)) != len(goals):
        raise ConfigError("objective.goals", goals, "each goal once")
    return tuple(goals)


def _terms(obj: dict) -> tuple[tuple[str, str, float], ...]:
    terms_in = obj.get("terms", {"z.rms_error": 1.0})
    if not isinstance(terms_in, dict) or not terms_in:
        raise ConfigError("objective.terms", terms_in, 'a table of "axis.metric" = weight')
    terms = []
    for key, w in terms_in.items():
        axis, _, metric = key.partition(".")
        if key not in RUN_GOALS and (axis not in TRACKED or metric not in WINDOW_METRICS):
            raise ConfigError(f"objective.terms.{key}", w,
                              f"axis.metric with axis in {', '.join(TRACKED)} and metric in "
                              f"{', '.join(WINDOW_METRICS)}, or "
                              f"{', '.join(RUN_GOALS)}")  # fmt: skip
        terms.append((axis, metric, require_number(f"objective.terms.{key}", w, nonneg=True)))
    return tuple(terms)


def _holdout(table: Any) -> Holdout | None:
    if table is None:
        return None
    t = _table("holdout", table)
    _keys("holdout", t, ("case", "ensemble", "points"))
    if "case" not in t and "ensemble" not in t:
        raise ConfigError("holdout", t, "case = [...] and/or an ensemble = { samples, seed, "
                          "parameters } of conditions not tuned on")  # fmt: skip
    return Holdout(
        cases=_cases("holdout.case", t.get("case", [{}])),
        ensemble=Ensemble.parse("holdout.ensemble", t.get("ensemble", {})),
        points=require_int("holdout.points", t.get("points", 12), minimum=1),
    )


def _merged(base: dict, changes: dict) -> dict:
    """``base`` with ``changes`` merged in table by table (a case's ``[case.sensors]`` with
    only ``accelerometer`` keeps the base's other sensor keys); arrays are replaced."""
    out = copy.deepcopy(base)
    for k, v in changes.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merged(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def load_tune_spec(path: str | Path) -> TuneSpec:
    """The tuning spec in the TOML file ``path`` (its ``base_file`` relative to it)."""
    p = Path(path)
    return TuneSpec.from_dict(read_toml(p, "spec", "TOML tuning spec"), base_dir=p.parent)
