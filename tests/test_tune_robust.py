"""The robust, multi-objective search (quadafc/optimize, quadafc/sweeps/tune*.py): the
aggregates against numpy and the Rockafellar-Uryasev definition, the methods on problems
with known answers, seeding and resume through the archive's replay, held-out evaluation
recomputed from its runs, progress, and every bad key a one-line error."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from quadafc import Scenario
from quadafc.cli import main
from quadafc.errors import ConfigError
from quadafc.optimize import Aggregate, Problem, cvar, knee_index, nondominated, run
from quadafc.sim.engine import simulate_metrics
from quadafc.sweeps.tune import RunValues, objectives
from quadafc.sweeps.tune_spec import TuneSpec

# -- aggregates --------------------------------------------------------------------------


def _ru_cvar(v: np.ndarray, alpha: float) -> float:
    """Rockafellar & Uryasev (2000): min over c of c + E[(v - c)+] / (1 - alpha); the
    minimum of this convex piecewise-linear function lies at one of the values."""
    return min(c + np.maximum(v - c, 0.0).mean() / (1 - alpha) for c in v)


def test_cvar_and_quantile_equal_their_definitions_on_a_case_matrix() -> None:
    rng = np.random.default_rng(3)
    m = rng.lognormal(size=(6, 13))  # 6 candidates x 13 cases
    for alpha in (0.0, 0.5, 0.8, 0.9, 0.95):
        want = [_ru_cvar(row, alpha) for row in m]
        np.testing.assert_allclose(cvar(m, alpha), want, rtol=1e-12)
        np.testing.assert_allclose(Aggregate.parse("a", f"cvar({alpha})")(m), want, rtol=1e-12)
    np.testing.assert_allclose(cvar(m, 0.0), m.mean(axis=1), rtol=1e-12)
    k = 4  # (1 - alpha) n whole: the mean of the k worst cases
    np.testing.assert_allclose(cvar(m[:, :12], 1 - k / 12), np.sort(m[:, :12])[:, -k:].mean(1))
    for q in (0.0, 0.25, 0.9, 1.0):
        np.testing.assert_array_equal(Aggregate.parse("a", f"quantile({q})")(m),
                                      np.quantile(m, q, axis=1))  # fmt: skip
    np.testing.assert_array_equal(Aggregate.parse("a", "mean")(m), m.mean(axis=1))


def test_objectives_aggregate_each_goal_over_the_completed_cases() -> None:
    spec = TuneSpec.from_dict({**MULTI, "objective": {**MULTI["objective"],
                                                      "aggregate": "cvar(0.5)"}})  # fmt: skip
    rng = np.random.default_rng(1)
    vals = rng.uniform(size=(3, 4, 2))
    div = np.zeros((3, 4), bool)
    div[2, 1] = True
    vals[2, 1] = np.nan
    f, g = objectives(spec, RunValues(vals, div, np.zeros((3, 4))))
    for i in range(2):
        for j in range(2):
            assert f[i, j] == pytest.approx(_ru_cvar(vals[i, :, j], 0.5), rel=1e-12)
    np.testing.assert_array_equal(g[:, 0], [0.0, 0.0, 0.25])  # the fraction diverged
    assert f[2, 0] == pytest.approx(_ru_cvar(np.delete(vals[2, :, 0], 1), 0.5), rel=1e-12)


def test_pareto_utilities_against_brute_force() -> None:
    rng = np.random.default_rng(5)
    f = rng.uniform(size=(60, 3))
    mask = nondominated(f)
    for i in range(60):
        dominated = any((f[j] <= f[i]).all() and (f[j] < f[i]).any() for j in range(60))
        assert mask[i] == (not dominated)
    front = np.array([[0.0, 1.0], [0.2, 0.3], [1.0, 0.0]])
    assert knee_index(front) == 1


# -- the methods on problems with known answers ------------------------------------------


def _zdt1(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """ZDT1 (Zitzler, Deb & Thiele 2000): the Pareto set is x[1:] = 0, on which
    f2 = 1 - sqrt(f1)."""
    g = 1 + 9 * x[:, 1:].mean(axis=1)
    f1 = x[:, 0]
    return np.c_[f1, g * (1 - np.sqrt(f1 / g))], np.zeros((len(x), 0))


def test_nsga2_finds_the_analytic_pareto_set_seeded_and_resumable() -> None:
    p = Problem(np.zeros(3), np.ones(3), 2, 0, _zdt1)
    a = run(p, "nsga2", 12, 60, seed=4)
    f = np.concatenate([b.f for b in a])
    x = np.concatenate([b.x for b in a])
    front = nondominated(f)
    assert front.sum() >= 20
    gap = np.abs(f[front, 1] - (1 - np.sqrt(f[front, 0])))  # from the analytic front
    assert np.quantile(gap, 0.95) < 0.01 and gap.max() < 0.1, np.sort(gap)[-5:]
    assert np.quantile(np.abs(x[front, 1:]), 0.95) < 0.01
    assert f[front, 0].min() < 0.02 and f[front, 0].max() > 0.95  # the whole front
    again = run(p, "nsga2", 12, 60, seed=4)
    assert all(np.array_equal(u.x, v.x) and np.array_equal(u.f, v.f) for u, v in
               zip(a, again, strict=True))  # fmt: skip
    evaluated = []

    def counting(x):
        evaluated.append(len(x))
        return _zdt1(x)

    resumed = run(Problem(np.zeros(3), np.ones(3), 2, 0, counting), "nsga2", 12, 60, seed=4,
                  archive=a[:25])  # fmt: skip
    assert len(evaluated) == len(a) - 25  # the first 25 generations replayed, not evaluated
    assert all(np.array_equal(u.x, v.x) for u, v in zip(a, resumed, strict=True))
    other = run(p, "nsga2", 12, 5, seed=5)
    assert not np.array_equal(other[1].x, a[1].x)


@pytest.mark.parametrize("method", ["de", "cmaes"])
def test_single_objective_methods_find_the_minimiser(method: str) -> None:
    target = np.array([0.3, -1.2, 2.5])

    def quad(x):
        return (((x - target) * [1.0, 3.0, 0.5]) ** 2).sum(axis=1)[:, None], np.zeros((len(x), 0))

    p = Problem(np.full(3, -3.0), np.full(3, 3.0), 1, 0, quad)
    a = run(p, method, 6, 60, seed=7)
    x = np.concatenate([b.x for b in a])
    f = np.concatenate([b.f for b in a])[:, 0]
    np.testing.assert_allclose(x[np.argmin(f)], target, atol=2e-3)
    resumed = run(p, method, 6, 60, seed=7, archive=a[:10])
    assert all(np.array_equal(u.x, v.x) for u, v in zip(a, resumed, strict=True))


@pytest.mark.parametrize("method", ["de", "cmaes"])
def test_constraints_are_constraints(method: str, tmp_path, monkeypatch) -> None:
    """min x0 + x1 subject to x0 >= 0.6: the optimum (0.6, 0) lies on the constraint."""
    monkeypatch.chdir(tmp_path)  # cma logs to ./outcmaes unless told not to: nothing written

    def fun(x):
        return (x[:, 0] + x[:, 1])[:, None], (0.6 - x[:, 0])[:, None]

    a = run(Problem(np.zeros(2), np.ones(2), 1, 1, fun), method, 8, 50, seed=3)
    x = np.concatenate([b.x for b in a])
    f = np.concatenate([b.f for b in a])[:, 0]
    ok = np.concatenate([b.feasible for b in a])
    i = np.flatnonzero(ok)[np.argmin(f[ok])]
    np.testing.assert_allclose(x[i], [0.6, 0.0], atol=2e-3)
    assert f.min() < f[i]  # infeasible candidates scored better and were not taken
    assert list(tmp_path.iterdir()) == []


# -- through quadafc tune ----------------------------------------------------------------

DIST = [{"kind": "sine", "amplitude": 1.0, "frequency": 1.0, "channels": ["z"]}]
MULTI = {
    "name": "m", "scheme": "pid",
    "base": {"duration": 1.0, "disturbance": DIST},
    "case": [{}, {"disturbance": [{**DIST[0], "amplitude": 2.0}]}],
    "ensemble": {"samples": 2, "seed": 3,
                 "parameters": {"vehicle.mass": {"dist": "uniform", "low": 0.6, "high": 0.7}}},
    "parameters": {"pid.gains.z.kp": [4.0, 20.0], "pid.gains.z.kd": [2.0, 8.0]},
    "objective": {"window": [0.5, 1.0], "goals": ["z.rms_error", "z.rms_jerk"]},
    "optimizer": {"popsize": 3, "maxiter": 2, "seed": 2},
    "holdout": {"case": [{"disturbance": [{"kind": "pulse", "amplitude": 1.0,
                                            "channels": ["z"]}]}],
                "ensemble": {"samples": 2, "seed": 11}, "points": 3},
}  # fmt: skip


def _file(tmp_path, spec: dict, name: str = "spec.toml"):
    import quadafc._toml as t

    f = tmp_path / name
    f.write_text(t.dumps(spec))
    return f


def test_a_pareto_tuning_writes_its_front_and_a_held_out_evaluation_from_its_runs(tmp_path):
    out = tmp_path / "out"
    assert main(["tune", str(_file(tmp_path, MULTI)), "--out", str(out), "-q"]) == 0
    spec = TuneSpec.from_dict(MULTI)
    assert spec.n_cases == 4 and spec.method == "nsga2" and spec.constraint_names == ("diverged",)
    front = pd.read_csv(out / "pareto.csv")
    res = json.loads((out / "result.json").read_text())
    assert res["front_size"] == len(front) and res["generations"] == 2
    assert front["knee"].sum() == 1 and (out / "front.png").is_file()
    f = front[["z.rms_error", "z.rms_jerk"]].to_numpy()
    assert nondominated(f).all()  # no member dominates another
    knee = front[front["knee"]].iloc[0]
    # The held-out evaluation, recomputed from its own runs: the knee on every held-out case
    ho = pd.read_csv(out / "holdout.csv")
    runs = pd.read_csv(out / "holdout_runs.csv")
    krow = ho[ho["knee"]].iloc[0]
    x = np.array([knee["pid.gains.z.kp"], knee["pid.gains.z.kd"]])
    assert len(spec.holdout_members) == 2  # one held-out case under two draws
    mets = simulate_metrics([spec.scenario(x, c, holdout=True) for c in range(2)])
    errs = np.array([m["window"]["axes"]["z"]["rms_error"] for m in mets])
    mine = runs[(runs["set"] == "holdout") & (runs["point"] == krow["point"])]
    np.testing.assert_allclose(mine["z.rms_error"], errs, rtol=1e-12)
    assert krow["holdout_z.rms_error"] == pytest.approx(errs.mean(), rel=1e-12)
    from scipy import stats

    half = stats.t.ppf(0.975, 1) * errs.std(ddof=1) / np.sqrt(2)
    assert krow["holdout_z.rms_error_ci95"] == pytest.approx(half, rel=1e-9)
    # the held-out conditions are other ones: a pulse, other masses and seeds
    scn = spec.scenario(x, 0, holdout=True)
    assert scn.disturbances[0].kind == "pulse" and scn.seed != spec.scenario(x, 0).seed
    # the training figures rerun equal the search's own
    assert krow["train_z.rms_error"] == pytest.approx(knee["z.rms_error"], rel=1e-12)
    toml = (out / "best.toml").read_text()
    assert "knee of the Pareto front" in toml and repr(float(knee["pid.gains.z.kp"])) in toml


def test_a_resumed_pareto_tuning_equals_the_uninterrupted_one(tmp_path):
    whole, part = tmp_path / "whole", tmp_path / "part"
    spec = {**MULTI, "holdout": None}
    del spec["holdout"]
    assert main(["tune", str(_file(tmp_path, spec)), "--out", str(whole), "-q"]) == 0
    short = {**spec, "optimizer": {**spec["optimizer"], "maxiter": 1}}
    assert main(["tune", str(_file(tmp_path, short, "s.toml")), "--out", str(part), "-q"]) == 0
    assert main(["tune", str(_file(tmp_path, spec)), "--out", str(part), "--resume",
                 "-q"]) == 0  # fmt: skip
    pd.testing.assert_frame_equal(pd.read_csv(part / "pareto.csv"),
                                  pd.read_csv(whole / "pareto.csv"))  # fmt: skip
    pd.testing.assert_frame_equal(pd.read_csv(part / "history.csv"),
                                  pd.read_csv(whole / "history.csv"))  # fmt: skip


def test_progress_goes_to_stderr_and_quiet_silences_it(tmp_path, capsys):
    spec = {**MULTI, "case": [{}], "ensemble": {"samples": 1}, "optimizer": {"popsize": 2,
            "maxiter": 1, "seed": 1}}  # fmt: skip
    del spec["holdout"]
    f = _file(tmp_path, spec)
    assert main(["tune", str(f), "--out", str(tmp_path / "a")]) == 0
    err = capsys.readouterr().err
    assert "generation 1/1: front " in err and "runs/s, ETA" in err, err
    assert main(["tune", str(f), "--out", str(tmp_path / "b"), "-q"]) == 0
    assert capsys.readouterr().err == ""


def test_a_constraint_no_candidate_meets_exits_3_and_tunes_nothing(tmp_path, capsys):
    spec = {
        **MULTI,
        "case": [{}],
        "ensemble": {"samples": 1},
        "constraints": {"tilt_deg": 1e-6},
        "optimizer": {"popsize": 2, "maxiter": 1},
    }
    del spec["holdout"]
    out = tmp_path / "out"
    assert main(["tune", str(_file(tmp_path, spec)), "--out", str(out), "-q"]) == 3
    err = capsys.readouterr().err.strip()
    assert "no candidate met the constraints (diverged, tilt)" in err, err
    assert not (out / "best.toml").exists() and (out / "result.json").is_file()
    assert json.loads((out / "result.json").read_text())["feasible"] is False


def test_the_saturation_constraint_is_the_worst_case_fraction_over_the_bound() -> None:
    spec = TuneSpec.from_dict({**MULTI, "constraints": {"saturation": 0.05}})
    assert spec.constraint_names == ("diverged", "saturation")
    sat = np.array([[0.0, 0.01, 0.2, 0.0], [0.04, 0.0, 0.0, 0.05]])
    rv = RunValues(np.ones((2, 4, 2)), np.zeros((2, 4), bool), sat)
    _, g = objectives(spec, rv)
    np.testing.assert_allclose(g[:, 1], [0.2 - 0.05, 0.0])
    assert (g[1] <= 0).all() and g[0, 1] > 0  # the second is feasible, the first is not


@pytest.mark.parametrize("change, key", [
    ({"objective": {"goals": ["z.rms_errr", "z.rms_jerk"]}}, "objective.goals[0]"),
    ({"objective": {"goals": ["z.rms_error"], "terms": {"z.iae": 1.0}}}, "objective.goals"),
    ({"objective": {"goals": ["z.rms_error", "z.rms_error"]}}, "objective.goals"),
    ({"ensemble": {"samples": 0}}, "ensemble.samples"),
    ({"ensemble": {"samples": 2, "draws": 3}}, "ensemble.draws"),
    ({"ensemble": {"samples": 2, "parameters": {"vehicle.mass": {"dist": "grid",
                                                                  "values": [1]}}}},
     "ensemble.parameters.vehicle.mass.dist"),
    ({"parameters": {"pid.gains.z.kp": [20.0, 4.0]}}, "parameters.pid.gains.z.kp"),
    ({"parameters": {"pid.gains.z.kp": [-5.0, 4.0]}}, "parameters.pid.gains.z.kp"),
    ({"case": [{}], "ensemble": {"samples": 1},
      "objective": {"goals": ["z.rms_error", "z.rms_jerk"], "aggregate": "cvar(0.9)"}},
     "objective.aggregate"),
    ({"objective": {"goals": ["z.rms_error", "z.iae"], "aggregate": "cvar(1.0)"}},
     "objective.aggregate"),
    ({"objective": {"goals": ["z.rms_error", "z.iae"], "aggregate": "median"}},
     "objective.aggregate"),
    ({"objective": {"goals": ["z.rms_error"]}, "optimizer": {"method": "nsga2"}},
     "optimizer.method"),
    ({"optimizer": {"method": "de"}}, "optimizer.method"),
    ({"optimizer": {"method": "pso"}}, "optimizer.method"),
    ({"constraints": {"saturation": 1.5}}, "constraints.saturation"),
    ({"constraints": {"tilt": 30}}, "constraints.tilt"),
    ({"holdout": {"case": MULTI["case"], "ensemble": MULTI["ensemble"]}},
     "holdout.ensemble.seed"),
    ({"holdout": {"points": 3}}, "holdout"),
    ({"holdout": {"case": [{"bogus": 1}]}}, "holdout.case[0].bogus"),
])  # fmt: skip
def test_bad_robust_keys_are_one_line_naming_the_key(tmp_path, capsys, change, key):
    spec = {**MULTI, **change}
    if "objective" in change:
        spec["objective"] = {"window": [0.5, 1.0], **change["objective"]}
    out = tmp_path / "out"
    assert main(["tune", str(_file(tmp_path, spec)), "--out", str(out), "-q"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.startswith(f"quadafc: error: {key}: got "), err
    assert not out.exists()


def test_an_ensemble_draws_conditions_the_same_for_every_candidate() -> None:
    spec = TuneSpec.from_dict(MULTI)
    x = np.array([10.0, 5.0])
    masses = [spec.scenario(x, c).vehicle.mass for c in range(4)]
    assert masses[0] == masses[2] and masses[1] == masses[3] and masses[0] != masses[1]
    assert all(0.6 <= m <= 0.7 for m in masses)
    seeds = {spec.scenario(x, c).seed for c in range(4)}
    assert len(seeds) == 4  # each case under each draw its own noise
    assert spec.scenario(x, 1).seed == spec.scenario(np.array([5.0, 3.0]), 1).seed
    with pytest.raises(ConfigError, match=r"ensemble\.parameters\.vehicle\.mass"):
        TuneSpec.from_dict(
            {
                **MULTI,
                "ensemble": {
                    "samples": 2,
                    "parameters": {"vehicle.mass": {"dist": "uniform", "low": -1.0, "high": -0.5}},
                },
            }
        ).check()


def test_one_check_builds_a_case_vehicle() -> None:
    """The scenario the engine runs is the spec's (a cross-check of scenario())."""
    spec = TuneSpec.from_dict(MULTI)
    scn = spec.scenario(np.array([10.0, 5.0]), 3)
    d = {
        "duration": 1.0,
        "scheme": "pid",
        "disturbance": MULTI["case"][1]["disturbance"],
        "seed": scn.seed,
        "vehicle": {"mass": scn.vehicle.mass},
        "pid": {"gains": {"z": {"kp": 10.0, "kd": 5.0}}},
        "metrics": {"window": [0.5, 1.0]},
    }
    assert Scenario.from_dict(d).replace(name=scn.name) == scn


