"""The realistic stages: rotors (quadafc.model.actuators), IMU and pose sensors
(quadafc.model.sensors) and wind in the loop (quadafc.sim.stages).

Expected values come from the models' definitions (a first-order lag reaches 1 - 1/e at
tau; a white-noise density N sampled at f_s has per-sample std N sqrt(f_s)), from
scipy.signal (the Butterworth filter the IMU applies) and from the paper's ideal stages,
which the realistic ones must reproduce when every imperfection is off.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from quadafc import AFCConfig, Scenario, Simulation, paper_disturbance, simulate
from quadafc.control import make_controller
from quadafc.errors import ConfigError
from quadafc.model.actuators import ActuatorConfig, hover_speed, rotor_advance, rotor_command
from quadafc.model.params import VehicleParams
from quadafc.model.sensors import SensorConfig, imu_measure, pack, state_width
from quadafc.signals.wind import WindConfig

VEH = VehicleParams()
TS = 1e-3
G = VEH.gravity


def imu(**kw: object) -> SensorConfig:
    return SensorConfig.from_dict({"model": "imu", **kw})


# -- rotors --------------------------------------------------------------------------------
def _speed_command(w: float) -> np.ndarray:
    """U1..U4 whose mixer output is ``w`` on every rotor (eq. 21)."""
    return np.array([4 * VEH.thrust_coeff * w * w, 0.0, 0.0, 0.0])


def test_motor_lag_reaches_63_percent_at_tau() -> None:
    tau = 0.03
    cfg = ActuatorConfig(model="rotors", tau=tau)
    ap = cfg.pack(VEH, TS)
    as_ = cfg.init_state(VEH)
    w0 = hover_speed(VEH)
    w1 = 1.2 * w0
    vp = VEH.as_array()
    u, w2, aux = np.zeros(4), np.zeros(4), np.zeros(4)
    assert rotor_command(ap, as_, _speed_command(w1), vp, aux) == 0
    np.testing.assert_allclose(aux, w1, rtol=1e-12)
    speeds = []
    for _ in range(100):
        rotor_advance(ap, as_, u, w2, vp)
        speeds.append(math.sqrt(w2[0]))
    frac = (np.array(speeds) - w0) / (w1 - w0)
    k = int(np.argmax(frac >= 1 - math.exp(-1)))  # speeds[k] is the speed at (k + 1) TS
    assert abs((k + 1) * TS - tau) <= TS * (1 + 1e-9)  # +- one sample
    # the forces are the actual speeds' (eq. 21): U1 = 4 K_F omega^2
    assert u[0] == pytest.approx(4 * VEH.thrust_coeff * speeds[-1] ** 2, rel=1e-12)


def test_rotor_limits_clip_the_command_and_count_saturation() -> None:
    cfg = ActuatorConfig(model="rotors", thrust_to_weight=2.0)
    lo, hi = cfg.speed_limits(VEH)
    assert hi == pytest.approx(hover_speed(VEH) * math.sqrt(2.0))
    ap, as_ = cfg.pack(VEH, TS), cfg.init_state(VEH)
    aux = np.zeros(4)
    assert rotor_command(ap, as_, _speed_command(3 * hi), VEH.as_array(), aux) == 4
    np.testing.assert_allclose(aux, hi)
    assert rotor_command(ap, as_, np.array([-50.0, 0, 0, 0]), VEH.as_array(), aux) == 4
    np.testing.assert_allclose(aux, lo)
    np.testing.assert_array_equal(as_[12:16], 2.0)


def test_the_plant_receives_the_forces_of_the_reported_rotor_speeds() -> None:
    base = Scenario(duration=2.0, disturbances=paper_disturbance("sine"))
    scn = base.replace(actuators=ActuatorConfig(model="rotors", tau=0.02))
    r = simulate([scn])
    w2 = r.rotor_speed[0] ** 2
    kf, km = VEH.thrust_coeff, VEH.moment_coeff
    u = np.column_stack([kf * w2.sum(1), kf * (w2[:, 2] - w2[:, 3]), kf * (w2[:, 1] - w2[:, 0]),
                         km * (w2[:, 2] + w2[:, 3] - w2[:, 0] - w2[:, 1])])  # fmt: skip
    np.testing.assert_allclose(r.u[0], u, rtol=1e-9, atol=1e-9)
    # the paper's first command (U1 = 337.9 N, 53x the weight) is cut to the rotors' limit
    wmax = scn.actuators.speed_limits(VEH)[1]
    assert r.u[0, :, 0].max() <= 4 * kf * wmax**2 * (1 + 1e-12)
    assert r.saturation[0].sum() > 0
    df = r.to_dataframe()
    assert {"omega_cmd1", "omega_cmd4"} <= set(df.columns)
    assert (df[["omega_cmd1", "omega_cmd2", "omega_cmd3", "omega_cmd4"]] <= wmax + 1e-9).all().all()
    assert "omega_cmd1" not in simulate([base]).to_dataframe().columns


def test_a_weak_motor_and_a_thrust_coefficient_error_change_the_applied_forces() -> None:
    scn = Scenario(duration=1.0)
    weak = ActuatorConfig(model="rotors", efficiency=(0.8, 1.0, 1.0, 1.0))
    r = simulate([scn.replace(actuators=weak)], save_every=1)
    w2 = r.rotor_speed[0, 10] ** 2
    kf = VEH.thrust_coeff
    assert r.u[0, 10, 0] == pytest.approx(kf * (0.8 * w2[0] + w2[1] + w2[2] + w2[3]), rel=1e-9)
    low = ActuatorConfig(model="rotors", thrust_coeff_ratio=0.9)
    r = simulate([scn.replace(actuators=low)])
    assert r.u[0, 10, 0] == pytest.approx(0.9 * kf * (r.rotor_speed[0, 10] ** 2).sum(), rel=1e-9)


# -- IMU ------------------------------------------------------------------------------------
def _imu_readings(cfg: SensorConfig, truth: np.ndarray, n: int, seed: int = 3) -> np.ndarray:
    """Readings of ``n`` samples of a vehicle whose true specific force in the body frame is
    ``truth[k]`` (3,) at rest and level (so body frame = world frame), gyro zero."""
    from quadafc._random import key_halves

    lat = cfg.latencies(TS)
    sp = pack(cfg, G, TS, key_halves(seed, (0,)), False, lat)
    ss = np.zeros(state_width(lat))
    s = np.zeros(12)
    f = np.zeros(12)
    meas, aux, r, u, as_ = np.zeros(24), np.zeros(16), np.zeros(9), np.zeros(4), np.zeros(0)
    z = np.zeros(22)
    out = np.empty((n, 16))
    for k in range(n):
        f[6:9] = truth[k] - np.array([0.0, 0.0, G])  # kinematic acceleration
        imu_measure(sp, ss, as_, k, k * TS, TS, s, u, f, meas, aux, r, z)
        out[k] = aux
    return out


def test_accelerometer_noise_and_bias_have_the_configured_statistics() -> None:
    n = 20_000
    cfg = imu(accelerometer={"noise_density": 2e-3, "bias": [0.05, -0.02, 0.1]})
    at_rest = np.tile([0.0, 0.0, G], (n, 1))
    x = _imu_readings(cfg, at_rest, n)[:, :3]
    sigma = 2e-3 * math.sqrt(1 / TS)  # per-sample std of a density sampled at 1 / TS
    np.testing.assert_allclose(x.std(axis=0), sigma, rtol=0.03)  # ~2 % std error at n = 2e4
    np.testing.assert_allclose(x.mean(axis=0) - [0, 0, G], [0.05, -0.02, 0.1],
                               atol=5 * sigma / math.sqrt(n))  # fmt: skip


def test_bias_random_walk_increments_have_the_configured_std() -> None:
    n = 20_000
    cfg = imu(accelerometer={"bias_walk": 1e-2})
    x = _imu_readings(cfg, np.tile([0.0, 0.0, G], (n, 1)), n)[:, :3]
    steps = np.diff(x, axis=0)
    np.testing.assert_allclose(steps.std(axis=0), 1e-2 * math.sqrt(TS), rtol=0.03)


def test_latency_shows_as_the_configured_shift() -> None:
    n = 2000
    rng = np.random.default_rng(0)
    truth = np.column_stack([rng.standard_normal(n), rng.standard_normal(n), np.full(n, G)])
    cfg = imu(accelerometer={"latency": 0.007})
    x = _imu_readings(cfg, truth, n)[:, 0]
    lags = signal.correlation_lags(n, n)
    xc = signal.correlate(x - x.mean(), truth[:, 0] - truth[:, 0].mean())
    assert lags[np.argmax(xc)] == 7
    np.testing.assert_array_equal(x[7:], truth[:-7, 0])


@pytest.mark.parametrize("order", [1, 2])
def test_the_imu_filter_is_scipy_butterworth_with_minus_3_db_at_the_cutoff(order: int) -> None:
    fc = 40.0
    n = 4000
    t = np.arange(n) * TS
    u = np.sin(2 * np.pi * fc * t)
    truth = np.column_stack([u, np.zeros(n), np.full(n, G)])
    cfg = imu(accelerometer={"filter_order": order, "cutoff_hz": fc})
    y = _imu_readings(cfg, truth, n)[:, 0]
    b, a = signal.butter(order, fc, fs=1 / TS)
    np.testing.assert_allclose(y, signal.lfilter(b, a, u), atol=1e-12)
    amp = np.abs(y[n // 2 :]).max()
    assert 20 * np.log10(amp) == pytest.approx(-3.0103, abs=0.02)


def test_an_ideal_imu_reproduces_the_ideal_sensors() -> None:
    """With every imperfection off, the IMU model measures what the paper's sensors do; AFC
    on z (accelerometer alone, no gyro derivative) equals today's AFC to rounding."""
    base = Scenario(duration=3.0, disturbances=paper_disturbance("sine"))
    z_afc = base.replace(scheme="pid-afc", afc=AFCConfig(channels=("z",)))
    batch = [base, base.replace(sensors=imu()), z_afc, z_afc.replace(sensors=imu())]
    r = simulate(batch, save_every=10)
    np.testing.assert_array_equal(r.state[1], r.state[0])
    np.testing.assert_allclose(r.state[3], r.state[2], rtol=0, atol=1e-11)


