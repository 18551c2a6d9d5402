"""Sensor rates (quadafc.model.sensors): each sensor reads at its own rate, the control rate
divided by a whole number, and holds its last reading in between.

Expected values come from the definitions: a reading taken every n-th control sample and
held; white noise of density N read at f Hz has per-sample standard deviation N sqrt(f); the
sensor's Butterworth filter is scipy's at the sensor's own rate; the backward difference of
a gyroscope reading a ramp of slope k, over the sensor's sample time, is k.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from quadafc import Scenario, simulate
from quadafc._random import key_halves
from quadafc.errors import ConfigError
from quadafc.model.params import VehicleParams
from quadafc.model.sensors import SensorConfig, imu_measure, pack, state_width
from quadafc.records import M_ACC, M_STATE

TS = 1e-3
G = VehicleParams().gravity


def imu(**kw: object) -> SensorConfig:
    return SensorConfig.from_dict({"model": "imu", **kw})


def _run(cfg: SensorConfig, n: int, truth_state, truth_accel=None, seed: int = 3):
    """(aux, meas) of ``n`` control samples of a level vehicle whose true state at sample k
    is ``truth_state(k)`` (12,) and kinematic acceleration ``truth_accel(k)`` (3,)."""
    lat = cfg.latencies(TS)
    sp = pack(cfg, G, TS, key_halves(seed, (0,)), False, lat)
    ss = np.zeros(state_width(lat))
    f = np.zeros(12)
    meas, aux, r, u, as_ = np.zeros(24), np.zeros(16), np.zeros(9), np.zeros(4), np.zeros(0)
    z = np.zeros(22)
    aux_out, meas_out = np.empty((n, 16)), np.empty((n, 24))
    for k in range(n):
        s = np.asarray(truth_state(k), dtype=float)
        f[6:9] = truth_accel(k) if truth_accel is not None else 0.0
        imu_measure(sp, ss, as_, k, k * TS, TS, s, u, f, meas, aux, r, z)
        aux_out[k], meas_out[k] = aux, meas
    return aux_out, meas_out


def test_a_slow_pose_sensor_holds_the_reading_of_its_last_sample() -> None:
    n = 95
    state = lambda k: np.r_[0.01 * k, 0.0, 2.0 + 0.001 * k, np.zeros(3), 0.5, 0.0, 0.0, 0, 0, 0]  # noqa: E731
    _, meas = _run(imu(pose={"rate_hz": 100.0}), n, state)
    sampled = 10 * (np.arange(n) // 10)  # a 100 Hz sensor reads at every 10th 1 kHz sample
    np.testing.assert_array_equal(meas[:, M_STATE], 0.01 * sampled)
    np.testing.assert_array_equal(meas[:, M_STATE + 2], 2.0 + 0.001 * sampled)
    # with a latency, the held reading arrives late: the reading at k is the one taken at
    # the last 100 Hz sample at or before k - latency (the first reading before then)
    _, late = _run(imu(pose={"rate_hz": 100.0, "latency": 0.004}), n, state)
    taken = 10 * (np.maximum(np.arange(n) - 4, 0) // 10)
    np.testing.assert_array_equal(late[:, M_STATE], 0.01 * taken)


def test_a_slow_accelerometer_holds_and_has_the_noise_of_its_own_rate() -> None:
    n = 40_000
    rate = 250.0  # every 4th control sample
    cfg = imu(accelerometer={"noise_density": 2e-3, "rate_hz": rate})
    aux, _ = _run(cfg, n, lambda k: np.zeros(12))
    x = aux[:, 0]
    held = x.reshape(-1, 4)
    np.testing.assert_array_equal(held, np.repeat(held[:, :1], 4, axis=1))
    # per-sample std N sqrt(f) at the sensor's rate, not the control rate's (2x larger)
    np.testing.assert_allclose(held[:, 0].std(), 2e-3 * math.sqrt(rate), rtol=0.04)


def test_a_slow_gyroscope_filters_at_its_own_rate_and_differences_over_its_period() -> None:
    fc, rate, n = 20.0, 200.0, 2000
    m = round(1 / TS / rate)
    u = np.sin(2 * np.pi * fc * np.arange(n) * TS)
    state = lambda k: np.r_[np.zeros(9), 0.0, u[k], 0.0]  # noqa: E731
    aux, _ = _run(imu(gyroscope={"filter_order": 2, "cutoff_hz": fc, "rate_hz": rate}), n, state)
    b, a = signal.butter(2, fc, fs=rate)
    np.testing.assert_allclose(aux[::m, 4], signal.lfilter(b, a, u[::m]), atol=1e-12)
    # a ramp of slope 3 rad/s^2 on the roll rate: alpha' = 3 once two samples have arrived,
    # with a 3-sample latency too (the difference of the samples as they arrive)
    ramp = lambda k: np.r_[np.zeros(9), 3.0 * k * TS, 0.0, 0.0]  # noqa: E731
    for lat in (0.0, 0.003):
        _, meas = _run(imu(gyroscope={"rate_hz": rate, "latency": lat}), 60, ramp)
        first = round(lat / TS) + m  # the second sample's arrival
        np.testing.assert_allclose(meas[first:, M_ACC + 3], 3.0, rtol=1e-9)
        np.testing.assert_array_equal(meas[:first, M_ACC + 3], 0.0)


def test_sensor_rates_run_in_the_loop_and_round_trip(tmp_path) -> None:
    cfg = imu(pose={"rate_hz": 100.0, "position_noise": 1e-3},
              accelerometer={"rate_hz": 500.0}, gyroscope={"rate_hz": 500.0})  # fmt: skip
    scn = Scenario(duration=1.0, sensors=cfg, seed=2)
    scn.to_toml(tmp_path / "s.toml")
    back = Scenario.from_toml(tmp_path / "s.toml")
    assert back.replace(name=scn.name) == scn
    r = simulate([scn], save_every=1)
    assert r.outcomes[0].value == "completed"
    acc = r.aux[0][:, list(r.aux_names[0]).index("acc_meas_z")]
    np.testing.assert_array_equal(acc[1::2], acc[0::2][: acc[1::2].size])  # held for 2 samples


@pytest.mark.parametrize(
    ("table", "key", "says"),
    [
        ({"pose": {"rate_hz": 300.0}}, "sensors.pose.rate_hz", "divided by a whole number"),
        ({"pose": {"rate_hz": 2000.0}}, "sensors.pose.rate_hz", "at most the control rate"),
        ({"accelerometer": {"rate_hz": 0.0}}, "sensors.accelerometer.rate_hz", "> 0"),
        ({"gyroscope": {"rate_hz": 100.0, "filter_order": 1, "cutoff_hz": 60.0}},
         "sensors.gyroscope.cutoff_hz", "Nyquist frequency 50 Hz"),
    ],
)  # fmt: skip
def test_bad_rates_are_refused_naming_the_key(table: dict, key: str, says: str) -> None:
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")) as e:
        Scenario.from_dict({"sensors": {"model": "imu", **table}})
    assert says in str(e.value) and "\n" not in str(e.value)
