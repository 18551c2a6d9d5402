"""Simulation engines and results."""

from quadafc.sim.engine import simulate
from quadafc.sim.result import COLUMNS, Divergence, Outcome, SimulationResult

__all__ = ["COLUMNS", "Divergence", "Outcome", "SimulationResult", "simulate"]
