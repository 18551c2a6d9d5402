"""The optimiser's overhead: one NSGA-II generation of 64 candidates x 20 cases of 20 s
realistic runs (1,280 runs) through ``quadafc tune``'s search, against the same 1,280
scenarios through ``simulate_metrics`` directly, in the same process (a ratio: absolute
speeds drift between days on these machines). Target: <= 1.3x.

Usage: ``make bench`` or ``python benchmarks/bench_tune.py [--candidates N] [--cases M]``.
Both are timed after a warm-up (compilation excluded); the search's time includes building
the scenarios, the aggregation and pymoo's ask/tell.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from quadafc.optimize import Problem, run
from quadafc.sim.engine import simulate_metrics
from quadafc.study.design import DesignConfig, spec_for
from quadafc.sweeps.tune import objectives, run_values


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--candidates", type=int, default=64)
    ap.add_argument("--cases", type=int, default=20)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args()
    cfg = DesignConfig(
        duration=args.duration, transient=min(5.0, args.duration / 2), samples=args.cases
    )
    spec = spec_for(cfg, "typical-filtered", "pid-afc")
    dim = len(spec.parameters)
    popsize = max(2, args.candidates // dim)
    spec = dataclasses.replace(spec, popsize=popsize, maxiter=0)
    n = spec.population
    print(f"# tune overhead: pid-afc, typical filtered, {n} candidates x {spec.n_cases} cases "
          f"of {args.duration:g} s = {spec.runs_per_generation} runs")  # fmt: skip
    lo, hi = spec.bounds()
    warm = [spec.scenario((lo + hi) / 2, c % spec.n_cases) for c in range(32)]
    simulate_metrics(warm)  # compile or load the lane kernel (a batch of >= 16 runs)

    def evaluate(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return objectives(spec, run_values(spec, x))

    problem = Problem(lo, hi, 2, len(spec.constraint_names), evaluate)
    small = dataclasses.replace(spec, popsize=2, ensemble=dataclasses.replace(
        spec.ensemble, samples=8))  # fmt: skip
    run(
        Problem(lo, hi, 2, 1, lambda x: objectives(small, run_values(small, x))), "nsga2", 2, 0, 0
    )  # warm-up: the imports and pymoo's first setup, a batch of 16 runs
    # Interleaved and repeated (direct, search, direct, search): the best of each, so a
    # drift of the machine's speed within the run falls on both.
    times: dict[str, list[float]] = {"direct": [], "search": []}
    runs = 0
    for _ in range(args.repeats):
        batches = run(problem, "nsga2", popsize, 0, spec.seed)  # the candidates (untimed)
        x = batches[0].x
        scns = [spec.scenario(x[i], c) for i in range(len(x)) for c in range(spec.n_cases)]
        runs = len(scns)
        t0 = time.perf_counter()
        simulate_metrics(scns)
        times["direct"].append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        run(problem, "nsga2", popsize, 0, spec.seed)
        times["search"].append(time.perf_counter() - t0)
    t_direct, t_search = min(times["direct"]), min(times["search"])
    print(f"{'case (best of ' + str(args.repeats) + ')':<44} {'wall s':>8} {'runs/s':>8}")
    print(f"{'simulate_metrics, scenarios built before':<44} {t_direct:>8.2f} "
          f"{runs / t_direct:>8.1f}")  # fmt: skip
    print(f"{'one NSGA-II generation through tune':<44} {t_search:>8.2f} {runs / t_search:>8.1f}")
    print(f"overhead ratio search / direct: {t_search / t_direct:.3f} (target <= 1.3)")


if __name__ == "__main__":
    main()
