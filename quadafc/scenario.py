"""A scenario: vehicle, controller, reference, disturbances, initial state and timing.

Scenarios are frozen dataclasses, loadable from TOML (``Scenario.from_toml``). Every key is
checked: an unknown key, a wrong type or an out-of-range value raises
:class:`~quadafc.errors.ConfigError` naming the field, the value and what is allowed.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
import threading
import warnings
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from quadafc import _toml
from quadafc._layout import R_P0, R_P1, STATE_NAMES
from quadafc.analysis.metrics import MetricsConfig
from quadafc.control._config import from_table
from quadafc.control.afc import AFCConfig
from quadafc.control.cascade import CascadePIDConfig
from quadafc.control.fuzzy_inertia import FuzzyInertiaConfig
from quadafc.control.learning import LearningConfig
from quadafc.control.registry import check_file_library, check_file_scheme, get_scheme
from quadafc.control.selftuning import SelfTuningConfig
from quadafc.errors import (
    ConfigError,
    ReferenceClippedWarning,
    require_choice,
    require_number,
    require_seed,
)
from quadafc.io import atomic_write, read_toml
from quadafc.model.actuators import ActuatorConfig
from quadafc.model.estimator import EstimatorConfig
from quadafc.model.params import VehicleParams
from quadafc.model.sensors import SensorConfig
from quadafc.signals.disturbances import Disturbance, Pulse, Sine, disturbance_from_dict
from quadafc.signals.references import Reference, StepReference, reference_from_dict
from quadafc.signals.wind import WindConfig

__all__ = ["DivergenceCriteria", "Scenario", "check_table", "load_table", "paper_disturbance"]


@functools.cache
def _default(cls: type) -> Any:
    """One default instance per settings class, shared by every scenario that keeps the
    defaults (the settings are frozen dataclasses)."""
    return cls()


_TABLES: dict[tuple[type, str], Any] = {}
_TABLES_LOCK = threading.Lock()


@dataclass(frozen=True)
class DivergenceCriteria:
    """When a run is declared diverged and stopped.

    Non-finite state always counts. Parameters: ``max_tilt_deg`` bound on |phi| and |theta|
    [deg] (default 90); ``max_position`` bound on |x|, |y|, |z| [m]; ``max_rate`` bound on
    the angular rates [rad/s].
    """

    max_tilt_deg: float = 90.0
    max_position: float = 1e4
    max_rate: float = 1e4

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = require_number(f"divergence.{f.name}", getattr(self, f.name), positive=True)
            object.__setattr__(self, f.name, v)


def paper_disturbance(
    kind: str, channels: tuple[str, ...] = ("z", "phi", "theta"), unit: str = "Hz"
) -> tuple:
    """The paper's two disturbances (section IV.A) on ``channels``.

    ``"sine"``: amplitude 1 at 1 ``unit`` ("Hz", as printed, or "rad/s", Simulink's field);
    ``"pulse"``: amplitude 1, period 2 s, width 30 %, delay 1 s; ``"none"``: no disturbance.
    """
    require_choice("disturbance", kind, ("none", "sine", "pulse"))
    if kind == "none":
        return ()
    if kind == "sine":
        return (Sine(amplitude=1.0, frequency=1.0, unit=unit, channels=channels),)
    return (Pulse(amplitude=1.0, period=2.0, width=30.0, start_time=1.0, channels=channels),)


@dataclass(frozen=True)
class Scenario:
    """One simulation case. The defaults are the paper's study without disturbance.

    Parameters
    ----------
    scheme : str
        Control scheme: a registered name (``quadafc schemes`` lists them), an installed
        entry point of the group ``quadafc.schemes``, or an import path
        ``"package.module:Class"``.
    controller : dict
        Options passed to the scheme's factory (the TOML ``[controller]`` table), e.g.
        ``{"kp": 4.0}`` for a user scheme ``MyPD(kp=4.0)``. The built-in schemes take none:
        their settings are the ``pid``, ``afc``, ... tables.
    vehicle : VehicleParams
    pid : CascadePIDConfig
    afc : AFCConfig
        Active force control (schemes ending in -afc, pid-ilafc, pid-flafc).
    learning : LearningConfig
        Iterative learning of the estimated inertia (pid-ilafc).
    fuzzy_inertia : FuzzyInertiaConfig
        Fuzzy estimated inertia (pid-flafc).
    self_tuning : SelfTuningConfig
        Fuzzy gain schedule (st-fpid, st-fpid-afc).
    reference : StepReference, PrefilteredStep, MinimumJerk, Waypoints, MinimumSnap, Circle
        or Lemniscate
        With a built-in scheme, a yaw reference beyond ``pid.attitude_limit_deg`` warns
        (:class:`~quadafc.errors.ReferenceClippedWarning`): the cascade clips psi_d to the
        limit, so psi cannot follow it.
    disturbances : tuple of Sine, Pulse, Step
        Summed per channel.
    initial_state : tuple of 12 floats
        Paper state order; from rest at the origin by default.
    duration : float, s
    dt : float, s
        Plant integration step (RK4).
    control_dt : float or None, s
        Controller sample time, an integer multiple of ``dt``; ``dt`` when None.
    divergence : DivergenceCriteria
    metrics : MetricsConfig
    name : str
    actuators : ActuatorConfig
        Rotor limits, motor lag, weak motors (``[actuators]``); ideal by default (the paper).
    sensors : SensorConfig
        IMU and pose sensor with noise, bias, filters and latency, and where AFC's alpha'
        and T' come from (``[sensors]``); ideal by default (the paper).
    wind : WindConfig
        Steady wind, Dryden turbulence and gusts acting through the drag (``[wind]``);
        none by default.
    estimator : EstimatorConfig
        The state estimator between the sensors and the controller (``[estimator]``):
        none by default (the controller reads the sensors).
    seed : int
        Seeds the sensor noise and the turbulence (``numpy.random.SeedSequence(seed)``): the
        same seed gives the same bits, alone or in any batch.
    """

    scheme: str = "pid"
    vehicle: VehicleParams = field(default_factory=partial(_default, VehicleParams))
    pid: CascadePIDConfig = field(default_factory=partial(_default, CascadePIDConfig))
    afc: AFCConfig = field(default_factory=partial(_default, AFCConfig))
    learning: LearningConfig = field(default_factory=partial(_default, LearningConfig))
    fuzzy_inertia: FuzzyInertiaConfig = field(default_factory=partial(_default, FuzzyInertiaConfig))
    self_tuning: SelfTuningConfig = field(default_factory=partial(_default, SelfTuningConfig))
    reference: Reference = field(default_factory=partial(_default, StepReference))
    disturbances: tuple[Disturbance, ...] = ()
    initial_state: tuple[float, ...] = (0.0,) * 12
    duration: float = 20.0
    dt: float = 1e-3
    control_dt: float | None = None
    divergence: DivergenceCriteria = field(default_factory=partial(_default, DivergenceCriteria))
    metrics: MetricsConfig = field(default_factory=partial(_default, MetricsConfig))
    name: str = "scenario"
    controller: dict[str, Any] = field(default_factory=dict)
    actuators: ActuatorConfig = field(default_factory=partial(_default, ActuatorConfig))
    sensors: SensorConfig = field(default_factory=partial(_default, SensorConfig))
    wind: WindConfig = field(default_factory=partial(_default, WindConfig))
    estimator: EstimatorConfig = field(default_factory=partial(_default, EstimatorConfig))
    seed: int = 0

    def __post_init__(self) -> None:
        _check_types(self)
        get_scheme(self.scheme)
        if not isinstance(self.controller, dict):
            raise ConfigError("controller", self.controller, "a table of scheme options")
        dt = require_number("dt", self.dt, positive=True)
        dur = require_number("duration", self.duration, positive=True)
        if dt > dur:
            raise ConfigError("dt", dt, f"a step no larger than duration ({dur:g} s)")
        steps = dur / dt
        if abs(steps - round(steps)) > 1e-6 * max(1.0, steps):
            raise ConfigError("duration", dur, f"an integer multiple of dt ({dt:g} s)")
        object.__setattr__(self, "dt", dt)
        object.__setattr__(self, "duration", dur)
        if self.metrics.window is not None and not self.metrics.window[0] < dur:
            raise ConfigError(
                "metrics.window", list(self.metrics.window),
                f"a window starting before the end of the run (duration {dur:g} s)",
            )  # fmt: skip
        if self.control_dt is not None:
            cdt = require_number("control_dt", self.control_dt, positive=True)
            ratio = cdt / dt
            if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-6 * ratio:
                raise ConfigError("control_dt", cdt, f"an integer multiple (>= 1) of dt ({dt:g} s)")
            object.__setattr__(self, "control_dt", cdt)
        x0 = self.initial_state
        if not isinstance(x0, (list, tuple)) or len(x0) != 12:
            raise ConfigError(
                "initial_state", x0, "12 numbers in the order " + ", ".join(STATE_NAMES)
            )
        x0 = tuple(
            require_number(f"initial_state.{n}", v) for n, v in zip(STATE_NAMES, x0, strict=True)
        )
        object.__setattr__(self, "initial_state", x0)
        object.__setattr__(self, "disturbances", tuple(self.disturbances))
        # The derivative filter must be stable at the control rate; fail here, not in the engine.
        self.pid.pack_loops(self.control_sample_time)
        object.__setattr__(self, "seed", require_seed("seed", self.seed))
        self.actuators.check(self.vehicle)
        self.sensors.check(self.control_sample_time)
        self.estimator.check(self.sensors, self.control_sample_time)
        _warn_if_yaw_clipped(self)

    @property
    def n_steps(self) -> int:
        """Number of plant steps, duration / dt."""
        return round(self.duration / self.dt)

    @property
    def control_every(self) -> int:
        """Plant steps per control sample."""
        return 1 if self.control_dt is None else round(self.control_dt / self.dt)

    @property
    def control_sample_time(self) -> float:
        return self.dt * self.control_every

    def replace(self, **changes: Any) -> Scenario:
        """Copy with some fields changed (validated); an unknown field is a
        :class:`ConfigError` naming it."""
        names = [f.name for f in dataclasses.fields(self)]
        for key, value in changes.items():
            if key not in names:
                raise ConfigError(key, value, "a Scenario field: " + ", ".join(names))
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The whole scenario as the mapping a TOML file parses to: every field, defaults
        included, so ``Scenario.from_dict(s.to_dict()) == s``.

        Lists stand for tuples; a field whose value is None (``control_dt``,
        ``pid.model_mass``, ...) is left out, as TOML has no null; the fuzzy-inertia system
        is written out whole (``[fuzzy_inertia.system]``: sets, rules, output range),
        wherever it was loaded from. ``controller`` is a copy of the options as given.
        """
        out: dict[str, Any] = {"name": self.name, "scheme": self.scheme,
                               "duration": self.duration, "dt": self.dt}  # fmt: skip
        if self.control_dt is not None:
            out["control_dt"] = self.control_dt
        out["initial_state"] = list(self.initial_state)
        for key in ("vehicle", "pid", "afc", "learning", "fuzzy_inertia", "self_tuning",
                    "reference"):  # fmt: skip
            out[key] = _table(getattr(self, key))
        out["disturbance"] = [_table(d) for d in self.disturbances]
        out["divergence"] = _table(self.divergence)
        out["metrics"] = _table(self.metrics)
        out["controller"] = copy.deepcopy(self.controller)
        out["seed"] = self.seed
        for key in ("actuators", "sensors", "wind", "estimator"):
            out[key] = _table(getattr(self, key))
        return out

    def to_toml(self, path: str | Path | None = None) -> str:
        """The scenario as TOML text that :meth:`from_toml` loads back to an equal scenario
        (see :meth:`to_dict` for what is written); also written to ``path`` if given
        (atomically). Raises :class:`ConfigError` naming the key if a ``controller`` option
        is not a value TOML can hold."""
        text = _toml.dumps(
            self.to_dict(), header="A quadafc scenario (Scenario.to_toml): every key, "
            "defaults included.\nLoad it with Scenario.from_toml or quadafc run."
        )  # fmt: skip
        if path is not None:
            atomic_write(path, lambda p: p.write_text(text, encoding="utf-8"))
        return text

    @classmethod
    def from_toml(cls, path: str | Path) -> Scenario:
        """Load a scenario file. See ``examples/default.toml`` for every key.

        The file is UTF-8 (a leading byte-order mark is ignored). A relative path in it
        (``fuzzy_inertia.fis``) is relative to the scenario file's folder, not to the
        working directory. Every problem is a :class:`ConfigError` naming the key and the
        path; no message quotes what a file holds.
        """
        p = Path(path)
        return cls.from_dict(load_table(p), name=p.stem)

    @classmethod
    def from_dict(cls, data: dict[str, Any], name: str = "scenario") -> Scenario:
        """Build from the mapping a TOML file parses to."""
        allowed = {
            "scheme", "name", "duration", "dt", "control_dt", "initial_state", "vehicle", "pid",
            "reference", "disturbance", "divergence", "metrics", "afc", "learning",
            "fuzzy_inertia", "self_tuning", "controller", "actuators", "sensors", "wind", "seed",
            "estimator",
        }  # fmt: skip
        for key in data:
            if key not in allowed:
                raise ConfigError(key, data[key], "a scenario key: " + ", ".join(sorted(allowed)))
        kw: dict[str, Any] = {"name": data.get("name", name)}
        for key in ("scheme", "duration", "dt", "control_dt", "seed"):
            if key in data:
                kw[key] = data[key]
        if "vehicle" in data:
            kw["vehicle"] = _from_table(VehicleParams, data["vehicle"])
        if "pid" in data:
            kw["pid"] = _from_table(CascadePIDConfig, data["pid"])
        for key, part in (
            ("afc", AFCConfig),
            ("learning", LearningConfig),
            ("fuzzy_inertia", FuzzyInertiaConfig),
            ("self_tuning", SelfTuningConfig),
        ):
            if key in data:
                kw[key] = _from_table(part, data[key])
        if "reference" in data:
            kw["reference"] = reference_from_dict(data["reference"])
        if "disturbance" in data:
            d = data["disturbance"]
            if not isinstance(d, list):
                raise ConfigError("disturbance", d, "an array of tables: [[disturbance]]")
            kw["disturbances"] = tuple(
                disturbance_from_dict(c, f"disturbance[{i}]") for i, c in enumerate(d)
            )
        if "initial_state" in data:
            kw["initial_state"] = _initial_state(data["initial_state"])
        if "divergence" in data:
            kw["divergence"] = from_table(DivergenceCriteria, data["divergence"], "divergence")
        if "metrics" in data:
            kw["metrics"] = MetricsConfig.from_dict(data["metrics"])
        if "controller" in data:
            kw["controller"] = data["controller"]
        for key, part in (("actuators", ActuatorConfig), ("sensors", SensorConfig),
                          ("wind", WindConfig), ("estimator", EstimatorConfig)):  # fmt: skip
            if key in data:
                kw[key] = _from_table(part, data[key])
        return cls(**kw)


def _from_table(part: type, data: Any) -> Any:
    """``part.from_dict(data)``, the same instance again for a table seen before: the
    settings are frozen, and a sweep builds every sample's scenario from the same base
    tables (validating them anew cost ~0.4 ms per scenario, 60 % of building one)."""
    key = (part, repr(data))
    with _TABLES_LOCK:
        hit = _TABLES.get(key)
    if hit is not None:
        return hit
    made = part.from_dict(data)
    with _TABLES_LOCK:
        if len(_TABLES) >= 512:
            _TABLES.clear()
        _TABLES[key] = made
    return made


def _table(obj: Any) -> Any:
    """A config object as TOML-ready data: a dataclass as a table of its fields (and its
    ``kind`` for references and disturbances), tuples as lists, None fields left out."""
    if hasattr(obj, "to_dict") and dataclasses.is_dataclass(obj):
        return obj.to_dict()
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        out = {"kind": obj.kind} if isinstance(getattr(type(obj), "kind", None), str) else {}
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            if v is not None:
                out[f.name] = _table(v)
        return out
    if isinstance(obj, dict):
        return {k: _table(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_table(v) for v in obj]
    return obj


def _warn_if_yaw_clipped(scn: Scenario) -> None:
    """Warn when the cascade's clip of psi_d to +-attitude_limit_deg (``thrust_and_attitude``)
    cuts the yaw reference: psi then settles at the limit, not at the reference. Every
    reference but min_snap moves monotonically between its segments' end points (circle and
    lemniscate hold psi constant), so they bound it; min_snap's pieces may overshoot, and it
    says its own peak (``psi_peak``). Only for the built-in schemes, which all use the
    cascade; a user scheme may not clip."""
    if get_scheme(scn.scheme).source != "built-in":
        return
    x0 = scn.initial_state
    segs = scn.reference.segments([x0[0], x0[1], x0[2], x0[5]])
    peak = float(np.abs(segs[:, [R_P0 + 3, R_P1 + 3]]).max())
    if hasattr(scn.reference, "psi_peak"):
        peak = max(peak, scn.reference.psi_peak())
    peak = math.degrees(peak)
    lim = scn.pid.attitude_limit_deg
    if peak > lim * (1 + 1e-9):
        warnings.warn(
            f"{scn.name}: the yaw reference (reference.psi, or initial_state.psi) reaches "
            f"{peak:.4g} deg, beyond pid.attitude_limit_deg = {lim:g} deg; the cascade clips "
            f"psi_d to +-{lim:g} deg, so psi settles at the limit (raise the limit or lower "
            "the reference)",
            ReferenceClippedWarning,
            stacklevel=4,  # past __post_init__ and the dataclass __init__: the caller's line
        )


def _check_types(scn: Scenario) -> None:
    """Each part is an object of its class: a table (dict) is for :meth:`Scenario.from_dict`."""
    parts = {
        "vehicle": VehicleParams, "pid": CascadePIDConfig, "afc": AFCConfig,
        "learning": LearningConfig, "fuzzy_inertia": FuzzyInertiaConfig,
        "self_tuning": SelfTuningConfig, "divergence": DivergenceCriteria,
        "metrics": MetricsConfig, "actuators": ActuatorConfig, "sensors": SensorConfig,
        "wind": WindConfig, "estimator": EstimatorConfig,
    }  # fmt: skip
    for name, cls in parts.items():
        v = getattr(scn, name)
        if not isinstance(v, cls):
            raise ConfigError(name, v, f"a {cls.__name__} (for a table of keys use "
                              "Scenario.from_dict or from_toml)")  # fmt: skip
    if not isinstance(scn.reference, Reference):
        raise ConfigError("reference", scn.reference, "a reference: StepReference, "
                          "PrefilteredStep, MinimumJerk, Waypoints, MinimumSnap, Circle or "
                          "Lemniscate")  # fmt: skip
    d = scn.disturbances
    if not isinstance(d, (list, tuple)) or not all(isinstance(x, Disturbance) for x in d):
        raise ConfigError("disturbances", d, "a tuple of Sine, Pulse or Step")
    if not isinstance(scn.name, str):
        raise ConfigError("name", scn.name, "a string")


def load_table(path: str | Path, field: str = "scenario") -> dict[str, Any]:
    """The table a scenario file holds, read with :func:`quadafc.io.read_toml` (every failure
    a :class:`ConfigError` naming ``field`` and the path) and passed through
    :func:`check_table`: relative paths in it are relative to the file's folder."""
    p = Path(path)
    data = read_toml(p, field, "TOML scenario file")
    check_table(data, p.parent, prefix="" if field == "scenario" else f"{field}.")
    return data


def check_table(data: dict[str, Any], base_dir: Path, *, prefix: str = "",
                from_file: bool = True) -> None:  # fmt: skip
    """Checks of a loaded scenario table that the parts' constructors would otherwise meet
    as Python errors, and its relative paths (``fuzzy_inertia.fis``) made relative to
    ``base_dir``, the folder of the file that holds the table (in place). ``from_file``: the
    table was read from a file, so an import-path ``scheme`` in it must be trusted
    (:func:`quadafc.control.registry.check_file_scheme`, checked before any import);
    ``prefix`` names the table in errors (``base.``)."""
    if from_file and "scheme" in data:
        check_file_scheme(data["scheme"], f"{prefix}scheme", base_dir)
    ctl = data.get("controller")
    if isinstance(ctl, dict) and isinstance(ctl.get("library"), str):
        # an exported C library (scheme "c", named here or in a sweep's schemes; loading it
        # runs its code): relative to the file, and, in a file, one under the file's own
        # folder unless allowed, as an import path is
        lib = Path(ctl["library"]).expanduser()
        lib = (lib if lib.is_absolute() else base_dir / lib).resolve()
        ctl["library"] = str(lib)
        if from_file:
            check_file_library(lib, f"{prefix}controller.library", base_dir)
    fi = data.get("fuzzy_inertia")
    if not isinstance(fi, dict):
        return
    fis = fi.get("fis")
    if fis is not None:
        if not isinstance(fis, str) or not fis:
            raise ConfigError("fuzzy_inertia.fis", fis, "the path of a .fis file")
        fp = Path(fis).expanduser()
        fi["fis"] = str(fp if fp.is_absolute() else base_dir / fp)
    rules = fi.get("rules")
    if rules is not None:
        ok = isinstance(rules, list) and rules and all(isinstance(r, list) for r in rules)
        if not ok or len({len(r) for r in rules}) != 1:
            want = "rows of equal length, e.g. [[2, 2, 1], [2, 1, 1], [1, 1, 0]]"
            raise ConfigError("fuzzy_inertia.rules", rules, want)
        for row in rules:
            for v in row:
                if isinstance(v, bool) or not isinstance(v, int):
                    raise ConfigError("fuzzy_inertia.rules", v, "output set indices 0, 1, 2 or -1")


def _initial_state(value: Any) -> tuple[float, ...]:
    if isinstance(value, list):
        return tuple(value)
    if not isinstance(value, dict):
        raise ConfigError("initial_state", value, "a table of state names or a list of 12 numbers")
    x0 = [0.0] * 12
    for k, v in value.items():
        if k not in STATE_NAMES:
            raise ConfigError(f"initial_state.{k}", v, "a state name: " + ", ".join(STATE_NAMES))
        x0[STATE_NAMES.index(k)] = v
    return tuple(x0)
