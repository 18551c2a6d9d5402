"""The barometer ([sensors.barometer]): its reading, and what it gives the estimators.

Oracles: the true altitude of the simulation and the configured statistics (white noise,
constant bias, a random walk whose variance grows as K^2 t, sample-and-hold at the rate);
for the fusion, the same runs without the barometer.
"""

from __future__ import annotations

import numpy as np
import pytest

from quadafc import Scenario, simulate
from quadafc.errors import ConfigError
from quadafc.model.estimator import EstimatorConfig
from quadafc.model.sensors import Barometer, SensorConfig
from quadafc.signals.references import StepReference

HOVER = StepReference(x=0.0, y=0.0, z=0.0)
MEMS = {"model": "imu", "accelerometer": {"noise_density": 300e-6 * 9.80665},
        "gyroscope": {"noise_density": np.radians(0.01)}}  # fmt: skip
#: A GNSS-like pose sensor: 10 Hz, 0.5 m and 0.1 m/s white noise; the filters are told to
#: fuse no attitude from it (it gives none).
GNSS = {"position_noise": 0.5, "velocity_noise": 0.1, "rate_hz": 10.0}
NO_ATTITUDE = {"ekf": {"use_attitude": False},
               "complementary": {"pose_weight": 0.0, "accel_weight": 1.0}}  # fmt: skip


def _runs(baro: dict | None, model: str = "ekf", n: int = 8, duration: float = 4.0,
          **est_keys: float):  # fmt: skip
    sens = {**MEMS, "pose": GNSS}
    if baro is not None:
        sens["barometer"] = baro
    est = EstimatorConfig(model=model, **NO_ATTITUDE[model], **est_keys)
    scns = [Scenario(duration=duration, sensors=SensorConfig.from_dict(sens), estimator=est,
                     seed=i, reference=HOVER) for i in range(n)]  # fmt: skip
    return simulate(scns, save_every=1, kernel="scalar")


def _col(r, name: str) -> np.ndarray:
    return r.aux[:, :, list(r.aux_names[0]).index(name)]


def test_the_reading_is_altitude_plus_bias_and_noise_held_at_its_rate() -> None:
    noise, bias = 0.2, 0.3
    r = _runs({"noise": noise, "bias": bias, "rate_hz": 50.0})
    err = _col(r, "baro_meas_z") - r.state[:, :, 2]
    reading = _col(r, "baro_meas_z")
    k = np.arange(reading.shape[1])
    # held between its samples: it changes only at multiples of 20 control samples (1 kHz)
    changed = np.flatnonzero((np.diff(reading, axis=1) != 0).any(axis=0)) + 1
    assert changed.size > 0 and (changed % 20 == 0).all(), changed[:5]
    fresh = err[:, k % 20 == 0]  # one value per reading, taken at its own sample
    n = fresh.size
    assert abs(fresh.mean() - bias) < 4 * noise / np.sqrt(n), fresh.mean()
    assert fresh.std() == pytest.approx(noise, rel=4 / np.sqrt(2 * n))


def test_the_bias_walk_steps_by_k_sqrt_of_the_sample_time() -> None:
    """No white noise: from one reading to the next the error changes by the walk's
    increment, of deviation K sqrt(1 / f_s) (3,200 increments: within 5 %). The EKF is told
    the barometer is 1 m noisy: it has no barometer-bias state, and trusting a walking
    barometer to the noise floor (1 mm) makes it inconsistent (measured: one seed of 8
    diverged at 3.3 s)."""
    k_walk, rate = 0.05, 100.0
    r = _runs({"bias_walk": k_walk, "rate_hz": rate}, baro_noise=1.0)
    assert all(o.value == "completed" for o in r.outcomes)
    err = _col(r, "baro_meas_z") - r.state[:, :, 2]
    fresh = err[:, np.arange(err.shape[1]) % 10 == 0]  # the readings, at 100 Hz
    steps = np.diff(fresh, axis=1).ravel()
    assert steps.size >= 3000
    assert steps.std() == pytest.approx(k_walk / np.sqrt(rate), rel=0.05)
    assert abs(steps.mean()) < 4 * steps.std() / np.sqrt(steps.size)


