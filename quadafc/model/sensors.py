"""Sensors: an IMU (accelerometer and gyroscope) and a pose sensor, with noise, bias, bias
random walk, a low-pass filter and latency; and AFC's measured alpha' and T' from them.

The paper measures perfectly (``model = "ideal"``, the default): the controller reads the
true state, and AFC's alpha' is the model's own acceleration at the sample, the
disturbance included, so AFC is a perfect disturbance observer by construction.

``model = "imu"`` measures at control samples; each sensor reads at its own ``rate_hz``
(the control rate divided by a whole number n; by default the control rate) and holds its
reading over the n - 1 samples in between:

- Accelerometer: specific force in the body frame, R^T (a - g) with g = (0, 0, -g) in the
  paper's z-up world frame (a vehicle at rest reads +g on its z axis). Gyroscope: the body
  rates; the paper's model writes its rotational equations (18)-(20) in the Euler-angle rates,
  which stand for the body rates there, so the gyroscope measures those.
- Each axis reads truth + constant bias + bias random walk + white noise. The white-noise
  density N ((m/s^2)/sqrt(Hz) or (rad/s)/sqrt(Hz), the datasheet figure) gives the
  per-sample standard deviation N sqrt(f_s) at the sensor's rate f_s; the bias walk
  density K gives a per-sample increment of standard deviation K sqrt(1 / f_s) (the convention
  of the Allan-variance literature and of Kalibr's IMU noise model).
- Then an optional Butterworth low-pass filter of order 1 or 2 (``scipy.signal.butter``,
  bilinear transform prewarped to the cut-off, so the gain at the cut-off is -3 dB), started
  in its steady state at the first reading, then a latency of an integer number of control
  samples (the reading at t is the one taken at t - latency).
- Pose sensor (motion capture or GNSS-like): position, velocity and attitude with white
  noise given as per-sample standard deviations, and a latency. The controller's measured
  state is the pose sensor's position, velocity and attitude and the gyroscope's rates.
- Barometer (``[sensors.barometer]``, optional; for an estimator): the altitude z with a
  constant bias, a bias random walk and white noise, at its own rate, no latency (a
  barometer's few milliseconds are small next to its decimetres of noise), into
  ``meas[M_BARO]`` (NaN without a barometer). Nothing but an estimator reads it.
- AFC's alpha': on the force channels the accelerometer turned back into the world-frame
  kinematic acceleration with the measured attitude, R(att) f - g; on the moment channels
  the backward difference of the last two gyro samples over its sample time. T' (with
  the rotors actuator model; with ideal actuators all three are the input applied): ``afc_thrust =
  "mixer"`` (default) the U1..U4 of the commanded rotor speeds after the mixer clipped them
  to the limits (what the flight controller knows it asked for); ``"command"`` the
  controller's own command before clipping; ``"rotors"`` U from the actual speeds, as an
  ESC's speed telemetry would give (the motor lag included). With ``"command"``, a
  saturated rotor makes T' claim a force the rotors never produce: AFC reads the shortfall
  as a disturbance, asks for more, and winds up (measured: PID-AFC with 30 ms motors,
  thrust-to-weight 2 and a noisy IMU diverges at t = 1.6 s with "command" and completes
  with "mixer" or "rotors").
- Synchronisation (``afc_sync = True``, the default): the U1 behind T' goes through the
  accelerometer's filter and latency and U2..U4 through the gyroscope's, so T' and alpha'
  describe the same instant (the practice of incremental nonlinear dynamic inversion).
  Then the optional AFC filter (``afc_filter_order``, ``afc_cutoff_hz``) acts on both
  alpha' (6) and T' (4) alike. With ``afc_sync = False`` T' is the undelayed, unfiltered
  input while alpha' lags it: the estimate then mixes the response to an old command with
  the newest command.

Noise is drawn inside the compiled loop from the scenario's seed (:mod:`quadafc._random`),
in Box-Muller pairs: streams 0-11 (:func:`imu_measure`), counter the control sample index.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from quadafc._jit import kernel, same_in_every_lane
from quadafc._random import normal_pair
from quadafc.errors import ConfigError, require_choice, require_int, require_number
from quadafc.io import from_table
from quadafc.model.actuators import AS_UCMD, AS_UMIX
from quadafc.model.attitude import euler_matrix
from quadafc.records import M_ACC, M_BARO, M_STATE, M_T, M_TS, M_UPREV

__all__ = ["Barometer", "ImuAxis", "PoseSensor", "SensorConfig"]

MODELS = ("ideal", "imu")
AFC_THRUST = ("mixer", "command", "rotors")
AFC_ACCEL = ("accelerometer", "estimator")

#: Recorded columns of the imu model, in this order.
AUX_NAMES = (
    "acc_meas_x", "acc_meas_y", "acc_meas_z", "gyro_meas_p", "gyro_meas_q", "gyro_meas_r",
    "afc_alpha_x", "afc_alpha_y", "afc_alpha_z", "afc_alpha_phi", "afc_alpha_theta",
    "afc_alpha_psi", "afc_u1", "afc_u2", "afc_u3", "afc_u4",
)  # fmt: skip


def _vector(fld: str, value: Any) -> tuple[float, float, float]:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        value = (value,) * 3
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise ConfigError(fld, value, "a number or 3 numbers (x, y, z)")
    return tuple(require_number(f"{fld}[{i}]", v) for i, v in enumerate(value))  # type: ignore[return-value]


def _filter_fields(prefix: str, order: Any, cutoff: Any) -> tuple[int, float | None]:
    order = require_int(f"{prefix}filter_order", order, minimum=0)
    if order > 2:
        raise ConfigError(f"{prefix}filter_order", order, "0 (none), 1 or 2")
    if order == 0:
        if cutoff is not None:
            raise ConfigError(f"{prefix}cutoff_hz", cutoff, "no value with filter_order = 0")
        return 0, None
    if cutoff is None:
        raise ConfigError(f"{prefix}cutoff_hz", cutoff, "a cut-off in Hz (> 0) for the filter")
    return order, require_number(f"{prefix}cutoff_hz", cutoff, positive=True)


@dataclass(frozen=True)
class ImuAxis:
    """One IMU sensor (three axes alike): the ``[sensors.accelerometer]`` or
    ``[sensors.gyroscope]`` table.

    Parameters
    ----------
    noise_density : float
        White-noise density, (m/s^2)/sqrt(Hz) or (rad/s)/sqrt(Hz), >= 0.
    bias : float or 3 floats
        Constant bias per axis, m/s^2 or rad/s.
    bias_walk : float
        Bias random-walk density, (m/s^3)/sqrt(Hz) or (rad/s^2)/sqrt(Hz), >= 0.
    latency : float, s
        A whole number of control samples, >= 0.
    filter_order : {0, 1, 2}
        Butterworth low-pass order (0: none).
    cutoff_hz : float or None
        The filter's -3 dB frequency, below the Nyquist frequency of the sensor's rate.
    rate_hz : float or None, Hz
        The sensor's output rate: the control rate divided by a whole number (None: the
        control rate). Between samples the last reading is held.
    """

    noise_density: float = 0.0
    bias: Any = (0.0, 0.0, 0.0)
    bias_walk: float = 0.0
    latency: float = 0.0
    filter_order: int = 0
    cutoff_hz: float | None = None
    rate_hz: float | None = None
    _prefix: str = field(default="sensors.imu.", repr=False, compare=False)

    def __post_init__(self) -> None:
        p = self._prefix
        for name in ("noise_density", "bias_walk", "latency"):
            v = require_number(p + name, getattr(self, name), nonneg=True)
            object.__setattr__(self, name, v)
        if self.rate_hz is not None:
            rate = require_number(p + "rate_hz", self.rate_hz, positive=True)
            object.__setattr__(self, "rate_hz", rate)
        object.__setattr__(self, "bias", _vector(p + "bias", self.bias))
        order, fc = _filter_fields(p, self.filter_order, self.cutoff_hz)
        object.__setattr__(self, "filter_order", order)
        object.__setattr__(self, "cutoff_hz", fc)

    @property
    def ideal(self) -> bool:
        return self == ImuAxis(_prefix=self._prefix)

    def to_dict(self) -> dict[str, Any]:
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
               if not f.name.startswith("_") and getattr(self, f.name) is not None}  # fmt: skip
        out["bias"] = list(self.bias)
        return out


@dataclass(frozen=True)
class PoseSensor:
    """Position, velocity and attitude measurement (``[sensors.pose]``): white noise as
    per-sample standard deviations (m, m/s, rad; >= 0), a latency (s, a whole number of
    control samples) and an output rate ``rate_hz`` (Hz, the control rate divided by a
    whole number; None: the control rate), the last sample held in between (motion
    capture at 100-250 Hz, GNSS at 5-10 Hz)."""

    position_noise: float = 0.0
    velocity_noise: float = 0.0
    attitude_noise: float = 0.0
    latency: float = 0.0
    rate_hz: float | None = None

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            if f.name == "rate_hz":
                if self.rate_hz is not None:
                    v = require_number("sensors.pose.rate_hz", self.rate_hz, positive=True)
                    object.__setattr__(self, "rate_hz", v)
                continue
            v = require_number(f"sensors.pose.{f.name}", getattr(self, f.name), nonneg=True)
            object.__setattr__(self, f.name, v)

    def to_dict(self) -> dict[str, Any]:
        return {k: v for k, v in dataclasses.asdict(self).items() if v is not None}


@dataclass(frozen=True)
class Barometer:
    """A barometric altimeter (``[sensors.barometer]``): the altitude z (m) with white noise
    ``noise`` (m, the per-sample standard deviation, >= 0), a constant ``bias`` (m), a bias
    random walk of density ``bias_walk`` ((m/s)/sqrt(Hz), the per-sample increment's
    deviation K sqrt(1 / f_s), >= 0; the drift of the air pressure and the sensor's
    temperature) and an output rate ``rate_hz`` (Hz, the control rate divided by a whole
    number; None: the control rate), the last reading held in between. No latency."""

    noise: float = 0.0
    bias: float = 0.0
    bias_walk: float = 0.0
    rate_hz: float | None = None

    def __post_init__(self) -> None:
        for name in ("noise", "bias_walk"):
            v = require_number(f"sensors.barometer.{name}", getattr(self, name), nonneg=True)
            object.__setattr__(self, name, v)
        object.__setattr__(self, "bias", require_number("sensors.barometer.bias", self.bias))
        if self.rate_hz is not None:
            v = require_number("sensors.barometer.rate_hz", self.rate_hz, positive=True)
            object.__setattr__(self, "rate_hz", v)

    def to_dict(self) -> dict[str, Any]:
        return {k: v for k, v in dataclasses.asdict(self).items() if v is not None}


@dataclass(frozen=True)
class SensorConfig:
    """What the controller measures (the TOML ``[sensors]`` table); see the module
    docstring for the model.

    Parameters
    ----------
    model : {"ideal", "imu"}
        ``"ideal"``: the paper (the other keys must keep their defaults).
    accelerometer, gyroscope : ImuAxis
    pose : PoseSensor
    barometer : Barometer or None
        An altimeter for the estimator (None, the default: none).
    afc_thrust : {"mixer", "command", "rotors"}
        Where AFC's T' comes from (module docstring).
    afc_sync : bool
        Delay and filter T' like the IMU readings behind alpha'.
    afc_accel : {"accelerometer", "estimator"}
        Where alpha' on the force channels comes from: the accelerometer in the world
        frame (this module), or the estimator's acceleration, R_hat (f - b_a) - g e_z
        with its attitude and accelerometer-bias estimates (needs ``[estimator]``).
    afc_filter_order : {0, 1, 2}
    afc_cutoff_hz : float or None
        The low-pass filter AFC applies to both alpha' and T'.
    """

    model: str = "ideal"
    accelerometer: ImuAxis = field(
        default_factory=lambda: ImuAxis(_prefix="sensors.accelerometer.")
    )
    gyroscope: ImuAxis = field(default_factory=lambda: ImuAxis(_prefix="sensors.gyroscope."))
    pose: PoseSensor = field(default_factory=PoseSensor)
    barometer: Barometer | None = None
    afc_thrust: str = "mixer"
    afc_sync: bool = True
    afc_accel: str = "accelerometer"
    afc_filter_order: int = 0
    afc_cutoff_hz: float | None = None

    def __post_init__(self) -> None:
        require_choice("sensors.model", self.model, MODELS)
        require_choice("sensors.afc_thrust", self.afc_thrust, AFC_THRUST)
        require_choice("sensors.afc_accel", self.afc_accel, AFC_ACCEL)
        if not isinstance(self.afc_sync, bool):
            raise ConfigError("sensors.afc_sync", self.afc_sync, "true or false")
        for name, cls in (("accelerometer", ImuAxis), ("gyroscope", ImuAxis),
                          ("pose", PoseSensor)):  # fmt: skip
            if not isinstance(getattr(self, name), cls):
                raise ConfigError(f"sensors.{name}", getattr(self, name), f"a {cls.__name__}")
        if self.barometer is not None and not isinstance(self.barometer, Barometer):
            raise ConfigError("sensors.barometer", self.barometer, "a Barometer")
        order, fc = _filter_fields("sensors.afc_", self.afc_filter_order, self.afc_cutoff_hz)
        object.__setattr__(self, "afc_filter_order", order)
        object.__setattr__(self, "afc_cutoff_hz", fc)
        if self.model == "ideal":
            for f in dataclasses.fields(self):
                default = f.default_factory() if f.default is dataclasses.MISSING else f.default  # type: ignore[misc]
                if f.name != "model" and getattr(self, f.name) != default:
                    raise ConfigError(
                        f"sensors.{f.name}", _short(getattr(self, f.name)),
                        "its default with model = 'ideal' (set sensors.model = 'imu' to use it)",
                    )  # fmt: skip

    @property
    def enabled(self) -> bool:
        return self.model != "ideal"

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SensorConfig:
        if not isinstance(data, dict):
            raise ConfigError("sensors", data, "a table")
        data = dict(data)
        kw: dict[str, Any] = {}
        for name in ("accelerometer", "gyroscope"):
            if name in data:
                key = f"sensors.{name}"
                kw[name] = from_table(ImuAxis, data.pop(name), key, _prefix=key + ".")
        if "pose" in data:
            kw["pose"] = from_table(PoseSensor, data.pop("pose"), "sensors.pose")
        if "barometer" in data:
            kw["barometer"] = from_table(Barometer, data.pop("barometer"), "sensors.barometer")
        return from_table(cls, data, "sensors", **kw)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"model": self.model}
        out["accelerometer"] = self.accelerometer.to_dict()
        out["gyroscope"] = self.gyroscope.to_dict()
        out["pose"] = self.pose.to_dict()
        if self.barometer is not None:
            out["barometer"] = self.barometer.to_dict()
        out["afc_thrust"] = self.afc_thrust
        out["afc_sync"] = self.afc_sync
        out["afc_accel"] = self.afc_accel
        out["afc_filter_order"] = self.afc_filter_order
        if self.afc_cutoff_hz is not None:
            out["afc_cutoff_hz"] = self.afc_cutoff_hz
        return out

    def check(self, ts: float) -> None:
        """Refuse latencies that are not whole control samples, rates that are not the
        control rate ``1 / ts`` divided by a whole number, and cut-offs at or above the
        Nyquist frequency of their sensor's rate."""
        na, ng, _ = self.every(ts)
        self.baro_every(ts)
        for key, lat in (("accelerometer.latency", self.accelerometer.latency),
                         ("gyroscope.latency", self.gyroscope.latency),
                         ("pose.latency", self.pose.latency)):  # fmt: skip
            n = lat / ts
            if abs(n - round(n)) > 1e-6 * max(1.0, n):
                raise ConfigError(f"sensors.{key}", lat,
                                  f"a whole number of control samples ({ts:g} s each)")  # fmt: skip
            if round(n) > MAX_LATENCY:
                raise ConfigError(f"sensors.{key}", lat, f"at most {MAX_LATENCY} control samples")
        for key, fc, nyq in (("accelerometer.cutoff_hz", self.accelerometer.cutoff_hz,
                              0.5 / (na * ts)),
                             ("gyroscope.cutoff_hz", self.gyroscope.cutoff_hz, 0.5 / (ng * ts)),
                             ("afc_cutoff_hz", self.afc_cutoff_hz, 0.5 / ts)):  # fmt: skip
            if fc is not None and fc >= nyq:
                raise ConfigError(f"sensors.{key}", fc,
                                  f"a cut-off below the Nyquist frequency {nyq:g} Hz")  # fmt: skip

    def every(self, ts: float) -> tuple[int, int, int]:
        """Control samples per reading of the accelerometer, gyroscope and pose sensor (1:
        every sample), refusing a rate that is not the control rate ``1 / ts`` divided by a
        whole number."""
        parts = (("accelerometer", self.accelerometer), ("gyroscope", self.gyroscope),
                 ("pose", self.pose))  # fmt: skip
        return tuple(samples_per_reading(f"sensors.{key}.rate_hz", part.rate_hz, ts)
                     for key, part in parts)  # type: ignore[return-value]  # fmt: skip

    def baro_every(self, ts: float) -> int:
        """Control samples per barometer reading (0: no barometer)."""
        if self.barometer is None:
            return 0
        return samples_per_reading("sensors.barometer.rate_hz", self.barometer.rate_hz, ts)

    def latencies(self, ts: float) -> tuple[int, int, int]:
        """Latency in control samples of the accelerometer, gyroscope and pose sensor."""
        return tuple(round(x.latency / ts) for x in (self.accelerometer, self.gyroscope, self.pose))  # type: ignore[return-value]


