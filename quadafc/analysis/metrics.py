"""Step-response and tracking metrics per axis.

Step metrics follow MATLAB ``stepinfo`` (and python-control ``step_info``, which matches it):
settling time is the first time after which |y - y_final| stays within
``settling_threshold * |y_final - y0|``; rise time from 10 % to 90 % of the change; peak time
where |y| is largest; overshoot in percent of the change. Tests check these against
python-control and against MATLAB's documentation example.

One rule is ours: a response counts as settled only if it is inside the band over the whole
steady-state window (the last ``steady_state_window`` of the run, 10 % by default). A run
still outside the band there, or that enters it for good only there, has no settling time
(NaN, None in metrics.json): stepinfo would report a settling time a few samples before the
end of a run that merely happened to stop inside the band.

Error and jerk metrics can also be taken over a time window (:class:`MetricsConfig`,
``window``): the "after the transient" figures the paper's claims rest on.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from quadafc.analysis.jerk import DECIMATIONS, FILTER_TYPES, JERK_METHODS, jerk, logged, rms
from quadafc.errors import ConfigError, require_choice, require_number

__all__ = ["AFTER_TRANSIENT", "METRIC_NAMES", "METRIC_UNITS", "WINDOW_METRICS", "WINDOW_SUFFIX",
           "MetricsConfig", "axis_metrics", "metric_unit", "step_info", "tail_samples",
           "window_metrics", "window_samples"]  # fmt: skip

METRIC_NAMES = (
    "settling_time", "peak_time", "overshoot", "rise_time", "steady_state_error",
    "rms_error", "iae", "ise", "rms_jerk",
)  # fmt: skip

#: Unit of each metric of a position axis (x, y, z); psi's read rad in place of m. ASCII,
#: for terminals and CSV headers alike.
METRIC_UNITS = {
    "settling_time": "s", "peak_time": "s", "overshoot": "%", "rise_time": "s",
    "steady_state_error": "m", "rms_error": "m", "iae": "m s", "ise": "m^2 s",
    "rms_jerk": "m/s^3",
}  # fmt: skip

#: The metrics also taken over ``MetricsConfig.window``: the error and jerk figures. Step
#: metrics (settling, rise, peak time, overshoot) describe the step from the run's start and
#: are whole-run only.
WINDOW_METRICS = ("steady_state_error", "rms_error", "iae", "ise", "rms_jerk")
#: s; the start of the "after the transient" window the study and sweeps use by default.
AFTER_TRANSIENT = 5.0
#: Suffix of a windowed metric in flat tables (sweeps, ``metrics_frame``): ``rms_error_window``.
WINDOW_SUFFIX = "_window"


def metric_unit(name: str, axis: str = "x") -> str:
    """Unit of metric ``name`` on ``axis``; ``name`` may be a sweep column ``"z.rms_jerk"``
    (its axis then wins). Empty for a name outside :data:`METRIC_UNITS`."""
    if "." in name:
        axis, name = name.split(".", 1)
    name = name.removesuffix(WINDOW_SUFFIX)
    unit = METRIC_UNITS.get(name, "")
    return unit.replace("m", "rad", 1) if axis in ("phi", "theta", "psi") else unit


@dataclass(frozen=True)
class MetricsConfig:
    """How metrics are computed.

    Parameters
    ----------
    settling_threshold : float
        Settling band as a fraction of the step (MATLAB default 0.02).
    rise_limits : (float, float)
        Rise-time fractions (MATLAB default 10 % to 90 %).
    final_value : {"reference", "last"}
        y_final for step metrics: the final reference (default; with a sustained disturbance
        the last sample is an arbitrary phase of an oscillation) or the last sample (stepinfo
        on data).
    steady_state_window : float
        Fraction of the run at its end over which steady-state error, mean |r - y|, is taken.
        It is also the settling proof: a response not inside the settling band over this
        whole window has no settling time (module docstring).
    jerk_method : {"backward", "central", "savgol"}
    jerk_filter_hz : float or None
    savgol_window : int
    jerk_sample_time : float or None
        s; differentiate the acceleration logged every this many seconds (a multiple of the
        recorded sample time) and take the RMS over those samples. None (default): every
        sample. 0.02 s is a guess at the paper's Simulink logging interval, not a stated fact
        (docs/paper-notes.md, "Body jerk").
    jerk_filter_type : {"zero_phase", "causal"} or None
        How ``jerk_filter_hz``'s low-pass runs: zero-phase (None, the default) or causal,
        as a filter block in the loop would (:func:`quadafc.analysis.jerk.jerk`).
    jerk_decimation : {"pick", "mean"} or None
        How ``jerk_sample_time``'s log takes its samples: every m-th sample (None, the
        default) or the mean over each interval.
    window : (float, float) or None, s
        ``(t0, t1)``: also compute the error and jerk metrics (:data:`WINDOW_METRICS`) over
        the samples with t0 <= t <= t1 (``t1 = inf`` or None: to the end of the run; TOML
        ``window = [5, inf]``, CLI ``--metrics-from 5``). Inside the window, ``rms_error``,
        ``iae``, ``ise`` are taken over its samples (iae, ise by the trapezoid rule from its
        first to its last sample), ``steady_state_error`` over the last
        ``steady_state_window`` of its samples, ``rms_jerk`` over the jerk at its samples
        (the jerk is that of the whole run, so its first window sample differences against
        the sample before t0). Step metrics are not windowed. They are reported beside the
        whole-run figures (``metrics()["window"]``, flat columns ``<metric>_window``), which
        stay as they are.

    Metrics are computed at the full simulation rate (every plant step ``dt``), whatever
    ``save_every`` the run is recorded with.
    """

    settling_threshold: float = 0.02
    rise_limits: tuple[float, float] = (0.1, 0.9)
    final_value: str = "reference"
    steady_state_window: float = 0.1
    jerk_method: str = "backward"
    jerk_filter_hz: float | None = None
    savgol_window: int = 21
    jerk_sample_time: float | None = None
    window: tuple[float, float] | None = None
    jerk_filter_type: str | None = None
    jerk_decimation: str | None = None

    def __post_init__(self) -> None:
        th = require_number("metrics.settling_threshold", self.settling_threshold, positive=True)
        if th >= 1:
            raise ConfigError("metrics.settling_threshold", th, "a fraction in (0, 1)")
        lo, hi = self.rise_limits
        if not 0 <= lo < hi <= 1:
            raise ConfigError("metrics.rise_limits", self.rise_limits, "0 <= low < high <= 1")
        require_choice("metrics.final_value", self.final_value, ("reference", "last"))
        w = require_number("metrics.steady_state_window", self.steady_state_window, positive=True)
        if w > 1:
            raise ConfigError("metrics.steady_state_window", w, "a fraction in (0, 1]")
        require_choice("metrics.jerk_method", self.jerk_method, JERK_METHODS)
        if self.jerk_filter_hz is not None:
            require_number("metrics.jerk_filter_hz", self.jerk_filter_hz, positive=True)
        if self.jerk_sample_time is not None:
            st = require_number("metrics.jerk_sample_time", self.jerk_sample_time, positive=True)
            object.__setattr__(self, "jerk_sample_time", st)
        if self.jerk_filter_type is not None:
            require_choice("metrics.jerk_filter_type", self.jerk_filter_type, FILTER_TYPES)
        if self.jerk_decimation is not None:
            require_choice("metrics.jerk_decimation", self.jerk_decimation, DECIMATIONS)
        object.__setattr__(self, "rise_limits", (float(lo), float(hi)))
        if self.window is not None:
            w = self.window
            if isinstance(w, (str, bytes)) or not hasattr(w, "__len__") or len(w) != 2:
                raise ConfigError("metrics.window", w, "two times [t0, t1] in s (t1 = inf: end)")
            t0 = require_number("metrics.window[0]", w[0], nonneg=True)
            # None: the end, as JSON writes inf (metrics.json's scenario reads back).
            t1 = math.inf if w[1] is None else require_number("metrics.window[1]", w[1],
                                                                finite=False)  # fmt: skip
            if not t1 > t0:
                raise ConfigError("metrics.window", w, "0 <= t0 < t1 (t1 = inf: to the end)")
            object.__setattr__(self, "window", (t0, t1))

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> MetricsConfig:
        if not isinstance(data, dict):
            raise ConfigError("metrics", data, "a table")
        names = [f.name for f in dataclasses.fields(cls)]
        for k in data:
            if k not in names:
                raise ConfigError(f"metrics.{k}", data[k], "one of " + ", ".join(names))
        data = dict(data)
        for key in ("rise_limits", "window"):
            if isinstance(data.get(key), list):
                data[key] = tuple(data[key])
        return cls(**data)


def step_info(
    t: np.ndarray,
    y: np.ndarray,
    y_final: float | None = None,
    y0: float | None = None,
    settling_threshold: float = 0.02,
    rise_limits: tuple[float, float] = (0.1, 0.9),
    settled_tail: float = 0.0,
) -> dict[str, float]:
    """Step-response characteristics of sampled data (MATLAB ``stepinfo`` definitions).

    Parameters
    ----------
    t, y : arrays (n,)
        Time [s] and response.
    y_final : float, optional
        Steady-state value; the last sample when None.
    y0 : float, optional
        Initial value; 0 when None (as stepinfo and python-control assume).
    settling_threshold, rise_limits : see :class:`MetricsConfig`.
    settled_tail : float
        Fraction of the samples at the end over which the response must be inside the band
        to count as settled (settling time NaN otherwise); 0 (default) is stepinfo's rule,
        :func:`axis_metrics` passes ``steady_state_window``.

    Returns
    -------
    dict with rise_time, settling_time, overshoot [%], undershoot [%], peak, peak_time,
    settling_min, settling_max, steady_state_value. Times are NaN when the event never happens.
    """
    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if t.shape != y.shape or t.ndim != 1 or t.size < 2:
        raise ValueError("t and y must be 1-D arrays of the same length >= 2")
    yf = float(y[-1]) if y_final is None else float(y_final)
    base = 0.0 if y0 is None else float(y0)
    change = yf - base
    out = dict.fromkeys(
        ("rise_time", "settling_time", "settling_min", "settling_max", "overshoot", "undershoot"),
        math.nan,
    )
    i_peak = int(np.argmax(np.abs(y)))
    out.update(peak=float(abs(y[i_peak])), peak_time=float(t[i_peak]), steady_state_value=yf)
    if change == 0 or not math.isfinite(change):
        return out
    sgn = math.copysign(1.0, change)
    rel = sgn * (y - base)  # progress towards y_final, positive for a good step
    lo_idx = np.nonzero(rel >= rise_limits[0] * abs(change))[0]
    hi_idx = np.nonzero(rel >= rise_limits[1] * abs(change))[0]
    if lo_idx.size and hi_idx.size:
        out["rise_time"] = float(t[hi_idx[0]] - t[lo_idx[0]])
        tail = y[hi_idx[0] :]
        out["settling_min"] = float(min(tail.min(), yf))
        out["settling_max"] = float(max(tail.max(), yf))
    outside = np.nonzero(np.abs(y - yf) >= settling_threshold * abs(change))[0]
    settled = 0 if outside.size == 0 else int(outside[-1]) + 1
    if settled <= t.size - tail_samples(t.size, settled_tail):
        out["settling_time"] = float(t[settled] - t[0])
    over = float(rel.max()) - abs(change)
    out["overshoot"] = 100.0 * over / abs(change) if over > 0 else 0.0
    under = float(rel.min())
    out["undershoot"] = -100.0 * under / abs(change) if under < 0 else 0.0
    return out


def tail_samples(n: int, fraction: float) -> int:
    """Samples in the last ``fraction`` of ``n`` (at least 1): the steady-state window."""
    return max(1, round(fraction * n))


def window_samples(t: np.ndarray, window: tuple[float, float]) -> np.ndarray:
    """Boolean mask of the samples of ``t`` [s] with t0 <= t <= t1 (a relative tolerance
    of 1e-9 of the spacing, so a bound on the grid is inside)."""
    h = float(t[1] - t[0]) if t.size > 1 else 1.0
    return (t >= window[0] - 1e-9 * h) & (t <= window[1] + 1e-9 * h)


def _error_metrics(t: np.ndarray, e: np.ndarray, tail: float) -> dict[str, float]:
    if e.size == 0:
        return dict.fromkeys(("steady_state_error", "rms_error", "iae", "ise"), math.nan)
    n_tail = tail_samples(e.size, tail)
    return {
        "steady_state_error": float(np.mean(np.abs(e[-n_tail:]))),
        "rms_error": float(rms(e)),
        "iae": float(np.trapezoid(np.abs(e), t)),
        "ise": float(np.trapezoid(e * e, t)),
    }


def axis_metrics(
    t: np.ndarray,
    y: np.ndarray,
    r: np.ndarray,
    accel: np.ndarray | None,
    y0: float,
    config: MetricsConfig | None = None,
) -> dict[str, float]:
    """All per-axis metrics of one response.

    Parameters
    ----------
    t : (n,) s; y : (n,) response; r : (n,) reference; accel : (n,) acceleration or None
    y0 : initial value of the response.

    Returns
    -------
    dict keyed by :data:`METRIC_NAMES` (``rms_jerk`` only when ``accel`` is given).
    Settling, rise and peak times are NaN if the event does not occur.
    """
    cfg = config or MetricsConfig()
    y_final = float(r[-1]) if cfg.final_value == "reference" else float(y[-1])
    si = step_info(t, y, y_final, y0, cfg.settling_threshold, cfg.rise_limits,
                   cfg.steady_state_window)  # fmt: skip
    out = {
        "settling_time": si["settling_time"],
        "peak_time": si["peak_time"],
        "overshoot": si["overshoot"],
        "rise_time": si["rise_time"],
        **_error_metrics(t, r - y, cfg.steady_state_window),
    }
    if accel is not None:
        h = float(t[1] - t[0])
        out["rms_jerk"] = float(rms(logged(_jerk_of(accel, t, cfg), h, cfg.jerk_sample_time)))
    return out


def _jerk_of(accel: np.ndarray, t: np.ndarray, cfg: MetricsConfig) -> np.ndarray:
    h = float(t[1] - t[0])
    return jerk(
        accel, h, cfg.jerk_method, cfg.jerk_filter_hz, cfg.savgol_window, cfg.jerk_sample_time,
        cfg.jerk_filter_type, cfg.jerk_decimation,
    )  # fmt: skip


def window_metrics(
    t: np.ndarray,
    y: np.ndarray,
    r: np.ndarray,
    accel: np.ndarray | None,
    config: MetricsConfig,
) -> dict[str, float] | None:
    """The error and jerk metrics (:data:`WINDOW_METRICS`) over ``config.window``; None
    without a window. Arguments as :func:`axis_metrics`; the window's meaning is in
    :class:`MetricsConfig`. NaN for a window that holds no sample."""
    if config.window is None:
        return None
    sel = window_samples(t, config.window)
    out = _error_metrics(t[sel], (r - y)[sel], config.steady_state_window)
    if accel is not None:
        h = float(t[1] - t[0]) if t.size > 1 else 1.0
        keep = np.zeros(t.size, dtype=bool)  # the window's samples that the jerk log keeps
        keep[:: max(1, round((config.jerk_sample_time or h) / h))] = True
        j = _jerk_of(accel, t, config)[sel & keep]
        out["rms_jerk"] = float(rms(j)) if j.size else math.nan
    return out
