"""Engine throughput in vehicle-simulated-seconds per wall-second, with ratios.

Usage: ``make bench`` (or ``python benchmarks/bench_engine.py [--quick]``).

Every figure is the best of several repetitions after a warm-up call (compilation excluded;
compile time from the on-disk cache is reported separately). The baseline is the
plain-Python RK4 transcription of the same model and PID (``quadafc.sim.reference``),
measured in the same run, so ratios are comparable across machines.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time

import numba

from quadafc import Scenario, paper_disturbance, simulate
from quadafc.sim.reference import simulate_reference

DURATION = 20.0


def best_of(fn, reps: int) -> float:
    best = float("inf")
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


EXAMPLES = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "examples")


def fresh_process_seconds(scheme: str = "pid") -> tuple[float, float]:
    """(import quadafc, import + first simulate()) in a fresh process, cache warm."""
    code = (
        "import time; t0 = time.perf_counter(); import quadafc; t1 = time.perf_counter(); "
        f"quadafc.simulate(quadafc.Scenario(scheme={scheme!r}, duration=0.01)); "
        "print(t1 - t0, time.perf_counter() - t0)"
    )
    env = {**os.environ, "PYTHONPATH": EXAMPLES}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env=env)  # fmt: skip
    a, b = out.stdout.split()
    return float(a), float(b)


def command_seconds(args: list[str], reps: int) -> float:
    """Best wall time of a whole ``quadafc`` command in a fresh process (cache warm: the
    first call, not counted, loads or compiles what it needs)."""
    cmd = [sys.executable, "-c", "import sys; from quadafc.cli import main; sys.exit(main())",
           *args]  # fmt: skip
    subprocess.run(cmd, check=True, capture_output=True)
    return best_of(lambda: subprocess.run(cmd, check=True, capture_output=True), reps)


def lanes_rows(big: int, reps: int) -> list[tuple[str, float, float]]:
    """(case, scalar loop s, lane kernel s) at B = ``big``, 20 s with the paper's sine, both
    kernels in this run: the recorded path (saved at 10 Hz) for PID, the sweep path
    (metrics only, ``simulate_metrics``) for every scheme."""
    from quadafc.control import SCHEMES
    from quadafc.sim.engine import simulate_metrics

    scn = Scenario(disturbances=paper_disturbance("sine"), duration=DURATION)
    out = []
    batch = [scn] * big
    for k in ("scalar", "lanes"):
        simulate(batch[:16], save_every=100, kernel=k)
    ts = best_of(lambda: simulate(batch, save_every=100, kernel="scalar"), reps)
    tl = best_of(lambda: simulate(batch, save_every=100, kernel="lanes"), reps)
    out.append(("pid, saved at 10 Hz", ts, tl))
    for name in SCHEMES:
        b = [scn.replace(scheme=name)] * big
        for k in ("scalar", "lanes"):
            simulate_metrics(b[:16], kernel=k)
        ts = best_of(lambda b=b: simulate_metrics(b, kernel="scalar"), reps)
        tl = best_of(lambda b=b: simulate_metrics(b, kernel="lanes"), reps)
        out.append((f"{name}, metrics only", ts, tl))
    return out


def _skfuzzy_seconds(system, x1, x2) -> float:
    """Seconds per evaluation of the same system with scikit-fuzzy (test dependency)."""
    import numpy as np

    try:
        import skfuzzy as fuzz
    except ImportError:  # pragma: no cover - skfuzzy is a test extra
        return float("nan")
    lo, hi = system.output_range
    u = np.linspace(lo, hi, 10_001)
    out_mf = [fuzz.trapmf(u, list(m)) for m in system.output]  # sets are stored as trapezoids

    def run():
        for a, b in zip(x1, x2, strict=True):
            mu1 = [fuzz.trapmf(np.array([a]), list(m))[0] for m in system.input1]
            mu2 = [fuzz.trapmf(np.array([b]), list(m))[0] for m in system.input2]
            agg = np.zeros_like(u)
            for i, row in enumerate(system.rules):
                for j, k in enumerate(row):
                    agg = np.fmax(agg, np.fmin(min(mu1[i], mu2[j]), out_mf[k]))
            fuzz.defuzz(u, agg, "centroid")

    return best_of(run, 2) / len(x1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions, B = 200")
    args = ap.parse_args()
    reps = 3 if args.quick else 10
    big = 200 if args.quick else 1000
    scn = Scenario(disturbances=paper_disturbance("sine"), duration=DURATION)
    simulate(scn)  # warm-up / compile

    rows = []
    py_dur = 0.5 if args.quick else 2.0
    t_py = best_of(lambda: simulate_reference(scn, duration=py_dur), 1 if args.quick else 3)
    base = py_dur / t_py
    rows.append(("plain-Python RK4 (baseline), B=1", py_dur, t_py))

    t1 = best_of(lambda: simulate(scn), reps)
    rows.append(("compiled engine, B=1, every sample saved", DURATION, t1))
    t1n = best_of(lambda: simulate(scn, save_every=100), reps)
    rows.append(("compiled engine, B=1, saved at 10 Hz", DURATION, t1n))
    batch = [scn] * big
    tb = best_of(lambda: simulate(batch, save_every=100), max(2, reps // 3))
    rows.append((f"compiled engine, B={big}, saved at 10 Hz", DURATION * big, tb))
    tp = best_of(lambda: simulate(scn.replace(duration=2.0), engine="python"), 2)
    rows.append(("python engine (user-controller path), B=1", 2.0, tp))
    ti = best_of(lambda: simulate(scn, engine="ivp"), 3)
    rows.append(("solve_ivp RK45 rtol 1e-3, B=1", DURATION, ti))

    # A user's compiled controller (examples/user_pd.py) against the built-in PID, both
    # measured in this run, at B = 1 and B = big (target: >= 70 % of PID's throughput).
    sys.path.insert(0, EXAMPLES)
    from user_pd import CascadedPD

    pd = CascadedPD()
    simulate(scn, controller=pd)
    t_pd1 = best_of(lambda: simulate(scn, controller=pd, save_every=100), reps)
    t_pdb = best_of(lambda: simulate(batch, controller=pd, save_every=100), max(2, reps // 3))
    tb2 = best_of(lambda: simulate(batch, save_every=100), max(2, reps // 3))

    # Every scheme at B = 1 (saved at 10 Hz), as a ratio to PID measured in this run.
    from quadafc.control import SCHEMES

    scheme_rows = []
    for name in SCHEMES:
        sc = scn.replace(scheme=name)
        simulate(sc)
        scheme_rows.append((name, best_of(lambda sc=sc: simulate(sc, save_every=100), reps)))

    # The realistic stages (examples/realistic.toml: MEMS IMU, pose sensor, 30 ms rotors,
    # moderate turbulence) against the ideal ones, PID-AFC, B = 200, metrics only.
    from quadafc.sim.engine import simulate_metrics

    real = Scenario.from_toml(os.path.join(EXAMPLES, "realistic.toml"))
    ideal = Scenario(scheme=real.scheme, disturbances=real.disturbances)
    stage_rows = []
    variants = {
        "ideal stages": ideal,
        "sensors only": ideal.replace(sensors=real.sensors),
        "rotors only": ideal.replace(actuators=real.actuators),
        "wind only": ideal.replace(wind=real.wind),
        "all (realistic.toml)": real,
    }
    for label, b0 in variants.items():
        lanes = [b0.replace(seed=i) for i in range(200)]
        simulate_metrics(lanes[:2])
        stage_rows.append((label, best_of(lambda lanes=lanes: simulate_metrics(lanes), 2)))

    # The fuzzy engine per evaluation against scikit-fuzzy (10,001-point universe).
    import numpy as np

    from quadafc.control.fuzzy_inertia import FuzzyInertiaConfig

    system = FuzzyInertiaConfig().system
    rng = np.random.default_rng(0)
    x1, x2 = rng.uniform(0, 1, 20_000), rng.uniform(0, 1, 20_000)
    system(x1[:10], x2[:10])
    t_ours = best_of(lambda: system(x1, x2), 5) / x1.size
    t_sk = _skfuzzy_seconds(system, x1[:50], x2[:50])

    lane_rows = lanes_rows(big, max(2, reps // 3))
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        t_study = command_seconds(["study", "--out", f"{tmp}/s", "-q"], 2 if args.quick else 3)
        t_run = command_seconds(["run", "--duration", "1", "--out", f"{tmp}/r", "-q"], 3)
        t_run_np = command_seconds(["run", "--duration", "1", "--out", f"{tmp}/q", "-q",
                                    "--no-plot"], 3)  # fmt: skip

    from quadafc.sim.loop import LANE_MIN_BATCH, LANE_WIDTH, threads

    print(f"# quadafc engine benchmark, {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} CPUs, {threads()} loop threads, "
          f"numba {numba.__version__}")  # fmt: skip
    print(f"{'case':<46} {'wall s':>9} {'veh-s/wall-s':>13} {'x baseline':>11}")
    for name, sim_s, wall in rows:
        rate = sim_s / wall
        print(f"{name:<46} {wall:>9.4f} {rate:>13,.0f} {rate / base:>11,.0f}")
    print(
        f"20 s PID run at 1 kHz, B=1: {t1 * 1e3:.2f} ms every sample saved, "
        f"{t1n * 1e3:.2f} ms saved at 10 Hz"
    )
    print(f"B={big}: {DURATION * big / min(tb, tb2):,.0f} vehicle-s per wall-s")
    pid_t = scheme_rows[0][1]
    print(f"{'scheme, B=1, 20 s, saved at 10 Hz':<46} {'wall ms':>9} {'x PID':>8}")
    for name, t in scheme_rows:
        print(f"{name:<46} {t * 1e3:>9.2f} {t / pid_t:>8.2f}")
    print(f"{'PID-AFC, B=200, 20 s, metrics only':<46} {'veh-s/s':>9} {'x ideal':>8}")
    for name, t in stage_rows:
        print(f"{name:<46} {200 * DURATION / t:>9,.0f} {stage_rows[0][1] / t:>8.2f}")
    print(f"Mamdani inference + exact centroid (FLAFC system): {t_ours * 1e9:,.0f} ns per "
          f"evaluation; scikit-fuzzy centroid on 10,001 points: {t_sk * 1e6:,.0f} us "
          f"({t_sk / t_ours:,.0f}x)")  # fmt: skip
    print(
        f"user compiled PD (examples/user_pd.py) / built-in PID throughput: "
        f"B=1 {t1n / t_pd1:.2f}, B={big} {min(tb, tb2) / t_pdb:.2f} (target >= 0.70)"
    )
    print(f"lane kernel (width {LANE_WIDTH}, auto from B = {LANE_MIN_BATCH}) against the "
          f"scalar loop, B={big}, 20 s, {threads()} threads:")  # fmt: skip
    print(f"{'case':<46} {'scalar':>9} {'lanes':>9} {'x scalar':>9} {'x baseline':>11}")
    for name, ts, tl in lane_rows:
        rs, rl = DURATION * big / ts, DURATION * big / tl
        print(f"{name:<46} {rs:>9,.0f} {rl:>9,.0f} {ts / tl:>9.2f} {rl / base:>11,.0f}")
    rates = {name: DURATION * big / tl for name, _, tl in lane_rows}
    st = dict(scheme_rows)
    ilafc = rates.get("pid-ilafc, metrics only", float("nan"))
    print("issue 9 table (this run; veh-s/s are vehicle-seconds per wall-second):")
    table = [
        ("20 s PID run, B = 1, saved at 10 Hz", f"{t1n * 1e3:.2f} ms", "<= 4.0 ms"),
        (f"PID, B = {big}, veh-s/s", f"{rates['pid, saved at 10 Hz']:,.0f}", ">= 20,000"),
        (f"PID-ILAFC, B = {big}, metrics only", f"{ilafc:,.0f}", ">= 12,000"),
        (f"PID-FLAFC, B = {big}, metrics only",
         f"{rates.get('pid-flafc, metrics only', float('nan')):,.0f}", ">= 8,000"),
        ("ST-FPID / PID time at B = 1", f"{st['st-fpid'] / pid_t:.2f}x", "<= 2.0x"),
        ("10,000-sample 20 s PID-ILAFC sweep (at the row above)",
         f"{10_000 * DURATION / ilafc:.1f} s", "<= 20 s"),
        ("quadafc study warm, whole command", f"{t_study:.2f} s", "<= 4 s"),
        ("quadafc run of a 1 s scenario, warm (with figure / --no-plot)",
         f"{t_run:.2f} / {t_run_np:.2f} s", "<= 1.5 s"),
    ]  # fmt: skip
    for name, now, target in table:
        print(f"  {name:<62} {now:>16}  target {target}")
    imp, first = fresh_process_seconds("pid")
    _, first_user = fresh_process_seconds("user_pd:CascadedPD")
    print(
        f"fresh process, cache warm: import quadafc {imp:.2f} s (target <= 0.4); first "
        f"simulate() pid {first:.2f} s, user PD {first_user:.2f} s (target <= 1.0)"
    )


if __name__ == "__main__":
    main()