def samples_per_reading(key: str, rate: float | None, ts: float) -> int:
    """Control samples per reading of a sensor at ``rate`` Hz (None: every sample); a rate
    must be the control rate ``1 / ts`` divided by a whole number (the sensors are read at
    control samples, and the control rate divides the plant rate)."""
    if rate is None:
        return 1
    fc = 1.0 / ts
    if rate > fc * (1.0 + 1e-9):
        raise ConfigError(key, rate, f"at most the control rate {fc:g} Hz (sensors are read "
                                     "at control samples)")  # fmt: skip
    n = fc / rate
    if abs(n - round(n)) > 1e-6 * n:
        raise ConfigError(key, rate, f"the control rate {fc:g} Hz divided by a whole number "
                                     f"({fc:g}, {fc / 2:g}, {fc / 3:g}, ... Hz)")  # fmt: skip
    return round(n)


def _short(v: Any) -> Any:
    return v.to_dict() if hasattr(v, "to_dict") else dataclasses.asdict(v) if (
        dataclasses.is_dataclass(v)) else v  # fmt: skip


#: Longest latency, in control samples (the delay lines' length).
MAX_LATENCY = 1000


def butter(order: int, cutoff_hz: float | None, ts: float) -> np.ndarray:
    """Biquad coefficients (b0, b1, b2, a1, a2) of the Butterworth low-pass of ``order``
    (0: pass-through) at sample time ``ts``, from ``scipy.signal.butter``."""
    if order == 0 or cutoff_hz is None:
        return np.array([1.0, 0.0, 0.0, 0.0, 0.0])
    from scipy.signal import butter as _butter

    b, a = _butter(order, cutoff_hz, btype="low", fs=1.0 / ts)
    b = np.pad(b / a[0], (0, 3 - b.size))
    a = np.pad(a / a[0], (0, 3 - a.size))
    return np.array([b[0], b[1], b[2], a[1], a[2]])


