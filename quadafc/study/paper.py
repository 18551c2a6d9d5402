"""The paper's study in one call: every scheme under both disturbances, the body-jerk
study of Tables 5 and 6, and the claims checked against our numbers.

All runs of one study go through the compiled engine as one batch.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from quadafc.analysis.jerk import DECIMATIONS, FILTER_TYPES, jerk, logged, rms
from quadafc.analysis.metrics import AFTER_TRANSIENT
from quadafc.control.registry import SCHEMES
from quadafc.errors import ConfigError, require_choice, require_number
from quadafc.io import read_toml
from quadafc.scenario import Scenario, paper_disturbance
from quadafc.signals.references import (
    MinimumJerk,
    PrefilteredStep,
    RateLimitedStep,
    StepReference,
)
from quadafc.sim.engine import simulate
from quadafc.sim.result import SimulationResult
from quadafc.vocabulary import DOF, POSITIONS, TRACKED

__all__ = [
    "CLOSEST",
    "PAPER_TABLE5",
    "PAPER_TABLE6",
    "REFERENCES",
    "StudyConfig",
    "StudyResult",
    "jerk_rms",
    "load_setting",
    "paper_fit_setting",
    "run_study",
]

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
AXES = TRACKED
TRANSIENT = AFTER_TRANSIENT  # s; "after the transient" metrics start here (metrics.window)


#: The study's reference kinds (StudyConfig.reference).
REFERENCES = ("step", "prefiltered_step", "rate_limited_step", "min_jerk")


@dataclass(frozen=True)
class StudyConfig:
    """Settings of the study; the defaults are the choices of docs/paper-notes.md.

    Every setting the paper leaves open is here, so a setting found by
    ``quadafc study --fit-paper`` (:mod:`quadafc.study.paper_fit`) is one of these and
    ``quadafc study --setting FILE`` runs the whole study under it.

    Parameters
    ----------
    channels : channels the comparison's disturbances act on (default z, phi, theta).
    jerk_channels : channels of the body-jerk study's disturbance (the paper: z only).
    frequency_unit : "Hz" or "rad/s" for the paper's "1 Hz" sine.
    amplitude : the disturbances' amplitude (the paper: 1).
    reference : "step" (the paper's raw set-points), "prefiltered_step" (the step through
        1 / (prefilter_tau s + 1)), "rate_limited_step" (ramps at ``slew_rate``) or
        "min_jerk" (a quintic over ``min_jerk_duration``).
    setpoint : (x, y, z) of the step, m (the paper's figures: 1 m each).
    prefilter_tau : s, the prefilter's time constant (``reference = "prefiltered_step"``).
    slew_rate : m/s, the rate limiter's (``reference = "rate_limited_step"``).
    min_jerk_duration : s (``reference = "min_jerk"``).
    filter_coefficient : the PID derivative filter N.
    derivative : the PID's derivative on the "error" (default) or the "measurement".
    control_dt : s, the controller's sample time (None: the plant step, 1 ms).
    inertia_factor : the AFC schemes' estimated inertia IN over the nominal (ILAFC's initial
        IN); 1 by default.
    learning_phi, learning_psi : ILAFC's learning parameters (None: the defaults of
        :class:`quadafc.control.learning.LearningConfig`).
    jerk_method : "backward", "central" or "savgol".
    jerk_sample_time : s, or None; jerk from the acceleration logged at this interval
        (:class:`quadafc.analysis.metrics.MetricsConfig`).
    jerk_decimation : "pick" or "mean": how that log takes its samples.
    jerk_filter_hz : Hz, or None: a first-order low-pass on the jerk.
    jerk_filter_type : "zero_phase" or "causal": how it runs.
    jerk_from : s; Tables 5 and 6's RMS over the (logged) samples from this time on (0: the
        whole run, as the paper's tables).
    duration : s.
    """

    channels: tuple[str, ...] = ("z", "phi", "theta")
    jerk_channels: tuple[str, ...] = ("z",)
    frequency_unit: str = "Hz"
    amplitude: float = 1.0
    reference: str = "step"
    setpoint: tuple[float, float, float] = (1.0, 1.0, 1.0)
    prefilter_tau: float = 0.4
    slew_rate: float = 1.0
    min_jerk_duration: float = 5.0
    filter_coefficient: float = 100.0
    derivative: str = "error"
    control_dt: float | None = None
    inertia_factor: float = 1.0
    learning_phi: float | None = None
    learning_psi: float | None = None
    jerk_method: str = "backward"
    jerk_sample_time: float | None = None
    jerk_decimation: str = "pick"
    jerk_filter_hz: float | None = None
    jerk_filter_type: str = "zero_phase"
    jerk_from: float = 0.0
    duration: float = 20.0

    def __post_init__(self) -> None:
        require_choice("study.frequency_unit", self.frequency_unit, ("Hz", "rad/s"))
        require_choice("study.reference", self.reference, REFERENCES)
        require_choice("study.jerk_method", self.jerk_method, ("backward", "central", "savgol"))
        require_choice("study.derivative", self.derivative, ("error", "measurement"))
        require_choice("study.jerk_decimation", self.jerk_decimation, DECIMATIONS)
        require_choice("study.jerk_filter_type", self.jerk_filter_type, FILTER_TYPES)
        for name in ("channels", "jerk_channels"):
            v = getattr(self, name)
            if isinstance(v, str) or not all(c in DOF for c in v) or not v:
                raise ConfigError(f"study.{name}", v, "a non-empty list of " + ", ".join(DOF))
            object.__setattr__(self, name, tuple(v))
        sp = self.setpoint
        if isinstance(sp, str) or len(sp) != 3:
            raise ConfigError("study.setpoint", sp, "three numbers [x, y, z], m")
        object.__setattr__(self, "setpoint", tuple(require_number("study.setpoint", v) for v in sp))
        for name in ("amplitude", "prefilter_tau", "slew_rate", "min_jerk_duration",
                     "filter_coefficient", "inertia_factor", "duration"):  # fmt: skip
            object.__setattr__(self, name, require_number(f"study.{name}", getattr(self, name),
                                                          positive=True))  # fmt: skip
        require_number("study.jerk_from", self.jerk_from, nonneg=True)
        if self.jerk_from >= self.duration:
            end = f"a time before the end of the run ({self.duration:g} s)"
            raise ConfigError("study.jerk_from", self.jerk_from, end)
        for name in ("control_dt", "jerk_sample_time", "jerk_filter_hz"):
            if getattr(self, name) is not None:
                require_number(f"study.{name}", getattr(self, name), positive=True)
        for name in ("learning_phi", "learning_psi"):
            if getattr(self, name) is not None:
                require_number(f"study.{name}", getattr(self, name))

    def base(self) -> Scenario:
        scn = Scenario(duration=self.duration, control_dt=self.control_dt)
        pid = dataclasses.replace(scn.pid, filter_coefficient=self.filter_coefficient,
                                  derivative=self.derivative)  # fmt: skip
        afc = dataclasses.replace(scn.afc, inertia_factor=self.inertia_factor)
        learning = scn.learning
        for name in ("phi", "psi"):
            v = getattr(self, f"learning_{name}")
            if v is not None:
                learning = dataclasses.replace(learning, **{name: v})
        # The after-transient figures are the metrics window's: at every plant step.
        window = (TRANSIENT, math.inf) if self.duration > TRANSIENT else None
        metrics = dataclasses.replace(
            scn.metrics, jerk_method=self.jerk_method, jerk_sample_time=self.jerk_sample_time,
            jerk_filter_hz=self.jerk_filter_hz, window=window,
            jerk_filter_type=None if self.jerk_filter_type == "zero_phase" else "causal",
            jerk_decimation=None if self.jerk_decimation == "pick" else "mean",
        )  # fmt: skip
        scn = scn.replace(pid=pid, afc=afc, learning=learning, metrics=metrics)
        x, y, z = self.setpoint
        if self.reference == "min_jerk":
            ref = MinimumJerk(x=x, y=y, z=z, duration=self.min_jerk_duration)
        elif self.reference == "prefiltered_step":
            ref = PrefilteredStep(x=x, y=y, z=z, tau=self.prefilter_tau)
        elif self.reference == "rate_limited_step":
            ref = RateLimitedStep(x=x, y=y, z=z, rate=self.slew_rate)
        else:
            ref = StepReference(x=x, y=y, z=z)
        return scn.replace(reference=ref)

    def disturbance(self, kind: str, channels: tuple[str, ...]) -> tuple:
        d = paper_disturbance(kind, channels, self.frequency_unit)
        if self.amplitude != 1.0:
            d = tuple(dataclasses.replace(c, amplitude=self.amplitude) for c in d)
        return d

    def jerk_options(self) -> dict:
        """The jerk estimator's settings as :func:`quadafc.analysis.jerk.jerk` takes them."""
        return {
            "method": self.jerk_method, "filter_hz": self.jerk_filter_hz,
            "sample_time": self.jerk_sample_time, "filter_type": self.jerk_filter_type,
            "decimation": self.jerk_decimation,
        }  # fmt: skip

    def to_dict(self) -> dict:
        """The settings as a TOML ``[study]`` table (None fields left out)."""
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if v is not None:
                out[f.name] = list(v) if isinstance(v, tuple) else v
        return out

    @classmethod
    def from_dict(cls, data: dict) -> StudyConfig:
        """From a TOML ``[study]`` table; an unknown key is a :class:`ConfigError`."""
        if not isinstance(data, dict):
            raise ConfigError("study", data, "a table of study settings")
        names = [f.name for f in dataclasses.fields(cls)]
        for k, v in data.items():
            if k not in names:
                raise ConfigError(f"study.{k}", v, "one of " + ", ".join(names))
        data = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}
        return cls(**data)

    @classmethod
    def from_toml(cls, path: str | Path) -> StudyConfig:
        """A study setting file: a ``[study]`` table (e.g. ``quadafc study --fit-paper``'s
        ``setting.toml``)."""
        data = read_toml(Path(path), "--setting", "study setting file")
        extra = [k for k in data if k != "study"]
        if extra:
            raise ConfigError(extra[0], data[extra[0]], "only a [study] table in a study "
                              "setting file")  # fmt: skip
        return cls.from_dict(data.get("study", {}))


