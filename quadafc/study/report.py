"""Writing the study: time series, tables, figures and the report (Markdown and HTML)."""

from __future__ import annotations

import base64
import html
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd

from quadafc.control.afc import nominal_inertia
from quadafc.control.registry import SCHEMES
from quadafc.io import atomic_write, write_csv
from quadafc.signals.disturbances import evaluate
from quadafc.study.paper import CASES, DISTURBANCES, StudyResult

__all__ = ["write_study"]


def _figures(res: StudyResult, out: Path, svg: bool) -> list[tuple[str, str]]:
    from quadafc import plots

    r, names, cfg = res.result, res.names, res.config
    figs: list[tuple[str, str, object]] = []
    t = np.arange(0, 10.0005, 1e-3)
    sine = evaluate(cfg.disturbance("sine", ("z",)), t)[:, 2]
    pulse = evaluate(cfg.disturbance("pulse", ("z",)), t)[:, 2]
    figs.append(
        (
            "fig11_disturbances",
            "Fig. 11: the two disturbances",
            plots.disturbances_figure(t, sine, pulse, cfg.frequency_unit),
        )
    )
    for num, dist in ((12, "sine"), (13, "pulse")):
        runs = {s: names.index(f"{s}_{dist}") for s in SCHEMES}
        figs.append(
            (
                f"fig{num}_responses_{dist}",
                f"Fig. {num}: responses, {dist} disturbance",
                plots.responses_figure(
                    r, runs, f"All schemes, {dist} disturbance on " + ", ".join(cfg.channels)
                ),
            )
        )
    for num, dist in ((14, "sine"), (15, "pulse")):
        figs.append(
            (
                f"fig{num}_characteristics_{dist}",
                f"Fig. {num}: characteristics, {dist} disturbance",
                plots.characteristics_figure(
                    res.characteristics, dist, f"Characteristics, {dist} disturbance"
                ),
            )
        )
    for num, dist in ((16, "sine"), (17, "pulse")):
        runs = {
            CASES[0]: names.index("pid_none"),
            CASES[1]: names.index(f"jerk_pid_{dist}"),
            CASES[2]: names.index(f"jerk_pid-ilafc_{dist}"),
        }
        figs.append(
            (
                f"fig{num}_jerk_{dist}",
                f"Fig. {num}: body jerk, {dist} disturbance on z",
                plots.jerk_figure(r, runs, cfg.jerk_method, f"Body jerk, {dist} disturbance on z"),
            )
        )
    runs = {f"PID-ILAFC, {d} disturbance": names.index(f"pid-ilafc_{d}") for d in DISTURBANCES}
    figs.append(
        (
            "ilafc_inertia",
            "ILAFC estimated inertia over time",
            plots.inertia_figure(r, runs, nominal_inertia(res.result.scenarios[0].vehicle)),
        )
    )
    written = []
    for stem, caption, fig in figs:
        fmts = ["png", "svg"] if svg else ["png"]
        for i, fmt in enumerate(fmts):
            path = out / "figures" / f"{stem}.{fmt}"
            if i == len(fmts) - 1:
                plots.save_figure(fig, path)
            else:
                atomic_write(path, lambda p, fig=fig, fmt=fmt: fig.savefig(p, dpi=110, format=fmt))
        written.append((stem, caption))
    return written


