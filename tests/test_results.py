"""The results API: batch access, the long metrics table, the metrics window and the
settling rule."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadafc import MetricsConfig, Scenario, paper_disturbance, simulate
from quadafc.analysis.metrics import WINDOW_METRICS, axis_metrics, metric_unit, step_info
from quadafc.errors import ConfigError

SHORT = dict(duration=1.0)


@pytest.fixture(scope="module")
def batch():
    scns = [
        Scenario(name="calm", **SHORT),
        Scenario(name="sine", scheme="pid-afc", disturbances=paper_disturbance("sine"),
                 metrics=MetricsConfig(window=(0.5, math.inf)), **SHORT),
        Scenario(name="kick", disturbances=paper_disturbance("pulse"), **SHORT),
    ]  # fmt: skip
    return simulate(scns, save_every=10)


def test_len_and_index(batch):
    assert len(batch) == 3
    one = batch[1]
    assert len(one) == 1 and one.scenarios[0].name == "sine"
    assert np.shares_memory(one.state, batch.state)
    np.testing.assert_array_equal(one.state[0], batch.state[1])
    assert one.metrics() == batch.metrics(1)
    assert batch[-1].scenarios[0].name == "kick"
    with pytest.raises(IndexError):
        batch[3]
    with pytest.raises(TypeError):
        batch["sine"]


def test_batch_methods_never_guess_the_run(batch):
    for method in ("metrics", "series", "jerk"):
        with pytest.raises(ConfigError, match="b"):
            getattr(batch, method)()
    df = batch.to_dataframe()
    assert list(df.columns[:3]) == ["run", "scenario", "t"]
    assert df.groupby("scenario").size().to_dict() == {"calm": 101, "kick": 101, "sine": 101}
    one = batch.to_dataframe(2)
    np.testing.assert_array_equal(df[df.run == 2]["z"].to_numpy(), one["z"].to_numpy())
    assert "scenario" not in batch[0].to_dataframe().columns  # one run: the stable columns


def test_metrics_frame(batch):
    f = batch.metrics_frame()
    assert len(f) == 3 * 4
    assert list(f.columns[:7]) == ["run", "scenario", "scheme", "outcome", "divergence_time",
                                   "clipped_rotor_samples", "axis"]  # fmt: skip
    assert set(f.scheme) == {"pid", "pid-afc"}
    row = f[(f.scenario == "sine") & (f.axis == "z")].iloc[0]
    m = batch.metrics(1)
    assert row.rms_error == m["axes"]["z"]["rms_error"]
    assert row.rms_error_window == m["window"]["axes"]["z"]["rms_error"]
    assert (row.window_start, row.window_end) == (0.5, 1.0)
    assert f[f.scenario == "calm"]["rms_error_window"].isna().all()  # no window there
    for name in WINDOW_METRICS:
        assert metric_unit(f"z.{name}_window") == metric_unit(name)


def test_window_is_validated_and_round_trips(tmp_path):
    for bad in ((2.0, 1.0), (-1.0, 2.0), (1.0,), "5", (1.0, math.nan)):
        with pytest.raises(ConfigError, match=r"metrics\.window"):
            MetricsConfig(window=bad)
    with pytest.raises(ConfigError, match=r"metrics\.window"):
        Scenario(duration=2.0, metrics=MetricsConfig(window=(3.0, math.inf)))
    p = tmp_path / "w.toml"
    p.write_text("duration = 2.0\n[metrics]\nwindow = [0.5, inf]\n")
    scn = Scenario.from_toml(p)
    assert scn.metrics.window == (0.5, math.inf)
    assert Scenario.from_dict(scn.to_dict()) == scn


def test_window_metrics_closed_form():
    t = np.linspace(0, 10, 10001)
    y = 1 - np.exp(-t)
    r = np.ones_like(t)
    cfg = MetricsConfig(window=(2.0, 6.0))
    m = axis_metrics(t, y, r, None, 0.0, cfg)
    from quadafc.analysis.metrics import window_metrics

    w = window_metrics(t, y, r, None, cfg)
    assert w["iae"] == pytest.approx(np.exp(-2) - np.exp(-6), rel=1e-6)
    assert w["ise"] == pytest.approx((np.exp(-4) - np.exp(-12)) / 2, rel=1e-6)
    assert w["rms_error"] < m["rms_error"]
    assert window_metrics(t, y, r, None, MetricsConfig()) is None


def test_settling_only_in_the_last_tenth_is_not_settling():
    t = np.linspace(0, 10, 1001)
    # Out of the band (5 % off) until t = 9.5 s, then exactly at the final value.
    late = np.where(t < 9.5, 1.05, 1.0)
    assert math.isnan(axis_metrics(t, late, np.ones_like(t), None, 0.0)["settling_time"])
    assert math.isnan(step_info(t, late, 1.0, settled_tail=0.1)["settling_time"])
    assert step_info(t, late, 1.0)["settling_time"] == pytest.approx(9.5)  # stepinfo's rule
    # Still outside at the very end: never settled.
    ends_out = np.where(t < 9.99, 1.0, 1.05)
    assert math.isnan(axis_metrics(t, ends_out, np.ones_like(t), None, 0.0)["settling_time"])
    # Settled before the last tenth: reported.
    early = np.where(t < 8.5, 1.05, 1.0)
    assert axis_metrics(t, early, np.ones_like(t), None, 0.0)["settling_time"] == 8.5
    # The boundary: inside from the first sample of the steady-state window on.
    edge = np.where(t < 9.0 - 1e-9, 1.05, 1.0)
    assert axis_metrics(t, edge, np.ones_like(t), None, 0.0)["settling_time"] == 9.0