# -- layout ------------------------------------------------------------------------------
# Parameter slots (SP): key halves, gravity, thrust source, sync flag; per IMU sensor
# (accelerometer, gyroscope) a block; pose; the AFC filter; the delay-line offsets.
SP_KEY, SP_G, SP_THR, SP_SYNC = 0, 2, 3, 4
SP_ACC, SP_GYR = 5, 18  # blocks of _B slots
_B_SIG, _B_WALK, _B_F, _B_BIAS, _B_LAT, _B_N = 0, 1, 2, 7, 10, 11
_B = 13  # sigma, walk step, filter (5), bias (3), latency, control samples per reading, spare
SP_POSE = 31  # position, velocity, attitude sigma, latency
SP_AF = 35  # the AFC filter (5)
SP_DL = 40  # offsets in SS of the delay-line groups (accelerometer + U1, gyro + U2-U4, pose)
SP_DW = 43  # their strides: the batch's largest latency + 1 per group
SP_POSE_N = 46  # the pose sensor's control samples per reading
SP_BARO = 47  # the barometer: sigma, walk step, bias, control samples per reading (0: none)
N_SP = 51
# State slots (SS)
SS_WALK = 0  # bias walks: accelerometer (3), gyro (3)
SS_FI = 6  # filter states (2 each): acc 3, gyro 3, U 4, AFC alpha 6, AFC T' 4 = 20 filters
SS_GPREV = 46  # the gyro sample before the last one delivered (3)
SS_HOLD = 49  # the last readings, held between samples: acc 3, gyro 3, U 4, pose 9
SS_AHOLD = 68  # AFC's moment-channel alpha' of the last gyro sample delivered (3)
SS_BWALK, SS_BHOLD = 71, 72  # the barometer's bias walk and its last reading
SS_DL = 73  # delay lines from here


