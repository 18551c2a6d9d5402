"""Gain tuning on the batch engine: ``quadafc tune SPEC.toml``.

A tuning spec names a base scenario, the parameters to tune (any dotted scenario path, as
in a sweep, with bounds), the cases to evaluate each candidate on (changes to the base:
disturbances, seeds) and an objective, a weighted sum of windowed metrics averaged over the
cases::

    name = "ilafc"
    scheme = "pid-ilafc"
    [base]                          # scenario keys (or base_file = "scenario.toml")
    duration = 20.0
    [[case]]                        # each candidate runs on every case (default: the base)
    disturbance = [{ kind = "sine", amplitude = 1.0, frequency = 1.0,
                     channels = ["z", "phi", "theta"] }]
    [parameters]                    # path = [low, high]
    "pid.gains.z.kp" = [2.0, 30.0]
    "afc.inertia_factor" = [0.5, 1.5]
    [objective]
    window = [5.0, 20.0]            # s: the metrics window
    terms = { "z.rms_error" = 1.0, "z.rms_jerk" = 1e-4 }   # axis.metric = weight
    diverged = 1e3                  # the objective of a candidate that diverges on any case
    [optimizer]
    popsize = 10                    # candidates per parameter (scipy's popsize)
    maxiter = 30                    # generations
    seed = 1

The optimiser is ``scipy.optimize.differential_evolution`` with ``vectorized=True`` and
``updating="deferred"``: each generation is one call evaluating the whole population, which
quadafc turns into one batch of (population x cases) lanes of ``simulate_metrics``.
Differential evolution needs no gradient (the objective is not smooth: clipping,
saturation, divergence) and is in SciPy, already a dependency; CMA-ES would add a package
for a similar result. ``polish`` is off (a gradient method on this objective would spend
serial runs for little). The search is seeded: same spec, same result.

The spec is checked whole before anything runs (:meth:`TuneSpec.check`). Resumable: after
every generation the folder ``OUT`` is replaced as a whole (a manifest, the population, its
energies and the spec's :meth:`TuneSpec.digest` in ``OUT/population.npz``); ``--resume``
starts from it (``init=`` the saved population) when the digest matches, or only writes
the outputs when every generation ran. The result: ``OUT/best.toml`` (the tuned values as
a scenario fragment), ``OUT/history.csv`` (best and mean objective per generation),
``OUT/convergence.png``, ``OUT/result.json``.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import re
import time
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quadafc.analysis.metrics import WINDOW_METRICS
from quadafc.control.registry import check_file_scheme, get_scheme, make_controller
from quadafc.errors import (
    SEED_LIMIT,
    ConfigError,
    hide_value,
    require_int,
    require_number,
    require_seed,
)
from quadafc.io import read_toml, set_path
from quadafc.scenario import Scenario
from quadafc.sweeps.spec import _top, load_base, private_error
from quadafc.vocabulary import TRACKED

__all__ = ["TuneResult", "TuneSpec", "load_tune_spec", "tune"]

_AXES = TRACKED
#: One generation is one batch: beyond this the batch's memory and time are a mistake.
MAX_RUNS_PER_GENERATION = 100_000
MAX_GENERATIONS = 100_000
#: A parameter path: dotted names, each with at most one [index].
_PATH = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\[\d+\])?(\.[A-Za-z_][A-Za-z0-9_]*(\[\d+\])?)*")


def _seed(value: Any) -> int:
    return require_seed("optimizer.seed", value)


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

    @classmethod
    def from_dict(cls, data: dict, base_dir: Path | None = None) -> TuneSpec:
        allowed = {"name", "scheme", "base", "base_file", "case", "parameters", "objective",
                   "optimizer"}  # fmt: skip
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
        cases = data.get("case", [{}])
        if not isinstance(cases, list) or not cases or not all(isinstance(c, dict) for c in cases):
            raise ConfigError("case", cases, "an array of tables of scenario keys: [[case]]")
        for c, case in enumerate(cases):
            if "scheme" in case:  # the spec's scheme is the one tuned: a case's would be lost
                why = "no scheme in a case (the spec's top-level scheme is tuned on every case)"
                raise ConfigError(f"case[{c}].scheme", case["scheme"], why)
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
        obj = data.get("objective", {})
        if not isinstance(obj, dict):
            raise ConfigError("objective", obj, "a table")
        for k in obj:
            if k not in ("window", "terms", "diverged"):
                raise ConfigError(f"objective.{k}", obj[k], "one of window, terms, diverged")
        dur = float(base.get("duration", 20.0))
        window = obj.get("window", [min(5.0, dur / 2), dur])
        if not isinstance(window, list) or len(window) != 2:
            raise ConfigError("objective.window", window, "[start, end] in s")
        terms_in = obj.get("terms", {"z.rms_error": 1.0})
        if not isinstance(terms_in, dict) or not terms_in:
            raise ConfigError("objective.terms", terms_in, 'a table of "axis.metric" = weight')
        terms = []
        for key, w in terms_in.items():
            axis, _, metric = key.partition(".")
            if axis not in _AXES or metric not in WINDOW_METRICS:
                raise ConfigError(f"objective.terms.{key}", w,
                                  f"axis.metric with axis in {', '.join(_AXES)} and metric in "
                                  f"{', '.join(WINDOW_METRICS)}")  # fmt: skip
            terms.append((axis, metric, require_number(f"objective.terms.{key}", w, nonneg=True)))
        opt = data.get("optimizer", {})
        if not isinstance(opt, dict):
            raise ConfigError("optimizer", opt, "a table")
        for k in opt:
            if k not in ("popsize", "maxiter", "seed"):
                raise ConfigError(f"optimizer.{k}", opt[k], "one of popsize, maxiter, seed")
        for w in (0, 1):
            require_number(f"objective.window[{w}]", window[w], nonneg=True)
        if not 0 <= window[0] < window[1]:
            raise ConfigError("objective.window", window, "[t0, t1] in s with 0 <= t0 < t1")
        return cls(
            name=name, scheme=scheme, base=base, cases=tuple(cases),
            parameters=tuple(bounds),
            window=(require_number("objective.window[0]", window[0], nonneg=True),
                    require_number("objective.window[1]", window[1], positive=True)),
            terms=tuple(terms),
            diverged=require_number("objective.diverged", obj.get("diverged", 1e3),
                                    positive=True),
            popsize=require_int("optimizer.popsize", opt.get("popsize", 10), minimum=2),
            maxiter=require_int("optimizer.maxiter", opt.get("maxiter", 30), minimum=1),
            seed=_seed(opt.get("seed", 0)), private=private,
        )  # fmt: skip

    @property
    def runs_per_generation(self) -> int:
        """Candidates (popsize x parameters) times cases: one batch per generation."""
        return self.popsize * len(self.parameters) * len(self.cases)

    def check(self) -> None:
        """Build every scenario the search can make before anything runs or is written: each
        case as given, then each parameter at its low and at its high bound (the others at
        their midpoints), and the scheme's controller on the first; the objective window
        inside every case's run. Raises :class:`ConfigError` naming the spec's own key
        (``case[1].bogus``, ``parameters.pid.gains.z.kpp``, ``objective.window``)."""
        if self.runs_per_generation > MAX_RUNS_PER_GENERATION:
            raise ConfigError("optimizer.popsize", self.popsize, f"at most "
                              f"{MAX_RUNS_PER_GENERATION:,} runs per generation (popsize x "
                              f"{len(self.parameters)} parameters x {len(self.cases)} "
                              "cases)")  # fmt: skip
        if self.maxiter > MAX_GENERATIONS:
            raise ConfigError("optimizer.maxiter", self.maxiter, f"at most {MAX_GENERATIONS:,}")
        mid = np.array([(lo + hi) / 2 for _, lo, hi in self.parameters])
        for c, case in enumerate(self.cases):
            d = _merged(self.base, case)
            d["scheme"] = self.scheme
            try:
                scn = Scenario.from_dict(d, name=f"{self.name}-{c}")
            except ConfigError as e:
                if _top(e.field) in case:
                    raise ConfigError(f"case[{c}].{e.field}", e.value, e.allowed) from None
                raise private_error(e, self.private) from None
            if self.window[1] > scn.duration:
                why = f"[t0, t1] inside every case's run (case {c} lasts {scn.duration:g} s)"
                raise ConfigError("objective.window", list(self.window), why)
            for i, (path, lo, hi) in enumerate(self.parameters):
                for v in (lo, hi):
                    x = mid.copy()
                    x[i] = v
                    try:
                        scn = self.scenario(x, c)
                    except ConfigError as e:
                        if e.field != path and _top(e.field) in self.private:
                            e = hide_value(e, "base_file")
                        why = (f"bounds every case takes (at {v:g} on case {c}: {e.field}: "
                               f"got {e.value!r}; allowed: {e.allowed})")  # fmt: skip
                        raise ConfigError(f"parameters.{path}", [lo, hi], why) from None
            if c == 0:
                make_controller(scn.scheme, scn.controller).params(scn)

    def digest(self) -> str:
        """SHA-256 of what the search depends on, which ``--resume`` must match: not the
        ``name`` (a label) nor ``optimizer.maxiter`` (raised to run more generations)."""
        data = {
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
        text = json.dumps(data, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()

    def scenario(self, values: np.ndarray, case: int) -> Scenario:
        """The scenario of candidate ``values`` on case ``case``."""
        d = _merged(self.base, self.cases[case])
        d["scheme"] = self.scheme
        d["metrics"] = {**d.get("metrics", {}), "window": list(self.window)}
        for (path, _, _), v in zip(self.parameters, values, strict=True):
            set_path(d, path, float(v))
        return Scenario.from_dict(d, name=f"{self.name}-{case}")

    def fragment(self, values: np.ndarray) -> dict:
        """The tuned values as a nested scenario table."""
        out: dict = {}
        for (path, _, _), v in zip(self.parameters, values, strict=True):
            set_path(out, path, float(v))
        return out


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
    p = Path(path)
    return TuneSpec.from_dict(read_toml(p, "spec", "TOML tuning spec"), base_dir=p.parent)


@dataclass
class TuneResult:
    spec: TuneSpec
    best: np.ndarray
    objective: float
    history: list[dict[str, float]]
    evaluations: int
    seconds: float


def evaluate(spec: TuneSpec, population: np.ndarray) -> np.ndarray:
    """The objective of every candidate (rows of ``population``) in one batch."""
    from quadafc.sim.engine import simulate_metrics

    n = population.shape[0]
    nc = len(spec.cases)
    scns = []
    for i in range(n):
        for c in range(nc):
            try:
                scns.append(spec.scenario(population[i], c))
            except ConfigError as e:  # a value inside the bounds the scenario refuses
                values = {p[0]: float(v) for p, v in zip(spec.parameters, population[i],
                                                          strict=True)}  # fmt: skip
                raise ConfigError("parameters", values, f"bounds within which every value "
                                  f"makes a valid scenario (case {c} at these values: "
                                  f"{e.field}: {e.allowed})") from None  # fmt: skip
    mets = simulate_metrics(scns)
    out = np.zeros(n)
    for i in range(n):
        total = 0.0
        for c in range(nc):
            m = mets[i * nc + c]
            w = m.get("window")
            if m["outcome"] != "completed" or not w:
                total = math.inf
                break
            for axis, metric, weight in spec.terms:
                v = w["axes"][axis][metric]
                total += weight * (v if v is not None and math.isfinite(v) else math.inf)
        out[i] = total / nc if math.isfinite(total) else spec.diverged
    return out


#: The search's state in a tuning folder, replaced with the folder after every generation.
STATE = "population.npz"
#: Written with the final outputs: a folder holding it is a finished tuning.
RESULT = "result.json"


def _history(rows: Any) -> list[dict[str, float]]:
    return [{"generation": int(g), "best": float(b), "mean": float(m)} for g, b, m in rows]


def _read_state(out: Path) -> dict[str, Any]:
    """The saved search of the tuning folder ``out`` (:data:`STATE`)."""
    path = out / STATE
    try:
        with np.load(path, allow_pickle=False) as z:
            state = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as e:
        raise ConfigError("--resume", str(path),
                          f"a readable {STATE} ({type(e).__name__})") from None  # fmt: skip
    keys = ("population", "energies", "history", "evaluations", "seconds", "spec_sha256")
    missing = [k for k in keys if k not in state]
    if missing:
        raise ConfigError("--resume", str(path), f"a {STATE} this quadafc wrote (it lacks "
                          f"{', '.join(missing)})")  # fmt: skip
    pop, energies, hist = state["population"], state["energies"], state["history"]
    try:
        ok = (pop.ndim == 2 and energies.shape == (pop.shape[0],) and hist.ndim == 2
              and hist.shape[1] == 3 and np.isfinite(pop).all() and np.isfinite(hist).all()
              and not np.isnan(energies).any() and state["spec_sha256"].shape == ()
              and state["evaluations"].shape == () and state["seconds"].shape == ())  # fmt: skip
    except (TypeError, AttributeError):
        ok = False
    if not ok:
        raise ConfigError("--resume", str(path), f"a {STATE} this quadafc wrote (its arrays "
                          "have other shapes or values)")  # fmt: skip
    return state


def _save(folder: Path, state: dict[str, Any], history: list[dict[str, float]]) -> None:
    """The search's state and history into the (temporary) folder ``folder``."""
    import pandas as pd

    from quadafc.io import write_csv

    hist = np.array([[h["generation"], h["best"], h["mean"]] for h in history]).reshape(-1, 3)
    with (folder / STATE).open("wb") as f:
        np.savez(f, **state, history=hist)
    write_csv(folder / "history.csv", pd.DataFrame(history, columns=["generation", "best", "mean"]))


