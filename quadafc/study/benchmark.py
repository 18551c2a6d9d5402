"""The benchmark: every scheme on a fixed, versioned suite of disturbance-rejection
scenarios, seeded, in one batch per run length.

The suite lives in ``quadafc/benchmarks/``: ``suites.toml`` (version, the suites, and per
scenario what it tests, its metrics window and its repetitions) and one scenario file per
scenario. A scheme is any name the registry resolves (built-in, entry point, import path),
so a user's controller joins with ``--schemes mypkg.ctl:MyPD``. Stochastic scenarios
(sensor noise, turbulence) run ``repetitions`` times with seeds 1..N; every scheme sees the
same seeds (common random numbers).

Measures, per run, over the window from the scenario's ``transient`` to the end (metrics at
the full rate where the engine computes them, the rest from a 100 Hz record):

- ``rms_error``: RMS of the position error norm |(x, y, z) - reference| [m];
- ``peak_error``: its largest value in the window [m] (100 Hz);
- ``rms_jerk``: norm of the per-axis RMS jerks of x, y, z [m/s^3] (full rate, windowed);
- ``u1_rms``: RMS of U1 - m g [N]; ``u1_rate_rms``: RMS of dU1/dt [N/s]; ``u_att_rms``,
  ``u_att_rate_rms``: the same for the norm of (U2, U3) [N, N/s] (100 Hz);
- ``saturation``: control samples with a rotor at a speed limit (rotors model) or rotor
  samples with a negative omega^2 (ideal actuators), over the whole run;
- ``diverged``.

Over the repetitions: the mean and a 95 % interval (Student's t on the seeds' values;
one repetition: the value itself).
"""

from __future__ import annotations

import dataclasses
import math
import time
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from importlib import resources
from typing import Any

import numpy as np
import pandas as pd

from quadafc.control.registry import get_scheme, scheme_names
from quadafc.errors import ConfigError
from quadafc.scenario import Scenario
from quadafc.sim import simulate

__all__ = ["MEASURES", "BenchmarkResult", "load_suite", "run_benchmark"]

#: The measures of a run, in the leaderboard's order (lower is better for every one).
MEASURES = ("rms_error", "peak_error", "rms_jerk", "u1_rms", "u1_rate_rms", "u_att_rms",
            "u_att_rate_rms", "saturation")  # fmt: skip
#: The paper's six schemes.
PAPER_SCHEMES = ("pid", "pid-afc", "pid-ilafc", "pid-flafc", "st-fpid", "st-fpid-afc")


def default_schemes() -> tuple[str, ...]:
    """Every registered scheme and installed entry point (the paper's six and the
    baselines, and any installed package's): the default ``--schemes``. Not ``c``, which
    runs an exported C library and needs its folder (``[controller] library``)."""
    return tuple(n for n in scheme_names() if n != "c")


RECORD_EVERY = 10  # plant steps between recorded samples (100 Hz at dt = 1 ms)


@dataclass(frozen=True)
class BenchScenario:
    """One scenario of the suite: its name, what it tests, its metrics window start [s],
    its repetitions and the scenario itself."""

    name: str
    about: str
    transient: float
    repetitions: int
    scenario: Scenario


def _suite_files() -> Any:
    return resources.files("quadafc") / "benchmarks"


def suite_info() -> dict[str, Any]:
    """``suites.toml`` as a table."""
    return tomllib.loads((_suite_files() / "suites.toml").read_text(encoding="utf-8"))


def load_suite(suite: str = "default") -> tuple[int, list[BenchScenario]]:
    """The suite's version and scenarios."""
    info = suite_info()
    suites = info["suite"]
    if suite not in suites:
        raise ConfigError("--suite", suite, "one of " + ", ".join(sorted(suites)))
    out = []
    for name in suites[suite]:
        meta = info["scenario"][name]
        data = tomllib.loads((_suite_files() / f"{name}.toml").read_text(encoding="utf-8"))
        scn = Scenario.from_dict(data, name=name)
        out.append(BenchScenario(name, meta["about"], float(meta["transient"]),
                                 int(meta["repetitions"]), scn))  # fmt: skip
    return int(info["version"]), out


