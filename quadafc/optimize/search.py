"""One driver for the search methods: every generation is one batch, evaluated at once.

The methods, each from the well-kept library of its kind:

- ``de``: differential evolution, ``scipy.optimize.differential_evolution`` (``vectorized``,
  ``updating="deferred"``; constraints as ``NonlinearConstraint``, Lampinen's rules); one
  objective.
- ``cmaes``: CMA-ES, the ``cma`` package (Hansen), in the parameters scaled to [0, 1] with
  ``x0`` the middle and ``sigma0 = 0.3``; constraints through ``cma.ConstrainedFitnessAL``
  (an augmented Lagrangian); one objective.
- ``nsga2`` / ``nsga3``: pymoo's NSGA-II (Deb et al. 2002) and NSGA-III (Deb & Jain 2014, Das
  and Dennis reference directions); constraints by constraint domination; two or more
  objectives.

A :class:`Problem` evaluates a whole generation: ``evaluate(X)`` returns the objectives ``F``
(n, k) and the constraints ``G`` (n, m), feasible where every ``G <= 0``. Each generation's
``X, F, G`` is kept as a :class:`Batch`; the list of them (the archive) is all a search
needs to be resumed: :func:`run` replays an archive through the method from the seed (each
asked ``X`` must equal the archived one bit for bit, or :class:`ReplayMismatch`), then goes
on. A resumed search therefore is the uninterrupted one, bit for bit, and the saved state
is plain arrays (no pickled objects, which could run code when loaded).

A population is ``popsize x`` the number of parameters (scipy's convention, used for all),
and ``generations`` counts the batches after the first (the initial population).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["METHODS", "MULTI", "Batch", "Problem", "ReplayMismatch", "run"]

METHODS = ("de", "cmaes", "nsga2", "nsga3")
#: The methods for two or more objectives.
MULTI = ("nsga2", "nsga3")
#: CMA-ES's initial step, as a fraction of each parameter's range.
CMA_SIGMA0 = 0.3


@dataclass(frozen=True)
class Problem:
    """Bounds, sizes and the batch evaluation (module docstring)."""

    lower: np.ndarray
    upper: np.ndarray
    n_obj: int
    n_con: int
    evaluate: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]

    @property
    def dim(self) -> int:
        return int(np.size(self.lower))


@dataclass(frozen=True)
class Batch:
    """One generation: candidates ``x`` (n, d), objectives ``f`` (n, k), constraints ``g``
    (n, m), feasible where ``g <= 0``."""

    x: np.ndarray
    f: np.ndarray
    g: np.ndarray

    @property
    def feasible(self) -> np.ndarray:
        return (self.g <= 0).all(axis=1) if self.g.shape[1] else np.ones(len(self.x), bool)


class ReplayMismatch(RuntimeError):
    """A resumed search asked for candidates other than the archived ones (another method,
    seed or library version): it cannot continue the saved search."""


class _Stop(Exception):
    """Raised inside scipy's objective to end a search after its generations."""


class _Archive:
    """Serves archived batches in order, then evaluates and reports new ones."""

    def __init__(self, problem: Problem, archive: Sequence[Batch], total: int,
                 on_batch: Callable[[int, Batch, bool], None]) -> None:  # fmt: skip
        self.problem = problem
        self.saved = list(archive)
        self.batches: list[Batch] = []
        self.total = total
        self.on_batch = on_batch

    @property
    def done(self) -> bool:
        return len(self.batches) >= self.total

    def batch(self, x: np.ndarray) -> Batch:
        k = len(self.batches)
        if k >= self.total:
            raise _Stop
        x = np.array(x, dtype=float)
        if k < len(self.saved):
            b = self.saved[k]
            if b.x.shape != x.shape or not np.array_equal(b.x, x):
                raise ReplayMismatch(f"generation {k}'s candidates differ from the saved ones")
            replayed = True
        else:
            f, g = self.problem.evaluate(x)
            b = Batch(x, np.asarray(f, dtype=float).reshape(len(x), self.problem.n_obj),
                      np.asarray(g, dtype=float).reshape(len(x), self.problem.n_con))  # fmt: skip
            replayed = False
        self.batches.append(b)
        self.on_batch(k, b, replayed)
        return b


def run(problem: Problem, method: str, popsize: int, generations: int, seed: int,
        archive: Sequence[Batch] = (),
        on_batch: Callable[[int, Batch, bool], None] | None = None,
        init: np.ndarray | None = None) -> list[Batch]:  # fmt: skip
    """Search ``problem`` with ``method`` for ``generations`` batches after the first,
    replaying ``archive`` first; ``on_batch(k, batch, replayed)`` after each. Returns the
    archive (fewer batches when the method stops on its own, e.g. CMA-ES converged).

    ``init`` (``de`` only): the initial population, (S, d) within the bounds, S >= 5,
    instead of a Latin hypercube (a search started from another's best candidates)."""
    if method not in METHODS:
        raise ValueError(f"method {method!r}: one of {', '.join(METHODS)}")
    if init is not None and method != "de":
        raise ValueError(f"init: only for method 'de', not {method!r}")
    arc = _Archive(problem, archive, generations + 1, on_batch or (lambda *_: None))
    if method == "de":
        _de(problem, arc, popsize, seed, method, init)
    else:
        {"cmaes": _cmaes, "nsga2": _nsga, "nsga3": _nsga}[method](
            problem, arc, popsize, seed, method
        )
    return arc.batches