def _fmt(v) -> str:
    if v is None or (isinstance(v, float) and np.isnan(v)):
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _md_table(df: pd.DataFrame) -> str:
    cols = list(df.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, row in df.iterrows():
        lines.append("| " + " | ".join(_fmt(row[c]) for c in cols) + " |")
    return "\n".join(lines)


def _report_md(res: StudyResult, figures: list[tuple[str, str]], sensitivity) -> str:
    cfg = res.config
    ch = res.characteristics
    summary = ch[ch.axis == "z"][
        [
            "scheme",
            "disturbance",
            "settling_time",
            "peak_time",
            "steady_state_error",
            "rms_error",
            "rms_error_after_5s",
        ]
    ]
    parts = [
        "# quadafc: the paper's study, reproduced",
        "",
        "Abdelmaksoud, Mailah & Abdallah, IEEE Access 8 (2020): every scheme under the sinusoidal "
        "and the pulsating disturbance, and the body-jerk study of Tables 5 and 6. Produced by "
        "`quadafc study`; every number below is recomputed from the time series it names "
        "(`timeseries/*.csv`). The choices where the paper is silent are in docs/paper-notes.md.",
        "",
        "## Settings",
        "",
        f"- Steps to x = y = z = 1 m, psi = 0 from rest ({cfg.reference} reference), "
        f"{cfg.duration:g} s, RK4 at 1 ms, controller at 1 kHz.",
        f"- Disturbances on {', '.join(cfg.channels)} for the comparison and on "
        f"{', '.join(cfg.jerk_channels)} for the jerk study; sine at 1 {cfg.frequency_unit}.",
        f"- PID derivative filter N = {cfg.filter_coefficient:g}; jerk by {cfg.jerk_method} "
        "differences of the model acceleration at 1 kHz.",
        "",
        "## The paper's claims",
        "",
        _md_table(res.claims),
        "",
        "## Table 5 (sinusoidal disturbance on z): RMS body jerk, ours beside the paper's",
        "",
        _md_table(res.tables["table5"]),
        "",
        "## Table 6 (pulsating disturbance on z)",
        "",
        _md_table(res.tables["table6"]),
        "",
        "Why the jerk numbers differ: with the paper's raw 1 m set-points and a derivative on "
        "the error (N = 100), the t = 0 derivative kick commands u_z = 500 m/s^2 for one sample, "
        "which alone puts the z RMS jerk near 830 m/s^3; the paper's 17.37 cannot come from "
        "this reference and differentiator (docs/paper-notes.md, 'Body jerk'). The improvement "
        "percentages are computed the paper's way (PID with disturbance as the base); the "
        "paper's own Table 6 gives 23 % for z where its text says 18 %. The columns "
        "`rms_jerk_after_5s` and `improvement_after_5s_pct` leave out the start-up transient: "
        "there the disturbance-induced jerk is what remains, and AFC removes most of it.",
        "",
        "## z-axis characteristics",
        "",
        _md_table(summary),
        "",
        "Full table: `characteristics.csv` (every scheme, disturbance and axis).",
        "",
    ]
    if sensitivity is not None:
        parts += [
            "## Sensitivity: do the conclusions survive the unstated choices?",
            "",
            _md_table(sensitivity),
            "",
        ]
    parts += ["## Figures", ""]
    for stem, caption in figures:
        parts += [f"### {caption}", "", f"![{caption}](figures/{stem}.png)", ""]
    return "\n".join(parts)


def _md_to_html(md: str, out: Path) -> str:
    """A small converter for the report's own Markdown (headings, lists, tables, images),
    with figures embedded as base64 so the file stands alone."""
    body, table = [], []

    def flush_table():
        if table:
            rows = [r.strip("|").split("|") for r in table if not set(r) <= set("|-")]
            head, *rest = rows
            body.append(
                "<table><tr>"
                + "".join(f"<th>{html.escape(c.strip())}</th>" for c in head)
                + "</tr>"
                + "".join(
                    "<tr>" + "".join(f"<td>{html.escape(c.strip())}</td>" for c in r) + "</tr>"
                    for r in rest
                )
                + "</table>"
            )
            table.clear()

    for line in md.splitlines():
        if line.startswith("|"):
            table.append(line)
            continue
        flush_table()
        if line.startswith("#"):
            level = len(line) - len(line.lstrip("#"))
            body.append(f"<h{level}>{html.escape(line[level:].strip())}</h{level}>")
        elif line.startswith("!["):
            alt, src = line[2:].split("](")
            data = base64.b64encode((out / src.rstrip(")")).read_bytes()).decode()
            body.append(f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{data}">')
        elif line.startswith("- "):
            body.append(f"<p>&bull; {html.escape(line[2:])}</p>")
        elif line.strip():
            body.append(f"<p>{html.escape(line)}</p>")
    flush_table()
    style = (
        "body{font-family:sans-serif;max-width:1100px;margin:2em auto;line-height:1.4}"
        "table{border-collapse:collapse;font-size:90%}td,th{border:1px solid #ccc;"
        "padding:3px 6px}img{max-width:100%}"
    )
    return (
        f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>quadafc study</title>"
        f"<style>{style}</style></head><body>{''.join(body)}</body></html>"
    )


def write_study(
    res: StudyResult,
    out: str | Path,
    *,
    svg: bool = False,
    sensitivity: pd.DataFrame | None = None,
    progress: Callable[[str], None] | None = None,
) -> Path:
    """Write time series, tables, figures, report.md and report.html under ``out``."""
    say = progress or (lambda _msg: None)
    out = Path(out)
    say(f"writing {len(res.names)} time series")
    for b, name in enumerate(res.names):
        write_csv(out / "timeseries" / f"{name}.csv", res.result.to_dataframe(b))
    write_csv(out / "characteristics.csv", res.characteristics)
    for key, df in res.tables.items():
        write_csv(out / f"{key}.csv", df)
    write_csv(out / "claims.csv", res.claims)
    if sensitivity is not None:
        write_csv(out / "sensitivity.csv", sensitivity)
    say("drawing figures")
    figures = _figures(res, out, svg)
    say("writing the report")
    md = _report_md(res, figures, sensitivity)
    atomic_write(out / "report.md", lambda p: p.write_text(md, encoding="utf-8"))
    page = _md_to_html(md, out)
    atomic_write(out / "report.html", lambda p: p.write_text(page, encoding="utf-8"))
    return out
