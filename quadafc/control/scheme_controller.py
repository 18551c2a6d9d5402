"""Built-in schemes stepped from Python: :class:`SchemeController` and :class:`CascadePID`."""

from __future__ import annotations

from typing import Any

import numpy as np

from quadafc._layout import LOOPS
from quadafc.control.cascade import CascadePIDConfig
from quadafc.control.protocol import CompiledAdapter
from quadafc.control.registry import make_controller
from quadafc.control.schemes import CascadeScheme
from quadafc.control.settings import ControlConfig
from quadafc.errors import require_number
from quadafc.model.params import VehicleParams

__all__ = ["CascadePID", "SchemeController"]


class SchemeController(CompiledAdapter):
    """A scenario's scheme as a batched explicit-state :class:`~quadafc.control.Controller`.

    The compiled engine runs the same step inside its loop; this class exposes it step by
    step, for tests, for the Python engine and as a model of the interface.
    """

    def __init__(self, scenario: Any) -> None:
        super().__init__(make_controller(scenario.scheme, scenario.controller), scenario)

    def components(self, state: np.ndarray) -> dict[str, np.ndarray]:
        """Integrator outputs I and derivative-filter states per loop and, for AFC schemes,
        the estimated inertia per channel, shape (B,) each."""
        ctrl = self.controller
        out = {}
        if isinstance(ctrl, CascadeScheme):
            x_in = ctrl.layout.x.get("afc")
            for i, name in enumerate(LOOPS):
                out[f"{name}.I"] = state[:, 2 * i]
                out[f"{name}.filter"] = state[:, 2 * i + 1]
                if x_in is not None:
                    out[f"{name}.IN"] = state[:, x_in + i]
        return out

    def __repr__(self) -> str:
        return f"SchemeController({self.scenario.scheme!r}, control_dt={self.control_dt:g})"


class CascadePID(CompiledAdapter):
    """The cascaded PID of ``config`` on ``vehicle`` at ``control_dt`` (scheme ``pid``)."""

    def __init__(
        self,
        config: CascadePIDConfig | None = None,
        vehicle: VehicleParams | None = None,
        control_dt: float = 1e-3,
    ) -> None:
        cdt = require_number("control_dt", control_dt, positive=True)
        self.config = config or CascadePIDConfig()
        settings = ControlConfig(vehicle=vehicle or VehicleParams(), pid=self.config,
                                 control_dt=cdt)  # fmt: skip
        self.config.pack_loops(cdt)  # the derivative filter must be stable at this rate
        super().__init__(CascadeScheme(name="pid"), settings)

    def __repr__(self) -> str:
        return f"CascadePID({self.config!r}, control_dt={self.control_dt:g})"
