"""Gain tuning on the batch engine: ``quadafc tune SPEC.toml``.

The spec (:mod:`quadafc.sweeps.tune_spec`, docs/tuning.md) names the parameters, the cases
(an ensemble), the goals and the search. Every generation is one batch of (population x
cases) runs of :func:`~quadafc.sim.engine.simulate_metrics`; the search methods come from
:mod:`quadafc.optimize` (scipy's differential evolution, CMA-ES, pymoo's NSGA-II/III).

Per run, each goal is a windowed metric (or the saturated fraction); per candidate, each
goal is the ``objective.aggregate`` of its runs (mean, quantile, CVaR). Divergence is a
penalty (``objective.diverged = 1e3``: a candidate that diverges on any case scores it) or a
constraint (``"infeasible"``, the default of a Pareto search): the constraint value is the
fraction of cases diverged. ``constraints.saturation`` bounds the saturated fraction of rotor
samples on every case.

Resumable: after every generation the folder ``OUT`` is replaced as a whole; its
``population.npz`` holds every candidate evaluated, with its objectives and constraints, and
the spec's :meth:`~quadafc.sweeps.tune_spec.TuneSpec.digest`. ``--resume`` replays the saved
generations through the method from its seed (no run repeated) and continues: the result is
the uninterrupted search's, bit for bit. The result: ``best.toml`` (the best, or the knee of
the front, as a scenario fragment), ``history.csv``, ``convergence.png``, ``result.json``,
and for a Pareto search ``pareto.csv`` and ``front.png``; with ``[holdout]``,
``holdout.csv`` and ``holdout_runs.csv`` (:mod:`quadafc.sweeps.holdout`).
"""

from __future__ import annotations

import math
import time
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from quadafc.errors import ConfigError
from quadafc.optimize import Batch, Problem, ReplayMismatch, knee_index, nondominated, run
from quadafc.sweeps.tune_spec import TuneSpec, load_tune_spec

__all__ = [
    "RunValues",
    "TuneResult",
    "TuneSpec",
    "evaluate",
    "load_tune_spec",
    "run_values",
    "tune",
    "write_outputs",
]  # fmt: skip

#: The search's state in a tuning folder, replaced with the folder after every generation.
STATE = "population.npz"
#: Written with the final outputs: a folder holding it is a finished tuning.
RESULT = "result.json"
HISTORY = ("generation", "evaluations", "feasible", "best", "mean", "front")
#: With a tilt constraint the runs are recorded every TILT_EVERY plant steps (10 ms at the
#: paper's 1 ms), TILT_CHUNK runs at a time, for their attitude.
TILT_EVERY = 10
TILT_CHUNK = 256


@dataclass(frozen=True)
class RunValues:
    """Every run of a batch: ``values`` (n, m, k) each goal per candidate and case (NaN for a
    diverged run), ``diverged`` (n, m), ``saturation`` (n, m) the fraction of rotor samples at
    a limit (clipped, without rotor dynamics)."""

    values: np.ndarray
    diverged: np.ndarray
    saturation: np.ndarray
    #: (n, m) the largest tilt after the window's start, degrees (NaN: diverged); only
    #: with a tilt constraint
    tilt: np.ndarray | None = None


def _goal_value(spec: TuneSpec, m: dict, sat: float, goal: str | None) -> float:
    w = m["window"]["axes"]
    if goal is None:  # the weighted sum of the terms
        total = 0.0
        for axis, metric, weight in spec.terms:
            v = sat if axis == "saturation" else w[axis][metric]
            total += weight * (v if v is not None and math.isfinite(v) else math.inf)
        return total
    if goal == "saturation":
        return sat
    axis, _, metric = goal.partition(".")
    v = w[axis][metric]
    return math.inf if v is None else float(v)


