"""The compiled loop of one controller: generated from :mod:`quadafc.sim._loop_template`,
cached on disk, advanced in segments.

:class:`Simulation` holds a batch's full state (plant, controller, stage states, online
metric accumulators, outcome) and advances it by any number of steps; ``advance(n1)``
then ``advance(n2)`` equals ``advance(n1 + n2)`` to the bit. It is what ``simulate`` runs in
one segment, and what a Gymnasium environment or trial-to-trial learning steps through.
"""

from __future__ import annotations

import functools
import inspect
import itertools
import logging
import math
import os
import pickle
import sys
import tempfile
import threading
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from quadafc._jit import JIT, KERNEL, compile_for, is_compiled, load_module, options_source
from quadafc._layout import N_DIST_FIELDS, N_STATE
from quadafc.analysis.metrics import MetricsConfig
from quadafc.analysis.online import N_CFG, init_accumulators
from quadafc.control.protocol import (
    bind_source,
    check_step,
    compile_options,
    controller_name,
    step_function,
)
from quadafc.control.schemes import CascadeScheme
from quadafc.errors import ConfigError
from quadafc.model.actuators import AS_SAT, initial_forces
from quadafc.signals.disturbances import pack as pack_disturbances
from quadafc.sim.loop_record import LoopRecord
from quadafc.sim.pipeline import ROLES, Pipeline
from quadafc.sim.result import SimulationResult, empty_series, inertia_columns, outcomes_from
from quadafc.sim.stages import Stages, aux_blocks, fixed_widths, pack_stages, stages_for

__all__ = ["KERNELS", "LANE_MIN_BATCH", "LANE_WIDTH", "Simulation", "lane_module", "loop_module"]

_TEMPLATE = Path(__file__).with_name("_loop_template.py")
_LANE_TEMPLATE = Path(__file__).with_name("_lane_template.py")
_STAGES_TEMPLATE = Path(__file__).with_name("_lane_stages_template.py")

#: Lanes per chunk of the lane kernel (measured in benchmarks/bench_engine.py: 4, 8, 16).
LANE_WIDTH = 8
#: Smallest batch of one controller the lane kernel runs (any stages); smaller batches
#: run the scalar loop (docs/performance.md has the measurement behind it).
LANE_MIN_BATCH = 16
KERNELS = ("auto", "scalar", "lanes")
_ANNOUNCED: set[str] = set()
_LOCK = threading.Lock()


@functools.cache
def _template_text(path: Path = _TEMPLATE) -> str:
    return path.read_text()


def _pipeline(stages: Stages | Pipeline | None, controller: Any) -> Pipeline:
    if isinstance(stages, Pipeline):
        return stages
    if stages is None:
        needs_accel = bool(getattr(controller, "needs_accel", True))
        stages = Stages("ideal" if needs_accel else "ideal_no_accel")
    return Pipeline.of(stages)


def loop_source(
    controller: Any, stages: Stages | Pipeline | None = None
) -> tuple[str, list[Any], dict[str, Any]]:
    """The generated loop's text for ``controller`` with ``stages`` (a :class:`Pipeline`,
    or the package's pipeline of a stage choice; the paper's when None), its root modules
    and injected globals."""
    pipeline = _pipeline(stages, controller)
    fn = step_function(controller)
    bind, roots, injected = bind_source(fn, "ctl_step", compile_options(controller))
    lines, proots, pinjected = pipeline.bindings()
    needs_accel = bool(getattr(controller, "needs_accel", True))
    header = [
        bind.rstrip("\n"),
        *lines,
        *_OPTIONS,
        f"NEEDS_ACCEL = {needs_accel}",
        "AUX_ACTUATORS, AUX_SENSORS, AUX_ESTIMATOR, AUX_WIND = "
        + ", ".join(str(v) for v in aux_blocks(pipeline.stages)),
    ]
    if isinstance(controller, CascadeScheme):
        header.append(f"from {controller.module().__name__} import evaluate as ctl_evaluate")
    else:
        header.append("ctl_evaluate = None")
    text = _splice(_template_text(), header)
    text = f"# Generated loop for {_kernel_name(controller)!r}; do not edit.\n" + text
    return text, [*roots, *proots], {**injected, **pinjected}


#: The generated loops' compile options, from the package's (quadafc._jit): the one source.
_OPTIONS = (
    '_CACHE = globals().get("_CACHE", True)',
    f"_KERNEL = dict({options_source(KERNEL)})",
    f"_JIT = dict({options_source(JIT)})",
)


def _splice(text: str, header: list[str]) -> str:
    """A template's text with its block between the ``stages`` markers replaced."""
    a = text.index("# <stages>")
    b = text.index("# </stages>")
    block = "# <stages>\nimport inspect as _inspect\n" + "\n".join(header) + "\n"
    return text[:a] + block + text[b:]


