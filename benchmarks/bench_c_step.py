"""The exported C step against the Numba step it was generated from, in the same process
(ratios: absolute speeds drift between days on these machines). Targets: the C PID and
PID-ILAFC steps (double) <= 1.2x the Numba steps.

Each step is called from compiled code as the loop calls it (the C one through the loop's
own indirect call, ``scheme = "c"``); the best of 5 runs of ``--calls`` steps. Then the
whole loop: the paper's 20 s run of each, scalar kernel, the C controller against the
Numba one (the loop around the step is the same code).

Usage: ``make bench`` or ``python benchmarks/bench_c_step.py [--calls N]``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from quadafc import Scenario, paper_disturbance, simulate
from quadafc.control.c_library import CLibraryController
from quadafc.control.protocol import step_function
from quadafc.control.registry import make_controller
from quadafc.export.c_library import library_files, write_library
from quadafc.study.flight_code import step_ns

TARGET = 1.2


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=200_000)
    args = ap.parse_args()
    print(f"# C step vs Numba step ({args.calls} calls, best of 5; target <= {TARGET}x)")
    with tempfile.TemporaryDirectory() as tmp:
        for name in ("pid", "pid-ilafc"):
            ctl = make_controller(name)
            write_library(Path(tmp) / name, library_files(ctl, Scenario(), scheme=name))
            c = CLibraryController(Path(tmp) / name)
            sc = Scenario()
            numba_ns = step_ns(step_function(ctl), np.asarray(ctl.params(sc), float),
                                    np.asarray(ctl.init_state(sc), float), args.calls)  # fmt: skip
            c_ns = step_ns(c.step, c.params(sc), c.init_state(sc), args.calls)
            ok = "ok" if c_ns / numba_ns <= TARGET else "OVER TARGET"
            print(f"{name:<10} step: Numba {numba_ns:6.1f} ns, C {c_ns:6.1f} ns, "
                  f"C / Numba {c_ns / numba_ns:.2f} ({ok})")  # fmt: skip
            scn = Scenario(scheme=name, disturbances=paper_disturbance("pulse"))
            times = {"numba": np.inf, "c": np.inf}
            runs = (("numba", ctl), ("c", c))
            for _, ctrl in runs:
                simulate(scn, controller=ctrl, kernel="scalar")  # compile or load
            for _ in range(9):  # interleaved, the best of each: a 20 ms run meets host noise
                for label, ctrl in runs:
                    t = time.perf_counter()
                    simulate(scn, controller=ctrl, kernel="scalar")
                    times[label] = min(times[label], time.perf_counter() - t)
            print(
                f"{name:<10} 20 s run: Numba {times['numba'] * 1e3:6.1f} ms, C "
                f"{times['c'] * 1e3:6.1f} ms, C / Numba {times['c'] / times['numba']:.2f}"
            )


if __name__ == "__main__":
    main()
