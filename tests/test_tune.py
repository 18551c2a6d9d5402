"""quadafc tune (quadafc/sweeps/tune.py): the objective against a direct computation, the
search seeded and resumable, the outputs, and refusals."""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest

from quadafc import Scenario
from quadafc.cli import main
from quadafc.errors import ConfigError
from quadafc.sim.engine import simulate_metrics
from quadafc.sweeps.tune import TuneSpec, evaluate, tune

SPEC = {
    "name": "t", "scheme": "pid",
    "base": {"duration": 2.0},
    "case": [{"disturbance": [{"kind": "sine", "amplitude": 1.0, "frequency": 1.0,
                               "channels": ["z"]}]}, {}],
    "parameters": {"pid.gains.z.kp": [4.0, 20.0], "pid.gains.z.kd": [2.0, 8.0]},
    "objective": {"window": [1.0, 2.0], "terms": {"z.rms_error": 1.0, "z.rms_jerk": 0.01}},
    "optimizer": {"popsize": 3, "maxiter": 3, "seed": 2},
}  # fmt: skip


def test_the_objective_is_the_weighted_mean_of_the_windowed_metrics() -> None:
    spec = TuneSpec.from_dict(SPEC)
    pop = np.array([[10.0, 5.0], [15.0, 3.0]])
    got = evaluate(spec, pop)
    for i, (kp, kd) in enumerate(pop):
        vals = []
        for c in range(2):
            d = {"duration": 2.0, "scheme": "pid", **SPEC["case"][c],
                 "pid": {"gains": {"z": {"kp": kp, "kd": kd}}},
                 "metrics": {"window": [1.0, 2.0]}}  # fmt: skip
            w = simulate_metrics([Scenario.from_dict(d)])[0]["window"]["axes"]["z"]
            vals.append(w["rms_error"] + 0.01 * w["rms_jerk"])
        assert got[i, 0] == pytest.approx(np.mean(vals), rel=1e-12)


def test_seeded_and_resumable(tmp_path) -> None:
    spec = TuneSpec.from_dict(SPEC)
    a = tune(spec)
    b = tune(spec)
    np.testing.assert_array_equal(a.best, b.best)
    # generation 0 (the initial population), then maxiter = 3
    assert len(a.history) == 4 and a.history[-1]["best"] <= a.history[0]["best"]
    out = tmp_path / "run"
    out.mkdir()
    tune(TuneSpec.from_dict({**SPEC, "optimizer": {**SPEC["optimizer"], "maxiter": 2}}), out)
    resumed = tune(spec, out, resume=True)
    # the saved generations replayed, then one more: the uninterrupted search, bit for bit
    assert resumed.history == a.history
    np.testing.assert_array_equal(resumed.best, a.best)


def test_the_command_writes_a_scenario_fragment(tmp_path) -> None:
    import quadafc._toml as t

    f = tmp_path / "spec.toml"
    f.write_text(t.dumps(SPEC))
    out = tmp_path / "out"
    assert main(["tune", str(f), "--out", str(out), "-q"]) == 0
    best = tomllib.loads((out / "best.toml").read_text())
    res = json.loads((out / "result.json").read_text())
    assert best["pid"]["gains"]["z"]["kp"] == pytest.approx(res["best"]["pid.gains.z.kp"])
    for name in ("history.csv", "convergence.png", "population.npz"):
        assert (out / name).is_file()
    merged = Scenario.from_dict({"duration": 2.0, **best})  # the fragment is scenario keys
    assert merged.pid.gains["z"].kp == pytest.approx(res["best"]["pid.gains.z.kp"])
    assert main(["tune", str(f), "--out", str(out), "-q"]) == 2  # not over an earlier tuning


