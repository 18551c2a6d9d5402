"""Run scenarios: the compiled batch engine, a Python engine for user controllers, and a
variable-step ``solve_ivp`` path (the paper's ode45 setting) for validation."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

import numpy as np

from quadafc._layout import CS_IN, DIVERGED, N_CPARAM, N_DIST_FIELDS, N_STATE
from quadafc.control.base import Controller, Observation
from quadafc.control.registry import pack_controller
from quadafc.errors import ConfigError, SimulationDiverged
from quadafc.model.dynamics import _derivative_batch
from quadafc.scenario import Scenario
from quadafc.signals.disturbances import pack as pack_disturbances
from quadafc.sim import kernels
from quadafc.sim.result import Divergence, Outcome, SimulationResult

__all__ = ["simulate", "simulate_metrics"]

Engine = Literal["compiled", "python", "ivp"]


class _Packed:
    """Per-scenario arrays for the kernels, with a leading batch axis."""

    def __init__(self, scenarios: list[Scenario]) -> None:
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
        self.cp = np.array([pack_controller(s) for s in scenarios])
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
            [
                [
                    math.radians(s.divergence.max_tilt_deg),
                    s.divergence.max_position,
                    s.divergence.max_rate,
                ]
                for s in scenarios
            ]
        )
        assert self.cp.shape[1] == N_CPARAM


def _outputs(b: int, n: int) -> dict[str, np.ndarray]:
    return {
        "state": np.zeros((b, n, N_STATE)),
        "reference": np.zeros((b, n, 4)),
        "u": np.zeros((b, n, 4)),
        "rotor_speed": np.zeros((b, n, 4)),
        "accel": np.zeros((b, n, 6)),
        "disturbance": np.zeros((b, n, 6)),
        "inertia": np.zeros((b, n, 6)),
    }


def simulate(
    scenarios: Scenario | Sequence[Scenario] | None = None,
    *,
    controller: Controller | None = None,
    engine: Engine | None = None,
    save_every: int = 1,
    raise_on_divergence: bool = False,
) -> SimulationResult:
    """Simulate one scenario or a batch of them.

    Parameters
    ----------
    scenarios : Scenario or sequence of Scenario, optional
        The paper's default scenario when None. A batch must share ``dt``, ``duration`` and
        ``control_dt``; everything else may differ per scenario.
    controller : Controller, optional
        A user controller (see :class:`quadafc.control.Controller`); runs in the Python
        engine for the whole batch. By default each scenario's ``scheme`` is used.
    engine : {"compiled", "python", "ivp"}, optional
        ``"compiled"`` (default for built-in schemes): Numba loop, fixed-step RK4 at ``dt``.
        ``"python"``: the same plant kernels driven step by step from Python; required for a
        user controller. ``"ivp"``: ``scipy.integrate.solve_ivp(method="RK45", rtol=1e-3)``
        on the continuous-time closed loop (PID states integrated with the plant), sampled
        at the fixed-step grid -- for validation.
    save_every : int
        Record every n-th plant step (>= 1).
    raise_on_divergence : bool
        Raise :class:`~quadafc.errors.SimulationDiverged` instead of returning a result
        whose outcome says ``diverged``.

    Returns
    -------
    SimulationResult
    """
    if scenarios is None:
        scenarios = [Scenario()]
    elif isinstance(scenarios, Scenario):
        scenarios = [scenarios]
    else:
        scenarios = list(scenarios)
        if not scenarios:
            raise ConfigError("scenarios", scenarios, "at least one Scenario")
    if isinstance(save_every, bool) or not isinstance(save_every, int) or save_every < 1:
        raise ConfigError("save_every", save_every, "an integer >= 1")
    if engine is None:
        engine = "python" if controller is not None else "compiled"
    if engine not in ("compiled", "python", "ivp"):
        raise ConfigError("engine", engine, "one of 'compiled', 'python', 'ivp'")
    if controller is not None and engine != "python":
        raise ConfigError("engine", engine, "'python' when a controller object is given")
    packed = _Packed(scenarios)
    if engine == "compiled":
        result = _run_compiled(packed, scenarios, save_every)
    elif engine == "python":
        if controller is None:
            from quadafc.control.cascade import SchemeController

            for i, s in enumerate(scenarios[1:], 1):
                if not np.array_equal(packed.cp[i], packed.cp[0]):
                    raise ConfigError(
                        f"scenarios[{i}]", s.name,
                        "the controller settings of scenarios[0] with engine='python' "
                        "(use engine='compiled' for a batch of different controllers)",
                    )  # fmt: skip
            controller = SchemeController(scenarios[0])
        result = _run_python(packed, scenarios, controller, save_every)
    else:
        for i, s in enumerate(scenarios):
            if s.scheme != "pid":
                raise ConfigError(
                    f"scenarios[{i}].scheme", s.scheme,
                    "'pid' with engine='ivp' (AFC has an algebraic loop; ST-FPID is discrete)",
                )  # fmt: skip
        result = _run_ivp(packed, scenarios, save_every)
    if raise_on_divergence:
        for i, d in enumerate(result.divergences):
            if d is not None:
                raise SimulationDiverged(f"{scenarios[i].name}: {d}")
    return result


def _finish(packed, scenarios, t, out, n_valid, status, t_fail, bad, clipped, engine):
    outcomes, divs = [], []
    for i in range(len(scenarios)):
        if status[i] == DIVERGED:
            outcomes.append(Outcome.DIVERGED)
            divs.append(Divergence(float(t_fail[i]), tuple(float(v) for v in bad[i])))
        else:
            outcomes.append(Outcome.COMPLETED)
            divs.append(None)
    return SimulationResult(t, out, n_valid, outcomes, divs, scenarios, engine, clipped)


def _outcome_arrays(b: int) -> tuple[np.ndarray, ...]:
    """Per-run status, valid-sample count, failure time, failing state, clipped rotors."""
    return (
        np.zeros(b, dtype=np.int64),
        np.zeros(b, dtype=np.int64),
        np.zeros(b),
        np.zeros((b, N_STATE)),
        np.zeros(b, dtype=np.int64),
    )


def _time_grid(packed: _Packed, save_every: int) -> np.ndarray:
    n = packed.n_steps // save_every + 1
    return np.arange(n, dtype=np.float64) * (save_every * packed.dt)


def _metric_config(packed: _Packed, scenarios: list[Scenario]) -> tuple[np.ndarray, np.ndarray]:
    """y0 and y_final per axis, and (threshold, rise limits, tail start) per scenario."""
    from quadafc.signals.references import evaluate as reference_at

    b = len(scenarios)
    n = packed.n_steps + 1
    ycfg = np.zeros((b, 4, 2))
    g = np.zeros((b, 4))
    t_end = packed.n_steps * packed.dt
    for i, s in enumerate(scenarios):
        x0 = s.initial_state
        ycfg[i, :, 0] = (x0[0], x0[1], x0[2], x0[5])
        ycfg[i, :, 1] = reference_at(s.reference, np.array([t_end]), [x0[0], x0[1], x0[2], x0[5]])[
            0
        ]
        m = s.metrics
        g[i] = (m.settling_threshold, *m.rise_limits, n - max(1, round(m.steady_state_window * n)))
    return ycfg, g


def _run_compiled(
    packed: _Packed, scenarios: list[Scenario], save_every: int, metrics: bool = False
) -> SimulationResult:
    from quadafc.analysis.online import init_accumulators

    t = _time_grid(packed, save_every) if save_every > 0 else np.zeros(1)
    b = len(scenarios)
    out = _outputs(b, t.size)
    status, n_valid, t_fail, bad, clipped = _outcome_arrays(b)
    if metrics:
        ycfg, g = _metric_config(packed, scenarios)
        acc = init_accumulators(b)
    else:
        ycfg, g, acc = np.zeros((b, 4, 2)), np.zeros((b, 4)), init_accumulators(b)
    kernels.run_batch(
        packed.x0, packed.vp, packed.cp, packed.dist, packed.nd, packed.segs, packed.nseg,
        packed.bounds, packed.dt, packed.n_steps, packed.n_sub, save_every,
        out["state"], out["reference"], out["u"], out["rotor_speed"], out["accel"],
        out["disturbance"], out["inertia"], status, n_valid, t_fail, bad, clipped,
        metrics, ycfg, g, acc,
    )  # fmt: skip
    result = _finish(packed, scenarios, t, out, n_valid, status, t_fail, bad, clipped, "compiled")
    result._online = (acc, ycfg, g) if metrics else None
    return result


def simulate_metrics(scenarios: Sequence[Scenario]) -> list[dict]:
    """Outcome and per-axis metrics of each scenario without recording time series: the
    compiled loop accumulates the metrics as it goes (quadafc.analysis.online). The same
    numbers as ``simulate(s).metrics()``; requires metric settings the accumulators
    support (y_final = reference, backward-difference jerk, no jerk filter)."""
    import math

    from quadafc.analysis.online import finalize, supports

    scenarios = list(scenarios)
    for i, s in enumerate(scenarios):
        if not supports(s):
            raise ConfigError(
                f"scenarios[{i}].metrics", s.metrics,
                "final_value='reference', jerk_method='backward', no jerk filter",
            )  # fmt: skip
    packed = _Packed(scenarios)
    r = _run_compiled(packed, scenarios, 0, metrics=True)
    acc, ycfg, g = r._online
    out = []
    for i, s in enumerate(scenarios):
        m = {"scenario": s.name, "scheme": s.scheme, "outcome": r.outcomes[i].value,
             "clipped_rotor_samples": int(r.clipped_rotors[i])}  # fmt: skip
        div = r.divergences[i]
        if div is not None:
            m["divergence"] = {"time": div.time}
            m["axes"] = None
        else:
            axes = finalize(acc[i], ycfg[i], g[i], packed.n_steps + 1, packed.dt)
            m["axes"] = {a: {k: (None if math.isnan(v) else v) for k, v in d.items()}
                         for a, d in axes.items()}  # fmt: skip
        out.append(m)
    return out


def _run_python(
    packed: _Packed, scenarios: list[Scenario], controller: Controller, save_every: int
) -> SimulationResult:
    t_grid = _time_grid(packed, save_every)
    b = len(scenarios)
    out = _outputs(b, t_grid.size)
    dt, n_steps, n_sub = packed.dt, packed.n_steps, packed.n_sub
    ts = dt * n_sub
    s = packed.x0.copy()
    u = np.zeros((b, 4))
    cstate = controller.init(b)
    active = np.ones(b, dtype=np.bool_)
    status, n_valid, t_fail, bad, clipped = _outcome_arrays(b)
    d = np.empty((b, 6))
    ref = np.empty((b, 4))
    acc = np.empty((b, 6))
    w = np.empty((b, 4))
    clip_now = np.zeros(b, dtype=np.int64)
    deriv = np.empty((b, N_STATE))
    div_now = np.zeros(b, dtype=np.bool_)
    name = type(controller).__name__
    from quadafc.control.cascade import SchemeController

    track_inertia = isinstance(controller, SchemeController)
    # While every lane runs, whole-array slices stand in for the boolean mask (much faster).
    ALL = slice(None)
    sel = ALL
    for k in range(n_steps + 1):
        t = k * dt
        kernels.signals_batch(packed.dist, packed.nd, packed.segs, packed.nseg, t, d, ref)
        if k % n_sub == 0:
            _derivative_batch(s, u, packed.vp, d, deriv, clip_now)
            obs = Observation(t, s.copy(), ref.copy(), deriv[:, 6:].copy(), u.copy(), ts)
            u_new, cstate = controller.step(cstate, obs)
            u_new = np.asarray(u_new, dtype=np.float64)
            if u_new.shape != (b, 4):
                raise TypeError(f"{name}.step returned u of shape {u_new.shape}; expected ({b}, 4)")
            u = u_new if sel is ALL else np.where(active[:, None], u_new, u)
        last = k == n_steps
        save = k % save_every == 0
        if save:  # the state at t, before the step advances it in place
            out["state"][sel, k // save_every] = s[sel]
        kernels.plant_step_batch(
            s, u, packed.vp, packed.dist, packed.nd, t, (k + 1) * dt, 0.0 if last else dt, active,
            acc, d, w, clip_now,
        )  # fmt: skip
        if k % n_sub == 0:
            clipped += clip_now if sel is ALL else np.where(active, clip_now, 0)
        if save:
            j = k // save_every
            out["reference"][sel, j] = ref[sel]
            out["u"][sel, j] = u[sel]
            out["rotor_speed"][sel, j] = w[sel]
            out["accel"][sel, j] = acc[sel]
            out["disturbance"][sel, j] = d[sel]
            if track_inertia:
                out["inertia"][sel, j] = cstate[sel, CS_IN : CS_IN + 6]
            n_valid[sel] = j + 1
        if last:
            break
        kernels.diverged_batch(s, packed.bounds, div_now)
        new_fail = div_now & active
        if new_fail.any():
            status[new_fail] = DIVERGED
            t_fail[new_fail] = (k + 1) * dt
            bad[new_fail] = s[new_fail]
            active &= ~new_fail
            s[new_fail] = 0.0
            sel = active  # from now on only the lanes still running are written
        if not active.any():
            break
    return _finish(packed, scenarios, t_grid, out, n_valid, status, t_fail, bad, clipped, "python")


def _run_ivp(packed: _Packed, scenarios: list[Scenario], save_every: int) -> SimulationResult:
    from scipy.integrate import solve_ivp

    t_grid = _time_grid(packed, save_every)
    b = len(scenarios)
    out = _outputs(b, t_grid.size)
    status, n_valid, t_fail, bad, clipped = _outcome_arrays(b)
    for i in range(b):
        args = (
            packed.vp[i],
            packed.cp[i],
            packed.dist[i],
            packed.nd[i],
            packed.segs[i],
            packed.nseg[i],
        )
        buf = np.empty(N_STATE + 12)
        ubuf = np.empty(4)

        def rhs(t, y, args=args, buf=buf, ubuf=ubuf):
            kernels.ivp_rhs(t, y, *args, buf, ubuf)
            return buf.copy()

        y0 = np.concatenate([packed.x0[i], np.zeros(12)])
        sol = solve_ivp(rhs, (0.0, t_grid[-1]), y0, method="RK45", rtol=1e-3, t_eval=t_grid)
        ys = sol.y.T
        n_ok = ys.shape[0]
        flags = np.zeros(n_ok, dtype=np.bool_)
        kernels.diverged_batch(
            np.ascontiguousarray(ys[:, :N_STATE]),
            np.repeat(packed.bounds[i : i + 1], n_ok, 0),
            flags,
        )
        if flags.any() or sol.status != 0:
            first = int(np.argmax(flags)) if flags.any() else n_ok
            status[i] = DIVERGED
            t_fail[i] = t_grid[first] if first < t_grid.size else float(sol.t[-1])
            bad[i] = ys[min(first, n_ok - 1), :N_STATE]
            n_ok = first
        d = np.empty(6)
        ref = np.empty(4)
        for j in range(n_ok):
            kernels.ivp_rhs(t_grid[j], ys[j], *args, buf, ubuf)
            kernels.signals_batch(
                packed.dist[i : i + 1], packed.nd[i : i + 1], packed.segs[i : i + 1],
                packed.nseg[i : i + 1], t_grid[j], d[None, :], ref[None, :],
            )  # fmt: skip
            out["state"][i, j] = ys[j, :N_STATE]
            out["reference"][i, j] = ref
            out["u"][i, j] = ubuf
            out["accel"][i, j] = buf[6:N_STATE]
            out["disturbance"][i, j] = d
        from quadafc.model.dynamics import rotor_speeds

        if n_ok:
            out["rotor_speed"][i, :n_ok] = rotor_speeds(out["u"][i, :n_ok], scenarios[i].vehicle)
        n_valid[i] = n_ok
    return _finish(packed, scenarios, t_grid, out, n_valid, status, t_fail, bad, clipped, "ivp")
