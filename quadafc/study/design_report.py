"""Writing the design study: design.csv (the knees), design_points.csv (every held-out
point), design_verdicts.csv, design_untuned.csv, one tuning folder per (setting, scheme), a
figure per setting and report.md / report.html with the answer in numbers."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from quadafc.io import write_csv
from quadafc.study.design import (
    AFC,
    AFC_CUTOFF,
    GOALS,
    HOLDOUT,
    SETTINGS,
    DesignResult,
    filter_delay,
    verdicts,
)
from quadafc.study.report import text_table, write_pages

__all__ = ["all_verdicts", "answer", "headline", "report_md", "write_design"]

_LABEL = {k: label for k, label, _ in SETTINGS}
_E, _J = (f"holdout_{g}_mean" for g in GOALS)
_CE, _CJ = (f"holdout_{g}_ci95" for g in GOALS)


def _g(v: Any, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{float(v):.{digits}g}"


def _pm(mean: Any, half: Any, scale: float = 1.0, digits: int = 3) -> str:
    if mean is None or not math.isfinite(float(mean)):
        return "-"
    h = "" if half is None or not math.isfinite(float(half)) else f" ± {_g(scale * half, 2)}"
    return f"{_g(scale * mean, digits)}{h}"


def _case_means(res: DesignResult, setting: str, scheme: str) -> dict[int, tuple[float, float]]:
    """Held-out case index -> (z error, z jerk) means of the knee over that case's draws."""
    t = res.tunings[(setting, scheme)]
    if t.holdout is None:
        return {}
    runs = t.holdout.runs
    knee = runs[(runs["set"] == "holdout") & (runs["point"] == t.knee)
                & (runs["outcome"] == "completed")]  # fmt: skip
    return {int(c): (float(g[GOALS[0]].mean()), float(g[GOALS[1]].mean()))
            for c, g in knee.groupby("case")}  # fmt: skip


def all_verdicts(res: DesignResult) -> pd.DataFrame:
    """:func:`~quadafc.study.design.verdicts` on each held-out case alone, then on all of
    them together."""
    frames = [verdicts(res, c) for c in range(len(HOLDOUT))] + [verdicts(res)]
    frames = [f for f in frames if not f.empty]
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def _best(rows: pd.DataFrame) -> pd.Series:
    """The row with the largest smaller improvement over PID's knee."""
    gain = np.minimum(1 / rows.error_ratio, 1 / rows.jerk_ratio)
    return rows.loc[gain.idxmax()] if gain.notna().any() else rows.iloc[0]


def _filter(b: pd.Series) -> tuple[float, float] | None:
    """The alpha' filter's cut-off (Hz) and delay (ms) of a verdict row, if it has one."""
    cut = b.get("afc_cutoff_hz")
    if isinstance(cut, float) and math.isfinite(cut):
        return cut, b.filter_delay_ms
    return None


def _clause(sub: pd.DataFrame) -> str:
    """Whether an AFC-family point dominates PID's knee on one held-out case."""
    r = sub.iloc[0]
    afc = sub[sub.scheme.isin(AFC)]
    pid = f"PID's knee {_g(1e3 * r.pid_error)} mm, {_g(r.pid_jerk)} m/s^3"
    dom = afc[afc.dominating > 0]
    if len(dom):
        b = _best(dom)
        f = _filter(b)
        cost = f"; its alpha' filter at {_g(f[0])} Hz adds {_g(f[1], 2)} ms of delay" if f else ""
        sure = ("beyond both 95 % intervals" if b.beyond_interval else
                "but the 95 % intervals overlap in at least one goal")  # fmt: skip
        text = (f"**yes**, {b.scheme} ({b.parameters}) has {_g(b.error_ratio)}x PID's z "
                f"error at {_g(b.jerk_ratio)}x its z jerk, {sure}{cost}; "
                f"{int(dom.dominating.sum())} of {int(afc.points.sum())} AFC-family points "
                "dominate PID's knee")  # fmt: skip
    elif len(afc):
        b = _best(afc)
        text = (f"**no**, none of the AFC family's {int(afc.points.sum())} points dominates "
                f"PID's knee; the closest, {b.scheme}, has {_g(b.error_ratio)}x PID's z "
                f"error at {_g(b.jerk_ratio)}x its z jerk")  # fmt: skip
    else:
        text = "no AFC scheme was tuned here"
    base = sub[~sub.scheme.isin(AFC)]
    others = ", ".join(f"{o.scheme} {int(o.dominating)} of {int(o.points)}"
                       for _, o in base.iterrows())  # fmt: skip
    return f"on the held-out {r.held_out} ({pid}): {text}" + (
        f" (baselines' points dominating it: {others})" if others else ""
    )


