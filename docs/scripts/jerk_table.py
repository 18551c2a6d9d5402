"""Print the RMS-jerk table of docs/paper-notes.md: PID, disturbance on z, by reference and
differentiator. Run: .venv/bin/python docs/scripts/jerk_table.py"""

from __future__ import annotations

from quadafc import MinimumJerk, Scenario, StepReference, paper_disturbance, simulate
from quadafc.analysis import jerk, rms

METHODS = [
    ("backward", {}),
    ("central", {}),
    ("savgol", {"savgol_window": 21}),
    ("backward", {"filter_hz": 20.0}),
]
REFERENCES = [("step", StepReference()), ("min-jerk 5 s", MinimumJerk(duration=5.0))]
DISTURBANCES = [
    ("none", ()),
    ("sine 1 Hz", paper_disturbance("sine", ("z",))),
    ("sine 1 rad/s", paper_disturbance("sine", ("z",), "rad/s")),
    ("pulse", paper_disturbance("pulse", ("z",))),
]

print("| reference | disturbance | backward | central | Savitzky-Golay 21 | backward + 20 Hz |")
print("|---|---|---|---|---|---|")
for rname, ref in REFERENCES:
    for dname, dist in DISTURBANCES:
        r = simulate(Scenario(reference=ref, disturbances=dist))
        cells = []
        for method, kw in METHODS:
            j = rms(jerk(r.accel[0, :, :3], r.sample_time, method, **kw))
            cells.append(", ".join(f"{v:.2f}" for v in j))
        print(f"| {rname} | {dname} | " + " | ".join(cells) + " |")