@dataclass
class BenchmarkResult:
    """``runs``: one row per (scenario, scheme, seed); ``board``: one row per (scenario,
    scheme) with the mean and 95 % interval of each measure; ``series``: per scenario, the
    100 Hz time and each scheme's position error norm of its first repetition (for the
    response figures)."""

    suite: str
    version: int
    scenarios: list[BenchScenario]
    schemes: tuple[str, ...]
    runs: pd.DataFrame
    board: pd.DataFrame
    series: dict[str, dict[str, Any]]
    timing: dict[str, float]


def _plan(
    scns: list[BenchScenario], schemes: Sequence[str]
) -> list[tuple[str, str, int, Scenario]]:
    plan = []
    for bs in scns:
        window = (bs.transient, bs.scenario.duration)
        base = bs.scenario.replace(metrics=dataclasses.replace(bs.scenario.metrics, window=window))
        seeds = [0] if bs.repetitions == 1 else list(range(1, bs.repetitions + 1))
        for scheme in schemes:
            for seed in seeds:
                scn = base.replace(scheme=scheme, seed=seed, name=f"{bs.name}:{scheme}:{seed}")
                plan.append((bs.name, scheme, seed, scn))
    return plan


def _measures(r: Any, b: int, transient: float) -> dict[str, float]:
    m = r.metrics(b)
    if m["outcome"] != "completed":
        return {k: math.nan for k in MEASURES} | {"saturation": _saturation(r, b)}
    n = int(r.n_valid[b])
    t = r.t[:n]
    sel = t >= transient - 1e-12
    err = np.linalg.norm(r.state[b, :n, :3] - r.reference[b, :n, :3], axis=1)
    jerk = m["window"]["axes"]
    scn = r.scenarios[b]
    u1 = r.u[b, :n, 0] - scn.vehicle.mass * scn.vehicle.gravity
    uatt = np.linalg.norm(r.u[b, :n, 1:3], axis=1)
    dt = r.t[1] - r.t[0]

    def rms(v: np.ndarray) -> float:
        return float(np.sqrt(np.mean(v**2))) if v.size else math.nan

    return {
        "rms_error": float(math.sqrt(sum(jerk[a]["rms_error"] ** 2 for a in "xyz"))),
        "peak_error": float(err[sel].max()) if sel.any() else math.nan,
        "rms_jerk": float(math.sqrt(sum(jerk[a]["rms_jerk"] ** 2 for a in "xyz"))),
        "u1_rms": rms(u1[sel]),
        "u1_rate_rms": rms(np.diff(u1)[sel[1:]] / dt),
        "u_att_rms": rms(uatt[sel]),
        "u_att_rate_rms": rms(np.diff(uatt)[sel[1:]] / dt),
        "saturation": _saturation(r, b),
    }


def _saturation(r: Any, b: int) -> float:
    if r.scenarios[b].actuators.enabled:
        return float(r.saturation[b].sum())
    return float(r.clipped_rotors[b])


def _interval(v: np.ndarray) -> tuple[float, float, float]:
    """Mean and 95 % interval (Student's t) of the seeds' values; NaN-free values only."""
    v = v[np.isfinite(v)]
    if v.size == 0:
        return math.nan, math.nan, math.nan
    mean = float(v.mean())
    if v.size == 1:
        return mean, mean, mean
    from scipy import stats

    half = float(stats.t.ppf(0.975, v.size - 1) * v.std(ddof=1) / math.sqrt(v.size))
    return mean, mean - half, mean + half


