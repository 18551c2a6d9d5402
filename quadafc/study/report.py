"""Writing the study: time series, tables, figures and the report (Markdown and HTML)."""

from __future__ import annotations

import base64
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
from markdown_it import MarkdownIt

from quadafc.analysis.jerk import jerk, logged, rms
from quadafc.io import atomic_write, write_csv
from quadafc.study.figures import StudyFigures
from quadafc.study.paper import (
    CASES,
    CLOSEST,
    PAPER_IMPROVEMENT,
    PAPER_TABLE5,
    PARTLY,
    TRANSIENT,
    StudyResult,
)

__all__ = ["text_table", "write_pages", "write_study", "write_study_mat"]

#: s; the share of the z jerk in the first START seconds tells a start-up kick from the rest
START = 0.1


def _fmt(v) -> str:
    if v is None or (isinstance(v, float) and np.isnan(v)):
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v).replace("|", "\\|")


#: Column headers as the report shows them, with units; the CSVs keep the plain names.
HEADERS = {
    "judged_on": "judged on",
    "rms_jerk": "RMS jerk [m/s³]",
    "paper_rms_jerk": "paper's RMS jerk [m/s³]",
    "improvement_pct": "improvement [%]",
    "paper_improvement_pct": "paper's improvement [%]",
    "rms_jerk_after_5s": f"RMS jerk after {TRANSIENT:g} s [m/s³]",
    "improvement_after_5s_pct": f"improvement after {TRANSIENT:g} s [%]",
    "timeseries": "time series",
    "settling_time": "settling time [s]",
    "peak_time": "peak time [s]",
    "steady_state_error": "steady-state error [m]",
    "overshoot": "overshoot [%]",
    "rms_error": "RMS error [m]",
    "rms_error_after_5s": f"RMS error after {TRANSIENT:g} s [m]",
}


