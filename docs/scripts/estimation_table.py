"""Print the estimator table of docs/paper-notes.md: PID and PID-AFC in the realism study's
typical setting (MEMS IMU with 5 ms latency, 30 ms motors, thrust-to-weight 2, moderate
turbulence; the paper's sine, 20 s, metrics from 5 s), the controller reading

- the pose sensor as it is, perfect and every sample (the realism study's typical row);
- a 100 Hz motion capture (1 mm, 2 mrad, 1 cm/s, 5 ms latency) as it is (no estimator),
  through the complementary filter, through the EKF;
- a 10 Hz GNSS-like fix (2 cm, 5 cm/s, 50 ms latency, no attitude) through the EKF.

Five seeds each; mean over the seeds (min-max in brackets for the z error and jerk).
AFC's alpha' comes from the accelerometer in every row but the one that says otherwise
(``sensors.afc_accel = "estimator"``: the EKF's acceleration, R (f - b_a) - g e_z).
Run: .venv/bin/python docs/scripts/estimation_table.py"""

from __future__ import annotations

import numpy as np

from quadafc import simulate
from quadafc.model.estimator import EstimatorConfig
from quadafc.model.sensors import SensorConfig
from quadafc.study.realism import TYPICAL, RealismConfig, build

SEEDS = range(1, 6)
SCHEMES = ("pid", "pid-afc")
MOCAP = {"position_noise": 1e-3, "attitude_noise": 2e-3, "velocity_noise": 1e-2,
         "rate_hz": 100.0, "latency": 0.005}  # fmt: skip
GNSS = {"position_noise": 0.02, "attitude_noise": 0.0, "velocity_noise": 0.05, "rate_hz": 10.0,
        "latency": 0.05}  # fmt: skip
ROWS = (
    ("perfect pose, every sample, none", {}, None),
    ("motion capture 100 Hz, none", MOCAP, None),
    ("motion capture 100 Hz, complementary", MOCAP, {"model": "complementary"}),
    ("motion capture 100 Hz, EKF", MOCAP, {"model": "ekf"}),
    (
        "motion capture 100 Hz, EKF, AFC's alpha' from the EKF",
        {**MOCAP, "afc_accel": "estimator"},
        {"model": "ekf"},
    ),
    ("GNSS 10 Hz, no attitude, EKF", GNSS, {"model": "ekf", "use_attitude": False}),
)
COLUMNS = ("x_dot", "y_dot", "z_dot")


def spec_for(pose: dict) -> dict:
    spec = {k: (dict(v) if isinstance(v, dict) else v) for k, v in TYPICAL.items()}
    pose = {k: v for k, v in pose.items() if k != "afc_accel"}
    if pose:
        spec["sensors"] = {**spec["sensors"], "pose": pose}
    return spec


def main() -> None:
    cfg = RealismConfig()
    print(
        "| pose, estimator | scheme | z RMS from 5 s, m | x RMS, m | z RMS jerk, m/s^3 "
        "| estimate's position error RMS, m | attitude error RMS, mrad |"
    )
    print("|---|---|---|---|---|---|---|")
    for label, pose, est in ROWS:
        for scheme in SCHEMES:
            base = cfg.base(scheme)
            scns = []
            for seed in SEEDS:
                s = build(base, spec_for(pose), seed)
                if est is not None:  # the sensors' afc_accel and the estimator at once
                    sensors = {
                        **s.sensors.to_dict(),
                        "afc_accel": pose.get("afc_accel", "accelerometer"),
                    }
                    s = s.replace(sensors=SensorConfig.from_dict(sensors),
                                  estimator=EstimatorConfig(**est))  # fmt: skip
                scns.append(s)
            r = simulate(scns, save_every=cfg.save_every, metrics=True)
            z, x, jerk, pos, att = [], [], [], [], []
            for b in range(len(scns)):
                m = r.metrics(b)
                if m.get("window") is None:
                    z.append(np.nan)
                    continue
                w = m["window"]["axes"]
                z.append(w["z"]["rms_error"])
                x.append(w["x"]["rms_error"])
                jerk.append(w["z"]["rms_jerk"])
                if est is not None:
                    names = list(r.aux_names[b])
                    sel = r.t >= cfg.transient
                    cols = [names.index(f"est_{n}") for n in ("x", "y", "z")]
                    e = r.aux[b][sel][:, cols] - r.state[b, sel, :3]
                    pos.append(float(np.sqrt((e**2).sum(axis=1).mean())))
                    cols = [names.index(f"est_{n}") for n in ("phi", "theta", "psi")]
                    e = r.aux[b][sel][:, cols] - r.state[b, sel, 3:6]
                    att.append(1e3 * float(np.sqrt((e**2).sum(axis=1).mean())))
            done = sum(o.value == "completed" for o in r.outcomes)
            if done < len(scns):
                print(f"| {label} | {scheme} | {len(scns) - done} of {len(scns)} diverged |"
                      " | | | |")  # fmt: skip
                continue
            est_cells = (f"{np.mean(pos):.2g}", f"{np.mean(att):.2g}") if pos else ("-", "-")
            print(f"| {label} | {scheme} | {np.mean(z):.4f} ({min(z):.4f}-{max(z):.4f}) "
                  f"| {np.mean(x):.4f} | {np.mean(jerk):.3g} ({min(jerk):.3g}-{max(jerk):.3g}) "
                  f"| {est_cells[0]} | {est_cells[1]} |")  # fmt: skip


if __name__ == "__main__":
    main()
