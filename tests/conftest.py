"""Shared fixtures and helper controllers for the tests."""

from __future__ import annotations

import numpy as np
import pytest

from quadafc.control.base import Observation


class ConstantInput:
    """A user-written controller (the documented interface): constant U1..U4."""

    def __init__(self, u: tuple[float, float, float, float]) -> None:
        self.u = np.asarray(u, dtype=float)

    def init(self, batch: int) -> np.ndarray:
        return np.zeros((batch, 0))

    def step(self, state: np.ndarray, obs: Observation) -> tuple[np.ndarray, np.ndarray]:
        return np.broadcast_to(self.u, (obs.state.shape[0], 4)).copy(), state


@pytest.fixture
def constant_input():
    return ConstantInput