def layout(latencies: tuple[int, int, int]) -> tuple[list[int], int]:
    """Offsets of the three delay-line groups and the state width for (accelerometer, gyro,
    pose) latencies in samples: accelerometer lines 3 (+1 for U1), gyro 3 (+3 for U2-U4),
    pose 9 lines, each latency + 1 long."""
    la, lg, lp = latencies
    o_acc = SS_DL
    o_gyr = o_acc + 4 * (la + 1)
    o_pose = o_gyr + 6 * (lg + 1)
    return [o_acc, o_gyr, o_pose], o_pose + 9 * (lp + 1)


def pack(cfg: SensorConfig, vehicle_g: float, ts: float, key: tuple[float, float],
         rotors: bool, widths: tuple[int, int, int]) -> np.ndarray:  # fmt: skip
    """Parameter slots (SP) of one scenario; ``widths`` are the batch's largest latencies
    (the delay lines of every lane have their length, each lane reading its own latency)."""
    out = np.zeros(N_SP)
    out[SP_KEY : SP_KEY + 2] = key
    out[SP_G] = vehicle_g
    # 0: the input applied (ideal actuators; the actual speeds' U with rotors), 1: the
    # mixer's U of the clipped commanded speeds, 2: the controller's raw command
    out[SP_THR] = {"rotors": 0.0, "mixer": 1.0, "command": 2.0}[cfg.afc_thrust] if rotors else 0.0
    out[SP_SYNC] = 1.0 if cfg.afc_sync else 0.0
    lat = cfg.latencies(ts)
    every = cfg.every(ts)
    for o, ax, n, m in ((SP_ACC, cfg.accelerometer, lat[0], every[0]),
                        (SP_GYR, cfg.gyroscope, lat[1], every[1])):  # fmt: skip
        t_s = m * ts  # the sensor's own sample time
        out[o + _B_SIG] = ax.noise_density * math.sqrt(1.0 / t_s)
        out[o + _B_WALK] = ax.bias_walk * math.sqrt(t_s)
        out[o + _B_F : o + _B_F + 5] = butter(ax.filter_order, ax.cutoff_hz, t_s)
        out[o + _B_BIAS : o + _B_BIAS + 3] = ax.bias
        out[o + _B_LAT] = n
        out[o + _B_N] = m
    p = cfg.pose
    out[SP_POSE : SP_POSE + 4] = (p.position_noise, p.velocity_noise, p.attitude_noise, lat[2])
    out[SP_POSE_N] = every[2]
    out[SP_AF : SP_AF + 5] = butter(cfg.afc_filter_order, cfg.afc_cutoff_hz, ts)
    baro = cfg.barometer
    if baro is not None:
        n_b = cfg.baro_every(ts)
        out[SP_BARO : SP_BARO + 4] = (baro.noise, baro.bias_walk * math.sqrt(n_b * ts),
                                      baro.bias, n_b)  # fmt: skip
    offsets, _ = layout(widths)
    out[SP_DL : SP_DL + 3] = offsets
    out[SP_DW : SP_DW + 3] = [w + 1 for w in widths]
    return out