def _kernel_name(controller: Any) -> str:
    """The name generated loops carry: the controller's ``kernel_name`` when it has one
    (controllers that share one step, as every C library's :func:`~quadafc.control.
    c_library.c_step`, then share one compiled loop), else its name."""
    name = getattr(controller, "kernel_name", None)
    return name if isinstance(name, str) and name else controller_name(controller)


def loop_module(controller: Any, stages: Stages | Pipeline | None = None) -> Any:
    """The generated, cached loop module for ``controller`` with ``stages`` (as in
    :func:`loop_source`)."""
    if isinstance(controller, CascadeScheme):
        controller.module()  # generate the scheme's step first, so the loop can import it
    pipeline = _pipeline(stages, controller)
    text, roots, injected = loop_source(controller, pipeline)
    stem = "loop_" + "".join(c if c.isalnum() else "_" for c in _kernel_name(controller))[:40]
    stem += pipeline.stages.tag + ("_custom" if pipeline.custom else "")
    return load_module(stem, text, roots, injected=injected)


_LANE_OPTS = "cache=_CACHE, " + options_source(KERNEL)  # the package kernels' own options


def _role_args(fn: Any, role: str) -> dict[str, Any]:
    """The :meth:`Lanifier.top` arguments of ``fn`` in ``role``: its own parameter names at
    the role's array, uniform and 2-D positions."""
    r = ROLES[role]
    names = tuple(inspect.signature(getattr(fn, "py_func", fn)).parameters)
    if len(names) != len(r.params):
        raise ConfigError(f"pipeline.{role}", getattr(fn, "__name__", fn),
                          f"a kernel of {len(r.params)} parameters "
                          f"({', '.join(r.params)})")  # fmt: skip
    pick = dict(zip(r.params, names, strict=True))
    return {"arrays": tuple(pick[p] for p in r.arrays),
            "uniform": tuple(pick[p] for p in r.uniform),
            "shapes": {pick[p]: n for p, n in r.shapes.items()}}  # fmt: skip


#: The lane kernels written from the scalar loop module: (its name, role or None, the
#: Lanifier.top arguments of a non-role kernel).
_LANE_STAGES = (
    ("wind_step", "wind_lanes", "wind"),
    ("sensor_step", "sensor_lanes", "sensors"),
    ("estimator_step", "estimator_lanes", "estimator"),
    ("actuator_step", "actuator_lanes", "actuators"),
    ("motor_step", "motor_lanes", "motors"),
    ("omega_r", "omega_r_lanes", "omega_r"),
    ("derivative", "derivative_lanes", "derivative"),
    ("bad_accel", "bad_accel_lanes", "bad_accel"),
    ("diverged", "diverged_lanes", "diverged"),
)


def lane_stage_source(
    loop: Any, width: int = LANE_WIDTH, stages: Stages | None = None
) -> tuple[str, list[Any]]:
    """The generated text of the lane stages of the scalar loop module ``loop`` (its stage
    kernels, plant step and signals, and the online metrics, rewritten for lanes) and its
    root modules. It depends on the pipeline and ``width`` only, never on the controller,
    so every controller's lane kernel imports the same module (compiled once)."""
    from quadafc.analysis import online
    from quadafc.sim._lanify import Lanifier, NotLaneable

    lz = Lanifier(shared={loop.disturbance_at: (3, 6, "Z_DSHARED")})
    for alias, name, role in _LANE_STAGES:
        kern = getattr(loop, alias)
        try:  # a lane loop per call: a call that keeps a loop holds back only itself
            lz.top(kern, name, options=_LANE_OPTS, distribute=True, **_role_args(kern, role))
        except NotLaneable:  # (a local crosses the calls)
            lz.top(kern, name, options=_LANE_OPTS, **_role_args(kern, role))
    plant = ("s", "u", "vp", "dist", "d", "k1", "k2", "k3", "k4", "tmp", "ws", "dtot")
    dist = {"dist": N_DIST_FIELDS}
    lz.top(loop.plant_step, "plant_lanes", plant, shapes=dist, uniform=("t", "t1", "dt"),
           options=_LANE_OPTS, distribute=True)  # fmt: skip
    lz.top(loop.signals_at, "signals_lanes", ("dist", "d"), shapes=dist, uniform=("t",),
           options=_LANE_OPTS, distribute=True)  # fmt: skip
    lz.top(online.accumulate, "accumulate_lanes", ("acc", "ycfg", "g", "s", "ref", "accel"),
           shapes={"acc": online.N_ACC, "ycfg": 2}, uniform=("k", "dt"),
           options=_LANE_OPTS)  # fmt: skip
    header = [
        *_OPTIONS,
        f"W = {int(width)}",
        "N_SPW, N_APW, N_ASW, N_WSW, N_EPW, N_ESW, N_AUXW = "
        + ", ".join(str(int(v)) for v in fixed_widths(stages or Stages())),
        "AUX_ACTUATORS, AUX_SENSORS, AUX_ESTIMATOR, AUX_WIND = "
        + ", ".join(str(v) for v in aux_blocks(stages or Stages())),
        lz.source(inline=True),
    ]
    text = _splice(_template_text(_STAGES_TEMPLATE), header)
    return "# Generated lane stages; do not edit.\n" + text, [online]


