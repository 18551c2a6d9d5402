"""Run scenarios: the compiled batch engine (built-in and user compiled controllers), a
Python engine for pure-NumPy controllers, and a variable-step ``solve_ivp`` path (the
paper's ode45 setting) for validation."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Literal

import numpy as np

from quadafc._layout import N_STATE
from quadafc.analysis.online import N_CFG, finalize, finalize_window, run_config, supports
from quadafc.control.base import Controller, Observation
from quadafc.control.protocol import (
    CompiledAdapter,
    compile_options,
    controller_name,
    is_compiled_controller,
    step_function,
)
from quadafc.control.registry import make_controller
from quadafc.control.schemes import CascadeScheme
from quadafc.errors import ConfigError, SimulationDiverged
from quadafc.model.dynamics import _derivative_batch, rotor_speeds
from quadafc.records import N_MEAS, N_REF
from quadafc.scenario import Scenario
from quadafc.signals.references import evaluate as reference_at
from quadafc.sim import kernels
from quadafc.sim.loop import (
    KERNELS,
    LANE_MIN_BATCH,
    Plant,
    Simulation,
    loop_module,
    precompile,
)
from quadafc.sim.result import (
    SimulationResult,
    empty_series,
    inertia_columns,
    metrics_entries,
    outcomes_from,
)
from quadafc.sim.stages import aux_names, stages_for

__all__ = ["controller_for", "records_full_rate", "simulate", "simulate_metrics"]

Engine = Literal["compiled", "python", "ivp"]


def controller_for(scenario: Scenario) -> Any:
    """The controller of ``scenario``'s scheme, built with its ``[controller]`` options."""
    return make_controller(scenario.scheme, scenario.controller)


def _scenarios(scenarios: Any) -> list[Scenario]:
    if scenarios is None:
        return [Scenario()]
    if isinstance(scenarios, Scenario):
        return [scenarios]
    if isinstance(scenarios, (str, bytes)) or not isinstance(scenarios, Sequence):
        raise ConfigError(
            "scenarios", scenarios, "a Scenario or a sequence of Scenario (Scenario.from_toml)"
        )
    out = list(scenarios)
    if not out:
        raise ConfigError("scenarios", out, "at least one Scenario")
    for i, s in enumerate(out):
        if not isinstance(s, Scenario):
            raise ConfigError(f"scenarios[{i}]", s, "a Scenario")
    return out


def _group_key(ctrl: Any) -> Any:
    """Lanes whose controllers share one compiled loop run together: the same composition
    for the built-in schemes; for others the same step function compiled the same way (so
    a registered scheme built once per scenario, with other options, is still one batch)."""
    if isinstance(ctrl, CascadeScheme):
        return ("cascade", ctrl.gains, ctrl.afc, ctrl.inertia)
    if not is_compiled_controller(ctrl):
        return ("python", id(ctrl))
    probes = tuple((getattr(ctrl, "probes", {}) or {}).items())
    return ("user", id(step_function(ctrl)), bool(getattr(ctrl, "needs_accel", True)),
            repr(compile_options(ctrl)), probes, type(ctrl))  # fmt: skip


