"""Metrics against python-control, MATLAB's documentation and closed forms."""

from __future__ import annotations

import control
import numpy as np
import pytest
from scipy import signal

from quadafc.analysis import jerk, rms, step_info
from quadafc.analysis.metrics import axis_metrics

KEYS = {
    "rise_time": "RiseTime",
    "settling_time": "SettlingTime",
    "settling_min": "SettlingMin",
    "settling_max": "SettlingMax",
    "overshoot": "Overshoot",
    "undershoot": "Undershoot",
    "peak": "Peak",
    "peak_time": "PeakTime",
    "steady_state_value": "SteadyStateValue",
}

SYSTEMS = [
    control.tf([1, 5, 5], [1, 1.65, 5, 6.5, 2]),
    control.tf([1], [1, 0.4, 1]),  # lightly damped
    control.tf([-1, 1], [1, 1, 1]),  # non-minimum phase: undershoot
    control.tf([2], [1, 3, 2]),  # over-damped
    control.tf([-3], [1, 2, 4]),  # negative final value
]


@pytest.mark.parametrize("sys", SYSTEMS, ids=lambda s: str(s.num[0][0]))
@pytest.mark.parametrize("final", ["last", "dcgain"])
def test_step_info_equals_python_control(sys, final):
    t = np.linspace(0, 40, 8001)
    _, y = control.step_response(sys, T=t)
    yf = None if final == "last" else float(control.dcgain(sys))
    ours = step_info(t, y, y_final=yf)
    theirs = control.step_info(y, T=t, yfinal=yf)
    for k, ck in KEYS.items():
        assert ours[k] == pytest.approx(theirs[ck], rel=1e-12, abs=1e-12), k
    # Our settling rule (settled over the whole last 10 %, as axis_metrics applies it) changes
    # none of these: each settles well before t = 36 s.
    ruled = step_info(t, y, y_final=yf, settled_tail=0.1)
    assert ruled == ours


def test_step_info_matches_matlab_documentation_example():
    """MATLAB stepinfo documentation example, tf([1 5 5],[1 1.65 5 6.5 2]); values as
    quoted by python-control's timeresp_test.py (MATLAB's grid differs, hence 2 %)."""
    matlab = {
        "rise_time": 3.8456,
        "settling_time": 27.9762,
        "settling_min": 2.0689,
        "settling_max": 2.6873,
        "overshoot": 7.4915,
        "peak": 2.6873,
        "peak_time": 8.0530,
    }
    t = np.linspace(0, 60, 60001)
    _, y = signal.step(([1, 5, 5], [1, 1.65, 5, 6.5, 2]), T=t)
    ours = step_info(t, y, y_final=2.5)
    for k, v in matlab.items():
        assert ours[k] == pytest.approx(v, rel=2e-2), k
    assert ours["undershoot"] == 0


def test_step_info_handles_nonzero_initial_value():
    t = np.linspace(0, 10, 10001)
    y = 2 + 3 * (1 - np.exp(-t))
    si = step_info(t, y, y_final=5.0, y0=2.0)
    # 10 % to 90 % of a first-order rise: ln 9 time constants; 2 % band: ln 50.
    assert si["rise_time"] == pytest.approx(np.log(9), abs=2e-3)
    assert si["settling_time"] == pytest.approx(np.log(50), abs=2e-3)
    assert si["overshoot"] == 0


def test_axis_metrics_closed_forms():
    t = np.linspace(0, 10, 100001)
    y = 1 - np.exp(-t)
    r = np.ones_like(t)
    m = axis_metrics(t, y, r, None, y0=0.0)
    assert m["iae"] == pytest.approx(1 - np.exp(-10), rel=1e-8)
    assert m["ise"] == pytest.approx((1 - np.exp(-20)) / 2, rel=1e-8)
    assert m["rms_error"] == pytest.approx(np.sqrt((1 - np.exp(-20)) / 20), rel=1e-4)
    tail = t >= 9.0
    assert m["steady_state_error"] == pytest.approx(np.mean(np.exp(-t[tail])), rel=1e-3)
    assert "rms_jerk" not in m


def test_rms_is_eq_36():
    x = np.array([3.0, -4.0])
    assert rms(x) == pytest.approx(np.sqrt(12.5))


@pytest.mark.parametrize("method,order", [("backward", 1), ("central", 2)])
def test_jerk_differentiators_converge(method, order):
    w = 2 * np.pi
    errs = []
    for h in (1e-2, 5e-3, 2.5e-3):
        t = np.arange(0, 2 + h / 2, h)
        j = jerk(np.sin(w * t), h, method)
        sel = slice(2, -2)
        errs.append(np.max(np.abs(j[sel] - w * np.cos(w * t[sel]))))
    rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(rates - order) < 0.2), rates


