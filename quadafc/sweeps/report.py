"""Summaries of a sweep: statistics per scheme (CSV and Markdown) and figures."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from quadafc.io import atomic_write, write_csv

__all__ = ["summarize", "write_sweep_report"]


def summarize(df: pd.DataFrame) -> pd.DataFrame:
    """Per scheme and metric: count, mean, median, 5th and 95th percentile, over completed
    runs; and each scheme's divergence rate, over the runs that ran (samples skipped as
    invalid under ``on_invalid = "skip"`` are not runs)."""
    metrics = [c for c in df.columns if c.split(".", 1)[0] in ("x", "y", "z", "psi")]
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
                    "n": int(v.size),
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


def write_sweep_report(
    df: pd.DataFrame, out: str | Path, metrics: tuple[str, ...] | None = None
) -> Path:
    """Write summary.csv, summary.md and figures (box plots, ECDFs, metric vs parameter)."""
    from quadafc.plots import SCHEME_COLORS, _pyplot, save_figure

    out = Path(out)
    summary = summarize(df)
    write_csv(out / "summary.csv", summary)
    key = metrics or ("z.rms_error", "x.rms_error", "z.rms_jerk", "z.settling_time")
    md = (
        "# Sweep summary\n\n"
        + _md(summary[summary.metric.isin(key)])
        + "\n\nAll metrics: summary.csv\n"
    )
    atomic_write(out / "summary.md", lambda p: p.write_text(md, encoding="utf-8"))
    plt = _pyplot()
    schemes = list(dict.fromkeys(df.scheme))
    ok = df[df.outcome == "completed"]
    for m in key:
        if m not in df:
            continue
        data = [ok[ok.scheme == s][m].dropna().to_numpy(dtype=float) for s in schemes]
        fig, ax = plt.subplots(figsize=(8, 4), constrained_layout=True)
        box = ax.boxplot(data, patch_artist=True)
        ax.set_xticks(range(1, len(schemes) + 1), [s.upper() for s in schemes])
        for patch, s in zip(box["boxes"], schemes, strict=True):
            patch.set_facecolor(SCHEME_COLORS.get(s, "C0"))
        ax.set_ylabel(m)
        ax.set_title(f"{m} by scheme ({len(ok)} completed runs)")
        ax.grid(alpha=0.3)
        save_figure(fig, out / "figures" / f"box_{m}.png")
        fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
        for s, v in zip(schemes, data, strict=True):
            if v.size:
                x = np.sort(v)
                ax.step(
                    x,
                    np.arange(1, x.size + 1) / x.size,
                    where="post",
                    color=SCHEME_COLORS.get(s, "C0"),
                    label=s.upper(),
                )
        ax.set_xlabel(m)
        ax.set_ylabel("empirical CDF")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        save_figure(fig, out / "figures" / f"ecdf_{m}.png")
    params = [
        c for c in df.columns if c.startswith("param.") and pd.api.types.is_numeric_dtype(df[c])
    ]
    for p in params:
        fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
        for s in schemes:
            g = ok[ok.scheme == s]
            ax.scatter(g[p], g[key[0]], s=8, color=SCHEME_COLORS.get(s, "C0"), label=s.upper())
        ax.set_xlabel(p[len("param.") :])
        ax.set_ylabel(key[0])
        ax.legend(fontsize=7, markerscale=2)
        ax.grid(alpha=0.3)
        save_figure(fig, out / "figures" / f"scatter_{p[len('param.') :]}.png")
    return out