def test_noisy_sensors_keep_every_scheme_bounded_and_are_seeded() -> None:
    cfg = imu(accelerometer={"noise_density": 3e-3, "latency": 0.002},
              gyroscope={"noise_density": 1.7e-4, "filter_order": 2, "cutoff_hz": 80.0},
              pose={"position_noise": 0.002, "attitude_noise": 0.002})  # fmt: skip
    base = Scenario(duration=4.0, disturbances=paper_disturbance("sine"), sensors=cfg, seed=11)
    schemes = ("pid", "pid-afc", "pid-ilafc", "pid-flafc")
    batch = [base.replace(scheme=s) for s in schemes]
    r = simulate(batch, save_every=20)
    assert all(o.value == "completed" for o in r.outcomes)
    assert np.abs(r.state[:, :, 2] - r.reference[:, :, 2]).max() < 2.0
    alone = simulate([batch[1]], save_every=20)
    np.testing.assert_array_equal(alone.state[0], r.state[1])  # batch = single run
    other = simulate([batch[1].replace(seed=12)], save_every=20)
    assert not np.array_equal(other.state[0], r.state[1])
    df = alone.to_dataframe()
    assert {"acc_meas_z", "gyro_meas_q", "afc_alpha_z", "afc_u1"} <= set(df.columns)


