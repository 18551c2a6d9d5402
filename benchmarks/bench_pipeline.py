"""Engine v3 (the pipeline): the stages and schemes in the lane kernel, as ratios of one run.

Usage: ``make bench`` (or ``python benchmarks/bench_pipeline.py [--quick]``).

Every figure is the best of a few repetitions after a warm-up call that compiles (or loads
from the disk cache); absolute speeds on a shared machine drift 2-3x between days, so the
rows that matter are the ratios, each against a baseline measured in the same run:

- ``examples/realistic.toml`` (PID-AFC with every realistic stage), the IMU and pose sensor
  alone, the rotors alone, the wind alone: metrics only, B lanes, against the ideal stages'
  PID-AFC;
- PID-FLAFC, ST-FPID, ST-FPID-AFC against PID, metrics only, B lanes;
- a sweep-like batch (every lane its own mass and disturbance phase, so no chunk shares
  its disturbance) against the same batch with one scenario repeated (chunks share it);
- the estimators (``[estimator]``) with the realistic scenario's IMU and a 100 Hz motion
  capture, against the ideal stages' PID-AFC (the EKF with its default 10 ms covariance
  period and with the covariance predicted at every sample), and each estimator stage's own
  cost per vehicle-step: the difference of the time per step with it and without it.
"""

from __future__ import annotations

import argparse
import dataclasses
import os

from bench_engine import best_of

from quadafc import Scenario
from quadafc.model.estimator import EstimatorConfig
from quadafc.model.sensors import SensorConfig
from quadafc.sim.engine import simulate_metrics

EXAMPLES = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "examples")


def rate(batch: list[Scenario], reps: int) -> float:
    """Vehicle-seconds simulated per wall-second, metrics only (lane kernel: auto)."""
    simulate_metrics(batch[:16])  # compile or load, and warm up
    t = best_of(lambda: simulate_metrics(batch), reps)
    return len(batch) * batch[0].duration / t


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="B = 200, 2 s runs, one repetition")
    args = ap.parse_args()
    b, duration, reps = (200, 2.0, 1) if args.quick else (1000, 5.0, 2)

    real = Scenario.from_toml(os.path.join(EXAMPLES, "realistic.toml")).replace(duration=duration)
    ideal = Scenario(scheme=real.scheme, disturbances=real.disturbances, duration=duration)
    rows = []
    base = rate([ideal.replace(seed=i) for i in range(b)], reps)
    rows.append(("PID-AFC, ideal stages (baseline)", base, 1.0, ""))
    for label, scn, target in (
        ("IMU and pose sensor", ideal.replace(sensors=real.sensors), ">= 0.7"),
        ("rotors", ideal.replace(actuators=real.actuators), ""),
        ("wind", ideal.replace(wind=real.wind), ""),
        ("all of examples/realistic.toml", real, ">= 0.6"),
    ):
        r = rate([scn.replace(seed=i) for i in range(b)], reps)
        rows.append((f"PID-AFC, {label}", r, r / base, target))

    mocap = real.sensors.to_dict()
    mocap["pose"] = {**mocap["pose"], "position_noise": 1e-3, "attitude_noise": 2e-3,
                     "velocity_noise": 1e-2, "rate_hz": 100.0}  # fmt: skip
    aided = ideal.replace(sensors=SensorConfig.from_dict(mocap))
    r_none = rate([aided.replace(seed=i) for i in range(b)], reps)
    rows.append(("PID-AFC, IMU and 100 Hz motion capture", r_none, r_none / base, ""))
    steps = 1.0 / ideal.control_sample_time  # control samples per vehicle-second
    costs = []
    for label, est, target in (
        ("complementary", EstimatorConfig(model="complementary"), ""),
        ("ekf", EstimatorConfig(model="ekf"), ">= 0.35"),
        ("ekf, covariance every sample", EstimatorConfig(model="ekf", covariance_period=0.0), ""),
    ):
        scn = aided.replace(estimator=est)
        r = rate([scn.replace(seed=i) for i in range(b)], reps)
        rows.append((f"PID-AFC, IMU, motion capture, {label}", r, r / base, target))
        costs.append((label, (1.0 / r - 1.0 / r_none) / steps * 1e9))

    pid = Scenario(scheme="pid", disturbances=real.disturbances, duration=duration)
    pid_rate = rate([pid] * b, reps)
    rows.append(("PID, ideal (baseline)", pid_rate, 1.0, ""))
    for scheme in ("pid-flafc", "st-fpid", "st-fpid-afc"):
        r = rate([pid.replace(scheme=scheme)] * b, reps)
        rows.append((scheme, r, r / pid_rate, ">= 0.6"))

    own = []
    for i in range(b):
        d = real.disturbances[0]
        own.append(pid.replace(disturbances=(dataclasses.replace(d, phase=0.001 * i),),
                               vehicle=pid.vehicle.replace(mass=0.6 + 1e-4 * i)))  # fmt: skip
    r = rate(own, reps)
    rows.append(("PID, every lane its own mass and disturbance", r, r / pid_rate, ">= 0.9"))

    print(f"B = {b}, {duration:g} s runs, metrics only, 2 threads unless QUADAFC_NUM_THREADS")
    print(f"{'case':<52} {'veh-s/s':>10} {'ratio':>7} {'target':>8}")
    for label, r, ratio, target in rows:
        print(f"{label:<52} {r:>10,.0f} {ratio:>7.2f} {target:>8}")
    for label, ns in costs:
        print(f"the {label} stage: {ns:,.0f} ns of wall time per vehicle-step")


if __name__ == "__main__":
    main()