def run_values(spec: TuneSpec, population: np.ndarray, holdout: bool = False) -> RunValues:
    """Run every candidate (rows of ``population``) on every case (of the held-out ensemble
    with ``holdout``) in one batch."""
    from quadafc.sim.engine import simulate_metrics

    n = population.shape[0]
    mc = len(spec.holdout_members) if holdout else spec.n_cases
    scns = []
    for i in range(n):
        for c in range(mc):
            try:
                scns.append(spec.scenario(population[i], c, holdout))
            except ConfigError as e:  # a value inside the bounds the scenario refuses
                values = {p[0]: float(v) for p, v in zip(spec.parameters, population[i],
                                                          strict=True)}  # fmt: skip
                raise ConfigError("parameters", values, f"bounds within which every value "
                                  f"makes a valid scenario (case {c} at these values: "
                                  f"{e.field}: {e.allowed})") from None  # fmt: skip
    tilts = None
    if spec.tilt_deg is None:
        mets = simulate_metrics(scns)
    else:
        mets, tilts = _recorded(spec, scns)
    k = spec.n_obj
    values = np.full((n, mc, k), np.nan)
    diverged = np.zeros((n, mc), bool)
    saturation = np.zeros((n, mc))
    goals: tuple[str | None, ...] = spec.goals or (None,)
    for j, (m, s) in enumerate(zip(mets, scns, strict=True)):
        i, c = divmod(j, mc)
        samples = 4 * max(1, round(s.n_steps * s.dt / s.control_sample_time))
        at_limit = (sum(m["saturated_rotor_samples"]) if "saturated_rotor_samples" in m
                    else m["clipped_rotor_samples"])  # fmt: skip
        saturation[i, c] = at_limit / samples
        if m["outcome"] != "completed" or not m.get("window"):
            diverged[i, c] = True
            continue
        vals = [_goal_value(spec, m, saturation[i, c], g) for g in goals]
        if not all(math.isfinite(v) for v in vals):
            diverged[i, c] = True
            continue
        values[i, c] = vals
    tilt = None if tilts is None else np.where(diverged, np.nan, tilts.reshape(n, mc))
    return RunValues(values, diverged, saturation, tilt)


def _recorded(spec: TuneSpec, scns: list) -> tuple[list[dict], np.ndarray]:
    """The runs' metrics (the online ones, as simulate_metrics gives) and their largest tilt
    after the window's start, degrees, from the state recorded every TILT_EVERY steps."""
    from quadafc.sim.engine import simulate

    mets: list[dict] = []
    tilts = np.full(len(scns), np.nan)
    for start in range(0, len(scns), TILT_CHUNK):
        part = scns[start : start + TILT_CHUNK]
        r = simulate(part, save_every=TILT_EVERY)
        for b in range(len(part)):
            mets.append(r.metrics(b))
            s = r.series(b)
            late = s["t"] >= spec.window[0]
            if r.completed[b] and late.any():
                att = np.abs(s["state"][late][:, 3:5])
                tilts[start + b] = float(np.degrees(att.max()))
    return mets, tilts


def objectives(spec: TuneSpec, rv: RunValues) -> tuple[np.ndarray, np.ndarray]:
    """Objectives ``F`` (n, k) and constraints ``G`` (n, c), feasible where ``G <= 0``, from
    the runs of a batch (module docstring)."""
    n, _, k = rv.values.shape
    f = np.full((n, k), spec.diverged)
    g = np.zeros((n, len(spec.constraint_names)))
    for i in range(n):
        done = ~rv.diverged[i]
        if done.all() or (spec.infeasible_divergence and done.any()):
            f[i] = spec.aggregate(rv.values[i, done].T, axis=-1)
    col = 0
    if spec.infeasible_divergence:
        g[:, col] = rv.diverged.mean(axis=1)
        col += 1
    if spec.saturation is not None:
        g[:, col] = rv.saturation.max(axis=1) - spec.saturation
        col += 1
    if spec.tilt_deg is not None and rv.tilt is not None:
        worst = np.where(np.isnan(rv.tilt), -np.inf, rv.tilt).max(axis=1)
        g[:, col] = np.where(np.isfinite(worst), worst, 90.0) - spec.tilt_deg
    return f, g


def evaluate(spec: TuneSpec, population: np.ndarray) -> np.ndarray:
    """The objectives (n, k) of every candidate (rows of ``population``) in one batch."""
    return objectives(spec, run_values(spec, population))[0]


@dataclass
class TuneResult:
    """The search's outcome: ``best`` the tuned values (the best feasible candidate, or the
    knee of the front), ``objective`` its first objective and ``objectives`` all of them;
    ``front`` the feasible non-dominated candidates (x, f); ``feasible`` False when no
    candidate was (nothing tuned)."""

    spec: TuneSpec
    best: np.ndarray
    objective: float
    history: list[dict[str, float]]
    evaluations: int
    seconds: float
    objectives: np.ndarray = field(default_factory=lambda: np.zeros(0))
    feasible: bool = True
    front_x: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    front_f: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    knee: int = 0
    holdout: Any = None

    @property
    def generations(self) -> int:
        """Generations after the initial population."""
        return max(len(self.history) - 1, 0)