def test_segments_with_every_realistic_stage_equal_one_run() -> None:
    scn = Scenario(
        duration=1.0, scheme="pid-ilafc", seed=5,
        sensors=imu(accelerometer={"noise_density": 3e-3, "latency": 0.003,
                                   "filter_order": 1, "cutoff_hz": 60.0}),
        actuators=ActuatorConfig(model="rotors", tau=0.03),
        wind=WindConfig(steady=(2.0, 0.0, 0.0), turbulence="moderate"),
    )  # fmt: skip
    ctrl = make_controller(scn.scheme)
    whole = Simulation([scn], ctrl)
    a = whole.advance(None)
    parts = Simulation([scn], ctrl)
    segs = [parts.advance(n) for n in (137, 400, 1000)]
    np.testing.assert_array_equal(np.concatenate([s["state"] for s in segs], axis=1), a["state"])
    np.testing.assert_array_equal(np.concatenate([s["aux"] for s in segs], axis=1), a["aux"])


# -- wind in the loop -----------------------------------------------------------------------
def test_wind_acts_through_the_drag_on_the_airspeed() -> None:
    base = Scenario(duration=0.5)
    r = simulate([base, base.replace(wind=WindConfig(steady=(3.0, -1.0, 0.5)))])
    extra = r.accel[1, 0, :3] - r.accel[0, 0, :3]  # -K (v - w) at rest: +K w
    np.testing.assert_allclose(extra, [VEH.k1 * 3.0, -VEH.k2 * 1.0, VEH.k3 * 0.5], rtol=1e-9)
    df = r[1].to_dataframe()
    np.testing.assert_allclose(df[["wind_x", "wind_y", "wind_z"]].to_numpy()[0], [3, -1, 0.5])