def lane_source(
    controller: Any,
    loop: Any,
    width: int = LANE_WIDTH,
    sizes: tuple[int, int] | None = None,
    stages: Stages | None = None,
    stage_module: str = "quadafc.sim._lane_stages_template",
) -> tuple[str, list[Any], dict[str, Any]]:
    """The generated lane kernel's text for ``controller`` and its scalar loop module
    ``loop``, its root modules and injected globals; it imports its stages from the
    module named ``stage_module`` (:func:`lane_stage_source`'s). With ``sizes`` (the
    controller's parameter and state lengths) the controller's step is rewritten for
    lanes when :mod:`quadafc.sim._lanify` can, else (or without ``sizes``) it is called
    per lane. ``stages`` (the loop's; the paper's when None) decide the widths of the stage
    arrays laid out at constant rows."""
    from quadafc.sim._lanify import Lanifier, NotLaneable

    fn = step_function(controller)
    bind, roots, injected = bind_source(fn, "ctl_step", compile_options(controller))
    lz = Lanifier()
    lane_ctl = False
    if sizes is not None and not injected:
        try:
            lz.top(fn, "ctl_lanes", ("p", "x", "meas", "ref", "u"), options=_LANE_OPTS,
                   loop_free=True)  # fmt: skip
            lane_ctl = True
        except NotLaneable as e:
            logging.getLogger(__name__).debug("controller called per lane: %s", e)
    np_, nx = sizes if lane_ctl and sizes is not None else (0, 0)
    header = [
        bind.rstrip("\n"),
        f"from {stage_module} import *  # noqa: F403",
        *_OPTIONS,
        f"LANE_CTL = {lane_ctl}",
        f"NP = {int(np_)}",
        f"NX = {int(nx)}",
        lz.source(inline=True) if lane_ctl else "",
    ]
    text = _splice(_template_text(_LANE_TEMPLATE), header)
    text = f"# Generated lane kernel for {_kernel_name(controller)!r}; do not edit.\n" + text
    return text, [*roots, loop], injected


_LANE_TEXT: dict[tuple, tuple[str, list[Any], dict[str, Any]]] = {}


def lane_stage_module(loop: Any, pipeline: Pipeline, width: int = LANE_WIDTH) -> Any:
    """The generated, cached lane stages of ``pipeline`` (``loop``, a scalar loop module of
    it, supplies the stage kernels)."""
    key = ("stages", loop.__name__, int(width))
    with _LOCK:
        cached = _LANE_TEXT.get(key)
    if cached is None:
        text, roots = lane_stage_source(loop, width, pipeline.stages)
        cached = (text, roots, {})
        with _LOCK:
            _LANE_TEXT[key] = cached
    text, roots, _ = cached
    tag = pipeline.stages.tag + ("_custom" if pipeline.custom else "")
    return load_module(f"lanestages{tag}_w{int(width)}", text, roots)


def lane_module(
    controller: Any,
    stages: Stages | Pipeline | None = None,
    width: int = LANE_WIDTH,
    sizes: tuple[int, int] | None = None,
) -> Any:
    """The generated, cached lane kernel for ``controller`` with ``stages`` (as in
    :func:`loop_source`; ``sizes`` as in :func:`lane_source`)."""
    loop = loop_module(controller, stages)
    pipeline = _pipeline(stages, controller)
    staged = lane_stage_module(loop, pipeline, width)
    # The rewrite parses and rewrites the stages' and the controller's call trees (~0.1 s):
    # once per loop module, options and sizes in a process, not once per simulate() call.
    fn = step_function(controller)
    key = (loop.__name__, fn, repr(compile_options(controller)), int(width), sizes)
    with _LOCK:
        cached = _LANE_TEXT.get(key)
    if cached is None:
        cached = lane_source(controller, loop, width, sizes, pipeline.stages, staged.__name__)
        with _LOCK:
            _LANE_TEXT[key] = cached
    text, roots, injected = cached
    stem = "lanes_" + "".join(c if c.isalnum() else "_" for c in _kernel_name(controller))[:40]
    return load_module(f"{stem}{pipeline.stages.tag}_w{int(width)}", text,
                       [*roots, staged], injected=injected)  # fmt: skip