def _write_outputs(folder: Path, res: TuneResult, source: str) -> None:
    """best.toml (unless every candidate diverged), result.json and convergence.png."""
    from quadafc import _toml
    from quadafc.io import write_json
    from quadafc.plots import save_figure, tuning_figure

    spec = res.spec
    best = dict(zip((p[0] for p in spec.parameters), map(float, res.best), strict=True))
    if res.objective < spec.diverged:
        head = (f"Tuned by quadafc tune {source} (objective {res.objective:.6g}); merge into "
                "a scenario file.")  # fmt: skip
        text = _toml.dumps(spec.fragment(res.best), header=head)
        (folder / "best.toml").write_text(text, encoding="utf-8")
    write_json(folder / RESULT, {"objective": res.objective, "best": best,
                                 "evaluations": res.evaluations, "seconds": res.seconds,
                                 "generations": len(res.history)})  # fmt: skip
    save_figure(tuning_figure(res.history, spec.name), folder / "convergence", ["png"])


def _start(spec: TuneSpec, out: Path, resume: bool, force: bool) -> dict[str, Any] | None:
    """The saved search to continue in ``out`` (``resume``), checked against ``spec``; None
    for a fresh search, after refusing a non-empty ``out`` without ``force``."""
    from quadafc.results_folder import owner

    if not resume:
        if out.is_dir() and any(out.iterdir()) and not force:
            raise ConfigError("--out", str(out), "an empty or new folder (or --resume to "
                              "continue the tuning saved there, --force to start "
                              "afresh)")  # fmt: skip
        return None
    if owner(out) != "tune" or not (out / STATE).is_file():
        raise ConfigError("--resume", str(out), f"a folder 'quadafc tune' wrote, with {STATE}")
    state = _read_state(out)
    digest = str(state["spec_sha256"]) if "spec_sha256" in state else None
    if digest != spec.digest():
        raise ConfigError("--resume", str(out), "the spec that started this tuning (the SHA-256 "
                          "of its scheme, base, cases, parameters, objective, popsize and seed "
                          "differs; only name and optimizer.maxiter may change)")  # fmt: skip
    pop, dim = state.get("population"), len(spec.parameters)
    lo = np.array([b[1] for b in spec.parameters])
    hi = np.array([b[2] for b in spec.parameters])
    if pop is None or pop.ndim != 2 or pop.shape[1] != dim or (pop < lo).any() or (pop > hi).any():
        raise ConfigError("--resume", str(out / STATE), f"a population of {dim} parameters "
                          "within the spec's bounds")  # fmt: skip
    done = len(state["history"])
    if done >= spec.maxiter and (out / RESULT).is_file():
        raise ConfigError("--resume", str(out), f"a tuning with generations left (it has "
                          f"{done} of optimizer.maxiter = {spec.maxiter}: raise maxiter to go "
                          "on)")  # fmt: skip
    return state


