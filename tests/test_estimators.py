"""The state estimator between the sensors and the controller ([estimator]).

Oracles: ``scipy.spatial.transform.Rotation`` for the attitude arithmetic
(quadafc.model.attitude), ``filterpy``'s ``KalmanFilter`` for the position and velocity
filter (the same inputs, to 1e-10), the true state of the simulation for the estimate
(noise-free sensors: the estimate converges to it), and the scalar loop for the lanes.
"""

from __future__ import annotations

import numba
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from quadafc import Scenario, paper_disturbance, simulate
from quadafc.errors import ConfigError
from quadafc.model import attitude as att
from quadafc.model.complementary import pv_predict, pv_update
from quadafc.model.estimator import ES_P, ES_P00, ES_P01, ES_P11, ES_V, N_ES, EstimatorConfig
from quadafc.model.sensors import SensorConfig
from quadafc.records import M_STATE
from quadafc.signals.references import StepReference
from quadafc.vocabulary import STATE_NAMES

EST_COLUMNS = [f"est_{n}" for n in STATE_NAMES]


def _euler(rng: np.random.Generator) -> np.ndarray:
    return rng.uniform([-1.2, -1.2, -3.0], [1.2, 1.2, 3.0])


def test_the_attitude_arithmetic_is_scipys() -> None:
    rng = np.random.default_rng(1)
    for _ in range(20):
        phi, theta, psi = _euler(rng)
        rot = Rotation.from_euler("ZYX", [psi, theta, phi])  # R = Rz(psi) Ry(theta) Rx(phi)
        x, y, z, w = rot.as_quat()
        q = np.array(att.quat_from_euler(phi, theta, psi))
        np.testing.assert_allclose(np.abs(q), np.abs([w, x, y, z]), atol=1e-14)
        v = rng.normal(size=3)
        np.testing.assert_allclose(att.rotate(*q, *v), rot.apply(v), atol=1e-14)
        np.testing.assert_allclose(att.rotate_back(*q, *v), rot.inv().apply(v), atol=1e-14)
        # a small body-frame turn d: R(m) = R(q) exp([d]x); the error recovers d
        d = rng.normal(size=3) * 1e-4
        m = (rot * Rotation.from_rotvec(d)).as_quat()
        err = att.quat_error(*q, m[3], m[0], m[1], m[2])
        np.testing.assert_allclose(err, d, atol=1e-11)


def test_euler_and_body_rates_are_the_kinematics_of_the_rotation() -> None:
    """omega = W(phi, theta) e' = vex(R^T dR/dt) of R(t) = R(e + t e'), by central
    differences of scipy's R; euler_rates inverts W."""
    rng = np.random.default_rng(2)
    h = 1e-6
    for _ in range(10):
        e, de = _euler(rng), rng.normal(size=3)
        mats = [Rotation.from_euler("ZYX", (e + s * h * de)[::-1]).as_matrix() for s in (-1, 1)]
        r0 = Rotation.from_euler("ZYX", e[::-1]).as_matrix()
        w = r0.T @ (mats[1] - mats[0]) / (2 * h)
        omega = np.array([w[2, 1], w[0, 2], w[1, 0]])
        w = np.reshape(att.rate_matrix(e[0], e[1]), (3, 3))
        np.testing.assert_allclose(w @ de, omega, atol=1e-8)
        np.testing.assert_allclose(att.euler_rates(e[0], e[1], *omega), de, atol=1e-8)


