"""The realism study: where active force control stops helping, and why.

Every one of the paper's six schemes, under the paper's 1 Hz sine disturbance on z, phi and
theta and its step reference, with one departure from the paper's ideal loop at a time
(:func:`factors`), from the ideal to the harsh, then a few combined realistic settings, then
the typical one with an imperfect pose sensor read through an estimator or not. The
first level of every factor is the paper's own setting, so each factor's sweep starts from
the paper's numbers; stochastic levels (sensor noise, turbulence) run under several seeds.

Measures, each after the transient (``RealismConfig.transient``, 5 s), at every plant step
unless said otherwise:

- z RMS error, and the ratio of an AFC scheme's to PID's under the same setting and seed
  (the AFC advantage: a ratio of 0.05 is a twenty times smaller error, 1 is no advantage);
- RMS body jerk in z (the windowed online metric);
- attitude deviation: the RMS over phi and theta of the difference between the run and its
  twin without the disturbance (same scheme, setting and seed, so the same sensor noise and
  turbulence): the attitude error the disturbance causes under that setting. From the state
  recorded every ``save_every`` plant steps (the loop's online metrics cover x, y, z and psi
  only; at 50 Hz the RMS is within 0.3 % of the full-rate figure). Not the error against
  phi_d, theta_d, which are not recorded: after 5 s the attitude is still dominated by the
  slow x, y move, and a setting that changes that move (a wrong IN, the rotors' limits)
  would pass for an attitude error; the twin removes both;
- the largest tilt, max |phi|, |theta| after the transient, in degrees (the cascade clips
  phi_d and theta_d at ``pid.attitude_limit_deg``, 20 degrees);
- whether the run diverged.

All runs go through :func:`quadafc.simulate` as one batch; the engine groups them by
scheme and stages, so the compile cost is one loop per (scheme, set of stages).
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from quadafc.analysis.metrics import window_samples
from quadafc.control.registry import SCHEMES, make_controller
from quadafc.model.actuators import ActuatorConfig
from quadafc.model.estimator import EstimatorConfig
from quadafc.model.sensors import SensorConfig, butter
from quadafc.scenario import Scenario
from quadafc.signals.wind import KNOT, W20_KNOTS, WindConfig, low_altitude_turbulence
from quadafc.sim.engine import simulate
from quadafc.sim.stages import stages_for
from quadafc.study.paper import StudyConfig

__all__ = [
    "GYRO_TYPICAL",
    "IMU_TYPICAL",
    "ROTOR_DRAG",
    "Factor",
    "Level",
    "RealismConfig",
    "RealismResult",
    "factors",
    "run_realism",
]

#: (m/s^2)/sqrt(Hz): a typical MEMS accelerometer noise density, 300 ug/sqrt(Hz), between
#: the ICM-20602 datasheet's 100 ug/sqrt(Hz) (DS-000176) and the MPU-6000's 400 ug/sqrt(Hz)
#: (PS-MPU-6000A-00 rev. 3.4, at 10 Hz, ODR 1 kHz).
IMU_TYPICAL = 300e-6 * 9.80665
#: (rad/s)/sqrt(Hz): a typical MEMS gyroscope rate-noise density, 0.01 deg/s/sqrt(Hz); the
#: datasheets give 0.004 (ICM-20602) and 0.005 (MPU-6000): twice them, for the vibration of a
#: flying vehicle the bench figure leaves out.
GYRO_TYPICAL = math.radians(0.01)
#: 1/s: a rotor-drag coefficient of the order measured on small quadrotors (the paper's
#: vehicle has 0.01); used only by the factor and the setting that say so.
ROTOR_DRAG = 0.3
#: The wind speed at 20 ft, m/s, of each turbulence preset: the airspeed that carries the
#: frozen turbulence past a hovering vehicle (quadafc.signals.wind, "Airspeed").
W20 = {k: v * KNOT for k, v in W20_KNOTS.items()}
PAPER = "paper"


@dataclass(frozen=True)
class Level:
    """One setting of a factor: ``spec`` holds the changes from the paper's scenario as
    tables (``sensors``, ``actuators``, ``wind``, ``estimator`` as their TOML tables,
    ``vehicle`` and ``afc`` as fields to replace); ``value`` is the factor's value (NaN:
    none)."""

    label: str
    value: float
    spec: dict[str, Any] = field(default_factory=dict)

    @property
    def paper(self) -> bool:
        return not self.spec

    @property
    def key(self) -> str:
        return json.dumps(self.spec, sort_keys=True)


@dataclass(frozen=True)
class Factor:
    """A departure from the paper's loop, swept over ``levels`` (the first: the paper's)."""

    name: str
    title: str
    unit: str
    levels: tuple[Level, ...]
    note: str = ""


def _imu(acc: dict | None = None, gyro: dict | None = None) -> dict[str, Any]:
    sensors: dict[str, Any] = {"model": "imu"}
    if acc:
        sensors["accelerometer"] = acc
    if gyro:
        sensors["gyroscope"] = gyro
    return {"sensors": sensors}


def _both(**axis: Any) -> dict[str, Any]:
    return _imu(dict(axis), dict(axis))


def _rotors(**kw: Any) -> dict[str, Any]:
    return {"actuators": {"model": "rotors", **kw}}


def _wind(severity: str) -> dict[str, Any]:
    return {"wind": {"turbulence": severity, "airspeed": W20[severity]}}


def _drag(k: float) -> dict[str, Any]:
    return {"vehicle": {"k1": k, "k2": k, "k3": k}}


def _merge(*specs: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for s in specs:
        for k, v in s.items():
            if isinstance(v, dict) and isinstance(out.get(k), dict):
                out[k] = _merge(out[k], v)
            else:
                out[k] = v
    return out


#: The combined realistic settings: (label, spec).
TYPICAL = _merge(
    _imu({"noise_density": IMU_TYPICAL, "latency": 0.005},
         {"noise_density": GYRO_TYPICAL, "latency": 0.005}),
    _rotors(tau=0.03), _wind("moderate"),
)  # fmt: skip
HARSH = _merge(
    _imu({"noise_density": 10 * IMU_TYPICAL, "latency": 0.01, "filter_order": 2,
          "cutoff_hz": 30.0},
         {"noise_density": 10 * GYRO_TYPICAL, "latency": 0.01, "filter_order": 2,
          "cutoff_hz": 30.0}),
    _rotors(tau=0.07, thrust_to_weight=1.5), _wind("severe"), {"afc": {"inertia_factor": 0.75}},
)  # fmt: skip
#: AFC's T' from the rotor speeds (ESC telemetry) instead of the command: a sensor choice
#: (sensors.afc_thrust), run beside the default to show what the divergence comes from.
ROTOR_THRUST = {"sensors": {"afc_thrust": "rotors"}}
#: AFC's T' from the controller's command before the mixer clips it (sensors.afc_thrust).
RAW_THRUST = {"sensors": {"afc_thrust": "command"}}
#: Motion capture at 100 Hz, 5 ms late (1 mm, 1 cm/s, 2 mrad of white noise per sample).
MOCAP = {"position_noise": 1e-3, "velocity_noise": 1e-2, "attitude_noise": 2e-3,
         "rate_hz": 100.0, "latency": 0.005}  # fmt: skip
#: A GNSS receiver at 10 Hz, 100 ms late (0.5 m, 0.1 m/s per sample; no attitude, so the
#: filters fuse none: ``_AIDED``), with a 50 Hz barometer of 0.1 m.
GNSS = {"position_noise": 0.5, "velocity_noise": 0.1, "rate_hz": 10.0, "latency": 0.1}
BARO = {"noise": 0.1, "rate_hz": 50.0}


def _aided(aiding: str, model: str | None, afc: bool = False) -> dict[str, Any]:
    """TYPICAL with the pose sensor of ``aiding`` ("mocap" or "gnss", the latter with the
    barometer) and the estimator ``model`` (None: the controller reads the pose as it is);
    ``afc``: AFC's force-channel alpha' from the estimator (sensors.afc_accel)."""
    sensors: dict[str, Any] = {"pose": MOCAP if aiding == "mocap" else GNSS}
    if aiding == "gnss":
        sensors["barometer"] = BARO
    if afc:
        sensors["afc_accel"] = "estimator"
    spec = _merge(TYPICAL, {"sensors": sensors})
    if model is not None:
        est: dict[str, Any] = {"model": model}
        if aiding == "gnss":  # no attitude from the pose sensor
            est.update({"use_attitude": False} if model == "ekf" else
                       {"pose_weight": 0.0, "accel_weight": 1.0})  # fmt: skip
        spec["estimator"] = est
    return spec


#: The estimator factor's levels after the paper's: (label, spec).
ESTIMATED = (
    ("motion capture 100 Hz, read as it is", _aided("mocap", None)),
    ("motion capture, complementary", _aided("mocap", "complementary")),
    ("motion capture, complementary, alpha' from it", _aided("mocap", "complementary", True)),
    ("motion capture, EKF", _aided("mocap", "ekf")),
    ("motion capture, EKF, alpha' from it", _aided("mocap", "ekf", True)),
    ("GNSS 10 Hz + barometer, complementary", _aided("gnss", "complementary")),
    ("GNSS + barometer, complementary, alpha' from it", _aided("gnss", "complementary", True)),
    ("GNSS + barometer, EKF", _aided("gnss", "ekf")),
    ("GNSS + barometer, EKF, alpha' from it", _aided("gnss", "ekf", True)),
)
COMBINED = (
    ("typical: MEMS IMU, 5 ms, 30 ms motors, TW 2, moderate", TYPICAL),
    ("typical, T' from rotor speeds", _merge(TYPICAL, ROTOR_THRUST)),
    (f"typical, rotor drag {ROTOR_DRAG:g} 1/s (not the paper's vehicle)",
     _merge(TYPICAL, _drag(ROTOR_DRAG))),
    ("harsh: 10x noise, 10 ms, 30 Hz LPF, 70 ms motors, TW 1.5, severe, IN 0.75", HARSH),
    ("harsh, T' from rotor speeds", _merge(HARSH, ROTOR_THRUST)),
)  # fmt: skip


def factors(quick: bool = False) -> list[Factor]:
    """The factors and their levels; ``quick``: the paper's level and the last one only."""
    p = Level("paper", math.nan)
    imu0 = Level("0 (IMU model)", 0.0, _imu())
    acc, gyr = IMU_TYPICAL, GYRO_TYPICAL
    out = [
        Factor("accel_noise", "Accelerometer noise density", "(m/s²)/√Hz", (
            p, imu0,
            Level(f"{acc:.2g} (typical MEMS)", acc, _imu({"noise_density": acc})),
            Level(f"{10 * acc:.2g} (10x)", 10 * acc, _imu({"noise_density": 10 * acc})),
        ), "white noise on the three accelerometer axes; gyroscope ideal"),
        Factor("gyro_noise", "Gyroscope noise density", "(rad/s)/√Hz", (
            p, imu0,
            Level(f"{gyr:.3g} (typical MEMS)", gyr, _imu(gyro={"noise_density": gyr})),
            Level(f"{10 * gyr:.3g} (10x)", 10 * gyr, _imu(gyro={"noise_density": 10 * gyr})),
        ), "white noise on the three gyroscope axes; accelerometer ideal"),
        Factor("imu_latency", "IMU latency", "ms", (
            p, imu0,
            *(Level(f"{ms:g} ms", ms, _both(latency=ms / 1e3)) for ms in (5, 10, 20)),
        ), "accelerometer and gyroscope alike; AFC's T' delayed with them (afc_sync)"),
        Factor("imu_lowpass", "IMU low-pass filter, 2nd-order Butterworth", "Hz", (
            p, Level("none (IMU model)", math.inf, _imu()),
            *(Level(f"{hz:g} Hz", hz, _both(filter_order=2, cutoff_hz=float(hz)))
              for hz in (100, 30, 10)),
        ), "accelerometer and gyroscope alike; AFC's T' filtered with them (afc_sync)"),
        Factor("motor_lag", "Motor time constant", "ms", (
            p, *(Level(f"{ms:g} ms", ms, _rotors(tau=ms / 1e3)) for ms in (0, 20, 40, 70)),
        ), "rotors model, thrust-to-weight 2; ideal sensors (T' is the force the rotors "
           "produce)"),
        Factor("motor_lag_command", "Motor time constant, AFC's T' from the commanded speeds",
               "ms", (
            p, *(Level(f"{ms:g} ms", ms, _merge(_imu(), _rotors(tau=ms / 1e3)))
                 for ms in (0, 5, 10, 20, 30, 70)),
        ), "rotors model, thrust-to-weight 2, with the IMU model (noiseless, no latency), "
           "whose T' is the thrust and torques of the commanded rotor speeds after the "
           "mixer's clipping (sensors.afc_thrust = 'mixer', the default: no speed telemetry)"),
        Factor("motor_lag_raw", "Motor time constant, AFC's T' from the unclipped command",
               "ms", (
            p, *(Level(f"{ms:g} ms", ms, _merge(_imu(), _rotors(tau=ms / 1e3), RAW_THRUST))
                 for ms in (0, 20, 70)),
        ), "as above with T' the controller's own command before the mixer clips it "
           "(sensors.afc_thrust = 'command')"),
        Factor("rotor_limits", "Rotor speed limits (thrust-to-weight)", "TW", (
            p, *(Level(f"TW {tw:g}", tw, _rotors(thrust_to_weight=float(tw)))
                 for tw in (100, 4, 2, 1.5)),
        ), "rotors model, no motor lag; rotors cannot reverse (omega >= 0); TW 100: no "
           "upper limit in practice"),
        Factor("inertia_mismatch", "Estimated inertia IN / true", "factor", (
            Level("1 (paper)", 1.0),
            *(Level(f"{f:g}", f, {"afc": {"inertia_factor": f}}) for f in (0.5, 0.75, 1.25, 1.5)),
        ), "afc.inertia_factor; PID and ST-FPID have no IN, and PID-FLAFC takes its IN from "
           "its fuzzy map, not from the factor"),
        Factor("turbulence", "Dryden turbulence, paper's drag 0.01 1/s", "", (
            p, *(Level(s, i + 1.0, _wind(s)) for i, s in enumerate(("light", "moderate",
                                                                     "severe"))),
        ), "MIL-HDBK-1797 low altitude at 10 m, airspeed = W20 of the preset, no mean wind"),
        Factor("turbulence_drag", f"Dryden turbulence, rotor drag {ROTOR_DRAG:g} 1/s "
               "(not the paper's vehicle)", "", (
            p, Level("no wind", 0.0, _drag(ROTOR_DRAG)),
            *(Level(s, i + 1.0, _merge(_drag(ROTOR_DRAG), _wind(s)))
              for i, s in enumerate(("light", "moderate", "severe"))),
        ), f"as above with k1 = k2 = k3 = {ROTOR_DRAG:g} 1/s"),
        Factor("combined", "Combined realistic settings", "", (
            p, *(Level(label, i + 1.0, spec) for i, (label, spec) in enumerate(COMBINED)),
        ), "several departures at once (the levels say which)"),
        Factor("estimator", "An estimator in the loop, under the typical setting", "", (
            p, *(Level(label, i + 1.0, spec) for i, (label, spec) in enumerate(ESTIMATED)),
        ), "the typical combined setting (MEMS IMU, 5 ms, 30 ms motors, TW 2, moderate "
           "turbulence) with a pose sensor that is not perfect: motion capture (100 Hz, 5 ms) "
           "or GNSS (10 Hz, 100 ms, no attitude) with a 50 Hz barometer; the controller "
           "reads it as it is or through an estimator ([estimator]); AFC's force-channel "
           "alpha' from the accelerometer or from the estimator (sensors.afc_accel)"),
        # The AFC formulation options (afc.gravity, afc.thrust_for_attitude) have their own
        # table in docs/paper-notes.md (docs/scripts/afc_formulation.py).
    ]  # fmt: skip
    if quick:  # without the estimator factor: its two estimators x six schemes are twelve
        # more loops to compile (a minute each) for a smoke run
        out = [dataclasses.replace(f, levels=(f.levels[0], f.levels[-1])) for f in out
               if f.name != "estimator"]  # fmt: skip
    return out


