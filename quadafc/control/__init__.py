"""Controllers: the interfaces, the blocks, the paper's cascade and the scheme registry."""

from quadafc.control.afc import AFCConfig
from quadafc.control.base import Controller, Observation
from quadafc.control.cascade import TABLE4_GAINS, CascadePIDConfig
from quadafc.control.fuzzy import MamdaniSystem
from quadafc.control.fuzzy_inertia import FuzzyInertiaConfig
from quadafc.control.layout import Block, Layout
from quadafc.control.learning import LearningConfig
from quadafc.control.pid import PIDGains
from quadafc.control.protocol import CompiledAdapter, CompiledController, NumbaController
from quadafc.control.registry import (
    SCHEMES,
    describe_schemes,
    get_scheme,
    make_controller,
    register_scheme,
    scheme_names,
    unregister_scheme,
)
from quadafc.control.scheme_controller import CascadePID, SchemeController
from quadafc.control.schemes import CascadeScheme
from quadafc.control.selftuning import SelfTuningConfig

__all__ = [
    "SCHEMES",
    "TABLE4_GAINS",
    "AFCConfig",
    "Block",
    "CascadePID",
    "CascadePIDConfig",
    "CascadeScheme",
    "CompiledAdapter",
    "CompiledController",
    "Controller",
    "FuzzyInertiaConfig",
    "Layout",
    "LearningConfig",
    "MamdaniSystem",
    "NumbaController",
    "Observation",
    "PIDGains",
    "SchemeController",
    "SelfTuningConfig",
    "describe_schemes",
    "get_scheme",
    "make_controller",
    "register_scheme",
    "scheme_names",
    "unregister_scheme",
]
