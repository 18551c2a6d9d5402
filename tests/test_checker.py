"""The shared controller checker: every registered scheme and a user's controller pass it;
a broken controller is told why."""

from __future__ import annotations

import numpy as np
import pytest

from quadafc.control import SCHEMES
from quadafc.sim.checker import ControllerCheckError, check_controller


@pytest.mark.parametrize("scheme", list(SCHEMES))
def test_registered_schemes_pass(scheme):
    report = check_controller(scheme)
    assert report.ok, str(report)
    assert report.kind == "scheme" and "batch equals single runs" in report.passed


class LevelHover:
    """A user's scheme written against the documented interface (docs/architecture.md)."""

    def init(self, batch):
        return np.zeros((batch, 1))

    def step(self, state, obs):
        e = obs.reference[:, 2] - obs.state[:, 2]
        u = np.zeros((obs.state.shape[0], 4))
        u[:, 0] = 0.65 * (9.8 + 4.0 * e - 3.0 * obs.state[:, 8])
        u[:, 1] = -0.5 * obs.state[:, 3] - 0.3 * obs.state[:, 9]
        u[:, 2] = -0.5 * obs.state[:, 4] - 0.3 * obs.state[:, 10]
        return u, state + obs.dt


def test_user_controller_passes():
    report = check_controller(LevelHover(), make=LevelHover)
    assert report.ok and report.kind == "python", str(report)


def test_user_compiled_controller_passes(user_pd):
    report = check_controller(user_pd.CascadedPD(), make=user_pd.CascadedPD)
    assert report.ok and report.kind == "compiled", str(report)
    assert "compiled equals python engine" in report.passed


class Drifting(LevelHover):
    """Keeps hidden mutable state: a second run differs from the first."""

    calls = 0

    def step(self, state, obs):
        u, s = super().step(state, obs)
        Drifting.calls += 1
        return u + 1e-6 * Drifting.calls, s


class NoBatch(LevelHover):
    def init(self, batch):
        return np.zeros(3)


@pytest.mark.parametrize(
    "ctrl,needle",
    [(Drifting(), "determinism"), (NoBatch(), "init"), (object(), "interface")],
)
def test_broken_controllers_are_told_why(ctrl, needle):
    report = check_controller(ctrl)
    assert not report.ok and report.failed[0][0] == needle, str(report)
    assert needle in str(report)
    with pytest.raises(ControllerCheckError, match=needle):
        report.raise_for_failure()