def state_width(widths: tuple[int, int, int]) -> int:
    return layout(widths)[1]


# -- kernels -----------------------------------------------------------------------------
@kernel
def _biquad(f, o, ss, j, x, first):
    """Direct form II transposed biquad ``f[o:o+5]`` on filter ``j``'s state; at the first
    sample the state starts in the steady state of input ``x`` (unit DC gain)."""
    b0 = f[o]
    if first:
        ss[SS_FI + 2 * j] = x * (1.0 - b0)
        ss[SS_FI + 2 * j + 1] = x * (f[o + 2] - f[o + 4])
    y = b0 * x + ss[SS_FI + 2 * j]
    ss[SS_FI + 2 * j] = f[o + 1] * x - f[o + 3] * y + ss[SS_FI + 2 * j + 1]
    ss[SS_FI + 2 * j + 1] = f[o + 2] * x - f[o + 4] * y
    return y


@kernel
def _ring(sp, g, n, c):
    """Write and read positions at sample ``c`` in delay-line group ``g`` for a latency of
    ``n`` samples: one integer division per group and sample. Before ``n`` samples have
    passed the read position is the first sample's (position 0, not overwritten before
    sample ``stride > n``): the line reads as if it had started full of its first value (a
    sensor that was reading before t = 0)."""
    stride = int(same_in_every_lane(sp[SP_DW + g]))
    w = c % stride
    r = w - n
    r = r + stride if r < 0 else r
    return w, 0 if c < n else r


