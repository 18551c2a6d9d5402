"""Gymnasium environments on the compiled loop: :class:`QuadAFCEnv` and
:class:`QuadAFCVectorEnv` (docs/envs.md)."""

from __future__ import annotations

import numbers
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from quadafc.control.cascade import CascadePIDConfig
from quadafc.control.registry import make_controller
from quadafc.envs._actions import MODES, ActionController
from quadafc.envs._batch import (
    C_ALIVE,
    C_CRASH,
    C_EFFORT,
    C_MAXERR,
    C_POS,
    N_CFG,
    N_OBS,
    OBS_MAX,
    Lanes,
    Randomizer,
)
from quadafc.errors import SEED_LIMIT, ConfigError, require_choice, require_number, require_seed
from quadafc.scenario import Scenario, paper_disturbance
from quadafc.signals import Lemniscate, StepReference

__all__ = ["QuadAFCEnv", "QuadAFCVectorEnv", "task_scenario"]

#: Reward weights (docs/envs.md): r = alive - position * |e_p| - effort * |a|^2, and
#: - crash on the step that terminates.
REWARD = {"alive": 1.0, "position": 1.0, "effort": 0.01, "crash": 10.0}
TASKS = ("hover", "track")


def task_scenario(task: str) -> Scenario:
    """The default scenario of a task: ``"hover"`` holds (0, 0, 1) from a hover there under
    the paper's sine disturbance (10 s); ``"track"`` flies the benchmark's figure-8
    (lemniscate 3 m at 2 m/s, 20 s). Both at a 10 ms control step, 1 ms plant step."""
    require_choice("task", task, TASKS)
    hover = (0.0, 0.0, 1.0) + (0.0,) * 9
    if task == "hover":
        return Scenario(name="hover", scheme="pid-afc", reference=StepReference(0.0, 0.0, 1.0),
                        initial_state=hover, disturbances=paper_disturbance("sine"),
                        duration=10.0, control_dt=0.01)  # fmt: skip
    ref = Lemniscate(center=(0.0, 0.0, 1.0), size=3.0, speed=2.0, start_time=1.0, ramp_time=2.0)
    return Scenario(name="track", scheme="pid-afc", reference=ref, initial_state=hover,
                    duration=20.0, control_dt=0.01,
                    pid=CascadePIDConfig(feedforward=True))  # fmt: skip


def _scenario(scenario: Any, task: str) -> Scenario:
    if scenario is None:
        return task_scenario(task)
    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, (str, Path)):
        return Scenario.from_toml(scenario)
    if isinstance(scenario, dict):
        return Scenario.from_dict(scenario)
    raise ConfigError("scenario", scenario, "a Scenario, a scenario file or a table")


def _scale(value: Any) -> Any:
    """``action_scale``: None, or one or 4 finite numbers > 0 (what action 1.0 means)."""
    if value is None:
        return None
    allowed = "None, or one or 4 finite numbers > 0 (action 1.0 in physical units)"
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError("action_scale", value, allowed) from None
    if a.shape not in ((), (4,)) or not np.isfinite(a).all() or not (a > 0).all():
        raise ConfigError("action_scale", value, allowed)
    return a.copy()


def _actions(action: Any, shape: tuple[int, ...], field: str = "action") -> np.ndarray:
    """``action`` as float64 of ``shape``, or a :class:`ConfigError`: a wrong shape, a
    value that is not a number, or one that is not finite (the env would return NaN)."""
    allowed = f"finite numbers of shape {shape} (clipped to [-1, 1])"
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(field, action, allowed) from None
    if a.shape != shape:
        raise ConfigError(f"{field}.shape", a.shape, allowed)
    if not np.isfinite(a).all():
        raise ConfigError(field, action, allowed)
    return a


def _reset_seed(seed: Any) -> int | None:
    return None if seed is None else require_seed("seed", seed)


def _options(options: Any, allowed: tuple[str, ...]) -> dict:
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise ConfigError("options", options, "None or a dict")
    for k in options:
        if k not in allowed:
            what = ", ".join(allowed) if allowed else "no keys (this env takes no options)"
            raise ConfigError(f"options.{k}", options[k], what)
    return options


