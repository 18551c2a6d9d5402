"""Draw docs/img/estimator.png: the EKF's estimate against the truth and the raw readings.

PID at hover under the paper's sine, a typical MEMS IMU (the realism study's densities) and
a 100 Hz motion capture (1 mm, 2 mrad, 1 cm/s) with 20 ms latency; a 0.3 s window after
the filter has settled. Top: z (the truth, the truth as the motion capture delivers it, the
estimate. Middle: the z velocity. Bottom: the EKF's NEES (9 degrees of freedom) over the
whole run with its 95 % band for one run.
Run: .venv/bin/python docs/scripts/estimator_figure.py"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from scipy.stats import chi2

from quadafc import Scenario, paper_disturbance, simulate
from quadafc.model.estimator import EstimatorConfig
from quadafc.model.sensors import SensorConfig
from quadafc.signals.references import StepReference
from quadafc.study.realism import GYRO_TYPICAL, IMU_TYPICAL, MOCAP

OUT = Path(__file__).resolve().parents[1] / "img" / "estimator.png"


def main() -> None:
    pose = {**MOCAP, "latency": 0.02}  # the realism study's motion capture, 20 ms late
    sens = SensorConfig.from_dict({
        "model": "imu", "accelerometer": {"noise_density": IMU_TYPICAL},
        "gyroscope": {"noise_density": GYRO_TYPICAL}, "pose": pose})  # fmt: skip
    base = Scenario(duration=4.0, sensors=sens, reference=StepReference(x=0.0, y=0.0, z=0.0),
                    disturbances=paper_disturbance("sine"), seed=3)  # fmt: skip
    r = simulate([base.replace(estimator=EstimatorConfig(model="ekf"))], save_every=1)
    names = list(r.aux_names[0])
    t = r.t
    sel = (t >= 3.0) & (t <= 3.3)
    est = {n: r.aux[0][:, names.index(f"est_{n}")] for n in ("z", "z_dot")}
    nees = r.aux[0][:, names.index("est_nees")]
    fig, ax = plt.subplots(3, 1, figsize=(8, 7.5), constrained_layout=True)
    truth_z = r.state[0, :, 2]
    # the reading the controller would get without the estimator: the held, late pose
    held = np.array([truth_z[max(0, 10 * ((k - 20) // 10))] if k >= 20 else truth_z[0]
                     for k in range(t.size)])  # fmt: skip
    ax[0].plot(t[sel], 1e3 * truth_z[sel], "k", lw=2, label="truth")
    ax[0].plot(t[sel], 1e3 * held[sel], color="tab:orange", drawstyle="steps-post",
               label="the truth as motion capture delivers it: held at 100 Hz, 20 ms late "
               "(its 1 mm noise not drawn)")  # fmt: skip
    ax[0].plot(t[sel], 1e3 * est["z"][sel], color="tab:blue", label="EKF estimate")
    ax[0].set_ylabel("z, mm")
    ax[0].legend(loc="upper center", fontsize=8)
    ax[1].plot(t[sel], r.state[0, sel, 8], "k", lw=2, label="truth")
    ax[1].plot(t[sel], est["z_dot"][sel], color="tab:blue", label="EKF estimate")
    ax[1].set_ylabel("z velocity, m/s")
    ax[1].set_xlabel("t, s")
    ax[1].legend(loc="upper left", fontsize=8)
    lo, hi = chi2.ppf([0.025, 0.975], 9)
    ax[2].plot(t, nees, lw=0.6, color="tab:blue", label="NEES (position, velocity, attitude)")
    ax[2].axhspan(lo, hi, color="0.85", label="95 % band of one run (9 dof)")
    ax[2].axhline(9, color="k", lw=0.8)
    ax[2].set_yscale("log")
    ax[2].set_xlabel("t, s")
    ax[2].legend(loc="upper right", fontsize=8)
    fig.suptitle("EKF in the loop: PID at hover, paper sine, MEMS IMU, 100 Hz motion capture")
    fig.savefig(OUT, dpi=110)
    print(f"wrote {OUT}; mean NEES after 1 s {nees[t >= 1.0].mean():.2f}")


if __name__ == "__main__":
    main()
