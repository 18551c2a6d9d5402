"""What flight code does to the controllers: ``quadafc study --flight-code [--quick]``.

Every exportable scheme is exported as C twice (double and float,
:mod:`quadafc.export.c_library`) and run in quadafc's loop (``scheme = "c"``) beside its
own Numba step, under the paper's two disturbances and the realism study's typical
setting (MEMS IMU, 5 ms latency, 30 ms motors, moderate turbulence; several seeds). The
study reports

- precision: how far the C runs are from the Numba run (the largest state difference, in
  units of the state's scale), beside how far the Numba run moves when the vehicle's mass
  moves by one ulp (what the closed loop does to roundoff), and what float changes in the
  z error, the body jerk and, where the scheme learns an inertia, the estimate it ends with;
- time: the step's cost in ns on this machine, called from compiled code (Numba's step,
  the C step through the loop's own indirect call; the float one includes the double to
  float conversions of its records);
- the microcontroller: the float library built for a Cortex-M4F (``arm-none-eabi-gcc
  -mcpu=cortex-m4 -mfpu=fpv4-sp-d16 -mfloat-abi=hard -O2``): code and table sizes, the step's
  instruction count read off the disassembly, and an estimate of its share of a 1 kHz loop
  on a 168 MHz part at a stated cycles-per-instruction.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from quadafc.control.c_library import CLibraryController
from quadafc.control.protocol import step_function
from quadafc.control.registry import make_controller
from quadafc.export.c_library import c_name, library_files, write_library
from quadafc.records import M_TS, M_UPREV, N_MEAS, N_REF
from quadafc.scenario import Scenario
from quadafc.sim.engine import simulate
from quadafc.study.paper import StudyConfig
from quadafc.study.realism import TYPICAL, RealismConfig, build

__all__ = [
    "ARM_FLAGS",
    "CPI",
    "MCU_HZ",
    "FlightCodeConfig",
    "FlightCodeResult",
    "run_flight_code",
    "step_ns",
]  # fmt: skip

SCHEMES = ("pid", "pid-afc", "pid-ilafc", "pid-flafc", "st-fpid", "st-fpid-afc", "adrc",
           "indi", "smc")  # fmt: skip
ARM_FLAGS = ("-mcpu=cortex-m4", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard", "-mthumb", "-O2",
             "-std=c99")  # fmt: skip
#: Cycles per instruction assumed for the estimate: the Cortex-M4 issues most integer and
#: single-precision FPU instructions in 1 cycle, loads and stores in 2 (1 when pipelined),
#: taken branches in 2-4 and VDIV/VSQRT in 14; 1.5 is a deliberately pessimistic average
#: for this load-heavy, branch-light code (flash wait states at 168 MHz are hidden by the
#: ART accelerator of the STM32F4 on straight-line code).
CPI = 1.5
MCU_HZ = 168e6
LOOP_HZ = 1000.0


@dataclass(frozen=True)
class FlightCodeConfig:
    """Settings of the flight-code study.

    Parameters
    ----------
    schemes : the exported schemes.
    duration : s, of each run.
    seeds : runs of the (stochastic) typical setting.
    timing_calls : steps per timing measurement (the best of 5 is kept).
    """

    schemes: tuple[str, ...] = SCHEMES
    duration: float = 20.0
    seeds: int = 3
    timing_calls: int = 20000
    quick: bool = False

    @classmethod
    def quick_config(cls) -> FlightCodeConfig:
        return cls(schemes=("pid", "pid-ilafc"), duration=2.0, seeds=1, timing_calls=2000,
                   quick=True)  # fmt: skip


@dataclass
class FlightCodeResult:
    config: FlightCodeConfig
    precision: pd.DataFrame  # scheme, condition, real, metrics and differences
    timing: pd.DataFrame  # scheme, ns per step: numba, c_double, c_float
    mcu: pd.DataFrame  # scheme, sizes, instructions, estimate
    libraries: dict[tuple[str, str], Path]
    traces: dict[str, dict[str, np.ndarray]]  # scheme -> t, z of numba / double / float
    warnings: dict[str, list[str]]
    seconds: float = 0.0


def _conditions(cfg: FlightCodeConfig) -> list[tuple[str, Scenario]]:
    study = StudyConfig(duration=cfg.duration)
    base = study.base()
    out = [(f"paper {k}", base.replace(disturbances=study.disturbance(k, study.channels)))
           for k in ("sine", "pulse")]  # fmt: skip
    rc = RealismConfig(duration=cfg.duration, transient=min(5.0, cfg.duration / 2))
    typical = rc.base("pid")
    out += [(f"typical, seed {s}", build(typical, TYPICAL, seed=s))
            for s in range(1, cfg.seeds + 1)]  # fmt: skip
    return out


def _axis(res: Any, b: int) -> dict[str, float]:
    m = res.metrics(b)
    z = (m.get("axes") or {}).get("z") or {}
    return {"z_rms": float(z.get("rms_error", np.nan)), "z_jerk": float(z.get("rms_jerk", np.nan))}


def step_ns(step: Any, p: np.ndarray, x0: np.ndarray, n: int) -> float:
    """The cost of one call of ``step`` [ns], called ``n`` times from compiled code (the
    best of 5 such runs; fixed records whose time and altitude move)."""
    from quadafc.study._step_timing import time_steps

    meas = np.zeros(N_MEAS)
    meas[M_TS], meas[M_UPREV] = 1e-3, 15.0
    ref = np.zeros(N_REF)
    ref[2] = 1.0
    u = np.zeros(4)
    time_steps(step, p, x0.copy(), meas, ref, u, 10)  # (compiles)
    best = np.inf
    for _ in range(5):
        x = x0.copy()
        t = time.perf_counter()
        time_steps(step, p, x, meas, ref, u, n)
        best = min(best, time.perf_counter() - t)
    return best / n * 1e9


def _mcu(folder: Path, n: str) -> dict[str, Any]:
    cc = shutil.which("arm-none-eabi-gcc")
    if cc is None:
        return {"note": "not measured: arm-none-eabi-gcc not installed"}
    obj = folder / f"{n}-m4.o"
    r = subprocess.run([cc, *ARM_FLAGS, "-c", str(folder / f"{n}.c"), "-o", str(obj)],
                       capture_output=True, text=True, check=False)  # fmt: skip
    if r.returncode != 0:
        return {"note": f"arm-none-eabi-gcc failed: {r.stderr.strip()[:200]}"}
    size = subprocess.run(["arm-none-eabi-size", "-A", str(obj)], capture_output=True,
                          text=True, check=True).stdout  # fmt: skip
    sec = {ln.split()[0]: int(ln.split()[1]) for ln in size.splitlines() if ln.startswith(".")}
    dis = subprocess.run(["arm-none-eabi-objdump", "-d", str(obj)], capture_output=True,
                         text=True, check=True).stdout  # fmt: skip
    counts: dict[str, int] = {}
    fn = None
    for line in dis.splitlines():
        m = re.match(r"^[0-9a-f]+ <(\w+)(?:\.\w+)*>:", line)
        if m:
            fn = m.group(1)
            counts[fn] = 0
        elif fn and re.match(r"^\s+[0-9a-f]+:\s", line):
            counts[fn] += 1
    init = counts.get(f"{n}_init", 0)
    text = (folder / f"{n}.c").read_text(encoding="utf-8")
    loops = len(re.findall(r"\b(?:for|while) \(", text)) - 2  # (init's own two)
    step_instr = sum(v for k, v in counts.items() if k != f"{n}_init")
    cycles = step_instr * CPI
    obj.unlink(missing_ok=True)
    return {"text_bytes": sec.get(".text", 0), "rodata_bytes": sec.get(".rodata", 0),
            "data_bytes": sec.get(".data", 0) + sec.get(".bss", 0),
            "step_instructions": step_instr, "init_instructions": init,
            "est_cycles": cycles, "est_us": cycles / MCU_HZ * 1e6,
            "share_of_1kHz": cycles / (MCU_HZ / LOOP_HZ), "step_loops": loops,
            "note": ""}  # fmt: skip


def run_flight_code(
    cfg: FlightCodeConfig, build_dir: str | Path, progress: Callable[[str], None] | None = None
) -> FlightCodeResult:
    """Export, run, time and size every scheme of ``cfg``; the libraries go into
    ``build_dir`` (``<scheme>-<real>/``)."""
    say = progress or (lambda _m: None)
    t0 = time.perf_counter()
    build_dir = Path(build_dir)
    conds = _conditions(cfg)
    rows, trows, mrows = [], [], []
    libs: dict[tuple[str, str], Path] = {}
    traces: dict[str, dict[str, np.ndarray]] = {}
    warn: dict[str, list[str]] = {}
    for name in cfg.schemes:
        ctl = make_controller(name)
        n = c_name(name)
        for real in ("double", "float"):
            folder = build_dir / f"{name}-{real}"
            files = library_files(ctl, Scenario(), real=real, scheme=name)
            write_library(folder, files)
            libs[(name, real)] = folder
        c_ctl = {real: CLibraryController(libs[(name, real)]) for real in ("double", "float")}
        say(f"{name}: exported; running {len(conds)} conditions x (Numba, C double, C float)")
        scns = [s.replace(scheme=name, name=f"{name}|{label}") for label, s in conds]
        runs = {"numba": simulate(scns, controller=ctl)}
        # the Numba loop against itself with the vehicle's mass moved by one ulp (plant and
        # controller): how much the closed loop amplifies roundoff, which no other
        # arithmetic can be held closer than
        nudged = [s.replace(vehicle=s.vehicle.replace(mass=float(np.nextafter(s.vehicle.mass,
                                                                               np.inf))))
                  for s in scns]  # fmt: skip
        runs["ulp"] = simulate(nudged, controller=ctl)
        for real in ("double", "float"):
            runs[real] = simulate(scns, controller=c_ctl[real])
        warn[name] = list(c_ctl["float"].info["float_warnings"])
        inertia = getattr(ctl, "inertia_probes", ())
        for b, (label, _) in enumerate(conds):
            ref = runs["numba"]
            want = ref.state[b]
            scale = np.abs(want).max(axis=0)
            base = _axis(ref, b)
            ulp = float((np.abs(runs["ulp"].state[b] - want).max(axis=0) / (1.0 + scale)).max())
            for real in ("double", "float"):
                got = runs[real]
                d = np.abs(got.state[b] - want).max(axis=0) / (1.0 + scale)
                m = _axis(got, b)
                row = {"scheme": name, "condition": label, "real": real,
                       "outcome": str(got.outcomes[b]), "numba_outcome": str(ref.outcomes[b]),
                       "z_rms_numba": base["z_rms"], "z_rms": m["z_rms"],
                       "z_rms_change": m["z_rms"] / base["z_rms"] - 1.0,
                       "z_jerk_numba": base["z_jerk"], "z_jerk": m["z_jerk"],
                       "z_jerk_change": m["z_jerk"] / base["z_jerk"] - 1.0,
                       "max_state_diff": float(d.max()), "ulp_state_diff": ulp,
                       "worst_state": int(np.argmax(d))}  # fmt: skip
                if inertia and got.inertia is not None and ref.inertia is not None:
                    a, g = ref.inertia[b, ref.n_valid[b] - 1], got.inertia[b, got.n_valid[b] - 1]
                    row["inertia_change"] = float(np.max(np.abs(g - a) / np.abs(a)))
                rows.append(row)
            if label == "paper pulse":
                z = {r: runs[r].state[b][:, 2] for r in ("double", "float")}
                traces[name] = {"t": ref.t, "numba": want[:, 2], **z}
        say(f"{name}: timing the steps")
        sc = Scenario()
        p, x0 = np.asarray(ctl.params(sc), float), np.asarray(ctl.init_state(sc), float)
        t_row = {"scheme": name, "numba_ns": step_ns(step_function(ctl), p, x0,
                                                           cfg.timing_calls)}  # fmt: skip
        for real in ("double", "float"):
            c = c_ctl[real]
            t_row[f"c_{real}_ns"] = step_ns(c.step, c.params(sc), c.init_state(sc),
                                                 cfg.timing_calls)  # fmt: skip
        t_row["c_double_over_numba"] = t_row["c_double_ns"] / t_row["numba_ns"]
        trows.append(t_row)
        mrows.append({"scheme": name, **_mcu(libs[(name, "float")], n)})
    return FlightCodeResult(cfg, pd.DataFrame(rows), pd.DataFrame(trows),
                            pd.DataFrame(mrows), libs, traces, warn,
                            time.perf_counter() - t0)  # fmt: skip
