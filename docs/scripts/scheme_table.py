"""Print the scheme comparison of docs/paper-notes.md: RMS z tracking error of every scheme
relative to PID, disturbance on z, phi, theta (the default), whole run and after the 5 s
step transient. Run: .venv/bin/python docs/scripts/scheme_table.py"""

from __future__ import annotations

import numpy as np

from quadafc import AFCConfig, Scenario, paper_disturbance, simulate
from quadafc.control import SCHEMES


def z_rms(r, b, after=0.0):
    sel = r.t >= after
    return float(np.sqrt(np.mean((r.reference[b, sel, 2] - r.state[b, sel, 2]) ** 2)))


HEAD = "| scheme | IN factor | sine: z RMS (x PID) | after 5 s (x PID) |"
print(HEAD + " pulse: z RMS (x PID) | after 5 s (x PID) |")
print("|---|---|---|---|---|---|")
for factor in (1.0, 0.5, 1.5):
    cells = {}
    for dist in ("sine", "pulse"):
        base = Scenario(disturbances=paper_disturbance(dist))
        names = [n for n in SCHEMES if factor == 1.0 or SCHEMES[n].afc]
        batch = [base] + [
            base.replace(scheme=n, afc=AFCConfig(inertia_factor=factor)) for n in names
        ]
        r = simulate(batch, save_every=1)
        pid_all, pid_late = z_rms(r, 0), z_rms(r, 0, 5.0)
        for i, n in enumerate(names, 1):
            cells.setdefault(n, []).append(
                f"{z_rms(r, i):.4f} ({z_rms(r, i) / pid_all:.2f}) | "
                f"{z_rms(r, i, 5.0):.5f} ({z_rms(r, i, 5.0) / pid_late:.3f})"
            )
    for n, c in cells.items():
        f = "-" if not SCHEMES[n].afc else f"{factor:g}"
        print(f"| {n} | {f} | " + " | ".join(c) + " |")