class _Setup:
    """What both environments share: scenario, controller, reward, randomisation."""

    def __init__(self, scenario: Any, task: str, action: str, scheme: str | None,
                 action_repeat: int, action_scale: Any, reward: dict | None,
                 max_position_error: float, randomize: dict | None, reseed: bool | None,
                 ) -> None:  # fmt: skip
        self.scenario = _scenario(scenario, task)
        self.action_mode = require_choice("action", action, MODES)
        if isinstance(action_repeat, bool) or not isinstance(action_repeat, int) or (
                action_repeat < 1):  # fmt: skip
            raise ConfigError("action_repeat", action_repeat, "an integer >= 1")
        self.action_repeat = action_repeat
        base = None
        if scheme is not None and self.action_mode != "residual":
            raise ConfigError("scheme", scheme, f"None with action={action!r} (residual only)")
        if self.action_mode == "residual":
            name = scheme or self.scenario.scheme
            base = make_controller(name, self.scenario.controller)
        self.scheme = scheme or self.scenario.scheme if base is not None else None
        self.controller = ActionController(self.action_mode, base, _scale(action_scale))
        w = {**REWARD, **(reward or {})}
        for k in w:
            if k not in REWARD:
                raise ConfigError(f"reward.{k}", w[k], "one of " + ", ".join(REWARD))
        cfg = np.zeros(N_CFG)
        cfg[C_ALIVE] = require_number("reward.alive", w["alive"])
        cfg[C_POS] = require_number("reward.position", w["position"], nonneg=True)
        cfg[C_EFFORT] = require_number("reward.effort", w["effort"], nonneg=True)
        cfg[C_CRASH] = require_number("reward.crash", w["crash"], nonneg=True)
        cfg[C_MAXERR] = require_number("max_position_error", max_position_error, positive=True)
        self.reward = w
        self.cfg = cfg
        s = self.scenario
        stochastic = s.sensors.enabled or s.wind.enabled
        self.randomizer = Randomizer(s, randomize, stochastic if reseed is None else reseed)

    def spaces(self) -> tuple[spaces.Box, spaces.Box]:
        obs = spaces.Box(-OBS_MAX, OBS_MAX, (N_OBS,), dtype=np.float32)
        act = spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)
        return obs, act


_DOC_ARGS = """
    Parameters
    ----------
    scenario : Scenario, path of a scenario file, or a table; optional
        The plant, disturbances, reference, sensors, actuators, wind and duration; the
        default of ``task`` when None.
    task : {"hover", "track"}
    action : {"residual", "inputs", "rotor_speeds"}
        What the action is (docs/envs.md): added to ``scheme``'s command, the inputs U1..U4,
        or the rotor speeds; always 4 numbers in [-1, 1] (clipped), float32.
    scheme : str, optional
        The scheme of ``"residual"`` (default: the scenario's).
    action_repeat : int
        Control samples per env step (the env step is ``action_repeat`` times the
        scenario's control sample time).
    action_scale : float or 4 floats, optional
        Action 1.0 in physical units (docs/envs.md has the defaults).
    reward : dict, optional
        Weights ``alive``, ``position``, ``effort``, ``crash`` (:data:`REWARD`).
    max_position_error : float, m
        Terminate when the position error exceeds it (and on the scenario's divergence).
    randomize : dict, optional
        Dotted scenario path -> distribution (as a sweep's ``[parameters]``: uniform,
        normal, list), drawn at every reset with the env's generator.
    reseed : bool, optional
        Draw a new scenario seed (sensor noise, turbulence) at every reset; default: when
        the scenario has sensors or wind.
"""