@pytest.mark.parametrize(
    ("change", "key"),
    [
        ({"parameters": {"pid.gains.z.kp": [5.0, 1.0]}}, "parameters.pid.gains.z.kp"),
        ({"parameters": {}}, "parameters"),
        ({"objective": {"terms": {"z.speed": 1.0}}}, "objective.terms.z.speed"),
        ({"optimizer": {"popsize": 1}}, "optimizer.popsize"),
        ({"scheme": "lqr"}, "scheme"),
        ({"samples": 3}, "samples"),
        ({"name": "/../../../../esc"}, "name"),
        ({"name": ""}, "name"),
        ({"name": 3}, "name"),
        ({"parameters": {"pid..kp": [1.0, 2.0]}}, "parameters.pid..kp"),
        ({"objective": {"window": [2.0, 1.0]}}, "objective.window"),
        ({"objective": {"window": [1.0, "x"]}}, "objective.window[1]"),
        ({"optimizer": {"seed": 2**64}}, "optimizer.seed"),
        ({"optimizer": {"seed": -1}}, "optimizer.seed"),
    ],
)
def test_bad_specs_are_refused_naming_the_key(change: dict, key: str) -> None:
    with pytest.raises(ConfigError, match=key.replace(".", r"\.").replace("[", r"\[")):
        TuneSpec.from_dict({**SPEC, **change}).check()