def _search(spec: TuneSpec, init: Any, history: list[dict[str, float]], evals: int,
            seconds: float, say: Callable[[str], None], out: Path | None = None,
            argv: list[str] | None = None,
            force: bool = False) -> tuple[TuneResult, dict[str, Any]]:  # fmt: skip
    """Differential evolution from ``init`` (None: a Latin hypercube) for the generations
    ``history`` leaves; with ``out``, the folder replaced after each generation."""
    from scipy.optimize import differential_evolution

    from quadafc.results_folder import replacing

    lo = np.array([b[1] for b in spec.parameters])
    hi = np.array([b[2] for b in spec.parameters])
    dim = lo.size
    state: dict[str, Any] = {}
    counted = {"evals": evals, "first": True}
    t0 = time.perf_counter()

    def objective(xt: np.ndarray) -> np.ndarray:  # scipy passes (dim, S)
        pop = np.atleast_2d(xt.T) if xt.ndim == 2 else xt[None, :]
        counted["evals"] += pop.shape[0]
        return evaluate(spec, pop)

    def callback(intermediate_result: Any) -> None:
        res = intermediate_result
        energies = np.asarray(res.population_energies, dtype=float)
        gen = len(history)
        history.append({"generation": gen, "best": float(res.fun),
                        "mean": float(np.mean(energies))})  # fmt: skip
        say(f"generation {gen}: best {res.fun:.6g}, mean {np.mean(energies):.6g}")
        state.update(population=np.array(res.population, dtype=float), energies=energies,
                     evaluations=np.int64(counted["evals"]),
                     seconds=np.float64(seconds + time.perf_counter() - t0),
                     spec_sha256=np.array(spec.digest()))  # fmt: skip
        if out is not None:
            first, counted["first"] = counted["first"], False
            with replacing(out, "tune", argv or ["tune"], force=force and first) as tmp:
                _save(tmp, state, history)

    # A resumed search runs the generations left, from the saved population, with the random
    # stream restarted from the seed (scipy keeps no generator state to save): the result is
    # a continuation, not the bits an uninterrupted run would give.
    try:
        res = differential_evolution(
            objective, list(zip(lo, hi, strict=True)), popsize=spec.popsize,
            maxiter=spec.maxiter - len(history), seed=(spec.seed + len(history)) % SEED_LIMIT,
            init="latinhypercube" if init is None else init,
            polish=False, vectorized=True, updating="deferred", callback=callback, tol=0.0,
        )  # fmt: skip
    except RuntimeError as e:  # scipy wraps what the objective raised: say that instead
        if isinstance(e.__cause__, ConfigError | OSError | MemoryError):
            raise e.__cause__ from None
        raise
    spent = time.perf_counter() - t0
    say(f"{counted['evals'] - evals} candidates evaluated in {spent:.1f} s; {dim} parameters")
    result = TuneResult(spec, np.asarray(res.x), float(res.fun), history, counted["evals"],
                        seconds + spent)  # fmt: skip
    return result, state


