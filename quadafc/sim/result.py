"""Simulation results: time series for a batch of scenarios, outcomes and metrics."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from quadafc._layout import CHANNELS, STATE_NAMES
from quadafc.analysis.jerk import jerk as _jerk
from quadafc.analysis.metrics import axis_metrics

if TYPE_CHECKING:
    import pandas as pd

    from quadafc.scenario import Scenario

__all__ = ["COLUMNS", "Divergence", "Outcome", "SimulationResult"]

#: Stable CSV columns (docs/architecture.md); more may follow in later versions.
COLUMNS: tuple[str, ...] = (
    "t", *STATE_NAMES,
    "x_ref", "y_ref", "z_ref", "psi_ref",
    "U1", "U2", "U3", "U4",
    "x_ddot", "y_ddot", "z_ddot",
    "jerk_x", "jerk_y", "jerk_z",
    "phi_ddot", "theta_ddot", "psi_ddot",
    "omega1", "omega2", "omega3", "omega4",
    *(f"d_{c}" for c in CHANNELS),
)  # fmt: skip

METRIC_AXES = ("x", "y", "z", "psi")


class Outcome(enum.StrEnum):
    """How a run ended."""

    COMPLETED = "completed"
    DIVERGED = "diverged"


@dataclass(frozen=True)
class Divergence:
    """Where a diverged run stopped: time [s] and the offending state (12 values)."""

    time: float
    state: tuple[float, ...]

    def __str__(self) -> str:
        vals = ", ".join(f"{n}={v:.4g}" for n, v in zip(STATE_NAMES, self.state, strict=True))
        return f"diverged at t = {self.time:.4f} s: {vals}"


class SimulationResult:
    """Time series of a batch of B runs sampled at ``t`` (n samples).

    Arrays have shape (B, n, k). For a diverged run only the first ``n_valid[b]`` samples
    are valid; later rows are zero padding (never NaN) and :meth:`to_dataframe`,
    :meth:`metrics` and :meth:`series` drop them. ``outcomes[b]`` says how each run ended.

    Attributes
    ----------
    t : (n,) s
    state : (B, n, 12) paper state order
    reference : (B, n, 4) x, y, z [m], psi [rad]
    u : (B, n, 4) U1..U4 applied from each sample on
    rotor_speed : (B, n, 4) rad/s from the inverse of eq. (21)
    accel : (B, n, 6) model accelerations (x'', y'', z'', phi'', theta'', psi'')
    disturbance : (B, n, 6) d1, d2, d3, M_dp, M_dq, M_dr
    inertia : (B, n, 6) AFC estimated inertia IN per channel x, y, z [kg], phi, theta, psi
        [kg m^2] (meaningful for AFC schemes only)
    clipped_rotors : (B,) count of rotor-samples whose omega^2 was negative and clipped
    probes : (B, n, k) controller state slots the controller asked to record; their names per
        run in ``probe_names[b]`` (built-in AFC schemes: IN_x ... IN_psi)
    """

    def __init__(
        self,
        t: np.ndarray,
        arrays: dict[str, np.ndarray],
        n_valid: np.ndarray,
        outcomes: list[Outcome],
        divergences: list[Divergence | None],
        scenarios: list[Scenario],
        engine: str,
        clipped_rotors: np.ndarray,
        probe_names: list[tuple[str, ...]] | None = None,
    ) -> None:
        self.t = t
        self.state = arrays["state"]
        self.reference = arrays["reference"]
        self.u = arrays["u"]
        self.rotor_speed = arrays["rotor_speed"]
        self.accel = arrays["accel"]
        self.disturbance = arrays["disturbance"]
        self.inertia = arrays["inertia"]
        self.n_valid = n_valid
        self.outcomes = outcomes
        self.divergences = divergences
        self.scenarios = scenarios
        self.engine = engine
        self.clipped_rotors = clipped_rotors
        #: Per run, the names of the controller's recorded state slots (``probes``).
        self.probe_names = probe_names or [()] * len(scenarios)
        self.probes = arrays.get("probes", np.zeros((*self.state.shape[:2], 0)))

    def __len__(self) -> int:
        return self.state.shape[0]

    def __repr__(self) -> str:
        done = sum(o is Outcome.COMPLETED for o in self.outcomes)
        return (
            f"SimulationResult(B={len(self)}, samples={self.t.size}, engine={self.engine!r},"
            f" completed={done}, diverged={len(self) - done})"
        )

    @property
    def sample_time(self) -> float:
        return float(self.t[1] - self.t[0]) if self.t.size > 1 else 0.0

    @property
    def completed(self) -> np.ndarray:
        """Boolean (B,): which runs completed."""
        return np.array([o is Outcome.COMPLETED for o in self.outcomes])

    def series(self, b: int = 0) -> dict[str, np.ndarray]:
        """The valid samples of run ``b`` as arrays keyed like the result attributes."""
        n = int(self.n_valid[b])
        return {
            "t": self.t[:n],
            "state": self.state[b, :n],
            "reference": self.reference[b, :n],
            "u": self.u[b, :n],
            "rotor_speed": self.rotor_speed[b, :n],
            "accel": self.accel[b, :n],
            "disturbance": self.disturbance[b, :n],
            "inertia": self.inertia[b, :n],
        }

    def jerk(self, b: int = 0) -> np.ndarray:
        """Body jerk of run ``b``, eq. (22), shape (n_valid, 6), by the scenario's method."""
        cfg = self.scenarios[b].metrics
        s = self.series(b)
        h = self.sample_time
        return _jerk(
            s["accel"], h, cfg.jerk_method, cfg.jerk_filter_hz, cfg.savgol_window,
            cfg.jerk_sample_time,
        )  # fmt: skip

    def to_dataframe(self, b: int = 0) -> pd.DataFrame:
        """Run ``b`` as a DataFrame with the stable :data:`COLUMNS`."""
        import pandas as pd

        s = self.series(b)
        j = self.jerk(b)
        cols = np.column_stack(
            [
                s["t"], s["state"], s["reference"], s["u"], s["accel"][:, :3], j[:, :3],
                s["accel"][:, 3:], s["rotor_speed"], s["disturbance"],
            ]
        )  # fmt: skip
        df = pd.DataFrame(cols, columns=list(COLUMNS))
        names = self.probe_names[b]
        n = int(self.n_valid[b])
        for i, name in enumerate(names):  # the controller's probes (AFC: IN_x ... IN_psi)
            df[name] = self.probes[b, :n, i]
        return df

    def metrics(self, b: int = 0) -> dict[str, Any]:
        """Outcome and per-axis metrics (x, y, z, psi) of run ``b``.

        Undefined values (a settling time never reached) are None. A diverged run carries no
        axis metrics, only where it stopped.
        """
        out: dict[str, Any] = {
            "scenario": self.scenarios[b].name,
            "scheme": self.scenarios[b].scheme,
            "outcome": self.outcomes[b].value,
            "clipped_rotor_samples": int(self.clipped_rotors[b]),
        }
        div = self.divergences[b]
        if div is not None:
            out["divergence"] = {
                "time": div.time,
                "state": dict(zip(STATE_NAMES, div.state, strict=True)),
            }
            out["axes"] = None
            return out
        s = self.series(b)
        x0 = self.scenarios[b].initial_state
        axes = {}
        for i, name in enumerate(METRIC_AXES):
            si = STATE_NAMES.index(name)
            acc = s["accel"][:, i] if i < 3 else s["accel"][:, 5]
            m = axis_metrics(s["t"], s["state"][:, si], s["reference"][:, i], acc, x0[si],
                             self.scenarios[b].metrics)  # fmt: skip
            axes[name] = {
                k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in m.items()
            }
        out["axes"] = axes
        return out