class QuadAFCEnv(gym.Env):
    __doc__ = "One quadrotor as a Gymnasium environment, stepped through the compiled loop." + (
        _DOC_ARGS + "    render_mode : {None, 'rgb_array'}\n"
    )

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}  # noqa: RUF012

    def __init__(self, scenario: Any = None, task: str = "hover", action: str = "residual",
                 scheme: str | None = None, action_repeat: int = 1, action_scale: Any = None,
                 reward: dict | None = None, max_position_error: float = 5.0,
                 randomize: dict | None = None, reseed: bool | None = None,
                 render_mode: str | None = None) -> None:  # fmt: skip
        self.setup = _Setup(scenario, task, action, scheme, action_repeat, action_scale, reward,
                            max_position_error, randomize, reseed)  # fmt: skip
        self.observation_space, self.action_space = self.setup.spaces()
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError("render_mode", render_mode, "None or 'rgb_array'")
        self.render_mode = render_mode
        self.lanes = Lanes(self.setup.scenario, self.setup.controller, 1, action_repeat,
                           self.setup.cfg)  # fmt: skip
        self.dt = self.lanes.control_dt
        self.metadata = {**self.metadata, "render_fps": max(1, round(1.0 / self.dt))}
        self._scenario = self.setup.scenario
        self._renderer: Any = None
        self._trail: list[np.ndarray] = []

    @property
    def scenario(self) -> Scenario:
        """The scenario of the current episode (a draw when randomised)."""
        return self._scenario

    @property
    def state(self) -> np.ndarray:
        """The plant state now (12,), float64: x, y, z, phi, theta, psi and their rates."""
        return self.lanes.state[0]

    @property
    def t(self) -> float:
        return float(self.lanes.K[0] * self.lanes.sim.plant.dt)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple:
        _options(options, ())
        super().reset(seed=_reset_seed(seed))
        lanes = self.lanes
        if self.setup.randomizer.active:
            self._scenario = self.setup.randomizer.draw(self.np_random)
            lanes.reset(0, self._scenario)
        else:
            lanes.reset(0)
        lanes.look()
        self._trail = [lanes.state[0, :3]]
        return lanes.obs[0].copy(), {"t": 0.0}

    def step(self, action: Any) -> tuple:
        lanes = self.lanes
        lanes.A[0] = _actions(action, (4,))
        lanes.step()
        if self.render_mode is not None:
            self._trail.append(lanes.state[0, :3])
        t = lanes.K[0] * lanes.sim.plant.dt
        return (lanes.obs[0].copy(), float(lanes.rew[0]), bool(lanes.term[0]),
                bool(lanes.trunc[0]), {"t": float(t)})  # fmt: skip

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        from quadafc.envs.render import Renderer

        if self._renderer is None:
            self._renderer = Renderer()
        return self._renderer.draw(self.state, np.array(self._trail), self.t,
                                   self._scenario.vehicle.arm_length)  # fmt: skip

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