_STUDY_CONFIG = StudyConfig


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
            late = (m.get("window") or {}).get("axes", {}).get(axis, {}).get("rms_error")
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
                    "rms_error_after_5s": np.nan if late is None else float(late),
                    "rms_jerk": a["rms_jerk"],
                }
            )
    return pd.DataFrame(rows)


def _jerk_rms(
    r: SimulationResult, b: int, cfg: StudyConfig, after: float | None = None
) -> np.ndarray:
    """RMS body jerk x, y, z of run ``b``, over the (logged) samples from ``after`` [s] on
    (None: ``cfg.jerk_from``)."""
    s = r.series(b)
    return jerk_rms(s["t"], s["accel"][:, :3], cfg, after)


def jerk_rms(
    t: np.ndarray, accel: np.ndarray, cfg: StudyConfig, after: float | None = None
) -> np.ndarray:
    """RMS body jerk of ``accel`` (n, k) sampled at ``t`` by the study's estimator: over the
    logged samples from ``after`` [s] on (None: ``cfg.jerk_from``)."""
    h, st = float(t[1] - t[0]), cfg.jerk_sample_time
    j = logged(jerk(accel, h, **cfg.jerk_options()), h, st)
    t0 = cfg.jerk_from if after is None else after
    return rms(j[logged(t, h, st) >= t0 - 1e-9])