def headline(res: DesignResult) -> str:
    """The answer in one sentence: under which settings a tuned AFC-family design
    dominates PID's knee on each held-out case, and the best such design's ratios and
    alpha' filter."""
    v = pd.concat([verdicts(res, c) for c in range(len(HOLDOUT))], ignore_index=True)
    if v.empty:
        return "Nothing to compare (PID and another scheme must be tuned under one setting)."
    afc = v[v.scheme.isin(AFC)]
    parts = []
    for label in HOLDOUT:
        sub = afc[afc.held_out == label]
        yes = sub[sub.dominating > 0]
        where = list(dict.fromkeys(yes.setting))
        if not where:
            parts.append(f"on the held-out {label} under none of the settings tuned")
            continue
        real = yes[yes.setting != "ideal"]
        b = _best(real if len(real) else yes)
        f = _filter(b)
        cut = f", alpha' filtered at {_g(f[0])} Hz ({_g(f[1], 2)} ms)" if f else ""
        n = sub.setting.nunique()
        parts.append(f"on the held-out {label} under {len(where)} of {n} "
                     f"setting{'s' if n != 1 else ''} ({', '.join(where)}; at best "
                     f"{b.scheme} under {b.setting}: {_g(b.error_ratio)}x PID's z error and "
                     f"{_g(b.jerk_ratio)}x its z jerk{cut})")  # fmt: skip
    return "A tuned AFC-family design dominates PID's knee " + "; and ".join(parts) + "."


def answer(res: DesignResult) -> list[str]:
    """One line per setting: on each held-out case, whether an AFC design dominates PID's
    knee, by how much and at what cost; and how many baseline points do."""
    v = pd.concat([verdicts(res, c) for c in range(len(HOLDOUT))], ignore_index=True)
    if v.empty:
        return ["No setting had both PID and another scheme tuned: nothing to compare."]
    out = []
    for setting in dict.fromkeys(v.setting):
        sub = v[v.setting == setting]
        parts = [_clause(sub[sub.held_out == h]) for h in dict.fromkeys(sub.held_out)]
        out.append(f"**{_LABEL.get(setting, setting)}**: " + "; ".join(parts) + ".")
    return out


def _knee_table(res: DesignResult) -> pd.DataFrame:
    rows = []
    for _, k in res.knees.iterrows():
        if "point" not in k or not isinstance(k.get("parameters"), str):
            rows.append({"setting": k.setting, "scheme": k.scheme, "parameters": "nothing "
                         "feasible"})  # fmt: skip
            continue
        cm = _case_means(res, k.setting, k.scheme)
        rows.append({
            "setting": k.setting, "scheme": k.scheme, "knee parameters": k.parameters,
            "train z err (mm)": _g(1e3 * k[f"train_{GOALS[0]}"]),
            "train z jerk": _g(k[f"train_{GOALS[1]}"]),
            "held-out z err (mm)": _pm(k[_E], k[_CE], 1e3),
            "held-out z jerk": _pm(k[_J], k[_CJ]),
            "pulse: err (mm) / jerk": (f"{_g(1e3 * cm[0][0])} / {_g(cm[0][1])}" if 0 in cm
                                       else "-"),
            "sine, new draws: err (mm) / jerk": (f"{_g(1e3 * cm[1][0])} / {_g(cm[1][1])}"
                                                 if 1 in cm else "-"),
            "held-out diverged": int(k.holdout_diverged),
        })  # fmt: skip
    return pd.DataFrame(rows)


