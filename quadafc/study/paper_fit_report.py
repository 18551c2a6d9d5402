"""Writing the paper fit (``quadafc study --fit-paper``): the best setting's numbers beside
the paper's, the settings it used, the subsets' fits judged on each other, the profiles, the
complexity table, every candidate, and report.md / report.html with the verdict."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd

from quadafc import _toml
from quadafc.io import atomic_write, write_csv
from quadafc.study.paper_fit import (
    DIM,
    SUBSET_LABELS,
    SUBSETS,
    TARGETS,
    USED,
    WITHIN,
    FitResult,
    residuals,
)
from quadafc.study.report import _md_table, write_pages

__all__ = ["front_table", "paper_inconsistency", "subset_table", "verdict", "write_fit"]


def _pct(ratio: float) -> str:
    if not math.isfinite(ratio):
        return "-"
    v = round(100 * (ratio - 1))
    return "0 %" if v == 0 else f"{v:+d} %"


def subset_table(res: FitResult) -> pd.DataFrame:
    """Rows: the best candidate for each subset of the numbers; columns: its misfit on each
    subset (a subset fitted well whose best misfits another shows the two conflict)."""
    rows = []
    for sub, r in res.best.items():
        c = res.candidates.loc[r]
        row = {"fitted to": SUBSET_LABELS[sub], "candidate": int(r)}
        for s in SUBSETS:
            row[f"misfit: {SUBSET_LABELS[s]}"] = float(c[f"misfit_{s}"])
        row["numbers within 10 %"] = _within(res, int(r))
        rows.append(row)
    return pd.DataFrame(rows)


def _within(res: FitResult, row: int) -> str:
    vals = np.array([res.candidates.loc[row, t.key] for t in TARGETS], dtype=float)
    r = residuals(vals, res.config.paper)
    return f"{int(np.sum(np.abs(r) <= math.log(WITHIN)))} of {len(TARGETS)}"


def paper_inconsistency() -> list[str]:
    """Where the paper's text and tables disagree with each other (no simulation needed)."""
    out = []
    for t in TARGETS:
        if t.kind != "improvement":
            continue
        pid = next(c for c in TARGETS if c.kind == "cell" and c.disturbance == t.disturbance
                   and c.scheme == "pid" and c.axis == t.axis)  # fmt: skip
        il = next(c for c in TARGETS if c.kind == "cell" and c.disturbance == t.disturbance
                  and c.scheme == "pid-ilafc" and c.axis == t.axis)  # fmt: skip
        table_imp = 100 * (1 - il.paper / pid.paper)
        text_imp = 100 * (1 - t.paper)
        floor = abs(math.log(t.paper * pid.paper / il.paper))
        if abs(table_imp - text_imp) > 1.0:
            out.append(
                f"the text's {t.disturbance} {t.axis} improvement, {text_imp:.0f} %, and the "
                f"table's ({pid.paper:g} to {il.paper:g} m/s³: {table_imp:.1f} %) cannot both "
                f"hold: ILAFC's {t.axis} jerk would have to be {pid.paper * t.paper:.2f} m/s³, "
                f"not {il.paper:g} (a misfit floor of |ln({t.paper:.3f} / "
                f"{il.paper / pid.paper:.3f})| = {floor:.3f}"
                " on that pair, whatever the setting)"
            )
    return out