@dataclass(frozen=True)
class RealismConfig:
    """Settings of the realism study.

    Parameters
    ----------
    seeds : runs per stochastic setting (sensor noise, turbulence), seeds 1..N; a
        deterministic setting runs once (seed 0).
    duration : s.
    transient : s; the metrics are taken from here to the end (``metrics.window``).
    save_every : plant steps between recorded samples (the attitude deviation's).
    quick : the paper's level and the last of each factor only, and no estimator factor
        (tests, a smoke run).
    """

    seeds: int = 5
    duration: float = 20.0
    transient: float = 5.0
    save_every: int = 20
    quick: bool = False

    @property
    def late(self) -> float:
        """s; the start of the last quarter of the run, over which ``z_late`` (the z RMS
        error from the recorded samples) tells a lingering transient from the steady
        response to the disturbance."""
        return 0.75 * self.duration

    @classmethod
    def quick_config(cls) -> RealismConfig:
        """A run of seconds: 2 s runs, metrics from 1 s, one seed, two levels per factor."""
        return cls(seeds=1, duration=2.0, transient=1.0, save_every=20, quick=True)

    def base(self, scheme: str = "pid") -> Scenario:
        """The paper's scenario: the study's base (step reference, N = 100) under the sine
        disturbance on z, phi and theta, metrics over [transient, duration]."""
        study = StudyConfig(duration=self.duration)
        scn = study.base()
        metrics = dataclasses.replace(scn.metrics, window=(self.transient, self.duration))
        return scn.replace(scheme=scheme, disturbances=study.disturbance("sine", study.channels),
                           metrics=metrics, name=f"{scheme}|paper")  # fmt: skip


