"""Controllers: the interface, the PID loop and the paper's cascade."""

from quadafc.control.base import Controller, Observation
from quadafc.control.cascade import TABLE4_GAINS, CascadePID, CascadePIDConfig
from quadafc.control.pid import PIDGains
from quadafc.control.registry import SCHEMES, describe_schemes

__all__ = [
    "SCHEMES",
    "TABLE4_GAINS",
    "CascadePID",
    "CascadePIDConfig",
    "Controller",
    "Observation",
    "PIDGains",
    "describe_schemes",
]
