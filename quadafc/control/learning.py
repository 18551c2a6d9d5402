"""Iterative learning of the estimated inertia (PID-ILAFC), paper section III.C, eq. (32),
after Arimoto, Kawamura & Miyazaki (1984).

On line, every control sample: IN <- IN + IN_nom (phi e + psi de/dt), frozen while |e| is
inside ``band`` (the paper's stopping criterion: learning halts when the error is near zero
and resumes when it leaves the band), clipped to ``bounds`` x IN_nom. The rates are relative
to the nominal inertia so one set of numbers means the same on every channel; ``e`` is the
channel's own tracking error (m for x, y, z; rad for phi, theta, psi).
The kernel is :func:`learn` below.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from quadafc._jit import kernel
from quadafc._layout import LOOPS
from quadafc.control._config import factor_pair, from_table, per_channel
from quadafc.control.afc import A_ON, A_PER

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


# Parameter slots per channel: IN bounds, rates (absolute: relative rate x IN_nom), band.
L_INMIN, L_INMAX, L_PHI, L_PSI, L_BAND = range(5)
L_PER = 5
N_PARAM = 6 * L_PER


def pack(lc: LearningConfig, nominal: dict[str, float]) -> np.ndarray:
    """Parameter slots of the learning block for settings ``lc``, shape (N_PARAM,);
    ``nominal`` is the controller's belief of each channel's inertia, which the rates and
    bounds scale."""
    out = np.zeros(N_PARAM)
    for c, name in enumerate(LOOPS):
        o = c * L_PER
        out[o + L_INMIN] = lc.bounds[0] * nominal[name]
        out[o + L_INMAX] = lc.bounds[1] * nominal[name]
        out[o + L_PHI] = lc.phi[name] * nominal[name]
        out[o + L_PSI] = lc.psi[name] * nominal[name]
        out[o + L_BAND] = lc.band[name]
    return out


@kernel
def learn(p, o, p_afc, x, o_in, o_eprev, w, o_err, ts, first):
    """PD-type iterative learning of the estimated inertia, paper eq. (32) after Arimoto et
    al. (1984): IN <- IN + phi e + psi de/dt, applied on line every sample; frozen while
    |e| is inside the band (the stopping criterion), clipped to [IN_min, IN_max].

    ``p[o:]`` holds this block's slots, ``p_afc`` the AFC block's offset (which channels
    are on); IN lives in ``x[o_in:o_in+6]``, the previous errors in ``x[o_eprev:]`` and
    this sample's errors in ``w[o_err:]``."""
    for c in range(6):
        lb = o + c * L_PER
        e = w[o_err + c]
        if p[p_afc + c * A_PER + A_ON] == 0.0 or abs(e) < p[lb + L_BAND]:
            continue
        de = 0.0 if first else (e - x[o_eprev + c]) / ts
        v = x[o_in + c] + p[lb + L_PHI] * e + p[lb + L_PSI] * de
        x[o_in + c] = min(max(v, p[lb + L_INMIN]), p[lb + L_INMAX])
