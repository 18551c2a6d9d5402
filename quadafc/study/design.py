"""The design study: can AFC be tuned to beat PID on a realistic vehicle?

The realism study kept the paper's gains, tuned for the ideal loop, and found that under a
typical realistic setting AFC's advantage in z error shrinks and its body jerk grows many
times. This study asks the next question: does *any* design of each scheme (its gains, its
IN, its learning rates, its alpha' filter) reach a better trade-off between z error and z
body jerk than the best PID, on conditions it was not tuned on?

For every setting (:data:`SETTINGS`: the paper's ideal loop; the realism study's typical
setting with the accelerometer unfiltered, as it was there; the same with the 40 Hz
second-order low-pass that real MEMS accelerometers run on chip; in the full study also
motion capture read through the EKF) and every scheme (:data:`SPACES`), ``quadafc tune``
runs NSGA-II on two goals, the windowed z RMS error and the z RMS body jerk, aggregated
over a training ensemble by CVaR at 0.5 (the mean of the worse half of the cases, so a
design must hold up on its bad cases, not on average), with divergence infeasible. The
training ensemble is the paper's 1 Hz sine on z, phi and theta under drawn masses
(+-10 %) and seeds (sensor noise, turbulence). Every front is then evaluated on a held-out
ensemble it never saw: the paper's pulse disturbance and the sine, other masses and other
seeds (:mod:`quadafc.sweeps.holdout`).

The answer (:func:`verdicts`) compares, on the held-out cases, every front point of every
scheme with PID's knee point (the balanced PID design): a point dominates it when both its
held-out mean z error and its held-out mean z jerk are lower; "beyond the interval" when
the two Student-t 95 % intervals do not overlap in either goal.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from quadafc.study.paper import StudyConfig
from quadafc.study.realism import TYPICAL, _aided, _merge
from quadafc.sweeps.tune import TuneResult, tune
from quadafc.sweeps.tune_spec import TuneSpec

__all__ = ["SCHEMES", "SETTINGS", "SPACES", "DesignConfig", "DesignResult", "run_design",
           "verdicts"]  # fmt: skip

#: The real accelerometer's on-chip low-pass: second order at 40 Hz (an MPU-6000's DLPF
#: setting 3 gives 44 Hz; an ICM-20602's 41 Hz).
ACCEL_DLPF = {"filter_order": 2, "cutoff_hz": 40.0}
#: (key, label, scenario keys). The first is the paper's loop.
SETTINGS: tuple[tuple[str, str, dict[str, Any]], ...] = (
    ("ideal", "the paper's ideal loop", {}),
    ("typical-raw", "typical realistic, accelerometer unfiltered (the realism study's)",
     TYPICAL),
    ("typical-filtered", "typical realistic, accelerometer with a 40 Hz 2nd-order on-chip "
     "low-pass", _merge(TYPICAL, {"sensors": {"accelerometer": ACCEL_DLPF}})),
    ("typical-ekf", "typical realistic, 40 Hz accelerometer, motion capture through the EKF "
     "(AFC's alpha' from it)", _merge(_aided("mocap", "ekf"),
                                     {"sensors": {"accelerometer": ACCEL_DLPF}})),
)  # fmt: skip
#: The schemes tuned, and those whose force channel reads alpha' (the AFC family).
SCHEMES = ("pid", "pid-afc", "pid-ilafc", "pid-flafc", "indi", "adrc")
AFC = ("pid-afc", "pid-ilafc", "pid-flafc")
_KP, _KI, _KD = "pid.gains.z.kp", "pid.gains.z.ki", "pid.gains.z.kd"
#: What is tuned per scheme: [low, high]; each range holds the paper's value (Table 4 z:
#: kp 10, ki 4, kd 5; IN factor 1; phi -0.003, psi 1e-4; scales 1; INDI 30 Hz; ADRC
#: wc_z sqrt(5) rad/s, wo_z = 4 wc_z).
SPACES: dict[str, dict[str, list[float]]] = {
    "pid": {_KP: [2.0, 40.0], _KI: [0.0, 20.0], _KD: [1.0, 20.0]},
    "pid-afc": {_KP: [2.0, 40.0], _KD: [1.0, 20.0], "afc.inertia_factor": [0.1, 1.5]},
    "pid-ilafc": {_KP: [2.0, 40.0], _KD: [1.0, 20.0], "afc.inertia_factor": [0.1, 1.5],
                  "learning.phi.z": [-0.03, 0.0], "learning.psi.z": [0.0, 1e-3]},
    "pid-flafc": {_KP: [2.0, 40.0], _KD: [1.0, 20.0],
                  "fuzzy_inertia.error_scale.z": [0.2, 5.0],
                  "fuzzy_inertia.output_scale.z": [0.2, 2.0]},
    "indi": {_KP: [2.0, 40.0], _KD: [1.0, 20.0], "controller.filter_hz": [5.0, 80.0]},
    "adrc": {"controller.wc_z": [1.0, 12.0], "controller.wo_z": [5.0, 120.0]},
}  # fmt: skip
#: AFC's alpha' and T' filter (sensors.afc_filter_order 2, Butterworth): its cut-off is
#: tuned wherever the loop has sensors.
AFC_CUTOFF = ("sensors.afc_cutoff_hz", [4.0, 100.0])
GOALS = ("z.rms_error", "z.rms_jerk")
#: The held-out cases, in the order of spec_for's [holdout] cases: each judged alone too.
HOLDOUT = ("pulse", "sine, new draws")


@dataclass(frozen=True)
class DesignConfig:
    """Settings of the design study: ``duration`` s runs scored after ``transient`` s;
    ``samples`` and ``holdout_samples`` drawn conditions per training and held-out case;
    NSGA-II with ``popsize`` x parameters candidates for ``generations`` generations;
    ``points`` front members evaluated held out; ``aggregate`` over the training cases."""

    duration: float = 12.0
    transient: float = 4.0
    samples: int = 4
    holdout_samples: int = 4
    popsize: int = 6
    generations: int = 12
    points: int = 8
    aggregate: str = "cvar(0.5)"
    seed: int = 1
    settings: tuple[str, ...] = ("ideal", "typical-raw", "typical-filtered", "typical-ekf")
    schemes: tuple[str, ...] = SCHEMES
    #: the schemes tuned in the EKF setting (each costs a compile of the EKF loop)
    ekf_schemes: tuple[str, ...] = ("pid", "pid-afc")
    quick: bool = False

    @classmethod
    def quick_config(cls) -> DesignConfig:
        """A run of about a minute: PID and PID-AFC, typical filtered only, 3 s runs, two
        generations of a small population (a smoke test, not for conclusions)."""
        return cls(duration=3.0, transient=1.5, samples=2, holdout_samples=1, popsize=2,
                   generations=2, points=3, settings=("typical-filtered",),
                   schemes=("pid", "pid-afc"), quick=True)  # fmt: skip

    @property
    def budget(self) -> str:
        return (f"NSGA-II, popsize {self.popsize} x parameters, {self.generations} generations "
                f"after the initial population, {self.samples} draws per training case, "
                f"{self.holdout_samples} per held-out case")  # fmt: skip


def _paper_disturbance(kind: str) -> list[dict]:
    from quadafc.scenario import Scenario

    study = StudyConfig()
    scn = Scenario().replace(disturbances=study.disturbance(kind, study.channels))
    return scn.to_dict()["disturbance"]


def pairs(cfg: DesignConfig) -> list[tuple[str, str]]:
    """The (setting, scheme) tunings of ``cfg``."""
    out = []
    for s in cfg.settings:
        for scheme in cfg.schemes:
            if s == "typical-ekf" and scheme not in cfg.ekf_schemes:
                continue
            out.append((s, scheme))
    return out


def spec_for(cfg: DesignConfig, setting: str, scheme: str) -> TuneSpec:
    """The tuning spec of ``scheme`` under ``setting``."""
    keys = copy.deepcopy(dict((k, v) for k, _, v in SETTINGS)[setting])
    base: dict[str, Any] = {"duration": cfg.duration, "pid": {"filter_coefficient": 100.0},
                            "disturbance": _paper_disturbance("sine"), **keys}  # fmt: skip
    params = dict(SPACES[scheme])
    if scheme in AFC and "sensors" in base:
        base["sensors"] = {**base["sensors"], "afc_filter_order": 2, "afc_cutoff_hz": 30.0}
        params[AFC_CUTOFF[0]] = AFC_CUTOFF[1]
        if setting == "typical-ekf":
            base["sensors"]["afc_accel"] = "estimator"
    mass = {"vehicle.mass": {"dist": "uniform", "low": 0.585, "high": 0.715}}  # 0.65 kg +-10 %
    data = {
        "name": f"{setting}-{scheme}", "scheme": scheme, "base": base,
        "case": [{}],
        "ensemble": {"samples": cfg.samples, "seed": cfg.seed, "parameters": mass},
        "parameters": params,
        "objective": {"window": [cfg.transient, cfg.duration], "goals": list(GOALS),
                      "aggregate": cfg.aggregate, "diverged": "infeasible"},
        "optimizer": {"method": "nsga2", "popsize": cfg.popsize, "maxiter": cfg.generations,
                      "seed": cfg.seed},
        "holdout": {"case": [{"disturbance": _paper_disturbance("pulse")}, {}],
                    "ensemble": {"samples": cfg.holdout_samples, "seed": cfg.seed + 1000,
                                 "parameters": mass},
                    "points": cfg.points},
    }  # fmt: skip
    return TuneSpec.from_dict(data)


@dataclass
class DesignResult:
    """Every tuning of the study, by (setting, scheme); ``knees`` one row per tuning (the
    knee on the training and the held-out cases); ``points`` every held-out point."""

    config: DesignConfig
    tunings: dict[tuple[str, str], TuneResult]
    knees: pd.DataFrame
    points: pd.DataFrame
    timing: dict[str, float] = field(default_factory=dict)
    #: the paper's values of the same parameters on the held-out cases
    untuned: pd.DataFrame = field(default_factory=pd.DataFrame)

    @property
    def runs(self) -> int:
        """Simulated runs: the search's and the held-out evaluation's."""
        n = 0
        for r in self.tunings.values():
            n += r.evaluations * r.spec.n_cases
            if r.holdout is not None:
                n += len(r.holdout.runs)
        return n


def _precompile(cfg: DesignConfig, todo: list[tuple[str, str]]) -> None:
    """The loops of every tuning compiled in parallel worker processes (one per core)."""
    from quadafc.sim.engine import controller_for
    from quadafc.sim.loop import precompile

    entries = []
    for setting, scheme in todo:
        spec = spec_for(cfg, setting, scheme)
        lo, hi = spec.bounds()
        scn = spec.scenario((lo + hi) / 2, 0)
        entries.append((controller_for(scn), scn, True))
    precompile(entries)


def run_design(config: DesignConfig | None = None,
               progress: Callable[[str], None] | None = None) -> DesignResult:  # fmt: skip
    """Run every tuning of the study and its held-out evaluation (no files written; see
    :func:`quadafc.study.design_report.write_design`)."""
    cfg = config or DesignConfig()
    say = progress or (lambda _msg: None)
    todo = pairs(cfg)
    t0 = time.perf_counter()
    say(f"compiling the loops of {len(todo)} tunings (cached after the first run)")
    _precompile(cfg, todo)
    t_compile = time.perf_counter() - t0
    tunings: dict[tuple[str, str], TuneResult] = {}
    for k, (setting, scheme) in enumerate(todo):
        spec = spec_for(cfg, setting, scheme)
        say(f"tuning {k + 1}/{len(todo)}: {scheme} under {setting} ({len(spec.parameters)} "
            f"parameters, {spec.population} candidates x {spec.n_cases} cases per "
            "generation)")  # fmt: skip
        tunings[(setting, scheme)] = tune(spec)
    knees, points = _tables(tunings)
    say("the untuned designs (the paper's values) on the held-out cases")
    untuned = pd.DataFrame([_untuned(setting, scheme, r.spec)
                            for (setting, scheme), r in tunings.items()])  # fmt: skip
    timing = {"compile": t_compile, "total": time.perf_counter() - t0}
    return DesignResult(cfg, tunings, knees, points, timing, untuned)


def _get(d: dict, path: str) -> Any:
    for part in path.split("."):
        d = d[part]
    return d


#: The baselines' own defaults of the options tuned (docs/baselines.md).
BASELINE_DEFAULTS = {"controller.filter_hz": 30.0, "controller.wc_z": math.sqrt(5.0),
                     "controller.wo_z": 4 * math.sqrt(5.0)}  # fmt: skip


def paper_values(spec: TuneSpec) -> np.ndarray:
    """The tuned parameters' values in the untuned scenario: the paper's (Table 4, IN 1,
    its learning rates and fuzzy scales), the baselines' defaults, and AFC's alpha' cut-off
    as the study's base sets it."""
    scn = spec._scenario(None, spec.cases[0], spec.members[0], spec.name).to_dict()
    out = []
    for path, lo, hi in spec.parameters:
        v = BASELINE_DEFAULTS[path] if path in BASELINE_DEFAULTS else _get(scn, path)
        out.append(min(max(float(v), lo), hi))
    return np.array(out)


