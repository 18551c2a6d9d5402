"""Measure the stable range of INDI's effectiveness_factor (docs/baselines.md): hover at
(0, 0, 1) from an initial tilt (phi, theta, psi = 0.1, -0.1, 0.05 rad), a 1 rad/s^2 moment
step on phi and theta at 1 s, 12 s; "stable" when the run completes and the largest attitude
error |phi - phi_d|, |theta - theta_d| over the last 2 s is below 0.01 rad and below that of
the 2 s before.
Run: PYTHONPATH=. .venv/bin/python docs/scripts/indi_range.py [factors] [pid|indi]"""

from __future__ import annotations

import sys

import numpy as np

from quadafc import Scenario, Step, StepReference, simulate

FACTORS = "0.01,0.018,0.019,0.05,0.1,0.15,0.5,1,2,5,10,13,14,15,16,18,20"
fs = [float(a) for a in (sys.argv[1] if len(sys.argv) > 1 else FACTORS).split(",")]
thrust = sys.argv[2] if len(sys.argv) > 2 else "pid"
T = 12.0
base = Scenario(
    scheme="quadafc.baselines.indi:INDI",
    duration=T,
    reference=StepReference(0.0, 0.0, 1.0),
    initial_state=(0.0, 0.0, 1.0, 0.1, -0.1, 0.05) + (0.0,) * 6,
    disturbances=(Step(amplitude=1.0, start_time=1.0, channels=("phi", "theta")),),
)
r = simulate([base.replace(controller={"effectiveness_factor": f, "thrust": thrust}) for f in fs])
print(f"thrust = {thrust!r}")
for i, f in enumerate(fs):
    n = int(r.n_valid[i])
    t = r.t[:n]
    e = np.abs(r.state[i, :n, 3:5] - r.probes[i, :n, 0:2]).max(axis=1)
    a = e[(t >= T - 4) & (t < T - 2)].max(initial=0.0)
    b = e[t >= T - 2].max(initial=0.0)
    done = r.outcomes[i].value == "completed"
    verdict = "stable" if done and b < min(a, 0.01) else "not stable"
    print(f"factor {f:6g}: {r.outcomes[i].value:9s} at {t[-1]:5.2f} s, max error "
          f"8-10 s {a:8.3g}, 10-12 s {b:8.3g}: {verdict}")  # fmt: skip
