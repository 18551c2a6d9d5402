"""The pipeline: the stages one run's loop is made of, written once, run by both loops.

A :class:`Pipeline` names one scalar compiled kernel per *role* (the wind, the sensors,
the actuators, the motors, the disturbance signals, the wind's force on the plant, the
plant's derivative, the divergence tests, omega_r). Each role has one declared signature
(:data:`ROLES`): the parameters that are arrays of one lane, the scalars every lane of a
batch shares (``uniform``: the step ``k``, the time) and the scalars of each lane. Both
loops are generated from it:

- the scalar loop (:mod:`quadafc.sim._loop_template`) binds each role's kernel under the
  role's name and calls it, one lane after the other; its plant step (classical RK4 over
  the disturbance, the wind's force and the derivative) is written there once, in terms of
  those names;
- the lane loop (:mod:`quadafc.sim._lane_template`) runs :class:`~quadafc.sim._lanify.Lanifier`
  over the *same* kernels (the scalar loop module's bindings, the plant step included):
  every array parameter becomes rows of the chunk's structure-of-arrays buffer, so a
  stage added here, a disturbance kind added to the disturbance kernel or a sensor model
  of a user's own runs in lanes without a line of lane code.

The paper's ideal stages and the realistic ones (:mod:`quadafc.sim.stages`) are pipelines
like any other; :meth:`Pipeline.replace` swaps one role's kernel (a test's own disturbance
kind or sensor, a user's experiment).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from quadafc._layout import N_DIST_FIELDS
from quadafc.control.protocol import bind_source
from quadafc.errors import ConfigError
from quadafc.sim.stages import Stages

__all__ = ["ROLES", "Pipeline", "Role"]


@dataclass(frozen=True)
class Role:
    """One stage's place in the loop: the name both loops call it by and its signature.

    ``params`` are positional (a kernel may name them as it likes); ``arrays`` and
    ``uniform`` name some of them; the other parameters are scalars of each lane.
    ``returns``: the kernel returns a scalar the loop uses. ``shapes``: the widths of 2-D
    array parameters."""

    alias: str
    params: tuple[str, ...]
    arrays: tuple[str, ...]
    uniform: tuple[str, ...] = ()
    returns: bool = False
    shapes: dict[str, int] = field(default_factory=dict)
    doc: str = ""


#: Every role, in the order a plant step meets them.
ROLES: dict[str, Role] = {
    "disturbance": Role(
        "disturbance_at", ("table", "n", "t", "out"), ("table", "out"), ("t",),
        shapes={"table": N_DIST_FIELDS},
        doc="the disturbance signals at t (the n first rows of table) into out (6)",
    ),
    "wind": Role(
        "wind_step", ("wp", "ws", "k", "t", "vp", "d", "dtot", "aux"),
        ("wp", "ws", "vp", "d", "dtot", "aux"), ("k", "t"),
        doc="every plant step: advances the wind to step k; dtot (6) the total disturbance",
    ),
    "wind_force": Role(
        "wind_force", ("ws", "vp", "d", "dtot"), ("ws", "vp", "d", "dtot"),
        doc="at each evaluation of the plant: dtot = d + the held wind's force",
    ),
    "sensors": Role(
        "sensor_step",
        ("sp", "ss", "as_", "c", "t", "ts", "s", "u", "wr", "vp", "d", "meas", "scratch", "aux"),
        ("sp", "ss", "as_", "s", "u", "vp", "d", "meas", "scratch", "aux"), ("c", "t", "ts"),
        doc="every control sample c: the measurement record meas from the true state s",
    ),
    "estimator": Role(
        "estimator_step", ("ep", "es", "sp", "saux", "c", "t", "ts", "s", "meas", "aux"),
        ("ep", "es", "sp", "saux", "s", "meas", "aux"), ("c", "t", "ts"),
        doc="every control sample, after the sensors: the state estimate into meas, from "
        "the readings (saux, the sensors' recorded columns) and the pose in meas; the true "
        "state s only for recording the estimate's consistency (NEES)",
    ),
    "actuators": Role(
        "actuator_step", ("ap", "as_", "u_cmd", "ts", "u", "w2", "vp", "aux"),
        ("ap", "as_", "u_cmd", "u", "w2", "vp", "aux"), ("ts",), returns=True,
        doc="every control sample: the command into u and w2 (or the motors' commands); "
        "returns the rotors clipped",
    ),
    "motors": Role(
        "motor_step", ("ap", "as_", "u", "w2", "vp", "wr"), ("ap", "as_", "u", "w2", "vp"),
        returns=True, doc="every plant step: advances the motors; returns omega_r",
    ),
    "derivative": Role(
        "derivative", ("s", "u1", "u2", "u3", "u4", "omega_r", "vp", "d", "out"),
        ("s", "vp", "d", "out"), doc="the plant's state derivative (12) into out",
    ),
    "bad_accel": Role(
        "bad_accel", ("f",), ("f",), returns=True,
        doc="whether the accelerations of a derivative are non-finite (divergence)",
    ),
    "diverged": Role(
        "diverged", ("s", "bounds"), ("s", "bounds"), returns=True,
        doc="whether the state left the divergence bounds (3)",
    ),
    "omega_r": Role("omega_r", ("w2",), ("w2",), returns=True,
                    doc="the relative rotor speed of squared speeds w2 (eq. 16)"),
}  # fmt: skip


def _defaults(stages: Stages) -> dict[str, Any]:
    from quadafc.model import dynamics
    from quadafc.signals import disturbances
    from quadafc.sim import kernels
    from quadafc.sim import stages as st

    out = {role: getattr(st, name) for role, name in stages.kernels().items()}
    out.update(
        disturbance=disturbances._disturbance_at, derivative=dynamics._derivative,
        bad_accel=kernels._bad_accel, diverged=kernels._diverged,
        omega_r=dynamics._relative_rotor_speed,
    )  # fmt: skip
    return out


@dataclass(frozen=True)
class Pipeline:
    """The kernels of one loop, by role (:data:`ROLES`), and the stage choice they came
    from (which decides the stage arrays and the recorded columns)."""

    stages: Stages = field(default_factory=Stages)
    kernels: tuple[tuple[str, Any], ...] = ()

    @classmethod
    def of(cls, stages: Stages) -> Pipeline:
        """The package's pipeline for ``stages``."""
        return cls(stages, tuple(sorted(_defaults(stages).items())))

    def replace(self, **kernels: Any) -> Pipeline:
        """This pipeline with the kernels of some roles replaced (``sensors=my_sensor``)."""
        unknown = sorted(set(kernels) - set(ROLES))
        if unknown:
            raise ConfigError("pipeline", unknown, "roles among " + ", ".join(ROLES))
        for role, fn in kernels.items():
            n = len(ROLES[role].params)
            got = getattr(getattr(fn, "py_func", fn), "__code__", None)
            if got is None or got.co_argcount != n:
                raise ConfigError(f"pipeline.{role}", getattr(fn, "__name__", fn),
                                  f"a kernel of {n} positional parameters "
                                  f"({', '.join(ROLES[role].params)})")  # fmt: skip
        return dataclasses.replace(self, kernels=tuple(sorted({**dict(self.kernels),
                                                               **kernels}.items())))  # fmt: skip

    @property
    def custom(self) -> bool:
        """Whether a role's kernel is not the package's own for these stages."""
        return dict(self.kernels) != _defaults(self.stages)

    def bindings(self) -> tuple[list[str], list[Any], dict[str, Any]]:
        """Source lines binding every role's kernel under its name in a generated loop, the
        modules they come from and the globals to inject (kernels without an import path)."""
        lines: list[str] = []
        roots: list[Any] = []
        injected: dict[str, Any] = {}
        for role, fn in self.kernels:
            line, r, inj = bind_source(_current(fn), ROLES[role].alias)
            lines.append(line.rstrip("\n"))
            roots += r
            injected.update(inj)
        return lines, roots, injected


def _current(fn: Any) -> Any:
    """The object a module holds for kernel ``fn`` now (its dispatcher after
    :func:`quadafc._jit.materialize`), so that import references resolve."""
    import sys

    py = getattr(fn, "py_func", fn)
    mod = sys.modules.get(getattr(py, "__module__", ""), None)
    held = getattr(mod, getattr(py, "__name__", ""), None) if mod is not None else None
    return held if getattr(held, "py_func", held) is py else fn
