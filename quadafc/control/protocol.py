"""The compiled-controller protocol: your own controller inside the compiled loop.

A compiled controller is any object with

- ``step``: a ``@numba.njit`` function ``step(p, x, meas, ref, u) -> None`` that reads its
  parameters ``p`` (n_param,), its state ``x`` (n_state,, advanced in place), the
  measurement record ``meas`` and the reference record ``ref``
  (:mod:`quadafc.records`), and writes U1..U4 into ``u`` (4,). It must not
  allocate arrays inside (declare scratch as state slots instead) and must be defined at
  module level in an importable module (so its compiled loop is cached on disk);
- ``params(scenario) -> array (n_param,)``: its numbers for one scenario;
- ``init_state(scenario) -> array (n_state,)``: its state at t = 0.

Optional: ``name`` (str; shown in messages), ``probes`` (dict name -> state index,
recorded every saved sample into ``SimulationResult.probes``), ``inertia_probes`` (six of
those names, x ... psi, that hold an estimated inertia: also recorded as
``SimulationResult.inertia``) and ``needs_accel`` (bool,
default True: whether ``meas[M_ACC]`` must be filled, which costs one extra evaluation of
the model per control sample).

:class:`NumbaController` is a base class with those defaults. The built-in schemes are
compiled controllers of the same protocol (:class:`quadafc.control.schemes.CascadeScheme`),
registered through the same :func:`quadafc.control.registry.register_scheme`.
"""

from __future__ import annotations

import inspect
import sys
from typing import Any, Protocol, runtime_checkable

import numpy as np

from quadafc._jit import KERNEL, load_module, options_source
from quadafc.control.base import Observation
from quadafc.errors import ConfigError
from quadafc.records import M_ACC, M_STATE, M_T, M_TS, M_UPREV, N_MEAS, N_REF

__all__ = [
    "CompiledAdapter",
    "CompiledController",
    "NumbaController",
    "is_compiled_controller",
    "step_function",
]


@runtime_checkable
class CompiledController(Protocol):
    """What the compiled loop needs from a controller (see the module docstring)."""

    step: Any

    def params(self, scenario: Any) -> np.ndarray: ...

    def init_state(self, scenario: Any) -> np.ndarray: ...


class NumbaController:
    """Convenience base for compiled controllers: set ``step`` (an njit function) and
    ``state_size``, override :meth:`params`; ``init_state`` is zeros by default."""

    step: Any = None
    state_size: int = 0
    needs_accel: bool = True
    probes: dict[str, int] = {}  # noqa: RUF012 (read-only default)
    inertia_probes: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        return type(self).__name__

    def params(self, scenario: Any) -> np.ndarray:
        return np.zeros(0)

    def init_state(self, scenario: Any) -> np.ndarray:
        return np.zeros(self.state_size)

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


def step_function(ctrl: Any) -> Any:
    """The Numba dispatcher behind ``ctrl.step`` (class attribute, staticmethod or
    instance attribute)."""
    try:
        st = inspect.getattr_static(ctrl, "step")
    except AttributeError:
        st = None
    if isinstance(st, staticmethod):
        st = st.__func__
    elif isinstance(st, property):  # generated on demand (CascadeScheme)
        st = ctrl.step
    if st is None or not hasattr(st, "py_func"):
        raise ConfigError("controller.step", st, "a @numba.njit function step(p, x, meas, ref, u)")
    return st


def check_step(ctrl: Any) -> None:
    """Refuse, naming the field, a step whose signature cannot be the protocol's."""
    fn = step_function(ctrl)
    try:
        n = len(inspect.signature(fn.py_func).parameters)
    except (TypeError, ValueError):
        return
    if n != 5:
        raise ConfigError(
            f"{controller_name(ctrl)}.step", f"{n} arguments", "step(p, x, meas, ref, u)"
        )


def is_compiled_controller(obj: Any) -> bool:
    """True for objects following the compiled-controller protocol."""
    try:
        step_function(obj)
    except ConfigError:
        return False
    return callable(getattr(obj, "params", None)) and callable(getattr(obj, "init_state", None))


def controller_name(ctrl: Any) -> str:
    name = getattr(ctrl, "name", None)
    return name if isinstance(name, str) and name else type(ctrl).__name__


def import_reference(fn: Any) -> tuple[Any, str] | None:
    """``(module, dotted path)`` from which generated code can import ``fn``, or None when
    it cannot be imported by name (``__main__``, a closure, a notebook cell)."""
    py = getattr(fn, "py_func", fn)
    mod = sys.modules.get(py.__module__)
    qual = py.__qualname__
    if mod is None or mod.__name__ == "__main__" or "<locals>" in qual:
        return None
    if not getattr(mod, "__file__", None):
        return None
    obj: Any = mod
    for part in qual.split("."):
        obj = inspect.getattr_static(obj, part, None)
        if isinstance(obj, staticmethod):
            obj = obj.__func__
        if obj is None:
            return None
    return (mod, qual) if obj is fn else None


