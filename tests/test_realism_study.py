"""The realism study (quadafc study --realism): files, table structure, the paper's level
against a plain simulation, and seeds."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from quadafc import MetricsConfig, Scenario, paper_disturbance, simulate
from quadafc.cli import main
from quadafc.control import SCHEMES
from quadafc.results_folder import write_manifest
from quadafc.study.realism import RealismConfig, build, factors, stochastic

QUICK = RealismConfig.quick_config()


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("realism") / "out"
    assert main(["study", "--realism", "--quick", "--quiet", "--out", str(out)]) == 0
    return out


def test_cli_writes_the_files(quick):
    for name in ("realism.csv", "realism_runs.csv", "report.md", "report.html", "manifest.json"):
        assert (quick / name).stat().st_size > 0, name
    figs = sorted(p.name for p in (quick / "figures").glob("*.png"))
    assert figs == sorted(f"realism_{f.name}.png" for f in factors(quick=True))
    md = (quick / "report.md").read_text()
    assert "`quadafc study --realism --quick --quiet --out " in md  # names its command
    html = (quick / "report.html").read_text()
    assert html.count("data:image/png;base64,") == len(figs)
    assert json.loads((quick / "manifest.json").read_text())["command"] == "study --realism"


def test_table_has_every_factor_level_and_scheme(quick):
    t = pd.read_csv(quick / "realism.csv")
    facs = factors(quick=True)
    assert list(dict.fromkeys(t.factor)) == [f.name for f in facs]
    for f in facs:
        sub = t[t.factor == f.name]
        assert list(dict.fromkeys(sub.level)) == [lv.label for lv in f.levels]
        for _, lv in sub.groupby("level_index"):
            assert sorted(lv.scheme) == sorted(SCHEMES)
    assert len(t) == sum(len(f.levels) for f in facs) * len(SCHEMES)
    assert t.paper_level.sum() == len(facs) * len(SCHEMES)
    assert set(t.diverged) <= {"yes", "no"} and (t.seeds == 1).all()  # quick: one seed
    pid = t[t.scheme == "pid"]
    assert (pid.z_ratio_mean == 1.0).all()


def test_paper_level_is_the_plain_scenario(quick):
    """Every factor's first level is the paper's setting: its z RMS error is that of a plain
    simulate() of the unmodified scenario, built here without the study's code."""
    t = pd.read_csv(quick / "realism.csv")
    d = QUICK.duration
    plain = [
        Scenario(scheme=s, duration=d, disturbances=paper_disturbance("sine"),
                 metrics=MetricsConfig(window=(QUICK.transient, d)))
        for s in SCHEMES
    ]  # fmt: skip
    r = simulate(plain)
    for b, s in enumerate(SCHEMES):
        z = r.metrics(b)["window"]["axes"]["z"]["rms_error"]
        first = t[(t.scheme == s) & (t.level_index == 0)]
        assert len(first) == len(factors(quick=True))
        assert (first.z_rms_mean == z).all(), (s, first.z_rms_mean.tolist(), z)


def test_same_seed_same_numbers_other_seed_others(quick):
    runs = pd.read_csv(quick / "realism_runs.csv")
    f = next(f for f in factors(quick=True) if f.name == "accel_noise")
    level = f.levels[-1]
    row = runs[(runs.factor == f.name) & (runs.level == level.label) & (runs.scheme == "pid-afc")]
    assert len(row) == 1 and int(row.seed.iloc[0]) == 1
    scn = build(QUICK.base("pid-afc"), level.spec, seed=1)
    assert stochastic(scn)
    alone = simulate([scn, scn.replace(seed=2)])
    z = [alone.metrics(b)["window"]["axes"]["z"]["rms_error"] for b in (0, 1)]
    assert row.z_rms.iloc[0] == z[0]  # alone = in the study's batch, to the bit
    assert z[1] != z[0]


def test_flags_that_do_not_combine(tmp_path, capsys):
    assert main(["study", "--quick", "--out", str(tmp_path / "a")]) == 2
    assert "--quick" in capsys.readouterr().err
    assert main(["study", "--realism", "--sensitivity", "--out", str(tmp_path / "b")]) == 2
    assert "--sensitivity" in capsys.readouterr().err


def test_a_paper_study_folder_is_not_replaced(tmp_path, capsys):
    out = tmp_path / "results"
    out.mkdir()
    (out / "report.md").write_text("paper study")
    write_manifest(out, "study", ["study"])
    assert main(["study", "--realism", "--quick", "--out", str(out)]) == 2
    assert "quadafc study --realism" in capsys.readouterr().err
    assert (out / "report.md").read_text() == "paper study"


