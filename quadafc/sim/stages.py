"""The sensor, actuator, motor, wind and plant stages of the compiled loop (signatures in
:mod:`quadafc.sim._loop_template`), and the choice of them for a scenario.

The paper's stages are the ideal ones: the controller measures the true state and the
model's own acceleration, the plant receives exactly the commanded inputs, and there is no
wind. The realistic ones (:mod:`quadafc.model.actuators`, :mod:`quadafc.model.sensors`,
:mod:`quadafc.signals.wind`) are chosen per scenario; a loop is generated per controller
and choice of stages, so the paper's runs keep their code and their numbers.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from quadafc._jit import kernel
from quadafc._layout import V_K1, V_K2, V_K3
from quadafc._random import key_halves
from quadafc.model import actuators, estimator, sensors
from quadafc.model.actuators import rotor_advance, rotor_command
from quadafc.model.complementary import complementary_step
from quadafc.model.dynamics import _derivative, _rotor_speed_squares
from quadafc.model.ekf import ekf_step
from quadafc.model.sensors import imu_afc_inputs, imu_delays, imu_noise, imu_readings
from quadafc.records import M_ACC, M_BARO, M_STATE, M_T, M_TS, M_UPREV
from quadafc.signals.wind import N_WS, WS_WIND, wind_gusts, wind_turbulence
from quadafc.signals.wind import init_state as wind_init
from quadafc.signals.wind import pack as wind_pack

__all__ = [
    "StageArrays",
    "Stages",
    "aux_blocks",
    "aux_names",
    "fixed_widths",
    "pack_stages",
    "stages_for",
]

#: Recorded columns of the wind stage.
WIND_AUX = ("wind_x", "wind_y", "wind_z")


class Stages(NamedTuple):
    """Which stages a loop is generated with."""

    sensors: str = "ideal"  # "ideal", "ideal_no_accel" or "imu"
    actuators: str = "ideal"  # "ideal" or "rotors"
    wind: bool = False
    estimator: str = "none"  # "none", "complementary", "ekf" (with "imu")
    barometer: bool = False  # with an estimator: its column baro_meas_z

    @property
    def ideal(self) -> bool:
        return self.sensors != "imu" and self.actuators == "ideal" and not self.wind

    def kernels(self) -> dict[str, str]:
        """The names, in this module, of the kernels these stages are made of, by role
        (:data:`quadafc.sim.pipeline.ROLES`)."""
        sensor = {"ideal": "ideal_sensors", "ideal_no_accel": "ideal_sensors_no_accel",
                  "imu": "imu_sensors"}[self.sensors]  # fmt: skip
        act, motor = ("rotor_actuators", "motors") if self.actuators == "rotors" else (
            "ideal_actuators", "no_motors")  # fmt: skip
        wind, force = ("wind", "wind_force") if self.wind else ("no_wind", "no_wind_force")
        return {"sensors": sensor, "actuators": act, "motors": motor, "wind": wind,
                "wind_force": force, "estimator": estimator.KERNELS[self.estimator]}  # fmt: skip

    @property
    def label(self) -> str:
        """' (imu, rotors, wind)' for messages; '' for the paper's stages."""
        parts = [p for p, on in (("imu", self.sensors == "imu"),
                                 ("rotors", self.actuators == "rotors"), ("wind", self.wind),
                                 (self.estimator, self.estimator != "none"),
                                 ("barometer", self.barometer))
                 if on]  # fmt: skip
        return f" ({', '.join(parts)})" if parts else ""

    @property
    def tag(self) -> str:
        """A short name for the generated module's file name ('' for the paper's stages)."""
        if self.ideal:
            return ""
        return "_" + "".join((self.sensors[:3] if self.sensors == "imu" else "",
                              "rot" if self.actuators == "rotors" else "",
                              "wnd" if self.wind else "",
                              estimator.TAGS[self.estimator],
                              "bar" if self.barometer else ""))  # fmt: skip


def stages_for(scenario: Any, controller: Any) -> Stages:
    """The stages ``scenario`` asks for, with ``controller`` (``needs_accel = False`` lets the
    ideal sensors skip the model evaluation)."""
    if scenario.sensors.enabled:
        sensors = "imu"
    else:
        sensors = "ideal" if bool(getattr(controller, "needs_accel", True)) else "ideal_no_accel"
    act = "rotors" if scenario.actuators.enabled else "ideal"
    baro = scenario.sensors.enabled and scenario.sensors.barometer is not None
    return Stages(sensors, act, scenario.wind.enabled, scenario.estimator.model, baro)