def _tables(r: SimulationResult, names: list[str], cfg: StudyConfig) -> dict[str, pd.DataFrame]:
    out = {}
    for dist, paper in (("sine", PAPER_TABLE5), ("pulse", PAPER_TABLE6)):
        runs = {
            CASES[0]: "pid_none",
            CASES[1]: f"jerk_pid_{dist}",
            CASES[2]: f"jerk_pid-ilafc_{dist}",
        }
        vals = {c: _jerk_rms(r, names.index(n), cfg) for c, n in runs.items()}
        late = {c: _jerk_rms(r, names.index(n), cfg, TRANSIENT) for c, n in runs.items()}
        rows = []
        for case, run in runs.items():
            for i, axis in enumerate(POSITIONS):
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


#: A verdict is "partly" when every case reaches at least this fraction of the paper's effect
#: (for comparisons the paper states without a number: when it holds in this fraction of the
#: cases). Stated in the report and docs/paper-notes.md.
PARTLY = 0.5
WINDOWS = (("whole run", "rms_error"), ("after 5 s", "rms_error_after_5s"))
OUR_MEASURE = "ours, not the paper's"
NO_MEASURE = "ours (the paper gives no number)"
PAPERS = "the paper's (Tables 5, 6)"


def _at_least(values: list[float], full: float, effect: float | None = None) -> str:
    """Verdict of an effect claim: every case at least ``full`` is reproduced, every case at
    least ``PARTLY * effect`` (the paper's effect, default ``full``) is partly, anything less
    is not reproduced (NaN counts as less)."""
    if all(v >= full for v in values):
        return "reproduced"
    half = PARTLY * (full if effect is None else effect)
    return "partly" if all(v >= half for v in values) else "not reproduced"