def compile_options(ctrl: Any) -> dict[str, Any] | None:
    """The Numba options a controller's step is compiled with inside the loop: the
    engine's own (:data:`quadafc._jit.KERNEL`: fastmath without nnan/ninf, no
    divide-by-zero checks, no Numba runtime, hence no allocation and no reference counting
    of array views, which otherwise cost several times the arithmetic), updated with the
    controller's optional ``compile_options`` dict. None for steps the package generated
    (already compiled with them)."""
    fn = step_function(ctrl)
    if (getattr(fn.py_func, "__module__", None) or "").split(".")[0] in (
        "quadafc",
        "quadafc_generated",
    ):
        return None
    extra = getattr(ctrl, "compile_options", None) or {}
    if not isinstance(extra, dict):
        raise ConfigError("controller.compile_options", extra, "a dict of Numba options")
    return {**KERNEL, **extra}


def bind_source(
    fn: Any, alias: str, options: dict[str, Any] | None = None
) -> tuple[str, list[Any], dict[str, Any]]:
    """Source lines that bind ``fn`` as ``alias`` in a generated module (compiled again
    from its Python source with ``options`` when given), the modules that source depends
    on, and globals to inject when it cannot be imported by name."""
    line, roots, injected = _bind(fn, alias)
    if options is not None:
        line += f"{alias} = numba.njit({options_source(options)})({alias}.py_func)\n"
    return line, roots, injected


def _bind(fn: Any, alias: str) -> tuple[str, list[Any], dict[str, Any]]:
    ref = import_reference(fn)
    if ref is None:
        return f"{alias} = _INJECTED[{alias!r}]\n", [sys.modules["__main__"]], {alias: fn}
    mod, qual = ref
    head, _, rest = qual.partition(".")
    line = f"from {mod.__name__} import {head} as _{alias}_root\n"
    path = f"_{alias}_root" + (f".{rest}" if rest else "")
    if rest:  # a staticmethod inside a class: fetch the function itself
        line += f"{alias} = _inspect.getattr_static(_{alias}_root, {rest!r})\n"
        line += f"{alias} = getattr({alias}, '__func__', {alias})\n"
    else:
        line += f"{alias} = {path}\n"
    return line, [mod], {}


_BATCH = """# Generated batch step for {name}; do not edit.
import inspect as _inspect
import numba
{bind}
_CACHE = globals().get("_CACHE", True)


@numba.njit(cache=_CACHE, {opts})
def step_batch(P, X, MEAS, REF, U):
    for b in range(P.shape[0]):
        ctl_step(P[b], X[b], MEAS[b], REF[b], U[b])
"""


def batch_step(ctrl: Any) -> Any:
    """A compiled ``step_batch(P, X, MEAS, REF, U)`` over a batch, for the Python engine."""
    fn = step_function(ctrl)
    bind, roots, injected = bind_source(fn, "ctl_step", compile_options(ctrl))
    source = _BATCH.format(name=repr(controller_name(ctrl)), bind=bind,
                           opts=options_source(KERNEL))  # fmt: skip
    mod = load_module("batch_" + _safe(controller_name(ctrl)), source, roots, injected=injected)
    return mod.step_batch


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in name)[:40]


class CompiledAdapter:
    """A compiled controller as a Python :class:`~quadafc.control.Controller`: the same
    kernel, stepped from Python (the Python engine, tests).

    ``scenario`` gives the parameters: one scenario for any batch size, or a list with one
    scenario per lane."""

    def __init__(self, controller: Any, scenario: Any, controllers: list | None = None) -> None:
        self.controller = controller
        scns = list(scenario) if isinstance(scenario, (list, tuple)) else [scenario]
        per_lane = controllers if controllers is not None else [controller] * len(scns)
        self.scenario = scns[0]
        self.control_dt = scns[0].control_sample_time
        self._p = np.array([np.asarray(c.params(s), dtype=np.float64)
                            for c, s in zip(per_lane, scns, strict=True)])  # fmt: skip
        self._x0 = np.array([np.asarray(c.init_state(s), dtype=np.float64)
                             for c, s in zip(per_lane, scns, strict=True)])  # fmt: skip
        self._step = batch_step(controller)

    def init(self, batch: int) -> np.ndarray:
        if self._x0.shape[0] == 1:
            return np.tile(self._x0, (batch, 1))
        return self._x0.copy()

    def params(self, batch: int) -> np.ndarray:
        if self._p.shape[0] == 1:
            return np.ascontiguousarray(np.broadcast_to(self._p, (batch, self._p.shape[1])))
        return self._p

    def step(self, state: np.ndarray, obs: Observation) -> tuple[np.ndarray, np.ndarray]:
        b = obs.state.shape[0]
        meas = np.zeros((b, N_MEAS))
        meas[:, M_T] = obs.t
        meas[:, M_TS] = obs.dt
        meas[:, M_STATE : M_STATE + 12] = obs.state
        meas[:, M_ACC : M_ACC + 6] = obs.accel
        meas[:, M_UPREV : M_UPREV + 4] = obs.u_prev
        ref = np.zeros((b, N_REF))
        ref[:, :4] = obs.reference
        if obs.reference_rates is not None:  # (B, 12), or (B, 8) without the jerks
            rates = np.asarray(obs.reference_rates)
            ref[:, 4 : 4 + rates.shape[1]] = rates
        new = np.array(state, dtype=np.float64, copy=True)
        u = np.zeros((b, 4))
        self._step(self.params(b), new, meas, ref, u)
        return u, new

    def __repr__(self) -> str:
        return f"CompiledAdapter({controller_name(self.controller)})"
