"""Classical trial-to-trial iterative learning of the AFC's estimated inertia.

The on-line law of PID-ILAFC (eq. 32) lives in :mod:`quadafc.control.learning`; this is the
textbook form of Arimoto, Kawamura & Miyazaki (1984): the same run is repeated and each
time point's IN is corrected from the previous trial's error at that time point. It steps
the compiled loop one control sample at a time (:class:`quadafc.sim.loop.Simulation`),
setting the scheduled IN before each sample.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from quadafc._layout import LOOPS
from quadafc.control.afc import nominal_inertia
from quadafc.control.learning import LearningConfig
from quadafc.control.schemes import CascadeScheme
from quadafc.errors import ConfigError
from quadafc.sim.loop import Simulation

__all__ = ["TrialLearningResult", "learn_over_trials"]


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
    scenario: Any, trials: int = 10, phi: Any = None, psi: Any = None
) -> TrialLearningResult:
    """Classical iterative learning of IN(t) from trial to trial (Arimoto et al. 1984).

    The same ``scenario`` (its AFC, vehicle, disturbances) is repeated ``trials`` times with
    PID-AFC whose estimated inertia follows a schedule IN_j(t_k); after trial j,
    IN_{j+1}(t_k) = IN_j(t_k) + IN_nom (phi e_j(t_k) + psi de_j/dt(t_k)), clipped to
    ``bounds``. ``phi`` and ``psi`` (float or per-channel dict, relative to IN_nom as in
    :class:`~quadafc.control.learning.LearningConfig`) default to those of
    ``scenario.learning``; trial-to-trial learning updates each time point once per trial,
    so it wants larger rates than the on-line law. No freezing band across trials. Trial 0
    runs with the crude-approximation inertia. One scenario (B = 1).
    """
    if isinstance(trials, bool) or not isinstance(trials, int) or trials < 1:
        raise ConfigError("trials", trials, "an integer >= 1")
    scn = scenario.replace(scheme="pid-afc")
    ctrl = CascadeScheme(afc=True, name="pid-afc")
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
    n_sub = scn.control_every
    n_ctrl = scn.n_steps // n_sub + 1
    ts = scn.control_sample_time
    in0 = scn.afc.initial_inertia(scn.vehicle)
    schedule = np.tile([in0[c] for c in LOOPS], (n_ctrl, 1))
    x_in = ctrl.layout.x["afc"]
    x_err = ctrl.layout.x["cascade"]  # the previous errors: this sample's after the step
    p_in0 = ctrl.layout.p["afc"] + np.arange(6) * 3 + 1

    norms, schedules, outcomes, last = [], [], [], None
    for _ in range(trials):
        sim = Simulation([scn], ctrl)
        sim.P[0, p_in0] = schedule[0]
        errors = np.zeros((n_ctrl, 6))
        n_done = 0
        segments = []
        for k in range(n_ctrl):
            if k > 0:
                sim.X[0, x_in : x_in + 6] = schedule[k]
            segments.append(sim.advance(n_sub))
            errors[k] = sim.X[0, x_err : x_err + 6]
            n_done = k + 1
            if sim.status[0]:
                break
        last = sim.result(segments)
        schedules.append(schedule.copy())
        outcomes.append("diverged" if sim.status[0] else "completed")
        e = errors[:n_done]
        norms.append(np.sqrt(np.mean(e**2, axis=0)))
        if outcomes[-1] != "completed":
            break
        de = np.zeros_like(errors)
        de[1:] = np.diff(errors, axis=0) / ts
        update = schedule + phi_v * errors + psi_v * de
        schedule = np.where(on, np.clip(update, lo, hi), schedule)
    return TrialLearningResult(np.array(norms), np.array(schedules), outcomes, last)
