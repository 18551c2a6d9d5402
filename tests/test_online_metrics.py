"""Metrics accumulated in the compiled loop equal the offline metrics of the recorded run,
and do not depend on how often the run is recorded."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadafc import MetricsConfig, MinimumJerk, Pulse, Scenario, Step, paper_disturbance, simulate
from quadafc.control import SCHEMES
from quadafc.errors import ConfigError
from quadafc.sim.engine import simulate_metrics

# Every scheme under both disturbances; the pulse runs with a metrics window, one to the end
# of the run and one inside it.
CASES = [
    Scenario(scheme=s, disturbances=paper_disturbance(d),
             metrics=MetricsConfig(window=(5.0, math.inf) if d == "pulse" else None))
    for s in SCHEMES
    for d in ("sine", "pulse")
]  # fmt: skip
CASES += [
    Scenario(reference=MinimumJerk(x=0.5, y=-1.0, z=2.0, psi=0.1, duration=4.0),
             initial_state=(0.1, 0, 0.3, 0, 0, 0.05, 0, 0, 0, 0, 0, 0), duration=7.0),
    Scenario(metrics=MetricsConfig(settling_threshold=0.05, rise_limits=(0.05, 0.95),
                                   steady_state_window=0.3), control_dt=0.004,
             pid=Scenario().pid.__class__(filter_coefficient=20.0), duration=6.0),
    Scenario(disturbances=(Pulse(500.0, 1.0, 50.0, 0.2, ("phi",)),), duration=3.0),  # diverges
    Scenario(disturbances=(Step(2.0, 1.0, ("z",)),), duration=5.0,
             metrics=MetricsConfig(window=(1.2345, 3.5), steady_state_window=0.25)),
]  # fmt: skip


def _same(a: dict, b: dict, where) -> None:
    for axis, vals in a.items():
        for key, v in vals.items():
            w = b[axis][key]
            if v is None:
                assert w is None, (where, axis, key)
            else:
                assert w == pytest.approx(v, rel=1e-10, abs=1e-13), (where, axis, key)


def test_online_metrics_equal_offline():
    """Online (simulate_metrics, and simulate's own) against offline from the full-rate
    series (series_metrics), whole run and window, for every scheme."""
    online = [simulate_metrics([c])[0] for c in CASES]
    assert any(m["outcome"] == "diverged" for m in online)
    assert sum("window" in m for m in online) >= len(SCHEMES)
    for i, m_on in enumerate(online):
        r = simulate(CASES[i])
        m_off = r.series_metrics(0)
        if m_on["axes"] is not None:  # simulate's metrics are the loop's accumulators too
            assert r.metrics(0) == m_on
        assert m_on["outcome"] == m_off["outcome"]
        if m_off["axes"] is None:
            assert m_on["axes"] is None
            assert m_on["divergence"]["time"] == m_off["divergence"]["time"]
            continue
        _same(m_off["axes"], m_on["axes"], i)
        assert ("window" in m_on) == ("window" in m_off) == (CASES[i].metrics.window is not None)
        if "window" in m_off:
            assert m_on["window"]["start"] == m_off["window"]["start"]
            assert m_on["window"]["end"] == m_off["window"]["end"]
            _same(m_off["window"]["axes"], m_on["window"]["axes"], i)


RECORDING = [
    # default settings: the loop's accumulators
    Scenario(scheme="pid-ilafc", disturbances=paper_disturbance("sine"), duration=3.0,
             metrics=MetricsConfig(window=(1.0, math.inf))),
    # settings the accumulators do not cover: metrics from a full-rate recording
    Scenario(disturbances=paper_disturbance("pulse"), duration=3.0,
             metrics=MetricsConfig(jerk_method="savgol", final_value="last",
                                   window=(0.5, 2.0))),
]  # fmt: skip


@pytest.mark.parametrize("engine", ["compiled", "python"])
@pytest.mark.parametrize("case", range(len(RECORDING)))
def test_metrics_do_not_depend_on_save_every(case, engine):
    scn = RECORDING[case]
    runs = {n: simulate(scn, engine=engine, save_every=n) for n in (1, 7, 100)}
    ref = runs[1].metrics()
    assert ref["window"]["axes"]["z"]["rms_jerk"] > 0
    for n, r in runs.items():
        assert r.metrics() == ref, n  # identical, not merely close
        assert r.t.size == scn.n_steps // n + 1
        np.testing.assert_array_equal(r.state[0], runs[1].state[0, ::n])
    # the recorded series at 1/100 would have told another story
    thin = runs[100]
    with pytest.raises(ConfigError, match="save_every"):
        thin.series_metrics()


def test_unsupported_settings_are_refused():
    with pytest.raises(ConfigError, match="jerk_method"):
        simulate_metrics([Scenario(metrics=MetricsConfig(jerk_method="central"))])


def test_jerk_sample_time_needs_the_recorded_series():
    from quadafc.analysis.online import supports

    assert supports(Scenario())
    assert not supports(Scenario(metrics=MetricsConfig(jerk_sample_time=0.02)))


def test_metrics_opt_out_records_at_save_every_and_refuses_thinned_metrics():
    scn = Scenario(disturbances=paper_disturbance("sine"), duration=1.0)
    full = simulate(scn, metrics=False)
    assert full.run_metrics == [None]
    assert full.metrics() == simulate(scn).series_metrics()  # offline from the series
    thin = simulate(scn, save_every=10, metrics=False)
    np.testing.assert_array_equal(thin.state[0], full.state[0, ::10])
    with pytest.raises(ConfigError, match="save_every"):
        thin.metrics()
    with pytest.raises(ConfigError, match="metrics"):
        simulate(scn, metrics="no")
