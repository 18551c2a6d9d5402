"""Disturbance sources and reference signals."""

from quadafc.signals.disturbances import Pulse, Sine, Step
from quadafc.signals.references import MinimumJerk, StepReference, Waypoints

__all__ = ["MinimumJerk", "Pulse", "Sine", "Step", "StepReference", "Waypoints"]
