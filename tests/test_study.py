"""The study: table structure, and every reported number recomputed from the time series it
names."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from quadafc.analysis import jerk, rms
from quadafc.analysis.metrics import axis_metrics
from quadafc.control import SCHEMES
from quadafc.study import run_study
from quadafc.study.paper import CASES, PAPER_TABLE5
from quadafc.study.report import write_study


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("study")
    res = run_study()
    write_study(res, out)
    return res, out


def test_files_and_structure(study):
    res, out = study
    for name in ("characteristics.csv", "table5.csv", "table6.csv", "claims.csv", "report.md",
                 "report.html"):  # fmt: skip
        assert (out / name).stat().st_size > 0, name
    figs = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert figs == sorted(
        ["fig11_disturbances.png", "fig12_responses_sine.png", "fig13_responses_pulse.png",
         "fig14_characteristics_sine.png", "fig15_characteristics_pulse.png",
         "fig16_jerk_sine.png", "fig17_jerk_pulse.png", "ilafc_inertia.png"]
    )  # fmt: skip
    ch = pd.read_csv(out / "characteristics.csv")
    assert set(ch.scheme) == set(SCHEMES) and set(ch.disturbance) == {"none", "sine", "pulse"}
    # every scheme under both disturbances, plus undisturbed PID; four axes each
    assert set(ch.axis) == {"x", "y", "z", "psi"} and len(ch) == (6 * 2 + 1) * 4
    for key in ("table5", "table6"):
        t = pd.read_csv(out / f"{key}.csv")
        assert list(t.case.unique()) == list(CASES) and len(t) == 9
    t5 = pd.read_csv(out / "table5.csv")
    assert t5[t5.case == CASES[0]].paper_rms_jerk.tolist() == list(PAPER_TABLE5[CASES[0]])
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") == len(figs)
    assert len(res.claims) == 5 and set(res.claims.verdict) <= {
        "reproduced",
        "partly",
        "not reproduced",
    }


def test_jerk_tables_recomputed_from_their_time_series(study):
    _, out = study
    for key in ("table5", "table6"):
        t = pd.read_csv(out / f"{key}.csv")
        for _, row in t.iterrows():
            ts = pd.read_csv(out / row.timeseries)
            h = ts.t.iloc[1] - ts.t.iloc[0]
            j = jerk(ts[f"{row.motion}_ddot"].to_numpy(), h, "backward")
            assert row.rms_jerk == pytest.approx(rms(j), rel=1e-9)
            # ...and the CSV's own jerk column is that same jerk.
            assert rms(ts[f"jerk_{row.motion}"].to_numpy()) == pytest.approx(row.rms_jerk, rel=1e-9)
            late = ts.t >= 5.0
            assert row.rms_jerk_after_5s == pytest.approx(rms(j[late.to_numpy()]), rel=1e-9)
        base = t[t.case == CASES[1]].set_index("motion").rms_jerk
        il = t[t.case == CASES[2]].set_index("motion")
        for axis in "xyz":
            expected = 100 * (base[axis] - il.rms_jerk[axis]) / base[axis]
            assert il.improvement_pct[axis] == pytest.approx(expected, rel=1e-9)


def test_characteristics_recomputed_from_their_time_series(study):
    _, out = study
    ch = pd.read_csv(out / "characteristics.csv")
    for run in ("pid_sine", "pid-ilafc_pulse", "st-fpid-afc_sine"):
        ts = pd.read_csv(out / "timeseries" / f"{run}.csv")
        for axis in ("x", "z"):
            row = ch[(ch.run == run) & (ch.axis == axis)].iloc[0]
            acc = ts[f"{axis}_ddot"].to_numpy()
            m = axis_metrics(ts.t.to_numpy(), ts[axis].to_numpy(), ts[f"{axis}_ref"].to_numpy(),
                             acc, 0.0)  # fmt: skip
            for col in ("peak_time", "steady_state_error", "overshoot", "rms_error", "rms_jerk"):
                assert row[col] == pytest.approx(m[col], rel=1e-9), (run, axis, col)
            if np.isnan(m["settling_time"]):
                assert np.isnan(row.settling_time)
            else:
                assert row.settling_time == pytest.approx(m["settling_time"], rel=1e-12)
            late = ts.t >= 5.0
            e = (ts[f"{axis}_ref"] - ts[axis])[late].to_numpy()
            assert row.rms_error_after_5s == pytest.approx(rms(e), rel=1e-9)


def test_claim_verdicts_follow_their_numbers(study):
    res, _ = study
    ch = res.characteristics
    pid = ch[(ch.run == "pid_sine") & (ch.axis == "z")].rms_error_after_5s.iloc[0]
    afc = ch[(ch.run == "pid-afc_sine") & (ch.axis == "z")].rms_error_after_5s.iloc[0]
    claim = res.claims.iloc[0]
    assert f"pid-afc sine: {afc / pid:.3f}" in claim.ours
    t5 = res.tables["table5"]
    z_imp = t5[(t5.case == CASES[2]) & (t5.motion == "z")].improvement_pct.iloc[0]
    jerk_claim = res.claims.iloc[3]
    assert f"sine: {z_imp:.1f} %" in jerk_claim.ours
    assert (jerk_claim.verdict == "reproduced") == (
        z_imp >= 17
        and res.tables["table6"]
        .query("case == @CASES[2] and motion == 'z'")
        .improvement_pct.iloc[0]
        >= 17
    )