@pytest.mark.parametrize(
    ("change", "key", "allowed"),
    [
        ({"parameters": {"pid.gains.z.kpp": [1.0, 2.0]}}, "parameters.pid.gains.z.kpp",
         "one of kp, ki, kd"),
        ({"parameters": {"vehicle.mass": [0.0, 1.0]}}, "parameters.vehicle.mass", "> 0"),
        ({"parameters": {"disturbance[3].amplitude": [0.0, 1.0]}},
         "parameters.disturbance[3].amplitude", "does not exist"),
        ({"objective": {"window": [1.0, 50.0]}}, "objective.window", "lasts 2 s"),
        ({"objective": {"window": [3.0, 5.0]}}, "objective.window", "lasts 2 s"),
        ({"case": [{}, {"bogus": 1}]}, "case[1].bogus", "a scenario key"),
        ({"case": [{"duration": 1.5}]}, "objective.window", "case[0] lasts 1.5 s"),
        ({"base": {"duration": 2.0, "vehicle": {"mass": -1.0}}}, "base.vehicle.mass", "> 0"),
    ],
)  # fmt: skip
def test_spec_mistakes_are_one_line_before_anything_runs_or_is_written(
    tmp_path, capsys, change: dict, key: str, allowed: str
) -> None:
    import quadafc._toml as t

    f = tmp_path / "spec.toml"
    f.write_text(t.dumps({**SPEC, **change}))
    out = tmp_path / "out"
    assert main(["tune", str(f), "--out", str(out), "-q"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.startswith(f"quadafc: error: {key}: got "), err
    assert allowed in err, err
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["spec.toml"]


# -- the tuning folder: manifest, lock, kills, resume ---------------------------------------

FAST = {**SPEC, "base": {"duration": 0.5}, "case": [{}],
        "objective": {"window": [0.2, 0.5], "terms": {"z.rms_error": 1.0}},
        "optimizer": {"popsize": 2, "maxiter": 3, "seed": 2}}  # fmt: skip


def _spec_file(tmp_path, spec: dict = FAST, name: str = "spec.toml"):
    import quadafc._toml as t

    f = tmp_path / name
    f.write_text(t.dumps(spec))
    return f


def _hidden(folder) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def test_the_folder_has_a_manifest_and_the_name_stays_in_its_folder(tmp_path, monkeypatch):
    from quadafc.results_folder import read_manifest, verify

    monkeypatch.chdir(tmp_path)
    f = _spec_file(tmp_path, {**FAST, "name": "ok-name"})
    assert main(["tune", str(f), "-q"]) == 0  # the default folder: beside results/
    out = tmp_path / "results-tune-ok-name"
    assert verify(out) == [] and read_manifest(out)["command"] == "tune"
    assert _hidden(tmp_path) == []  # no lock file or temporary folder left


def test_resume_refuses_another_spec_and_continues_the_same(tmp_path, capsys):
    out = tmp_path / "out"
    f = _spec_file(tmp_path)
    assert main(["tune", str(f), "--out", str(out), "-q"]) == 0
    window = {**FAST["objective"], "window": [0.1, 0.5]}
    for change in ({"scheme": "pid-afc"}, {"objective": window},
                   {"parameters": {"pid.gains.z.kp": [4.0, 21.0]}}):  # fmt: skip
        g = _spec_file(tmp_path, {**FAST, **change}, "other.toml")
        capsys.readouterr()
        assert main(["tune", str(g), "--out", str(out), "--resume", "-q"]) == 2
        err = capsys.readouterr().err.strip()
        assert "\n" not in err and "--resume" in err and "SHA-256" in err, err
    maxiter = {**FAST["optimizer"], "maxiter": 4}
    more = _spec_file(tmp_path, {**FAST, "name": "renamed", "optimizer": maxiter}, "more.toml")
    assert main(["tune", str(more), "--out", str(out), "--resume", "-q"]) == 0
    assert json.loads((out / "result.json").read_text())["generations"] == 4
    assert main(["tune", str(more), "--out", str(out), "--resume", "-q"]) == 2  # nothing left
    assert "generations left" in capsys.readouterr().err


def test_a_second_tuning_of_the_same_folder_is_refused_while_the_first_runs(tmp_path, capsys):
    from test_atomic_output import Writer

    from quadafc.results_folder import verify

    out = tmp_path / "out"
    f = _spec_file(tmp_path)
    w = Writer(["tune", str(f), "--out", str(out), "-q"], tmp_path / "stderr.txt")
    w.run_to("swap")  # the first generation, about to be put in place, the lock held
    for flag in ([], ["--force"], ["--resume"]):
        assert main(["tune", str(f), "--out", str(out), *flag, "-q"]) == 2
        err = capsys.readouterr().err.strip()
        assert "\n" not in err and "another one holds" in err, (flag, err)
    code, _ = w.finish()
    assert code == 0 and verify(out) == [] and (out / "best.toml").is_file()
    assert _hidden(tmp_path) == []


@pytest.mark.parametrize("kill_at", [("swap", 2), ("swapped", 3), ("manifest", 4)])
def test_a_killed_tuning_leaves_a_complete_folder_that_resume_finishes(tmp_path, kill_at):
    """Killed at the 2nd generation's swap, after the last generation, or while writing
    the outputs: the folder verifies, and --resume finishes it; after the last generation it
    gives exactly the uninterrupted search's result (no generation is left to run)."""
    from test_atomic_output import Writer

    from quadafc.results_folder import verify

    f = _spec_file(tmp_path)
    whole = tmp_path / "whole"
    assert main(["tune", str(f), "--out", str(whole), "-q"]) == 0
    out = tmp_path / "out"
    w = Writer(["tune", str(f), "--out", str(out), "-q"], tmp_path / "stderr.txt")
    point, nth = kill_at
    for _ in range(nth):
        w.run_to(point)
    w.kill()
    assert verify(out) == [] and not (out / "result.json").exists()
    assert main(["tune", str(f), "--out", str(out), "--resume", "-q"]) == 0
    assert verify(out) == [] and _hidden(tmp_path) == []
    got = json.loads((out / "result.json").read_text())
    assert got["generations"] == 3 and (out / "convergence.png").is_file()
    if point != "swap":  # every generation had run: the same search
        want = json.loads((whole / "result.json").read_text())
        assert got["best"] == want["best"] and got["objective"] == want["objective"]


@pytest.mark.parametrize("damage", ["bytes", "no-history", "shape", "nan"])
def test_resume_refuses_a_damaged_population_in_one_line(tmp_path, capsys, damage):
    out = tmp_path / "out"
    f = _spec_file(tmp_path)
    assert main(["tune", str(f), "--out", str(out), "-q"]) == 0
    state = out / "population.npz"
    with np.load(state) as z:
        saved = {k: z[k] for k in z.files}
    if damage == "bytes":
        state.write_bytes(b"PK\x03\x04 not a zip")
    else:
        if damage == "no-history":
            del saved["history"]
        elif damage == "shape":
            saved["f"] = saved["f"][:1]
        else:
            saved["x"][0, 0] = np.nan
        with state.open("wb") as fh:
            np.savez(fh, **saved)
    (out / "result.json").unlink()  # as if killed before the outputs: --resume would finish
    capsys.readouterr()
    assert main(["tune", str(f), "--out", str(out), "--resume", "-q"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.startswith("quadafc: error: --resume: got "), err
    assert "population.npz" in err, err


def test_a_generation_larger_than_a_batch_should_be_is_refused():
    spec = TuneSpec.from_dict({**SPEC, "optimizer": {"popsize": 10**6, "maxiter": 1}})
    with pytest.raises(ConfigError, match=r"optimizer\.popsize.*runs per generation"):
        spec.check()
