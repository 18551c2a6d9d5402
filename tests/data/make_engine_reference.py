"""Freeze reference outputs of the simulation engine: tests/data/engine_v1_reference.npz.

Produced by the engine of commit fc62dc9 (``git rev-parse HEAD`` of the worktree it was
generated in, fc62dc99141b...; the file also records ``git describe --always --dirty`` of
the generating checkout as ``engine_commit``).
tests/test_engine_reference.py rebuilds the same scenarios with the builders below (the one
copy of them: the test imports this file) and requires today's engine to reproduce every
stored array to 1e-12 relative.

Regenerate, from the repository root::

    .venv/bin/python tests/data/make_engine_reference.py

Regenerating is only legitimate when a change of the engine's behaviour is intended and
documented (in the commit message, and in the docs where it changes documented numbers):
the file is the proof that an engine rewrite changed nothing, and rewriting it to match new
numbers throws that proof away. Update the commit named above when you do.

Contents, besides ``engine_commit``, ``metric_keys`` (the metric columns) and
``outcome_labels`` (the outcome codes' meaning):

* ``study_*``: the paper study's 17 runs (``quadafc.study.paper._scenarios(StudyConfig())``)
  in one batch, ``simulate(scns, save_every=1)``, 20 s at dt = 1 ms. Time series every 50th
  sample (``[:, ::50]``, 401 samples of 20001); the final state at full precision; outcome
  codes (:data:`OUTCOME_CODES`), clipped rotor samples, valid sample counts, the divergence
  time and state (NaN for completed runs), and ``result.metrics(b)`` flattened into
  ``study_metrics`` (B, 36), columns ``metric_keys`` ("axis.metric"), NaN where None or
  where a run diverged.
* ``sweep_*``: 50 perturbed scenarios (:func:`draw_sweep_parameters`, seed
  :data:`SWEEP_SEED`, columns :data:`SWEEP_PARAMETERS`) under every scheme of
  the paper's six schemes (scheme-major: run ``s * 50 + i`` is scheme ``s``,
  draw ``i``), 10 s, one batch of 300 through ``simulate(scns, save_every=500)``: the state
  every 500th sample (21 samples; recorded at that rate rather than sliced from a
  ``save_every=1`` run, which would need 1 GB), the final state, U and estimated inertia
  at the final sample (zero padding for a diverged run, whose divergence time and state
  are stored too), outcomes, clipped rotor samples; and the online metrics of one batch
  through ``simulate_metrics(scns)`` flattened like the study's.
"""

from __future__ import annotations

import math
import subprocess
from pathlib import Path
from typing import Any

import numpy as np

from quadafc import Scenario, Sine, StepReference, simulate
from quadafc.sim.engine import simulate_metrics
from quadafc.study.paper import StudyConfig, _scenarios

#: The paper's six schemes, in the registry's order at fc62dc9.
SCHEMES = ("pid", "pid-afc", "pid-ilafc", "pid-flafc", "st-fpid", "st-fpid-afc")

HERE = Path(__file__).resolve().parent
REFERENCE_FILE = HERE / "engine_v1_reference.npz"

#: Outcome string -> stored code.
OUTCOME_CODES = {"completed": 0, "diverged": 1}
METRIC_AXES = ("x", "y", "z", "psi")
METRIC_NAMES = (
    "settling_time", "peak_time", "overshoot", "rise_time", "steady_state_error",
    "rms_error", "iae", "ise", "rms_jerk",
)  # fmt: skip
METRIC_KEYS = tuple(f"{a}.{m}" for a in METRIC_AXES for m in METRIC_NAMES)

STUDY_EVERY = 50  # study time series are stored every 50th sample
STUDY_SERIES = ("state", "u", "accel", "rotor_speed", "inertia", "reference", "disturbance")