def _archive_arrays(batches: list[Batch]) -> dict[str, np.ndarray]:
    return {
        "x": np.concatenate([b.x for b in batches]),
        "f": np.concatenate([b.f for b in batches]),
        "g": np.concatenate([b.g for b in batches]),
        "generation": np.concatenate(
            [np.full(len(b.x), k, np.int64) for k, b in enumerate(batches)]
        ),
    }


def _batches(state: dict[str, Any]) -> list[Batch]:
    gen = state["generation"]
    return [Batch(state["x"][gen == k], state["f"][gen == k], state["g"][gen == k])
            for k in range(int(gen.max()) + 1 if gen.size else 0)]  # fmt: skip


class _Front:
    """The feasible non-dominated candidates so far, merged a batch at a time: the new front
    lies in the union of the old front and the batch, so a long search never compares every
    pair of its archive. Feasible: every constraint met, and with divergence penalised,
    every objective below the penalty."""

    def __init__(self, spec: TuneSpec) -> None:
        d, k = len(spec.parameters), spec.n_obj
        self.penalty = None if spec.infeasible_divergence else spec.diverged
        self.x, self.f = np.zeros((0, d)), np.zeros((0, k))

    def add(self, b: Batch) -> None:
        ok = b.feasible
        if self.penalty is not None:  # no better than a diverged candidate: not a result
            ok = ok & (b.f < self.penalty).all(axis=1)
        x, f = np.concatenate([self.x, b.x[ok]]), np.concatenate([self.f, b.f[ok]])
        keep = nondominated(f)
        self.x, self.f = x[keep], f[keep]


def _history_row(spec: TuneSpec, k: int, b: Batch, front: _Front, evaluations: int) -> dict:
    ok = b.feasible
    row = {"generation": k, "evaluations": evaluations, "feasible": int(ok.sum()),
           "best": math.nan, "mean": math.nan, "front": len(front.f)}  # fmt: skip
    if spec.n_obj == 1:
        if len(front.f):
            row["best"] = float(front.f[:, 0].min())
        if ok.any():
            row["mean"] = float(b.f[ok, 0].mean())
        row["front"] = int(len(front.f) > 0)
    return row


def _read_state(out: Path, spec: TuneSpec) -> dict[str, Any]:
    """The saved search of the tuning folder ``out`` (:data:`STATE`), checked."""
    path = out / STATE
    try:
        with np.load(path, allow_pickle=False) as z:
            state = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as e:
        raise ConfigError("--resume", str(path),
                          f"a readable {STATE} ({type(e).__name__})") from None  # fmt: skip
    keys = ("x", "f", "g", "generation", "history", "evaluations", "seconds", "spec_sha256")
    missing = [k for k in keys if k not in state]
    if missing:
        raise ConfigError("--resume", str(path), f"a {STATE} this quadafc wrote (it lacks "
                          f"{', '.join(missing)}; one from quadafc 0.1 cannot be replayed: "
                          "--force starts afresh)")  # fmt: skip
    if str(state["spec_sha256"]) != spec.digest():
        raise ConfigError("--resume", str(out), "the spec that started this tuning (the SHA-256 "
                          "of its scheme, base, cases, parameters, objective, constraints, "
                          "method, popsize and seed differs; only name, optimizer.maxiter and "
                          "[holdout] may change)")  # fmt: skip
    x, f, g, gen, hist = (state[k] for k in ("x", "f", "g", "generation", "history"))
    lo, hi = spec.bounds()
    try:
        n = x.shape[0]
        ok = (x.ndim == 2 and x.shape[1] == lo.size and f.shape == (n, spec.n_obj)
              and g.shape == (n, len(spec.constraint_names)) and gen.shape == (n,)
              and hist.ndim == 2 and hist.shape[1] == len(HISTORY)
              and np.isfinite(x).all() and (x >= lo).all() and (x <= hi).all()
              and not np.isnan(f).any() and not np.isnan(g).any()
              and np.isfinite(hist[:, [0, 1, 2, 5]]).all()
              and (np.diff(gen) >= 0).all() and (gen.size == 0 or gen[0] == 0)
              and hist.shape[0] == (int(gen.max()) + 1 if gen.size else 0)
              and state["spec_sha256"].shape == ()
              and state["evaluations"].shape == () and state["seconds"].shape == ())  # fmt: skip
    except (TypeError, AttributeError, IndexError):
        ok = False
    if not ok:
        raise ConfigError("--resume", str(path), f"a {STATE} this quadafc wrote (its arrays "
                          "have other shapes or values)")  # fmt: skip
    return state