def simulate(
    scenarios: Scenario | Sequence[Scenario] | None = None,
    *,
    controller: Any = None,
    engine: Engine | None = None,
    save_every: int = 1,
    raise_on_divergence: bool = False,
    metrics: bool = True,
    kernel: str | None = None,
) -> SimulationResult:
    """Simulate one scenario or a batch of them.

    Parameters
    ----------
    scenarios : Scenario or sequence of Scenario, optional
        The paper's default scenario when None. A batch must share ``dt``, ``duration`` and
        ``control_dt``; everything else, the scheme included, may differ per scenario.
    controller : compiled controller or Controller, optional
        Used for every scenario instead of its ``scheme``. A compiled controller
        (:mod:`quadafc.control.protocol`) runs in the compiled loop; a Python
        :class:`~quadafc.control.Controller` in the Python engine.
    engine : {"compiled", "python", "ivp"}, optional
        ``"compiled"`` (default for compiled controllers): Numba loop, fixed-step RK4 at
        ``dt``. ``"python"``: the same plant kernels driven step by step from Python, any
        controller. ``"ivp"``: ``scipy.integrate.solve_ivp(method="RK45", rtol=1e-3)`` on
        the continuous-time closed loop of scheme ``pid`` -- for validation.
    save_every : int
        Record every n-th plant step (>= 1). Metrics do not depend on it: they are computed
        at every plant step (docs/metrics.md). The compiled engine accumulates them in its
        loop; the Python and ivp engines, and metric settings the accumulators do not cover
        (:func:`~quadafc.analysis.online.supports`: ``final_value = "last"``, a jerk method
        other than ``"backward"``, a jerk filter), record every step, compute the metrics
        from that and keep every n-th sample (memory while running as with
        ``save_every = 1``; :func:`records_full_rate` says when).
    raise_on_divergence : bool
        Raise :class:`~quadafc.errors.SimulationDiverged` instead of returning a result
        whose outcome says ``diverged``.
    metrics : bool
        Compute the metrics at every plant step (default). False saves their cost (about
        5-10 % of a compiled run at B = 1, a few % in large batches: docs/metrics.md) and
        the full-rate recording some settings need; ``result.metrics(b)`` then computes
        them from the recorded series, which it refuses unless ``save_every = 1``.
    kernel : {"auto", "scalar", "lanes"}, optional
        The compiled engine's loop (:class:`~quadafc.sim.loop.Simulation`): ``"auto"``
        (default, or ``$QUADAFC_KERNEL``) runs groups of at least
        :data:`~quadafc.sim.loop.LANE_MIN_BATCH` lanes (any stages) in the lane kernel
        (every stage run across chunks of scenarios) and the rest in the scalar loop; the
        two agree to roundoff, not to the bit (docs/performance.md), so ``"scalar"`` gives
        results independent of the batch's size and makeup.

    Returns
    -------
    SimulationResult
    """
    scenarios = _scenarios(scenarios)
    save_every = _check_save_every(save_every)
    if engine is not None and engine not in ("compiled", "python", "ivp"):
        raise ConfigError("engine", engine, "one of 'compiled', 'python', 'ivp'")
    if controller is not None:
        ctrls = [controller] * len(scenarios)
    else:
        ctrls = [controller_for(s) for s in scenarios]
    engine = _engine_for(ctrls, scenarios, engine, kernel)
    plant = Plant(scenarios)
    if not isinstance(metrics, bool):
        raise ConfigError("metrics", metrics, "True or False")
    if engine == "compiled" and not (metrics and records_full_rate(scenarios, engine)):
        result = _run_compiled(plant, scenarios, ctrls, save_every, metrics, kernel)
    elif not metrics:
        run = {"python": _run_python, "ivp": _run_ivp}[engine]
        result = run(plant, scenarios, ctrls, save_every)
    else:
        result = _full_rate(plant, scenarios, ctrls, engine, kernel).thinned(save_every)
    if raise_on_divergence:
        for i, d in enumerate(result.divergences):
            if d is not None:
                raise SimulationDiverged(f"{scenarios[i].name}: {d}")
    return result


def _check_save_every(save_every: Any) -> int:
    if isinstance(save_every, bool) or not isinstance(save_every, (int, np.integer)):
        raise ConfigError("save_every", save_every, "an integer >= 1")
    if int(save_every) < 1:
        raise ConfigError("save_every", save_every, "an integer >= 1")
    return int(save_every)


