"""Simulation results: time series for a batch of scenarios, outcomes and metrics."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from quadafc._layout import CHANNELS, STATE_NAMES
from quadafc.analysis.jerk import jerk as _jerk
from quadafc.analysis.metrics import (
    METRIC_NAMES,
    WINDOW_METRICS,
    WINDOW_SUFFIX,
    axis_metrics,
    window_metrics,
)
from quadafc.errors import ConfigError
from quadafc.vocabulary import TRACKED

if TYPE_CHECKING:
    import pandas as pd

    from quadafc.scenario import Scenario

__all__ = [
    "COLUMNS",
    "Divergence",
    "Outcome",
    "SimulationResult",
    "column_unit",
    "metrics_entries",
]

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

METRIC_AXES = TRACKED

_UNITS = {
    "t": "s", "x": "m", "y": "m", "z": "m", "phi": "rad", "theta": "rad", "psi": "rad",
    "x_dot": "m/s", "y_dot": "m/s", "z_dot": "m/s", "phi_dot": "rad/s", "theta_dot": "rad/s",
    "psi_dot": "rad/s", "x_ref": "m", "y_ref": "m", "z_ref": "m", "psi_ref": "rad",
    "U1": "N", "U2": "N", "U3": "N", "U4": "N m", "x_ddot": "m/s^2", "y_ddot": "m/s^2",
    "z_ddot": "m/s^2", "jerk_x": "m/s^3", "jerk_y": "m/s^3", "jerk_z": "m/s^3",
    "phi_ddot": "rad/s^2", "theta_ddot": "rad/s^2", "psi_ddot": "rad/s^2",
    "d_x": "m/s^2", "d_y": "m/s^2", "d_z": "m/s^2", "d_phi": "rad/s^2", "d_theta": "rad/s^2",
    "d_psi": "rad/s^2", "IN_x": "kg", "IN_y": "kg", "IN_z": "kg", "IN_phi": "kg m^2",
    "IN_theta": "kg m^2", "IN_psi": "kg m^2", "afc_alpha_x": "m/s^2", "afc_alpha_y": "m/s^2",
    "afc_alpha_z": "m/s^2", "afc_alpha_phi": "rad/s^2", "afc_alpha_theta": "rad/s^2",
    "afc_alpha_psi": "rad/s^2", "afc_u1": "N", "afc_u2": "N", "afc_u3": "N", "afc_u4": "N m",
}  # fmt: skip
_UNIT_PREFIXES = (("omega_cmd", "rad/s"), ("omega", "rad/s"), ("acc_meas_", "m/s^2"),
                  ("gyro_meas_", "rad/s"), ("wind_", "m/s"))  # fmt: skip


def column_unit(name: str) -> str:
    """The unit of a recorded column (:data:`COLUMNS`, the AFC probes, the realistic stages'
    columns); "" for a controller's own probe, whose unit quadafc cannot know."""
    if name in _UNITS:
        return _UNITS[name]
    return next((u for p, u in _UNIT_PREFIXES if name.startswith(p)), "")


#: Width of each recorded series (the last axis of ``SimulationResult``'s arrays).
SERIES_WIDTHS = {"state": 12, "reference": 4, "u": 4, "rotor_speed": 4, "accel": 6,
                 "disturbance": 6, "inertia": 6}  # fmt: skip


def empty_series(batch: int, samples: int, probes: int = 0, aux: int = 0) -> dict[str, np.ndarray]:
    """Zeroed recording arrays (batch, samples, width) for every series, the probes and the
    stages' columns."""
    out = {k: np.zeros((batch, samples, w)) for k, w in SERIES_WIDTHS.items()}
    out["probes"] = np.zeros((batch, samples, probes))
    out["aux"] = np.zeros((batch, samples, aux))
    return out


#: Every recorded array of a result, in the order they are sliced and thinned.
_KEYS = ("state", "reference", "u", "rotor_speed", "accel", "disturbance", "inertia", "probes",
         "aux")  # fmt: skip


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


