"""Choose the default ILAFC learning rates by a grid search on a training scenario.

The training scenario is deliberately not one of the paper's tests: steps to
x = y = z = 1 m with a *step* disturbance of 1 (m/s^2, rad/s^2) on z, phi and theta at
t = 3 s, 20 s, estimated inertia starting at the nominal value. The cost is the sum over
x, y, z of the RMS tracking error from t = 3 s (the disturbance response, which is what
learning can change); a diverged run costs infinity. All grid points run as one batch.

Run: .venv/bin/python docs/scripts/tune_ilafc.py
"""

from __future__ import annotations

import itertools

import numpy as np

from quadafc import LearningConfig, Scenario, Step, simulate

PHI = (-3e-2, -1e-2, -3e-3, -1e-3, -3e-4, 0.0, 3e-4, 1e-3, 3e-3, 1e-2, 3e-2)
PSI = (-1e-3, -1e-4, 0.0, 1e-4, 1e-3)


def main() -> None:
    dist = (Step(amplitude=1.0, start_time=3.0, channels=("z", "phi", "theta")),)
    grid = list(itertools.product(PHI, PSI))
    scenarios = [
        Scenario(
            scheme="pid-ilafc",
            disturbances=dist,
            learning=LearningConfig(phi=p, psi=q),
            name=f"phi={p:g},psi={q:g}",
        )
        for p, q in grid
    ]
    r = simulate(scenarios, save_every=10)
    late = r.t >= 3.0
    costs = []
    for b in range(len(grid)):
        if r.outcomes[b] != "completed":
            costs.append(np.inf)
            continue
        e = r.reference[b, late, :3] - r.state[b, late, :3]
        costs.append(float(np.sum(np.sqrt(np.mean(e**2, axis=0)))))
    order = np.argsort(costs)
    base = costs[grid.index((0.0, 0.0))]
    print(f"no learning (phi = psi = 0): cost {base:.5f}")
    print("best ten:")
    for i in order[:10]:
        print(f"  phi = {grid[i][0]:>8g}  psi = {grid[i][1]:>8g}  cost {costs[i]:.5f}")
    n_div = sum(np.isinf(costs))
    print(f"diverged: {n_div} of {len(grid)}")


if __name__ == "__main__":
    main()