def front_table(res: FitResult) -> pd.DataFrame:
    """The trade-off between the z and the x, y numbers over every candidate tried: the
    candidates no other beats on both misfits (:func:`quadafc.optimize.pareto.nondominated`),
    ordered by the z misfit, one per pair of misfits."""
    from quadafc.optimize.pareto import nondominated

    c = res.candidates
    f = c[["misfit_z", "misfit_xy"]].to_numpy(dtype=float)
    ok = np.flatnonzero(f.max(axis=1) < 10.0)
    # in two goals the front lies on the staircase of running minima: keep that (a small
    # superset, ties included), then the exact test on it (all pairs of every row would
    # not fit in memory)
    order = ok[np.lexsort((f[ok, 1], f[ok, 0]))]
    run_min = np.minimum.accumulate(f[order, 1])
    stair = order[f[order, 1] <= run_min]
    idx = stair[nondominated(f[stair])]
    front = c.iloc[idx].sort_values("misfit_z", kind="stable")
    front = front.drop_duplicates(["misfit_z", "misfit_xy"])  # the same setting found again
    return pd.DataFrame({"candidate": front.index, "misfit: z only": front.misfit_z,
                         "misfit: x and y only": front.misfit_xy,
                         "misfit: all numbers": front.misfit_all})  # fmt: skip


def verdict(res: FitResult) -> str:
    """The answer in one paragraph."""
    nums = res.numbers()
    m = float(res.candidates.loc[res.best["all"], "misfit_all"])
    within = int(np.sum(np.abs(nums.log_ratio) <= math.log(WITHIN)))
    worst = nums.iloc[int(np.nanargmax(np.abs(nums.log_ratio)))]
    n_cand = len(res.candidates)
    used = res.importance[res.importance.used]
    if within == len(nums):
        return (f"Setting S (below, {len(used)} settings moved from quadafc's defaults) "
                f"reproduces all {len(nums)} numbers within 10 % (misfit {m:.3f}), found among "
                f"{n_cand:,} settings ({res.runs:,} runs).")  # fmt: skip
    z = res.candidates.loc[res.best.get("z", res.best["all"])]
    xy = res.candidates.loc[res.best.get("xy", res.best["all"])]
    text = (
        f"No setting in this space ({len(res.config.dims)} settings, {n_cand:,} tried, "
        f"{res.runs:,} runs of {res.config.base.duration:g} s) reproduces the "
        f"{len(nums)} numbers: the best misfit is {m:.3f} (a typical number "
        f"{100 * (math.exp(m) - 1):.0f} % off), {within} of {len(nums)} within 10 %, the worst "
        f"{worst.number} at {worst.ours:.3g} against {worst.paper:.3g} ({_pct(worst.ratio)})."
    )
    if "z" in res.best and "xy" in res.best:
        text += (
            f" Fitted alone, the z numbers reach a misfit of {z.misfit_z:.3f} and the x, y "
            f"numbers {xy.misfit_xy:.3f}; the best z fit misfits x and y by {z.misfit_xy:.3f}, "
            f"the best x, y fit misfits z by {xy.misfit_z:.3f}."
        )
    return text


def _origin_note(res: FitResult) -> str:
    """Says so when the last profile round found a better setting than the one it was
    drawn around (the rounds stop at ``profile_rounds``)."""
    origin = float(res.profiles[res.profiles.is_best].misfit.min())
    m = float(res.candidates.loc[res.best["all"], "misfit_all"])
    if origin <= m + 1e-12:
        return ""
    return (f" The profiles are drawn around the setting of misfit {origin:.4f}; their last "
            f"round found the best, {m:.4f}, and the rounds stopped there.")  # fmt: skip


def _numbers_table(res: FitResult) -> pd.DataFrame:
    nums = res.numbers()
    return pd.DataFrame({
        "number": nums.number,
        "paper": [f"{v:.4g}" for v in nums.paper],
        "best fit": [f"{v:.4g}" for v in nums.ours],
        "ours / paper": [_pct(v) for v in nums.ratio],
        "ln ratio": [f"{v:+.3f}" for v in nums.log_ratio],
        "weight": nums.weight,
    })  # fmt: skip


def _settings_table(res: FitResult) -> pd.DataFrame:
    imp = res.importance
    rows = []
    for _, r in imp.iterrows():
        d = DIM[r.setting]
        unit = f" [{d.unit}]" if d.unit else ""
        rows.append({"setting": r.setting + unit, "best fit": _v(r.best), "quadafc default":
                     _v(r.default), "misfit reset to the default": f"{r.misfit_reset:.3f}",
                     "used": "yes" if r.used else "no"})  # fmt: skip
    return pd.DataFrame(rows)