def inertia_columns(controller: Any, probe_names: tuple[str, ...]) -> list[int] | None:
    """Where, among ``probe_names`` (the controller's probes, in order), the estimated
    inertia the controller declares sits: its ``inertia_probes`` (six probe names, x ...
    psi; the built-in AFC schemes' ``IN_x`` ... ``IN_psi``), recorded as
    ``SimulationResult.inertia``. None when it declares none."""
    names = tuple(getattr(controller, "inertia_probes", ()) or ())
    if not names:
        return None
    if len(names) != len(CHANNELS) or any(n not in probe_names for n in names):
        raise ConfigError("controller.inertia_probes", names,
                          f"{len(CHANNELS)} names among its probes {list(probe_names)} "
                          f"(the inertia of {', '.join(CHANNELS)})")  # fmt: skip
    return [probe_names.index(n) for n in names]


def outcomes_from(status, t_fail, bad) -> tuple[list[Outcome], list[Divergence | None]]:
    """Per-run outcomes and divergences from the engines' status codes (0 running or
    completed, else diverged), failure times [s] and failing states (B, 12)."""
    outcomes: list[Outcome] = []
    divs: list[Divergence | None] = []
    for i in range(len(status)):
        if status[i] != 0:
            outcomes.append(Outcome.DIVERGED)
            divs.append(Divergence(float(t_fail[i]), tuple(float(v) for v in bad[i])))
        else:
            outcomes.append(Outcome.COMPLETED)
            divs.append(None)
    return outcomes, divs