def _save(folder: Path, spec: TuneSpec, batches: list[Batch], history: list[dict],
          evaluations: int, seconds: float) -> None:  # fmt: skip
    """The search's state and history into the (temporary) folder ``folder``."""
    import pandas as pd

    from quadafc.io import write_csv

    hist = np.array([[h[c] for c in HISTORY] for h in history], dtype=float)
    with (folder / STATE).open("wb") as fh:
        np.savez(fh, **_archive_arrays(batches), history=hist.reshape(-1, len(HISTORY)),
                 evaluations=np.int64(evaluations), seconds=np.float64(seconds),
                 spec_sha256=np.array(spec.digest()))  # fmt: skip
    write_csv(folder / "history.csv", pd.DataFrame(history, columns=list(HISTORY)))


def _result(spec: TuneSpec, batches: list[Batch], front: _Front, history: list[dict],
            evaluations: int, seconds: float) -> TuneResult:  # fmt: skip
    order = np.lexsort(front.f.T[::-1])
    fx, ff = front.x[order], front.f[order]
    if ff.shape[0] == 0:  # nothing feasible: the least violation, then the least f
        arc = _archive_arrays(batches)
        violation = np.clip(arc["g"], 0.0, None).sum(axis=1)
        i = int(np.lexsort((arc["f"][:, 0], violation))[0])
        return TuneResult(spec, arc["x"][i], float(arc["f"][i, 0]), history, evaluations,
                          seconds, arc["f"][i], False, fx, ff)  # fmt: skip
    knee = knee_index(ff) if spec.n_obj > 1 else 0
    return TuneResult(spec, fx[knee], float(ff[knee, 0]), history, evaluations, seconds,
                      ff[knee], True, fx, ff, knee)  # fmt: skip


def write_outputs(folder: Path, res: TuneResult, source: str) -> None:
    """best.toml (unless nothing was feasible), result.json, convergence.png; a Pareto
    search's pareto.csv and front.png; the held-out tables."""
    import pandas as pd

    from quadafc import _toml
    from quadafc.io import write_csv, write_json
    from quadafc.plots import front_figure, save_figure, tuning_figure

    spec = res.spec
    names = [p[0] for p in spec.parameters]
    best = dict(zip(names, map(float, res.best), strict=True))
    what = "the knee of the Pareto front" if spec.n_obj > 1 else "the best candidate"
    if res.feasible:
        goals = ", ".join(f"{n} {v:.6g}" for n, v in
                          zip(spec.objective_names, res.objectives, strict=True))  # fmt: skip
        cases = f"{spec.n_cases} case{'s' if spec.n_cases != 1 else ''}"
        head = (f"Tuned by quadafc tune {source}: {what} ({goals}; {spec.aggregate} over "
                f"{cases}); merge into a scenario file.")  # fmt: skip
        text = _toml.dumps(spec.fragment(res.best), header=head)
        (folder / "best.toml").write_text(text, encoding="utf-8")
    summary: dict[str, Any] = {
        "objective": res.objective, "best": best, "evaluations": res.evaluations,
        "seconds": res.seconds, "generations": res.generations, "method": spec.method,
        "aggregate": str(spec.aggregate), "cases": spec.n_cases, "feasible": res.feasible,
        "objectives": dict(zip(spec.objective_names, map(float, res.objectives),
                               strict=True)),
        "constraints": list(spec.constraint_names), "front_size": len(res.front_f),
    }  # fmt: skip
    if spec.n_obj > 1:
        summary["knee"] = res.knee
        frame = pd.DataFrame(res.front_x, columns=names)
        for j, g in enumerate(spec.goals):
            frame[g] = res.front_f[:, j]
        frame.insert(0, "knee", np.arange(len(frame)) == res.knee)
        write_csv(folder / "pareto.csv", frame)
        if len(res.front_f):
            save_figure(front_figure(res.front_f, spec.goals, res.knee, spec.name),
                        folder / "front", ["png"])  # fmt: skip
    if res.holdout is not None:
        from quadafc.sweeps.holdout import write_holdout

        summary["holdout"] = write_holdout(folder, res.holdout)
    write_json(folder / RESULT, summary)
    save_figure(tuning_figure(res.history, spec.name, multi=spec.n_obj > 1),
                folder / "convergence", ["png"])  # fmt: skip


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
    state = _read_state(out, spec)
    done = len(state["history"]) - 1
    if done >= spec.maxiter and (out / RESULT).is_file():
        raise ConfigError("--resume", str(out), f"a tuning with generations left (it has "
                          f"{done} of optimizer.maxiter = {spec.maxiter}: raise maxiter to go "
                          "on)")  # fmt: skip
    return state


