"""quadafc study --design (quadafc/study/design.py): the quick study's folder, its numbers
recomputed from its runs, the verdict logic on a constructed case, and refusals."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from quadafc.cli import main
from quadafc.study.design import (
    AFC_CUTOFF,
    DesignConfig,
    DesignResult,
    filter_delay,
    pairs,
    spec_for,
    verdicts,
)


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    """The quick study, on the scalar kernels (the suite's other realistic-stage tests
    compile them too; the lane kernels would be two more compiles of 30-40 s, and they
    give the same numbers: tests/test_lane_kernel.py)."""
    out = tmp_path_factory.mktemp("design") / "out"
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("QUADAFC_KERNEL", "scalar")
        assert main(["study", "--design", "--quick", "--out", str(out), "-q"]) == 0
    return out


def test_the_quick_study_writes_its_folder(quick) -> None:
    from quadafc.results_folder import read_manifest, verify

    assert verify(quick) == [] and read_manifest(quick)["command"] == "study --design"
    for name in ("design.csv", "design_points.csv", "design_verdicts.csv", "design_untuned.csv",
                 "report.md", "report.html", "figures/design_typical-filtered.png"):  # fmt: skip
        assert (quick / name).is_file(), name
    for scheme in ("pid", "pid-afc"):
        d = quick / "tunings" / f"typical-filtered-{scheme}"
        for name in ("pareto.csv", "holdout.csv", "holdout_runs.csv", "best.toml",
                     "front.png", "result.json"):  # fmt: skip
            assert (d / name).is_file(), (scheme, name)
    md = (quick / "report.md").read_text()
    assert "## The answer" in md and "--quick: a smoke run" in md
    assert "quadafc study --design --quick" in md  # the command that made it


def test_the_knee_figures_are_recomputed_from_the_held_out_runs(quick) -> None:
    knees = pd.read_csv(quick / "design.csv")
    for _, k in knees.iterrows():
        runs = pd.read_csv(quick / "tunings" / f"{k.setting}-{k.scheme}" / "holdout_runs.csv")
        mine = runs[(runs["set"] == "holdout") & (runs["point"] == k.point)
                    & (runs["outcome"] == "completed")]  # fmt: skip
        assert len(mine) == 2  # the pulse and the sine under one held-out draw each
        for g in ("z.rms_error", "z.rms_jerk"):
            assert k[f"holdout_{g}_mean"] == pytest.approx(mine[g].mean(), rel=1e-12)
        front = pd.read_csv(quick / "tunings" / f"{k.setting}-{k.scheme}" / "pareto.csv")
        f = front[front["knee"]].iloc[0]
        assert k["train_z.rms_error"] == pytest.approx(f["z.rms_error"], rel=1e-12)


def test_the_verdicts_are_recomputed_from_the_held_out_runs(quick) -> None:
    """Each held-out case alone (pulse: case 0, sine: case 1) and both together ("all"):
    the means recomputed from holdout_runs.csv, the dominance count from them."""
    v = pd.read_csv(quick / "design_verdicts.csv")
    assert list(dict.fromkeys(v.held_out)) == ["pulse", "sine, new draws", "all"]

    def means(scheme: str, case: int | None) -> pd.DataFrame:
        runs = pd.read_csv(quick / "tunings" / f"typical-filtered-{scheme}" / "holdout_runs.csv")
        runs = runs[(runs["set"] == "holdout") & (runs["outcome"] == "completed")]
        if case is not None:
            runs = runs[runs["case"] == case]
        return runs.groupby("point")[["z.rms_error", "z.rms_jerk"]].mean()

    knee = int(pd.read_csv(quick / "design.csv").set_index("scheme").loc["pid", "point"])
    for _, r in v.iterrows():
        case = {"pulse": 0, "sine, new draws": 1, "all": None}[r.held_out]
        pid = means("pid", case).loc[knee]
        mine = means(r.scheme, case)
        assert r.pid_error == pytest.approx(pid["z.rms_error"], rel=1e-12)
        dom = (mine["z.rms_error"] < pid["z.rms_error"]) & (mine["z.rms_jerk"] < pid["z.rms_jerk"])
        assert r.dominating == int(dom.sum())
    md = (quick / "report.md").read_text()
    r = v.iloc[0]
    assert f"{r.error_ratio:.3g}x PID's z error" in md


def _result(points: list[dict]) -> DesignResult:
    rows = []
    for p in points:
        rows.append({"setting": "s", "holdout_diverged": 0, "parameters": "x",
                     "holdout_z.rms_error_ci95": 0.0, "holdout_z.rms_jerk_ci95": 0.0,
                     **p})  # fmt: skip
    return DesignResult(DesignConfig(), {}, pd.DataFrame(), pd.DataFrame(rows))


def test_the_verdict_logic_on_a_constructed_case() -> None:
    e, j = "holdout_z.rms_error_mean", "holdout_z.rms_jerk_mean"
    res = _result([
        {"scheme": "pid", "knee": True, e: 1.0, j: 10.0},
        {"scheme": "pid", "knee": False, e: 0.5, j: 20.0},
        {"scheme": "pid-afc", "knee": False, e: 0.5, j: 8.0},   # dominates the knee: 2x, 1.25x
        {"scheme": "pid-afc", "knee": True, e: 0.2, j: 9.5},    # dominates: 5x, 1.05x
        {"scheme": "pid-afc", "knee": False, e: 0.1, j: 30.0},  # does not
        {"scheme": "adrc", "knee": True, e: 2.0, j: 1.0},
    ])  # fmt: skip
    v = verdicts(res).set_index("scheme")
    assert (v.held_out == "all").all()
    afc = v.loc["pid-afc"]
    assert afc.dominating == 2 and afc.points == 3
    assert afc.error_ratio == 0.5 and afc.jerk_ratio == 0.8  # min(2, 1.25) > min(5, 1.05)
    assert afc.beyond_interval  # zero-width intervals
    assert afc.covers_pid == 1.0 and afc.covered_by_pid == 0.0  # both PID points dominated
    assert v.loc["adrc"].dominating == 0 and v.loc["adrc"].covers_pid == 0.0


def test_the_filter_delay_is_the_butterworth_group_delay() -> None:
    from scipy import signal

    for order in (1, 2):
        b, a = signal.butter(order, 2 * math.pi * 20.0, analog=True)
        w = np.array([1e-3])
        _, h = signal.freqs(b, a, worN=np.r_[w, w * 1.001])
        phase = np.unwrap(np.angle(h))
        delay = -(phase[1] - phase[0]) / (w[0] * 0.001)
        assert filter_delay(20.0, order) == pytest.approx(delay, rel=1e-4)


def test_every_tuning_of_the_full_study_is_a_valid_spec() -> None:
    """The full study's specs build every scenario they can make (TuneSpec.check), and
    each range holds the untuned (paper's) value."""
    from quadafc.study.design import paper_values

    cfg = DesignConfig(samples=2, holdout_samples=1)
    todo = pairs(cfg)
    assert len(todo) == 20
    for setting, scheme in todo:
        spec = spec_for(cfg, setting, scheme)
        spec.check()
        lo, hi = spec.bounds()
        x = paper_values(spec)
        assert ((lo <= x) & (x <= hi)).all(), (setting, scheme)
        has_cut = AFC_CUTOFF[0] in [p for p, _, _ in spec.parameters]
        assert has_cut == (scheme in ("pid-afc", "pid-ilafc", "pid-flafc") and setting != "ideal")


@pytest.mark.parametrize("argv", [
    ["--design", "--realism"], ["--design", "--mat"], ["--design", "--reference", "min_jerk"],
])  # fmt: skip
def test_bad_design_flags_are_one_line(tmp_path, capsys, argv) -> None:
    out = tmp_path / "out"
    assert main(["study", *argv, "--out", str(out), "-q"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.startswith("quadafc: error: --"), err
    assert not out.exists()


def test_result_json_of_a_tuning_names_its_held_out_knee(quick) -> None:
    got = json.loads((quick / "tunings" / "typical-filtered-pid" / "result.json").read_text())
    assert got["method"] == "nsga2" and got["aggregate"] == "cvar(0.5)"
    assert got["holdout"]["knee"] is True
