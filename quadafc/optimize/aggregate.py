"""How one candidate's values over an ensemble of cases become one number.

A robust design is judged over many conditions (seeds, disturbances, vehicles, sensor
settings). ``mean`` is the expected value; ``quantile(q)`` the value that a fraction q of the
cases stay below (numpy's default, linear interpolation between order statistics);
``cvar(alpha)`` the conditional value at risk: the mean of the worst ``1 - alpha`` fraction of
the cases, in the exact form of Rockafellar & Uryasev (2000),

    CVaR_alpha(v) = min_c  c + E[(v - c)+] / (1 - alpha),

which for n equally likely cases is the mean of the k = (1 - alpha) n largest values, the
last counted with the fraction of k beyond its integer part. ``cvar(0)`` is the mean and
``cvar`` tends to the maximum as alpha tends to 1. Lower is better for every value here
(errors, jerk, costs).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from quadafc.errors import ConfigError

__all__ = ["AGGREGATES", "Aggregate", "cvar", "t_interval"]

AGGREGATES = ("mean", "quantile(q)", "cvar(alpha)")
_FORM = re.compile(r"\s*(mean|quantile|cvar)\s*(?:\(\s*([^()]*?)\s*\))?\s*")


def cvar(values: np.ndarray, alpha: float, axis: int = -1) -> np.ndarray:
    """The conditional value at risk at level ``alpha`` (0 <= alpha < 1) along ``axis``: the
    mean of the worst (largest) ``1 - alpha`` fraction of the values (module docstring)."""
    v = np.sort(np.moveaxis(np.asarray(values, dtype=float), axis, -1), axis=-1)[..., ::-1]
    n = v.shape[-1]
    k = (1.0 - alpha) * n  # cases in the tail, possibly fractional
    whole = math.floor(k + 1e-12)
    weights = np.zeros(n)
    weights[:whole] = 1.0
    if whole < n:
        weights[whole] = k - whole
    return (v * weights).sum(axis=-1) / k


@dataclass(frozen=True)
class Aggregate:
    """``kind`` ("mean", "quantile" or "cvar") and its ``level`` (q or alpha; 0 for mean)."""

    kind: str = "mean"
    level: float = 0.0

    @classmethod
    def parse(cls, field: str, text: object) -> Aggregate:
        """``"mean"``, ``"quantile(0.9)"`` or ``"cvar(0.8)"``; anything else a ConfigError
        naming ``field``."""
        m = _FORM.fullmatch(text) if isinstance(text, str) else None
        if m is None:
            raise ConfigError(field, text, "one of " + ", ".join(AGGREGATES))
        kind, arg = m.group(1), m.group(2)
        if kind == "mean":
            if arg:
                raise ConfigError(field, text, '"mean" (it takes no level)')
            return cls("mean")
        try:
            level = float(arg) if arg else math.nan
        except ValueError:
            level = math.nan
        name = "q" if kind == "quantile" else "alpha"
        hi = 1.0 if kind == "quantile" else 1.0 - 1e-9
        if not (0.0 <= level <= hi) or (kind == "cvar" and level >= 1.0):
            bound = "0 <= q <= 1" if kind == "quantile" else "0 <= alpha < 1"
            raise ConfigError(field, text, f'"{kind}({name})" with {bound}, e.g. '
                              f'"{kind}(0.9)"')  # fmt: skip
        return cls(kind, level)

    def __str__(self) -> str:
        return self.kind if self.kind == "mean" else f"{self.kind}({self.level:g})"

    @property
    def robust(self) -> bool:
        """Whether it needs more than one case to mean anything."""
        return self.kind != "mean"

    def __call__(self, values: np.ndarray, axis: int = -1) -> np.ndarray:
        """The aggregate of ``values`` along ``axis`` (the cases)."""
        v = np.asarray(values, dtype=float)
        if self.kind == "mean":
            return v.mean(axis=axis)
        if self.kind == "quantile":
            return np.quantile(v, self.level, axis=axis)
        return cvar(v, self.level, axis=axis)


def t_interval(values: np.ndarray, confidence: float = 0.95) -> tuple[float, float, float]:
    """Mean, and the half-width and count of its Student-t ``confidence`` interval over the
    finite ``values`` (half-width NaN with fewer than two)."""
    from scipy import stats

    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    n = v.size
    if n == 0:
        return math.nan, math.nan, 0.0
    mean = float(v.mean())
    if n < 2:
        return mean, math.nan, float(n)
    half = float(stats.t.ppf(0.5 + confidence / 2, n - 1) * v.std(ddof=1) / math.sqrt(n))
    return mean, half, float(n)
