"""The paper's study in one call: every scheme under both disturbances, the body-jerk
study of Tables 5 and 6, and the claims checked against our numbers.

All runs of one study go through the compiled engine as one batch.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from quadafc.analysis.jerk import jerk, rms
from quadafc.control.registry import SCHEMES
from quadafc.errors import ConfigError, require_choice
from quadafc.scenario import Scenario, paper_disturbance
from quadafc.signals.references import MinimumJerk
from quadafc.sim.engine import simulate
from quadafc.sim.result import SimulationResult

__all__ = ["PAPER_TABLE5", "PAPER_TABLE6", "StudyConfig", "StudyResult", "run_study"]

DISTURBANCES = ("sine", "pulse")
CASES = ("PID without disturbance", "PID with disturbance", "PID-ILAFC with disturbance")
#: Paper Table 5 (sine) and Table 6 (pulse): RMS body jerk, x, y, z.
PAPER_TABLE5 = {
    CASES[0]: (1.12, 0.92, 17.37),
    CASES[1]: (1.12, 0.92, 17.4),
    CASES[2]: (0.46, 0.36, 14.45),
}
PAPER_TABLE6 = {
    CASES[0]: (1.12, 0.92, 17.37),
    CASES[1]: (1.12, 0.92, 18.6),
    CASES[2]: (0.41, 0.32, 14.3),
}
#: Improvement percentages the paper's text quotes (x, y, z).
PAPER_IMPROVEMENT = {"sine": (59.0, 60.0, 17.0), "pulse": (63.0, 65.0, 18.0)}
AXES = ("x", "y", "z", "psi")
TRANSIENT = 5.0  # s; "after the transient" metrics start here


@dataclass(frozen=True)
class StudyConfig:
    """Settings of the study; the defaults are the choices of docs/paper-notes.md.

    Parameters
    ----------
    channels : channels the comparison's disturbances act on (default z, phi, theta).
    jerk_channels : channels of the body-jerk study's disturbance (the paper: z only).
    frequency_unit : "Hz" or "rad/s" for the paper's "1 Hz" sine.
    reference : "step" (the paper's raw set-points) or "min_jerk" (5 s quintic).
    filter_coefficient : the PID derivative filter N.
    jerk_method : "backward", "central" or "savgol".
    duration : s.
    """

    channels: tuple[str, ...] = ("z", "phi", "theta")
    jerk_channels: tuple[str, ...] = ("z",)
    frequency_unit: str = "Hz"
    reference: str = "step"
    filter_coefficient: float = 100.0
    jerk_method: str = "backward"
    duration: float = 20.0

    def __post_init__(self) -> None:
        require_choice("study.frequency_unit", self.frequency_unit, ("Hz", "rad/s"))
        require_choice("study.reference", self.reference, ("step", "min_jerk"))
        require_choice("study.jerk_method", self.jerk_method, ("backward", "central", "savgol"))

    def base(self) -> Scenario:
        scn = Scenario(duration=self.duration)
        pid = dataclasses.replace(scn.pid, filter_coefficient=self.filter_coefficient)
        metrics = dataclasses.replace(scn.metrics, jerk_method=self.jerk_method)
        scn = scn.replace(pid=pid, metrics=metrics)
        if self.reference == "min_jerk":
            scn = scn.replace(reference=MinimumJerk(duration=5.0))
        return scn

    def disturbance(self, kind: str, channels: tuple[str, ...]) -> tuple:
        return paper_disturbance(kind, channels, self.frequency_unit)


@dataclass
class StudyResult:
    """Everything the study computed; ``names[i]`` labels run i of ``result``."""

    config: StudyConfig
    result: SimulationResult
    names: list[str]
    characteristics: pd.DataFrame
    tables: dict[str, pd.DataFrame]
    claims: pd.DataFrame
    extra: dict = field(default_factory=dict)

    def index(self, name: str) -> int:
        return self.names.index(name)


def _scenarios(cfg: StudyConfig) -> tuple[list[Scenario], list[str]]:
    base = cfg.base()
    scns, names = [base.replace(name="pid_none")], ["pid_none"]
    for dist in DISTURBANCES:
        d = cfg.disturbance(dist, cfg.channels)
        for scheme in SCHEMES:
            names.append(f"{scheme}_{dist}")
            scns.append(base.replace(scheme=scheme, disturbances=d, name=names[-1]))
    for dist in DISTURBANCES:
        d = cfg.disturbance(dist, cfg.jerk_channels)
        for scheme in ("pid", "pid-ilafc"):
            names.append(f"jerk_{scheme}_{dist}")
            scns.append(base.replace(scheme=scheme, disturbances=d, name=names[-1]))
    return scns, names


def _rms_after(r: SimulationResult, b: int, axis: int, after: float) -> float:
    sel = r.t >= after
    return float(rms(r.reference[b, sel, axis] - r.state[b, sel, axis]))


def _characteristics(r: SimulationResult, names: list[str]) -> pd.DataFrame:
    rows = []
    for b, name in enumerate(names):
        if name.startswith("jerk_"):
            continue
        scheme, dist = name.rsplit("_", 1)
        m = r.metrics(b)
        if m["axes"] is None:
            rows.append(
                {
                    "run": name,
                    "scheme": scheme,
                    "disturbance": dist,
                    "axis": None,
                    "outcome": m["outcome"],
                }
            )
            continue
        for axis in AXES:
            a = m["axes"][axis]
            si = ("x", "y", "z", "phi", "theta", "psi").index(axis)
            ri = AXES.index(axis)
            sel = r.t[: r.n_valid[b]] >= TRANSIENT
            late = rms(
                r.reference[b, : r.n_valid[b]][sel, ri] - r.state[b, : r.n_valid[b]][sel, si]
            )
            rows.append(
                {
                    "run": name,
                    "scheme": scheme,
                    "disturbance": dist,
                    "axis": axis,
                    "outcome": m["outcome"],
                    "settling_time": a["settling_time"],
                    "peak_time": a["peak_time"],
                    "steady_state_error": a["steady_state_error"],
                    "overshoot": a["overshoot"],
                    "rms_error": a["rms_error"],
                    "rms_error_after_5s": float(late),
                    "rms_jerk": a["rms_jerk"],
                }
            )
    return pd.DataFrame(rows)


def _jerk_rms(r: SimulationResult, b: int, method: str, after: float = 0.0) -> np.ndarray:
    """RMS body jerk x, y, z of run ``b``, over the samples from ``after`` [s] on."""
    s = r.series(b)
    j = jerk(s["accel"][:, :3], r.sample_time, method)
    return rms(j[s["t"] >= after])


def _tables(r: SimulationResult, names: list[str], cfg: StudyConfig) -> dict[str, pd.DataFrame]:
    out = {}
    for dist, paper in (("sine", PAPER_TABLE5), ("pulse", PAPER_TABLE6)):
        runs = {
            CASES[0]: "pid_none",
            CASES[1]: f"jerk_pid_{dist}",
            CASES[2]: f"jerk_pid-ilafc_{dist}",
        }
        vals = {c: _jerk_rms(r, names.index(n), cfg.jerk_method) for c, n in runs.items()}
        late = {
            c: _jerk_rms(r, names.index(n), cfg.jerk_method, TRANSIENT) for c, n in runs.items()
        }
        rows = []
        for case, run in runs.items():
            for i, axis in enumerate(("x", "y", "z")):
                ours, base = vals[case][i], vals[CASES[1]][i]
                pb = paper[CASES[1]][i]
                ilafc = case == CASES[2]
                imp = 100.0 * (base - ours) / base if ilafc else None
                pimp = 100.0 * (pb - paper[case][i]) / pb if ilafc else None
                lb = late[CASES[1]][i]
                limp = 100.0 * (lb - late[case][i]) / lb if ilafc and lb > 0 else None
                rows.append(
                    {
                        "case": case,
                        "motion": axis,
                        "rms_jerk": float(ours),
                        "paper_rms_jerk": paper[case][i],
                        "improvement_pct": imp,
                        "paper_improvement_pct": pimp,
                        "rms_jerk_after_5s": float(late[case][i]),
                        "improvement_after_5s_pct": limp,
                        "timeseries": f"timeseries/{run}.csv",
                    }
                )
        out["table5" if dist == "sine" else "table6"] = pd.DataFrame(rows)
    return out


def _verdict(ok: list[bool], some: list[bool]) -> str:
    if all(ok):
        return "reproduced"
    return "partly" if any(some) else "not reproduced"


def _claims(r: SimulationResult, names: list[str], ch: pd.DataFrame, tables) -> pd.DataFrame:
    def z_late(scheme, dist):
        return float(
            ch[(ch.run == f"{scheme}_{dist}") & (ch.axis == "z")].rms_error_after_5s.iloc[0]
        )

    def xyz(scheme, dist, col):
        sel = ch[(ch.run == f"{scheme}_{dist}") & ch.axis.isin(["x", "y", "z"])]
        return float(sel[col].sum())

    rows = []
    afc = [s for s, v in SCHEMES.items() if v.afc]
    ratios = {(s, d): z_late(s, d) / z_late("pid", d) for s in afc for d in DISTURBANCES}
    rows.append(
        {
            "claim": "AFC-based schemes reject disturbances that PID cannot",
            "measure": "z RMS error after 5 s, AFC scheme / PID, both disturbances",
            "ours": ", ".join(f"{s} {d}: {v:.3f}" for (s, d), v in ratios.items()),
            "verdict": _verdict(
                [v < 0.5 for v in ratios.values()], [v < 0.5 for v in ratios.values()]
            ),
        }
    )
    whole = {
        d: (xyz("pid-ilafc", d, "rms_error"), xyz("pid-flafc", d, "rms_error"))
        for d in DISTURBANCES
    }
    late = {
        d: (xyz("pid-ilafc", d, "rms_error_after_5s"), xyz("pid-flafc", d, "rms_error_after_5s"))
        for d in DISTURBANCES
    }
    ok = [whole[d][0] < whole[d][1] for d in DISTURBANCES] + [
        late[d][0] < late[d][1] for d in DISTURBANCES
    ]
    rows.append(
        {
            "claim": "ILAFC performs better than FLAFC",
            "measure": "sum of x, y, z RMS error (whole run; after 5 s), ILAFC vs FLAFC",
            "ours": "; ".join(
                f"{d}: {whole[d][0]:.4f} vs {whole[d][1]:.4f}; {late[d][0]:.4f} vs {late[d][1]:.4f}"
                for d in DISTURBANCES
            ),
            "verdict": _verdict(ok, ok),
        }
    )
    ranks = {}
    for d in DISTURBANCES:
        order = sorted(SCHEMES, key=lambda s, d=d: xyz(s, d, "rms_error_after_5s"))
        ranks[d] = order.index("st-fpid-afc") + 1
    rows.append(
        {
            "claim": "ST-FPID-AFC is among the best schemes",
            "measure": "rank of 6 by the sum of x, y, z RMS error after 5 s",
            "ours": ", ".join(f"{d}: {ranks[d]}" for d in DISTURBANCES),
            "verdict": _verdict(
                [ranks[d] <= 2 for d in DISTURBANCES], [ranks[d] <= 3 for d in DISTURBANCES]
            ),
        }
    )
    imps, lates = {}, {}
    for key, dist in (("table5", "sine"), ("table6", "pulse")):
        t = tables[key][tables[key].case == CASES[2]].set_index("motion")
        imps[dist] = t.improvement_pct
        lates[dist] = t.improvement_after_5s_pct
    zi = [imps[d]["z"] for d in DISTURBANCES]
    rows.append(
        {
            "claim": "ILAFC improves RMS body jerk in z by at least 17 %",
            "measure": "z jerk improvement over PID with disturbance (paper: 17 %, 23 %)",
            "ours": ", ".join(
                f"{d}: {imps[d]['z']:.1f} % (after 5 s: {lates[d]['z']:.1f} %)"
                for d in DISTURBANCES
            ),
            "verdict": _verdict([v >= 17 for v in zi], [v > 0 for v in zi]),
        }
    )
    xy = [imps[d][a] for d in DISTURBANCES for a in ("x", "y")]
    rows.append(
        {
            "claim": "ILAFC improves RMS body jerk in x and y by about 60 %",
            "measure": "x, y jerk improvement over PID with disturbance (paper 59-65 %)",
            "ours": ", ".join(
                f"{d} {a}: {imps[d][a]:.1f} % (after 5 s: {lates[d][a]:.1f} %)"
                for d in DISTURBANCES
                for a in ("x", "y")
            ),
            "verdict": _verdict([v >= 50 for v in xy], [v > 0 for v in xy]),
        }
    )
    return pd.DataFrame(rows)


def run_study(
    config: StudyConfig | None = None, progress: Callable[[str], None] | None = None
) -> StudyResult:
    """Run the study (no files written; see :func:`quadafc.study.report.write_study`)."""
    cfg = config or StudyConfig()
    say = progress or (lambda _msg: None)
    scns, names = _scenarios(cfg)
    say(f"simulating {len(scns)} runs as one batch")
    r = simulate(scns)
    bad = [names[i] for i, o in enumerate(r.outcomes) if o != "completed"]
    if "pid_none" in bad or any(n.startswith("jerk_") for n in bad):
        raise ConfigError("study", bad, "completed reference runs (these diverged)")
    say("computing characteristics and tables")
    ch = _characteristics(r, names)
    tables = _tables(r, names, cfg)
    claims = _claims(r, names, ch, tables)
    return StudyResult(cfg, r, names, ch, tables, claims)


SENSITIVITY = {
    "default (sine 1 Hz, step, N = 100, backward, z/phi/theta)": {},
    "sine at 1 rad/s": {"frequency_unit": "rad/s"},
    "minimum-jerk reference": {"reference": "min_jerk"},
    "derivative filter N = 50": {"filter_coefficient": 50.0},
    "derivative filter N = 200": {"filter_coefficient": 200.0},
    "jerk by central differences": {"jerk_method": "central"},
    "jerk by Savitzky-Golay": {"jerk_method": "savgol"},
    "disturbance on all six channels": {
        "channels": ("x", "y", "z", "phi", "theta", "psi"),
        "jerk_channels": ("x", "y", "z", "phi", "theta", "psi"),
    },
}


def run_sensitivity(progress: Callable[[str], None] | None = None) -> pd.DataFrame:
    """The claims under each unstated choice: rows = variants, columns = claims."""
    say = progress or (lambda _msg: None)
    rows = []
    for i, (label, change) in enumerate(SENSITIVITY.items(), 1):
        say(f"sensitivity {i}/{len(SENSITIVITY)}: {label}")
        res = run_study(StudyConfig(**change))
        row = {"variant": label}
        for _, c in res.claims.iterrows():
            row[c.claim] = c.verdict
        rows.append(row)
    df = pd.DataFrame(rows)
    summary = {"variant": "holds under every variant"}
    for col in df.columns[1:]:
        summary[col] = "yes" if (df[col] == "reproduced").all() else "no"
    return pd.concat([df, pd.DataFrame([summary])], ignore_index=True)