def tune(
    spec: TuneSpec,
    out: str | Path | None = None,
    resume: bool = False,
    progress: Callable[[str], None] | None = None,
    *,
    force: bool = False,
    argv: list[str] | None = None,
    source: str | None = None,
) -> TuneResult:
    """Run differential evolution on ``spec``. With ``out``, a tuning folder (docs/tuning.md):
    held exclusively for the whole search (:func:`quadafc.results_folder.locked`), replaced
    as a whole after every generation (the population, its energies, the history) and at the
    end (with ``best.toml``, ``result.json`` and ``convergence.png``), each time with a
    manifest: a search killed at any moment leaves a complete folder
    (:func:`quadafc.results_folder.verify` passes), which ``resume`` continues, or finishes
    when its last generation was saved.

    ``out`` must be new or empty; a tuning folder with ``resume`` (started from a spec with
    the same :meth:`TuneSpec.digest`) or ``force`` (started afresh); or, with ``force``, any
    folder (replaced: all it holds is deleted). ``argv``: the command line for the manifest;
    ``source``: the spec file named in ``best.toml``."""
    from quadafc.results_folder import check_replaceable, locked, replacing

    say = progress or (lambda _m: None)
    spec.check()  # the whole spec, before anything runs or is written
    if out is None:
        if resume:
            raise ConfigError("--resume", None, "a tuning folder to resume (out)")
        return _search(spec, None, [], 0, 0.0, say)[0]
    out = Path(out)
    argv = list(argv) if argv is not None else ["tune"]
    check_replaceable(out, "tune", force=force and not resume)
    with locked(out):
        check_replaceable(out, "tune", force=force and not resume)  # again, holding it
        saved = _start(spec, out, resume, force)
        if saved is None:
            res, state = _search(spec, None, [], 0, 0.0, say, out, argv, force)
        else:
            history = _history(saved["history"])
            evals, secs = int(saved["evaluations"]), float(saved["seconds"])
            if len(history) >= spec.maxiter:  # killed after its last generation: finish it
                say(f"all {len(history)} generations were saved: writing the outputs")
                i = int(np.argmin(saved["energies"]))
                res = TuneResult(spec, saved["population"][i], float(saved["energies"][i]),
                                 history, evals, secs)  # fmt: skip
                state = {k: v for k, v in saved.items() if k != "history"}
            else:
                res, state = _search(spec, saved["population"], history, evals, secs, say,
                                     out, argv)  # fmt: skip
        with replacing(out, "tune", argv) as tmp:
            _save(tmp, state, res.history)
            _write_outputs(tmp, res, source or spec.name)
    return res
