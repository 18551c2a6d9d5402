"""Iterative learning of the estimated inertia (PID-ILAFC), paper section III.C, eq. (32),
after Arimoto, Kawamura & Miyazaki (1984).

On line, every control sample: IN <- IN + IN_nom (phi e + psi de/dt), frozen while |e| is
inside ``band`` (the paper's stopping criterion: learning halts when the error is near zero
and resumes when it leaves the band), clipped to ``bounds`` x IN_nom. The rates are relative
to the nominal inertia so one set of numbers means the same on every channel; ``e`` is the
channel's own tracking error (m for x, y, z; rad for phi, theta, psi).
The kernel is ``quadafc.control.cascade._learn``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from quadafc.control._config import factor_pair, from_table, per_channel

__all__ = ["LearningConfig"]

# Chosen by docs/scripts/tune_ilafc.py on a training scenario unlike the paper's tests
# (see docs/paper-notes.md, "ILAFC learning parameters").
DEFAULT_PHI = -0.003
DEFAULT_PSI = 1e-4
DEFAULT_BAND = {"x": 1e-3, "y": 1e-3, "z": 1e-3, "phi": 1e-3, "theta": 1e-3, "psi": 1e-3}


@dataclass(frozen=True)
class LearningConfig:
    """PD-type learning law for the estimated inertia.

    Parameters
    ----------
    phi : float or dict channel -> float
        Proportional learning rate, 1/(error unit) per sample, relative to IN_nom.
    psi : float or dict channel -> float
        Derivative learning rate, s/(error unit) per sample, relative to IN_nom.
    band : float or dict channel -> float
        Freeze learning while |e| < band (m or rad).
    bounds : (low, high)
        IN stays in [low, high] x IN_nom.
    """

    phi: Any = DEFAULT_PHI
    psi: Any = DEFAULT_PSI
    band: Any = None
    bounds: tuple[float, float] = (0.1, 3.0)

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "phi", per_channel("learning.phi", self.phi, DEFAULT_PHI, signed=True)
        )
        object.__setattr__(
            self, "psi", per_channel("learning.psi", self.psi, DEFAULT_PSI, signed=True)
        )
        object.__setattr__(self, "band", per_channel("learning.band", self.band, DEFAULT_BAND))
        object.__setattr__(self, "bounds", factor_pair("learning.bounds", self.bounds))

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> LearningConfig:
        return from_table(cls, data, "learning")
