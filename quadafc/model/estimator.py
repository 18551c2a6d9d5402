"""The state estimator between the sensors and the controller (the TOML ``[estimator]``
table): what it is, its parameters, and the layout of its arrays.

``model = "none"`` (the default): the controller reads the sensors' measurement as it is
(the paper's ideal sensors, or the IMU model's pose and gyroscope readings).

``model = "complementary"`` (:mod:`quadafc.model.complementary`): a Mahony explicit
complementary filter for the attitude on a unit quaternion (gyroscope propagation; the pose
sensor's attitude and, optionally, the accelerometer's gravity direction as corrections,
proportional gain ``kp`` and integral gain ``ki`` on a gyroscope bias), and for position
and velocity a linear Kalman filter per axis driven by the accelerometer turned into the
world frame and corrected by the pose sensor at its samples.

``model = "ekf"`` (:mod:`quadafc.model.ekf`): an error-state extended Kalman filter of
position, velocity, attitude and both IMU biases, predicting with the IMU and updated by
the pose sensor at its samples, its latency compensated on a delayed time horizon.

Both fuse a barometer's altitude (``[sensors.barometer]``) at its samples when there is
one.

The noises the filters assume (``accel_noise``, ``position_noise``, ...) default to the
configured sensors' figures, floored at :data:`NOISE_FLOOR` (a filter that assumes perfect
sensors divides by zero).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from quadafc.errors import ConfigError, require_choice, require_number
from quadafc.io import from_table
from quadafc.vocabulary import STATE_NAMES

__all__ = ["EstimatorConfig"]

MODELS = ("none", "complementary", "ekf")
LATENCY = ("compensate", "ignore")
#: The kernel of each model in :mod:`quadafc.sim.stages`, and its tag in generated names.
KERNELS = {"none": "no_estimator", "complementary": "complementary_estimator",
           "ekf": "ekf_estimator"}  # fmt: skip
TAGS = {"none": "", "complementary": "cf", "ekf": "ekf"}
#: What a filter assumes when the sensor's own figure is zero (noise-free sensors): per
#: sample, m, m/s, rad; densities, (m/s^2)/sqrt(Hz), (rad/s)/sqrt(Hz), and the bias walks'.
NOISE_FLOOR = {"position_noise": 1e-4, "velocity_noise": 1e-4, "accel_noise": 1e-4,
               "attitude_noise": 1e-4, "gyro_noise": 1e-5, "gyro_bias_walk": 1e-6,
               "accel_bias_walk": 1e-5, "baro_noise": 1e-3}  # fmt: skip
#: The keys of one model only.
_OWN = {"complementary": ("kp", "ki", "pose_weight", "accel_weight"),
        "ekf": ("gyro_noise", "gyro_bias_walk", "accel_bias_walk", "attitude_noise",
                "initial_gyro_bias", "initial_accel_bias", "use_attitude", "latency",
                "covariance_period")}  # fmt: skip
#: The longest pose latency the EKF compensates, in control samples (its ring's length).
LMAX = 100


@dataclass(frozen=True)
class EstimatorConfig:
    """The ``[estimator]`` table (module docstring).

    Parameters
    ----------
    model : {"none", "complementary", "ekf"}
    kp : float, 1/s
        Proportional gain of the attitude correction (> 0).
    ki : float, 1/s^2
        Integral gain: the gyroscope bias estimate (>= 0; 0: no bias estimate).
    pose_weight, accel_weight : float
        Weights of the pose sensor's attitude and of the accelerometer's gravity
        direction in the attitude error (>= 0, not both 0). The accelerometer reads the
        specific force, which is gravity only when the vehicle does not accelerate: its
        correction tilts the estimate in accelerated flight.
    accel_noise : float or None, (m/s^2)/sqrt(Hz)
        The accelerometer noise density the position filter assumes (None: the
        accelerometer's ``noise_density``).
    position_noise, velocity_noise : float or None, m and m/s
        The pose sensor's per-sample standard deviations the filter assumes (None: the
        pose sensor's own).
    baro_noise : float or None, m
        The barometer's per-sample deviation the filter assumes (None: the barometer's
        ``noise``); the barometer (``[sensors.barometer]``) updates z at its samples.
    use_velocity : bool
        Whether the filter uses the pose sensor's velocity (GNSS and motion capture give
        it) or its position alone.
    gyro_noise, gyro_bias_walk, accel_bias_walk : float or None
        The EKF's gyroscope noise density ((rad/s)/sqrt(Hz)) and bias random walks
        ((rad/s^2)/sqrt(Hz), (m/s^3)/sqrt(Hz)); None: the sensors' own.
    attitude_noise : float or None, rad
        The pose attitude's per-sample deviation the EKF assumes (None: the sensor's).
    initial_gyro_bias, initial_accel_bias : float
        The EKF's initial bias deviations, rad/s and m/s^2 (> 0).
    use_attitude : bool
        Whether the EKF fuses the pose sensor's attitude (motion capture; GNSS gives
        none).
    latency : {"compensate", "ignore"}
        The EKF fuses a late pose reading at the time it was taken (a delayed horizon) or
        as if it were current.
    covariance_period : float, s
        The EKF's time between covariance predictions (>= 0), rounded to whole control
        samples, at least one; and always just before an update. The state is predicted at
        every sample; the covariance over the interval in one step, F = I + dt A with the
        latest readings, Q = dt Q_c. 0.01 (the default) is PX4 EKF2's filter period
        (EKF2_PREDICT_US = 10 ms); 0: every control sample.
    """

    model: str = "none"
    kp: float = 1.0
    ki: float = 0.25
    pose_weight: float = 1.0
    accel_weight: float = 0.0
    accel_noise: float | None = None
    position_noise: float | None = None
    velocity_noise: float | None = None
    baro_noise: float | None = None
    use_velocity: bool = True
    gyro_noise: float | None = None
    gyro_bias_walk: float | None = None
    accel_bias_walk: float | None = None
    attitude_noise: float | None = None
    initial_gyro_bias: float = 0.02
    initial_accel_bias: float = 0.2
    use_attitude: bool = True
    latency: str = "compensate"
    covariance_period: float = 0.01

    def __post_init__(self) -> None:
        require_choice("estimator.model", self.model, MODELS)
        object.__setattr__(self, "kp", require_number("estimator.kp", self.kp, positive=True))
        for name in ("ki", "pose_weight", "accel_weight"):
            v = require_number(f"estimator.{name}", getattr(self, name), nonneg=True)
            object.__setattr__(self, name, v)
        if self.pose_weight == 0.0 and self.accel_weight == 0.0:
            raise ConfigError("estimator.pose_weight", 0.0, "a weight > 0 for the pose or "
                              "the accelerometer (accel_weight)")  # fmt: skip
        for name in ("accel_noise", "position_noise", "velocity_noise", "baro_noise",
                     "gyro_noise", "gyro_bias_walk", "accel_bias_walk",
                     "attitude_noise"):  # fmt: skip
            v = getattr(self, name)
            if v is not None:
                v = require_number(f"estimator.{name}", v, positive=True)
                object.__setattr__(self, name, v)
        for name in ("initial_gyro_bias", "initial_accel_bias"):
            v = require_number(f"estimator.{name}", getattr(self, name), positive=True)
            object.__setattr__(self, name, v)
        v = require_number("estimator.covariance_period", self.covariance_period, nonneg=True)
        object.__setattr__(self, "covariance_period", v)
        for name in ("use_velocity", "use_attitude"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"estimator.{name}", getattr(self, name), "true or false")
        require_choice("estimator.latency", self.latency, LATENCY)
        for f in dataclasses.fields(self):
            owner = next((m for m, keys in _OWN.items() if f.name in keys), None)
            if f.name == "model" or getattr(self, f.name) == f.default:
                continue
            if self.model == "none":
                raise ConfigError(f"estimator.{f.name}", getattr(self, f.name),
                                  "its default with model = 'none'")  # fmt: skip
            if owner is not None and owner != self.model:
                raise ConfigError(f"estimator.{f.name}", getattr(self, f.name),
                                  f"its default with model = {self.model!r} (a key of "
                                  f"model = {owner!r})")  # fmt: skip

    @property
    def enabled(self) -> bool:
        return self.model != "none"

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> EstimatorConfig:
        if not isinstance(data, dict):
            raise ConfigError("estimator", data, "a table")
        return from_table(cls, data, "estimator")

    def to_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                if getattr(self, f.name) is not None}  # fmt: skip

    def check(self, sensors: Any, ts: float) -> None:
        """Refuse an estimator without the sensors it reads (the IMU model's), and a pose
        latency longer than the EKF compensates."""
        if self.enabled and sensors.model != "imu":
            raise ConfigError("estimator.model", self.model,
                              "sensors.model = 'imu' (an estimator reads the IMU and the pose "
                              "sensor)")  # fmt: skip
        if sensors.barometer is not None and not self.enabled:
            raise ConfigError("sensors.barometer", sensors.barometer.to_dict(),
                              "an [estimator] model to read it (the controller reads no "
                              "altitude of its own), or no barometer")  # fmt: skip
        if sensors.afc_accel == "estimator" and not self.enabled:
            raise ConfigError("sensors.afc_accel", "estimator",
                              "an [estimator] model, or 'accelerometer'")  # fmt: skip
        if self.model == "ekf" and self.latency == "compensate":
            lag = sensors.latencies(ts)[2]
            if lag > LMAX:
                raise ConfigError(
                    "sensors.pose.latency", sensors.pose.latency,
                    f"at most {LMAX} control samples ({LMAX * ts:g} s) for the EKF to "
                    "compensate (or estimator.latency = 'ignore')",
                )  # fmt: skip

    def noise(self, name: str, sensors: Any) -> float:
        """The noise figure ``name`` the filter assumes: its own, or the sensor's floored
        at :data:`NOISE_FLOOR`."""
        v = getattr(self, name)
        if v is not None:
            return float(v)
        own = {"accel_noise": sensors.accelerometer.noise_density,
               "gyro_noise": sensors.gyroscope.noise_density,
               "accel_bias_walk": sensors.accelerometer.bias_walk,
               "gyro_bias_walk": sensors.gyroscope.bias_walk,
               "position_noise": sensors.pose.position_noise,
               "velocity_noise": sensors.pose.velocity_noise,
               "baro_noise": sensors.barometer.noise if sensors.barometer else 0.0,
               "attitude_noise": sensors.pose.attitude_noise}[name]  # fmt: skip
        return max(float(own), NOISE_FLOOR[name])


# -- layout ------------------------------------------------------------------------------
# Parameters (EP) of the complementary filter
EP_G, EP_KP, EP_KI, EP_WPOSE, EP_WACC = 0, 1, 2, 3, 4
EP_QA = 5  # the accelerometer's per-reading variance, (m/s^2)^2
EP_RP, EP_RV = 6, 7  # the pose sensor's position and velocity variances
EP_USEV = 8  # 1: the velocity is measured
EP_AFC = 9  # 1: AFC's force-channel alpha' is the estimator's acceleration
EP_RB = 10  # the barometer's variance
N_EP = 11
# State (ES) of the complementary filter
ES_E = 0  # the attitude, Euler angles (3)
ES_B = 3  # the gyroscope bias, in the Euler-angle rates it reads (3)
ES_G = 6  # the last gyroscope reading (3)
ES_P = 9  # position (3)
ES_V = 12  # velocity (3)
ES_P00, ES_P01, ES_P11 = 15, 18, 21  # each axis's covariance of (position, velocity)
N_ES = 24
# Parameters (EP) of the EKF: variances per sample, or densities squared
EK_G = 0
EK_QA, EK_QG, EK_QBG, EK_QBA = 1, 2, 3, 4  # N_a^2, N_g^2, K_g^2, K_a^2
EK_RP, EK_RV, EK_RA = 5, 6, 7  # the pose's position, velocity, attitude variances
EK_USEV, EK_USEA = 8, 9
EK_LAG = 10  # the pose latency compensated, control samples
EK_P0BG, EK_P0BA = 11, 12  # the initial bias variances
EK_AFC = 13  # 1: AFC's force-channel alpha' is the estimator's acceleration
EK_RB = 14  # the barometer's variance
EK_CPN = 15  # control samples between covariance predictions
N_EK = 16
# State (ES) of the EKF
EKS_XD = 0  # the horizon's nominal state: p, v, e, b_g, b_a (15)
EKS_XO = 15  # the output's p, v, e (9)
EKS_NEES, EKS_NIS = 24, 25  # the last NEES, the last pose update's NIS
EKS_UPD = 26  # 1 at a sample with a pose update
EKS_PEND = 27  # samples the covariance has not been predicted over yet
EKS_P = 28  # the error state's covariance, 15 x 15 row-major
EKS_T = EKS_P + 225  # scratch: F P
EKS_COL = EKS_T + 225  # scratch: P H^T (15), K (15)
EKS_CH = EKS_COL + 30  # scratch: the NEES's Cholesky factor (81) and vector (9)
EKS_RING = EKS_CH + 90  # per sample, EKS_RW: f (3), g (3), the true p, v, e (9), baro (2)
EKS_RW = 17  # a ring entry; the barometer's reading and 1 if it is a new one
N_RING = LMAX + 2
N_EKS = EKS_RING + EKS_RW * N_RING

_EST = tuple(f"est_{n}" for n in STATE_NAMES)
_VAR = ("est_var_x", "est_var_y", "est_var_z", "est_var_x_dot", "est_var_y_dot",
        "est_var_z_dot")  # fmt: skip
_AUX = {
    "none": (),
    "complementary": (*_EST, "est_bias_p", "est_bias_q", "est_bias_r", *_VAR),
    "ekf": (*_EST, "est_bias_p", "est_bias_q", "est_bias_r", "est_bias_ax", "est_bias_ay",
            "est_bias_az", *_VAR, "est_var_phi", "est_var_theta", "est_var_psi", "est_nees",
            "est_nis", "est_update"),
}  # fmt: skip


def aux_names(model: str, barometer: bool = False) -> tuple[str, ...]:
    """The columns the estimator records; with a ``barometer``, last, ``baro_meas_z``, the
    barometer's reading (only an estimator reads one)."""
    return _AUX[model] + (("baro_meas_z",) if barometer and model != "none" else ())


def widths(model: str) -> tuple[int, int]:
    """The widths of the estimator's parameter and state arrays."""
    return {"none": (0, 0), "complementary": (N_EP, N_ES), "ekf": (N_EK, N_EKS)}[model]


def pack(cfg: EstimatorConfig, sensors: Any, gravity: float, ts: float) -> np.ndarray:
    """The parameter slots (EP) of one scenario; ``ts`` the control sample time."""
    if cfg.model == "ekf":
        return _pack_ekf(cfg, sensors, gravity, ts)
    na, pos, vel = (cfg.noise(n, sensors) for n in ("accel_noise", "position_noise",
                                                    "velocity_noise"))  # fmt: skip
    rate = sensors.accelerometer.rate_hz or 1.0 / ts
    out = np.zeros(N_EP)
    out[EP_G] = gravity
    out[EP_KP] = cfg.kp
    out[EP_KI] = cfg.ki
    out[EP_WPOSE] = cfg.pose_weight
    out[EP_WACC] = cfg.accel_weight
    out[EP_QA] = na * na * rate
    out[EP_RP] = pos * pos
    out[EP_RV] = vel * vel
    out[EP_USEV] = 1.0 if cfg.use_velocity else 0.0
    out[EP_AFC] = 1.0 if sensors.afc_accel == "estimator" else 0.0
    out[EP_RB] = cfg.noise("baro_noise", sensors) ** 2
    return out


def _pack_ekf(cfg: EstimatorConfig, sensors: Any, gravity: float, ts: float) -> np.ndarray:
    out = np.zeros(N_EK)
    out[EK_G] = gravity
    for slot, name in ((EK_QA, "accel_noise"), (EK_QG, "gyro_noise"),
                       (EK_QBG, "gyro_bias_walk"), (EK_QBA, "accel_bias_walk"),
                       (EK_RP, "position_noise"), (EK_RV, "velocity_noise"),
                       (EK_RA, "attitude_noise")):  # fmt: skip
        out[slot] = cfg.noise(name, sensors) ** 2
    out[EK_USEV] = 1.0 if cfg.use_velocity else 0.0
    out[EK_USEA] = 1.0 if cfg.use_attitude else 0.0
    out[EK_LAG] = sensors.latencies(ts)[2] if cfg.latency == "compensate" else 0
    out[EK_P0BG] = cfg.initial_gyro_bias**2
    out[EK_P0BA] = cfg.initial_accel_bias**2
    out[EK_AFC] = 1.0 if sensors.afc_accel == "estimator" else 0.0
    out[EK_RB] = cfg.noise("baro_noise", sensors) ** 2
    out[EK_CPN] = max(1, round(cfg.covariance_period / ts))
    return out
