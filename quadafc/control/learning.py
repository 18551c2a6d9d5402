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


@dataclass(frozen=True)
class TrialLearningResult:
    """Outcome of trial-to-trial learning.

    Attributes
    ----------
    error_rms : array (trials, 6)
        RMS of each channel's tracking error in each trial (x, y, z [m]; phi, theta, psi
        [rad], the inner loops against their set-points).
    inertia : array (trials, n, 6)
        The estimated-inertia schedule IN(t) each trial ran with.
    outcomes : list of str
        "completed" or "diverged" per trial; learning stops after a diverged trial.
    last : SimulationResult
        The last trial's simulation.
    """

    error_rms: Any
    inertia: Any
    outcomes: list
    last: Any


def learn_over_trials(
    scenario, trials: int = 10, phi: Any = None, psi: Any = None
) -> TrialLearningResult:
    """Classical iterative learning of IN(t) from trial to trial (Arimoto et al. 1984).

    The same ``scenario`` (its AFC, vehicle, disturbances) is repeated ``trials`` times with
    PID-AFC whose estimated inertia follows a schedule IN_j(t_k); after trial j,
    IN_{j+1}(t_k) = IN_j(t_k) + IN_nom (phi e_j(t_k) + psi de_j/dt(t_k)), clipped to
    ``bounds``. ``phi`` and ``psi`` (float or per-channel dict, relative to IN_nom as in
    :class:`LearningConfig`) default to those of ``scenario.learning``; trial-to-trial
    learning updates each time point once per trial, so it wants larger rates than the
    on-line law. No freezing band across trials. Trial 0 runs with the crude-approximation
    inertia. Runs in the Python engine (one scenario, B = 1).
    """
    import numpy as np

    from quadafc._layout import A_BASE, A_IN0, A_PER, CS_EPREV, CS_IN, LOOPS
    from quadafc.control.afc import nominal_inertia
    from quadafc.control.cascade import SchemeController
    from quadafc.errors import ConfigError
    from quadafc.sim.engine import simulate

    if isinstance(trials, bool) or not isinstance(trials, int) or trials < 1:
        raise ConfigError("trials", trials, "an integer >= 1")
    scn = scenario.replace(scheme="pid-afc")
    lc = scenario.learning
    rates = LearningConfig(
        phi=lc.phi if phi is None else phi, psi=lc.psi if psi is None else psi, bounds=lc.bounds
    )
    nom = nominal_inertia(scn.vehicle)
    nom_v = np.array([nom[c] for c in LOOPS])
    phi_v = np.array([rates.phi[c] for c in LOOPS]) * nom_v
    psi_v = np.array([rates.psi[c] for c in LOOPS]) * nom_v
    lo, hi = lc.bounds[0] * nom_v, lc.bounds[1] * nom_v
    on = np.array([c in scn.afc.channels for c in LOOPS])
    n_ctrl = scn.n_steps // scn.control_every + 1
    ts = scn.control_sample_time
    in0 = scn.afc.initial_inertia(scn.vehicle)
    schedule = np.tile([in0[c] for c in LOOPS], (n_ctrl, 1))

    class _Scheduled(SchemeController):
        def __init__(self, sched):
            super().__init__(scn)
            self.sched = sched
            self.errors = np.zeros((n_ctrl, 6))
            for c in range(6):
                self._cp[A_BASE + c * A_PER + A_IN0] = sched[0, c]

        def step(self, state, obs):
            k = min(round(obs.t / ts), n_ctrl - 1)
            state = np.array(state, copy=True)
            if k > 0:
                state[:, CS_IN : CS_IN + 6] = self.sched[k]
            u, new = super().step(state, obs)
            self.errors[k] = new[0, CS_EPREV : CS_EPREV + 6]
            return u, new

    norms, schedules, outcomes, last = [], [], [], None
    for _ in range(trials):
        ctrl = _Scheduled(schedule)
        last = simulate(scn, controller=ctrl)
        schedules.append(schedule.copy())
        outcomes.append(last.outcomes[0].value)
        e = ctrl.errors[: max(1, int(last.n_valid[0] - 1) // scn.control_every + 1)]
        norms.append(np.sqrt(np.mean(e**2, axis=0)))
        if outcomes[-1] != "completed":
            break
        e = ctrl.errors
        de = np.zeros_like(e)
        de[1:] = np.diff(e, axis=0) / ts
        update = schedule + phi_v * e + psi_v * de
        schedule = np.where(on, np.clip(update, lo, hi), schedule)
    return TrialLearningResult(np.array(norms), np.array(schedules), outcomes, last)
