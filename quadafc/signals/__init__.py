"""Disturbance sources and reference signals."""

from quadafc.signals.disturbances import Pulse, Sine, Step
from quadafc.signals.references import MinimumJerk, PrefilteredStep, StepReference, Waypoints

__all__ = ["MinimumJerk", "PrefilteredStep", "Pulse", "Sine", "Step", "StepReference", "Waypoints"]
