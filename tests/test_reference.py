"""The compiled engine against the plain-Python transcription of the equations."""

from __future__ import annotations

import numpy as np
import pytest

from quadafc import CascadePIDConfig, Pulse, Scenario, Sine, simulate
from quadafc.sim.reference import simulate_reference


@pytest.mark.parametrize(
    "scn",
    [
        Scenario(disturbances=(Sine(1.0, 1.0, "Hz", 0.2, 0.1, ("z", "phi", "theta")),)),
        Scenario(
            disturbances=(Pulse(1.0, 0.5, 30.0, 0.1, ("x", "psi")),),
            pid=CascadePIDConfig(derivative="measurement", filter_coefficient=60.0),
            control_dt=0.002,
        ),
    ],
    ids=["sine", "pulse-dmeas"],
)
def test_engine_equals_plain_python_transcription(scn):
    ref = simulate_reference(scn, duration=1.5)
    eng = simulate(scn.replace(duration=1.5)).state[0]
    np.testing.assert_allclose(eng, ref, rtol=1e-9, atol=1e-11)
