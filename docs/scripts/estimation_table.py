"""Print the estimator table of docs/paper-notes.md: PID and PID-AFC under the settings of
the realism study's estimator factor (quadafc/study/realism.py, ``ESTIMATED``: the typical
setting, MEMS IMU with 5 ms latency, 30 ms motors, thrust-to-weight 2, moderate turbulence,
with a 100 Hz motion capture or a 10 Hz GNSS and a 50 Hz barometer, read as it is or
through an estimator, AFC's alpha' from the accelerometer or from the estimator), and
first the typical setting itself (a perfect pose at every sample). The paper's sine, 20 s,
metrics from 5 s.

Five seeds each; mean over the seeds (min-max in brackets for the z error and jerk), and
the estimate's position and attitude error RMS against the truth (the study does not
record them). Run: .venv/bin/python docs/scripts/estimation_table.py"""

from __future__ import annotations

import numpy as np

from quadafc import simulate
from quadafc.study.realism import ESTIMATED, TYPICAL, RealismConfig, build

SEEDS = range(1, 6)
SCHEMES = ("pid", "pid-afc")
ROWS = (("perfect pose, every sample, read as it is", TYPICAL), *ESTIMATED)


def _rms_norm(r, b: int, names: list[str], cols: tuple[str, ...], lo: int, sel) -> float:
    idx = [names.index(f"est_{n}") for n in cols]
    e = r.aux[b][sel][:, idx] - r.state[b, sel, lo : lo + 3]
    return float(np.sqrt((e**2).sum(axis=1).mean()))


def main() -> None:
    cfg = RealismConfig()
    print(
        "| pose, estimator | scheme | z RMS from 5 s, m | x RMS, m | z RMS jerk, m/s^3 "
        "| estimate's position error RMS, m | attitude error RMS, mrad |"
    )
    print("|---|---|---|---|---|---|---|")
    for label, spec in ROWS:
        for scheme in SCHEMES:
            base = cfg.base(scheme)
            scns = [build(base, spec, seed) for seed in SEEDS]
            r = simulate(scns, save_every=cfg.save_every, metrics=True)
            z, x, jerk, pos, att = [], [], [], [], []
            for b, scn in enumerate(scns):
                m = r.metrics(b)
                if m.get("window") is None:
                    continue
                w = m["window"]["axes"]
                z.append(w["z"]["rms_error"])
                x.append(w["x"]["rms_error"])
                jerk.append(w["z"]["rms_jerk"])
                if scn.estimator.enabled:
                    names = list(r.aux_names[b])
                    sel = r.t >= cfg.transient
                    pos.append(_rms_norm(r, b, names, ("x", "y", "z"), 0, sel))
                    att.append(1e3 * _rms_norm(r, b, names, ("phi", "theta", "psi"), 3, sel))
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