def _md_table(df: pd.DataFrame) -> str:
    """A Markdown table with unit-bearing headers; numeric columns right-aligned."""
    cols = list(df.columns)
    numeric = [pd.api.types.is_numeric_dtype(df[c]) for c in cols]
    lines = [
        "| " + " | ".join(HEADERS.get(c, c) for c in cols) + " |",
        "|" + "".join("---:|" if n else "---|" for n in numeric),
    ]
    for _, row in df.iterrows():
        cells = [_fmt(row[c]) for c in cols]
        if "timeseries" in cols:  # a link to the file the row was computed from
            i = cols.index("timeseries")
            cells[i] = f"[{Path(cells[i]).name}]({cells[i]})"
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def text_table(df: pd.DataFrame) -> str:
    """A Markdown table of ``df``'s cells as they are (already formatted text), a ``|`` in a
    cell escaped: the studies' report tables."""
    cols = list(df.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, row in df.iterrows():
        lines.append("| " + " | ".join(str(row[c]).replace("|", "\\|") for c in cols) + " |")
    return "\n".join(lines)


def _num(v: float, digits: int = 4) -> str:
    """``digits`` significant digits in positional notation (prose reads 50130, not 5.013e+04)."""
    if abs(v) < 1e-9:  # rounding noise, e.g. u_z at hover
        return "0"
    return np.format_float_positional(v, precision=digits, unique=False, fractional=False, trim="-")


def _reference_text(scn) -> str:
    ref = scn.reference
    target = f"x = {ref.x:g} m, y = {ref.y:g} m, z = {ref.z:g} m, psi = {ref.psi:g} rad"
    if ref.kind == "step":
        return f"a step at t = {ref.start_time:g} s to {target} (the paper's raw set-points)"
    if ref.kind == "prefiltered_step":
        return (
            f"a step at t = {ref.start_time:g} s to {target} through a first-order prefilter of "
            f"time constant {ref.tau:g} s"
        )
    if ref.kind == "min_jerk":
        return (
            f"a {ref.duration:g} s minimum-jerk quintic from t = {ref.start_time:g} s to {target}"
        )
    return f"{ref.kind} reference to {target}"


def _jerk_text(res: StudyResult) -> str:
    """Why our whole-run jerk differs from the paper's, in numbers measured on this run."""
    cfg, r = res.config, res.result
    b = res.index("pid_none")
    scn, s = r.scenarios[b], r.series(b)
    t = s["t"]
    st = cfg.jerk_sample_time
    j = logged(
        jerk(s["accel"][:, 2], r.sample_time, cfg.jerk_method, sample_time=st), r.sample_time, st
    )
    t = logged(t, r.sample_time, st)
    early = t < START
    share = float(np.sum(j[early] ** 2) / np.sum(j**2))
    whole, rest = float(rms(j)), float(rms(j[~early]))
    paper = PAPER_TABLE5[CASES[0]][2]
    u1, hover = float(s["u"][0, 0]), scn.vehicle.hover_thrust
    u_z = u1 / scn.vehicle.mass - scn.vehicle.gravity
    peak = int(np.argmax(np.abs(j)))
    carried = f"all but {100 * (1 - share):.2g} %" if share > 0.99 else f"{100 * share:.3g} %"
    text = [
        f"Why the jerk numbers differ: in the run of PID without disturbance ({cfg.reference} "
        f"reference, derivative filter N = {cfg.filter_coefficient:g}, jerk by "
        f"{cfg.jerk_method} differences at {1 / (st or r.sample_time):g} Hz), the first control "
        f"sample commands U1 = {_num(u1)} N, against {_num(hover)} N to hover (u_z = {_num(u_z)} "
        f"m/s²). The largest z jerk, {_num(abs(j[peak]))} m/s³, comes at t = {t[peak]:g} s, "
        f"and the first {START:g} s carry {carried} of the z jerk's mean square. The z RMS jerk "
        f"is {_num(whole)} m/s³ over the whole run ({_num(whole / paper, 3)} times the "
        f"paper's {paper:g}) and {_num(rest)} m/s³ from t = {START:g} s on."
    ]
    if share > 0.5:
        cause = (
            "the derivative kick of a raw set-point step"
            if u1 > 2 * hover and cfg.reference == "step"
            else "the start-up transient"
        )
        text.append(
            f"So the whole-run figures measure {cause}, not the disturbance, and the paper's "
            f"{paper:g} cannot come from this reference and differentiator "
            "(docs/paper-notes.md, 'Body jerk')."
        )
    t5, t6 = res.tables["table5"], res.tables["table6"]

    def z(t, col):
        return float(t[(t.case == CASES[2]) & (t.motion == "z")][col].iloc[0])

    text.append(
        "The improvement percentages are computed the paper's way, with PID with disturbance as "
        f"the base; the paper's own Table 6 gives {z(t6, 'paper_improvement_pct'):.1f} % for z "
        f"where its text says {PAPER_IMPROVEMENT['pulse'][2]:g} %. The columns after "
        f"{TRANSIENT:g} s (`rms_jerk_after_5s` and `improvement_after_5s_pct` in table5.csv and "
        f"table6.csv) leave out the first {TRANSIENT:g} s: there ILAFC's z jerk improvement "
        "over PID is "
        f"{z(t5, 'improvement_after_5s_pct'):.1f} % (sine) and "
        f"{z(t6, 'improvement_after_5s_pct'):.1f} % (pulse), against "
        f"{z(t5, 'improvement_pct'):.1f} % and {z(t6, 'improvement_pct'):.1f} % over the whole "
        "run (a negative improvement is a rise). That after-transient figure is ours, not the "
        "paper's measure, and the claims table judges it on a row of its own."
    )
    return " ".join(text[:-1]) + "\n\n" + text[-1]


def _report_md(res: StudyResult, figures: list[tuple[str, str]], sensitivity) -> str:
    cfg = res.config
    scn = res.result.scenarios[res.index("pid_none")]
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
    control_dt = scn.control_dt or scn.dt
    claims = res.claims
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
        f"- Reference: {_reference_text(scn)}, from rest; {cfg.duration:g} s, fixed-step RK4 at "
        f"{1e3 * scn.dt:g} ms, controller every {1e3 * control_dt:g} ms.",
        f"- Disturbances on {', '.join(cfg.channels)} for the comparison and on "
        f"{', '.join(cfg.jerk_channels)} for the jerk study; sine at 1 {cfg.frequency_unit}.",
        f"- PID derivative filter N = {cfg.filter_coefficient:g}; jerk by {cfg.jerk_method} "
        f"differences of the model acceleration at "
        f"{1 / (cfg.jerk_sample_time or res.result.sample_time):g} Hz.",
        "",
        "## The paper's claims",
        "",
        "A claim is **reproduced** when every case meets the paper's figure, **partly** when "
        f"every case reaches at least {100 * PARTLY:g} % of the paper's effect (for a "
        "comparison the paper states without a number: when it holds in at least "
        f"{100 * PARTLY:g} % of the cases), and **not reproduced** otherwise. Claims on the "
        "paper's own measure (whole-run RMS jerk, as in Tables 5 and 6) are judged on it; rows "
        "marked *ours, not the paper's* use a measure of ours, shown beside it and never in "
        "its place."
        + (
            f" The column *{CLOSEST}* gives the same figures (and verdict) under the setting "
            "`quadafc study --fit-paper` found closest to Tables 5 and 6 (package file "
            '`quadafc/study/paper-fit.toml`; docs/paper-notes.md, "Body jerk"): an option, '
            "not the default."
            if CLOSEST in claims
            else ""
        ),
        "",
        _md_table(
            claims[[c for c in ("claim", "paper", "ours", CLOSEST, "verdict") if c in claims]]
        ),
        "",
        "How each claim is judged:",
        "",
        _md_table(claims[["claim", "judged_on", "measure", "rule"]]),
        "",
        "## Table 5 (sinusoidal disturbance on z): RMS body jerk, ours beside the paper's",
        "",
        _md_table(res.tables["table5"]),
        "",
        "## Table 6 (pulsating disturbance on z)",
        "",
        _md_table(res.tables["table6"]),
        "",
        _jerk_text(res),
        "",
        "## z-axis characteristics",
        "",
        _md_table(summary),
        "",
        "Full table: `characteristics.csv` (every scheme, disturbance and axis).",
        "",
    ]
    if sensitivity is not None:
        # claims down the side, variants across: the claim texts are long, the verdicts short
        sens = sensitivity.set_index("variant").T.reset_index(names="claim")
        variants = list(sens.columns[1:])
        parts += [
            "## Sensitivity: do the conclusions survive the unstated choices?",
            "",
            "Each column is the whole study rerun with one choice changed (`sensitivity.csv`); "
            "the last rows give each variant's RMS body jerk beside the paper's Tables 5 and 6."
            + (
                " The variants are split over tables that fit the page."
                if len(variants) > 5
                else ""
            ),
            "",
        ]
        for i in range(0, len(variants), 5):  # at most 5 variant columns per table
            parts += [_md_table(sens[["claim", *variants[i : i + 5]]]), ""]
    parts += ["## Figures", ""]
    for stem, caption in figures:
        parts += [f"### {caption}", "", f"![{caption}](figures/{stem}.png)", ""]
    return "\n".join(parts)