@kernel
def _delay(ss, sp, g, line, w, r, x):
    """Write ``x`` at position ``w`` of delay line ``line`` of group ``g`` (from its offset;
    lines ``stride`` long, the batch's layout) and return the value at ``r`` (:func:`_ring`)."""
    stride = int(same_in_every_lane(sp[SP_DW + g]))
    base = int(same_in_every_lane(sp[SP_DL + g])) + line * stride
    ss[base + w] = x
    return ss[base + r]


@kernel
def _rotation(phi, theta, psi, r):
    """Body-to-world rotation of the paper's Z-Y-X Euler angles
    (:func:`quadafc.model.attitude.euler_matrix`), row-major into ``r``."""
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = euler_matrix(phi, theta, psi)
    r[0] = r0
    r[1] = r1
    r[2] = r2
    r[3] = r3
    r[4] = r4
    r[5] = r5
    r[6] = r6
    r[7] = r7
    r[8] = r8


@kernel
def _draw(k_hi, k_lo, stream, c, z, o, n):
    """``n`` (even) standard normals of sample ``c`` into ``z[o:o+n]``, pairs from streams
    ``stream``, ``stream + 1``, ..."""
    for i in range(n // 2):
        a, b = normal_pair(k_hi, k_lo, stream + i, c)
        z[o + 2 * i] = a
        z[o + 2 * i + 1] = b


@kernel
def _imu_axis(sp, ss, blk, j, truth, z, first):
    """One IMU axis (``j`` 0-2 accelerometer, 3-5 gyro) before its latency: truth + bias +
    walk + noise (its draws ``z[j]``, ``z[6 + j]``, used only where configured) through the
    sensor's filter (filter ``j``)."""
    walk = ss[SS_WALK + j]
    x = truth + sp[blk + _B_BIAS + j % 3] + walk
    sig = sp[blk + _B_SIG]
    if sig != 0.0:
        x += sig * z[j]
    step = sp[blk + _B_WALK]
    if step != 0.0:
        ss[SS_WALK + j] = walk + step * z[6 + j]
    return _biquad(sp, blk + _B_F, ss, j, x, first)


@kernel
def imu_measure(sp, ss, as_, c, t, ts, s, u, f, meas, aux, r, z):
    """The imu model's measurement at control sample ``c`` (time ``t``) into ``meas``:
    ``s`` the true state, ``f`` its derivative (12) with the previous input ``u`` applied,
    ``as_`` the rotor state (the last command, when T' comes from it), ``r`` (9) and ``z``
    (24) scratch. Also writes the recorded columns (:data:`AUX_NAMES`) into ``aux`` (the
    model's own block of them).

    Four phases, each a kernel of its own so that the lane kernel runs each in a loop of
    its own (the delay lines' per-lane read positions keep theirs from vectorising, and
    hold back nothing else): :func:`imu_noise`, :func:`imu_readings`, :func:`imu_delays`,
    :func:`imu_afc_inputs`."""
    imu_noise(sp, c, z)
    imu_readings(sp, ss, as_, c, t, ts, s, u, f, meas, aux, r, z)
    imu_delays(sp, ss, c, meas, aux)
    imu_afc_inputs(sp, ss, c, ts, meas, aux, r)


@kernel
def imu_noise(sp, c, z):
    """The standard normals of control sample ``c`` into ``z`` (24), in pairs
    (:func:`quadafc._random.normal_pair`) and only for the groups configured: streams 0-2
    the accelerometer's and gyroscope's white noise (x, y, z then p, q, r), 3-5 their bias
    walks, 6-10 the pose sensor (position, velocity, attitude), 11 the barometer (noise,
    walk)."""
    k_hi = sp[SP_KEY]
    k_lo = sp[SP_KEY + 1]
    # a sensor's draws only at its own samples (the draws of a sample do not depend on
    # which others were drawn: counter-based)
    new_imu = c % int(sp[SP_ACC + _B_N]) == 0 or c % int(sp[SP_GYR + _B_N]) == 0
    if new_imu and (sp[SP_ACC + _B_SIG] != 0.0 or sp[SP_GYR + _B_SIG] != 0.0):
        _draw(k_hi, k_lo, 0, c, z, 0, 6)
    if new_imu and (sp[SP_ACC + _B_WALK] != 0.0 or sp[SP_GYR + _B_WALK] != 0.0):
        _draw(k_hi, k_lo, 3, c, z, 6, 6)
    if c % int(sp[SP_POSE_N]) == 0 and (sp[SP_POSE] != 0.0 or sp[SP_POSE + 1] != 0.0
                                        or sp[SP_POSE + 2] != 0.0):  # fmt: skip
        _draw(k_hi, k_lo, 6, c, z, 12, 10)
    n_b = int(sp[SP_BARO + 3])
    if n_b > 0 and c % n_b == 0 and (sp[SP_BARO] != 0.0 or sp[SP_BARO + 1] != 0.0):
        _draw(k_hi, k_lo, 11, c, z, 22, 2)


@kernel
def imu_readings(sp, ss, as_, c, t, ts, s, u, f, meas, aux, r, z):
    """Every reading before its latency: the six IMU axes (filtered) into their recorded
    columns, the pose sensor's position, attitude and velocity (with their noise) into
    ``meas``, and the input behind T' (synchronised with the readings: through the IMU's
    filter, where configured) into ``meas[M_UPREV:]``; the arguments as
    :func:`imu_measure`'s."""
    first = c == 0
    g = sp[SP_G]
    meas[M_T] = t
    meas[M_TS] = ts
    # a sensor reads at its own samples (every n-th control sample) and holds the reading
    new_a = c % int(sp[SP_ACC + _B_N]) == 0
    new_g = c % int(sp[SP_GYR + _B_N]) == 0
    new_p = c % int(sp[SP_POSE_N]) == 0
    # true specific force in the body frame, R^T (a - g_vec), g_vec = (0, 0, -g)
    _rotation(s[3], s[4], s[5], r)
    fx = f[6]
    fy = f[7]
    fz = f[8] + g
    for i in range(3):
        if new_a:
            sf = r[i] * fx + r[3 + i] * fy + r[6 + i] * fz
            ss[SS_HOLD + i] = _imu_axis(sp, ss, SP_ACC, i, sf, z, first)
        aux[i] = ss[SS_HOLD + i]
    for i in range(3):
        if new_g:
            ss[SS_HOLD + 3 + i] = _imu_axis(sp, ss, SP_GYR, 3 + i, s[9 + i], z, first)
        aux[3 + i] = ss[SS_HOLD + 3 + i]
    # pose sensor: position, velocity, attitude with noise (where configured)
    if new_p:
        sp_p = sp[SP_POSE]
        sp_v = sp[SP_POSE + 1]
        sp_a = sp[SP_POSE + 2]
        for i in range(3):
            x = s[i]
            if sp_p != 0.0:
                x += sp_p * z[12 + i]
            ss[SS_HOLD + 10 + i] = x
            v = s[6 + i]
            if sp_v != 0.0:
                v += sp_v * z[15 + i]
            ss[SS_HOLD + 16 + i] = v
            a = s[3 + i]
            if sp_a != 0.0:
                a += sp_a * z[18 + i]
            ss[SS_HOLD + 13 + i] = a
    for i in range(9):
        meas[M_STATE + i] = ss[SS_HOLD + 10 + i]
    # barometer: the altitude with bias, walk and noise (where configured), no latency
    n_b = int(sp[SP_BARO + 3])
    if n_b == 0:
        meas[M_BARO] = math.nan
    else:
        if c % n_b == 0:
            walk = ss[SS_BWALK]
            ss[SS_BHOLD] = s[2] + sp[SP_BARO + 2] + walk + sp[SP_BARO] * z[22]
            ss[SS_BWALK] = walk + sp[SP_BARO + 1] * z[23]
        meas[M_BARO] = ss[SS_BHOLD]
    for i in range(4):
        # the input behind T' is sampled with the readings it goes with (sync), else now
        if sp[SP_SYNC] == 0.0 or (new_a if i == 0 else new_g):
            thr = sp[SP_THR]
            v = u[i] if thr == 0.0 else as_[AS_UMIX + i] if thr == 1.0 else as_[AS_UCMD + i]
            if sp[SP_SYNC] != 0.0:
                v = _biquad(sp, (SP_ACC if i == 0 else SP_GYR) + _B_F, ss, 6 + i, v, first)
            ss[SS_HOLD + 6 + i] = v
        meas[M_UPREV + i] = ss[SS_HOLD + 6 + i]


@kernel
def imu_delays(sp, ss, c, meas, aux):
    """The latencies at control sample ``c``: every reading :func:`imu_readings` left in
    ``aux`` and ``meas`` through its delay line, in place (the accelerometer's group holds
    U1's line, the gyroscope's U2-U4's, where T' is synchronised)."""
    wa, ra = _ring(sp, 0, int(sp[SP_ACC + _B_LAT]), c)
    wg, rg = _ring(sp, 1, int(sp[SP_GYR + _B_LAT]), c)
    wp, rp = _ring(sp, 2, int(sp[SP_POSE + 3]), c)
    for i in range(3):
        aux[i] = _delay(ss, sp, 0, i, wa, ra, aux[i])
        aux[3 + i] = _delay(ss, sp, 1, i, wg, rg, aux[3 + i])
        meas[M_STATE + i] = _delay(ss, sp, 2, i, wp, rp, meas[M_STATE + i])
        meas[M_STATE + 6 + i] = _delay(ss, sp, 2, 3 + i, wp, rp, meas[M_STATE + 6 + i])
        meas[M_STATE + 3 + i] = _delay(ss, sp, 2, 6 + i, wp, rp, meas[M_STATE + 3 + i])
    if sp[SP_SYNC] != 0.0:
        meas[M_UPREV] = _delay(ss, sp, 0, 3, wa, ra, meas[M_UPREV])
        for i in range(1, 4):
            meas[M_UPREV + i] = _delay(ss, sp, 1, 2 + i, wg, rg, meas[M_UPREV + i])


@kernel
def delivered(c, latency, every):
    """Whether the reading a sensor delivers at control sample ``c`` is a new one: it reads
    every ``every``-th sample and its readings arrive ``latency`` samples late (before the
    first arrives, the line repeats the first reading)."""
    return c == 0 or (c >= latency and (c - latency) % every == 0)


@kernel
def imu_afc_inputs(sp, ss, c, ts, meas, aux, r):
    """What AFC reads, from the delayed readings: the measured rates into ``meas``;
    alpha' (the accelerometer back in the world frame with the measured attitude, the
    backward difference of the gyroscope's last two samples over its sample time, held
    until the next one arrives) and T' through the AFC filter into ``meas[M_ACC:]``,
    ``meas[M_UPREV:]`` and their recorded columns; ``r`` (9) scratch."""
    first = c == 0
    g = sp[SP_G]
    n_g = sp[SP_GYR + _B_N]
    new_g = delivered(c, int(sp[SP_GYR + _B_LAT]), int(n_g))
    for i in range(3):
        meas[M_STATE + 9 + i] = aux[3 + i]
    _rotation(meas[M_STATE + 3], meas[M_STATE + 4], meas[M_STATE + 5], r)
    ax = aux[0]
    ay = aux[1]
    az = aux[2]
    alpha0 = r[0] * ax + r[1] * ay + r[2] * az
    alpha1 = r[3] * ax + r[4] * ay + r[5] * az
    alpha2 = r[6] * ax + r[7] * ay + r[8] * az - g
    for i in range(6):
        if i < 3:
            a = alpha0 if i == 0 else alpha1 if i == 1 else alpha2
        else:
            if new_g:
                gm = aux[i]
                ss[SS_AHOLD + i - 3] = 0.0 if first else (gm - ss[SS_GPREV + i - 3]) / (n_g * ts)
                ss[SS_GPREV + i - 3] = gm
            a = ss[SS_AHOLD + i - 3]
        a = _biquad(sp, SP_AF, ss, 10 + i, a, first)
        meas[M_ACC + i] = a
        aux[6 + i] = a
    for i in range(4):
        v = _biquad(sp, SP_AF, ss, 16 + i, meas[M_UPREV + i], first)
        meas[M_UPREV + i] = v
        aux[12 + i] = v