def _search(spec: TuneSpec, saved: dict[str, Any] | None, say: Callable[[str], None],
            out: Path | None = None, argv: list[str] | None = None,
            force: bool = False) -> tuple[TuneResult, list[Batch]]:  # fmt: skip
    """The search from the ``saved`` state (None: afresh), and its archive; with ``out``,
    the folder replaced after each new generation."""
    from quadafc.results_folder import replacing

    lo, hi = spec.bounds()
    archive = _batches(saved) if saved is not None else []
    history: list[dict] = []
    done: list[Batch] = []
    front = _Front(spec)
    evals = 0  # candidates, counted again through the replay
    secs0 = float(saved["seconds"]) if saved is not None else 0.0
    t0 = time.perf_counter()
    fresh = {"first": True, "runs": 0}

    def problem_eval(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        fresh["runs"] += x.shape[0] * spec.n_cases
        return objectives(spec, run_values(spec, x))

    def on_batch(k: int, b: Batch, replayed: bool) -> None:
        nonlocal evals
        done.append(b)
        front.add(b)
        evals += len(b.x)
        history.append(_history_row(spec, k, b, front, evals))
        if replayed:
            if k == len(archive) - 1:
                say(f"replayed the {k + 1} saved generations (no run repeated)")
            return
        spent = time.perf_counter() - t0
        rate = fresh["runs"] / spent if spent > 0 else math.inf
        left = (spec.maxiter - k) * spec.runs_per_generation / rate if rate > 0 else math.nan
        h = history[-1]
        got = f"best {h['best']:.6g}" if spec.n_obj == 1 else f"front {h['front']}"
        say(
            f"generation {k}/{spec.maxiter}: {got}, {h['feasible']}/{len(b.x)} feasible; "
            f"{rate:.0f} runs/s, ETA {left:.0f} s"
        )
        if out is not None:
            first, fresh["first"] = fresh["first"], False
            with replacing(out, "tune", argv or ["tune"], force=force and first) as tmp:
                _save(tmp, spec, done, history, evals, secs0 + time.perf_counter() - t0)

    problem = Problem(lo, hi, spec.n_obj, len(spec.constraint_names), problem_eval)
    try:
        run(problem, spec.method, spec.popsize, spec.maxiter, spec.seed, archive, on_batch)
    except ReplayMismatch as e:
        raise ConfigError(
            "--resume",
            str(out),
            f"a tuning this quadafc can replay ({e}: "
            "another optimiser version; --force starts afresh)",
        ) from None
    spent = time.perf_counter() - t0
    if fresh["runs"]:
        say(f"{fresh['runs']} runs in {spent:.1f} s; {lo.size} parameters, {spec.n_cases} "
            "cases")  # fmt: skip
    res = _result(spec, done, front, history, evals, secs0 + spent)
    if spec.holdout is not None and res.feasible:
        from quadafc.sweeps.holdout import evaluate_holdout

        res.holdout = evaluate_holdout(spec, res, say)
    return res, done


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
    """Search ``spec``. With ``out``, a tuning folder (docs/tuning.md): held exclusively for
    the whole search (:func:`quadafc.results_folder.locked`), replaced as a whole after
    every generation (every candidate evaluated, the history) and at the end (with
    ``best.toml``, ``result.json``, ``convergence.png`` and the front's and held-out
    tables), each time with a manifest: a search killed at any moment leaves a complete
    folder (:func:`quadafc.results_folder.verify` passes), which ``resume`` continues (the
    saved generations replayed, not rerun), or finishes when its last generation was saved.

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
        return _search(spec, None, say)[0]
    out = Path(out)
    argv = list(argv) if argv is not None else ["tune"]
    check_replaceable(out, "tune", force=force and not resume)
    with locked(out):
        check_replaceable(out, "tune", force=force and not resume)  # again, holding it
        saved = _start(spec, out, resume, force)
        res, batches = _search(spec, saved, say, out, argv, force and saved is None)
        with replacing(out, "tune", argv) as tmp:
            _save(tmp, spec, batches, res.history, res.evaluations, res.seconds)
            write_outputs(tmp, res, source or spec.name)
    return res