_STYLE = """
body { font-family: system-ui, sans-serif; max-width: 1100px; margin: 2em auto;
       padding: 0 1em; line-height: 1.45; color: #222; }
.table-wrap { overflow-x: auto; max-width: 100%; margin: 0.8em 0; }
table { border-collapse: collapse; font-size: 88%; }
th, td { border: 1px solid #ccc; padding: 3px 6px; vertical-align: top; }
th { background: #f2f2f2; text-align: left; }
/* in a table of eight or more columns the first (a label) keeps room to read */
tr > :first-child:nth-last-child(n+8) { min-width: 13em; }
code { font-size: 92%; background: #f4f4f4; padding: 0 2px; }
img { max-width: 100%; height: auto; }
"""


def write_pages(out: Path, md: str, title: str) -> None:
    """``report.md`` and its standalone ``report.html`` (titled ``title``) into ``out``,
    each written atomically."""
    atomic_write(out / "report.md", lambda p: p.write_text(md, encoding="utf-8"))
    page = _md_to_html(md, out).replace("<title>quadafc study</title>",
                                        f"<title>{title}</title>")  # fmt: skip
    atomic_write(out / "report.html", lambda p: p.write_text(page, encoding="utf-8"))


def _md_to_html(md: str, out: Path) -> str:
    """Render the report's Markdown with markdown-it-py (CommonMark and tables); each table in
    a scroll container, each figure embedded as base64 so the file stands alone."""
    renderer = MarkdownIt("commonmark", {"html": False}).enable("table")
    default_image = renderer.renderer.rules["image"]

    def image(self, tokens, idx, options, env):
        tok = tokens[idx]
        src = str(tok.attrGet("src"))
        data = base64.b64encode((out / src).read_bytes()).decode()
        tok.attrSet("src", f"data:image/png;base64,{data}")
        return default_image(tokens, idx, options, env)

    renderer.add_render_rule("image", image)
    renderer.add_render_rule("table_open", lambda *a: '<div class="table-wrap"><table>\n')
    renderer.add_render_rule("table_close", lambda *a: "</table></div>\n")
    body = renderer.render(md)
    return (
        "<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
        "<meta name='viewport' content='width=device-width, initial-scale=1'>"
        f"<title>quadafc study</title><style>{_STYLE}</style></head>\n"
        f"<body>\n{body}</body></html>\n"
    )


