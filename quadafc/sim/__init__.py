"""Simulation engines and results."""

from quadafc.sim.engine import simulate, simulate_metrics
from quadafc.sim.loop import Simulation
from quadafc.sim.result import COLUMNS, Divergence, Outcome, SimulationResult

__all__ = [
    "COLUMNS",
    "Divergence",
    "Outcome",
    "Simulation",
    "SimulationResult",
    "simulate",
    "simulate_metrics",
]