def _holds(ok: list[bool]) -> str:
    """Verdict of a comparison: holds in every case, in at least ``PARTLY`` of them, or less."""
    if all(ok):
        return "reproduced"
    return "partly" if sum(ok) >= PARTLY * len(ok) else "not reproduced"


def _pct(v: float) -> str:
    return f"{v:.1f} %"


def _claims(r: SimulationResult, names: list[str], ch: pd.DataFrame, tables) -> pd.DataFrame:
    def value(scheme, dist, axis, col):
        sel = ch[(ch.run == f"{scheme}_{dist}") & (ch.axis == axis)]
        return float(sel[col].iloc[0])

    rows = []
    afc = [s for s, v in SCHEMES.items() if v.afc]
    ratios = {
        (s, d): value(s, d, "z", "rms_error_after_5s") / value("pid", d, "z", "rms_error_after_5s")
        for s in afc
        for d in DISTURBANCES
    }
    rows.append(
        {
            "claim": "AFC-based schemes reject disturbances that PID cannot",
            "judged_on": NO_MEASURE,
            "measure": "z RMS error after 5 s, AFC scheme / PID, both disturbances",
            "paper": "rejects (no number)",
            "ours": ", ".join(f"{s} {d}: {v:.3f}" for (s, d), v in ratios.items()),
            "verdict": _at_least([100 * (1 - v) for v in ratios.values()], 50.0),
            "rule": f"reproduced: ratio ≤ 0.5 (error halved) in every case; partly: "
            f"ratio ≤ {1 - PARTLY * 0.5:g}",
        }
    )

    # ILAFC vs FLAFC, per axis and summed; lower RMS error wins, case = (disturbance, window)
    cases = [(d, w, col) for d in DISTURBANCES for w, col in WINDOWS]
    err = {
        (scheme, a, d, w): value(scheme, d, a, col)
        for scheme in ("pid-ilafc", "pid-flafc")
        for a in POSITIONS
        for d, w, col in cases
    }
    wins = {
        a: {(d, w): err["pid-ilafc", a, d, w] < err["pid-flafc", a, d, w] for d, w, _ in cases}
        for a in POSITIONS
    }
    rule = (
        f"reproduced: ILAFC lower in all {len(cases)} cases (sine and pulse, whole run and "
        f"after 5 s); partly: in at least {PARTLY * len(cases):g}"
    )
    measure = "RMS error [m], ILAFC vs FLAFC, whole run and after 5 s"
    for a in POSITIONS:
        rows.append(
            {
                "claim": f"ILAFC performs better than FLAFC: {a}",
                "judged_on": NO_MEASURE,
                "measure": f"{a} {measure}",
                "paper": "better (no number)",
                "ours": "; ".join(
                    f"{d} {w}: {err['pid-ilafc', a, d, w]:.4f} vs {err['pid-flafc', a, d, w]:.4f}"
                    for d, w, _ in cases
                ),
                "verdict": _holds(list(wins[a].values())),
                "rule": rule,
            }
        )
    total = {
        (scheme, d, w): sum(err[scheme, a, d, w] for a in POSITIONS)
        for scheme in ("pid-ilafc", "pid-flafc")
        for d, w, _ in cases
    }
    sum_wins = {(d, w): total["pid-ilafc", d, w] < total["pid-flafc", d, w] for d, w, _ in cases}
    # the axes that decide the sum: those whose own comparison goes the sum's way in every case
    deciding = [a for a in POSITIONS if wins[a] == sum_wins]
    others = []
    for a in POSITIONS:
        if a not in deciding:
            against = [f"{d} {w}" for (d, w), ok in wins[a].items() if ok != sum_wins[d, w]]
            others.append(f"{a} goes the other way in {', '.join(against)}")
    rows.append(
        {
            "claim": "ILAFC performs better than FLAFC: x + y + z",
            "judged_on": NO_MEASURE,
            "measure": f"sum of x, y, z {measure}",
            "paper": "better (no number)",
            "ours": "; ".join(
                f"{d} {w}: {total['pid-ilafc', d, w]:.4f} vs {total['pid-flafc', d, w]:.4f}"
                for d, w, _ in cases
            )
            + "; decided by "
            + (" and ".join(deciding) if deciding else "no single axis")
            + ("; " + "; ".join(others) if others else ""),
            "verdict": _holds(list(sum_wins.values())),
            "rule": rule,
        }
    )

    ranks = {}
    for d in DISTURBANCES:
        order = sorted(
            SCHEMES,
            key=lambda s, d=d: sum(value(s, d, a, "rms_error_after_5s") for a in POSITIONS),
        )
        ranks[d] = order.index("st-fpid-afc") + 1
    top = {d: ranks[d] <= 2 for d in DISTURBANCES}
    half = {d: ranks[d] <= PARTLY * len(SCHEMES) for d in DISTURBANCES}
    rows.append(
        {
            "claim": "ST-FPID-AFC is among the best schemes",
            "judged_on": NO_MEASURE,
            "measure": f"rank of {len(SCHEMES)} by the sum of x, y, z RMS error after 5 s",
            "paper": "among the best (no number)",
            "ours": ", ".join(f"{d}: {ranks[d]}" for d in DISTURBANCES),
            "verdict": "reproduced"
            if all(top.values())
            else ("partly" if all(half.values()) else "not reproduced"),
            "rule": f"reproduced: rank 1 or 2 under both; partly: rank ≤ "
            f"{PARTLY * len(SCHEMES):g} (the top half) under both",
        }
    )

    imps, lates = {}, {}
    for key, dist in (("table5", "sine"), ("table6", "pulse")):
        t = tables[key][tables[key].case == CASES[2]].set_index("motion")
        imps[dist] = t.improvement_pct
        lates[dist] = t.improvement_after_5s_pct
    t6 = tables["table6"]
    t6z = t6[(t6.case == CASES[2]) & (t6.motion == "z")].paper_improvement_pct
    z_rule = f"reproduced: ≥ 17 % under both; partly: ≥ {PARTLY * 17:g} % under both"
    xy_rule = f"reproduced: ≥ 50 % in all four; partly: ≥ {PARTLY * 60:g} % in all four"
    z_claim = "ILAFC improves RMS body jerk in z by at least 17 %"
    xy_claim = "ILAFC improves RMS body jerk in x and y by about 60 %"
    late_label = " (after 5 s: ours, not the paper's measure)"
    xy = [(d, a) for d in DISTURBANCES for a in ("x", "y")]
    sine_xy, pulse_xy = PAPER_IMPROVEMENT["sine"][:2], PAPER_IMPROVEMENT["pulse"][:2]
    xy_paper = f"sine {sine_xy[0]:g}, {sine_xy[1]:g} %; pulse {pulse_xy[0]:g}, {pulse_xy[1]:g} %"
    rows += [
        {
            "claim": z_claim,
            "judged_on": PAPERS,
            "measure": "z whole-run RMS jerk, improvement over PID with disturbance",
            "paper": f"sine {PAPER_IMPROVEMENT['sine'][2]:g} %, pulse "
            f"{PAPER_IMPROVEMENT['pulse'][2]:g} % (text; Table 6 gives {t6z.iloc[0]:.1f} %)",
            "ours": ", ".join(f"{d}: {_pct(imps[d]['z'])}" for d in DISTURBANCES),
            "verdict": _at_least([imps[d]["z"] for d in DISTURBANCES], 17.0),
            "rule": z_rule,
        },
        {
            "claim": z_claim + late_label,
            "judged_on": OUR_MEASURE,
            "measure": "z RMS jerk from t = 5 s on, improvement over PID with disturbance",
            "paper": "no after-transient figure",
            "ours": ", ".join(f"{d}: {_pct(lates[d]['z'])}" for d in DISTURBANCES),
            "verdict": _at_least([lates[d]["z"] for d in DISTURBANCES], 17.0),
            "rule": z_rule,
        },
        {
            "claim": xy_claim,
            "judged_on": PAPERS,
            "measure": "x, y whole-run RMS jerk, improvement over PID with disturbance",
            "paper": xy_paper + " (text)",
            "ours": ", ".join(f"{d} {a}: {_pct(imps[d][a])}" for d, a in xy),
            "verdict": _at_least([imps[d][a] for d, a in xy], 50.0, 60.0),
            "rule": xy_rule,
        },
        {
            "claim": xy_claim + late_label,
            "judged_on": OUR_MEASURE,
            "measure": "x, y RMS jerk from t = 5 s on, improvement over PID with disturbance",
            "paper": "no after-transient figure",
            "ours": ", ".join(f"{d} {a}: {_pct(lates[d][a])}" for d, a in xy),
            "verdict": _at_least([lates[d][a] for d, a in xy], 50.0, 60.0),
            "rule": xy_rule,
        },
    ]
    return pd.DataFrame(rows)


