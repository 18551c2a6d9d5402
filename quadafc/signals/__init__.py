"""Disturbance sources, reference signals and wind."""

from quadafc.signals.disturbances import Pulse, Sine, Step
from quadafc.signals.references import (
    Circle,
    Lemniscate,
    MinimumJerk,
    MinimumSnap,
    PrefilteredStep,
    RateLimitedStep,
    StepReference,
    Waypoints,
)
from quadafc.signals.wind import Gust, WindConfig

__all__ = [
    "Circle",
    "Gust",
    "Lemniscate",
    "MinimumJerk",
    "MinimumSnap",
    "PrefilteredStep",
    "Pulse",
    "RateLimitedStep",
    "Sine",
    "Step",
    "StepReference",
    "Waypoints",
    "WindConfig",
]
