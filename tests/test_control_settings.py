"""The settings the built-in blocks pack from (:mod:`quadafc.control.settings`).

A scenario and a :class:`ControlConfig` holding the same settings give every built-in
scheme the same parameters and initial state: the blocks read only what the protocol
names. :class:`CascadePID`, built without a scenario, equals the scenario's ``pid`` scheme.
"""

from __future__ import annotations

import numpy as np
import pytest

from quadafc import Scenario
from quadafc.control import SCHEMES, CascadePID, SchemeController
from quadafc.control.afc import AFCConfig
from quadafc.control.base import Observation
from quadafc.control.cascade import CascadePIDConfig
from quadafc.control.fuzzy_inertia import FuzzyInertiaConfig
from quadafc.control.learning import LearningConfig
from quadafc.control.selftuning import SelfTuningConfig
from quadafc.control.settings import ControlConfig
from quadafc.errors import ConfigError
from quadafc.model.params import VehicleParams

# settings away from every default, so a block that read a default instead would differ
VEHICLE = VehicleParams(mass=2.3, ixx=0.011)
SETTINGS = {
    "vehicle": VEHICLE,
    "afc": AFCConfig(channels=("z", "phi"), gravity="accelerometer"),
    "learning": LearningConfig(bounds=(0.3, 2.5)),
    "fuzzy_inertia": FuzzyInertiaConfig(inertia_range=(0.4, 1.7)),
    "self_tuning": SelfTuningConfig(kp_range=(0.6, 1.4), integral="table4"),
}


@pytest.mark.parametrize("scheme", sorted(SCHEMES))
def test_a_scenario_and_a_control_config_pack_the_same(scheme):
    scn = Scenario(scheme=scheme, control_dt=2e-3, **SETTINGS)
    cfg = ControlConfig(pid=scn.pid, control_dt=2e-3, **SETTINGS)
    ctrl = SCHEMES[scheme]
    np.testing.assert_array_equal(ctrl.params(cfg), ctrl.params(scn))
    np.testing.assert_array_equal(ctrl.init_state(cfg), ctrl.init_state(scn))
    default = ctrl.params(Scenario(scheme=scheme, control_dt=2e-3))
    assert not np.array_equal(default, ctrl.params(scn))  # the settings were read


def test_cascade_pid_is_the_scenarios_pid_scheme():
    config = CascadePIDConfig(feedforward=True)
    ours = CascadePID(config, VEHICLE, control_dt=2e-3)
    ref = SchemeController(Scenario(scheme="pid", pid=config, vehicle=VEHICLE, control_dt=2e-3))
    np.testing.assert_array_equal(ours.params(3), ref.params(3))
    rng = np.random.default_rng(0)
    obs = Observation(t=0.0, state=rng.normal(0, 0.1, (3, 12)),
                      reference=rng.normal(0, 1, (3, 4)), accel=np.zeros((3, 6)),
                      u_prev=np.zeros((3, 4)), dt=2e-3)  # fmt: skip
    u1, x1 = ours.step(ours.init(3), obs)
    u2, x2 = ref.step(ref.init(3), obs)
    np.testing.assert_array_equal(u1, u2)
    np.testing.assert_array_equal(x1, x2)


def test_control_config_refuses_what_it_cannot_use():
    with pytest.raises(ConfigError, match=r"afc.*a AFCConfig"):
        ControlConfig(afc={"channels": ["z"]})
    with pytest.raises(ConfigError, match="control_dt"):
        ControlConfig(control_dt=0.0)
    with pytest.raises(ConfigError, match="control_dt"):
        CascadePID(control_dt=-1e-3)