@pytest.mark.parametrize("model", ["ekf", "complementary"])
def test_a_barometer_makes_the_gnss_altitude_several_times_better(model: str) -> None:
    """A 10 Hz GNSS with 0.5 m of noise, with and without a 50 Hz barometer of 0.1 m:
    the estimate's z error after the first second (measured 0.051 -> 0.016 m for the EKF,
    0.050 -> 0.025 m for the complementary filter, 4 seeds of 4 s)."""
    rms = []
    for baro in (None, {"noise": 0.1, "rate_hz": 50.0}):
        r = _runs(baro, model, n=4)
        e = _col(r, "est_z")[:, 1000:] - r.state[:, 1000:, 2]
        rms.append(float(np.sqrt(np.mean(e * e))))
    assert rms[1] < 0.7 * rms[0], rms


def test_the_barometer_round_trips(tmp_path) -> None:
    sens = SensorConfig.from_dict({"model": "imu", "barometer": {"noise": 0.1, "bias": -0.2,
                                                                "rate_hz": 25.0}})  # fmt: skip
    assert sens.barometer == Barometer(noise=0.1, bias=-0.2, rate_hz=25.0)
    scn = Scenario(sensors=sens, estimator=EstimatorConfig(model="ekf"))
    scn.to_toml(tmp_path / "s.toml")
    assert Scenario.from_toml(tmp_path / "s.toml").replace(name=scn.name) == scn
    assert "barometer" not in SensorConfig.from_dict({"model": "imu"}).to_dict()


@pytest.mark.parametrize(
    ("sensors", "estimator", "key"),
    [
        ({"barometer": {"noise": 0.1}}, {"model": "ekf"}, None),  # accepted
        ({"barometer": {"noise": -0.1}}, {"model": "ekf"}, "sensors.barometer.noise"),
        ({"barometer": {"bias_walk": -1.0}}, {"model": "ekf"}, "sensors.barometer.bias_walk"),
        ({"barometer": {"rate_hz": 300.0}}, {"model": "ekf"}, "sensors.barometer.rate_hz"),
        ({"barometer": {"rate_hz": 2000.0}}, {"model": "ekf"}, "sensors.barometer.rate_hz"),
        ({"barometer": {"rate_hz": 0.0}}, {"model": "ekf"}, "sensors.barometer.rate_hz"),
        ({"barometer": {"latency": 0.01}}, {"model": "ekf"}, "sensors.barometer.latency"),
        ({"barometer": {"noise": 0.1}}, {"model": "none"}, "sensors.barometer"),
        ({"barometer": {"noise": 0.1}, "model": "ideal"}, None, "sensors.barometer"),
        ({}, {"model": "ekf", "baro_noise": 0.0}, "estimator.baro_noise"),
    ],
)  # fmt: skip
def test_bad_barometer_settings_are_refused_naming_the_key(
    sensors: dict, estimator: dict | None, key: str | None
) -> None:
    table = {"sensors": {"model": "imu", **sensors}}
    if estimator is not None:
        table["estimator"] = estimator
    if key is None:
        assert Scenario.from_dict(table).sensors.barometer == Barometer(noise=0.1)
        return
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")) as e:
        Scenario.from_dict(table)
    assert "\n" not in str(e.value)


def test_the_gnss_example_has_the_barometer_and_an_ekf_without_attitude() -> None:
    from pathlib import Path

    scn = Scenario.from_toml(Path(__file__).resolve().parents[1] / "examples" / "gnss.toml")
    assert scn.sensors.barometer == Barometer(noise=0.1, rate_hz=50.0)
    assert scn.estimator.model == "ekf" and not scn.estimator.use_attitude
    assert scn.sensors.every(scn.control_sample_time)[2] == 100  # a fix every 100 samples