def _engine_for(ctrls: list[Any], scenarios: list[Scenario], engine: Engine | None,
                kernel: str | None) -> str:  # fmt: skip
    """The engine that runs ``ctrls`` (``engine`` when given, checked against them, the
    scenarios' stages and ``kernel``)."""
    compiled = all(is_compiled_controller(c) for c in ctrls)
    if engine is None:
        engine = "compiled" if compiled else "python"
    if engine == "compiled" and not compiled:
        bad = next(c for c in ctrls if not is_compiled_controller(c))
        raise ConfigError(
            "engine", engine,
            f"'python' for {controller_name(bad)} (not a compiled controller: see "
            "docs/controllers.md)",
        )  # fmt: skip
    if engine != "compiled":
        for i, s in enumerate(scenarios):
            for part in ("sensors", "actuators", "wind"):
                if getattr(s, part).enabled:
                    raise ConfigError(
                        f"scenarios[{i}].{part}", f"the {part} of {s.name!r}",
                        f"the paper's ideal {part} with engine={engine!r} (the realistic "
                        "stages run in the compiled engine only)",
                    )  # fmt: skip
    if kernel is not None and kernel not in KERNELS:
        raise ConfigError("kernel", kernel, "one of " + ", ".join(KERNELS))
    if engine != "compiled" and kernel not in (None, "auto"):
        raise ConfigError("kernel", kernel, f"'auto' (or none) with engine={engine!r}: the "
                          "kernels are the compiled engine's")  # fmt: skip
    return engine


def _full_rate(plant: Plant, scenarios: list[Scenario], ctrls: list[Any], engine: str,
               kernel: str | None) -> SimulationResult:  # fmt: skip
    """A run recorded at every plant step, its metrics from the online accumulators where
    they apply and from the series elsewhere (the caller thins it)."""
    if engine == "compiled":
        result = _run_compiled(plant, scenarios, ctrls, 1, True, kernel)
    else:
        result = {"python": _run_python, "ivp": _run_ivp}[engine](plant, scenarios, ctrls, 1)
    online = result.run_metrics
    result.run_metrics = [
        None if d is not None else online[b] if online[b] is not None
        else result._series_metrics(b)
        for b, d in enumerate(result.divergences)
    ]  # fmt: skip
    return result


def records_full_rate(scenarios: Scenario | Sequence[Scenario], engine: str = "compiled") -> bool:
    """Whether :func:`simulate` records every plant step whatever ``save_every`` (to compute
    the metrics from the series, then thin it): the Python and ivp engines, and metric
    settings the online accumulators do not cover. For memory estimates."""
    scns = [scenarios] if isinstance(scenarios, Scenario) else list(scenarios)
    return engine != "compiled" or not all(supports(s) for s in scns)


def _groups(ctrls: list[Any], scenarios: list[Scenario]) -> list[tuple[Any, np.ndarray]]:
    """Lanes sharing one compiled loop: the controller's group and the same stages."""
    groups: dict[Any, list[int]] = {}
    first: dict[Any, Any] = {}
    for i, c in enumerate(ctrls):
        k = (_group_key(c), stages_for(scenarios[i], c))
        groups.setdefault(k, []).append(i)
        first.setdefault(k, c)
    return [(first[k], np.array(v)) for k, v in groups.items()]


def _time_grid(plant: Plant, save_every: int) -> np.ndarray:
    n = plant.n_steps // save_every + 1
    return np.arange(n, dtype=np.float64) * (save_every * plant.dt)


