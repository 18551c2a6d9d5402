"""quadafc: quadrotor simulation under disturbance with PID and Active Force Control.

Reproduces and extends Abdelmaksoud, Mailah & Abdallah, "Robust Intelligent Self-Tuning
Active Force Control of a Quadrotor With Improved Body Jerk Performance", IEEE Access 8
(2020) 150037-150050.
"""

from quadafc import _cache

_previous_cache_dir = _cache.enter()  # before any kernel is defined (see quadafc/_cache.py)

from quadafc.analysis.metrics import MetricsConfig
from quadafc.control import (
    AFCConfig,
    CascadePID,
    CascadePIDConfig,
    Controller,
    FuzzyInertiaConfig,
    LearningConfig,
    MamdaniSystem,
    Observation,
    PIDGains,
    SchemeController,
    SelfTuningConfig,
)
from quadafc.errors import ConfigError, SimulationDiverged
from quadafc.model import VehicleParams
from quadafc.scenario import DivergenceCriteria, Scenario, paper_disturbance
from quadafc.signals import MinimumJerk, Pulse, Sine, Step, StepReference, Waypoints
from quadafc.sim import COLUMNS, Outcome, SimulationResult, simulate
from quadafc.sweeps import SweepSpec, load_spec, read_sweep, sweep

_cache.leave(_previous_cache_dir)

__version__ = "0.1.0"

__all__ = [
    "COLUMNS",
    "AFCConfig",
    "CascadePID",
    "CascadePIDConfig",
    "ConfigError",
    "Controller",
    "DivergenceCriteria",
    "FuzzyInertiaConfig",
    "LearningConfig",
    "MamdaniSystem",
    "MetricsConfig",
    "MinimumJerk",
    "Observation",
    "Outcome",
    "PIDGains",
    "Pulse",
    "Scenario",
    "SchemeController",
    "SelfTuningConfig",
    "SimulationDiverged",
    "SimulationResult",
    "Sine",
    "Step",
    "StepReference",
    "SweepSpec",
    "VehicleParams",
    "Waypoints",
    "load_spec",
    "paper_disturbance",
    "read_sweep",
    "simulate",
    "sweep",
]
