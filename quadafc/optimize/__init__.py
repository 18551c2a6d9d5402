"""Search on the batch engine: aggregates over ensembles, the search methods behind one
driver (every generation one batch), Pareto fronts and knee points. Nothing here runs a
simulation: a :class:`Problem` is given its batch evaluation (``quadafc tune`` builds it)."""

from quadafc.optimize.aggregate import AGGREGATES, Aggregate, cvar, t_interval
from quadafc.optimize.pareto import knee_index, nondominated
from quadafc.optimize.search import METHODS, MULTI, Batch, Problem, ReplayMismatch, run

__all__ = ["AGGREGATES", "METHODS", "MULTI", "Aggregate", "Batch", "Problem", "ReplayMismatch",
           "cvar", "knee_index", "nondominated", "run", "t_interval"]  # fmt: skip
