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

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from quadafc._jit import kernel
from quadafc._layout import LOOPS
from quadafc.control._config import (
    OUTPUT_SETS,
    channel_tuple,
    factor_pair,
    from_table,
    per_channel,
    unclipped_sets,
)
from quadafc.control.fuzzy import (
    _MAX_CAND,
    _term,
    as_trapezoid,
    centroid_plan,
    centroid_terms,
    has_tails,
    plan_size,
)
from quadafc.control.pid import PIDGains
from quadafc.errors import ConfigError, require_choice
from quadafc.vocabulary import INPUT_CHANNELS

if TYPE_CHECKING:  # (settings imports this module's config)
    from quadafc.control.settings import ControlSettings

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
    output_sets : {"clipped", "unclipped"}
        Kp' and Kd' sets. "clipped" (default): Small (-1, 0, 1) and Big (0, 1, 2) cut at
        0 and 1 before the centroid, as MATLAB's Fuzzy Logic Toolbox computes it; Kp' and
        Kd' then span only [1/3, 2/3], so Kp spans the middle third of ``kp_range``
        (z: 8.33 to 11.67 for 5 to 15). "unclipped": the universe is widened to [-1, 2] so
        both sets lie whole in it and the extreme inputs give exactly ``kp_range`` and
        ``kd_range``. alpha keeps [2.33, 4.67] under both: the kernel takes its centroid
        over [2, 5] and uses it unmapped (docs/paper-notes.md).
    """

    loops: tuple[str, ...] = INPUT_CHANNELS
    kp_range: tuple[float, float] = (0.5, 1.5)
    kd_range: tuple[float, float] = (0.5, 1.5)
    error_scale: Any = None
    rate_scale: Any = None
    integral: str = "zhao"
    kp_rules: tuple = KP_RULES
    kd_rules: tuple = KD_RULES
    alpha_rules: tuple = ALPHA_RULES
    output_sets: str = "clipped"

    def __post_init__(self) -> None:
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
        require_choice("self_tuning.output_sets", self.output_sets, OUTPUT_SETS)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SelfTuningConfig:
        return from_table(cls, data, "self_tuning")


# Parameter slots per loop, then the tables: 5 input sets on [-1, 1] (shared by e and
# de/dt), 5 x 5 rules for Kp', Kd' (output sets S, B on [0, 1]) and alpha (sets 2..5).
S_ON, S_KPMIN, S_KPMAX, S_KDMIN, S_KDMAX, S_ESCALE, S_DESCALE, S_KIMODE, S_KI = range(9)
S_PER = 9
ST_IN = 6 * S_PER
ST_KP_RULES = ST_IN + 20
ST_KD_RULES = ST_KP_RULES + 25
ST_AL_RULES = ST_KD_RULES + 25
ST_GAIN_OUT = ST_AL_RULES + 25  # 2 sets x 4
ST_AL_OUT = ST_GAIN_OUT + 8  # 4 sets x 4
ST_GAIN_PLAN = ST_AL_OUT + 16  # the centroid plans of the two output variables
ST_AL_PLAN = ST_GAIN_PLAN + plan_size(2)
N_PARAM = ST_AL_PLAN + plan_size(4)


def pack(st: SelfTuningConfig, gains: Mapping[str, PIDGains]) -> np.ndarray:
    """Parameter slots of the gain schedule ``st`` around each loop's configured ``gains``
    (Table 4's by default), shape (N_PARAM,). The schedule computes Ki only where the
    configured Ki is non-zero."""
    gain_sets = np.array([as_trapezoid(m) for m in GAIN_SETS])
    kp_range, kd_range = st.kp_range, st.kd_range
    if st.output_sets == "unclipped":  # the kernel's centroid is over 0..1: rescale onto it
        gain_sets, wide_lo, wide_hi = unclipped_sets(gain_sets, 0.0, 1.0)
        kp_range, kd_range = (
            (lo + (hi - lo) * wide_lo, lo + (hi - lo) * wide_hi) for lo, hi in (kp_range, kd_range)
        )
    out = np.zeros(N_PARAM)
    for i, name in enumerate(LOOPS):
        sb = i * S_PER
        g = gains[name]
        out[sb + S_ON] = 1.0 if name in st.loops else 0.0
        out[sb + S_KPMIN], out[sb + S_KPMAX] = kp_range[0] * g.kp, kp_range[1] * g.kp
        out[sb + S_KDMIN], out[sb + S_KDMAX] = kd_range[0] * g.kd, kd_range[1] * g.kd
        out[sb + S_ESCALE] = st.error_scale[name]
        out[sb + S_DESCALE] = st.rate_scale[name]
        out[sb + S_KIMODE] = 1.0 if st.integral == "zhao" and g.ki > 0 else 0.0
        # Ki when the schedule does not compute it: "table4" keeps the configured one, a
        # PD loop under "zhao" stays PD
        out[sb + S_KI] = g.ki if st.integral == "table4" else 0.0
    out[ST_IN : ST_IN + 20] = np.ravel([as_trapezoid(m) for m in INPUT_SETS])
    out[ST_KP_RULES : ST_KP_RULES + 25] = np.ravel(st.kp_rules)
    out[ST_KD_RULES : ST_KD_RULES + 25] = np.ravel(st.kd_rules)
    out[ST_AL_RULES : ST_AL_RULES + 25] = np.ravel(st.alpha_rules) - 2
    out[ST_GAIN_OUT : ST_GAIN_OUT + 8] = gain_sets.ravel()
    alpha_sets = np.array([as_trapezoid(m) for m in ALPHA_SETS])
    out[ST_AL_OUT : ST_AL_OUT + 16] = alpha_sets.ravel()
    out[ST_GAIN_PLAN:ST_AL_PLAN] = centroid_plan(gain_sets, 0.0, 1.0)
    if out[ST_GAIN_PLAN + 1] != 0.0:  # _gain_centroid evaluates no tails
        raise RuntimeError("self_tuning: the Kp', Kd' sets are cut on an edge by [0, 1]")
    out[ST_AL_PLAN:N_PARAM] = centroid_plan(alpha_sets, 2.0, 5.0)
    return out


def lanes_ready(p: np.ndarray) -> bool:
    """Whether every row of this block's parameters ``p`` (..., N_PARAM) meets what the
    lane kernel's rewrite of :func:`st_gains` assumes: alpha's centroid plan has no tails
    (Kp' and Kd''s never have, checked in :func:`pack`)."""
    return not np.any(has_tails(p, ST_AL_PLAN))


@kernel
def scheduled(p, o, i):
    """Whether loop ``i`` is scheduled."""
    return p[o + i * S_PER + S_ON] != 0.0


@kernel
def _partition_pair(x, p, o_mf):
    """The two sets of the uniform five-set input partition ``p[o_mf:o_mf+20]`` that can
    hold ``x`` in [-1, 1], and their memberships: ``(k, mu_k(x), mu_k+1(x))``; every other
    set's membership is 0.

    Speedup: two memberships instead of five :func:`~quadafc.control.fuzzy.trap` calls, and
    no branch. ``k`` counts the inner peaks at or left of ``x`` (comparisons, so a NaN gives
    k = 0, never a wild index). Set k falls from its peak to the next one and set k+1 rises
    over the same interval, so the memberships are trap's own expressions, (d - x)/(d - c)
    and (x - a)/(b - a) with d = peak k+1, a = peak k: bit-identical to trap (the
    partition is checked uniform with touching feet in tests/test_fuzzy_schedule.py)."""
    k = (x >= p[o_mf + 5]) + (x >= p[o_mf + 9]) + (x >= p[o_mf + 13])
    o = o_mf + 4 * k
    mu0 = (p[o + 3] - x) / (p[o + 3] - p[o + 2])  # set k's falling edge
    mu1 = (x - p[o + 4]) / (p[o + 5] - p[o + 4])  # set k+1's rising edge
    return k, mu0, mu1


@kernel(lanes=False)
def st_gains(p, o, i, e, e_prev, ts, first, w, o_mu, o_clip, o_cand):
    """Fuzzy self-tuning gains (kp, ki, kd) of loop ``i``, after Zhao, Tomizuka & Isaka
    (1993), from the normalised error and its rate (paper III.D.2): Kp = Kp_min +
    (Kp_max - Kp_min) Kp', Kd likewise, Ki = Kp^2 / (alpha Kd) (eq. 35). ``p[o:]`` holds
    the block's slots; ``w`` is scratch (rule strengths at ``o_clip``; ``o_mu`` and
    ``o_cand`` are unused, kept for the template's call).

    The numbers of the generic Mamdani kernels (all five sets of each input fuzzified, all
    25 rules of each table fired, :func:`~quadafc.control.fuzzy.centroid`) with less work,
    272 -> 34 ns per loop and sample: each input lies in at most two adjacent sets
    (:func:`_partition_pair`), so only the 2 x 2 block of rules at (k, m) can fire, and its
    four strengths serve all three tables (rule strengths bit-identical to the generic
    ones); alpha is inferred only where Ki uses it (the z loop by default; phi, theta and
    psi are PD loops); the centroids are the closed form with its constants computed at
    pack time (:func:`~quadafc.control.fuzzy.centroid_terms`), equal to the generic
    centroid to roundoff (tests/test_fuzzy_schedule.py).

    Runs per lane in the lane kernel (``lanes=False``). The 2 x 2 block is found by index,
    which in a lane loop is a gather, and LLVM vectorises no loop that gathers from the
    buffer it also writes. Laid out without indices instead (all 25 rules of each table
    compared and selected), the schedule vectorised but did six times the work, and
    ST-FPID's lane rate was no better than per lane (0.29x PID's, against 0.40x). This
    kernel's rewrite, scalar inside the lane loop, made ST-FPID-AFC 0.25x."""
    sb = o + i * S_PER
    de = 0.0 if first else (e - e_prev) / ts
    en = min(max(e / p[sb + S_ESCALE], -1.0), 1.0)
    dn = min(max(de / p[sb + S_DESCALE], -1.0), 1.0)
    k, a0, a1 = _partition_pair(en, p, o + ST_IN)
    m, b0, b1 = _partition_pair(dn, p, o + ST_IN)
    s00, s01, s10, s11 = min(a0, b0), min(a0, b1), min(a1, b0), min(a1, b1)
    r = 5 * k + m  # the block's top-left cell in each row-major table
    kpn = _gain_centroid(p, o, o + ST_KP_RULES + r, s00, s01, s10, s11)
    kdn = _gain_centroid(p, o, o + ST_KD_RULES + r, s00, s01, s10, s11)
    kp = p[sb + S_KPMIN] + (p[sb + S_KPMAX] - p[sb + S_KPMIN]) * kpn
    kd = p[sb + S_KDMIN] + (p[sb + S_KDMAX] - p[sb + S_KDMIN]) * kdn
    ki = p[sb + S_KI]  # "table4": the configured Ki; "zhao" on a PD loop: 0
    if p[sb + S_KIMODE] != 0.0 and kd > 0.0:  # alpha only where it is used (z by default)
        q = o + ST_AL_RULES + r
        for j in range(4):
            w[o_clip + j] = 0.0
        _fire(w, o_clip, p[q], s00)
        _fire(w, o_clip, p[q + 1], s01)
        _fire(w, o_clip, p[q + 5], s10)
        _fire(w, o_clip, p[q + 6], s11)
        alpha = centroid_terms(p, o + ST_AL_PLAN, 4, w, o_clip, 2.0, 5.0)
        ki = kp * kp / (alpha * kd)
    return kp, ki, kd


@kernel
def _fire(w, o_clip, rule, s):
    """One rule of strength ``s`` into the max-aggregated strength of its output set."""
    r = o_clip + int(rule)
    w[r] = max(w[r], s)


@kernel
def _gain_centroid(p, o, q, s00, s01, s10, s11):
    """Kp' or Kd' from the 2 x 2 block of rules at ``p[q]`` (0 Small, 1 Big): strengths
    max(s B) and max(s (1 - B)) (no branch: B is 0.0 or 1.0 and s >= 0), then the
    closed-form centroid over [0, 1] of the two sets: the plan's terms for Small, Big and
    their overlap (:func:`~quadafc.control.fuzzy.centroid_terms` with n = 2, its levels in
    registers rather than in ``w``; the plan has no tails, checked in :func:`pack`)."""
    r00, r01, r10, r11 = p[q], p[q + 1], p[q + 5], p[q + 6]
    c0 = max(max(s00 * (1.0 - r00), s01 * (1.0 - r01)), max(s10 * (1.0 - r10), s11 * (1.0 - r11)))
    c1 = max(max(s00 * r00, s01 * r01), max(s10 * r10, s11 * r11))
    g = o + ST_GAIN_PLAN + 2
    a0, m0 = _term(min(c0, p[g]), p, g, 2)
    a1, m1 = _term(min(c1, p[g + 1]), p, g + 1, 2)
    a2, m2 = _term(min(c0, c1, p[g + 12]), p, g + 12, 2)
    area = a0 + a1 + a2
    if area <= 1e-300:
        return 0.5
    return p[g - 2] + (m0 + m1 + m2) / area


def scheduled_gains(
    scenario: ControlSettings, loop: str, error: float, rate: float
) -> tuple[float, ...]:
    """(Kp, Ki, Kd) the schedule gives loop ``loop`` of ``scenario`` at error ``error`` and
    error rate ``rate``, from the compiled kernel (Table 4's gains on unscheduled loops)."""
    if loop not in LOOPS:
        raise ConfigError("loop", loop, "one of " + ", ".join(LOOPS))
    i = LOOPS.index(loop)
    p = pack(scenario.self_tuning, scenario.pid.gains)
    if p[i * S_PER + S_ON] == 0.0:
        g = scenario.pid.gains[loop]
        return (g.kp, g.ki, g.kd)
    ts = scenario.control_sample_time
    w = np.zeros(15 + _MAX_CAND)
    e = float(error)
    return tuple(float(v) for v in st_gains(p, 0, i, e, e - rate * ts, ts, False, w, 0, 10, 15))