def test_the_mechanisms_quote_numbers_of_the_study_not_constants(quick):
    """The report's explanations compute their numbers from the factors' levels and the
    study's scenario (the latency that ends AFC's help, the AFC-and-lag loop's poles, the
    tightest rotor limits' headroom): recomputed here from the same inputs."""
    import math

    md = (quick / "report.md").read_text()
    facs = {f.name: f for f in factors(quick=True)}
    base = QUICK.base("pid")
    ts = base.control_sample_time
    checked = 0
    if "imu_latency" in facs:
        lat = max(lv.value for lv in facs["imu_latency"].levels[1:] if math.isfinite(lv.value))
        tau = lat / 1e3 + ts
        assert f"with {lat:g} ms of IMU latency" in md
        assert f"1 / (6 x {tau:.3g} s) = {1 / (6 * tau):.2g} Hz" in md
        checked += 1
    if "motor_lag_command" in facs:
        for lv in facs["motor_lag_command"].levels[1:]:
            if lv.value > 0:
                r = math.exp(-ts / (lv.value / 1e3)) ** 0.5  # the poles of z^2 - 2az + a
                assert f"at {lv.value:g} ms radius {r:.4f}" in md, lv.label
        checked += 1
    if "rotor_limits" in facs:
        tw = min(lv.value for lv in facs["rotor_limits"].levels[1:])
        assert f"TW {tw:g} leaves {(tw - 1) * base.vehicle.hover_thrust:.3g} N of headroom" in md
        checked += 1
    assert checked  # the quick study has at least one of them


def test_the_estimator_factor_runs_what_its_labels_say():
    """The estimator factor (left out of --quick: twelve more loops to compile) builds the
    typical setting with the aiding, the estimator and the alpha' source its labels name."""
    from quadafc.study.realism import factors as all_factors

    assert "estimator" not in [f.name for f in factors(quick=True)]
    f = next(f for f in all_factors() if f.name == "estimator")
    assert f.levels[0].paper and len(f.levels) == 10
    base = QUICK.base("pid-afc")
    models = set()
    for lv in f.levels[1:]:
        scn = build(base, lv.spec, seed=1)
        s, e = scn.sensors, scn.estimator
        assert stochastic(scn), lv.label
        # the typical setting underneath: MEMS IMU, 30 ms motors, moderate turbulence
        assert s.accelerometer.noise_density > 0 and scn.actuators.tau == 0.03
        assert scn.wind.enabled
        gnss = lv.label.startswith("GNSS")
        assert s.pose.rate_hz == (10.0 if gnss else 100.0), lv.label
        assert (s.barometer is not None) == gnss, lv.label
        want = (
            "ekf"
            if "EKF" in lv.label
            else "complementary"
            if "complementary" in lv.label
            else "none"
        )
        assert e.model == want, lv.label
        models.add(e.model)
        assert (s.afc_accel == "estimator") == ("alpha'" in lv.label), lv.label
        if gnss:  # no attitude from a GNSS receiver
            assert (not e.use_attitude) if e.model == "ekf" else e.pose_weight == 0.0
    assert models == {"none", "complementary", "ekf"}


def test_the_estimator_factors_note_gives_every_levels_numbers():
    """The report's note on the estimator factor (not in --quick) from a table of made-up
    numbers: each level's PID and PID-AFC z error and jerk, 'diverged' where they are NaN."""
    from quadafc.study.realism import RealismResult
    from quadafc.study.realism import factors as all_factors
    from quadafc.study.realism_report import _estimator_note

    f = next(f for f in all_factors() if f.name == "estimator")
    rows = []
    for i, lv in enumerate(f.levels):
        for k, scheme in enumerate(("pid", "pid-afc")):
            z = float("nan") if i == 6 else 0.001 * (10 * i + k + 1)
            rows.append({"factor": "estimator", "level_index": i, "level": lv.label,
                         "scheme": scheme, "z_rms_mean": z, "z_jerk_mean": 100.0 + i})  # fmt: skip
    res = RealismResult(QUICK, all_factors(), pd.DataFrame(), pd.DataFrame(rows), {}, 0, 0)
    note = _estimator_note(res)
    assert f"{f.levels[1].label}: PID 11 mm, 101 m/s³, PID-AFC 12 mm, 101 m/s³" in note
    assert f"{f.levels[6].label}: PID diverged, PID-AFC diverged" in note
    assert all(lv.label in note for lv in f.levels[1:])