#: The claims table's column of the closest documented setting's figures.
CLOSEST = "closest documented setting"
#: The setting ``quadafc study --fit-paper`` found closest to Tables 5 and 6 (package data).
PAPER_FIT_FILE = Path(__file__).with_name("paper-fit.toml")


def load_setting(path: str | Path) -> StudyConfig:
    """A study setting file (:meth:`StudyConfig.from_toml`), by the class itself: a caller
    that swaps the module's ``StudyConfig`` for a factory (tests shorten the study so) still
    loads files."""
    return _STUDY_CONFIG.from_toml(path)


def paper_fit_setting() -> StudyConfig:
    """The documented setting closest to the paper's jerk tables (``paper-fit.toml`` beside
    this module, written by a full ``quadafc study --fit-paper``; docs/paper-notes.md)."""
    return load_setting(PAPER_FIT_FILE)


def run_study(
    config: StudyConfig | None = None,
    progress: Callable[[str], None] | None = None,
    on_simulated: Callable[[SimulationResult, list[str]], None] | None = None,
    closest: StudyConfig | None = None,
) -> StudyResult:
    """Run the study (no files written; see :func:`quadafc.study.report.write_study`).

    ``on_simulated(result, names)`` is called once the batch is simulated and checked,
    before the tables are computed (``quadafc study`` starts drawing the figures there:
    :meth:`quadafc.study.figures.StudyFigures.simulated`). With ``closest`` (e.g.
    :func:`paper_fit_setting`) the study also runs under that setting and the claims table
    gains its figures, and its verdict in brackets, in the column :data:`CLOSEST`."""
    cfg = config or StudyConfig()
    say = progress or (lambda _msg: None)
    scns, names = _scenarios(cfg)
    say(f"simulating {len(scns)} runs as one batch")
    r = simulate(scns)
    bad = [names[i] for i, o in enumerate(r.outcomes) if o != "completed"]
    if "pid_none" in bad or any(n.startswith("jerk_") for n in bad):
        raise ConfigError("study", bad, "completed reference runs (these diverged)")
    if on_simulated is not None:
        on_simulated(r, names)
    say("computing characteristics and tables")
    ch = _characteristics(r, names)
    tables = _tables(r, names, cfg)
    claims = _claims(r, names, ch, tables)
    if closest is not None:
        say("the study again under the closest documented setting")
        other = run_study(closest).claims.set_index("claim")
        cells = [f"{other.ours[c]} ({other.verdict[c]})" if c in other.index else "-"
                 for c in claims.claim]  # fmt: skip
        claims.insert(claims.columns.get_loc("ours") + 1, CLOSEST, cells)
    return StudyResult(cfg, r, names, ch, tables, claims)