def test_the_front_merged_a_batch_at_a_time_is_the_archive_front() -> None:
    """tune keeps the front incrementally (the union of the old front and a batch); it must
    be the non-dominated feasible set of the whole archive."""
    from quadafc.optimize import Batch
    from quadafc.sweeps.tune import _Front

    spec = TuneSpec.from_dict({**MULTI, "constraints": {"saturation": 0.5}})
    rng = np.random.default_rng(8)
    front, xs, fs, oks = _Front(spec), [], [], []
    for _ in range(12):
        x = rng.uniform(size=(15, 2))
        f = rng.uniform(size=(15, 2))
        g = rng.uniform(-1, 0.3, size=(15, 2))
        b = Batch(x, f, g)
        front.add(b)
        xs.append(x), fs.append(f), oks.append(b.feasible)
    f_all, x_all = np.concatenate(fs), np.concatenate(xs)
    want = nondominated(f_all, np.concatenate(oks))
    got = {tuple(r) for r in front.x}
    assert got == {tuple(r) for r in x_all[want]} and len(got) == want.sum()


def test_a_tilt_constraint_reads_the_recorded_attitude(tmp_path) -> None:
    """constraints.tilt_deg: the largest |phi|, |theta| after the window's start, from the
    state recorded every TILT_EVERY steps; recomputed here from a run of the same scenario,
    and a bound below it makes the candidate infeasible."""
    from quadafc import simulate
    from quadafc.sweeps.tune import TILT_EVERY, run_values

    paper = [{**DIST[0], "channels": ["z", "phi", "theta"]}]  # the paper's: rotors clip
    spec = TuneSpec.from_dict({**MULTI, "case": [{"disturbance": paper}],
                               "ensemble": {"samples": 1},
                               "constraints": {"tilt_deg": 1.0}})  # fmt: skip
    assert spec.constraint_names == ("diverged", "tilt")
    x = np.array([[10.0, 5.0], [15.0, 3.0]])
    rv = run_values(spec, x)
    for i in range(2):
        r = simulate(spec.scenario(x[i], 0), save_every=TILT_EVERY)
        s = r.series(0)
        late = s["t"] >= 0.5
        assert rv.tilt[i, 0] == pytest.approx(np.degrees(np.abs(s["state"][late][:, 3:5]).max()),
                                              rel=1e-12)  # fmt: skip
        full = simulate_metrics([spec.scenario(x[i], 0)])[0]
        m = full["window"]["axes"]["z"]
        assert rv.values[i, 0, 0] == pytest.approx(m["rms_error"], rel=1e-12)
        # the saturated fraction: clipped rotor samples over 4 rotors x 1,000 control samples
        if i == 0:  # the default gains: the default scenario's own run clips as many
            plain = Scenario.from_dict({"duration": 1.0, "disturbance": paper})
            clipped = simulate_metrics([plain])[0]["clipped_rotor_samples"]
            assert clipped > 0 and full["clipped_rotor_samples"] == clipped
        assert rv.saturation[i, 0] == full["clipped_rotor_samples"] / 4000
    _, g = objectives(spec, rv)
    np.testing.assert_allclose(g[:, 1], rv.tilt[:, 0] - 1.0)
    with pytest.raises(ConfigError, match=r"constraints\.tilt_deg"):
        TuneSpec.from_dict({**MULTI, "constraints": {"tilt_deg": 95}})