def _run_compiled(
    plant: Plant,
    scenarios: list[Scenario],
    ctrls: list[Any],
    save_every: int,
    with_metrics: bool = True,
    kernel: str | None = None,
) -> SimulationResult:
    t = _time_grid(plant, save_every)
    b = len(scenarios)
    n = t.size
    groups = _groups(ctrls, scenarios)
    n_probe = max(len(getattr(c, "probes", {}) or {}) for c, _ in groups)
    n_aux = max(len(aux_names(stages_for(scenarios[i[0]], c))) for c, i in groups)
    # filled group by group (a single group's own arrays are kept as they are)
    arrays = empty_series(b, n if len(groups) > 1 else 0, n_probe, n_aux)
    arrays["inertia"] = np.zeros((b, n, 6))
    n_valid = np.zeros(b, dtype=np.int64)
    status = np.zeros(b, dtype=np.int64)
    t_fail = np.zeros(b)
    bad = np.zeros((b, N_STATE))
    clipped = np.zeros(b, dtype=np.int64)
    names: list[tuple[str, ...]] = [()] * b
    aux: list[tuple[str, ...]] = [()] * b
    saturation = np.zeros((b, 4), dtype=np.int64)
    if len(groups) > 1:
        precompile([(ctrl, scenarios[idx[0]], kernel != "scalar" and len(idx) >= LANE_MIN_BATCH)
                    for ctrl, idx in groups])  # fmt: skip
    metrics: list[dict | None] = [None] * b
    for ctrl, idx in groups:
        sub = [scenarios[i] for i in idx]
        sim = Simulation(sub, ctrl, metrics=with_metrics, plant=plant.take(idx),
                         controllers=[ctrls[i] for i in idx], kernel=kernel)  # fmt: skip
        if with_metrics:
            _configure_metrics(sim, sub)
        out = sim.advance(None, save_every)
        for j, i in enumerate(idx):
            ok = with_metrics and supports(scenarios[i])
            metrics[i] = _online_metrics(sim, j) if ok else None
        whole = len(groups) == 1  # one group holds every lane in order: keep its arrays
        for key in ("state", "reference", "u", "rotor_speed", "accel", "disturbance", "probes",
                    "aux"):  # fmt: skip
            if whole:
                arrays[key] = out[key]
            else:
                arrays[key][idx, :, : out[key].shape[2]] = out[key]
        if sim.inertia_cols is not None:
            arrays["inertia"][idx] = out["probes"][:, :, sim.inertia_cols]
        n_valid[idx] = out["n_valid"]
        status[idx] = sim.status
        t_fail[idx] = sim.failure_time
        bad[idx] = sim.failure_state
        clipped[idx] = sim.clipped
        if sim.saturation is not None:
            saturation[idx] = sim.saturation
        for i in idx:
            names[i] = sim.probe_names
            aux[i] = sim.aux_names
    outcomes, divs = outcomes_from(status, t_fail, bad)
    return SimulationResult(t, arrays, n_valid, outcomes, divs, scenarios, "compiled", clipped,
                            names, metrics, aux, saturation)  # fmt: skip


def _configure_metrics(sim: Simulation, scenarios: list[Scenario]) -> None:
    """The online accumulators' per-run settings: y0 and y_final per axis (``ycfg``), and
    :func:`~quadafc.analysis.online.run_config` (``gcfg``)."""
    p = sim.plant
    b = len(scenarios)
    ycfg = np.zeros((b, 4, 2))
    g = np.zeros((b, N_CFG))
    t_end = p.n_steps * p.dt
    for i, s in enumerate(scenarios):
        x0 = s.initial_state
        start = [x0[0], x0[1], x0[2], x0[5]]
        ycfg[i, :, 0] = start
        ycfg[i, :, 1] = reference_at(s.reference, np.array([t_end]), start)[0]
        g[i] = run_config(s.metrics, p.n_steps, p.dt)
    sim.ycfg = ycfg
    sim.gcfg = g


def _online_metrics(sim: Simulation, j: int) -> dict | None:
    """Lane ``j``'s metrics from its accumulators (None if it diverged)."""
    if sim.status[j]:
        return None
    p = sim.plant
    return {
        "axes": finalize(sim.acc[j], sim.ycfg[j], sim.gcfg[j], p.n_steps + 1, p.dt),
        "window": finalize_window(sim.acc[j], sim.gcfg[j], p.dt),
    }