_D = StudyConfig()
SENSITIVITY = {
    f"default (sine 1 {_D.frequency_unit}, {_D.reference}, N = {_D.filter_coefficient:g}, "
    f"{_D.jerk_method}, {'/'.join(_D.channels)})": {},
    "sine at 1 rad/s": {"frequency_unit": "rad/s"},
    "minimum-jerk reference": {"reference": "min_jerk"},
    "derivative filter N = 50": {"filter_coefficient": 50.0},
    "derivative filter N = 200": {"filter_coefficient": 200.0},
    "jerk by central differences": {"jerk_method": "central"},
    "jerk by Savitzky-Golay": {"jerk_method": "savgol"},
    "disturbance on all six channels": {
        "channels": DOF,
        "jerk_channels": DOF,
    },
    # docs/paper-notes.md, "Body jerk": the one setting found that brings the whole-run z
    # jerk near Tables 5-6 (it leaves x and y about twice the paper's).
    "closest explanation found: step through a 0.4 s first-order prefilter, jerk from the "
    "acceleration logged every 20 ms": {
        "reference": "prefiltered_step",
        "prefilter_tau": 0.4,
        "jerk_sample_time": 0.02,
    },
}
#: The jerk figures each sensitivity row also reports: (column, table, case, axis), with
#: the paper's value in the column name.
_JERK_FIGURES = (  # (axis, table, case, label)
    ("z", "table5", CASES[0], "PID, no disturbance"),
    ("z", "table5", CASES[1], "PID, sine"),
    ("z", "table5", CASES[2], "PID-ILAFC, sine"),
    ("z", "table6", CASES[1], "PID, pulse"),
    ("z", "table6", CASES[2], "PID-ILAFC, pulse"),
    ("x", "table5", CASES[0], "PID, no disturbance"),
    ("y", "table5", CASES[0], "PID, no disturbance"),
)
_PAPER_TABLES = {"table5": PAPER_TABLE5, "table6": PAPER_TABLE6}
SENSITIVITY_JERK = [
    (
        f"{axis} RMS jerk [m/s³]: {label} (paper {_PAPER_TABLES[key][case]['xyz'.index(axis)]:g})",
        key,
        case,
        axis,
    )
    for axis, key, case, label in _JERK_FIGURES
]