def build(base: Scenario, spec: dict[str, Any], seed: int = 0, name: str | None = None) -> Scenario:
    """``base`` with the changes of a level's ``spec`` and ``seed``."""
    kw: dict[str, Any] = {"seed": seed}
    if "sensors" in spec:
        kw["sensors"] = SensorConfig.from_dict(spec["sensors"])
    if "actuators" in spec:
        kw["actuators"] = ActuatorConfig.from_dict(spec["actuators"])
    if "wind" in spec:
        kw["wind"] = WindConfig.from_dict(spec["wind"])
    if "estimator" in spec:
        kw["estimator"] = EstimatorConfig.from_dict(spec["estimator"])
    if "vehicle" in spec:
        kw["vehicle"] = base.vehicle.replace(**spec["vehicle"])
    if "afc" in spec:
        kw["afc"] = dataclasses.replace(base.afc, **spec["afc"])
    if name is not None:
        kw["name"] = name
    return base.replace(**kw)


def stochastic(scn: Scenario) -> bool:
    """Whether the seed changes the run: sensor noise or a bias walk, or turbulence."""
    s = scn.sensors
    baro = s.barometer
    noisy = s.enabled and (
        any(a.noise_density > 0 or a.bias_walk > 0 for a in (s.accelerometer, s.gyroscope))
        or any(v > 0 for v in (s.pose.position_noise, s.pose.velocity_noise, s.pose.attitude_noise))
        or (baro is not None and (baro.noise > 0 or baro.bias_walk > 0))
    )
    return noisy or any(v > 0 for v in scn.wind.turbulence_parameters()[0])