def _board(runs: pd.DataFrame, order: list[str], schemes: Sequence[str]) -> pd.DataFrame:
    rows = []
    for (scn, scheme), g in runs.groupby(["scenario", "scheme"], sort=False):
        row: dict[str, Any] = {"scenario": scn, "scheme": scheme, "repetitions": len(g),
                               "diverged": int(g.diverged.sum())}  # fmt: skip
        for k in MEASURES:
            mean, lo, hi = _interval(g[k].to_numpy(dtype=float))
            row[k], row[k + "_lo"], row[k + "_hi"] = mean, lo, hi
        rows.append(row)
    board = pd.DataFrame(rows)
    board["scenario"] = pd.Categorical(board.scenario, order, ordered=True)
    board["scheme"] = pd.Categorical(board.scheme, list(schemes), ordered=True)
    board = board.sort_values(["scenario", "scheme"]).reset_index(drop=True)
    board["scenario"] = board.scenario.astype(str)
    board["scheme"] = board.scheme.astype(str)
    # rank per scenario by RMS error (1 = best; a diverged scheme ranks last)
    key = board.rms_error.where(board.diverged == 0, np.inf)
    board["rank"] = key.groupby(board.scenario).rank(method="min").astype(int)
    return board


def run_benchmark(
    suite: str = "default",
    schemes: Sequence[str] | None = None,
    progress: Callable[[str], None] | None = None,
) -> BenchmarkResult:
    """Run every scheme on every scenario of ``suite`` (one batch per run length)."""
    say = progress or (lambda _m: None)
    schemes = tuple(schemes) if schemes else default_schemes()
    for i, s in enumerate(schemes):
        get_scheme(s, f"--schemes[{i}]")
    if len(set(schemes)) != len(schemes):
        raise ConfigError("--schemes", ",".join(schemes), "each scheme once")
    version, scns = load_suite(suite)
    plan = _plan(scns, schemes)
    transient = {bs.name: bs.transient for bs in scns}
    say(f"suite {suite} v{version}: {len(scns)} scenarios x {len(schemes)} schemes, "
        f"{len(plan)} runs")  # fmt: skip
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    series: dict[str, dict[str, Any]] = {}
    by_length: dict[tuple[float, float], list[int]] = {}
    for i, (_, _, _, scn) in enumerate(plan):
        by_length.setdefault((scn.duration, scn.dt), []).append(i)
    for idx in by_length.values():
        batch = [plan[i][3] for i in idx]
        r = simulate(batch, save_every=RECORD_EVERY)
        for j, i in enumerate(idx):
            name, scheme, seed, _ = plan[i]
            rows.append({"scenario": name, "scheme": scheme, "seed": seed,
                         "diverged": r.outcomes[j].value != "completed",
                         **_measures(r, j, transient[name])})  # fmt: skip
            s = series.setdefault(name, {"t": r.t, "error": {}})
            if scheme not in s["error"]:
                n = int(r.n_valid[j])
                s["error"][scheme] = np.linalg.norm(
                    r.state[j, :n, :3] - r.reference[j, :n, :3], axis=1)  # fmt: skip
    t_sim = time.perf_counter() - t0
    runs = pd.DataFrame(rows)
    board = _board(runs, [bs.name for bs in scns], schemes)
    return BenchmarkResult(suite, version, scns, schemes, runs, board, series,
                           {"simulate": t_sim, "total": time.perf_counter() - t0})  # fmt: skip


def normalised(
    board: pd.DataFrame, measure: str = "rms_error", to: str | None = "pid"
) -> pd.DataFrame:
    """Schemes x scenarios of ``measure`` (mean over the completed repetitions; NaN where a
    scheme diverged in any) over the reference scheme's (``to = None``: the values)."""
    vals = board[measure].where(board.diverged == 0)
    wide = board.assign(_v=vals).pivot(index="scheme", columns="scenario", values="_v")
    wide = wide.reindex(index=list(dict.fromkeys(board.scheme)),
                        columns=list(dict.fromkeys(board.scenario)))  # fmt: skip
    wide.columns.name = "scenario"
    if to is None:
        return wide
    if to not in wide.index:
        return wide * math.nan
    return wide / wide.loc[to]


def rank_table(board: pd.DataFrame) -> pd.DataFrame:
    """Schemes x scenarios of the rank by RMS error, with the mean rank (sorted by it)."""
    wide = board.pivot(index="scheme", columns="scenario", values="rank")
    wide = wide.reindex(columns=list(dict.fromkeys(board.scenario)))
    wide["mean rank"] = wide.mean(axis=1)
    return wide.sort_values("mean rank")
