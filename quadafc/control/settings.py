"""The settings the built-in blocks read: what a scheme's parameters are packed from.

:class:`ControlSettings` is the protocol: a vehicle, the cascade's PID configuration, the
AFC, learning, fuzzy-inertia and gain-schedule settings, and the control sample time. A
:class:`quadafc.Scenario` is one (the control layer does not import it: layers only import
downward). :class:`ControlConfig` is the control layer's own record of them, with the
paper's defaults, for a controller built without a scenario (:class:`CascadePID`).

Each block's packer takes only the settings it reads (``afc.pack(afc, vehicle)``,
``learning.pack(learning, nominal)``, ...); :class:`~quadafc.control.schemes.CascadeScheme`
hands them out.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

from quadafc.control.afc import AFCConfig
from quadafc.control.cascade import CascadePIDConfig
from quadafc.control.fuzzy_inertia import FuzzyInertiaConfig
from quadafc.control.learning import LearningConfig
from quadafc.control.selftuning import SelfTuningConfig
from quadafc.errors import ConfigError, require_number
from quadafc.model.params import VehicleParams

__all__ = ["ControlConfig", "ControlSettings"]


class ControlSettings(Protocol):
    """What the built-in blocks read (read-only attributes)."""

    @property
    def vehicle(self) -> VehicleParams: ...

    @property
    def pid(self) -> CascadePIDConfig: ...

    @property
    def afc(self) -> AFCConfig: ...

    @property
    def learning(self) -> LearningConfig: ...

    @property
    def fuzzy_inertia(self) -> FuzzyInertiaConfig: ...

    @property
    def self_tuning(self) -> SelfTuningConfig: ...

    @property
    def control_sample_time(self) -> float: ...


@dataclass(frozen=True)
class ControlConfig:
    """:class:`ControlSettings` without a scenario: the paper's defaults, each replaceable.

    Parameters
    ----------
    vehicle, pid, afc, learning, fuzzy_inertia, self_tuning
        As the :class:`~quadafc.Scenario` fields of those names.
    control_dt : float, s (> 0)
        The control sample time.
    """

    vehicle: VehicleParams = field(default_factory=VehicleParams)
    pid: CascadePIDConfig = field(default_factory=CascadePIDConfig)
    afc: AFCConfig = field(default_factory=AFCConfig)
    learning: LearningConfig = field(default_factory=LearningConfig)
    fuzzy_inertia: FuzzyInertiaConfig = field(default_factory=FuzzyInertiaConfig)
    self_tuning: SelfTuningConfig = field(default_factory=SelfTuningConfig)
    control_dt: float = 1e-3

    def __post_init__(self) -> None:
        kinds = (("vehicle", VehicleParams), ("pid", CascadePIDConfig), ("afc", AFCConfig),
                 ("learning", LearningConfig), ("fuzzy_inertia", FuzzyInertiaConfig),
                 ("self_tuning", SelfTuningConfig))  # fmt: skip
        for name, kind in kinds:
            value = getattr(self, name)
            if not isinstance(value, kind):
                raise ConfigError(name, value, f"a {kind.__name__}")
        cdt = require_number("control_dt", self.control_dt, positive=True)
        object.__setattr__(self, "control_dt", cdt)

    @property
    def control_sample_time(self) -> float:
        """The control sample time, s (the name :class:`~quadafc.Scenario` gives it)."""
        return self.control_dt