@pytest.mark.parametrize("use_velocity", [True, False])
def test_the_position_filter_is_filterpys_kalman_filter(use_velocity: bool) -> None:
    from filterpy.kalman import KalmanFilter

    rng = np.random.default_rng(3)
    ts, qa, rp, rv = 0.004, 0.3, 1e-4, 4e-3
    kf = KalmanFilter(dim_x=6, dim_z=6 if use_velocity else 3, dim_u=3)
    kf.F = np.kron(np.eye(3), [[1.0, ts], [0.0, 1.0]])
    b = np.array([[0.5 * ts * ts], [ts]])
    kf.B = np.kron(np.eye(3), b)
    kf.Q = np.kron(np.eye(3), qa * b @ b.T)
    h = np.eye(2) if use_velocity else np.array([[1.0, 0.0]])
    kf.H = np.kron(np.eye(3), h)
    r = np.diag([rp, rv]) if use_velocity else np.array([[rp]])
    kf.R = np.kron(np.eye(3), r)
    x0 = rng.normal(size=6)
    p0 = np.diag([rp, rv])
    kf.x = x0.copy()
    kf.P = np.kron(np.eye(3), p0)
    es = np.zeros(N_ES)
    for i in range(3):
        es[ES_P + i], es[ES_V + i] = x0[2 * i], x0[2 * i + 1]
        es[ES_P00 + i], es[ES_P01 + i], es[ES_P11 + i] = rp, 0.0, rv
    for k in range(300):
        u = rng.normal(size=3)
        kf.predict(u=u)
        for i in range(3):
            pv_predict(es, i, ts, u[i], qa)
        if k % 5 == 4:  # a pose sample every 5th
            z = kf.x + rng.normal(size=6) * 0.05
            kf.update(z if use_velocity else z[0::2])
            for i in range(3):
                pv_update(es, i, z[2 * i], z[2 * i + 1], rp, rv, use_velocity)
        for i in range(3):
            np.testing.assert_allclose([es[ES_P + i], es[ES_V + i]], kf.x[2 * i : 2 * i + 2],
                                       rtol=1e-10, atol=1e-12)  # fmt: skip
            cov = kf.P[2 * i : 2 * i + 2, 2 * i : 2 * i + 2]
            np.testing.assert_allclose([es[ES_P00 + i], es[ES_P01 + i], es[ES_P11 + i]],
                                       [cov[0, 0], cov[0, 1], cov[1, 1]], rtol=1e-10,
                                       atol=1e-16)  # fmt: skip


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _ekf_arrays(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An EKF's parameters and state with a random nominal state and a random symmetric
    positive-definite covariance; returns (ep, es, P)."""
    from quadafc.model import estimator as est

    ep = np.zeros(est.N_EK)
    ep[est.EK_G] = 9.81
    ep[[est.EK_QA, est.EK_QG, est.EK_QBG, est.EK_QBA]] = rng.uniform(1e-4, 1e-2, 4)
    es = np.zeros(est.N_EKS)
    es[est.EKS_XD : est.EKS_XD + 15] = rng.normal(size=15) * 0.3
    a = rng.normal(size=(15, 15))
    p = a @ a.T / 15 + 0.1 * np.eye(15)
    es[est.EKS_P : est.EKS_P + 225] = p.ravel()
    return ep, es, p


def test_the_ekf_covariance_prediction_is_f_p_ft_plus_q() -> None:
    """The blocks of A (the module docstring of quadafc.model.ekf), assembled here as
    matrices, R from scipy and W from the Z-Y-X kinematics: P <- F P F^T + Q."""
    from quadafc.model import estimator as est
    from quadafc.model.ekf import _cov_predict

    rng = np.random.default_rng(7)
    ts = 0.004
    for _ in range(5):
        ep, es, p = _ekf_arrays(rng)
        f = rng.normal(size=3) + np.array([0.0, 0.0, 9.8])
        g, h = rng.normal(size=3), rng.normal(size=3)
        x = es[est.EKS_XD : est.EKS_XD + 15].copy()
        phi, theta, psi = x[6:9]
        r = Rotation.from_euler("ZYX", [psi, theta, phi]).as_matrix()
        sf, cf, st, ct = np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta)
        w = np.array([[1.0, 0.0, -st], [0.0, cf, sf * ct], [0.0, -sf, cf * ct]])
        omega = w @ (0.5 * (g + h) - x[9:12])
        a = np.zeros((15, 15))
        a[0:3, 3:6] = np.eye(3)
        a[3:6, 6:9] = -r @ _skew(f - x[12:15])
        a[3:6, 12:15] = -r
        a[6:9, 6:9] = -_skew(omega)
        a[6:9, 9:12] = -w
        big_f = np.eye(15) + ts * a
        q = np.zeros((15, 15))
        q[3:6, 3:6] = ep[est.EK_QA] * np.eye(3)
        q[6:9, 6:9] = ep[est.EK_QG] * w @ w.T
        q[9:12, 9:12] = ep[est.EK_QBG] * np.eye(3)
        q[12:15, 12:15] = ep[est.EK_QBA] * np.eye(3)
        want = big_f @ p @ big_f.T + ts * q
        _cov_predict(ep, es, ts, *f, *g, *h)
        got = es[est.EKS_P : est.EKS_P + 225].reshape(15, 15)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-14)
        assert np.array_equal(got, got.T)  # exactly symmetric


def test_an_ekf_scalar_update_is_filterpys_joseph_update() -> None:
    """One scalar update (H on three columns, noise variance R) against filterpy's
    ``KalmanFilter.update`` (the Joseph form) on the error state: the covariance, the NIS
    and the correction folded into the position, velocity and bias states."""
    from filterpy.kalman import KalmanFilter

    from quadafc.model import estimator as est
    from quadafc.model.ekf import _update

    rng = np.random.default_rng(8)
    for j in (0, 3, 6):
        _, es, p = _ekf_arrays(rng)
        hrow = rng.normal(size=3)
        y, rv = float(rng.normal()), 0.05
        kf = KalmanFilter(dim_x=15, dim_z=1)
        kf.x = np.zeros((15, 1))
        kf.P = p.copy()
        kf.H = np.zeros((1, 15))
        kf.H[0, j : j + 3] = hrow
        kf.R = np.array([[rv]])
        kf.update(np.array([[y]]))
        x0 = es[est.EKS_XD : est.EKS_XD + 15].copy()
        nis = _update(es, j, *hrow, y, rv)
        got = es[est.EKS_P : est.EKS_P + 225].reshape(15, 15)
        np.testing.assert_allclose(got, kf.P, rtol=1e-10, atol=1e-13)
        assert np.array_equal(got, got.T)
        assert nis == pytest.approx(y * y / kf.S[0, 0], rel=1e-12)
        dx = es[est.EKS_XD : est.EKS_XD + 15] - x0
        keep = np.r_[0:6, 9:15]  # the attitude error is folded in as Euler angles
        np.testing.assert_allclose(dx[keep], kf.x[keep, 0], rtol=1e-10, atol=1e-14)


def _estimate(r, b: int = 0) -> np.ndarray:
    names = list(r.aux_names[b])
    return r.aux[b][:, [names.index(c) for c in EST_COLUMNS]]


#: Noise-free sensors; the filters told they are nearly so (the defaults floor the assumed
#: noises at NOISE_FLOOR, which weighs a perfect pose less than it could).
CLEAN = SensorConfig.from_dict({"model": "imu"})
TRUSTING = {
    "complementary": {"position_noise": 1e-5, "velocity_noise": 1e-5, "accel_noise": 1e-3},
    "ekf": {"position_noise": 1e-5, "velocity_noise": 1e-5, "attitude_noise": 1e-5,
            "accel_noise": 1e-3, "gyro_noise": 1e-4},
}  # fmt: skip
#: The groups of the state whose largest value is each member's scale: positions,
#: angles, velocities, rates.
GROUPS = np.repeat(np.arange(4), 3)
HOVER = StepReference(x=0.0, y=0.0, z=0.0)


@pytest.mark.parametrize("model", ["complementary", "ekf"])
def test_noise_free_sensors_give_the_true_state_after_the_transient(model: str) -> None:
    """Within 1e-6 of the scale after the first 3 s (the EKF's bias states take longest
    to forget the paper's first command, 53x the weight: measured 1.9e-6 of the position
    scale at 1 s, 6.9e-7 at 3 s)."""
    est = EstimatorConfig(model=model, **TRUSTING[model])
    hover = Scenario(duration=5.0, sensors=CLEAN, estimator=est, reference=HOVER,
                     disturbances=paper_disturbance("sine"))  # fmt: skip
    step = hover.replace(reference=Scenario().reference)  # the paper's step and sine
    r = simulate([hover, step], save_every=5, kernel="scalar")
    n1 = int(3.0 / (5 * hover.dt))
    # a quantity's scale: the largest value of its group (positions, angles, velocities,
    # rates) in the batch
    top = np.abs(r.state).max(axis=(0, 1))
    scale = np.array([top[GROUPS == g].max() for g in GROUPS])
    for b in range(2):
        rel = np.abs(_estimate(r, b)[n1:] - r.state[b, n1:]) / scale
        worst = dict(zip(EST_COLUMNS, rel.max(axis=0).round(10).tolist(), strict=True))
        assert rel.max() < 1e-6, (b, worst)
    # the controller reads the estimate: without it the same run is another run
    none = simulate([step.replace(estimator=EstimatorConfig())], save_every=5, kernel="scalar")
    assert not np.array_equal(none.state[0], r.state[1])
    assert "est_x" not in none.to_dataframe().columns


@pytest.mark.parametrize("model", ["complementary", "ekf"])
def test_a_constant_gyro_bias_is_estimated_within_10_percent_in_10_s(model: str) -> None:
    bias = (0.01, -0.01, 0.01)
    sens = SensorConfig.from_dict({"model": "imu", "gyroscope": {"bias": list(bias)}})
    scn = Scenario(duration=10.0, sensors=sens, estimator=EstimatorConfig(model=model),
                   reference=HOVER)  # fmt: skip
    r = simulate([scn], save_every=100, kernel="scalar")
    names = list(r.aux_names[0])
    got = r.aux[0][-1, [names.index(f"est_bias_{a}") for a in "pqr"]]
    np.testing.assert_allclose(got, bias, rtol=0.10)


#: Motion capture at 100 Hz beside a typical MEMS IMU (the realism study's densities).
MOCAP = {"position_noise": 1e-3, "attitude_noise": 2e-3, "velocity_noise": 1e-2,
         "rate_hz": 100.0}  # fmt: skip
MEMS = {"model": "imu", "accelerometer": {"noise_density": 300e-6 * 9.80665},
        "gyroscope": {"noise_density": np.radians(0.01)}}  # fmt: skip


def _noisy(latency: float = 0.0, est: dict | None = None, n: int = 50, duration: float = 4.0,
           sine: bool = True) -> list[Scenario]:  # fmt: skip
    sens = SensorConfig.from_dict({**MEMS, "pose": {**MOCAP, "latency": latency}})
    e = EstimatorConfig(model="ekf", **(est or {}))
    dist = paper_disturbance("sine") if sine else ()
    return [Scenario(duration=duration, sensors=sens, estimator=e, seed=i, reference=HOVER,
                     disturbances=dist) for i in range(n)]  # fmt: skip


def _column(r, name: str) -> np.ndarray:
    names = list(r.aux_names[0])
    return r.aux[:, :, names.index(name)]


def test_the_ekf_is_consistent_over_50_seeds() -> None:
    """The 50-run average NEES (position, velocity, attitude: 9 degrees of freedom) and
    NIS (the pose update: 9) lie in their two-sided 95 % chi-square intervals, at hover and
    under the paper's sine, after the first second (Bar-Shalom, Li & Kirubarajan,
    Estimation with Applications to Tracking and Navigation, sec. 5.4)."""
    from scipy.stats import chi2

    n = 50
    lo, hi = chi2.ppf([0.025, 0.975], 9 * n) / n
    for sine in (False, True):
        r = simulate(_noisy(n=n, sine=sine), save_every=10, kernel="scalar")
        assert all(o.value == "completed" for o in r.outcomes)
        k1 = 100  # 1 s
        nees = _column(r, "est_nees")[:, k1:].mean(axis=0)  # the N-run average per time
        nis = _column(r, "est_nis")[:, k1:]
        nis = nis[:, _column(r, "est_update")[0, k1:] == 1].mean(axis=0)  # the updates
        assert lo < nees.mean() < hi, (sine, nees.mean(), lo, hi)
        assert lo < nis.mean() < hi, (sine, nis.mean(), lo, hi)
        # and at most times, not only on average
        assert ((nees > lo) & (nees < hi)).mean() > 0.8, (sine, nees.min(), nees.max())


def test_a_compensated_pose_latency_costs_nothing_an_ignored_one_costs_much() -> None:
    """20 ms of motion-capture latency: fused on the delayed horizon, the estimation error
    is that without latency (to within the spread of 10 seeds); fused as if current, the
    position error grows several-fold and the filter is inconsistent (NEES >> 9)."""

    def rms(r) -> np.ndarray:
        err = np.stack([_estimate(r, b) - r.state[b] for b in range(len(r))])[:, 100:]
        return np.sqrt((err**2).mean(axis=1))  # per run and quantity

    none = rms(simulate(_noisy(n=10), save_every=10, kernel="scalar"))
    comp = simulate(_noisy(0.02, n=10), save_every=10, kernel="scalar")
    late = simulate(_noisy(0.02, {"latency": "ignore"}, n=10), save_every=10, kernel="scalar")
    a, b, c = none[:, :9].mean(axis=0), rms(comp)[:, :9].mean(axis=0), rms(late)[:, :9]
    spread = none[:, :9].std(axis=0)
    assert (np.abs(b - a) < 2 * spread + 0.1 * a).all(), (a, b)
    assert c.mean(axis=0)[2] > 3 * a[2], (a, c.mean(axis=0))  # z, where the sine acts
    assert _column(late, "est_nees")[:, 100:].mean() > 5 * 9
    assert _column(comp, "est_nees")[:, 100:].mean() < 1.2 * 9


def test_a_10_ms_covariance_period_costs_no_accuracy() -> None:
    """The EKF's default covariance period (10 ms, ten control samples) against the
    covariance predicted at every sample, 10 seeds under the paper's sine: the position,
    velocity and attitude errors' RMS agree to within 5 % (measured: within 1 %), and the
    filter stays consistent."""

    def rms(r) -> np.ndarray:
        err = np.stack([_estimate(r, b) - r.state[b] for b in range(len(r))])[:, 100:, :9]
        return np.sqrt((err**2).mean(axis=(0, 1)))

    every = simulate(_noisy(n=10, est={"covariance_period": 0.0}), save_every=10, kernel="scalar")
    coarse = simulate(_noisy(n=10), save_every=10, kernel="scalar")
    np.testing.assert_allclose(rms(coarse), rms(every), rtol=0.05)
    assert 0.8 * 9 < _column(coarse, "est_nees")[:, 100:].mean() < 1.2 * 9


def test_lanes_equal_the_scalar_loop_with_every_estimator() -> None:
    """With a barometer, so that its fusion and its column run in lanes too (without one
    the estimators' code is the same but for the barometer's branches)."""
    sens = SensorConfig.from_dict({
        "model": "imu", "accelerometer": {"noise_density": 3e-3, "rate_hz": 500.0},
        "gyroscope": {"noise_density": 2e-4},
        "pose": {"position_noise": 1e-3, "attitude_noise": 1e-3, "velocity_noise": 1e-2,
                 "rate_hz": 100.0, "latency": 0.01},
        "barometer": {"noise": 0.05, "bias_walk": 1e-3, "rate_hz": 50.0}})  # fmt: skip
    cf = EstimatorConfig(model="complementary", accel_weight=0.2)
    ekf = EstimatorConfig(model="ekf")
    for est in (cf, ekf):
        scns = [Scenario(duration=1.0, sensors=sens, estimator=est, seed=i,
                         disturbances=paper_disturbance("sine")) for i in range(11)]  # fmt: skip
        _lanes_equal(scns)


def _lanes_equal(scns: list[Scenario]) -> None:
    a = simulate(scns, save_every=7, kernel="scalar")
    b = simulate(scns, save_every=7, kernel="lanes")
    assert all(o.value == "completed" for o in a.outcomes)
    for key in ("state", "u", "aux"):
        x, y = getattr(a, key), getattr(b, key)
        scale = np.abs(x).max(axis=(0, 1))
        scale = np.maximum(scale, 1e-3 * scale.max())
        np.testing.assert_array_less(np.abs(y - x) / scale, 1e-12, err_msg=key)


def test_metrics_report_the_estimation_error_and_the_consistency() -> None:
    scns = _noisy(n=2, duration=1.0)
    r = simulate(scns, save_every=10, kernel="scalar")
    for b in range(2):
        m = r.metrics(b)["estimation"]
        err = _estimate(r, b) - r.state[b]
        np.testing.assert_allclose(m["rms_error"]["z"], np.sqrt(np.mean(err[:, 2] ** 2)))
        assert m["samples"] == r.n_valid[b]
        nis = _column(r, "est_nis")[b][_column(r, "est_update")[b] == 1]
        assert nis.size > 0 and m["nis_mean"] == pytest.approx(nis.mean())
        assert m["nees_mean"] == pytest.approx(_column(r, "est_nees")[b].mean())
    plain = simulate([scns[0].replace(estimator=EstimatorConfig())], save_every=10)
    assert "estimation" not in plain.metrics(0)


def test_afc_can_read_the_ekfs_acceleration_without_the_accelerometer_bias() -> None:
    """With an accelerometer bias of 0.2 m/s^2 on z, AFC's alpha' from the accelerometer
    is off by the bias; from the EKF (sensors.afc_accel = "estimator") by what is left of
    it once the filter has learnt it. The truth: the model's acceleration at the sample."""
    sens = {**MEMS, "accelerometer": {"bias": [0.0, 0.0, 0.2]}, "pose": MOCAP}
    scns = [Scenario(duration=6.0, reference=HOVER, sensors=SensorConfig.from_dict(
                {**sens, "afc_accel": src}), estimator=EstimatorConfig(model="ekf"))
            for src in ("accelerometer", "estimator")]  # fmt: skip
    r = simulate(scns, save_every=10, kernel="scalar")
    late = r.t >= 4.0
    err = [np.abs(_column(r, "afc_alpha_z")[b, late] - r.accel[b, late, 2]).mean() for b in (0, 1)]
    assert err[0] == pytest.approx(0.2, rel=0.05)
    assert err[1] < 0.1 * err[0], err
    with pytest.raises(ConfigError, match=r"sensors\.afc_accel"):
        Scenario(sensors=SensorConfig.from_dict({"model": "imu", "afc_accel": "estimator"}))