SWEEP_SEED = 20261215
SWEEP_SAMPLES = 50
SWEEP_DURATION = 10.0  # s
SWEEP_EVERY = 500  # sweep states are recorded every 500th sample
SWEEP_CHANNELS = ("z", "phi", "theta")
#: Columns of ``sweep_parameters``, drawn in this order for each scenario: (name, low, high).
SWEEP_PARAMETERS: tuple[tuple[str, float, float], ...] = (
    ("mass_factor", 0.8, 1.2),
    ("ixx_factor", 0.8, 1.2),
    ("iyy_factor", 0.8, 1.2),
    ("sine_amplitude", 0.5, 1.5),
    ("sine_frequency_hz", 0.5, 2.0),
    ("reference_x", 0.5, 1.5),
    ("reference_y", 0.5, 1.5),
    ("reference_z", 0.5, 1.5),
)

#: Stored for information, not compared by the test.
META_KEYS = ("engine_commit",)


# --- scenario builders (the test imports these) ------------------------------------------


def study_scenarios() -> tuple[list[Scenario], list[str]]:
    """The paper study's 17 scenarios and their names."""
    return _scenarios(StudyConfig())


def draw_sweep_parameters(seed: int = SWEEP_SEED, samples: int = SWEEP_SAMPLES) -> np.ndarray:
    """(samples, len(SWEEP_PARAMETERS)) uniform draws, one row per scenario, from
    ``numpy.random.default_rng(seed)`` in row-major order."""
    rng = np.random.default_rng(seed)
    return np.array(
        [[float(rng.uniform(lo, hi)) for _, lo, hi in SWEEP_PARAMETERS] for _ in range(samples)]
    )


def sweep_scenarios(params: np.ndarray) -> list[Scenario]:
    """Every scheme under every row of ``params`` (scheme-major), rebuilt from the values
    alone. Only the vehicle changes: the controllers take their model from it as the
    default scenario does."""
    names = [p[0] for p in SWEEP_PARAMETERS]
    base = Scenario(duration=SWEEP_DURATION)
    out = []
    for scheme in SCHEMES:
        for i, row in enumerate(params):
            p = dict(zip(names, (float(v) for v in row), strict=True))
            v = base.vehicle
            vehicle = v.replace(
                mass=v.mass * p["mass_factor"],
                ixx=v.ixx * p["ixx_factor"],
                iyy=v.iyy * p["iyy_factor"],
            )
            sine = Sine(
                amplitude=p["sine_amplitude"],
                frequency=p["sine_frequency_hz"],
                unit="Hz",
                channels=SWEEP_CHANNELS,
            )
            ref = StepReference(x=p["reference_x"], y=p["reference_y"], z=p["reference_z"])
            out.append(
                base.replace(
                    scheme=scheme,
                    vehicle=vehicle,
                    disturbances=(sine,),
                    reference=ref,
                    name=f"{scheme}_{i:02d}",
                )
            )
    return out


# --- flattening ---------------------------------------------------------------------------


def flatten_metrics(metrics: list[dict[str, Any]]) -> np.ndarray:
    """(B, len(METRIC_KEYS)) from metric dicts; NaN where a value is None or the run has no
    axis metrics (diverged). A metric set other than METRIC_KEYS is an error."""
    out = np.full((len(metrics), len(METRIC_KEYS)), np.nan)
    for b, m in enumerate(metrics):
        axes = m["axes"]
        if axes is None:
            continue
        keys = {f"{a}.{k}" for a, d in axes.items() for k in d}
        if keys != set(METRIC_KEYS):
            raise ValueError(
                f"run {b}: metric keys changed: missing {sorted(set(METRIC_KEYS) - keys)},"
                f" new {sorted(keys - set(METRIC_KEYS))}"
            )
        for j, key in enumerate(METRIC_KEYS):
            a, k = key.split(".")
            v = axes[a][k]
            out[b, j] = math.nan if v is None else float(v)
    return out


def _outcomes(metrics: list[dict[str, Any]]) -> np.ndarray:
    return np.array([OUTCOME_CODES[m["outcome"]] for m in metrics], dtype=np.int8)


def _divergence_time(metrics: list[dict[str, Any]]) -> np.ndarray:
    return np.array([m["divergence"]["time"] if "divergence" in m else math.nan for m in metrics])


# --- the reference arrays ------------------------------------------------------------------


