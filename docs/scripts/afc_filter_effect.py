"""What AFC's own alpha' filter does before any tuning: PID and PID-AFC at the paper's
values on the design study's held-out cases, with the study's 30 Hz second-order alpha'
filter and without one (as in the realism study), under the typical realistic settings.

Run: ``.venv/bin/python docs/scripts/afc_filter_effect.py`` (about a minute warm); the
numbers are quoted in docs/paper-notes.md, "AFC on a realistic vehicle, tuned".
"""

from __future__ import annotations

import dataclasses

import numpy as np

from quadafc.study.design import HOLDOUT, DesignConfig, paper_values, spec_for
from quadafc.sweeps.tune import run_values


def _without_filter(spec):
    base = dict(spec.base)
    base["sensors"] = {k: v for k, v in base["sensors"].items()
                       if k not in ("afc_filter_order", "afc_cutoff_hz")}  # fmt: skip
    params = tuple(p for p in spec.parameters if p[0] != "sensors.afc_cutoff_hz")
    return dataclasses.replace(spec, base=base, parameters=params)


def main() -> None:
    cfg = DesignConfig()
    print("| setting | design | held out | z RMS error (mm) | z RMS jerk (m/s^3) | diverged |")
    print("|---|---|---|---|---|---|")
    for setting in ("typical-raw", "typical-filtered"):
        afc = spec_for(cfg, setting, "pid-afc")
        for label, spec in (("PID, paper's gains", spec_for(cfg, setting, "pid")),
                            ("PID-AFC, paper's values, alpha' at 30 Hz", afc),
                            ("PID-AFC, paper's values, no alpha' filter",
                             _without_filter(afc))):  # fmt: skip
            rv = run_values(spec, paper_values(spec)[None, :], holdout=True)
            for c, name in enumerate(HOLDOUT):
                idx = [k for k, m in enumerate(spec.holdout_members) if m.case == c]
                e = 1e3 * np.nanmean(rv.values[0, idx, 0])
                j = np.nanmean(rv.values[0, idx, 1])
                print(f"| {setting} | {label} | {name} | {e:.3g} | {j:.3g} | "
                      f"{int(rv.diverged[0, idx].sum())} |")  # fmt: skip


if __name__ == "__main__":
    main()