def test_the_estimator_round_trips_and_needs_the_imu(tmp_path) -> None:
    est = EstimatorConfig(model="complementary", kp=2.0, accel_noise=0.01, use_velocity=False)
    scn = Scenario(sensors=CLEAN, estimator=est)
    scn.to_toml(tmp_path / "s.toml")
    assert Scenario.from_toml(tmp_path / "s.toml").replace(name=scn.name) == scn


@pytest.mark.parametrize(
    ("table", "key"),
    [
        ({"estimator": {"model": "complementary"}}, "estimator.model"),  # ideal sensors
        ({"estimator": {"model": "ekf2"}}, "estimator.model"),
        ({"estimator": {"model": "ekf", "kp": 2.0}}, "estimator.kp"),  # a complementary key
        ({"estimator": {"model": "complementary", "latency": "ignore"}}, "estimator.latency"),
        ({"estimator": {"model": "ekf", "latency": "later"}}, "estimator.latency"),
        ({"estimator": {"model": "ekf", "gyro_noise": 0.0}}, "estimator.gyro_noise"),
        ({"estimator": {"model": "ekf", "initial_gyro_bias": -0.1}},
         "estimator.initial_gyro_bias"),
        ({"estimator": {"model": "ekf"}, "sensors": {"model": "imu", "pose": {"latency": 0.2}}},
         "sensors.pose.latency"),
        ({"estimator": {"model": "complementary", "kp": 0.0}}, "estimator.kp"),
        ({"estimator": {"model": "complementary", "ki": -1.0}}, "estimator.ki"),
        ({"estimator": {"model": "complementary", "accel_noise": 0.0}}, "estimator.accel_noise"),
        ({"estimator": {"model": "complementary", "position_noise": -1e-3}},
         "estimator.position_noise"),
        ({"estimator": {"model": "complementary", "pose_weight": 0.0}}, "estimator.pose_weight"),
        ({"estimator": {"kp": 3.0}}, "estimator.kp"),  # a key without an estimator
        ({"estimator": {"model": "complementary", "gain": 3.0}}, "estimator.gain"),
        ({"estimator": {"model": "ekf", "covariance_period": -0.01}},
         "estimator.covariance_period"),
        ({"estimator": {"model": "complementary", "covariance_period": 0.0}},
         "estimator.covariance_period"),
    ],
)  # fmt: skip
def test_bad_estimator_settings_are_refused_naming_the_key(table: dict, key: str) -> None:
    if table != {"estimator": {"model": "complementary"}}:  # that one lacks the IMU
        table = {"sensors": {"model": "imu"}, **table}
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")) as e:
        Scenario.from_dict(table)
    assert "\n" not in str(e.value)


