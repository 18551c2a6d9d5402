"""Fuzzy self-tuning PID (ST-FPID), paper section III.D.2, after Zhao, Tomizuka & Isaka
(1993), "Fuzzy gain scheduling of PID controllers", IEEE Trans. SMC 23(5).

Inputs: the loop error e and its rate de/dt, each normalised to [-1, 1] by a per-loop scale
and clipped, with five triangular sets VS, S, M, L, VL at -1, -0.5, 0, 0.5, 1. Outputs:
Kp' and Kd' (sets Small, Big on [0, 1]) and alpha (sets 2, 3, 4, 5 on [2, 5]); then
Kp = Kp_min + (Kp_max - Kp_min) Kp', Kd likewise, Ki = Kp^2 / (alpha Kd) (eq. 35).

Tables. Kp' is the paper's Table 2 with its typo corrected: row L reads "D B B B S", where
"D" is no set; the table is mirror-symmetric in e like Zhao's, so it must be "S B B B S".
Table 2 is Zhao's 7 x 7 Kp' table sampled at rows and columns NB, NM, ZO, PM, PB; Kd' and
alpha are Zhao's tables sampled the same way (docs/paper-notes.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from quadafc.control._config import channel_tuple, factor_pair, from_table, per_channel
from quadafc.errors import ConfigError

__all__ = ["ALPHA_RULES", "KD_RULES", "KP_RULES", "SelfTuningConfig"]

S, B = 0, 1
#: Paper Table 2 (typo corrected), rows e VS..VL, columns de/dt VS..VL.
KP_RULES = (
    (B, B, B, B, B),
    (S, B, B, B, S),
    (S, S, B, S, S),
    (S, B, B, B, S),
    (B, B, B, B, B),
)
#: Zhao's Kd' table at the same sampling.
KD_RULES = (
    (S, S, S, S, S),
    (B, B, S, B, B),
    (B, B, B, B, B),
    (B, B, S, B, B),
    (S, S, S, S, S),
)
#: Zhao's alpha table at the same sampling, as alpha values.
ALPHA_RULES = (
    (2, 2, 2, 2, 2),
    (3, 3, 2, 3, 3),
    (5, 4, 3, 4, 5),
    (3, 3, 2, 3, 3),
    (2, 2, 2, 2, 2),
)
INPUT_SETS = tuple((c - 0.5, c, c + 0.5) for c in (-1.0, -0.5, 0.0, 0.5, 1.0))
GAIN_SETS = ((-1.0, 0.0, 1.0), (0.0, 1.0, 2.0))  # Small, Big on [0, 1]
ALPHA_SETS = ((1.0, 2.0, 3.0), (2.0, 3.0, 4.0), (3.0, 4.0, 5.0), (4.0, 5.0, 6.0))
_E_SCALE = {"x": 1.0, "y": 1.0, "z": 1.0, "phi": 0.35, "theta": 0.35, "psi": 0.35}
_DE_SCALE = {"x": 2.0, "y": 2.0, "z": 2.0, "phi": 3.5, "theta": 3.5, "psi": 3.5}


def _table(field: str, value: Any, allowed: set[int]) -> tuple[tuple[int, ...], ...]:
    if not isinstance(value, (list, tuple)) or len(value) != 5:
        raise ConfigError(field, value, "a 5 x 5 table")
    rows = []
    for r in value:
        if not isinstance(r, (list, tuple)) or len(r) != 5 or any(v not in allowed for v in r):
            raise ConfigError(field, value, f"a 5 x 5 table of {sorted(allowed)}")
        rows.append(tuple(int(v) for v in r))
    return tuple(rows)


@dataclass(frozen=True)
class SelfTuningConfig:
    """Settings of the fuzzy gain schedule.

    Parameters
    ----------
    loops : sequence of str
        Loops whose gains are scheduled (default the inner loops z, phi, theta, psi; x and y
        keep Table 4).
    kp_range, kd_range : (low, high)
        Kp_min, Kp_max (Kd likewise) as factors of the Table 4 gains (default 0.5, 1.5).
    error_scale, rate_scale : float or dict loop -> float
        Normalisation of e (m or rad) and de/dt (m/s or rad/s) to [-1, 1].
    integral : {"zhao", "table4"}
        "zhao": Ki = Kp^2 / (alpha Kd) on loops whose Table 4 Ki is non-zero, 0 elsewhere
        (a PD loop stays PD); "table4": keep the configured Ki.
    kp_rules, kd_rules : 5 x 5 tables of 0 (Small) / 1 (Big)
    alpha_rules : 5 x 5 table of 2..5
    """

    loops: tuple[str, ...] = ("z", "phi", "theta", "psi")
    kp_range: tuple[float, float] = (0.5, 1.5)
    kd_range: tuple[float, float] = (0.5, 1.5)
    error_scale: Any = None
    rate_scale: Any = None
    integral: str = "zhao"
    kp_rules: tuple = KP_RULES
    kd_rules: tuple = KD_RULES
    alpha_rules: tuple = ALPHA_RULES

    def __post_init__(self) -> None:
        from quadafc.errors import require_choice

        object.__setattr__(self, "loops", channel_tuple("self_tuning.loops", self.loops))
        object.__setattr__(self, "kp_range", factor_pair("self_tuning.kp_range", self.kp_range))
        object.__setattr__(self, "kd_range", factor_pair("self_tuning.kd_range", self.kd_range))
        e = per_channel("self_tuning.error_scale", self.error_scale, _E_SCALE, positive=True)
        de = per_channel("self_tuning.rate_scale", self.rate_scale, _DE_SCALE, positive=True)
        object.__setattr__(self, "error_scale", e)
        object.__setattr__(self, "rate_scale", de)
        require_choice("self_tuning.integral", self.integral, ("zhao", "table4"))
        object.__setattr__(self, "kp_rules", _table("self_tuning.kp_rules", self.kp_rules, {0, 1}))
        object.__setattr__(self, "kd_rules", _table("self_tuning.kd_rules", self.kd_rules, {0, 1}))
        object.__setattr__(
            self, "alpha_rules", _table("self_tuning.alpha_rules", self.alpha_rules, {2, 3, 4, 5})
        )

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SelfTuningConfig:
        return from_table(cls, data, "self_tuning")


def scheduled_gains(scenario, loop: str, error: float, rate: float) -> tuple[float, float, float]:
    """(Kp, Ki, Kd) the schedule gives loop ``loop`` of ``scenario`` (scheme st-fpid or
    st-fpid-afc) at error ``error`` and error rate ``rate``, from the compiled kernel."""
    import numpy as np

    from quadafc._layout import CS_EPREV, CS_INIT, LOOPS, N_CSTATE
    from quadafc.control.cascade import N_WORK, _loop_gains
    from quadafc.control.registry import SCHEMES, pack_controller

    if not SCHEMES[scenario.scheme].self_tuning:
        raise ConfigError("scheme", scenario.scheme, "'st-fpid' or 'st-fpid-afc'")
    if loop not in LOOPS:
        raise ConfigError("loop", loop, "one of " + ", ".join(LOOPS))
    i = LOOPS.index(loop)
    cp = pack_controller(scenario)
    ts = scenario.control_sample_time
    cs = np.zeros(N_CSTATE)
    cs[CS_INIT] = 1.0
    cs[CS_EPREV + i] = error - rate * ts  # so that (e - e_prev) / ts = rate
    return tuple(
        float(g) for g in _loop_gains(cp, cs, i, float(error), ts, False, np.empty(N_WORK))
    )