def _untuned_table(res: DesignResult) -> pd.DataFrame:
    rows = []
    knees = res.knees.set_index(["setting", "scheme"]) if not res.knees.empty else None
    for _, u in res.untuned.iterrows():
        k = knees.loc[(u.setting, u.scheme)] if knees is not None else None
        ke = k[_E] if k is not None and _E in k else math.nan
        kj = k[_J] if k is not None and _J in k else math.nan
        rows.append({
            "setting": u.setting, "scheme": u.scheme, "paper's values": u.parameters,
            "held-out z err (mm)": _pm(u[_E], u[_CE], 1e3),
            "held-out z jerk": _pm(u[_J], u[_CJ]),
            "diverged": int(u.holdout_diverged),
            "tuned knee / untuned: err, jerk": (f"{_g(ke / u[_E], 2)}, {_g(kj / u[_J], 2)}"
                                                if u.holdout_diverged == 0 else "-"),
        })  # fmt: skip
    return pd.DataFrame(rows)


def _verdict_table(res: DesignResult) -> pd.DataFrame:
    v = pd.concat([verdicts(res, c) for c in range(len(HOLDOUT))], ignore_index=True)
    rows = []
    for _, r in v.iterrows():
        cut = r.get("afc_cutoff_hz")
        rows.append({
            "setting": r.setting, "held out": r.held_out, "scheme": r.scheme,
            "points dominating PID's knee": f"{int(r.dominating)} of {int(r.points)}",
            "best: err / PID's": _g(r.get("error_ratio")),
            "jerk / PID's": _g(r.get("jerk_ratio")),
            "beyond 95 % intervals": "yes" if r.get("beyond_interval") is True else "no",
            "C(it, PID) / C(PID, it)": f"{_g(r.covers_pid, 2)} / {_g(r.covered_by_pid, 2)}",
            "alpha' cut-off (Hz), delay (ms)": (f"{_g(cut)}, {_g(1e3 * filter_delay(cut), 2)}"
                                               if isinstance(cut, float) and math.isfinite(cut)
                                               else "-"),
            "its parameters": r.get("parameters", "-"),
        })  # fmt: skip
    return pd.DataFrame(rows)


def report_md(res: DesignResult, figures: dict[str, str], command: str) -> str:
    cfg = res.config
    lines = [
        "# quadafc design study: can AFC be tuned to beat PID on a realistic vehicle?", "",
        f"Made by `{command}`. Budget: {cfg.budget}; {res.runs:,} runs of {cfg.duration:g} s, "
        f"{res.timing.get('total', math.nan):.0f} s on this machine (of which "
        f"{res.timing.get('compile', math.nan):.0f} s compiling loops)." + (
            " **--quick: a smoke run, too small for conclusions.**" if cfg.quick else ""), "",
        "Each (setting, scheme) is a Pareto search (NSGA-II, pymoo) over its z-loop design "
        f"for two goals, the z RMS error and the z RMS body jerk after {cfg.transient:g} s, "
        f"each aggregated over the training cases by {cfg.aggregate} (the mean of the worse "
        "half); a run that diverges makes the design infeasible. Training: the paper's 1 Hz "
        "sine on z, phi and theta, masses drawn in 0.65 kg +-10 % and seeds drawn for sensor "
        "noise and turbulence. Held out: the paper's pulse disturbance and the sine, under "
        "masses and seeds the search never saw. PID's knee (the front point nearest the ideal "
        "after scaling each goal to [0, 1]) is the PID design the others must beat.", "",
        "## The answer", "", headline(res), "",
    ]  # fmt: skip
    lines += [f"- {s}" for s in answer(res)]
    lines += [
        "",
        "A point dominates PID's knee when both its held-out mean z error and its "
        "held-out mean z jerk are lower. The best point is the one with the largest "
        "smaller improvement, min(PID's error / its error, PID's jerk / its jerk).",
        "",
    ]
    lines += [
        "## Against PID's knee, on each held-out case",
        "",
        text_table(_verdict_table(res)),
        "",
    ]
    lines += [
        "## The knees",
        "",
        "z error in mm, z jerk in m/s^3; held-out values are means "
        "with the half-width of the Student-t 95 % interval over the held-out cases "
        "(pulse and sine together, so the intervals are wide: the two disturbances "
        "differ); then each held-out disturbance alone.",
        "",
        text_table(_knee_table(res)),
        "",
    ]
    if not res.untuned.empty:
        lines += ["## What tuning buys", "", "The same parameters at the paper's values (and "
                  "the baselines' defaults) on the same held-out cases.", "",
                  text_table(_untuned_table(res)), ""]  # fmt: skip
    lines += ["## The fronts", ""]
    for setting, stem in figures.items():
        lines += [
            f"### {_LABEL.get(setting, setting)}",
            "",
            f"![{setting}](figures/{stem}.png)",
            "",
        ]
    lines += ["## The settings", ""]
    for key, label, spec in SETTINGS:
        if key in cfg.settings:
            lines.append(f"- `{key}`: {label}; scenario keys `{_flat(spec) or 'none'}`.")
    lines += [
        "",
        f"AFC schemes under a setting with sensors also tune their alpha' filter "
        f"(`sensors.afc_filter_order = 2`, `{AFC_CUTOFF[0]}` in {AFC_CUTOFF[1]}). The "
        "per-tuning folders (`tunings/SETTING-SCHEME/`) hold each search's "
        "`pareto.csv`, `holdout.csv`, `holdout_runs.csv`, `history.csv`, `front.png` "
        "and the knee's `best.toml`.",
        "",
    ]
    return "\n".join(lines)