# -- sensors: sensor_step(sp, ss, as_, c, t, ts, s, u, wr, vp, d, meas, scratch, aux) -----
@kernel
def ideal_sensors(sp, ss, as_, c, t, ts, s, u, wr, vp, d, meas, scratch, aux):
    """The paper's measurement: the true state, and as alpha' the model's accelerations
    at t with the previous input ``u`` still applied (AFC's one-sample delay, which breaks
    the algebraic loop), and that input as T'."""
    meas[M_T] = t
    meas[M_TS] = ts
    for i in range(12):
        meas[M_STATE + i] = s[i]
    _derivative(s, u[0], u[1], u[2], u[3], wr, vp, d, scratch)
    for i in range(6):
        meas[M_ACC + i] = scratch[6 + i]
    for i in range(4):
        meas[M_UPREV + i] = u[i]
    meas[M_BARO] = math.nan


@kernel
def ideal_sensors_no_accel(sp, ss, as_, c, t, ts, s, u, wr, vp, d, meas, scratch, aux):
    """As :func:`ideal_sensors` without the acceleration (left at zero), for controllers
    that declare ``needs_accel = False``: saves one model evaluation per sample."""
    meas[M_T] = t
    meas[M_TS] = ts
    for i in range(12):
        meas[M_STATE + i] = s[i]
    for i in range(4):
        meas[M_UPREV + i] = u[i]
    meas[M_BARO] = math.nan


@kernel
def imu_sensors(sp, ss, as_, c, t, ts, s, u, wr, vp, d, meas, scratch, aux):
    """The IMU and pose sensor (:func:`quadafc.model.sensors.imu_measure`'s phases, each
    called here so that the lane kernel runs each in a loop of its own)."""
    _derivative(s, u[0], u[1], u[2], u[3], wr, vp, d, scratch)
    imu_noise(sp, c, scratch[21:45])
    imu_readings(sp, ss, as_, c, t, ts, s, u, scratch, meas, aux, scratch[12:21],
                 scratch[21:45])  # fmt: skip
    imu_delays(sp, ss, c, meas, aux)
    imu_afc_inputs(sp, ss, c, ts, meas, aux, scratch[12:21])


# -- the estimator, after the sensors: estimator_step(ep, es, sp, saux, c, t, ts, s, meas, aux)
@kernel
def no_estimator(ep, es, sp, saux, c, t, ts, s, meas, aux):
    """Without an estimator the controller reads the sensors' measurement as it is."""
    pass


@kernel
def complementary_estimator(ep, es, sp, saux, c, t, ts, s, meas, aux):
    """The complementary filter (:mod:`quadafc.model.complementary`)."""
    complementary_step(ep, es, sp, saux, c, ts, meas, aux)


@kernel
def ekf_estimator(ep, es, sp, saux, c, t, ts, s, meas, aux):
    """The error-state EKF (:mod:`quadafc.model.ekf`)."""
    ekf_step(ep, es, sp, saux, c, ts, s, meas, aux)


# -- actuators, at each control sample: actuator_step(ap, as_, u_cmd, ts, u, w2, vp, aux) --
@kernel
def ideal_actuators(ap, as_, u_cmd, ts, u, w2, vp, aux):
    """The paper's actuators: the plant receives the command as it is; the rotor speeds
    (for the gyroscopic term and the records) invert eq. (21), a negative square clipped
    to zero. Returns how many rotors were clipped."""
    for i in range(4):
        u[i] = u_cmd[i]
    return _rotor_speed_squares(u[0], u[1], u[2], u[3], vp, w2)


@kernel
def rotor_actuators(ap, as_, u_cmd, ts, u, w2, vp, aux):
    """The rotors model's mixer (:func:`quadafc.model.actuators.rotor_command`): commanded
    speeds; the motors (``motors``) turn them into forces at every plant step. Returns how
    many rotors hit a speed limit."""
    return rotor_command(ap, as_, u_cmd, vp, aux)


# -- motors, at every plant step: wr = motor_step(ap, as_, u, w2, vp, wr) -----------------
@kernel
def no_motors(ap, as_, u, w2, vp, wr):
    return wr


@kernel
def motors(ap, as_, u, w2, vp, wr):
    return rotor_advance(ap, as_, u, w2, vp)


# -- wind, at every plant step: wind_step(wp, ws, k, t, vp, d, dtot, aux) ------------------
@kernel
def no_wind(wp, ws, k, t, vp, d, dtot, aux):
    for i in range(6):
        dtot[i] = d[i]


@kernel
def wind(wp, ws, k, t, vp, d, dtot, aux):
    """The wind at step ``k`` (:func:`quadafc.signals.wind.wind_update`, in its two parts:
    the lane loop vectorises the turbulence, not a loop over each lane's gusts), held over
    the plant step, recorded as ``wind_x, wind_y, wind_z`` (``aux``, its own block)."""
    wind_turbulence(wp, ws, k, aux)
    wind_gusts(wp, ws, t, aux)
    wind_force(ws, vp, d, dtot)


# -- the wind's force, at each evaluation of the plant: wind_force(ws, vp, d, dtot) --------
@kernel
def no_wind_force(ws, vp, d, dtot):
    """Without wind the plant sees the disturbance signals as they are."""
    for i in range(6):
        dtot[i] = d[i]


