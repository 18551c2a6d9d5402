"""quadafc: quadrotor simulation under disturbance with PID and Active Force Control.

Reproduces and extends Abdelmaksoud, Mailah & Abdallah, "Robust Intelligent Self-Tuning
Active Force Control of a Quadrotor With Improved Body Jerk Performance", IEEE Access 8
(2020) 150037-150050.

Importing quadafc loads neither Numba nor pandas: kernels compile (or load from the disk
cache) on the first simulation, and the sweep tools load on first use.
"""

from importlib import metadata as _metadata
from typing import Any

from quadafc import records
from quadafc.analysis.metrics import MetricsConfig
from quadafc.control import (
    AFCConfig,
    CascadePID,
    CascadePIDConfig,
    CascadeScheme,
    CompiledController,
    Controller,
    FuzzyInertiaConfig,
    LearningConfig,
    MamdaniSystem,
    NumbaController,
    Observation,
    PIDGains,
    SchemeController,
    SelfTuningConfig,
    register_scheme,
    scheme_names,
)
from quadafc.errors import ConfigError, QuadafcWarning, ReferenceClippedWarning, SimulationDiverged
from quadafc.model import ActuatorConfig, ImuAxis, PoseSensor, SensorConfig, VehicleParams
from quadafc.scenario import DivergenceCriteria, Scenario, paper_disturbance
from quadafc.signals import (
    Circle,
    Gust,
    Lemniscate,
    MinimumJerk,
    MinimumSnap,
    PrefilteredStep,
    Pulse,
    RateLimitedStep,
    Sine,
    Step,
    StepReference,
    Waypoints,
    WindConfig,
)
from quadafc.sim import COLUMNS, Outcome, Simulation, SimulationResult, simulate

try:
    __version__ = _metadata.version("quadafc")
except _metadata.PackageNotFoundError:  # a source tree that was never installed
    __version__ = "0+unknown"

_LAZY = {"SweepSpec", "load_spec", "read_sweep", "sweep"}
_LAZY_LINEAR = {"linearize", "loop_analysis"}  # python-control only when called


def __getattr__(name: str) -> Any:
    if name in _LAZY:  # the sweep tools pull in pandas, pyarrow and Dask: load on first use
        from quadafc import sweeps

        return getattr(sweeps, name)
    if name in _LAZY_LINEAR:
        from quadafc import linear

        return getattr(linear, name)
    raise AttributeError(f"module 'quadafc' has no attribute {name!r}")


__all__ = [
    "COLUMNS",
    "AFCConfig",
    "ActuatorConfig",
    "CascadePID",
    "CascadePIDConfig",
    "CascadeScheme",
    "Circle",
    "CompiledController",
    "ConfigError",
    "Controller",
    "DivergenceCriteria",
    "FuzzyInertiaConfig",
    "Gust",
    "ImuAxis",
    "LearningConfig",
    "Lemniscate",
    "MamdaniSystem",
    "MetricsConfig",
    "MinimumJerk",
    "MinimumSnap",
    "NumbaController",
    "Observation",
    "Outcome",
    "PIDGains",
    "PoseSensor",
    "PrefilteredStep",
    "Pulse",
    "QuadafcWarning",
    "RateLimitedStep",
    "ReferenceClippedWarning",
    "Scenario",
    "SchemeController",
    "SelfTuningConfig",
    "SensorConfig",
    "Simulation",
    "SimulationDiverged",
    "SimulationResult",
    "Sine",
    "Step",
    "StepReference",
    "SweepSpec",
    "VehicleParams",
    "Waypoints",
    "WindConfig",
    "linearize",
    "load_spec",
    "loop_analysis",
    "paper_disturbance",
    "read_sweep",
    "records",
    "register_scheme",
    "scheme_names",
    "simulate",
    "sweep",
]