def run_sensitivity(progress: Callable[[str], None] | None = None) -> pd.DataFrame:
    """The claims under each unstated choice: rows = variants, columns = claims, then the
    RMS jerk figures of Tables 5 and 6 (:data:`SENSITIVITY_JERK`)."""
    say = progress or (lambda _msg: None)
    results = {}
    for i, (label, change) in enumerate(SENSITIVITY.items(), 1):
        say(f"sensitivity {i}/{len(SENSITIVITY)}: {label}")
        results[label] = run_study(StudyConfig(**change))
    return sensitivity_table(results)


def sensitivity_table(results: dict[str, StudyResult]) -> pd.DataFrame:
    """One row of verdicts (and jerk figures) per labelled study, and a last row saying
    whether each claim is reproduced under every one."""
    rows = []
    for label, res in results.items():
        row = {"variant": label}
        for _, c in res.claims.iterrows():
            row[c.claim] = c.verdict
        for col, key, case, axis in SENSITIVITY_JERK:
            t = res.tables[key]
            row[col] = float(t[(t.case == case) & (t.motion == axis)].rms_jerk.iloc[0])
        rows.append(row)
    df = pd.DataFrame(rows)
    summary: dict = {"variant": "holds under every variant"}
    for col in df.columns[1:]:
        if col not in {c for c, *_ in SENSITIVITY_JERK}:
            summary[col] = "yes" if (df[col] == "reproduced").all() else "no"
    return pd.concat([df, pd.DataFrame([summary])], ignore_index=True)