def _untuned(setting: str, scheme: str, spec: TuneSpec) -> dict[str, Any]:
    from quadafc.optimize import t_interval
    from quadafc.sweeps.tune import run_values

    x = paper_values(spec)
    rv = run_values(spec, x[None, :], holdout=True)
    done = ~rv.diverged[0]
    row: dict[str, Any] = {"setting": setting, "scheme": scheme,
                           "holdout_diverged": int((~done).sum()),
                           "parameters": _describe(spec, x)}  # fmt: skip
    for j, g in enumerate(GOALS):
        mean, half, _ = t_interval(rv.values[0, done, j])
        row[f"holdout_{g}_mean"], row[f"holdout_{g}_ci95"] = mean, half
    return row


def _tables(tunings: dict[tuple[str, str], TuneResult]) -> tuple[pd.DataFrame, pd.DataFrame]:
    krows, prows = [], []
    for (setting, scheme), res in tunings.items():
        base = {"setting": setting, "scheme": scheme, "front_size": len(res.front_f),
                "feasible": res.feasible}  # fmt: skip
        if res.holdout is None:
            krows.append(base)
            continue
        tab = res.holdout.table
        per_case = _per_case(res)
        for _, row in tab.iterrows():
            p = {**base, **{k: row[k] for k in tab.columns}, **per_case.get(int(row["point"]), {})}
            p["parameters"] = _describe(res.spec, np.array([row[q] for q, _, _ in
                                                            res.spec.parameters]))  # fmt: skip
            prows.append(p)
            if row["knee"]:
                krows.append(p)
    return pd.DataFrame(krows), pd.DataFrame(prows)