def simulate_metrics(
    scenarios: Sequence[Scenario], controller: Any = None, kernel: str | None = None
) -> list[dict]:
    """Outcome and per-axis metrics of each scenario without recording time series: the
    compiled loop accumulates the metrics as it goes (quadafc.analysis.online). The same
    numbers as ``simulate(s).metrics()``; requires metric settings the accumulators
    support (y_final = reference, backward-difference jerk, no jerk filter). ``kernel`` as
    in :func:`simulate` (checked by :class:`~quadafc.sim.loop.Simulation`)."""
    scenarios = _scenarios(list(scenarios))
    for i, s in enumerate(scenarios):
        if not supports(s):
            raise ConfigError(
                f"scenarios[{i}].metrics", s.metrics,
                "final_value='reference', jerk_method='backward', no jerk filter",
            )  # fmt: skip
    ctrls = [controller] * len(scenarios) if controller is not None else [
        controller_for(s) for s in scenarios]  # fmt: skip
    for c in ctrls:
        if not is_compiled_controller(c):
            raise ConfigError("controller", controller_name(c), "a compiled controller")
    plant = Plant(scenarios)
    out: list[dict | None] = [None] * len(scenarios)
    groups = _groups(ctrls, scenarios)
    if len(groups) > 1:
        precompile([(ctrl, scenarios[idx[0]], kernel != "scalar" and len(idx) >= LANE_MIN_BATCH)
                    for ctrl, idx in groups])  # fmt: skip
    for ctrl, idx in groups:
        sub = [scenarios[i] for i in idx]
        sim = Simulation(sub, ctrl, metrics=True, plant=plant.take(idx),
                         controllers=[ctrls[i] for i in idx], kernel=kernel)  # fmt: skip
        _configure_metrics(sim, sub)
        sim.advance(None, 0)
        status, t_fail, clipped, sat = sim.status, sim.failure_time, sim.clipped, sim.saturation
        for j, i in enumerate(idx):
            s = scenarios[i]
            m: dict[str, Any] = {"scenario": s.name, "scheme": s.scheme,
                                 "outcome": "diverged" if status[j] else "completed",
                                 "clipped_rotor_samples": int(clipped[j])}  # fmt: skip
            if sat is not None:
                m["saturated_rotor_samples"] = [int(v) for v in sat[j]]
            if status[j]:
                m["divergence"] = {"time": float(t_fail[j])}
                m["axes"] = None
            else:
                vals = _online_metrics(sim, j)
                m.update(metrics_entries(s, vals))
            out[i] = m
    return out  # type: ignore[return-value]


def _python_controller(ctrls: list[Any], scenarios: list[Scenario]) -> Any:
    first = ctrls[0]
    if any(_group_key(c) != _group_key(first) for c in ctrls):
        raise ConfigError(
            "scenarios", [s.scheme for s in scenarios],
            "one controller for the whole batch with engine='python'",
        )  # fmt: skip
    if is_compiled_controller(first):
        return CompiledAdapter(first, scenarios, controllers=ctrls)
    if not isinstance(first, Controller):
        if callable(getattr(first, "params", None)):  # meant as compiled: say what is wrong
            step_function(first)
        raise ConfigError("controller", first, "an object with init(batch) and step(state, obs)")
    return first