@dataclass
class RealismResult:
    """The study's numbers: ``runs`` one row per run, ``table`` one row per (factor, level,
    scheme) with the seed statistics; ``timing`` in s."""

    config: RealismConfig
    factors: list[Factor]
    runs: pd.DataFrame
    table: pd.DataFrame
    timing: dict[str, float]
    n_runs: int
    groups: int


METRICS = ("z_rms", "z_ratio", "att_rms", "z_jerk", "z_late", "z_late_ratio", "x_rms", "y_rms",
           "tilt_max", "clipped", "saturated")  # fmt: skip
#: The metrics whose table rows also carry the lowest and the highest seed.
SPREAD = ("z_rms", "z_ratio", "att_rms", "z_jerk", "z_late", "z_late_ratio")


def _plan(cfg: RealismConfig, facs: list[Factor]) -> tuple[list[Scenario], list[dict], dict]:
    """The unique runs of the study (a setting shared by factors runs once), the rows that
    use them, and for each run the index of its undisturbed twin."""
    scns: list[Scenario] = []
    index: dict[tuple[str, str, int], int] = {}
    rows: list[dict] = []
    for scheme in SCHEMES:
        base = cfg.base(scheme)
        for f in facs:
            for li, lv in enumerate(f.levels):
                probe = build(base, lv.spec)
                seeds = range(1, cfg.seeds + 1) if stochastic(probe) else (0,)
                for seed in seeds:
                    key = (lv.key, scheme, seed)
                    if key not in index:
                        index[key] = len(scns)
                        scns.append(build(base, lv.spec, seed, f"{scheme}|{lv.key}|{seed}"))
                    rows.append({"factor": f.name, "level_index": li, "level": lv.label,
                                 "value": lv.value, "scheme": scheme, "seed": seed,
                                 "run": index[key]})  # fmt: skip
    twins = {}
    for i in range(len(scns)):
        twins[i] = len(scns)
        scns.append(scns[i].replace(disturbances=(), name=scns[i].name + "|undisturbed"))
    return scns, rows, twins