def _per_case(res: TuneResult) -> dict[int, dict[str, Any]]:
    """Point -> the held-out means, interval half-widths and divergences of each held-out
    case alone (columns ``c{k}_{goal}_mean``, ``c{k}_{goal}_ci95``, ``c{k}_diverged``)."""
    from quadafc.optimize import t_interval

    runs = res.holdout.runs
    runs = runs[runs["set"] == "holdout"]
    out: dict[int, dict[str, Any]] = {}
    for (point, case), g in runs.groupby(["point", "case"]):
        row = out.setdefault(int(point), {})
        done = g[g["outcome"] == "completed"]
        row[f"c{case}_diverged"] = int(len(g) - len(done))
        for goal in GOALS:
            mean, half, _ = t_interval(done[goal].to_numpy())
            row[f"c{case}_{goal}_mean"], row[f"c{case}_{goal}_ci95"] = mean, half
    return out


def filter_delay(cutoff_hz: float, order: int = 2) -> float:
    """s; the low-frequency group delay of a Butterworth low-pass: sqrt(2) / w_c for the
    second order, 1 / w_c for the first."""
    wc = 2 * math.pi * cutoff_hz
    return (math.sqrt(2) if order == 2 else 1.0) / wc


def verdicts(res: DesignResult, case: int | None = None) -> pd.DataFrame:
    """Per setting and scheme (PID excepted), against PID's knee on the held-out cases: how
    many of the scheme's held-out points dominate it, the best of them (the largest
    smaller of the two improvements), its ratios to PID's knee, whether both goals are
    better beyond the 95 % intervals, and the cost of its alpha' filter; and the set
    coverage both ways between the scheme's held-out points and PID's (:func:`_coverage`).
    ``case``: judged on that held-out case alone (its index in :data:`HOLDOUT`), or on all
    of them together (None)."""
    pts = res.points
    rows = []
    pre = "holdout_" if case is None else f"c{case}_"
    if pts.empty or f"{pre}{GOALS[0]}_mean" not in pts:
        return pd.DataFrame(rows)
    e, j = (f"{pre}{g}_mean" for g in GOALS)
    ce, cj = (f"{pre}{g}_ci95" for g in GOALS)
    div = f"{pre}diverged"
    for setting in dict.fromkeys(pts.setting):
        sub = pts[pts.setting == setting]
        ref = sub[(sub.scheme == "pid") & sub.knee]
        if ref.empty:
            continue
        r = ref.iloc[0]
        pid_pts = sub[(sub.scheme == "pid") & (sub[div] == 0)]
        for scheme in dict.fromkeys(sub.scheme):
            if scheme == "pid":
                continue
            mine = sub[(sub.scheme == scheme) & (sub[div] == 0)]
            dom = mine[(mine[e] < r[e]) & (mine[j] < r[j])]
            row: dict[str, Any] = {
                "setting": setting, "held_out": "all" if case is None else HOLDOUT[case],
                "scheme": scheme, "points": len(sub[sub.scheme == scheme]),
                "dominating": len(dom), "pid_error": r[e], "pid_jerk": r[j],
                "covers_pid": _coverage(mine, pid_pts, e, j),
                "covered_by_pid": _coverage(pid_pts, mine, e, j),
            }  # fmt: skip
            cand = dom if len(dom) else mine
            if len(cand):
                gain = np.minimum(r[e] / cand[e], r[j] / cand[j])
                b = cand.loc[gain.idxmax()]
                row.update(error=b[e], jerk=b[j], error_ratio=b[e] / r[e], jerk_ratio=b[j] / r[j],
                           beyond_interval=bool(len(dom)) and bool(
                               b[e] + _z(b[ce]) < r[e] - _z(r[ce])
                               and b[j] + _z(b[cj]) < r[j] - _z(r[cj])),
                           parameters=b["parameters"])  # fmt: skip
                cut = b.get(AFC_CUTOFF[0])
                if cut is not None and isinstance(cut, float) and math.isfinite(cut):
                    row["afc_cutoff_hz"] = cut
                    row["filter_delay_ms"] = 1e3 * filter_delay(cut)
            rows.append(row)
    return pd.DataFrame(rows)


def _coverage(a: pd.DataFrame, b: pd.DataFrame, e: str, j: str) -> float:
    """Zitzler's set coverage C(A, B): the fraction of B's points that some point of A
    dominates (no worse in both goals, better in one); NaN for an empty B."""
    if len(b) == 0:
        return math.nan
    ae, aj = a[e].to_numpy()[:, None], a[j].to_numpy()[:, None]
    be, bj = b[e].to_numpy()[None, :], b[j].to_numpy()[None, :]
    dom = (ae <= be) & (aj <= bj) & ((ae < be) | (aj < bj))
    return float(dom.any(axis=0).mean())


def _describe(spec: TuneSpec, x: np.ndarray) -> str:
    return "; ".join(f"{p} = {v:.4g}" for (p, _, _), v in zip(spec.parameters, x, strict=True))


def _z(v: Any) -> float:
    return 0.0 if v is None or not math.isfinite(float(v)) else float(v)
