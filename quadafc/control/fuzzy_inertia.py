"""Fuzzy estimated inertia (PID-FLAFC), paper section III.D.1, Table 1.

A Mamdani system maps |e(t)| and |y(t)|, each normalised to [0, 1] by a per-channel scale,
to a normalised inertia in [0, 1], mapped linearly onto ``inertia_range`` x IN_nom.
Sets Small, Medium, Large are triangles; min/max inference, exact centroid
(:mod:`quadafc.control.fuzzy`). The paper gives the rule table but not the universes: the
scales below are choices, recorded in docs/paper-notes.md.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from quadafc._jit import kernel, lanes_assume
from quadafc._layout import LOOPS
from quadafc.control._config import (
    OUTPUT_SETS,
    factor_pair,
    from_table,
    per_channel,
    unclipped_sets,
)
from quadafc.control.afc import A_ON, A_PER
from quadafc.control.fis import load_fis
from quadafc.control.fuzzy import (
    MamdaniSystem,
    centroid_plan,
    centroid_terms,
    fire_memberships,
    has_tails,
    infer,
    memberships,
    ordered,
    plan_size,
)
from quadafc.errors import ConfigError, require_choice

__all__ = ["TABLE1", "FuzzyInertiaConfig"]

SML = ((-0.5, 0.0, 0.5), (0.0, 0.5, 1.0), (0.5, 1.0, 1.5))  # Small, Medium, Large on [0, 1]
#: Paper Table 1, rows e(t) S, M, L; columns y(t) S, M, L; entries 0 = S, 1 = M, 2 = L.
TABLE1 = ((2, 2, 1), (2, 1, 1), (1, 1, 0))
_SCALE = {"x": 1.0, "y": 1.0, "z": 1.0, "phi": 0.35, "theta": 0.35, "psi": 0.35}


@functools.cache
def _default_system() -> MamdaniSystem:
    return MamdaniSystem(SML, SML, SML, TABLE1, (0.0, 1.0))  # frozen, so one can be shared


@dataclass(frozen=True)
class FuzzyInertiaConfig:
    """Settings of the FLAFC inertia estimator.

    Parameters
    ----------
    system : MamdaniSystem
        Three sets per variable on normalised universes; Table 1 rules by default. In TOML,
        ``rules = [[...], ...]`` replaces the rule table and ``fis = "file.fis"`` loads a
        MATLAB Fuzzy Logic Toolbox system (:mod:`quadafc.control.fis`).
    error_scale, output_scale : float or dict channel -> float
        |e| and |y| are divided by these (m or rad) and clipped to [0, 1]. Defaults: 1 m
        (the set-point step) for x, y, z and 0.35 rad (the 20 deg attitude limit) for the
        angles.
    inertia_range : (low, high)
        The normalised output 0..1 maps to [low, high] x IN_nom (default 0.5..1.5).
    output_sets : {"clipped", "unclipped"}
        "clipped" (default): the centroid over 0..1 with the outer output sets cut there, as
        MATLAB's Fuzzy Logic Toolbox computes it; with Table 1's sets IN then spans only
        [0.667, 1.333] x IN_nom of the default range. "unclipped": the output universe is
        widened to hold every set whole ([-0.5, 1.5], i.e. [0, 2] x IN_nom by default), so
        the extreme inputs give exactly ``inertia_range`` (docs/paper-notes.md).
    """

    system: MamdaniSystem = field(default_factory=_default_system)
    error_scale: Any = None
    output_scale: Any = None
    inertia_range: tuple[float, float] = (0.5, 1.5)
    output_sets: str = "clipped"

    def __post_init__(self) -> None:
        s = self.system
        if not isinstance(s, MamdaniSystem):
            raise ConfigError("fuzzy_inertia.system", s, "a MamdaniSystem (in a table: "
                              "FuzzyInertiaConfig.from_dict)")  # fmt: skip
        if len(s.input1) != 3 or len(s.input2) != 3 or len(s.output) != 3:
            raise ConfigError("fuzzy_inertia.system", s, "three sets per variable (S, M, L)")
        for name in ("error_scale", "output_scale"):
            v = per_channel(f"fuzzy_inertia.{name}", getattr(self, name), _SCALE, positive=True)
            object.__setattr__(self, name, v)
        r = factor_pair("fuzzy_inertia.inertia_range", self.inertia_range)
        object.__setattr__(self, "inertia_range", r)
        require_choice("fuzzy_inertia.output_sets", self.output_sets, OUTPUT_SETS)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> FuzzyInertiaConfig:
        """Build from a TOML ``[fuzzy_inertia]`` table. The system is one of: ``fis`` (a
        .fis file), ``rules`` (Table 1's sets with these rules) or ``system`` (a table of
        sets, rules and output range, as :meth:`MamdaniSystem.to_dict` writes)."""
        if not isinstance(data, dict):
            raise ConfigError("fuzzy_inertia", data, "a table")
        data = dict(data)
        given = [k for k in ("fis", "rules", "system") if k in data]
        if len(given) > 1:
            want = f"one of fis, rules, system (this table also has {given[0]})"
            raise ConfigError(f"fuzzy_inertia.{given[1]}", data[given[1]], want)
        if "fis" in data:  # a MATLAB .fis file replaces the whole system
            fis = data.pop("fis")
            if not isinstance(fis, str) or not fis:
                raise ConfigError("fuzzy_inertia.fis", fis, "the path of a .fis file")
            data["system"] = load_fis(fis, field="fuzzy_inertia.fis")
        elif "rules" in data:  # a TOML rule table replaces Table 1
            rules = data.pop("rules")
            try:
                data["system"] = MamdaniSystem(SML, SML, SML, rules, (0.0, 1.0))
            except ConfigError as e:
                raise ConfigError("fuzzy_inertia.rules", e.value, e.allowed) from None
        elif "system" in data:
            data["system"] = MamdaniSystem.from_dict(data["system"], "fuzzy_inertia.system")
        return from_table(cls, data, "fuzzy_inertia")

    def to_dict(self) -> dict[str, Any]:
        """A ``[fuzzy_inertia]`` table that :meth:`from_dict` reads back to this config; the
        system is written out whole (sets, rules, range), wherever it came from."""
        return {
            "system": self.system.to_dict(),
            "error_scale": dict(self.error_scale),
            "output_scale": dict(self.output_scale),
            "inertia_range": list(self.inertia_range),
        }


# Parameter slots per channel (input scales, output range), then the Mamdani system on
# normalised universes: 3 sets (4 numbers each) for e, y and IN, and the 3 x 3 rules.
F_ESCALE, F_YSCALE, F_INLO, F_INHI = range(4)
F_PER = 4
FZ_E = 6 * F_PER
FZ_Y = FZ_E + 12
FZ_OUT = FZ_Y + 12
FZ_RULES = FZ_OUT + 12
FZ_ORDERED = FZ_RULES + 9  # 1 when the output sets are ordered: the centroid plan applies
FZ_PLAN = FZ_ORDERED + 1
N_PARAM = FZ_PLAN + plan_size(3)


def pack(fz: FuzzyInertiaConfig, nominal: dict[str, float]) -> np.ndarray:
    """Parameter slots of the fuzzy-inertia block for settings ``fz``, shape (N_PARAM,);
    ``nominal`` is the controller's belief of each channel's inertia, which the output
    range scales."""
    mf1, mf2, rules, mf_out = fz.system.arrays()
    # The kernel takes the centroid over 0..1: a system with another output range (a .fis
    # with Range=[0 2]) is mapped onto it affinely, which maps its centroid the same way
    # (identity, to the bit, for the usual 0..1); the range's ends then mean IN's ends.
    s_lo, s_hi = fz.system.output_range
    mf_out = (mf_out - s_lo) / (s_hi - s_lo)
    lo, hi = fz.inertia_range
    if fz.output_sets == "unclipped":  # the kernel's centroid is over 0..1: rescale onto it
        mf_out, wide_lo, wide_hi = unclipped_sets(mf_out, 0.0, 1.0)
        lo, hi = lo + (hi - lo) * wide_lo, lo + (hi - lo) * wide_hi
    out = np.zeros(N_PARAM)
    for c, name in enumerate(LOOPS):
        o = c * F_PER
        out[o + F_ESCALE] = fz.error_scale[name]
        out[o + F_YSCALE] = fz.output_scale[name]
        out[o + F_INLO] = lo * nominal[name]
        out[o + F_INHI] = hi * nominal[name]
    out[FZ_E : FZ_E + 12] = mf1.ravel()
    out[FZ_Y : FZ_Y + 12] = mf2.ravel()
    out[FZ_OUT : FZ_OUT + 12] = mf_out.ravel()
    out[FZ_RULES : FZ_RULES + 9] = rules.ravel()
    if ordered(mf_out):  # Table 1's sets, and any .fis whose sets overlap edge to edge
        out[FZ_ORDERED] = 1.0
        out[FZ_PLAN:N_PARAM] = centroid_plan(mf_out, 0.0, 1.0)
    return out


def lanes_ready(p: np.ndarray) -> bool:
    """Whether every row of this block's parameters ``p`` (..., N_PARAM) meets what the
    lane kernel's rewrite of :func:`fuzzy_inertia` assumes: ordered output sets, whose
    centroid plan has no tails."""
    p = np.asarray(p)
    return bool(np.all(p[..., FZ_ORDERED] != 0.0) and not np.any(has_tails(p, FZ_PLAN)))


@kernel
def fuzzy_inertia(p, o, p_afc, meas, o_state, x, o_in, o_eprev, first, w, o_clip, o_cand):
    """FLAFC (paper III.D.1, Table 1): IN per channel from |e| and |y| through the Mamdani
    system, into ``x[o_in:o_in+6]``. The error is the previous sample's (the current
    attitude errors need this sample's set-points, which need the AFC terms): the same
    one-sample delay as the AFC measurements. ``y`` is ``meas[o_state + c]``. Ordered
    output sets (Table 1's) take :func:`~quadafc.control.fuzzy.centroid_terms`, whose
    constants :func:`pack` computed; any other system the general kink sweep, which the
    lane kernel leaves out (:func:`~quadafc._jit.lanes_assume`): a batch with such a
    system calls the scheme per lane (:meth:`CascadeScheme.lanes_ready`)."""
    for c in range(6):
        fb = o + c * F_PER
        if p[p_afc + c * A_PER + A_ON] == 0.0:
            continue
        e = 0.0 if first else x[o_eprev + c]
        en = min(abs(e) / p[fb + F_ESCALE], 1.0)
        yn = min(abs(meas[o_state + c]) / p[fb + F_YSCALE], 1.0)
        if lanes_assume(p[o + FZ_ORDERED] != 0.0):  # the closed form, constants precomputed
            memberships(en, p, o + FZ_E, 3, w, o_cand)  # (the candidates' scratch)
            memberships(yn, p, o + FZ_Y, 3, w, o_cand + 3)
            fire_memberships(w, o_cand, 3, o_cand + 3, 3, p, o + FZ_RULES, o_clip, 3)
            n = centroid_terms(p, o + FZ_PLAN, 3, w, o_clip, 0.0, 1.0)
        else:
            n = infer(en, yn, p, o + FZ_E, 3, o + FZ_Y, 3, o + FZ_RULES, o + FZ_OUT, 3, 0.0,
                      1.0, w, o_clip, o_cand)  # fmt: skip
        x[o_in + c] = p[fb + F_INLO] + (p[fb + F_INHI] - p[fb + F_INLO]) * n
