"""The benchmark's outputs (:mod:`quadafc.study.benchmark`): leaderboard.csv and .md, the
runs, the rank table, a heat map (schemes x scenarios, RMS error over PID's), a response
figure per scenario, and report.md / report.html."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import pandas as pd

from quadafc.io import atomic_write, write_csv
from quadafc.study.benchmark import MEASURES, BenchmarkResult, normalised, rank_table
from quadafc.study.report import write_pages

__all__ = ["leaderboard_md", "write_benchmark"]

UNITS = {"rms_error": "m", "peak_error": "m", "rms_jerk": "m/s^3", "u1_rms": "N",
         "u1_rate_rms": "N/s", "u_att_rms": "N", "u_att_rate_rms": "N/s",
         "saturation": ""}  # fmt: skip


def _cell(row: pd.Series, k: str) -> str:
    v, lo, hi = row[k], row[k + "_lo"], row[k + "_hi"]
    if not math.isfinite(v):
        return "-"
    if k == "saturation":
        return f"{v:.0f}"
    if row.repetitions > 1 and math.isfinite(lo):
        return f"{v:.3g} [{lo:.3g}, {hi:.3g}]"
    return f"{v:.3g}"


def leaderboard_md(res: BenchmarkResult) -> str:
    """The leaderboard as Markdown: per scenario a table of every scheme's measures (mean and
    95 % interval over the repetitions), ranked by RMS error."""
    out = []
    for bs in res.scenarios:
        b = res.board[res.board.scenario == bs.name].sort_values("rank")
        reps = f"{bs.repetitions} seeded repetitions" if bs.repetitions > 1 else "deterministic"
        out += [f"### {bs.name}", "", f"{bs.about} Metrics from {bs.transient:g} s; {reps}.",
                ""]  # fmt: skip
        head = ["rank", "scheme", "diverged", *(f"{k} [{UNITS[k]}]" if UNITS[k] else k
                                                 for k in MEASURES)]  # fmt: skip
        out.append("| " + " | ".join(head) + " |")
        out.append("|" + "---|" * len(head))
        for _, row in b.iterrows():
            div = f"{row.diverged}/{row.repetitions}" if row.diverged else "no"
            cells = [str(row["rank"]), row.scheme, div, *(_cell(row, k) for k in MEASURES)]
            out.append("| " + " | ".join(cells) + " |")
        out.append("")
    return "\n".join(out)


def _md_frame(df: pd.DataFrame, digits: int = 3, raw: pd.DataFrame | None = None) -> str:
    """A frame as a Markdown table; a missing value is "div" (the scheme diverged) or, where
    ``raw`` (the values behind a ratio) has a value, "n/a" (only the reference diverged)."""
    cols = [df.index.name or "", *map(str, df.columns)]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for idx, row in df.iterrows():
        cells = []
        for col, v in row.items():
            if isinstance(v, float) and math.isfinite(v):
                cells.append(f"{v:.{digits}g}")
            elif isinstance(v, float):
                own = raw is not None and math.isfinite(float(raw.loc[idx, col]))
                cells.append("n/a" if own else "div")
            else:
                cells.append(str(v))
        lines.append("| " + " | ".join([str(idx), *cells]) + " |")
    return "\n".join(lines)


def write_benchmark(
    res: BenchmarkResult,
    out: str | Path,
    *,
    command: str = "quadafc benchmark",
    svg: bool = False,
    progress: Callable[[str], None] | None = None,
) -> Path:
    """Write every output of the benchmark into ``out``."""
    from quadafc import plots

    say = progress or (lambda _m: None)
    out = Path(out)
    write_csv(out / "leaderboard.csv", res.board)
    write_csv(out / "runs.csv", res.runs)
    board_md = leaderboard_md(res)
    atomic_write(out / "leaderboard.md", lambda p: p.write_text(board_md, encoding="utf-8"))
    ranks = rank_table(res.board)
    write_csv(out / "ranks.csv", ranks.reset_index())
    norm = normalised(res.board)
    formats = ["png", "svg"] if svg else ["png"]
    say("drawing figures")
    title = f"RMS position error after the transient, x PID (suite {res.suite} v{res.version})"
    raw = normalised(res.board, to=None)
    fig = plots.benchmark_heatmap(norm, title, raw)
    plots.save_figure(fig, out / "figures" / "heatmap", formats)
    for bs in res.scenarios:
        s = res.series[bs.name]
        fig = plots.benchmark_response(s["t"], s["error"], bs.transient, f"{bs.name}: {bs.about}"
                                       if len(bs.about) < 90 else bs.name)  # fmt: skip
        plots.save_figure(fig, out / "figures" / f"response_{bs.name}", formats)
    md = [
        f"# quadafc benchmark: suite {res.suite}, version {res.version}",
        "",
        f"Produced by `{command}`: {len(res.runs)} runs ({len(res.scenarios)} scenarios x "
        f"{len(res.schemes)} schemes x their repetitions) in {res.timing['simulate']:.1f} s. "
        "Every scheme keeps its own defaults (nothing tuned for the suite); stochastic "
        "scenarios run seeds 1..N, the same for every scheme. Measures over the window from "
        "each scenario's transient to its end (quadafc/study/benchmark.py): RMS and peak "
        "position error, RMS jerk (norm of x, y, z), RMS of U1 - m g and of its rate, of "
        "|(U2, U3)| and of its rate, rotor samples at a limit (or clipped), divergence. "
        "Mean [95 % interval, Student's t over the seeds].",
        "",
        "## RMS position error over PID's",
        "",
        "Where PID diverged there is no ratio (`n/a`): the heat map gives the error itself in "
        "m, the table below the errors of every scheme. `div`: the scheme itself diverged (in "
        "at least one repetition; it then ranks last). Means and intervals are over the "
        "completed repetitions.",
        "",
        "![heat map](figures/heatmap.png)",
        "",
        _md_frame(norm, raw=raw),
        "",
        "RMS position error after the transient [m]:",
        "",
        _md_frame(raw),
        "",
        "## Rank by RMS position error (1 = best; diverged last)",
        "",
        _md_frame(ranks),
        "",
        "## Leaderboard",
        "",
        board_md,
        "## Responses",
        "",
    ]
    for bs in res.scenarios:
        md += [f"![{bs.name}](figures/response_{bs.name}.png)", ""]
    text = "\n".join(md)
    write_pages(out, text, "quadafc benchmark")
    return out
