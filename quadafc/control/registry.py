"""Registered control schemes, selectable by name in the CLI, scenario files and the API,
and the packing of a scenario's controller settings into the engine's parameter vector."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from quadafc._layout import (
    A_BAND,
    A_BASE,
    A_IN0,
    A_INMAX,
    A_INMIN,
    A_ON,
    A_PER,
    A_PHI,
    A_PSI,
    A_WF,
    C_IN_MODE,
    C_USE_AFC,
    C_USE_ST,
    F_BASE,
    F_ESCALE,
    F_INHI,
    F_INLO,
    F_PER,
    F_YSCALE,
    FZ_E,
    FZ_OUT,
    FZ_RULES,
    FZ_Y,
    IN_FIXED,
    IN_FUZZY,
    IN_LEARNED,
    LOOPS,
    P_KI,
    P_PER_LOOP,
    S_BASE,
    S_DESCALE,
    S_ESCALE,
    S_KDMAX,
    S_KDMIN,
    S_KIMODE,
    S_KPMAX,
    S_KPMIN,
    S_ON,
    S_PER,
    ST_AL_OUT,
    ST_AL_RULES,
    ST_GAIN_OUT,
    ST_IN,
    ST_KD_RULES,
    ST_KP_RULES,
)

if TYPE_CHECKING:
    from quadafc.scenario import Scenario

__all__ = ["SCHEMES", "Scheme", "describe_schemes", "pack_controller"]


@dataclass(frozen=True)
class Scheme:
    """What a scheme switches on: AFC, how its inertia is estimated, fuzzy self-tuning."""

    description: str
    afc: bool = False
    inertia: str = "fixed"  # "fixed", "learned" or "fuzzy"
    self_tuning: bool = False


SCHEMES: dict[str, Scheme] = {
    "pid": Scheme("Cascaded PID, Table 4 gains, Simulink parallel form (paper III.A)"),
    "pid-afc": Scheme(
        "PID + active force control, estimated inertia by crude approximation", afc=True
    ),
    "pid-ilafc": Scheme(
        "PID + AFC, estimated inertia tuned on line by PD-type iterative learning (eq. 32)",
        afc=True,
        inertia="learned",
    ),
    "pid-flafc": Scheme(
        "PID + AFC, estimated inertia from a Mamdani fuzzy system (Table 1)",
        afc=True,
        inertia="fuzzy",
    ),
    "st-fpid": Scheme(
        "Fuzzy self-tuning PID after Zhao, Tomizuka & Isaka 1993 (Table 2)", self_tuning=True
    ),
    "st-fpid-afc": Scheme(
        "Fuzzy self-tuning PID + AFC with crude-approximation inertia", afc=True, self_tuning=True
    ),
}


def describe_schemes() -> str:
    """One line per scheme: name and description."""
    width = max(len(k) for k in SCHEMES)
    return "\n".join(f"{k:<{width}}  {v.description}" for k, v in SCHEMES.items())


def pack_controller(scn: Scenario) -> np.ndarray:
    """The engine's controller parameter vector for ``scn``, shape (N_CPARAM,)."""
    from quadafc.control.afc import nominal_inertia

    scheme = SCHEMES[scn.scheme]
    cp = scn.pid.pack(scn.vehicle, scn.control_sample_time)
    # The controller's belief of each channel's inertia: the configured absolute IN where
    # given (so a sweep that perturbs the vehicle keeps the controller's model fixed), else
    # the vehicle's value. Learning bounds and the fuzzy range are relative to it.
    nominal = {**nominal_inertia(scn.vehicle), **scn.afc.inertia}
    if scheme.afc:
        cp[C_USE_AFC] = 1.0
        cp[C_IN_MODE] = {"fixed": IN_FIXED, "learned": IN_LEARNED, "fuzzy": IN_FUZZY}[
            scheme.inertia
        ]
        in0 = scn.afc.initial_inertia(scn.vehicle)
        lc = scn.learning
        fz = scn.fuzzy_inertia
        for c, name in enumerate(LOOPS):
            ab = A_BASE + c * A_PER
            cp[ab + A_ON] = 1.0 if name in scn.afc.channels else 0.0
            cp[ab + A_IN0] = in0[name]
            cp[ab + A_WF] = scn.afc.weight[name]
            cp[ab + A_INMIN] = lc.bounds[0] * nominal[name]
            cp[ab + A_INMAX] = lc.bounds[1] * nominal[name]
            cp[ab + A_PHI] = lc.phi[name] * nominal[name]
            cp[ab + A_PSI] = lc.psi[name] * nominal[name]
            cp[ab + A_BAND] = lc.band[name]
            fb = F_BASE + c * F_PER
            cp[fb + F_ESCALE] = fz.error_scale[name]
            cp[fb + F_YSCALE] = fz.output_scale[name]
            cp[fb + F_INLO] = fz.inertia_range[0] * nominal[name]
            cp[fb + F_INHI] = fz.inertia_range[1] * nominal[name]
            if scheme.inertia == "fuzzy":
                cp[ab + A_IN0] = cp[fb + F_INLO]  # overwritten by the first evaluation
        mf1, mf2, rules, out = fz.system.arrays()
        cp[FZ_E : FZ_E + 12] = mf1.ravel()
        cp[FZ_Y : FZ_Y + 12] = mf2.ravel()
        cp[FZ_OUT : FZ_OUT + 12] = out.ravel()
        cp[FZ_RULES : FZ_RULES + 9] = rules.ravel()
    if scheme.self_tuning:
        from quadafc.control.fuzzy import as_trapezoid
        from quadafc.control.selftuning import ALPHA_SETS, GAIN_SETS, INPUT_SETS

        st = scn.self_tuning
        cp[C_USE_ST] = 1.0
        for i, name in enumerate(LOOPS):
            sb = S_BASE + i * S_PER
            g = scn.pid.gains[name]
            cp[sb + S_ON] = 1.0 if name in st.loops else 0.0
            cp[sb + S_KPMIN], cp[sb + S_KPMAX] = st.kp_range[0] * g.kp, st.kp_range[1] * g.kp
            cp[sb + S_KDMIN], cp[sb + S_KDMAX] = st.kd_range[0] * g.kd, st.kd_range[1] * g.kd
            cp[sb + S_ESCALE] = st.error_scale[name]
            cp[sb + S_DESCALE] = st.rate_scale[name]
            zhao = st.integral == "zhao" and cp[i * P_PER_LOOP + P_KI] > 0
            cp[sb + S_KIMODE] = 1.0 if zhao else 0.0
            if st.integral == "zhao" and not zhao:
                cp[i * P_PER_LOOP + P_KI] = 0.0
        cp[ST_IN : ST_IN + 20] = np.ravel([as_trapezoid(m) for m in INPUT_SETS])
        cp[ST_KP_RULES : ST_KP_RULES + 25] = np.ravel(st.kp_rules)
        cp[ST_KD_RULES : ST_KD_RULES + 25] = np.ravel(st.kd_rules)
        cp[ST_AL_RULES : ST_AL_RULES + 25] = np.ravel(st.alpha_rules) - 2
        cp[ST_GAIN_OUT : ST_GAIN_OUT + 8] = np.ravel([as_trapezoid(m) for m in GAIN_SETS])
        cp[ST_AL_OUT : ST_AL_OUT + 16] = np.ravel([as_trapezoid(m) for m in ALPHA_SETS])
    return cp