def kernel_choice() -> str:
    """``$QUADAFC_KERNEL`` (auto, scalar or lanes), default auto."""
    v = os.environ.get("QUADAFC_KERNEL", "auto").strip().lower() or "auto"
    if v not in KERNELS:
        raise ConfigError("QUADAFC_KERNEL", v, "one of " + ", ".join(KERNELS))
    return v


def _announce(mod: Any, name: str) -> None:
    key = mod.__name__
    with _LOCK:
        if key in _ANNOUNCED:
            return
        _ANNOUNCED.add(key)
    if not is_compiled(mod, "run_batch"):
        _note(f"compiling kernels for {name} (first run only)")


def _note(msg: str) -> None:
    """A note, not a warning: through the quadafc logger where logging is set up (the CLI:
    shown by default, silenced by --quiet), else straight to stderr, so a long first
    compile never looks like a hang."""
    log = logging.getLogger(__name__)
    if log.hasHandlers():
        log.info(msg)
    else:
        print(f"quadafc: {msg}", file=sys.stderr)


def threads() -> int:
    """Threads a batch is spread over: ``$QUADAFC_NUM_THREADS``, else ``$NUMBA_NUM_THREADS``,
    else the cores this process may use."""
    for var in ("QUADAFC_NUM_THREADS", "NUMBA_NUM_THREADS"):
        v = os.environ.get(var)
        if v and v.isdigit() and int(v) >= 1:
            return int(v)
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


_POOL: ThreadPoolExecutor | None = None
_POOL_KEY: tuple[int, int] = (0, 0)  # (threads, pid) the pool was made for


def _forget_pool() -> None:  # in a forked child the parent's threads do not exist
    global _POOL, _POOL_KEY
    _POOL, _POOL_KEY = None, (0, 0)


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_pool)


