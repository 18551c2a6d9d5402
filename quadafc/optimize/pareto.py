"""Pareto fronts of evaluated candidates, and the knee point a designer would pick first.

Every objective is minimised. A candidate dominates another when it is no worse in every
objective and better in at least one. The knee point is the front member closest (Euclidean)
to the ideal point after each objective is scaled to [0, 1] over the front: the balanced
compromise, independent of the objectives' units. Other knee definitions exist (the largest
distance from the line through the extremes; the largest marginal-utility loss); this one is
defined for any number of objectives and for a front of two points.
"""

from __future__ import annotations

import numpy as np

__all__ = ["knee_index", "nondominated"]


def nondominated(f: np.ndarray, feasible: np.ndarray | None = None) -> np.ndarray:
    """The mask of the rows of ``f`` (n, k) that no other row dominates, among the
    ``feasible`` rows only (an infeasible row is never in the front). Duplicated rows are
    all kept."""
    f = np.asarray(f, dtype=float)
    n = f.shape[0]
    ok = np.ones(n, bool) if feasible is None else np.asarray(feasible, bool).copy()
    ok &= np.isfinite(f).all(axis=1)
    idx = np.flatnonzero(ok)
    out = np.zeros(n, bool)
    if idx.size == 0:
        return out
    g = f[idx]
    # dom[i, j]: row j dominates row i
    le = (g[None, :, :] <= g[:, None, :]).all(axis=2)
    lt = (g[None, :, :] < g[:, None, :]).any(axis=2)
    dominated = (le & lt).any(axis=1)
    out[idx[~dominated]] = True
    return out


def knee_index(f: np.ndarray) -> int:
    """The row of the front ``f`` (n, k) nearest the ideal point with each objective scaled
    to [0, 1] over ``f`` (module docstring); ties go to the first row."""
    f = np.asarray(f, dtype=float)
    lo, hi = f.min(axis=0), f.max(axis=0)
    span = np.where(hi > lo, hi - lo, 1.0)
    d = np.sqrt((((f - lo) / span) ** 2).sum(axis=1))
    return int(np.argmin(d))