def study_arrays() -> dict[str, np.ndarray]:
    """The study's arrays, keyed as stored."""
    scns, names = study_scenarios()
    r = simulate(scns, save_every=1)
    out: dict[str, np.ndarray] = {"study_names": np.array(names)}
    out["study_t"] = r.t[::STUDY_EVERY].copy()
    for key in STUDY_SERIES:
        out[f"study_{key}"] = np.ascontiguousarray(getattr(r, key)[:, ::STUDY_EVERY])
    out["study_final_state"] = r.state[:, -1].copy()
    out["study_clipped_rotors"] = np.asarray(r.clipped_rotors, dtype=np.int64)
    out["study_n_valid"] = np.asarray(r.n_valid, dtype=np.int64)
    metrics = [r.metrics(b) for b in range(len(scns))]
    out["study_outcome"] = _outcomes(metrics)
    out["study_divergence_time"] = _divergence_time(metrics)
    out["study_divergence_state"] = np.array(
        [
            list(m["divergence"]["state"].values()) if "divergence" in m else [math.nan] * 12
            for m in metrics
        ]
    )
    out["study_metrics"] = flatten_metrics(metrics)
    out["study_metric_clipped_rotors"] = np.array(
        [m["clipped_rotor_samples"] for m in metrics], dtype=np.int64
    )
    return out


def sweep_arrays(params: np.ndarray) -> dict[str, np.ndarray]:
    """The sweep's arrays for the drawn ``params``, keyed as stored."""
    scns = sweep_scenarios(params)
    r = simulate(scns, save_every=SWEEP_EVERY)
    out: dict[str, np.ndarray] = {
        "sweep_seed": np.array(SWEEP_SEED, dtype=np.int64),
        "sweep_parameters": np.asarray(params, dtype=np.float64),
        "sweep_parameter_names": np.array([p[0] for p in SWEEP_PARAMETERS]),
        "sweep_names": np.array([s.name for s in scns]),
        "sweep_schemes": np.array([s.scheme for s in scns]),
        "sweep_t": r.t.copy(),
        "sweep_state": r.state.copy(),
        "sweep_final_state": r.state[:, -1].copy(),
        "sweep_u_final": r.u[:, -1].copy(),
        "sweep_inertia_final": r.inertia[:, -1].copy(),
        "sweep_outcome": np.array([OUTCOME_CODES[o.value] for o in r.outcomes], dtype=np.int8),
        "sweep_clipped_rotors": np.asarray(r.clipped_rotors, dtype=np.int64),
        "sweep_n_valid": np.asarray(r.n_valid, dtype=np.int64),
        "sweep_divergence_time": np.array(
            [math.nan if d is None else d.time for d in r.divergences]
        ),
        "sweep_divergence_state": np.array(
            [[math.nan] * 12 if d is None else list(d.state) for d in r.divergences]
        ),
    }
    online = simulate_metrics(scns)
    out["sweep_online_outcome"] = _outcomes(online)
    out["sweep_online_clipped_rotors"] = np.array(
        [m["clipped_rotor_samples"] for m in online], dtype=np.int64
    )
    out["sweep_online_divergence_time"] = _divergence_time(online)
    out["sweep_online_metrics"] = flatten_metrics(online)
    return out


def reference_arrays(params: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Everything the reference file holds except :data:`META_KEYS`."""
    if params is None:
        params = draw_sweep_parameters()
    out = study_arrays()
    out.update(sweep_arrays(params))
    out["metric_keys"] = np.array(METRIC_KEYS)
    out["outcome_labels"] = np.array(list(OUTCOME_CODES))
    return out


def _commit() -> str:
    try:
        return subprocess.run(
            ["git", "describe", "--always", "--dirty", "--abbrev=12"],
            cwd=HERE,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main() -> None:
    arrays = reference_arrays()
    np.savez_compressed(REFERENCE_FILE, engine_commit=np.array(_commit()), **arrays)
    size = REFERENCE_FILE.stat().st_size
    print(f"wrote {REFERENCE_FILE} ({size / 1e6:.2f} MB, {len(arrays) + 1} arrays)")
    for label, key in (("study", "study_outcome"), ("sweep", "sweep_outcome")):
        names = arrays[f"{label}_names"]
        bad = names[arrays[key] != OUTCOME_CODES["completed"]]
        print(f"{label}: {len(names)} runs, {len(bad)} diverged", *bad)


if __name__ == "__main__":
    main()