def _run_threaded(run: Any, batch: int, args: tuple, align: int = 1) -> None:
    """Run ``run(lo, hi, *args)`` over chunks of lanes on a thread pool (the kernel
    releases the GIL). Lanes are independent, so the split changes no result; four chunks
    per thread even out lanes that stop early. Chunk edges are multiples of ``align`` (the
    lane kernel's width, so no chunk but the last is padded)."""
    global _POOL, _POOL_KEY
    n = threads()
    if n == 1 or batch < 2:
        run(0, batch, *args)
        return
    with _LOCK:
        if _POOL is None or _POOL_KEY != (n, os.getpid()):
            if _POOL is not None and _POOL_KEY[1] == os.getpid():
                _POOL.shutdown(wait=False)
            _POOL = ThreadPoolExecutor(max_workers=n, thread_name_prefix="quadafc")
            _POOL_KEY = (n, os.getpid())
        pool = _POOL
    blocks = -(-batch // align)
    chunks = min(blocks, 4 * n)
    edges = [min(batch, align * (blocks * i // chunks)) for i in range(chunks + 1)]
    futures = [pool.submit(run, lo, hi, *args) for lo, hi in itertools.pairwise(edges) if hi > lo]
    for f in futures:
        f.result()


def _compile_main() -> None:
    """Entry of a compile worker (``python -c``): compile, and so cache on disk, the loops
    of the pickled ``[(controller, scenario, lanes), ...]`` on stdin (with ``lanes``, the
    lane kernel too)."""
    for ctrl, scenario, lanes in pickle.loads(sys.stdin.buffer.read()):
        # one control sample is enough to compile; default metrics (a window would lie
        # beyond so short a run)
        tiny = scenario.replace(duration=scenario.control_sample_time, metrics=MetricsConfig())
        Simulation([tiny], ctrl, kernel="scalar").advance(1, save_every=0)
        if lanes:
            Simulation([tiny] * LANE_MIN_BATCH, ctrl, kernel="lanes").advance(1, save_every=0)


def _lane_module_for(ctrl: Any, scn: Any) -> Any:
    """The lane kernel a batch of ``ctrl`` on scenarios like ``scn`` runs (its stages and
    sizes)."""
    params = np.asarray(ctrl.params(scn))
    sizes = (params.size, np.asarray(ctrl.init_state(scn)).size)
    return lane_module(ctrl, stages_for(scn, ctrl), sizes=_rewrite_sizes(ctrl, params, sizes))


def _rewrite_sizes(ctrl: Any, params: np.ndarray, sizes: tuple[int, int]) -> tuple[int, int] | None:
    """``sizes`` when the lane kernel may rewrite ``ctrl``'s step for lanes with parameter
    rows ``params``, None (call it per lane) when its ``lanes_ready`` says the rewrite's
    assumptions (:func:`quadafc._jit.lanes_assume`) fail for one of them."""
    ready = getattr(ctrl, "lanes_ready", None)
    return sizes if ready is None or ready(np.atleast_2d(params)) else None


def precompile(pairs: list[tuple[Any, ...]]) -> None:
    """Compile, in parallel worker processes, the loops of ``(controller, scenario)`` or
    ``(controller, scenario, lanes)`` entries that are not on disk yet (with ``lanes`` true,
    the lane kernel such a batch runs too), so a batch of several schemes pays about one
    compile per core instead of one per scheme. The workers are fresh interpreters
    (``python -c``, so a user's script is never re-run). Skipped, and the loops then compile
    in this process one after the other, for fewer than two missing loops, one thread, or
    controllers that cannot be pickled or imported by name."""
    import subprocess

    n = threads()
    if n < 2 or os.environ.get("QUADAFC_COMPILE_WORKER") or getattr(sys, "frozen", False):
        return  # (a frozen app's executable is the app itself, not a Python)
    if not sys.executable or not os.path.isfile(sys.executable):
        return
    todo = []
    announce = []
    for entry in pairs:
        ctrl, scn = entry[0], entry[1]
        mod = loop_module(ctrl, stages_for(scn, ctrl))
        lanes = bool(entry[2]) if len(entry) > 2 else False
        lanes = lanes and kernel_choice() != "scalar"
        lmod = _lane_module_for(ctrl, scn) if lanes else None
        need_lanes = lmod is not None and getattr(lmod, "__file__", None) is not None and (
            not is_compiled(lmod, "run_batch"))  # fmt: skip
        need = getattr(mod, "__file__", None) and not is_compiled(mod, "run_batch")
        if need or need_lanes:
            try:
                pickle.dumps((ctrl, scn))
            except Exception:  # an unpicklable controller compiles here instead
                continue
            todo.append((ctrl, scn, need_lanes))
            announce += [mod.__name__] + ([lmod.__name__] if lmod is not None else [])
    if len(todo) < 2:
        return
    k = min(n, len(todo))
    names = ", ".join(controller_name(c) + stages_for(s, c).label for c, s, _ in todo)
    _note(f"compiling kernels for {names} in {k} processes (first run only)")
    log = logging.getLogger(__name__)
    with _LOCK:
        _ANNOUNCED.update(announce)
    env = {**os.environ, "QUADAFC_COMPILE_WORKER": "1", "QUADAFC_NUM_THREADS": "1",
           "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}  # fmt: skip
    code = "from quadafc.sim.loop import _compile_main; _compile_main()"
    procs = []
    try:
        for i in range(k):  # start every worker and hand it its share before waiting on any
            err = tempfile.TemporaryFile()
            proc = subprocess.Popen(
                [sys.executable, "-c", code],
                stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=err, env=env,
            )  # fmt: skip
            procs.append((proc, err))
            assert proc.stdin is not None
            proc.stdin.write(pickle.dumps(todo[i::k]))
            proc.stdin.close()
        for proc, err in procs:
            if proc.wait(timeout=1800) != 0:  # those loops compile here: slower, not wrong
                err.seek(0)
                log.debug("compile worker failed: %s", err.read().decode(errors="replace")[-500:])
    except (OSError, subprocess.SubprocessError) as e:
        log.debug("compile workers unavailable (%s); compiling here", e)
        for proc, _ in procs:
            proc.kill()
    finally:
        for _, err in procs:
            err.close()


def _numba_reason(e: Exception) -> str:
    """The informative line of a Numba typing or lowering error."""
    for line in str(e).splitlines():
        line = line.strip()
        if line and not line.startswith(("Failed in", "During:", "File ", "^", "raised from")):
            return line[:200]
    return type(e).__name__


class Plant:
    """The plant-side arrays of a batch: initial state, vehicle, disturbances, reference,
    divergence bounds (leading batch axis), and the shared timing."""

    def __init__(self, scenarios: list[Any]) -> None:
        first = scenarios[0]
        for i, s in enumerate(scenarios[1:], 1):
            for attr in ("dt", "n_steps", "control_every"):
                if getattr(s, attr) != getattr(first, attr):
                    raise ConfigError(
                        f"scenarios[{i}].{attr}", getattr(s, attr),
                        f"the same value as scenarios[0] ({getattr(first, attr)!r}) within a batch",
                    )  # fmt: skip
        b = len(scenarios)
        self.dt = first.dt
        self.n_steps = first.n_steps
        self.n_sub = first.control_every
        self.x0 = np.array([s.initial_state for s in scenarios], dtype=np.float64)
        self.vp = np.array([s.vehicle.as_array() for s in scenarios])
        tables = [pack_disturbances(s.disturbances) for s in scenarios]
        nmax = max(1, max(t.shape[0] for t in tables))
        self.dist = np.zeros((b, nmax, N_DIST_FIELDS))
        self.nd = np.zeros(b, dtype=np.int64)
        for i, t in enumerate(tables):
            self.dist[i, : t.shape[0]] = t
            self.nd[i] = t.shape[0]
        segs = [s.reference.segments([s.initial_state[k] for k in (0, 1, 2, 5)]) for s in scenarios]
        smax = max(x.shape[0] for x in segs)
        self.segs = np.zeros((b, smax, segs[0].shape[1]))
        self.nseg = np.zeros(b, dtype=np.int64)
        for i, x in enumerate(segs):
            self.segs[i, : x.shape[0]] = x
            self.nseg[i] = x.shape[0]
        self.bounds = np.array(
            [[math.radians(s.divergence.max_tilt_deg), s.divergence.max_position,
              s.divergence.max_rate] for s in scenarios]
        )  # fmt: skip

    def take(self, idx: np.ndarray) -> Plant:
        """The sub-batch of lanes ``idx``."""
        out = object.__new__(Plant)
        for k, v in vars(self).items():
            setattr(out, k, v[idx] if isinstance(v, np.ndarray) else v)
        return out


class Simulation:
    """A batch of scenarios sharing one compiled controller, advanced in segments.

    Parameters
    ----------
    scenarios : list of Scenario
        Same ``dt``, ``duration`` and ``control_dt``.
    controller : compiled controller
        Its ``params(scenario)`` and ``init_state(scenario)`` must have one length each for
        the whole batch.
    metrics : bool
        Accumulate the online step metrics (:mod:`quadafc.analysis.online`) as it runs.
    controllers : list of compiled controllers, optional
        One per lane, sharing ``controller``'s step (instances with other options, e.g.
        from a scenario's ``[controller]`` table): each lane's numbers come from its own.
    kernel : {"auto", "scalar", "lanes"}, optional
        The loop that runs the batch: the scalar loop (one lane after the other), the lane
        kernel (chunks of ``LANE_WIDTH`` lanes with every stage run across them), or
        ``"auto"``: lanes from ``LANE_MIN_BATCH`` lanes. Default ``$QUADAFC_KERNEL``, else
        auto. The two agree to roundoff, not to the bit (docs/performance.md).
    pipeline : Pipeline, optional
        The stages' kernels (:mod:`quadafc.sim.pipeline`); default the package's for the
        scenarios' sensors, actuators and wind. Both kernels are generated from it.
    """

    def __init__(
        self,
        scenarios: list[Any],
        controller: Any,
        metrics: bool = False,
        plant: Plant | None = None,
        controllers: list[Any] | None = None,
        kernel: str | None = None,
        pipeline: Pipeline | None = None,
    ) -> None:
        kernel = kernel_choice() if kernel is None else kernel
        if kernel not in KERNELS:
            raise ConfigError("kernel", kernel, "one of " + ", ".join(KERNELS))
        self.kernel = kernel
        self._lanes: Any = None
        self.scenarios = list(scenarios)
        self.controller = controller
        self.plant = plant or Plant(self.scenarios)
        b = len(self.scenarios)
        per_lane = controllers if controllers is not None else [controller] * b
        check_step(controller)
        params = [np.asarray(c.params(s), dtype=np.float64).ravel()
                  for c, s in zip(per_lane, self.scenarios, strict=True)]  # fmt: skip
        states = [np.asarray(c.init_state(s), dtype=np.float64).ravel()
                  for c, s in zip(per_lane, self.scenarios, strict=True)]  # fmt: skip
        name = controller_name(controller)
        for i in range(1, b):
            for what, v in (("params", params), ("init_state", states)):
                if v[i].shape != v[0].shape:
                    raise ConfigError(
                        f"{name}.{what}", f"length {v[i].size} for scenarios[{i}]",
                        f"one length for the whole batch ({v[0].size} for scenarios[0])",
                    )  # fmt: skip
        self.P = np.ascontiguousarray(np.array(params).reshape(b, -1))
        self.X = np.ascontiguousarray(np.array(states).reshape(b, -1))
        self.stages = stages_for(self.scenarios[0], controller)
        for i, s in enumerate(self.scenarios[1:], 1):
            if stages_for(s, controller) != self.stages:
                raise ConfigError(
                    f"scenarios[{i}]", s.name, "the sensors, actuators and wind models of "
                    "scenarios[0] within one Simulation (simulate() groups them itself)",
                )  # fmt: skip
        arrays = pack_stages(self.scenarios, self.stages)
        self.SP, self.SS, self.AP, self.AS, self.WP, self.WS, self.EP, self.ES = arrays[:8]
        self.aux_names = arrays.aux_names
        self.AUX = np.zeros((b, len(self.aux_names)))
        probes = dict(getattr(controller, "probes", {}) or {})
        self.probe_names = tuple(probes)
        self.inertia_cols = inertia_columns(controller, self.probe_names)
        self.probe_idx = np.array([int(v) for v in probes.values()], dtype=np.int64)
        if self.probe_idx.size and (self.probe_idx.min() < 0 or
                                    self.probe_idx.max() >= self.X.shape[1]):  # fmt: skip
            raise ConfigError("controller.probes", probes, f"state indices < {self.X.shape[1]}")
        if pipeline is not None and pipeline.stages != self.stages:
            raise ConfigError("pipeline", f"stages {tuple(pipeline.stages)}",
                              f"the scenarios' stages {tuple(self.stages)}")  # fmt: skip
        self.pipeline = pipeline or Pipeline.of(self.stages)
        self.module = loop_module(controller, self.pipeline)
        self.name = name
        self.k = 0
        self._mod = self.module
        n_carry = self.module.N_CARRY
        self.carry = np.zeros((b, n_carry))
        self.carry[:, :N_STATE] = self.plant.x0
        if self.stages.actuators == "rotors":  # the rotors' forces at t = 0
            m = self.module
            u, w2, wr = initial_forces(self.AP, self.AS, self.plant.vp)
            self.carry[:, m.CA_U : m.CA_U + 4] = u
            self.carry[:, m.CA_W2 : m.CA_W2 + 4] = w2
            self.carry[:, m.CA_WR] = wr
        self.do_metrics = metrics
        self.acc = init_accumulators(b)
        self.ycfg = np.zeros((b, 4, 2))
        self.gcfg = np.zeros((b, N_CFG))

    @property
    def uses_lanes(self) -> bool:
        """Whether :meth:`advance` runs the lane kernel (see ``kernel``)."""
        if self.kernel == "auto":
            return self.P.shape[0] >= LANE_MIN_BATCH
        return self.kernel == "lanes"

    @property
    def n_steps(self) -> int:
        return self.plant.n_steps

    @property
    def done(self) -> bool:
        """True once every step of the run has been taken."""
        return self.k > self.plant.n_steps

    def advance(self, n: int | None = None, save_every: int = 1) -> dict[str, Any]:
        """Take ``n`` more loop iterations (all remaining ones when None); record every
        ``save_every``-th global step (0: record nothing). Returns the recorded arrays of
        this segment with their global step indices."""
        p = self.plant
        total = p.n_steps + 1
        k0 = self.k
        k1 = total if n is None else min(total, k0 + int(n))
        b = self.P.shape[0]
        if save_every > 0:
            j0 = -(-k0 // save_every)
            j1 = -(-k1 // save_every)
            nrec = max(0, j1 - j0)
        else:
            j0, nrec = 0, 0
        alloc = max(nrec, 1)
        out = empty_series(b, alloc, self.probe_idx.size, len(self.aux_names))
        del out["inertia"]  # derived from the probes by whoever assembles a result
        n_valid = np.zeros(b, dtype=np.int64)
        mod, align = self.module, 1
        if self.uses_lanes:
            if self._lanes is None:
                sizes = _rewrite_sizes(self.controller, self.P, (self.P.shape[1], self.X.shape[1]))
                self._lanes = lane_module(self.controller, self.pipeline, sizes=sizes)
            mod, align = self._lanes, self._lanes.W
        _announce(mod, self.name + self.stages.label)
        args = (self.record(out, n_valid), k0, k1, save_every, self.do_metrics)
        try:
            compile_for(mod, "run_batch", (0, b, *args))  # once per machine, not per process
            _run_threaded(mod.run_batch, b, args, align)
        except Exception as e:
            if type(e).__module__.split(".")[0] != "numba":
                raise
            raise ConfigError(
                f"{self.name}.step",
                _numba_reason(e),
                "code Numba compiles in nopython mode, allocating no array (declare "
                "scratch as state slots) and writing U1..U4 into u",
            ) from None
        self.k = k1
        if nrec == 0:
            out = {k: v[:, :0] for k, v in out.items()}
        out["n_valid"] = n_valid
        out["steps"] = (np.arange(nrec) + j0) * save_every if save_every > 0 else np.zeros(0, int)
        return out

    def record(self, out: dict[str, np.ndarray], n_valid: np.ndarray) -> LoopRecord:
        """The loop's argument record: this batch's arrays, and ``out`` (arrays of
        :func:`~quadafc.sim.result.empty_series`) and ``n_valid`` for the outputs."""
        p = self.plant
        return LoopRecord(
            P=self.P, SP=self.SP, AP=self.AP, WP=self.WP, EP=self.EP, vp=p.vp, dist=p.dist,
            nd=p.nd,
            segs=p.segs, nseg=p.nseg, bounds=p.bounds, probe_idx=self.probe_idx,
            ycfg=self.ycfg, gcfg=self.gcfg, dt=float(p.dt), n_steps=int(p.n_steps),
            n_sub=int(p.n_sub), carry=self.carry, X=self.X, SS=self.SS, AS=self.AS,
            WS=self.WS, ES=self.ES, AUX=self.AUX, acc=self.acc, o_x=out["state"],
            o_ref=out["reference"], o_u=out["u"], o_w=out["rotor_speed"], o_acc=out["accel"],
            o_d=out["disturbance"], o_probe=out["probes"], o_aux=out["aux"], n_valid=n_valid,
        )  # fmt: skip

    def result(self, segments: list[dict[str, Any]], save_every: int = 1) -> SimulationResult:
        """A :class:`SimulationResult` from the segments :meth:`advance` returned (in order,
        from step 0, with the same ``save_every``)."""
        steps = np.concatenate([s["steps"] for s in segments]) if segments else np.zeros(0)
        if steps.size and not np.array_equal(steps, np.arange(steps.size) * save_every):
            raise ConfigError(
                "segments", f"steps {steps[:3].tolist()}...",
                f"the segments of one run from step 0, recorded with save_every={save_every}",
            )  # fmt: skip
        keys = ("state", "reference", "u", "rotor_speed", "accel", "disturbance", "probes", "aux")
        arrays = {k: np.concatenate([s[k] for s in segments], axis=1) for k in keys}
        n = arrays["state"].shape[1]
        arrays["inertia"] = np.zeros((*arrays["state"].shape[:2], 6))
        if self.inertia_cols is not None:
            arrays["inertia"] = arrays["probes"][:, :, self.inertia_cols]
        n_valid = np.sum([s["n_valid"] for s in segments], axis=0).astype(np.int64)
        t = np.arange(n, dtype=np.float64) * (save_every * self.plant.dt)
        outcomes, divs = outcomes_from(self.status, self.failure_time, self.failure_state)
        b = len(self.scenarios)
        return SimulationResult(t, arrays, n_valid, outcomes, divs, self.scenarios, "compiled",
                                self.clipped, [self.probe_names] * b, aux_names=[
                                    self.aux_names] * b, saturation=self.saturation)  # fmt: skip

    # -- state ---------------------------------------------------------------------------
    def snapshot(self) -> dict[str, np.ndarray | int]:
        """A copy of everything the loop needs to continue from here."""
        return {"k": self.k, "carry": self.carry.copy(), "X": self.X.copy(),
                "SS": self.SS.copy(), "AS": self.AS.copy(), "WS": self.WS.copy(),
                "ES": self.ES.copy(), "AUX": self.AUX.copy(), "acc": self.acc.copy()}  # fmt: skip

    def restore(self, snap: dict[str, Any]) -> None:
        """Continue from a :meth:`snapshot` (of this simulation)."""
        self.k = int(snap["k"])
        for key in ("carry", "X", "SS", "AS", "WS", "ES", "AUX", "acc"):
            getattr(self, key)[...] = snap[key]

    @property
    def state(self) -> np.ndarray:
        """Plant state of every lane now, (B, 12)."""
        m = self.module
        return self.carry[:, m.CA_S : m.CA_S + N_STATE].copy()

    @property
    def status(self) -> np.ndarray:
        return self.carry[:, self.module.CA_STATUS].astype(np.int64)

    @property
    def failure_time(self) -> np.ndarray:
        return self.carry[:, self.module.CA_TFAIL].copy()

    @property
    def failure_state(self) -> np.ndarray:
        m = self.module
        return self.carry[:, m.CA_BAD : m.CA_BAD + N_STATE].copy()

    @property
    def clipped(self) -> np.ndarray:
        return self.carry[:, self.module.CA_CLIP].astype(np.int64)

    @property
    def saturation(self) -> np.ndarray | None:
        """Per lane and rotor, the control samples the rotor spent at a speed limit (B, 4);
        None without the rotors actuator model."""
        if self.stages.actuators != "rotors":
            return None
        return self.AS[:, AS_SAT : AS_SAT + 4].astype(np.int64)
