"""The flight-code study's report (``quadafc study --flight-code``): CSVs, the exported
libraries, a figure, report.md and report.html (:mod:`quadafc.study.flight_code`)."""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd

from quadafc.io import write_csv
from quadafc.study.flight_code import ARM_FLAGS, CPI, LOOP_HZ, MCU_HZ, FlightCodeResult
from quadafc.study.report import text_table, write_pages

__all__ = ["summary_lines", "write_flight_code"]


def _g(v: float, digits: int = 2) -> str:
    return "-" if v is None or not np.isfinite(v) else f"{v:.{digits}g}"


def precision_table(res: FlightCodeResult) -> pd.DataFrame:
    """One row per scheme: the worst over the conditions of each difference."""
    p = res.precision
    rows = []
    for name, g in p.groupby("scheme", sort=False):
        d, f = g[g.real == "double"], g[g.real == "float"]
        paper_d = d[d.condition.str.startswith("paper")]
        typical = d[~d.condition.str.startswith("paper")]
        row = {
            "scheme": name,
            "double: state diff, paper": _g(paper_d.max_state_diff.max()),
            "double: state diff, typical": _g(typical.max_state_diff.max()),
            "Numba, mass + 1 ulp: state diff, typical": _g(typical.ulp_state_diff.max()),
            "float: state diff": _g(f.max_state_diff.max()),
            "float: z RMS error change": _g(f.z_rms_change.abs().max()),
            "float: z jerk change": _g(f.z_jerk_change.abs().max()),
        }
        if "inertia_change" in f and f.inertia_change.notna().any():
            row["float: learned inertia change"] = _g(f.inertia_change.max())
        else:
            row["float: learned inertia change"] = "-"
        same = (g.outcome == g.numba_outcome).all()
        row["outcomes"] = "same" if same else "DIFFER"
        rows.append(row)
    return pd.DataFrame(rows)


def timing_table(res: FlightCodeResult) -> pd.DataFrame:
    t = res.timing
    return pd.DataFrame({
        "scheme": t.scheme,
        "Numba step [ns]": t.numba_ns.map(lambda v: f"{v:.0f}"),
        "C double [ns]": t.c_double_ns.map(lambda v: f"{v:.0f}"),
        "C double / Numba": t.c_double_over_numba.map(lambda v: f"{v:.2f}"),
        "C float, with conversions [ns]": t.c_float_ns.map(lambda v: f"{v:.0f}"),
    })  # fmt: skip


def mcu_table(res: FlightCodeResult) -> pd.DataFrame:
    m = res.mcu
    if "text_bytes" not in m:
        return pd.DataFrame({"scheme": m.scheme, "Cortex-M4F": m.note})
    return pd.DataFrame({
        "scheme": m.scheme,
        "code (.text) [B]": m.text_bytes.map(lambda v: f"{v:.0f}"),
        "tables (.rodata) [B]": m.rodata_bytes.map(lambda v: f"{v:.0f}"),
        "RAM written (.data + .bss) [B]": m.data_bytes.map(lambda v: f"{v:.0f}"),
        "step instructions": [f"{i:.0f}" + (f" (+ {k:.0f} loop(s))" if k else "")
                              for i, k in zip(m.step_instructions, m.step_loops, strict=True)],
        f"est. time at {MCU_HZ / 1e6:.0f} MHz [us]": m.est_us.map(lambda v: f"{v:.1f}"),
        f"share of a {LOOP_HZ:.0f} Hz loop": m.share_of_1kHz.map(lambda v: f"{100 * v:.2f} %"),
    })  # fmt: skip


def summary_lines(res: FlightCodeResult) -> list[str]:
    p, t = res.precision, res.timing
    d, f = p[p.real == "double"], p[p.real == "float"]
    paper = d[d.condition.str.startswith("paper")]
    lines = [
        f"{len(res.config.schemes)} schemes x {p.condition.nunique()} conditions, "
        f"{res.seconds:.0f} s.",
        "C double against the Numba step: largest state difference "
        f"{_g(paper.max_state_diff.max())} of the state's scale under the paper's "
        f"disturbances, {_g(d.max_state_diff.max())} under the typical setting's noise, "
        "where a one-ulp change of the vehicle's mass moves the Numba run by "
        f"{_g(d.ulp_state_diff.max())}.",
        f"C float: largest state difference {_g(f.max_state_diff.max())}; z RMS error changed by "
        f"at most {_g(f.z_rms_change.abs().max())}, z jerk by {_g(f.z_jerk_change.abs().max())} "
        "(fractions).",
        f"C double step / Numba step: {t.c_double_over_numba.min():.2f}-"
        f"{t.c_double_over_numba.max():.2f}.",
    ]
    if "share_of_1kHz" in res.mcu:
        worst = res.mcu.loc[res.mcu.share_of_1kHz.idxmax()]
        lines.append(f"Cortex-M4F (float): the largest step, {worst.scheme}, is an estimated "
                     f"{100 * worst.share_of_1kHz:.1f} % of a {LOOP_HZ:.0f} Hz loop at "
                     f"{MCU_HZ / 1e6:.0f} MHz; code {res.mcu.text_bytes.min():.0f}-"
                     f"{res.mcu.text_bytes.max():.0f} B.")  # fmt: skip
    return lines


