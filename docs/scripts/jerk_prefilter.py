"""Print the prefilter table of docs/paper-notes.md ("The closest explanation found"): RMS
body jerk of the Tables 5-6 runs with the step through a first-order prefilter, by its time
constant and by the interval the acceleration is logged at before differencing.
Run: .venv/bin/python docs/scripts/jerk_prefilter.py"""

from __future__ import annotations

from quadafc import PrefilteredStep, Scenario, paper_disturbance, simulate
from quadafc.analysis.jerk import jerk, logged, rms

CASES = [  # (label, scheme, disturbance on z)
    ("PID none", "pid", "none"),
    ("PID sine", "pid", "sine"),
    ("ILAFC sine", "pid-ilafc", "sine"),
    ("PID pulse", "pid", "pulse"),
    ("ILAFC pulse", "pid-ilafc", "pulse"),
]
SETTINGS = [(0.37, 0.02), (0.40, 0.02), (0.45, 0.02), (0.40, None), (0.40, 0.01), (0.40, 0.05)]
PAPER = "| paper (Tables 5, 6) | | 17.37 | 17.4 | 14.45 | 18.6 | 14.3 | 1.12, 0.92 | 17.0, 23.1 |"

scns = []
for tau in sorted({t for t, _ in SETTINGS}):
    for _, scheme, dist in CASES:
        d = () if dist == "none" else paper_disturbance(dist, ("z",))
        scn = Scenario(scheme=scheme, disturbances=d, reference=PrefilteredStep(tau=tau))
        scns.append(((tau, scheme, dist), scn))
r = simulate([s for _, s in scns])
index = {key: b for b, (key, _) in enumerate(scns)}

print("| tau [s] | log | z: " + " | ".join(c[0] for c in CASES) + " | x, y: PID none | "
      "z improvement sine, pulse [%] |")  # fmt: skip
print("|---|---|" + "---:|" * (len(CASES) + 2))
for tau, st in SETTINGS:
    vals = {}
    for label, scheme, dist in CASES:
        a = r.series(index[tau, scheme, dist])["accel"][:, :3]
        vals[label] = rms(logged(jerk(a, r.sample_time, sample_time=st), r.sample_time, st))
    imp = [100 * (1 - vals[f"ILAFC {d}"][2] / vals[f"PID {d}"][2]) for d in ("sine", "pulse")]
    log = f"{1e3 * st:g} ms" if st else "1 ms (every sample)"
    z = " | ".join(f"{vals[c[0]][2]:.2f}" for c in CASES)
    xy = f"{vals['PID none'][0]:.2f}, {vals['PID none'][1]:.2f}"
    print(f"| {tau:g} | {log} | {z} | {xy} | {imp[0]:.1f}, {imp[1]:.1f} |")
print(PAPER)
