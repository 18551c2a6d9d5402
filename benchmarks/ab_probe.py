"""A/B probe for engine changes: run it alternately against two checkouts on one machine.

Usage, from the repository root, with another checkout (say of commit 624f214) in ``../base``::

    for i in 1 2; do
      PYTHONPATH=../base .venv/bin/python benchmarks/ab_probe.py base
      .venv/bin/python benchmarks/ab_probe.py this
    done

Prints, for PID with the paper's sine (metrics only, best of 3, 2 threads): the lane
kernel's throughput on B = 1000 copies of one scenario (chunks share their disturbance),
on B = 1000 lanes each with its own mass and sine phase, their ratio, and the time of one
20 s B = 1 run saved at 10 Hz (best of 20), with the path of the quadafc it imported.
"""

from __future__ import annotations

import dataclasses
import sys

from bench_engine import best_of as best

import quadafc
from quadafc import Scenario, paper_disturbance, simulate
from quadafc.sim.engine import simulate_metrics


def main() -> None:
    label = sys.argv[1] if len(sys.argv) > 1 else "this"
    scn = Scenario(scheme="pid", disturbances=paper_disturbance("sine"), duration=5.0)
    shared = [scn] * 1000
    d = scn.disturbances[0]
    own = [
        scn.replace(disturbances=(dataclasses.replace(d, phase=0.001 * i),),
                    vehicle=scn.vehicle.replace(mass=0.6 + 1e-4 * i))
        for i in range(1000)
    ]  # fmt: skip
    simulate_metrics(shared[:16])
    simulate_metrics(own[:16])
    one = Scenario(scheme="pid", disturbances=paper_disturbance("sine"))
    simulate(one, save_every=100)
    t_shared = best(lambda: simulate_metrics(shared), 3)
    t_own = best(lambda: simulate_metrics(own), 3)
    t_one = best(lambda: simulate(one, save_every=100), 20)
    vs = 1000 * scn.duration
    print(f"{label}: shared {vs / t_shared:,.0f} veh-s/s, own {vs / t_own:,.0f} veh-s/s "
          f"(own/shared {t_shared / t_own:.2f}), B = 1 20 s {1e3 * t_one:.2f} ms "
          f"[{quadafc.__file__}]")  # fmt: skip


if __name__ == "__main__":
    main()