class QuadAFCVectorEnv(VectorEnv):
    __doc__ = (
        "``num_envs`` quadrotors in one compiled batch (one Simulation of B lanes, one call "
        "per step), with Gymnasium 1.x autoreset (``autoreset_mode``: NEXT_STEP, the default, "
        "SAME_STEP or DISABLED).\n" + _DOC_ARGS + "    copy : bool\n        Return copies of "
        "the batch arrays (False: the same arrays, overwritten by the next step).\n"
    )

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}  # noqa: RUF012

    def __init__(self, num_envs: int = 1, scenario: Any = None, task: str = "hover",
                 action: str = "residual", scheme: str | None = None, action_repeat: int = 1,
                 action_scale: Any = None, reward: dict | None = None,
                 max_position_error: float = 5.0, randomize: dict | None = None,
                 reseed: bool | None = None, autoreset_mode: Any = AutoresetMode.NEXT_STEP,
                 copy: bool = True) -> None:  # fmt: skip
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ConfigError("num_envs", num_envs, "an integer >= 1")
        self.setup = _Setup(scenario, task, action, scheme, action_repeat, action_scale, reward,
                            max_position_error, randomize, reseed)  # fmt: skip
        self.num_envs = num_envs
        self.single_observation_space, self.single_action_space = self.setup.spaces()
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        mode = AutoresetMode(autoreset_mode)
        self.autoreset_mode = mode
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self.render_mode = None
        self.copy = copy
        self.lanes = Lanes(self.setup.scenario, self.setup.controller, num_envs, action_repeat,
                           self.setup.cfg)  # fmt: skip
        self.dt = self.lanes.control_dt
        self._pending = np.zeros(num_envs, dtype=np.bool_)
        self._rngs: list[np.random.Generator] = []
        self._seed_rngs(None)
        self.scenarios = [self.setup.scenario] * num_envs

    def _seed_rngs(self, seed: Any) -> None:
        if seed is None or isinstance(seed, numbers.Integral):
            first = _reset_seed(seed)
            seeds = [None if first is None else (first + i) % SEED_LIMIT
                     for i in range(self.num_envs)]  # fmt: skip
        else:
            try:
                seeds = list(seed)
            except TypeError:
                raise ConfigError("seed", seed, f"None, an int or {self.num_envs} seeds") from None
            if len(seeds) != self.num_envs:
                raise ConfigError("seed", seed, f"None, an int or {self.num_envs} seeds")
            seeds = [require_seed(f"seed[{i}]", s) for i, s in enumerate(seeds)]
        for i, s in enumerate(seeds):
            rng, _ = gym.utils.seeding.np_random(s)
            if i < len(self._rngs):
                self._rngs[i] = rng
            else:
                self._rngs.append(rng)

    @property
    def state(self) -> np.ndarray:
        """Plant state of every lane (B, 12), float64."""
        return self.lanes.state

    def _reset_lanes(self, idx: np.ndarray) -> None:
        lanes = self.lanes
        if self.setup.randomizer.active:
            for i in idx:
                scn = self.setup.randomizer.draw(self._rngs[i])
                self.scenarios[i] = scn
                lanes.reset(int(i), scn)
        else:
            lanes.reset(idx)

    def reset(self, *, seed: Any = None, options: dict | None = None) -> tuple:
        if seed is not None:
            self._seed_rngs(seed)
        mask = _options(options, ("reset_mask",)).get("reset_mask")
        if mask is None:
            idx = np.arange(self.num_envs)
        else:
            raw = np.asarray(mask)
            bits = raw.dtype.kind in "iuf" and bool(np.isin(raw, (0, 1)).all())
            if raw.dtype != np.bool_ and not bits:  # NaN or 2 is no mask
                raise ConfigError("options.reset_mask", mask, f"({self.num_envs},) bools")
            mask = raw.astype(np.bool_)
            if mask.shape != (self.num_envs,):
                raise ConfigError("options.reset_mask", mask.shape, f"({self.num_envs},) bools")
            idx = np.flatnonzero(mask)
        self._reset_lanes(idx)
        self._pending[idx] = False
        self.lanes.look()
        return self._out(self.lanes.obs), self._time_info()

    def _time_info(self) -> dict[str, np.ndarray]:
        """Gymnasium's vector info: each lane's time [s] (``t``) and the mask of the lanes
        it holds (``_t``: every lane)."""
        t = self.lanes.K * self.lanes.sim.plant.dt
        return {"t": t.astype(np.float64), "_t": np.ones(self.num_envs, np.bool_)}

    def _out(self, a: np.ndarray) -> np.ndarray:
        return a.copy() if self.copy else a

    def step(self, actions: Any) -> tuple:
        lanes = self.lanes
        np.copyto(lanes.A, _actions(actions, (self.num_envs, 4), "actions"), casting="unsafe")
        mode = self.autoreset_mode
        if mode == AutoresetMode.NEXT_STEP and self._pending.any():
            idx = np.flatnonzero(self._pending)
            self._reset_lanes(idx)
            lanes.active[:] = 1
            lanes.active[idx] = 0
            lanes.step()
            lanes.active[idx] = 1
            lanes.rew[idx] = 0.0
            lanes.term[idx] = False
            lanes.trunc[idx] = False
        else:
            lanes.step()
        done = lanes.term | lanes.trunc
        info: dict[str, Any] = self._time_info()
        if mode == AutoresetMode.SAME_STEP and done.any():
            idx = np.flatnonzero(done)
            final = lanes.obs.copy()
            final_info = {"t": np.where(done, info["t"], 0.0), "_t": done.copy()}
            self._reset_lanes(idx)
            lanes.look()  # observations of the restarted lanes (the others unchanged)
            info = {**self._time_info(), "final_obs": final, "_final_obs": done.copy(),
                    "final_info": final_info, "_final_info": done.copy()}  # fmt: skip
        elif mode == AutoresetMode.NEXT_STEP:
            self._pending[:] = done
        return (self._out(lanes.obs), self._out(lanes.rew), self._out(lanes.term),
                self._out(lanes.trunc), info)  # fmt: skip

    def close_extras(self, **kwargs: Any) -> None:
        pass