def _run_values(r, b: int, ref: int, cfg: RealismConfig) -> dict[str, Any]:
    m = r.metrics(b)
    out: dict[str, Any] = {"outcome": str(m["outcome"]), "clipped": m["clipped_rotor_samples"],
                           "saturated": int(r.saturation[b].sum())}  # fmt: skip
    if m.get("axes") is None:
        div = m.get("divergence") or {}
        none = {k: math.nan for k in METRICS if k not in ("clipped", "saturated")}
        out.update(divergence_time=div.get("time"), **none)
        return out
    w = m["window"]["axes"]
    n = int(r.n_valid[b])
    t = r.t[:n]
    sel = window_samples(t, (cfg.transient, cfg.duration))
    twin_ok = r.outcomes[ref] == "completed"  # else no attitude deviation (NaN)
    dev = r.state[b, :n][sel, 3:5] - r.state[ref, :n][sel, 3:5] if twin_ok else np.zeros(0)
    late = window_samples(t, (cfg.late, cfg.duration))
    e = r.reference[b, :n][late, 2] - r.state[b, :n][late, 2]
    out.update(
        divergence_time=None, z_rms=w["z"]["rms_error"], z_jerk=w["z"]["rms_jerk"],
        x_rms=w["x"]["rms_error"], y_rms=w["y"]["rms_error"],
        att_rms=float(np.sqrt(np.mean(dev * dev))) if dev.size else math.nan,
        z_late=float(np.sqrt(np.mean(e * e))) if e.size else math.nan,
        tilt_max=float(np.degrees(np.abs(r.state[b, :n][sel, 3:5]).max())) if sel.any()
        else math.nan,
    )  # fmt: skip
    return out