def _run_python(
    plant: Plant, scenarios: list[Scenario], ctrls: list[Any], save_every: int
) -> SimulationResult:
    controller = _python_controller(ctrls, scenarios)
    t_grid = _time_grid(plant, save_every)
    b = len(scenarios)
    n = t_grid.size
    inner = getattr(controller, "controller", None)
    probes = dict(getattr(inner, "probes", {}) or {})
    cols = inertia_columns(inner, tuple(probes))
    probe_idx = np.array(list(probes.values()), dtype=np.int64)
    out = empty_series(b, n, probe_idx.size)
    dt, n_steps, n_sub = plant.dt, plant.n_steps, plant.n_sub
    ts = dt * n_sub
    s = plant.x0.copy()
    u = np.zeros((b, 4))
    cstate = controller.init(b)
    active = np.ones(b, dtype=np.bool_)
    status = np.zeros(b, dtype=np.int64)
    n_valid = np.zeros(b, dtype=np.int64)
    t_fail = np.zeros(b)
    bad = np.zeros((b, N_STATE))
    clipped = np.zeros(b, dtype=np.int64)
    d = np.empty((b, 6))
    ref = np.empty((b, N_REF))
    acc = np.empty((b, 6))
    w = np.empty((b, 4))
    clip_now = np.zeros(b, dtype=np.int64)
    deriv = np.empty((b, N_STATE))
    div_now = np.zeros(b, dtype=np.bool_)
    s_t = np.empty_like(s)
    name = controller_name(controller)
    # While every lane runs, whole-array slices stand in for the boolean mask (much faster).
    ALL = slice(None)
    sel: Any = ALL
    for k in range(n_steps + 1):
        t = k * dt
        kernels.signals_batch(plant.dist, plant.nd, plant.segs, plant.nseg, t, d, ref)
        if k % n_sub == 0:
            _derivative_batch(s, u, plant.vp, d, deriv, clip_now)
            obs = Observation(t, s.copy(), ref[:, :4].copy(), deriv[:, 6:].copy(), u.copy(), ts,
                              ref[:, 4:].copy())  # fmt: skip
            u_new, cstate = controller.step(cstate, obs)
            u_new = np.asarray(u_new, dtype=np.float64)
            if u_new.shape != (b, 4):
                raise TypeError(f"{name}.step returned u of shape {u_new.shape}; expected ({b}, 4)")
            u = u_new if sel is ALL else np.where(active[:, None], u_new, u)
        last = k == n_steps
        save = k % save_every == 0
        np.copyto(s_t, s)  # the state at t, before the step advances it in place
        if save:
            out["state"][sel, k // save_every] = s[sel]
        kernels.plant_step_batch(
            s, u, plant.vp, plant.dist, plant.nd, t, (k + 1) * dt, 0.0 if last else dt, active,
            acc, d, w, clip_now,
        )  # fmt: skip
        bad_acc = active & ~np.isfinite(acc).all(axis=1) if not np.isfinite(acc).all() else None
        if bad_acc is not None and bad_acc.any():  # finite state, non-finite accelerations:
            status[bad_acc] = 1  # diverged at t, as in the compiled loop
            t_fail[bad_acc] = t
            bad[bad_acc] = s_t[bad_acc]
            active &= ~bad_acc
            s[bad_acc] = 0.0
            sel = active
            if not active.any():
                break
        if k % n_sub == 0:
            clipped += clip_now if sel is ALL else np.where(active, clip_now, 0)
        if save:
            j = k // save_every
            out["reference"][sel, j] = ref[sel, :4]
            out["u"][sel, j] = u[sel]
            out["rotor_speed"][sel, j] = w[sel]
            out["accel"][sel, j] = acc[sel]
            out["disturbance"][sel, j] = d[sel]
            if probe_idx.size:
                out["probes"][sel, j] = cstate[sel][:, probe_idx]
            n_valid[sel] = j + 1
        if last:
            break
        kernels.diverged_batch(s, plant.bounds, div_now)
        new_fail = div_now & active
        if new_fail.any():
            status[new_fail] = 1
            t_fail[new_fail] = (k + 1) * dt
            bad[new_fail] = s[new_fail]
            active &= ~new_fail
            s[new_fail] = 0.0
            sel = active  # from now on only the lanes still running are written
        if not active.any():
            break
    names = [tuple(probes)] * b
    if cols is not None:
        out["inertia"] = out["probes"][:, :, cols]
    outcomes, divs = outcomes_from(status, t_fail, bad)
    return SimulationResult(t_grid, out, n_valid, outcomes, divs, scenarios, "python", clipped,
                            names)  # fmt: skip


def _run_ivp(
    plant: Plant, scenarios: list[Scenario], ctrls: list[Any], save_every: int
) -> SimulationResult:
    from scipy.integrate import solve_ivp

    for i, c in enumerate(ctrls):
        if not (isinstance(c, CascadeScheme) and not c.afc and c.gains == "table4"):
            raise ConfigError(
                f"scenarios[{i}].scheme", scenarios[i].scheme,
                "'pid' with engine='ivp' (AFC has an algebraic loop; ST-FPID is discrete)",
            )  # fmt: skip
    ctrl = ctrls[0]
    mod = loop_module(ctrl)
    o_rates = ctrl.layout.x["rates"]
    t_grid = _time_grid(plant, save_every)
    b = len(scenarios)
    n = t_grid.size
    out = empty_series(b, n)
    status = np.zeros(b, dtype=np.int64)
    n_valid = np.zeros(b, dtype=np.int64)
    t_fail = np.zeros(b)
    bad = np.zeros((b, N_STATE))
    clipped = np.zeros(b, dtype=np.int64)
    for i in range(b):
        p = np.ascontiguousarray(ctrl.params(scenarios[i]))
        x = np.zeros(ctrl.layout.n_state)
        scratch = [np.zeros(24), np.zeros(4), np.zeros(4), np.zeros(6)]
        meas = np.zeros(N_MEAS)
        refb = np.zeros(N_REF)
        args = (plant.vp[i], p, x, o_rates, plant.dist[i], plant.nd[i], plant.segs[i],
                plant.nseg[i], meas, refb)  # fmt: skip
        empty = np.zeros(0)

        def rhs(t, y, args=args, scratch=scratch, empty=empty):
            mod.ivp_rhs(t, y, *args, *scratch, empty)
            return scratch[0].copy()

        y0 = np.concatenate([plant.x0[i], np.zeros(12)])
        sol = solve_ivp(rhs, (0.0, t_grid[-1]), y0, method="RK45", rtol=1e-3, t_eval=t_grid)
        # A failed solve (a step size underflow on a diverging run) may return no samples
        ys = np.asarray(sol.y, dtype=np.float64).reshape(y0.size, -1).T
        n_ok = ys.shape[0]
        flags = np.zeros(n_ok, dtype=np.bool_)
        kernels.diverged_batch(np.ascontiguousarray(ys[:, :N_STATE]),
                               np.repeat(plant.bounds[i : i + 1], n_ok, 0), flags)  # fmt: skip
        if flags.any() or sol.status != 0:
            first = int(np.argmax(flags)) if flags.any() else n_ok
            status[i] = 1
            t_last = float(sol.t[-1]) if np.size(sol.t) else 0.0
            t_fail[i] = t_grid[first] if first < t_grid.size else t_last
            bad[i] = ys[min(first, n_ok - 1), :N_STATE] if n_ok else plant.x0[i]
            n_ok = first
        d = np.empty((1, 6))
        ref = np.empty((1, N_REF))
        for j in range(n_ok):
            mod.ivp_rhs(t_grid[j], ys[j], *args, *scratch, empty)
            kernels.signals_batch(plant.dist[i : i + 1], plant.nd[i : i + 1],
                                  plant.segs[i : i + 1], plant.nseg[i : i + 1], t_grid[j], d,
                                  ref)  # fmt: skip
            out["state"][i, j] = ys[j, :N_STATE]
            out["reference"][i, j] = ref[0, :4]
            out["u"][i, j] = scratch[1]
            out["accel"][i, j] = scratch[0][6:N_STATE]
            out["disturbance"][i, j] = d[0]
        if n_ok:
            out["rotor_speed"][i, :n_ok] = rotor_speeds(out["u"][i, :n_ok], scenarios[i].vehicle)
        n_valid[i] = n_ok
    outcomes, divs = outcomes_from(status, t_fail, bad)
    return SimulationResult(t_grid, out, n_valid, outcomes, divs, scenarios, "ivp", clipped)
