"""Sweep throughput in vehicle-simulated-seconds per wall-second: PID and PID-ILAFC, 20 s at
1 kHz, in process and on a 2-worker Dask LocalCluster, with the Dask overhead as a ratio.

Usage: ``make bench`` (after bench_engine) or ``python benchmarks/bench_sweep.py [--samples N]``.
Each case is timed after a warm-up sweep of one chunk, so compilation is excluded.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

from quadafc.sweeps import SweepSpec, load_spec, run_sweep

ROOT = Path(__file__).resolve().parents[1]


def spec(scheme: str, samples: int, chunk: int) -> SweepSpec:
    return SweepSpec.from_dict({
        "samples": samples, "seed": 1, "chunk_size": chunk, "schemes": [scheme],
        "base": {"duration": 20.0, "disturbance": [
            {"kind": "sine", "amplitude": 1.0, "channels": ["z", "phi", "theta"]}]},
        "parameters": {
            "vehicle.mass": {"dist": "uniform", "low": 0.455, "high": 0.845},
            "disturbance[0].phase": {"dist": "uniform", "low": 0.0, "high": 6.283},
        },
    })  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=2000)
    args = ap.parse_args()
    n, chunk = args.samples, max(50, args.samples // 8)
    print(f"# sweep benchmark: {n} samples x 20 s, chunks of {chunk}")
    print(f"{'case':<34} {'wall s':>8} {'veh-s/wall-s':>13} {'x in-process':>13}")
    for scheme in ("pid", "pid-ilafc"):
        run_sweep(spec(scheme, chunk, chunk))  # warm-up (compile or load from cache)
        t0 = time.perf_counter()
        run_sweep(spec(scheme, n, chunk))
        t_in = time.perf_counter() - t0
        t0 = time.perf_counter()
        run_sweep(spec(scheme, n, chunk), workers=2)
        t_dask = time.perf_counter() - t0
        for label, t in (("in process", t_in), ("Dask LocalCluster, 2 workers", t_dask)):
            print(f"{scheme + ', ' + label:<34} {t:>8.2f} {20 * n / t:>13,.0f} {t_in / t:>13.2f}")
    ten_k = 10_000 * 20 / (20 * n / t_in)
    print(f"10,000-sample PID-ILAFC sweep in process, extrapolated: {ten_k:.0f} s (target <= 20 s)")
    # Every sample's scenarios are built before a sweep runs (SweepSpec.check).
    example = load_spec(ROOT / "examples" / "robustness_sweep.toml")
    big = dataclasses.replace(example, samples=10_000)
    t0 = time.perf_counter()
    big.check()
    t = time.perf_counter() - t0
    print(f"validating 10,000 samples x {len(big.schemes)} schemes up front: {t:.1f} s")


if __name__ == "__main__":
    main()