def _stats(runs: pd.DataFrame, facs: list[Factor]) -> pd.DataFrame:
    titles = {f.name: f.title for f in facs}
    settings = {(f.name, i): lv.key for f in facs for i, lv in enumerate(f.levels)}
    rows = []
    keys = ["factor", "level_index", "level", "value", "scheme"]
    for (fac, li, level, value, scheme), g in runs.groupby(keys, sort=False, dropna=False):
        ok = g[g.outcome == "completed"]
        row: dict[str, Any] = {"factor": fac, "factor_title": titles[fac], "level_index": li,
                               "level": level, "value": value, "paper_level": li == 0,
                               "scheme": scheme, "seeds": len(g),
                               "diverged_runs": int((g.outcome != "completed").sum())}  # fmt: skip
        row["diverged"] = "yes" if row["diverged_runs"] else "no"
        for col in METRICS:
            v = ok[col].to_numpy(dtype=float)
            v = v[np.isfinite(v)] if col.endswith("ratio") else v
            row[f"{col}_mean"] = float(v.mean()) if v.size else math.nan
            if col in SPREAD:
                row[f"{col}_min"] = float(v.min()) if v.size else math.nan
                row[f"{col}_max"] = float(v.max()) if v.size else math.nan
        row["settings"] = settings[fac, li]
        rows.append(row)
    return pd.DataFrame(rows)