def write_study(
    res: StudyResult,
    out: str | Path,
    *,
    svg: bool = False,
    sensitivity: pd.DataFrame | None = None,
    progress: Callable[[str], None] | None = None,
    mat: bool = False,
    figures: StudyFigures | None = None,
    csv_digits: int | None = None,
) -> Path:
    """Write time series, tables, figures, report.md and report.html under ``out`` (with
    ``mat``, study.mat too: :func:`write_study_mat`). ``csv_digits``: the time series'
    floats rounded to that many significant digits (:func:`quadafc.io.write_csv`).

    ``figures``: the :class:`~quadafc.study.figures.StudyFigures` the study's figures were
    submitted to as it ran (``quadafc study`` draws them in worker processes, made before
    the simulation); its ``svg`` is used. Without, they are drawn here, in process."""
    say = progress or (lambda _msg: None)
    out = Path(out)
    own = figures is None
    figs = StudyFigures(res.config, svg=svg, workers=0) if figures is None else figures
    say(f"writing {len(res.names)} time series (beside the figures)")
    # pyarrow's CSV writer releases the GIL: two threads write the time series while this
    # one writes the tables and the figures (drawn in worker processes or here); every file
    # still goes through atomic_write
    from concurrent.futures import ThreadPoolExecutor

    pool = ThreadPoolExecutor(max_workers=2, thread_name_prefix="quadafc-csv")
    jobs = []
    try:
        figs.submit_all(res)  # before the CSVs take the time of this process
        for b, name in enumerate(res.names):
            df = res.result.to_dataframe(b)
            jobs.append(pool.submit(write_csv, out / "timeseries" / f"{name}.csv", df,
                                    csv_digits))  # fmt: skip
        written = _write_rest(res, out, figs, sensitivity, say, mat)
    finally:
        pool.shutdown(wait=True)
        if own:
            figs.close()
    for j in jobs:
        j.result()  # a failed write raises here, before the report claims the files
    say("writing the report")
    md = _report_md(res, written, sensitivity)
    atomic_write(out / "report.md", lambda p: p.write_text(md, encoding="utf-8"))
    page = _md_to_html(md, out)
    atomic_write(out / "report.html", lambda p: p.write_text(page, encoding="utf-8"))
    return out


def _write_rest(res: StudyResult, out: Path, figs: StudyFigures, sensitivity: pd.DataFrame | None,
                say: Callable[[str], None], mat: bool) -> list[tuple[str, str]]:  # fmt: skip
    """The tables, study.mat and the figures (the time series are written beside them);
    returns the figures."""
    write_csv(out / "characteristics.csv", res.characteristics)
    for key, df in res.tables.items():
        write_csv(out / f"{key}.csv", df)
    write_csv(out / "claims.csv", res.claims)
    if sensitivity is not None:
        write_csv(out / "sensitivity.csv", sensitivity)
    if mat:
        say("writing study.mat")
        write_study_mat(res, out / "study.mat", sensitivity)
    where = "in worker processes" if figs.pool.parallel else "in process"
    say(f"{'writing' if figs.pool.parallel else 'drawing'} figures (drawn {where})")
    return figs.write(res, out)


def write_study_mat(res: StudyResult, path: str | Path, sensitivity: pd.DataFrame | None = None):
    """The study as a MATLAB file (docs/export.md): ``cases``, a struct with one run struct
    per case (``cases.pid_afc_sine.z``; the case's name sanitised, the original in
    ``cases.X.name``), ``tables``, a struct of the study's tables as structs of column vectors
    (``characteristics``, ``table5``, ``table6``, ``claims``, ``sensitivity`` when computed),
    and ``renamed``."""
    from quadafc.export.matlab import Names, renamed_cell, run_struct, table_struct, write_mat
    from quadafc.io import json_safe

    renamed: list[tuple[str, str]] = []
    names = Names("cases", renamed)
    cases = {}
    for b, name in enumerate(res.names):
        f = names(name)
        scn = res.result.scenarios[b]
        cases[f] = run_struct(res.result.to_dataframe(b), name=name, scenario=scn.to_dict(),
                              metrics=json_safe(res.result.metrics(b)), path=f"cases.{f}",
                              renamed=renamed)  # fmt: skip
    frames = {"characteristics": res.characteristics, **res.tables, "claims": res.claims}
    if sensitivity is not None:
        frames["sensitivity"] = sensitivity
    tables = {k: table_struct(df, f"tables.{k}", renamed) for k, df in frames.items()}
    return write_mat(path, {"cases": cases, "tables": tables, "renamed": renamed_cell(renamed)})