# -- refusals -------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("table", "key"),
    [
        ({"actuators": {"model": "rotors", "tau": -0.01}}, "actuators.tau"),
        ({"actuators": {"model": "rotors", "omega_max": 200.0}}, "actuators.omega_max"),
        ({"actuators": {"tau": 0.03}}, "actuators.tau"),
        ({"actuators": {"model": "motors"}}, "actuators.model"),
        ({"sensors": {"model": "imu", "accelerometer": {"noise_density": -1}}},
         "sensors.accelerometer.noise_density"),
        ({"sensors": {"model": "imu", "gyroscope": {"latency": 0.0025}}},
         "sensors.gyroscope.latency"),
        ({"sensors": {"model": "imu", "accelerometer": {"filter_order": 2}}},
         "sensors.accelerometer.cutoff_hz"),
        ({"sensors": {"model": "imu", "afc_cutoff_hz": 600.0, "afc_filter_order": 1}},
         "sensors.afc_cutoff_hz"),
        ({"sensors": {"accelerometer": {"noise_density": 1e-3}}}, "sensors.accelerometer"),
        ({"sensors": {"model": "imu", "pose": {"latency": -1}}}, "sensors.pose.latency"),
        ({"wind": {"turbulence": "custom", "sigma": [-1, 0, 0], "length": [1, 1, 1]}},
         "wind.sigma"),
        ({"seed": -3}, "seed"),
    ],
)  # fmt: skip
def test_bad_values_are_refused_naming_the_key(table: dict, key: str) -> None:
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")) as e:
        Scenario.from_dict(table)
    assert "\n" not in str(e.value)


def test_realistic_scenarios_round_trip_through_toml(tmp_path) -> None:
    scn = Scenario(
        seed=9, actuators=ActuatorConfig(model="rotors", tau=0.03, efficiency=(0.8, 1, 1, 1)),
        sensors=imu(accelerometer={"noise_density": 3e-3, "bias": [0.1, 0, 0]},
                    pose={"latency": 0.002}),
        wind=WindConfig(steady=(1.0, 0.0, 0.0), turbulence="light"),
    )  # fmt: skip
    back = Scenario.from_toml(tmp_path / "s.toml") if scn.to_toml(tmp_path / "s.toml") else None
    assert back is not None
    assert back.replace(name=scn.name) == scn


def test_realistic_stages_need_the_compiled_engine() -> None:
    scn = Scenario(duration=0.1, actuators=ActuatorConfig(model="rotors"))
    with pytest.raises(ConfigError, match=r"scenarios\[0\]\.actuators"):
        simulate([scn], engine="python")


def test_sweep_samples_get_their_own_noise_seed_shared_by_the_schemes() -> None:
    from quadafc.sweeps import SweepSpec

    spec = SweepSpec.from_dict({
        "name": "s", "samples": 3, "seed": 4, "schemes": ["pid", "pid-afc"],
        "base": {"duration": 1.0, "sensors": {"model": "imu"}},
        "parameters": {"sensors.accelerometer.noise_density": {
            "dist": "uniform", "low": 1e-3, "high": 3e-3}},
    })  # fmt: skip
    seeds = [[s.seed for s in spec.sample(i).scenarios] for i in range(3)]
    assert all(a == b for a, b in seeds)
    assert len({a for a, _ in seeds}) == 3
    expect = np.random.SeedSequence([4, 0], spawn_key=(1,)).generate_state(1, np.uint32)[0]
    assert seeds[1][0] == int(expect)


def test_afc_thrust_from_the_unclipped_command_winds_up_at_the_rotor_limits() -> None:
    """The measurement behind the default afc_thrust = "mixer" (quadafc.model.sensors): with
    T' from the controller's unclipped command, a saturated rotor's missing force reads as
    a disturbance and AFC asks for ever more; from the clipped speeds it does not."""
    real = Scenario.from_toml(
        __import__("pathlib").Path(__file__).parents[1] / "examples" / "realistic.toml"
    ).replace(duration=3.0)
    table = real.sensors.to_dict()
    runs = [real.replace(sensors=SensorConfig.from_dict({**table, "afc_thrust": thr}))
            for thr in ("mixer", "command", "rotors")]  # fmt: skip
    r = simulate(runs, save_every=100)
    assert [o.value for o in r.outcomes] == ["completed", "diverged", "completed"]


@pytest.mark.parametrize("thrust", ["mixer", "command", "rotors"])
def test_afc_thrust_starts_at_the_hovering_rotors_force(thrust: str) -> None:
    """With rotors spinning at the hover speed at t = 0, T' at the first sample is their
    force (U1 = 4 K_F omega_h^2 = m g) whatever its source, not zero."""
    scn = Scenario(duration=0.01, scheme="pid-afc", actuators=ActuatorConfig(model="rotors"),
                   sensors=imu(afc_thrust=thrust, accelerometer={"latency": 0.003}))  # fmt: skip
    sim = Simulation([scn], make_controller("pid-afc"))
    sim.advance(1)
    mg = VEH.mass * VEH.gravity
    assert sim.AUX[0, 4 + 12] == pytest.approx(mg, rel=1e-12)  # afc_u1 after omega_cmd1..4
