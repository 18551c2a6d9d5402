"""Held-out evaluation of a tuning result: the tuned candidates on cases never tuned on.

After the search, up to ``holdout.points`` members of the front (for one objective, the
best) run again on the tuning cases and on the held-out cases (``[holdout]``: other
disturbances, seeds, vehicles). For each goal and point the table gives, on both sets, the
aggregate the search minimised and the mean over the cases with its Student-t 95 % interval,
and the cases diverged. A design that fits its training cases only shows as a held-out
aggregate far above the training one, or as held-out divergences.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from quadafc.optimize import t_interval
from quadafc.sweeps.tune_spec import TuneSpec

__all__ = ["HoldoutResult", "evaluate_holdout", "points", "write_holdout"]


@dataclass(frozen=True)
class HoldoutResult:
    """``table`` one row per evaluated point; ``runs`` one row per run (both sets)."""

    table: pd.DataFrame
    runs: pd.DataFrame


def points(front_f: np.ndarray, knee: int, n: int) -> np.ndarray:
    """Indices of at most ``n`` members of the front (sorted by its first objective) spread
    evenly along it, the knee always among them."""
    size = front_f.shape[0]
    if size <= n:
        return np.arange(size)
    idx = set(np.unique(np.round(np.linspace(0, size - 1, n)).astype(int)).tolist())
    if knee not in idx:
        far = max(idx - {0, size - 1}, key=lambda i: abs(i - knee), default=None)
        if far is not None:
            idx.discard(far)
        idx.add(knee)
    return np.array(sorted(idx))


def _runs_frame(spec: TuneSpec, rv: Any, pts: np.ndarray, holdout: bool) -> pd.DataFrame:
    mems = spec.holdout_members if holdout else spec.members
    rows = []
    for i, p in enumerate(pts):
        for c, mem in enumerate(mems):
            row: dict[str, Any] = {"point": int(p), "set": "holdout" if holdout else "train",
                                   "member": c, "case": mem.case, "sample": mem.sample,
                                   "outcome": "diverged" if rv.diverged[i, c] else "completed",
                                   "saturation": float(rv.saturation[i, c])}  # fmt: skip
            for j, g in enumerate(spec.objective_names):
                row[g] = float(rv.values[i, c, j])
            rows.append(row)
    return pd.DataFrame(rows)


def evaluate_holdout(spec: TuneSpec, res: Any, say: Callable[[str], None]) -> HoldoutResult:
    """Run the chosen points of ``res`` (a :class:`~quadafc.sweeps.tune.TuneResult`) on the
    tuning and the held-out cases; the table of both (module docstring)."""
    from quadafc.sweeps.tune import run_values

    assert spec.holdout is not None
    pts = points(res.front_f, res.knee, spec.holdout.points)
    x = res.front_x[pts]
    n_ho = len(spec.holdout_members)
    say(f"held-out evaluation: {len(pts)} points x ({spec.n_cases} tuning + {n_ho} held-out) "
        "cases")  # fmt: skip
    train = run_values(spec, x)
    held = run_values(spec, x, holdout=True)
    rows = []
    for i, p in enumerate(pts):
        row: dict[str, Any] = {"point": int(p), "knee": bool(p == res.knee)}
        for (path, _, _), v in zip(spec.parameters, x[i], strict=True):
            row[path] = float(v)
        for label, rv in (("train", train), ("holdout", held)):
            done = ~rv.diverged[i]
            row[f"{label}_diverged"] = int((~done).sum())
            for j, g in enumerate(spec.objective_names):
                vals = rv.values[i, done, j]
                agg = float(spec.aggregate(vals)) if vals.size else math.nan
                mean, half, _ = t_interval(vals)
                row[f"{label}_{g}"] = agg
                row[f"{label}_{g}_mean"] = mean
                row[f"{label}_{g}_ci95"] = half
        rows.append(row)
    runs = pd.concat([_runs_frame(spec, train, pts, False), _runs_frame(spec, held, pts, True)],
                     ignore_index=True)  # fmt: skip
    return HoldoutResult(pd.DataFrame(rows), runs)


def write_holdout(folder: Path, h: HoldoutResult) -> dict[str, Any]:
    """``holdout.csv`` and ``holdout_runs.csv`` into ``folder``; the knee's (or best's) row
    for result.json."""
    from quadafc.io import write_csv

    write_csv(folder / "holdout.csv", h.table)
    write_csv(folder / "holdout_runs.csv", h.runs)
    knee = h.table[h.table["knee"]] if h.table["knee"].any() else h.table.iloc[:1]
    row = knee.iloc[0].to_dict()
    return {k: (None if isinstance(v, float) and math.isnan(v) else
                v.item() if hasattr(v, "item") else v) for k, v in row.items()}  # fmt: skip
