"""Controllers: the interface, the PID loop and the paper's cascade."""

from quadafc.control.afc import AFCConfig
from quadafc.control.base import Controller, Observation
from quadafc.control.cascade import TABLE4_GAINS, CascadePID, CascadePIDConfig, SchemeController
from quadafc.control.fuzzy import MamdaniSystem
from quadafc.control.fuzzy_inertia import FuzzyInertiaConfig
from quadafc.control.learning import LearningConfig
from quadafc.control.pid import PIDGains
from quadafc.control.registry import SCHEMES, describe_schemes
from quadafc.control.selftuning import SelfTuningConfig

__all__ = [
    "SCHEMES",
    "TABLE4_GAINS",
    "AFCConfig",
    "CascadePID",
    "CascadePIDConfig",
    "Controller",
    "FuzzyInertiaConfig",
    "LearningConfig",
    "MamdaniSystem",
    "Observation",
    "PIDGains",
    "SchemeController",
    "SelfTuningConfig",
    "describe_schemes",
]
