"""The paper fit (``quadafc study --fit-paper``, quadafc/study/paper_fit.py): the misfit
recomputed from the published values, a planted optimum recovered, the same seed giving the
same fit, every reported number recomputed from its runs, and the command's files."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from quadafc.errors import ConfigError
from quadafc.study.paper import StudyConfig
from quadafc.study.paper_fit import (
    TARGETS,
    FitConfig,
    _Evaluator,
    apply,
    misfit,
    run_fit,
    setting_numbers,
)

# Tables 5 and 6 and the improvements of section IV, as printed in the paper (Abdelmaksoud,
# Mailah & Abdallah, IEEE Access 8, 2020): x, y, z RMS body jerk [m/s^3].
PID_NONE = (1.12, 0.92, 17.37)
PID_SINE, ILAFC_SINE = (1.12, 0.92, 17.4), (0.46, 0.36, 14.45)
PID_PULSE, ILAFC_PULSE = (1.12, 0.92, 18.6), (0.41, 0.32, 14.3)
TEXT_SINE, TEXT_PULSE = (59, 60, 17), (63, 65, 18)


def _published() -> tuple[np.ndarray, np.ndarray]:
    """The 21 numbers in the module's documented order, and their weights: the PID row
    without disturbance (printed in both tables) 2, every other cell and improvement 1."""
    vals = [*PID_NONE, *PID_SINE, *ILAFC_SINE, *PID_PULSE, *ILAFC_PULSE]
    vals += [1 - p / 100 for p in (*TEXT_SINE, *TEXT_PULSE)]
    return np.array(vals), np.array([2.0] * 3 + [1.0] * 18)


def test_misfit_is_the_weighted_rms_log_ratio_to_the_published_numbers():
    paper, w = _published()
    np.testing.assert_array_equal([t.paper for t in TARGETS], paper)
    np.testing.assert_array_equal([t.weight for t in TARGETS], w)
    assert misfit(paper) == 0.0
    rng = np.random.default_rng(3)
    delta = rng.normal(0, 0.3, paper.size)
    ours = paper * np.exp(delta)
    assert misfit(ours) == pytest.approx(math.sqrt(np.sum(w * delta**2) / w.sum()), rel=1e-12)
    z = np.arange(paper.size) % 3 == 2  # every third number is z, cells and improvements alike
    assert misfit(ours, "z") == pytest.approx(
        math.sqrt(np.sum(w[z] * delta[z] ** 2) / w[z].sum()), rel=1e-12
    )
    imp = np.arange(paper.size) >= 15
    assert misfit(ours, "improvements") == pytest.approx(
        math.sqrt(np.mean(delta[imp] ** 2)), rel=1e-12
    )
    bad = ours.copy()
    bad[4] = np.nan  # a diverged run
    assert misfit(bad) == 10.0
    # an improvement is ILAFC's jerk over PID's under the same disturbance
    jerks = {"pid_none": np.array(PID_NONE), "pid_sine": np.array(PID_SINE),
             "ilafc_sine": np.array(ILAFC_SINE), "pid_pulse": np.array(PID_PULSE),
             "ilafc_pulse": np.array(ILAFC_PULSE)}  # fmt: skip
    got = setting_numbers(jerks)
    np.testing.assert_allclose(got[:15], paper[:15])
    np.testing.assert_allclose(got[15:18], np.array(ILAFC_SINE) / PID_SINE)
    # the tables' own improvements against the text's: only the pulse's z differs by more
    # than a point (23.1 % in Table 6, 18 % in the text)
    table_pct = 100 * (1 - got[15:])
    assert np.abs(table_pct - [*TEXT_SINE, *TEXT_PULSE]).round(1).tolist() == [
        0.1, 0.9, 0.0, 0.4, 0.2, 5.1]  # fmt: skip


def test_the_study_setting_file_round_trips_and_names_a_bad_key(tmp_path):
    from quadafc import _toml

    cfg = StudyConfig(
        reference="rate_limited_step", slew_rate=2.0, setpoint=(1.0, 0.8, 1.2),
        jerk_sample_time=0.02, jerk_decimation="mean", jerk_channels=("z", "phi"),
    )  # fmt: skip
    p = tmp_path / "s.toml"
    p.write_text(_toml.dumps({"study": cfg.to_dict()}))
    assert StudyConfig.from_toml(p) == cfg
    p.write_text("[study]\nslew = 2.0\n")
    with pytest.raises(ConfigError) as e:
        StudyConfig.from_toml(p)
    assert e.value.field == "study.slew"
    for key, bad in (("jerk_channels", "['w']"), ("setpoint", "[1, 2]"), ("amplitude", "0")):
        p.write_text(f"[study]\n{key} = {bad}\n")
        with pytest.raises(ConfigError) as e:
            StudyConfig.from_toml(p)
        assert e.value.field == f"study.{key}"
    assert StudyConfig().base() == StudyConfig.from_dict({}).base()


#: A short run keeps the planted searches cheap; the search does not depend on the length.
BASE = StudyConfig(duration=3.0, reference="prefiltered_step")
PLANTED = {"shaping_time": 0.25, "jerk_log_ms": 20}
DIMS = ("shaping_time", "jerk_log_ms")


def _planted_config(**kw) -> FitConfig:
    target = _Evaluator().numbers([apply(PLANTED, BASE)])[0][0]
    assert np.isfinite(target).all()
    opts = dict(base=BASE, dims=DIMS, popsize=6, generations=14, subsets=("z",),
                subset_generations=1, complexity=1, complexity_generations=1,
                profile_points=3, paper=tuple(target))  # fmt: skip
    return FitConfig(**(opts | kw))


@pytest.fixture(scope="module")
def planted():
    return run_fit(_planted_config())


def test_the_search_recovers_a_planted_optimum(planted):
    """A synthetic 'paper' made by quadafc at a known setting: the search finds it."""
    best = planted.candidates.loc[planted.best["all"]]
    assert best.misfit_all < 0.01
    assert best.shaping_time == pytest.approx(0.25, rel=0.05)
    assert best.jerk_log_ms == 20
    # each searched setting's profile has its minimum at the best fit (its value there
    # re-evaluated gives the best's misfit: the evaluation is deterministic)
    for name in DIMS:
        p = planted.profiles[planted.profiles.setting == name]
        assert p[p.is_best].misfit.iloc[0] == pytest.approx(best.misfit_all, abs=1e-15)
        assert p.misfit.min() == pytest.approx(best.misfit_all, abs=1e-15)
    # the complexity table's first row is the default, its last the whole fit
    assert planted.complexity.free_settings.tolist() == [0, 1, 2]
    assert planted.complexity.misfit.iloc[-1] == pytest.approx(best.misfit_all)


def test_the_same_seed_gives_the_same_fit(planted):
    cfg = _planted_config(generations=1, subsets=(), profile_points=2)
    a, b = run_fit(cfg), run_fit(cfg)
    pd.testing.assert_frame_equal(a.candidates, b.candidates)
    c = run_fit(_planted_config(generations=1, subsets=(), profile_points=2, seed=1))
    assert not np.array_equal(a.candidates.shaping_time, c.candidates.shaping_time)


def test_every_reported_number_is_recomputed_from_its_runs(planted, tmp_path):
    """The best setting's five runs simulated again through the public API, and the jerk
    differenced by hand from the acceleration logged every 20 ms."""
    from quadafc import simulate
    from quadafc.study.paper_fit_report import write_fit

    cfg = planted.setting
    base = cfg.base()
    runs = {"pid_none": ("pid", ()),
            "pid_sine": ("pid", cfg.disturbance("sine", cfg.jerk_channels)),
            "ilafc_sine": ("pid-ilafc", cfg.disturbance("sine", cfg.jerk_channels)),
            "pid_pulse": ("pid", cfg.disturbance("pulse", cfg.jerk_channels)),
            "ilafc_pulse": ("pid-ilafc", cfg.disturbance("pulse", cfg.jerk_channels))}  # fmt: skip
    r = simulate([base.replace(scheme=s, disturbances=d) for s, d in runs.values()])
    m = round(cfg.jerk_sample_time / 1e-3)
    jerks = {}
    for b, name in enumerate(runs):
        a = r.series(b)["accel"][::m, :3]
        j = np.vstack([np.zeros((1, 3)), np.diff(a, axis=0) / cfg.jerk_sample_time])
        jerks[name] = np.sqrt(np.mean(j**2, axis=0))
    want = [jerks["pid_none" if t.disturbance == "none" else
                  f"{'pid' if t.scheme == 'pid' else 'ilafc'}_{t.disturbance}"]["xyz".index(t.axis)]
            for t in TARGETS if t.kind == "cell"]  # fmt: skip
    got = planted.numbers()
    np.testing.assert_allclose(got.ours[:15], want, rtol=1e-12)
    np.testing.assert_allclose(got.ours[15:18],
                               jerks["ilafc_sine"] / jerks["pid_sine"], rtol=1e-12)  # fmt: skip
    out = write_fit(planted, tmp_path / "fit")
    csv = pd.read_csv(out / "numbers.csv")
    np.testing.assert_allclose(csv.ours, got.ours, rtol=1e-15)
    assert StudyConfig.from_toml(out / "setting.toml") == cfg
    md = (out / "report.md").read_text()
    assert f"{len(planted.candidates):,} settings were tried" in md
    assert "proves little" in md
    assert (out / "figures" / "fit_profiles.png").stat().st_size > 10_000


def test_the_quick_command_writes_its_folder_and_says_its_budget(tmp_path, capsys):
    from quadafc.cli import main

    out = tmp_path / "fit"
    assert main(["study", "--fit-paper", "--quick", "--out", str(out)]) == 0
    cap = capsys.readouterr()
    assert "budget: 20 settings" in cap.err
    assert "No setting in this space" in cap.out or "reproduces all" in cap.out
    for f in ("numbers.csv", "settings.csv", "subsets.csv", "profiles.csv", "complexity.csv",
              "candidates.csv", "setting.toml", "report.md", "report.html", "manifest.json",
              "figures/fit_numbers.png", "figures/fit_profiles.png"):  # fmt: skip
        assert (out / f).is_file(), f
    cand = pd.read_csv(out / "candidates.csv")
    assert set(cand.search) >= {"default", "all", "z", "xy", "improvements", "profile"}
    # the subsets table's misfits are the candidates' own
    sub = pd.read_csv(out / "subsets.csv")
    for _, r in sub.iterrows():
        row = cand.loc[r.candidate]
        assert r["misfit: all numbers"] == pytest.approx(row.misfit_all, rel=1e-12)
    # the setting file runs the paper's study (refused with the flags it sets itself)
    assert main(["study", "--setting", str(out / "setting.toml"), "--reference", "min_jerk",
                 "--out", str(tmp_path / "s"), "-q"]) == 2  # fmt: skip
    assert "--reference" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [
    ["--fit-paper", "--design"], ["--fit-paper", "--mat"], ["--fit-paper", "--seeds", "2"],
    ["--seed", "3"], ["--fit-paper", "--setting", "x.toml"],
])  # fmt: skip
def test_bad_fit_flags_are_one_line(tmp_path, capsys, argv) -> None:
    from quadafc.cli import main

    out = tmp_path / "out"
    assert main(["study", *argv, "--out", str(out), "-q"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "error" in err, err
    assert not out.exists()


def test_a_bad_seed_is_an_argparse_error(capsys) -> None:
    from quadafc.cli import main

    with pytest.raises(SystemExit) as e:
        main(["study", "--fit-paper", "--seed", "-1"])
    assert e.value.code == 2
    assert "--seed" in capsys.readouterr().err


def test_the_packaged_setting_is_the_documented_fit_and_fills_the_claims_column():
    """quadafc/study/paper-fit.toml (a full `quadafc study --fit-paper`'s setting.toml): its
    numbers give the misfit its header states, and the study's claims column "closest
    documented setting" quotes its jerk improvements."""
    import re

    from quadafc.study.paper import CLOSEST, PAPER_FIT_FILE, paper_fit_setting, run_study

    header = PAPER_FIT_FILE.read_text().splitlines()[0]
    stated = float(re.search(r"misfit (\d+\.\d+)", header).group(1))
    setting = paper_fit_setting()
    vals = _Evaluator().numbers([setting])[0][0]
    assert misfit(vals) == pytest.approx(stated, abs=5e-5)
    res = run_study(StudyConfig(duration=6.0), closest=setting)
    row = res.claims[res.claims.claim == "ILAFC improves RMS body jerk in z by at least 17 %"]
    quoted = [float(v) for v in re.findall(r"(-?\d+\.\d) %", row[CLOSEST].item())]
    assert quoted == pytest.approx([100 * (1 - vals[17]), 100 * (1 - vals[20])], abs=0.051)
    assert list(res.claims.columns).index(CLOSEST) == list(res.claims.columns).index("ours") + 1


def test_the_z_against_xy_front_is_the_nondominated_set():
    """front_table's staircase shortcut against the all-pairs test, on random misfits with
    ties and penalised rows."""
    from types import SimpleNamespace

    from quadafc.optimize.pareto import nondominated
    from quadafc.study.paper_fit_report import front_table

    rng = np.random.default_rng(5)
    z = rng.random(400) * 3
    f = np.round(np.c_[z, 3 - z + rng.random(400)], 1)  # a trade-off, with ties
    f[::37] = 10.0
    c = pd.DataFrame({"misfit_z": f[:, 0], "misfit_xy": f[:, 1], "misfit_all": f.sum(1)})
    got = front_table(SimpleNamespace(candidates=c))
    want = np.flatnonzero(nondominated(f, f.max(axis=1) < 10))
    pairs = {tuple(f[i]) for i in want}
    assert {tuple(f[i]) for i in got.candidate} == pairs and len(got) == len(pairs) > 3