class SimulationResult:
    """Time series of a batch of B runs sampled at ``t`` (n samples).

    Arrays have shape (B, n, k). For a diverged run only the first ``n_valid[b]`` samples
    are valid; later rows are zero padding (never NaN) and :meth:`to_dataframe`,
    :meth:`metrics` and :meth:`series` drop them. ``outcomes[b]`` says how each run ended.

    ``len(result)`` is B; ``result[i]`` is run i as a one-run result (views of the arrays);
    :meth:`metrics_frame` holds every run's metrics in one table. Methods that read one run
    take its index ``b``; on a batch they refuse to guess it (:class:`ConfigError` naming
    ``b``), except :meth:`to_dataframe`, which then returns every run.

    Metrics come from the engine, computed at every plant step whatever ``save_every``
    (docs/metrics.md); :meth:`series_metrics` recomputes them from the recorded series.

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
    aux : (B, n, k) the columns the realistic stages record (commanded rotor speeds, sensor
        readings, what AFC used, wind: docs/scenarios.md); their names per run in
        ``aux_names[b]``, empty for the paper's ideal stages
    saturation : (B, 4) control samples each rotor spent at a speed limit (the rotors
        actuator model; zero otherwise)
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
        metrics: list[dict[str, Any] | None] | None = None,
        aux_names: list[tuple[str, ...]] | None = None,
        saturation: np.ndarray | None = None,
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
        self.aux = arrays.get("aux", np.zeros((*self.state.shape[:2], 0)))
        #: Per run, the names of the stages' recorded columns (``aux``).
        self.aux_names = aux_names or [()] * len(scenarios)
        b = len(scenarios)
        self.saturation = saturation if saturation is not None else np.zeros((b, 4), np.int64)
        #: Per run, the full-rate metrics the engine computed ({"axes", "window"}, NaN for
        #: undefined), or None (diverged, or not computed: :meth:`metrics` then falls back
        #: on :meth:`series_metrics`).
        self.run_metrics: list[dict[str, Any] | None] = metrics or [None] * len(scenarios)

    def __len__(self) -> int:
        return self.state.shape[0]

    def __getitem__(self, i: int) -> SimulationResult:
        """Run ``i`` (negative counts from the end) as a one-run result; its arrays are views."""
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)):
            raise TypeError(f"a SimulationResult is indexed by a run number, not {i!r}")
        b = len(self)
        if not -b <= i < b:
            raise IndexError(f"run {i} of a batch of {b}")
        i = int(i) % b
        sl = slice(i, i + 1)
        arrays = {k: getattr(self, k)[sl] for k in _KEYS}
        return SimulationResult(
            self.t, arrays, self.n_valid[sl], self.outcomes[sl], self.divergences[sl],
            self.scenarios[sl], self.engine, self.clipped_rotors[sl], self.probe_names[sl],
            self.run_metrics[sl], self.aux_names[sl], self.saturation[sl],
        )  # fmt: skip

    def _run(self, b: int | None, method: str) -> int:
        if b is None:
            if len(self) != 1:
                raise ConfigError(
                    "b", None,
                    f"a run index 0..{len(self) - 1} for {method}() on a batch of {len(self)}"
                    " (result[i] is run i; metrics_frame() holds every run's metrics)",
                )  # fmt: skip
            return 0
        if (
            isinstance(b, bool)
            or not isinstance(b, (int, np.integer))
            or not (-len(self) <= b < len(self))
        ):
            raise ConfigError("b", b, f"a run index 0..{len(self) - 1}")
        return int(b) % len(self)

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

    def series(self, b: int | None = None) -> dict[str, np.ndarray]:
        """The valid samples of run ``b`` as arrays keyed like the result attributes."""
        b = self._run(b, "series")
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

    def jerk(self, b: int | None = None) -> np.ndarray:
        """Body jerk of run ``b``, eq. (22), shape (n_valid, 6), by the scenario's method, from
        the recorded samples (with ``save_every`` > 1: differences over the recording step)."""
        b = self._run(b, "jerk")
        cfg = self.scenarios[b].metrics
        s = self.series(b)
        h = self.sample_time
        return _jerk(
            s["accel"], h, cfg.jerk_method, cfg.jerk_filter_hz, cfg.savgol_window,
            cfg.jerk_sample_time, cfg.jerk_filter_type, cfg.jerk_decimation,
        )  # fmt: skip

    def to_dataframe(self, b: int | None = None) -> pd.DataFrame:
        """Run ``b`` as a DataFrame with the stable :data:`COLUMNS` (then the controller's
        probes). Without ``b``: the one run of a single-run result; for a batch, every run
        one after the other, led by the columns ``run`` (index) and ``scenario`` (name)."""
        import pandas as pd

        if b is None and len(self) > 1:
            frames = []
            for i in range(len(self)):
                df = self._frame(i)
                df.insert(0, "scenario", self.scenarios[i].name)
                df.insert(0, "run", i)
                frames.append(df)
            return pd.concat(frames, ignore_index=True)
        return self._frame(self._run(b, "to_dataframe"))

    def _frame(self, b: int) -> pd.DataFrame:
        import pandas as pd

        return pd.DataFrame(self.columns(b))

    def columns(self, b: int | None = None) -> dict[str, np.ndarray]:
        """Run ``b``'s columns in :meth:`to_dataframe`'s order, as NumPy arrays (what
        ``timeseries.csv`` holds; no pandas needed)."""
        b = self._run(b, "columns")
        s = self.series(b)
        j = self.jerk(b)
        cols = np.column_stack(
            [
                s["t"], s["state"], s["reference"], s["u"], s["accel"][:, :3], j[:, :3],
                s["accel"][:, 3:], s["rotor_speed"], s["disturbance"],
            ]
        )  # fmt: skip
        out = {name: cols[:, i] for i, name in enumerate(COLUMNS)}
        n = int(self.n_valid[b])
        for i, name in enumerate(self.probe_names[b]):  # the controller's probes (AFC: IN_*)
            out[name] = self.probes[b, :n, i]
        for i, name in enumerate(self.aux_names[b]):  # the realistic stages' columns
            out[name] = self.aux[b, :n, i]
        return out

    def metrics(self, b: int | None = None) -> dict[str, Any]:
        """Outcome and per-axis metrics (x, y, z, psi) of run ``b``.

        ``axes`` holds the whole-run metrics; with a metrics window
        (``MetricsConfig.window``), ``window`` holds ``start``, ``end`` [s] and the windowed
        error and jerk metrics per axis. All are computed at the full simulation rate, not
        from the recorded samples. Undefined values (a settling time never reached) are
        None. A diverged run carries no axis metrics, only where it stopped.

        With an estimator (``[estimator]``), ``estimation`` holds the RMS of the estimate's
        error against the true state per state and, for the EKF, the mean NEES (9 degrees
        of freedom) and NIS, over the recorded samples (every ``save_every``-th step).
        """
        b = self._run(b, "metrics")
        return self._report(b, lambda: self.run_metrics[b] or self._series_metrics(b))

    def series_metrics(self, b: int | None = None) -> dict[str, Any]:
        """The metrics of run ``b`` recomputed offline from its recorded series
        (:func:`~quadafc.analysis.metrics.axis_metrics`, ``window_metrics``), in the form
        :meth:`metrics` returns: the oracle of the engine's online metrics. Needs every plant
        step recorded (``save_every = 1``); ConfigError naming ``save_every`` otherwise."""
        b = self._run(b, "series_metrics")
        return self._report(b, lambda: self._series_metrics(b))

    def _report(self, b: int, values: Any) -> dict[str, Any]:
        scn = self.scenarios[b]
        out: dict[str, Any] = {
            "scenario": scn.name,
            "scheme": scn.scheme,
            "outcome": self.outcomes[b].value,
            "clipped_rotor_samples": int(self.clipped_rotors[b]),
        }
        if scn.actuators.enabled:  # per rotor, control samples at a speed limit
            out["saturated_rotor_samples"] = [int(v) for v in self.saturation[b]]
        div = self.divergences[b]
        if div is not None:
            out["divergence"] = {
                "time": div.time,
                "state": dict(zip(STATE_NAMES, div.state, strict=True)),
            }
            out["axes"] = None
            return out
        out.update(metrics_entries(scn, values()))
        est = self._estimation(b)
        if est is not None:
            out["estimation"] = est
        return out

    def _estimation(self, b: int) -> dict[str, Any] | None:
        """The estimator's accuracy over run ``b``'s recorded samples: the RMS of the
        estimate's error against the true state per state, and the EKF's mean NEES and NIS
        (None without an estimator or recorded samples)."""
        names = list(self.aux_names[b])
        n = int(self.n_valid[b])
        if "est_x" not in names or n == 0:
            return None
        cols = [names.index(f"est_{s}") for s in STATE_NAMES]
        err = self.aux[b, :n][:, cols] - self.state[b, :n]
        out: dict[str, Any] = {
            "samples": n,
            "rms_error": {s: float(v) for s, v in
                          zip(STATE_NAMES, np.sqrt(np.mean(err * err, axis=0)), strict=True)},
        }  # fmt: skip
        if "est_nees" in names:
            out["nees_mean"] = float(self.aux[b, :n, names.index("est_nees")].mean())
            upd = self.aux[b, :n, names.index("est_update")] == 1.0
            nis = self.aux[b, :n, names.index("est_nis")][upd]
            out["nis_mean"] = float(nis.mean()) if nis.size else None
        return out

    def _series_metrics(self, b: int) -> dict[str, Any]:
        scn = self.scenarios[b]
        if self.t.size > 1 and abs(self.sample_time - scn.dt) > 1e-9 * scn.dt:
            raise ConfigError(
                "save_every", round(self.sample_time / scn.dt),
                "1 for metrics from the recorded series (simulate computes them at every "
                "plant step whatever save_every)",
            )  # fmt: skip
        s = self.series(b)
        x0 = scn.initial_state
        axes, win = {}, {}
        for i, name in enumerate(METRIC_AXES):
            si = STATE_NAMES.index(name)
            acc = s["accel"][:, i] if i < 3 else s["accel"][:, 5]
            args = (s["t"], s["state"][:, si], s["reference"][:, i], acc)
            axes[name] = axis_metrics(*args, x0[si], scn.metrics)
            win[name] = window_metrics(*args, scn.metrics)
        return {"axes": axes, "window": win if scn.metrics.window is not None else None}

    def metrics_frame(self) -> pd.DataFrame:
        """Every run's metrics as one long table: one row per run and axis (x, y, z, psi),
        columns ``run, scenario, scheme, outcome, divergence_time, clipped_rotor_samples,
        axis``, the metrics (:data:`~quadafc.analysis.metrics.METRIC_NAMES`), then, when any
        run has a metrics window, ``window_start, window_end`` and the windowed metrics
        ``<name>_window``. Units: :data:`~quadafc.analysis.metrics.METRIC_UNITS`. Undefined
        values, and every metric of a diverged run, are NaN."""
        import pandas as pd

        windowed = any(s.metrics.window is not None for s in self.scenarios)
        rows = []
        for b in range(len(self)):
            m = self.metrics(b)
            div = m.get("divergence")
            w = m.get("window")
            for axis in METRIC_AXES:
                row: dict[str, Any] = {
                    "run": b, "scenario": m["scenario"], "scheme": m["scheme"],
                    "outcome": m["outcome"],
                    "divergence_time": div["time"] if div else math.nan,
                    "clipped_rotor_samples": m["clipped_rotor_samples"], "axis": axis,
                }  # fmt: skip
                vals = (m["axes"] or {}).get(axis) or {}
                row.update({k: _nan(vals.get(k)) for k in METRIC_NAMES})
                if windowed:
                    wv = (w["axes"] or {}).get(axis, {}) if w and m["axes"] else {}
                    row["window_start"] = w["start"] if w else math.nan
                    row["window_end"] = w["end"] if w else math.nan
                    row.update({k + WINDOW_SUFFIX: _nan(wv.get(k)) for k in WINDOW_METRICS})
                rows.append(row)
        return pd.DataFrame(rows)

    def thinned(self, every: int) -> SimulationResult:
        """Every ``every``-th sample of this result (a full-rate recording), with the
        metrics it carries: what the engines return for ``save_every = every``."""
        if every == 1:
            return self
        dt = self.sample_time
        n = (self.t.size - 1) // every + 1
        t = np.arange(n, dtype=np.float64) * (every * dt)
        arrays = {k: np.ascontiguousarray(getattr(self, k)[:, ::every]) for k in _KEYS}
        n_valid = -(-self.n_valid // every)
        return SimulationResult(t, arrays, n_valid, self.outcomes, self.divergences,
                                self.scenarios, self.engine, self.clipped_rotors,
                                self.probe_names, self.run_metrics, self.aux_names,
                                self.saturation)  # fmt: skip


def metrics_entries(scenario: Scenario, values: dict[str, Any]) -> dict[str, Any]:
    """The ``axes`` (and, with a metrics window, ``window``) entries of a completed run's
    metrics from its values ``{"axes", "window"}``."""
    out: dict[str, Any] = {"axes": _nones(values["axes"])}
    if scenario.metrics.window is not None:
        t0, t1 = scenario.metrics.window
        out["window"] = {"start": t0, "end": min(t1, scenario.n_steps * scenario.dt),
                         "axes": _nones(values["window"])}  # fmt: skip
    return out


def _nan(v: Any) -> float:
    return math.nan if v is None else v


def _nones(axes: dict[str, dict[str, float]] | None) -> dict[str, dict[str, Any]] | None:
    """NaN (an event that never happened) as None, for JSON."""
    if axes is None:
        return None
    return {
        a: {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in m.items()}
        for a, m in axes.items()
    }