@kernel
def wind_force(ws, vp, d, dtot):
    """dtot = d + the drag of the wind held in ``ws``: the model's drag -K v acts on the
    airspeed v - wind, which adds K wind to the disturbance accelerations."""
    dtot[0] = d[0] + vp[V_K1] * ws[WS_WIND]
    dtot[1] = d[1] + vp[V_K2] * ws[WS_WIND + 1]
    dtot[2] = d[2] + vp[V_K3] * ws[WS_WIND + 2]
    for i in range(3, 6):
        dtot[i] = d[i]


def _aux_parts(stages: Stages) -> tuple[tuple[str, ...], ...]:
    """The recorded columns of the actuators, the sensors, the estimator and the wind, in
    this order."""
    return (actuators.AUX_NAMES if stages.actuators == "rotors" else (),
            sensors.AUX_NAMES if stages.sensors == "imu" else (),
            estimator.aux_names(stages.estimator, stages.barometer),
            WIND_AUX if stages.wind else ())  # fmt: skip


def aux_blocks(stages: Stages) -> tuple[int, int, int, int]:
    """Where the actuators', the sensors', the estimator's and the wind's recorded columns
    start in :func:`aux_names`. Each stage receives its own block as its ``aux`` argument;
    the loops hold these offsets as constants, so a stage's lane loop writes rows LLVM can
    tell apart."""
    act, sens, est, _ = (len(p) for p in _aux_parts(stages))
    return 0, act, act + sens, act + sens + est


def aux_names(stages: Stages) -> tuple[str, ...]:
    """The columns a loop with ``stages`` records, in order."""
    return tuple(n for part in _aux_parts(stages) for n in part)


def fixed_widths(stages: Stages) -> tuple[int, int, int, int, int, int, int]:
    """The widths of the stage arrays that ``stages`` alone decide: the sensors' and the
    actuators' parameters, the actuators' and the wind's states, the estimator's
    parameters and state and the recorded columns (SP, AP, AS, WS, EP, ES, AUX of
    :class:`StageArrays`; the sensors' state and the wind's parameters are as long as a
    batch needs). The lane kernel lays them out at constant rows."""
    imu, rotors = stages.sensors == "imu", stages.actuators == "rotors"
    n_ep, n_es = estimator.widths(stages.estimator)
    return (sensors.N_SP if imu else 0, actuators.N_AP if rotors else 0,
            actuators.N_AS if rotors else 0, N_WS if stages.wind else 0, n_ep, n_es,
            len(aux_names(stages)))  # fmt: skip


class StageArrays(NamedTuple):
    """Per-lane parameters and states of the stages (leading batch axis) and the names of
    the columns they record."""

    SP: np.ndarray
    SS: np.ndarray
    AP: np.ndarray
    AS: np.ndarray
    WP: np.ndarray
    WS: np.ndarray
    EP: np.ndarray
    ES: np.ndarray
    aux_names: tuple[str, ...]


def pack_stages(scenarios: list[Any], stages: Stages) -> StageArrays:
    """The stage arrays of a batch sharing ``stages``."""
    b = len(scenarios)
    empty = np.zeros((b, 0))
    ap, as_, sp, ss, wp, ws = (empty,) * 6
    if stages.actuators == "rotors":
        ap = np.array([s.actuators.pack(s.vehicle, s.dt) for s in scenarios])
        as_ = np.array([s.actuators.init_state(s.vehicle) for s in scenarios])
    if stages.sensors == "imu":
        ts = scenarios[0].control_sample_time
        lat = np.array([s.sensors.latencies(ts) for s in scenarios])
        widths = tuple(int(v) for v in lat.max(axis=0))
        rotors = stages.actuators == "rotors"
        sp = np.array([sensors.pack(s.sensors, s.vehicle.gravity, ts, key_halves(s.seed, (0,)),
                                    rotors, widths) for s in scenarios])  # fmt: skip
        ss = np.zeros((b, sensors.state_width(widths)))
    if stages.wind:
        wp = _stack([wind_pack(s.wind, s.dt, key_halves(s.seed, (1,))) for s in scenarios])
        ws = _stack([wind_init(s.wind, s.dt, key_halves(s.seed, (1,))) for s in scenarios])
    ep, es = empty, empty
    if stages.estimator != "none":
        ts = scenarios[0].control_sample_time
        ep = np.array([estimator.pack(s.estimator, s.sensors, s.vehicle.gravity, ts)
                       for s in scenarios])  # fmt: skip
        es = np.zeros((b, estimator.widths(stages.estimator)[1]))
    return StageArrays(sp, ss, ap, as_, wp, ws, ep, es, aux_names(stages))


def _stack(rows: list[np.ndarray]) -> np.ndarray:
    """Rows of one length per lane (shorter ones zero-padded: a lane reads its own sizes)."""
    n = max(r.size for r in rows)
    out = np.zeros((len(rows), n))
    for i, r in enumerate(rows):
        out[i, : r.size] = r
    return out