def _de(problem: Problem, arc: _Archive, popsize: int, seed: int, _method: str,
        init: np.ndarray | None = None) -> None:  # fmt: skip
    from scipy.optimize import NonlinearConstraint, differential_evolution

    pending: dict[str, Any] = {}

    def constraint(xt: np.ndarray) -> np.ndarray:  # scipy passes (d, S), wants (m, S)
        b = arc.batch(np.atleast_2d(xt.T))
        pending["rows"] = {r.tobytes(): i for i, r in enumerate(b.x)}
        pending["batch"] = b
        return b.g.T

    def objective(xt: np.ndarray) -> np.ndarray:
        x = np.atleast_2d(xt.T)
        if problem.n_con:
            b, rows = pending["batch"], pending["rows"]
            return np.array([b.f[rows[r.tobytes()], 0] for r in x])
        return arc.batch(x).f[:, 0]

    cons = (NonlinearConstraint(constraint, -np.inf, 0.0),) if problem.n_con else ()
    try:
        differential_evolution(
            objective, list(zip(problem.lower, problem.upper, strict=True)), popsize=popsize,
            maxiter=arc.total, seed=seed, polish=False,
            init="latinhypercube" if init is None else np.asarray(init, dtype=float),
            vectorized=True, updating="deferred", tol=0.0, constraints=cons,
        )  # fmt: skip
    except _Stop:
        pass
    except RuntimeError as e:  # scipy wraps what the objective raised: raise that instead
        if e.__cause__ is not None:
            raise e.__cause__ from None
        raise


class _Randn:
    """CMA-ES's normal draws from one seeded generator (cma's default is numpy's global
    stream, which any other code can move)."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def __call__(self, *shape: int) -> np.ndarray:
        return self.rng.standard_normal(shape)


def _cmaes(problem: Problem, arc: _Archive, popsize: int, seed: int, _method: str) -> None:
    import cma

    d = problem.dim
    lo, span = problem.lower, problem.upper - problem.lower
    opts = {"bounds": [0.0, 1.0], "popsize": popsize * d, "seed": math.nan,
            "randn": _Randn(seed), "verbose": -9, "verb_log": 0, "verb_disp": 0,
            "maxiter": arc.total + 1,
            "tolfun": 0.0, "tolfunhist": 0.0, "tolx": 0.0, "tolstagnation": 10**9}  # fmt: skip
    es = cma.CMAEvolutionStrategy(np.full(d, 0.5), CMA_SIGMA0, opts)
    table: dict[bytes, tuple[float, np.ndarray]] = {}
    al = None
    if problem.n_con:
        import warnings

        from cma import constraints_handler, logger

        # cma's augmented Lagrangian opens log files in ./outcmaes when it is made, whatever
        # its logging setting: made here with cma's own dummy logger, nothing is written.
        saved = constraints_handler._Logger
        constraints_handler._Logger = logger.LoggerDummy
        try:
            with warnings.catch_warnings():  # cma's note that an optional package is missing
                warnings.filterwarnings("ignore", message=".*moarchiving")
                al = cma.ConstrainedFitnessAL(
                    lambda z: table[np.asarray(z).tobytes()][0],
                    lambda z: list(table[np.asarray(z).tobytes()][1]),
                    dimension=d, find_feasible_first=False, logging=0)  # fmt: skip
                al.al  # noqa: B018 (made now, under the dummy logger)
        finally:
            constraints_handler._Logger = saved
    while not arc.done and not es.stop():
        z = [np.asarray(v, dtype=float) for v in es.ask()]
        x = lo + np.clip(np.array(z), 0.0, 1.0) * span
        try:
            b = arc.batch(x)
        except _Stop:
            return
        if al is None:
            es.tell(z, list(b.f[:, 0]))
            continue
        table.clear()
        for zi, fi, gi in zip(z, b.f[:, 0], b.g, strict=True):
            table[zi.tobytes()] = (float(fi), gi)
        es.tell(z, [al(zi) for zi in z])
        al.update(es)


def _nsga(problem: Problem, arc: _Archive, popsize: int, seed: int, method: str) -> None:
    from pymoo.core.evaluator import Evaluator
    from pymoo.core.problem import Problem as PymooProblem
    from pymoo.problems.static import StaticProblem

    d = problem.dim
    n = popsize * d
    lo, span = problem.lower, problem.upper - problem.lower
    pp = PymooProblem(n_var=d, n_obj=problem.n_obj, n_ieq_constr=problem.n_con,
                      xl=np.zeros(d), xu=np.ones(d))  # fmt: skip
    if method == "nsga2":
        from pymoo.algorithms.moo.nsga2 import NSGA2

        algo = NSGA2(pop_size=n)
    else:
        from pymoo.algorithms.moo.nsga3 import NSGA3

        algo = NSGA3(ref_dirs=reference_directions(problem.n_obj, n), pop_size=n)
    algo.setup(pp, seed=seed, verbose=False)
    while not arc.done:
        pop = algo.ask()
        x = lo + np.clip(pop.get("X"), 0.0, 1.0) * span
        b = arc.batch(x)
        kw: dict[str, Any] = {"F": b.f}
        if problem.n_con:
            kw["G"] = b.g
        Evaluator().eval(StaticProblem(pp, **kw), pop)
        algo.tell(infills=pop)


def reference_directions(n_obj: int, n: int) -> np.ndarray:
    """Das and Dennis directions for NSGA-III: the most partitions whose count of directions
    does not exceed the population ``n`` (at least one partition)."""
    from math import comb

    from pymoo.util.ref_dirs import get_reference_directions

    p = 1
    while comb(p + 1 + n_obj - 1, n_obj - 1) <= n:
        p += 1
    return get_reference_directions("das-dennis", n_obj, n_partitions=p)
