"""The study: table structure, and every reported number recomputed from the time series it
names."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from quadafc.analysis import jerk, rms
from quadafc.analysis.metrics import axis_metrics
from quadafc.control import SCHEMES
from quadafc.study import StudyConfig, run_study
from quadafc.study.paper import CASES, PAPER_TABLE5
from quadafc.study.report import _report_md, write_study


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
    assert len(res.claims) == 10 and set(res.claims.verdict) <= {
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


# The verdict rules as docs/paper-notes.md states them, written out here on their own so that a
# slip in quadafc/study/paper.py shows as a disagreement.
Z_CLAIM = "ILAFC improves RMS body jerk in z by at least 17 %"
XY_CLAIM = "ILAFC improves RMS body jerk in x and y by about 60 %"
LATE = " (after 5 s: ours, not the paper's measure)"


def _grade(values, full, half):
    if all(v >= full for v in values):
        return "reproduced"
    return "partly" if all(v >= half for v in values) else "not reproduced"


def _grade_cases(ok):
    return "reproduced" if all(ok) else ("partly" if 2 * sum(ok) >= len(ok) else "not reproduced")


@pytest.fixture(scope="module")
def csvs(study):
    _, out = study
    claims = pd.read_csv(out / "claims.csv").set_index("claim")
    ch = pd.read_csv(out / "characteristics.csv")
    return claims, ch, pd.read_csv(out / "table5.csv"), pd.read_csv(out / "table6.csv")


def _err(ch, run, axis, col):
    return ch[(ch.run == run) & (ch.axis == axis)][col].item()


def test_afc_and_ranking_verdicts_recomputed_from_the_csvs(csvs):
    claims, ch, _, _ = csvs
    late = "rms_error_after_5s"
    ratios = [
        _err(ch, f"{s}_{d}", "z", late) / _err(ch, f"pid_{d}", "z", late)
        for s in ("pid-afc", "pid-ilafc", "pid-flafc", "st-fpid-afc")
        for d in ("sine", "pulse")
    ]
    # ratio <= 0.5 is a reduction of at least 50 %; partly: at least half of that, 25 %
    expected = _grade([-r for r in ratios], -0.5, -0.75)
    assert claims.loc["AFC-based schemes reject disturbances that PID cannot"].verdict == expected
    schemes = sorted(set(ch.scheme))
    assert len(schemes) == 6
    ranks = []
    for d in ("sine", "pulse"):
        total = {s: sum(_err(ch, f"{s}_{d}", a, late) for a in "xyz") for s in schemes}
        ranks.append(sorted(total, key=total.get).index("st-fpid-afc") + 1)
    row = claims.loc["ST-FPID-AFC is among the best schemes"]
    assert row.ours == f"sine: {ranks[0]}, pulse: {ranks[1]}"
    assert row.verdict == _grade([-r for r in ranks], -2, -3)


def test_ilafc_vs_flafc_judged_per_axis_from_the_csvs(csvs):
    claims, ch, _, _ = csvs
    cases = [(d, col) for d in ("sine", "pulse") for col in ("rms_error", "rms_error_after_5s")]

    def wins(axes):
        return [
            sum(_err(ch, f"pid-ilafc_{d}", a, col) for a in axes)
            < sum(_err(ch, f"pid-flafc_{d}", a, col) for a in axes)
            for d, col in cases
        ]

    for a in "xyz":
        row = claims.loc[f"ILAFC performs better than FLAFC: {a}"]
        assert row.verdict == _grade_cases(wins(a)), a
    total = claims.loc["ILAFC performs better than FLAFC: x + y + z"]
    assert total.verdict == _grade_cases(wins("xyz"))
    deciding = [a for a in "xyz" if wins(a) == wins("xyz")]
    assert f"decided by {' and '.join(deciding)}" in total.ours
    # today's numbers: z after the transient goes to FLAFC, so the sum rests on x and y
    assert deciding == ["x", "y"] and claims.loc["ILAFC performs better than FLAFC: z"].verdict == (
        "partly"
    )


def test_jerk_verdicts_on_the_papers_measure_recomputed_from_the_tables(csvs):
    claims, _, t5, t6 = csvs

    def improvement(t, axis, col):
        base = t[(t.case == CASES[1]) & (t.motion == axis)][col].item()
        ilafc = t[(t.case == CASES[2]) & (t.motion == axis)][col].item()
        return 100 * (base - ilafc) / base

    for col, suffix, judged in (
        ("rms_jerk", "", "the paper's (Tables 5, 6)"),
        ("rms_jerk_after_5s", LATE, "ours, not the paper's"),
    ):
        z = [improvement(t, "z", col) for t in (t5, t6)]
        row = claims.loc[Z_CLAIM + suffix]
        assert row.judged_on == judged
        assert row.verdict == _grade(z, 17, 8.5), (col, z)
        assert row.ours == f"sine: {z[0]:.1f} %, pulse: {z[1]:.1f} %"
        xy = [improvement(t, a, col) for t in (t5, t6) for a in "xy"]
        assert claims.loc[XY_CLAIM + suffix].verdict == _grade(xy, 50, 30), (col, xy)
    # the paper's whole-run measure: ILAFC's 1.5 %, 1.6 % are far from 17 % (and from 8.5 %)
    assert claims.loc[Z_CLAIM].verdict == "not reproduced"


def test_verdict_thresholds_at_their_edges():
    from quadafc.study.paper import _at_least, _holds

    assert _at_least([17.0, 30.0], 17.0) == "reproduced"
    assert _at_least([8.5, 30.0], 17.0) == "partly"
    assert _at_least([8.49, 30.0], 17.0) == "not reproduced"
    assert _at_least([30.0, float("nan")], 17.0) == "not reproduced"
    assert _at_least([49.9, 60.0], 50.0, 60.0) == "partly"
    assert _at_least([29.9, 60.0], 50.0, 60.0) == "not reproduced"
    assert _holds([True] * 4) == "reproduced"
    assert _holds([True, True, False, False]) == "partly"
    assert _holds([True, False, False, False]) == "not reproduced"


def test_readme_headline_quotes_the_studys_verdicts(study):
    res, _ = study
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    section = readme.split("## The headline", 1)[1].split("\n\n![", 1)[0]
    quoted = {}
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 2 and cells[0] not in ("claim", "---"):
            quoted[cells[0]] = cells[1]
    verdicts = dict(zip(res.claims.claim, res.claims.verdict, strict=True))
    assert set(quoted) == set(verdicts)
    for claim, text in quoted.items():
        assert re.match(rf"{verdicts[claim]}\b", text), (claim, text, verdicts[claim])


@pytest.mark.parametrize(
    ("reference", "n", "kick"), [("min_jerk", 50.0, False), ("step", 200.0, True)]
)
def test_report_prose_follows_the_settings_used(reference, n, kick):
    res = run_study(StudyConfig(reference=reference, filter_coefficient=n, duration=6.0))
    md = _report_md(res, [], None)
    assert f"N = {n:g}" in md and "N = 100" not in md
    assert ("minimum-jerk quintic" in md) == (reference == "min_jerk")
    assert ("derivative kick" in md) == kick
    t5 = res.tables["table5"]
    z = t5[(t5.case == CASES[0]) & (t5.motion == "z")].rms_jerk.item()
    assert "e" not in f"{z:.4g}" and f"The z RMS jerk is {z:.4g} m/s³" in md


def test_closest_jerk_explanation_gives_the_documented_numbers():
    """The sensitivity variant docs/paper-notes.md quotes ("Body jerk"): a 0.4 s prefilter
    and a 20 ms log bring PID's z RMS jerk without disturbance to 17.75 m/s³ (the paper's
    Table 5: 17.37), x and y to 2.28 and 2.31 (the paper: 1.12, 0.92)."""
    from quadafc import simulate
    from quadafc.signals.references import PrefilteredStep
    from quadafc.study.paper import SENSITIVITY, _jerk_rms

    change = next(v for k, v in SENSITIVITY.items() if k.startswith("closest explanation"))
    cfg = StudyConfig(**change)
    scn = cfg.base()
    assert scn.reference == PrefilteredStep(tau=0.4) and scn.metrics.jerk_sample_time == 0.02
    r = simulate(scn)
    np.testing.assert_allclose(_jerk_rms(r, 0, cfg), [2.276, 2.313, 17.750], atol=5e-4)
    # The run's own metrics and the report's time series use the same logged jerk.
    assert r.metrics(0)["axes"]["z"]["rms_jerk"] == pytest.approx(_jerk_rms(r, 0, cfg)[2])
    assert rms(r.jerk(0)[::20, 2]) == pytest.approx(_jerk_rms(r, 0, cfg)[2])


def test_csv_digits_rounds_the_time_series_only(study, tmp_path):
    """quadafc study --csv-digits N: each time-series float has at most N significant
    digits and is the float nearest to its N-digit rounding; the tables are unchanged."""
    res, out = study
    rounded = tmp_path / "r"
    write_study(res, rounded, csv_digits=5)
    name = res.names[0]
    exact = pd.read_csv(out / "timeseries" / f"{name}.csv")
    short = pd.read_csv(rounded / "timeseries" / f"{name}.csv")
    assert list(short.columns) == list(exact.columns)
    want = np.array([[float(f"{v:.5g}") for v in row] for row in exact.to_numpy()[:200]])
    np.testing.assert_array_equal(short.to_numpy()[:200], want)
    size = (rounded / "timeseries" / f"{name}.csv").stat().st_size
    assert size < 0.7 * (out / "timeseries" / f"{name}.csv").stat().st_size
    assert (rounded / "table5.csv").read_bytes() == (out / "table5.csv").read_bytes()