def _v(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _space_table(res: FitResult) -> pd.DataFrame:
    rows = []
    for name in res.config.dims:
        d = DIM[name]
        if d.scale == "choice":
            rng = ", ".join(",".join(c) if isinstance(c, tuple) else str(c) for c in d.choices)
        else:
            rng = f"{d.lo:g} to {d.hi:g}" + (" (log)" if d.scale != "linear" else "")
        rows.append({"setting": name, "unit": d.unit or "-", "range": rng, "why": d.why})
    return pd.DataFrame(rows)


def _complexity_table(res: FitResult) -> pd.DataFrame:
    c = res.complexity
    return pd.DataFrame({
        "free settings": c.free_settings,
        "which": c.settings,
        "misfit": [f"{v:.3f}" for v in c.misfit],
        "worst number off by": [f"{v:.0f} %" if math.isfinite(v) else "-" for v in c.worst_pct],
        "within 10 %": [f"{a} of {b}" for a, b in zip(c.within_10pct, c["of"], strict=True)],
    })  # fmt: skip


def report_md(res: FitResult, figures: dict[str, str], command: str) -> str:
    cfg = res.config
    n_cand = len(res.candidates)
    per_search = res.candidates.search.value_counts()
    budget = ", ".join(f"{k} {v:,}" for k, v in per_search.items())
    default_m = float(res.candidates.loc[0, "misfit_all"])
    used = res.importance[res.importance.used]
    lines = [
        "# Settling the body-jerk tables: a documented search",
        "",
        f"Made by `{command}` (seed {cfg.seed}). {n_cand:,} settings were tried "
        f"({budget}), {res.runs:,} runs of {cfg.base.duration:g} s, in "
        f"{res.timing['total']:.0f} s ({res.timing['simulate']:.0f} s simulating). The search: "
        f"differential evolution over {len(cfg.dims)} settings, population "
        f"{cfg.popsize} per setting, {cfg.generations} generations after the first; each "
        f"subset's search, and the whole fit restarted after them, {cfg.subset_generations}, each "
        "started from the best candidates so far.",
        "",
        "## The answer",
        "",
        verdict(res),
        "",
        f"quadafc's default setting (the paper's raw step, every sample) misfits by "
        f"{default_m:.3f}. The best fit moves {len(used)} of {len(cfg.dims)} settings in a way "
        f"that matters (resetting it to quadafc's default raises the misfit by at least {USED:g}"
        f"): {', '.join(used.setting) or 'none'}. **A fit with this many free settings to "
        f"{len(TARGETS)} numbers proves little about how the paper's figures were made**: it "
        "says which settings *could* give them, and, where even the best fails, that these "
        "settings cannot. The defaults are not changed; the best setting is in `setting.toml` "
        "(`quadafc study --setting setting.toml` runs the whole study under it).",
        "",
    ]
    inc = paper_inconsistency()
    if inc:
        lines += ["The paper disagrees with itself, so no setting can fit every number:", ""]
        lines += [f"- {s}." for s in inc] + [""]
    lines += [
        "## The best setting's numbers beside the paper's",
        "",
        "Each number as its log-ratio, ours over the paper's; the misfit is the weighted RMS "
        "of these (the PID row without disturbance is printed in both tables: weight 2). An "
        "improvement enters as the fraction of PID's jerk ILAFC keeps, so 59 % is 0.41.",
        "",
        _md_table(_numbers_table(res)),
        "",
        f"![ours over the paper's per number]({figures['numbers']})",
        "",
        "## The settings, from the one the fit needs most",
        "",
        _md_table(_settings_table(res)),
        "",
        "## Subsets of the numbers",
        "",
        "The search again, fitted to a subset only. A subset that fits well while its best "
        "misfits the rest is a group of numbers this model cannot give together with the "
        "others.",
        "",
        _md_table(subset_table(res)),
        "",
        "Every candidate tried, by its z misfit and its x, y misfit; the line joins those no "
        "other beats on both (the trade-off this space allows between the two groups):",
        "",
        f"![z against x, y]({figures['front']})",
        "",
        "## Profiles: what the fit depends on",
        "",
        "Each setting moved alone over its range from the best fit (the others kept). A flat "
        "profile is a setting the fit does not need; a sharp one is a setting it rests on."
        + _origin_note(res),
        "",
        f"![profiles]({figures['profiles']})",
        "",
        "## The fit's complexity",
        "",
        "The settings ordered by what the best fit needs (the table above), and a search with "
        "only the first k of them free, the others at quadafc's defaults (k = 0: the defaults; "
        "the last row: every setting free).",
        "",
        _md_table(_complexity_table(res)),
        "",
        "## The search space",
        "",
        _md_table(_space_table(res)),
        "",
        "## Files",
        "",
        "- `numbers.csv`: the table above; `settings.csv`: the settings and their cost; "
        "`subsets.csv`, `profiles.csv`, `complexity.csv`, `front.csv` (the z against x, y "
        "trade-off).",
        "- `candidates.csv`: every setting tried (its search and generation, every setting's "
        "value, every number and each subset's misfit, and which runs diverged).",
        "- `setting.toml`: the best setting as a study setting file.",
        "",
    ]
    return "\n".join(lines)


def _text_objects(df: pd.DataFrame) -> pd.DataFrame:
    """Columns of mixed values (a setting's value: a number or a choice) as text."""
    df = df.copy()
    for c in df.columns:
        if df[c].dtype == object:
            df[c] = df[c].map(str)
    return df


def write_fit(
    res: FitResult,
    out: str | Path,
    *,
    command: str = "quadafc study --fit-paper",
    svg: bool = False,
    progress: Callable[[str], None] | None = None,
) -> Path:
    """Write the fit's tables, figures, setting file and report into ``out``."""
    from quadafc import plots

    say = progress or (lambda _msg: None)
    out = Path(out)
    nums = res.numbers()
    for name, df in (("numbers", nums), ("settings", res.importance),
                     ("subsets", subset_table(res)), ("profiles", res.profiles),
                     ("complexity", res.complexity), ("candidates", res.candidates)):  # fmt: skip
        write_csv(out / f"{name}.csv", _text_objects(df))
    m = float(res.candidates.loc[res.best["all"], "misfit_all"])
    header = (
        f"The best setting of {command} (misfit {m:.4f}, candidate {res.best['all']}).\n"
        "Run the study under it: quadafc study --setting FILE"
    )
    text = _toml.dumps({"study": res.setting.to_dict()}, header=header)
    atomic_write(out / "setting.toml", lambda p: p.write_text(text, encoding="utf-8"))
    say("drawing figures")
    fmts = ["png", "svg"] if svg else ["png"]
    default_m = float(res.candidates.loc[0, "misfit_all"])
    title = f"Best fit (misfit {m:.3f}) against Tables 5-6 and the text"
    plots.save_figure(plots.fit_numbers_figure(nums, title), out / "figures" / "fit_numbers", fmts)
    plots.save_figure(plots.fit_profiles_figure(res.profiles, m, default_m, "Profiles"),
                      out / "figures" / "fit_profiles", fmts)  # fmt: skip
    front = front_table(res)
    write_csv(out / "front.csv", front)
    c = res.candidates
    fig = plots.fit_front_figure(c.misfit_z, c.misfit_xy, front["misfit: z only"],
                                 front["misfit: x and y only"])  # fmt: skip
    plots.save_figure(fig, out / "figures" / "fit_front", fmts)
    figures = {"numbers": "figures/fit_numbers.png", "profiles": "figures/fit_profiles.png",
               "front": "figures/fit_front.png"}  # fmt: skip
    write_pages(out, report_md(res, figures, command), "quadafc paper fit")
    return out