def test_savgol_jerk_and_filter_smooth_noise():
    h = 1e-3
    t = np.arange(0, 2, h)
    rng = np.random.default_rng(0)
    a = np.sin(2 * np.pi * t) + 1e-4 * rng.standard_normal(t.size)
    exact = 2 * np.pi * np.cos(2 * np.pi * t)
    raw = jerk(a, h, "backward")
    sg = jerk(a, h, "savgol", savgol_window=51)
    lp = jerk(a, h, "backward", filter_hz=20.0)
    inner = slice(100, -100)
    e_raw = rms(raw[inner] - exact[inner])
    assert rms(sg[inner] - exact[inner]) < e_raw / 5
    assert rms(lp[inner] - exact[inner]) < e_raw / 5


def test_jerk_sample_time_differentiates_the_logged_acceleration():
    from quadafc.analysis.jerk import logged
    from quadafc.analysis.metrics import MetricsConfig
    from quadafc.errors import ConfigError

    h, st = 1e-3, 0.02
    t = np.arange(0, 1 + h / 2, h)
    rng = np.random.default_rng(1)
    a = rng.standard_normal((t.size, 2))
    j = jerk(a, h, "backward", sample_time=st)
    assert j.shape == a.shape
    coarse = np.diff(a[::20], axis=0) / st  # what a 20 ms log differentiated gives
    np.testing.assert_array_equal(logged(j, h, st)[1:], coarse)
    np.testing.assert_array_equal(j[:20], 0)  # the first logged sample holds 0 ...
    np.testing.assert_array_equal(j[20:40], np.tile(coarse[0], (20, 1)))  # ... then each holds
    np.testing.assert_array_equal(jerk(a, h, sample_time=h), jerk(a, h))  # one step: unchanged
    # axis_metrics takes the RMS over the logged samples only.
    y = np.zeros_like(t)
    m = axis_metrics(t, y, y, a[:, 0], 0.0, MetricsConfig(jerk_sample_time=st))
    assert m["rms_jerk"] == pytest.approx(rms(np.r_[0.0, coarse[:, 0]]), rel=1e-14)
    for bad in (0.0015, 5e-4):  # not a whole number of samples
        with pytest.raises(ConfigError) as e:
            jerk(a, h, sample_time=bad)
        assert e.value.field == "metrics.jerk_sample_time"
    with pytest.raises(ConfigError) as e:
        MetricsConfig(jerk_sample_time=-0.02)
    assert e.value.field == "metrics.jerk_sample_time"


def test_jerk_causal_filter_and_mean_decimation_against_hand_written_forms():
    """The causal low-pass is the bilinear first-order section run forwards from rest,
    y_k = (w (x_k + x_{k-1}) - (w - 1) y_{k-1}) / (w + 1) with w = tan(pi f h) (written out
    here, not taken from scipy); the mean log averages each block of m samples ending at
    the logged one."""
    from quadafc.analysis.jerk import logged
    from quadafc.analysis.metrics import MetricsConfig
    from quadafc.errors import ConfigError

    h, f = 1e-3, 15.0
    rng = np.random.default_rng(7)
    a = rng.standard_normal((400, 2))
    raw = jerk(a, h)
    w = np.tan(np.pi * f * h)
    y = np.zeros_like(raw)
    prev_x = np.zeros(2)
    prev_y = np.zeros(2)
    for k in range(raw.shape[0]):
        y[k] = (w * (raw[k] + prev_x) - (w - 1) * prev_y) / (w + 1)
        prev_x, prev_y = raw[k], y[k]
    np.testing.assert_allclose(jerk(a, h, filter_hz=f, filter_type="causal"), y, atol=1e-9)
    # the zero-phase default is another filter (it does not lag)
    assert not np.allclose(jerk(a, h, filter_hz=f), y, atol=1e-3)

    m, st = 10, 0.01
    blocks = [a[0]] + [a[k - m + 1 : k + 1].mean(axis=0) for k in range(m, a.shape[0], m)]
    coarse = np.diff(np.array(blocks), axis=0) / st
    got = logged(jerk(a, h, sample_time=st, decimation="mean"), h, st)
    np.testing.assert_allclose(got[1:], coarse, rtol=1e-12, atol=1e-9)
    assert np.all(got[0] == 0)
    # MetricsConfig takes both, and names a bad value
    for key, bad in (("jerk_filter_type", "acausal"), ("jerk_decimation", "median")):
        with pytest.raises(ConfigError) as e:
            MetricsConfig(**{key: bad})
        assert e.value.field == f"metrics.{key}"
    cfg = MetricsConfig(jerk_sample_time=st, jerk_decimation="mean")
    t = np.arange(a.shape[0]) * h
    mm = axis_metrics(t, t * 0, t * 0, a[:, 0], 0.0, cfg)
    assert mm["rms_jerk"] == pytest.approx(rms(np.r_[0.0, coarse[:, 0]]), rel=1e-12)
