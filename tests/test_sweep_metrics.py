"""Sweep tables carry whole-run and metrics-window figures; summaries count never-settled
runs and their ECDFs stop below 1 instead of dropping them."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from quadafc import MetricsConfig, Scenario, simulate
from quadafc.analysis.metrics import WINDOW_METRICS
from quadafc.sweeps import SweepSpec, run_sweep
from quadafc.sweeps.report import summarize, sweep_figures
from quadafc.sweeps.runner import table_columns


def _spec(base: dict, schemes=("pid",)) -> SweepSpec:
    return SweepSpec.from_dict({
        "samples": 2, "seed": 3, "chunk_size": 2, "schemes": list(schemes), "base": base,
        "parameters": {"vehicle.mass": {"dist": "uniform", "low": 0.6, "high": 0.7}},
    })  # fmt: skip


@pytest.mark.parametrize("jerk", ["backward", "central"])  # online, and recorded then computed
def test_sweep_records_whole_run_and_window_figures(jerk):
    base = {"duration": 1.5, "metrics": {"window": [0.5, math.inf], "jerk_method": jerk}}
    spec = _spec(base)
    cols = table_columns(spec)
    for a in ("x", "y", "z", "psi"):
        for k in WINDOW_METRICS:
            assert f"{a}.{k}_window" in cols
    df = run_sweep(spec)
    assert list(df.columns) == cols
    # Each row equals simulate() of the same scenario, window included.
    for i in range(spec.samples):
        m = simulate(spec.sample(i).scenarios[0]).metrics()
        row = df.iloc[i]
        assert row["z.rms_error"] == pytest.approx(m["axes"]["z"]["rms_error"], rel=1e-10)
        for k in WINDOW_METRICS:
            assert row[f"z.{k}_window"] == pytest.approx(
                m["window"]["axes"]["z"][k], rel=1e-10), k  # fmt: skip
    assert (df["z.rms_error_window"] < df["z.rms_error"]).all()  # the step is left out


def test_default_window_is_after_the_transient_when_the_run_is_longer():
    short = run_sweep(_spec({"duration": 1.0}))
    assert short["z.rms_error_window"].isna().all()  # no room for 5 s of transient
    long = run_sweep(_spec({"duration": 5.5}))
    m = simulate(Scenario(duration=5.5, vehicle=_spec({"duration": 5.5}).sample(0)
                          .scenarios[0].vehicle,
                          metrics=MetricsConfig(window=(5.0, math.inf)))).metrics()  # fmt: skip
    assert long["z.rms_error_window"].iloc[0] == pytest.approx(
        m["window"]["axes"]["z"]["rms_error"], rel=1e-10)  # fmt: skip


def _table(settling: list[float | None]) -> pd.DataFrame:
    n = len(settling)
    return pd.DataFrame({
        "sample": range(n), "scheme": ["pid"] * n, "outcome": ["completed"] * n,
        "z.settling_time": [np.nan if v is None else v for v in settling],
    })  # fmt: skip


def test_summary_counts_never_settled_runs():
    s = summarize(_table([1.0, 2.0, None, 3.0, None]))
    row = s[s.metric == "z.settling_time"].iloc[0]
    assert (row.n, row.n_undefined) == (3, 2)
    assert row["median"] == 2.0


def test_ecdf_plateaus_below_one_for_never_settled_runs():
    figs = sweep_figures(_table([1.0, 2.0, None, 3.0]), ["z.settling_time"])
    ax = figs["ecdf_z.settling_time"].axes[0]
    (line,) = [ln for ln in ax.get_lines() if ln.get_label().startswith("PID")]
    y = line.get_ydata()
    assert y.max() == pytest.approx(0.75)  # 3 of 4 settled: the curve stops at 3/4
    assert "1 never settled" in line.get_label()