def run_realism(
    config: RealismConfig | None = None, progress: Callable[[str], None] | None = None
) -> RealismResult:
    """Run the realism study (no files written; see
    :func:`quadafc.study.realism_report.write_realism`). Every run goes through one
    :func:`~quadafc.sim.engine.simulate` call; ``groups`` counts its (scheme, stages)
    groups, the loops a cold cache compiles."""
    cfg = config or RealismConfig()
    say = progress or (lambda _msg: None)
    facs = factors(cfg.quick)
    scns, rows, twins = _plan(cfg, facs)
    groups = len({(s.scheme, stages_for(s, make_controller(s.scheme))) for s in scns})
    say(f"simulating {len(scns)} runs as one batch ({groups} (scheme, stages) groups)")
    t0 = time.perf_counter()
    r = simulate(scns, save_every=cfg.save_every)
    t_sim = time.perf_counter() - t0
    say(f"simulated in {t_sim:.1f} s; computing the metrics")
    per_run = {b: _run_values(r, b, twin, cfg) for b, twin in twins.items()}
    runs = pd.DataFrame([{**row, **per_run[row["run"]]} for row in rows])
    pid = runs[runs.scheme == "pid"].set_index(["factor", "level_index", "seed"])
    key = pd.MultiIndex.from_frame(runs[["factor", "level_index", "seed"]])
    for col, ratio in (("z_rms", "z_ratio"), ("z_late", "z_late_ratio")):  # seed by seed
        runs[ratio] = runs[col].to_numpy() / pid[col].reindex(key).to_numpy()
    table = _stats(runs, facs)
    timing = {"simulate": t_sim, "total": time.perf_counter() - t0}
    return RealismResult(cfg, facs, runs, table, timing, len(scns), groups)


# -- the mechanisms, in numbers --------------------------------------------------------------


def residual(level: Level, ts: float, frequency: float = 1.0) -> float | None:
    """|1 - G(j 2 pi f)|: the part of a sine disturbance of ``frequency`` [Hz] that AFC
    leaves when its estimate reaches the plant through G: the sensors' extra delay and
    filter (T' goes through them with alpha', so the estimate is G times the disturbance),
    or a motor lag that T' (the actual force) does not see. The paper's one-sample delay
    is left out (it is in the paper's own figure). None for a level it does not describe."""
    w = 2 * math.pi * frequency
    spec = level.spec
    sens = spec.get("sensors", {})
    act = spec.get("actuators", {})
    if set(spec) == {"sensors"} and set(sens) - {"model"} <= {"accelerometer", "gyroscope"}:
        a = sens.get("accelerometer", {})
        if set(a) - {"latency", "filter_order", "cutoff_hz"}:
            return None
        z = np.exp(1j * w * ts)
        b0, b1, b2, a1, a2 = butter(a.get("filter_order", 0), a.get("cutoff_hz"), ts)
        h = (b0 + b1 / z + b2 / z**2) / (1 + a1 / z + a2 / z**2)
        g = h * np.exp(-1j * w * a.get("latency", 0.0))
        return float(abs(1 - g))
    if set(spec) == {"actuators"} and set(act) <= {"model", "tau"}:
        return float(abs(1 - 1 / (1 + 1j * w * act.get("tau", 0.0))))
    return None


def wind_forcing(drag: float, severity: str, altitude: float = 10.0) -> tuple[float, float]:
    """RMS force per unit mass [m/s^2] of the turbulence's drag, horizontal (each of x, y)
    and vertical: drag x sigma (the drag acts on the airspeed, so the wind adds drag x w)."""
    (su, _sv, sw), _ = low_altitude_turbulence(severity, altitude)
    return drag * su, drag * sw