def report_md(res: FlightCodeResult, command: str) -> str:
    cfg = res.config
    warn = sorted({w.split(": ", 1)[-1] for ws in res.warnings.values() for w in ws})
    warn_text = ("Constants float changes: " + "; ".join(warn) + ".") if warn else (
        "No constant changes its value in float.")  # fmt: skip
    return "\n".join([
        "# Flight code: the controllers exported as C, in the loop",
        "",
        f"Made by `{command}`.",
        "",
        *[f"- {s}" for s in summary_lines(res)],
        "",
        "Every scheme was exported twice with `quadafc export-c` (double, and `--float32`) from "
        "the paper's scenario and run in quadafc's loop through `scheme = \"c\"` beside its own "
        f"Numba step: {cfg.duration:g} s runs under the paper's sine and pulse disturbances and "
        f"the realism study's typical setting ({cfg.seeds} seed(s): MEMS IMU noise, 5 ms "
        "latency, 30 ms motors, moderate turbulence). The libraries are in `libraries/`.",
        "",
        "## Precision",
        "",
        "The largest difference over the run of any state, in units of that state's largest "
        "magnitude (plus one). Beside the C double run's, the Numba run's own when the "
        "vehicle's mass moves by one ulp (2e-16 of it): a closed loop that amplifies "
        "roundoff (AFC on a noisy accelerometer) cannot be held closer to one arithmetic "
        "than that by any other. Then the changes float makes to the z RMS error, the z "
        "RMS body jerk and the last estimate of a learned inertia (PID-ILAFC, PID-FLAFC), "
        "relative to the Numba run; the worst over the conditions (`precision.csv` has each run).",
        "",
        text_table(precision_table(res)),
        "",
        warn_text,
        "",
        "![C against Numba](figures/flight_code.png)",
        "",
        "## Time on this machine",
        "",
        f"Each step called {cfg.timing_calls} times from compiled code, the best of 5: the "
        "Numba step as the loop calls it, and the C step through the loop's own indirect call "
        "(`scheme = \"c\"`). The float figure includes the conversion of the records, "
        "parameters and state to float and back at every call, which a flight build does not "
        "do. Absolute times drift between days; the ratio is measured in one run.",
        "",
        text_table(timing_table(res)),
        "",
        "## On a microcontroller",
        "",
        f"The float library built with `arm-none-eabi-gcc {' '.join(ARM_FLAGS)} -c`; sizes "
        "from `arm-none-eabi-size -A`. The step's instructions are counted in the "
        "disassembly (every function but `init`). A step without loops (its constant loops "
        "unrolled) runs at most that many per sample, fewer where a branch skips a block; "
        "where the table says loops remain (a fuzzy inference's general path), each pass "
        "through them adds its body again, so the count is a lower bound there. "
        f"The time is that count x {CPI:g} cycles per instruction "
        "(an assumed average, pessimistic for this code: most Cortex-M4 integer and "
        "single-precision instructions take 1 cycle, loads 1-2, divides and square roots "
        f"14) at {MCU_HZ / 1e6:.0f} MHz; the share is of the {1e3 / LOOP_HZ:g} ms of a "
        f"{LOOP_HZ:.0f} Hz loop.",
        "",
        text_table(mcu_table(res)),
        "",
    ]) + "\n"  # fmt: skip


def write_flight_code(
    res: FlightCodeResult,
    out: str | Path,
    *,
    command: str = "quadafc study --flight-code",
    svg: bool = False,
    progress: Callable[[str], None] | None = None,
) -> Path:
    """Write precision.csv, timing.csv, mcu.csv, libraries/, figures/, report.md/html."""
    from quadafc import plots

    say = progress or (lambda _msg: None)
    out = Path(out)
    write_csv(out / "precision.csv", res.precision)
    write_csv(out / "timing.csv", res.timing)
    write_csv(out / "mcu.csv", res.mcu.astype({"note": str}) if "note" in res.mcu else res.mcu)
    for (name, real), folder in res.libraries.items():
        shutil.copytree(folder, out / "libraries" / f"{name}-{real}",
                        ignore=shutil.ignore_patterns("*.o"))  # fmt: skip
    say("drawing the figure")
    fig = plots.flight_code_figure(res.traces)
    plots.save_figure(fig, out / "figures" / "flight_code", ["png", "svg"] if svg else ["png"])
    say("writing the report")
    write_pages(out, report_md(res, command), "quadafc flight-code study")
    return out