def _flat(d: dict, prefix: str = "") -> str:
    parts = []
    for k, v in d.items():
        if isinstance(v, dict):
            parts.append(_flat(v, f"{prefix}{k}."))
        else:
            parts.append(f"{prefix}{k} = {v:g}" if isinstance(v, float) else f"{prefix}{k} = {v}")
    return ", ".join(p for p in parts if p)


def _figure(res: DesignResult, setting: str) -> Any:
    from quadafc import plots

    fronts: dict[str, Any] = {}
    held: dict[str, dict[str, Any]] = {label: {} for label in HOLDOUT}
    pts = res.points
    for (s, scheme), t in res.tunings.items():
        if s != setting:
            continue
        fronts[scheme] = t.front_f
        mine = pts[(pts.setting == s) & (pts.scheme == scheme)] if not pts.empty else pts
        for c, label in enumerate(HOLDOUT):
            col = f"c{c}_{GOALS[0]}_mean"
            if mine.empty or col not in mine:
                continue
            knee = np.flatnonzero(mine["knee"].to_numpy())
            held[label][scheme] = {
                "x": mine[col].to_numpy(), "y": mine[f"c{c}_{GOALS[1]}_mean"].to_numpy(),
                "xerr": np.nan_to_num(mine[f"c{c}_{GOALS[0]}_ci95"].to_numpy()),
                "yerr": np.nan_to_num(mine[f"c{c}_{GOALS[1]}_ci95"].to_numpy()),
                "knee": int(knee[0]) if knee.size else None}  # fmt: skip
    labels = ("z RMS error after the transient [m]", "z RMS body jerk [m/s^3]")
    return plots.design_figure(fronts, held, labels, f"design study: {_LABEL.get(setting)}")


def write_design(res: DesignResult, out: str | Path, *,
                 command: str = "quadafc study --design", svg: bool = False,
                 progress: Callable[[str], None] | None = None) -> Path:  # fmt: skip
    """Write the study's tables, tuning folders, figures and report into ``out``."""
    from quadafc import plots
    from quadafc.sweeps.tune import write_outputs

    say = progress or (lambda _msg: None)
    out = Path(out)
    write_csv(out / "design.csv", res.knees)
    write_csv(out / "design_points.csv", res.points)
    write_csv(out / "design_verdicts.csv", all_verdicts(res))
    write_csv(out / "design_untuned.csv", res.untuned)
    for (setting, scheme), t in res.tunings.items():
        d = out / "tunings" / f"{setting}-{scheme}"
        d.mkdir(parents=True, exist_ok=True)
        write_outputs(d, t, f"{command} ({setting}, {scheme})")
    say("drawing figures")
    figures = {}
    for setting in dict.fromkeys(s for s, _ in res.tunings):
        stem = f"design_{setting}"
        plots.save_figure(_figure(res, setting), out / "figures" / stem,
                          ["png", "svg"] if svg else ["png"])  # fmt: skip
        figures[setting] = stem
    md = report_md(res, figures, command)
    write_pages(out, md, "quadafc design study")
    return out
