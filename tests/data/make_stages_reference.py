"""Freeze reference outputs of the realistic stages: tests/data/stages_v1_reference.npz.

Produced by the scalar loop of commit 624f214 (before engine v3, the pipeline), the only
loop that ran the realistic stages then; the file records ``git describe --always --dirty``
of the generating checkout as ``engine_commit``. tests/test_stages_reference.py rebuilds
the same batches with :func:`batches` (the one copy of them) and requires today's engine,
with either kernel, to reproduce every stored array.

Regenerate, from the repository root (only for an intended, documented change of the
realistic stages' behaviour)::

    .venv/bin/python tests/data/make_stages_reference.py

Contents: for each stage combination ``c`` of :data:`COMBOS` and its schemes in
:data:`SCHEMES` (key ``{c}_{scheme}_*``, the scheme's dashes as underscores), a batch of
:data:`N_LANES` scenarios (their own seeds, initial states and disturbances), 2 s at
dt = 1 ms, ``simulate(..., save_every=50, kernel="scalar")``: ``state``, ``u``,
``rotor_speed``, ``aux`` (the stages' recorded columns), ``n_valid``, ``outcome`` (1
completed, 0 diverged) and the online metrics of ``simulate_metrics`` (``metrics``,
(B, 36), NaN where undefined).
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np

REFERENCE_FILE = Path(__file__).with_name("stages_v1_reference.npz")
COMBOS = ("imu", "rotors", "wind", "all")
#: Schemes per combination: AFC (it reads alpha' and T' from the stages) under each alone
#: and together; PID and the fuzzy PID-FLAFC (its step runs per lane) under all of them.
SCHEMES = {
    "imu": ("pid-afc",),
    "rotors": ("pid-afc",),
    "wind": ("pid-afc",),
    "all": ("pid", "pid-afc", "pid-flafc"),
}
N_LANES = 19  # two chunks of 8 and a padded one
DURATION = 2.0
SAVE_EVERY = 50

IMU = {
    "model": "imu",
    "accelerometer": {"noise_density": 4e-3, "bias": [0.05, -0.03, 0.08], "bias_walk": 1e-4,
                      "latency": 0.002, "filter_order": 2, "cutoff_hz": 40.0},
    "gyroscope": {"noise_density": 8.7e-5, "bias": [0.002, -0.001, 0.0015], "bias_walk": 1e-5,
                  "latency": 0.002, "filter_order": 1, "cutoff_hz": 80.0},
    "pose": {"position_noise": 0.001, "velocity_noise": 0.005, "attitude_noise": 0.002,
             "latency": 0.005},
    "afc_filter_order": 1,
    "afc_cutoff_hz": 30.0,
}  # fmt: skip
ROTORS = {"model": "rotors", "thrust_to_weight": 2.0, "tau": 0.03}
WIND = {"steady": [3.0, 0.0, 0.0], "turbulence": "moderate", "airspeed": 3.0,
        "altitude": 10.0, "gust": [{"amplitude": 2.0, "direction": [0, 1, 0], "start": 0.8,
                                     "duration": 0.5}]}  # fmt: skip


def batches() -> dict[str, list]:
    """``{combo_scheme: [Scenario, ...]}``: the frozen batches."""
    from quadafc import Scenario
    from quadafc.signals.disturbances import Pulse, Sine

    out = {}
    for combo in COMBOS:
        tables = {}
        if combo in ("imu", "all"):
            tables["sensors"] = IMU
        if combo in ("rotors", "all"):
            tables["actuators"] = ROTORS
        if combo in ("wind", "all"):
            tables["wind"] = WIND
        for scheme in SCHEMES[combo]:
            rng = np.random.default_rng(11)
            scns = []
            for i in range(N_LANES):
                x0 = np.zeros(12)
                x0[:3] = rng.normal(0.0, 0.3, 3)
                dist = [Sine(amplitude=rng.uniform(0.5, 1.5), frequency=rng.uniform(0.3, 1.5),
                             channels=("z", "phi")),
                        Pulse(amplitude=rng.uniform(-1, 1), period=0.9, width=30.0, start_time=0.2,
                              channels=("x",))]  # fmt: skip
                base = Scenario.from_dict({"scheme": scheme, **tables, "seed": 100 + i})
                scns.append(base.replace(duration=DURATION, initial_state=tuple(x0),
                                         disturbances=tuple(dist[: 1 + i % 2])))  # fmt: skip
            out[f"{combo}_{scheme.replace('-', '_')}"] = scns
    return out


def outputs(scns: list, kernel: str) -> dict[str, np.ndarray]:
    """The stored arrays of one batch run with ``kernel``."""
    from quadafc import simulate
    from quadafc.sim.engine import simulate_metrics

    r = simulate(scns, save_every=SAVE_EVERY, kernel=kernel)
    m = simulate_metrics(scns, kernel=kernel)
    return {
        "state": r.state,
        "u": r.u,
        "rotor_speed": r.rotor_speed,
        "aux": r.aux,
        "n_valid": np.asarray(r.n_valid),
        "outcome": np.array([o == "completed" for o in r.outcomes], dtype=np.int64),
        "metrics": _flat_metrics(m),
    }


def _flat_metrics(m: list) -> np.ndarray:
    """(B, 4 axes x 9 metrics), NaN where a metric is undefined or the run diverged."""
    axes, names = ("x", "y", "z", "psi"), None
    rows = []
    for one in m:
        table = one.get("axes") or {}
        names = names or (sorted(table["x"]) if table else None)
        rows.append([np.nan if not table or table[a][n] is None else float(table[a][n])
                     for a in axes for n in (names or [])])  # fmt: skip
    width = max(len(r) for r in rows)
    return np.array([r + [np.nan] * (width - len(r)) for r in rows], dtype=np.float64)


def main() -> None:
    arrays: dict[str, np.ndarray] = {}
    for key, scns in batches().items():
        for name, v in outputs(scns, "scalar").items():
            arrays[f"{key}_{name}"] = v
    commit = subprocess.run(["git", "describe", "--always", "--dirty"], capture_output=True,
                            text=True, check=False).stdout.strip()  # fmt: skip
    np.savez_compressed(REFERENCE_FILE, engine_commit=np.array(commit), **arrays)
    print(f"wrote {REFERENCE_FILE} ({len(arrays)} arrays, engine {commit})")


if __name__ == "__main__":
    main()
