"""Metrics accumulated in the compiled loop equal the offline metrics of the recorded run."""

from __future__ import annotations

import pytest

from quadafc import MetricsConfig, MinimumJerk, Pulse, Scenario, Step, paper_disturbance, simulate
from quadafc.control import SCHEMES
from quadafc.errors import ConfigError
from quadafc.sim.engine import simulate_metrics

CASES = [
    Scenario(scheme=s, disturbances=paper_disturbance(d))
    for s in SCHEMES
    for d in ("sine", "pulse")
]
CASES += [
    Scenario(reference=MinimumJerk(x=0.5, y=-1.0, z=2.0, psi=0.1, duration=4.0),
             initial_state=(0.1, 0, 0.3, 0, 0, 0.05, 0, 0, 0, 0, 0, 0), duration=7.0),
    Scenario(metrics=MetricsConfig(settling_threshold=0.05, rise_limits=(0.05, 0.95),
                                   steady_state_window=0.3), control_dt=0.004,
             pid=Scenario().pid.__class__(filter_coefficient=20.0), duration=6.0),
    Scenario(disturbances=(Pulse(500.0, 1.0, 50.0, 0.2, ("phi",)),), duration=3.0),  # diverges
    Scenario(disturbances=(Step(2.0, 1.0, ("z",)),), duration=5.0),
]  # fmt: skip


def test_online_metrics_equal_offline():
    online = [simulate_metrics([c])[0] for c in CASES]
    assert any(m["outcome"] == "diverged" for m in online)
    for i, m_on in enumerate(online):
        m_off = simulate(CASES[i]).metrics(0)
        assert m_on["outcome"] == m_off["outcome"]
        if m_off["axes"] is None:
            assert m_on["axes"] is None
            assert m_on["divergence"]["time"] == m_off["divergence"]["time"]
            continue
        for axis, vals in m_off["axes"].items():
            for key, v in vals.items():
                w = m_on["axes"][axis][key]
                if v is None:
                    assert w is None, (i, axis, key)
                else:
                    assert w == pytest.approx(v, rel=1e-10, abs=1e-13), (i, axis, key)


def test_unsupported_settings_are_refused():
    with pytest.raises(ConfigError, match="jerk_method"):
        simulate_metrics([Scenario(metrics=MetricsConfig(jerk_method="central"))])


def test_jerk_sample_time_needs_the_recorded_series():
    from quadafc.analysis.online import supports

    assert supports(Scenario())
    assert not supports(Scenario(metrics=MetricsConfig(jerk_sample_time=0.02)))