@numba.njit(nogil=True, error_model="numpy", _nrt=False)
def _truth_estimator(ep, es, sp, saux, c, t, ts, s, meas, aux):
    """A user's estimator kernel (the estimator role's signature): the controller reads the
    true state. It writes its own recorded columns, the complementary filter's, with it."""
    for i in range(12):
        meas[M_STATE + i] = s[i]
        aux[i] = s[i]
    for i in range(12, 21):
        aux[i] = 0.0
    es[0] = c  # its state array is the model's (the complementary filter's) to use


def test_a_users_estimator_kernel_plugs_into_the_loop() -> None:
    """Pipeline.replace(estimator=...) with a kernel that returns the truth: PID under the
    noisy IMU then flies exactly as with the paper's ideal sensors (PID reads only the
    measured state), and the kernel's columns are recorded."""
    from quadafc import Simulation
    from quadafc.sim.engine import controller_for
    from quadafc.sim.pipeline import Pipeline
    from quadafc.sim.stages import stages_for

    noisy = SensorConfig.from_dict({**MEMS, "pose": MOCAP})
    scn = Scenario(duration=1.0, sensors=noisy, estimator=EstimatorConfig(model="complementary"),
                   disturbances=paper_disturbance("sine"))  # fmt: skip
    ctrl = controller_for(scn)
    pipe = Pipeline.of(stages_for(scn, ctrl)).replace(estimator=_truth_estimator)
    sim = Simulation([scn], ctrl, kernel="scalar", pipeline=pipe)
    got = sim.advance(None, save_every=10)
    ideal = simulate([scn.replace(sensors=SensorConfig(), estimator=EstimatorConfig())],
                     save_every=10, kernel="scalar")  # fmt: skip
    np.testing.assert_allclose(got["state"][0], ideal.state[0], rtol=1e-12, atol=1e-12)
    names = list(sim.aux_names)
    np.testing.assert_array_equal(got["aux"][0][:, names.index("est_z")], got["state"][0][:, 2])
