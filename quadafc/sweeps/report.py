"""Summaries of a sweep: statistics per scheme (CSV and Markdown) and figures."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from quadafc.analysis.metrics import WINDOW_SUFFIX, metric_unit
from quadafc.io import atomic_write, write_csv
from quadafc.vocabulary import TRACKED

__all__ = ["describe_metric", "summarize", "sweep_figures", "write_sweep_report"]

_log = logging.getLogger(__name__)

#: What each metric is, for axis labels and titles.
METRIC_TITLES = {
    "settling_time": "2 % settling time",
    "peak_time": "peak time",
    "overshoot": "overshoot",
    "rise_time": "10-90 % rise time",
    "steady_state_error": "steady-state error (mean |r - y|, end of run)",
    "rms_error": "RMS tracking error",
    "iae": "IAE",
    "ise": "ISE",
    "rms_jerk": "RMS jerk",
}

#: Units of the drawn parameters a sweep spec commonly names, by the last part of the path.
PARAM_UNITS = {
    "mass": "kg", "arm_length": "m", "ixx": "kg m^2", "iyy": "kg m^2", "izz": "kg m^2",
    "gravity": "m/s^2", "thrust_coeff": "N s^2", "moment_coeff": "N m s^2",
    "rotor_inertia": "kg m^2", "k1": "1/s", "k2": "1/s", "k3": "1/s", "k4": "1/s",
    "k5": "1/s", "k6": "1/s", "amplitude": "m/s^2 or rad/s^2", "bias": "m/s^2 or rad/s^2",
    "phase": "rad", "frequency": "Hz or rad/s", "delay": "s", "period": "s", "width": "%",
    "time": "s", "start_time": "s", "start": "s",
}  # fmt: skip

#: A metric whose completed values span more than this ratio (max / min, all > 0) is drawn
#: on a log scale: on a linear one the narrow schemes' boxes collapse to a line.
LOG_SPAN = 100.0


def describe_metric(column: str) -> str:
    """An axis label for a sweep column: ``"z.rms_jerk"`` -> ``"z RMS jerk [m/s^3]"``."""
    axis, _, name = column.partition(".")
    unit = metric_unit(column)
    base = name.removesuffix(WINDOW_SUFFIX)
    title = METRIC_TITLES.get(base, base)
    if base != name:
        title = title.replace(", end of run", ", end of window") + " in the metrics window"
    text = f"{axis} {title}" if name else column
    return f"{text} [{unit}]" if unit else text


def _describe_param(column: str) -> str:
    name = column[len("param.") :]
    top = name.split(".", 1)[0]
    unit = (
        PARAM_UNITS.get(name.rsplit(".", 1)[-1])
        if top in ("vehicle",) or (top.startswith("disturbance["))
        else None
    )
    return f"{name} [{unit}]" if unit else name


def _log_scale(values: Sequence[np.ndarray]) -> bool:
    v = np.concatenate([np.asarray(x, float) for x in values] + [np.zeros(0)])
    v = v[np.isfinite(v)]
    return bool(v.size) and bool(v.min() > 0) and v.max() / v.min() > LOG_SPAN


def summarize(df: pd.DataFrame) -> pd.DataFrame:
    """Per scheme and metric: count ``n``, mean, median, 5th and 95th percentile, over the
    completed runs with a value; ``n_undefined``, the completed runs without one (for
    ``settling_time``: the runs that never settled, docs/metrics.md), which the statistics
    leave out; and each scheme's divergence rate, over the runs that ran (samples skipped
    as invalid under ``on_invalid = "skip"`` are not runs)."""
    metrics = [c for c in df.columns if c.split(".", 1)[0] in TRACKED]
    rows = []
    for scheme, g in df.groupby("scheme", sort=False):
        ok = g[g.outcome == "completed"]
        ran = g[g.outcome != "invalid"]
        rate = float((ran.outcome == "diverged").mean()) if len(ran) else None
        for m in metrics:
            v = ok[m].dropna().to_numpy(dtype=float)
            rows.append(
                {
                    "scheme": scheme,
                    "metric": m,
                    "unit": metric_unit(m),
                    "n": int(v.size),
                    "n_undefined": int(len(ok) - v.size),
                    "mean": float(v.mean()) if v.size else None,
                    "median": float(np.median(v)) if v.size else None,
                    "p5": float(np.percentile(v, 5)) if v.size else None,
                    "p95": float(np.percentile(v, 95)) if v.size else None,
                    "divergence_rate": rate,
                }
            )
    return pd.DataFrame(rows)


def _md(df: pd.DataFrame) -> str:
    cols = list(df.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, r in df.iterrows():
        cells = [f"{v:.4g}" if isinstance(v, float) else ("-" if v is None else str(v)) for v in r]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


#: Metrics summary.md and the figures show unless asked for others (a column the table
#: lacks is skipped): whole run, then after the transient (the metrics window).
KEY_METRICS = ("z.rms_error", "x.rms_error", "z.rms_jerk", "z.settling_time",
               "z.rms_error_window", "z.rms_jerk_window")  # fmt: skip


def _never(metric: str) -> str:
    return "never settled" if metric.endswith("settling_time") else "without a value"


def sweep_figures(df: pd.DataFrame, metrics: Sequence[str] | None = None) -> dict[str, object]:
    """The sweep's figures by file stem, as matplotlib Figures (none saved or closed): per
    metric a box plot and an empirical CDF per scheme, and the first metric against each
    numeric drawn parameter. Completed runs only; a tick label gives each scheme's count
    (a run that never settles has no settling time)."""
    from quadafc.plots import SCHEME_COLORS, _pyplot

    plt = _pyplot()
    key = tuple(metrics or KEY_METRICS)
    schemes = list(dict.fromkeys(df.scheme))
    ok = df[df.outcome == "completed"]
    ran = df[df.outcome != "invalid"]
    figs: dict[str, object] = {}
    for m in key:
        if m not in df:
            continue
        label = describe_metric(m)
        data = [ok[ok.scheme == s][m].dropna().to_numpy(dtype=float) for s in schemes]
        log = _log_scale(data)
        scale = ", log scale" if log else ""
        fig, ax = plt.subplots(figsize=(8, 4.4), constrained_layout=True)
        box = ax.boxplot(data, patch_artist=True, medianprops={"color": "black"})
        # A robust scheme's box can be thinner than a line beside a spread one: the tick
        # label gives its median and IQR in numbers.
        ticks = [f"{s.upper()}\nn = {v.size}" + (f"\nmedian {np.median(v):.3g}\nIQR "
                 f"{np.subtract(*np.percentile(v, [75, 25])):.2g}" if v.size else "")
                 for s, v in zip(schemes, data, strict=True)]  # fmt: skip
        ax.set_xticks(range(1, len(schemes) + 1), ticks, fontsize=7.5)
        for patch, s in zip(box["boxes"], schemes, strict=True):
            patch.set_facecolor(SCHEME_COLORS.get(s, "C0"))
            patch.set_alpha(0.8)
        if log:
            ax.set_yscale("log")
        ax.set_ylabel(label)
        ax.set_xlabel(
            f"scheme (n: completed runs with a value; median, IQR in {metric_unit(m) or '1'})"
        )
        ax.set_title(f"{label} by scheme: {len(ok)} completed of {len(ran)} runs\n"
                     f"box 25-75 %, line median, whiskers 1.5 IQR, dots beyond{scale}",
                     fontsize=10)  # fmt: skip
        ax.grid(alpha=0.3, which="both" if log else "major")
        figs[f"box_{m}"] = fig
        fig, ax = plt.subplots(figsize=(7, 4.4), constrained_layout=True)
        undefined = 0
        for s, v in zip(schemes, data, strict=True):
            # Over every completed run: one without a value (never settled) never counts as
            # <= any value, so the curve plateaus below 1 by the fraction that never did.
            total = int((ok.scheme == s).sum())
            if v.size:
                x = np.sort(v)
                c = SCHEME_COLORS.get(s, "C0")
                name = f"{s.upper()} ({v.size} of {total}" + (
                    f"; {total - v.size} {_never(m)})" if v.size < total else ")"
                )
                ax.step(np.r_[x, x[-1]], np.r_[np.arange(1, x.size + 1), x.size] / total,
                        where="post", color=c, label=name)  # fmt: skip
            undefined += total - v.size
        if log:
            ax.set_xscale("log")
        ax.set_xlabel(label)
        ax.set_ylabel("fraction of completed runs <= value")
        if undefined:
            ax.axhline(1.0, color="0.6", lw=0.8, ls=":")
        ax.set_ylim(0, 1.02)
        ax.set_title(f"Empirical CDF of {label} per scheme{scale}"
                     + (f"\n{undefined} completed runs {_never(m)}: the curves stop below 1"
                        if undefined else ""), fontsize=10)  # fmt: skip
        if any(v.size for v in data):
            ax.legend(fontsize=8)
        else:
            ax.text(0.5, 0.5, "no completed run has a value", ha="center", va="center",
                    transform=ax.transAxes)  # fmt: skip
        ax.grid(alpha=0.3)
        figs[f"ecdf_{m}"] = fig
    params = [
        c for c in df.columns if c.startswith("param.") and pd.api.types.is_numeric_dtype(df[c])
    ]
    first = next((m for m in key if m in df), None)
    for p in params if first else []:
        label = describe_metric(first)
        fig, ax = plt.subplots(figsize=(7, 4.4), constrained_layout=True)
        for s in schemes:
            g = ok[ok.scheme == s]
            ax.scatter(g[p], g[first], s=10, color=SCHEME_COLORS.get(s, "C0"), label=s.upper())
        log = _log_scale([ok[first].dropna().to_numpy(dtype=float)])
        if log:
            ax.set_yscale("log")
        ax.set_xlabel(f"drawn {_describe_param(p)}")
        ax.set_ylabel(label)
        ax.set_title(f"{label} against the drawn {p[len('param.') :]}, completed runs"
                     + (", log scale" if log else ""), fontsize=10)  # fmt: skip
        ax.legend(fontsize=7, markerscale=2, ncol=2)
        ax.grid(alpha=0.3)
        figs[f"scatter_{p[len('param.') :]}"] = fig
    return figs


def write_sweep_report(
    df: pd.DataFrame,
    out: str | Path,
    metrics: tuple[str, ...] | None = None,
    formats: Sequence[str] = ("png",),
    mat: bool = False,
    csv_digits: int | None = None,
) -> Path:
    """Write summary.csv, summary.md and :func:`sweep_figures` into ``out/figures``, one
    file per figure and format (``"png"``, ``"svg"``, ``"pdf"``); with ``mat``, summary.mat
    (:func:`write_summary_mat`). ``csv_digits``: summary.csv's floats to that many
    significant digits (:func:`quadafc.io.write_csv`; default each float's exact form)."""
    from quadafc.plots import save_figure

    out = Path(out)
    summary = summarize(df)
    write_csv(out / "summary.csv", summary, digits=csv_digits)
    key = metrics or KEY_METRICS
    md = (
        "# Sweep summary\n\n"
        + _md(summary[summary.metric.isin(key)])
        + "\n\nCompleted runs with a value; `n_undefined`: completed runs without one (for "
        "settling_time: never settled, docs/metrics.md), left out of the statistics. `unit` "
        "applies to mean, median, p5 and p95; `_window`: over the metrics window (the "
        "spec's `[metrics] window`, else from 5 s to the end). All metrics: summary.csv\n"
    )
    atomic_write(out / "summary.md", lambda p: p.write_text(md, encoding="utf-8"))
    if mat:
        write_summary_mat(out / "summary.mat", summary, df)
    for stem, fig in sweep_figures(df, key).items():
        for path in save_figure(fig, out / "figures" / stem, formats):
            _log.debug("wrote %s", path)
    return out


def write_summary_mat(path: str | Path, summary: pd.DataFrame, runs: pd.DataFrame) -> Path:
    """A sweep as a MATLAB file (docs/export.md): ``summary`` (summary.csv) and ``runs`` (the
    sweep's table, one row per sample and scheme), each a struct of column vectors, and
    ``renamed`` (``z.rms_error`` is the field ``z_rms_error``)."""
    from quadafc.export.matlab import renamed_cell, table_struct, write_mat

    renamed: list[tuple[str, str]] = []
    variables = {"summary": table_struct(summary, "summary", renamed),
                 "runs": table_struct(runs, "runs", renamed)}  # fmt: skip
    return write_mat(path, {**variables, "renamed": renamed_cell(renamed)})
