"""The lanes behind the environments: one :class:`~quadafc.sim.loop.Simulation` of B lanes,
each with its own step counter, advanced by a generated driver around the compiled loop.

A :class:`Simulation` keeps one step counter for its whole batch; an environment's lanes
end and restart at different times. The driver (generated per loop, disk-cached like the
loop) calls the loop's public per-lane entry ``run_lane`` with each lane's counter, then
computes that lane's observation, reward and end flags in the same compiled pass, so a
vector step is one call from Python whatever B is (no per-lane Python, no allocation).
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np

from quadafc._jit import JIT, load_module, options_source
from quadafc.draws import Parameter
from quadafc.errors import ConfigError
from quadafc.io import set_path
from quadafc.scenario import Scenario
from quadafc.sim.loop import Simulation, _run_threaded
from quadafc.sim.result import empty_series

__all__ = ["N_OBS", "OBS_MAX", "Lanes", "Randomizer"]

#: Observation: position error (3), phi, theta, yaw error, velocity error (3), the Euler
#: rates with the yaw-rate error (3), reference velocity (3) and acceleration (3).
N_OBS = 18
# reward configuration slots
C_ALIVE, C_POS, C_EFFORT, C_CRASH, C_MAXERR = 0, 1, 2, 3, 4
N_CFG = 5
#: Observations are clipped to +-OBS_MAX (a non-finite one, after divergence, is 0).
OBS_MAX = 1e6

_DRIVER = """# Generated environment driver for {loop}; do not edit.
import math
import numba
import numpy as np
from {loop} import run_lane, _SCRATCH, CA_S, CA_STATUS
from quadafc.signals.references import _reference_full
_CACHE = globals().get("_CACHE", True)


@numba.njit(cache=_CACHE, {opts})
def step_lanes(lo, hi, a, K, n, A, active, cfg, obs, rew, term, trunc):
    buf = np.empty(_SCRATCH)
    ref = np.empty(16)
    carry = a.carry
    X = a.X
    n_steps = a.n_steps
    dt = a.dt
    for b in range(lo, hi):
        effort = 0.0
        if active[b]:
            for i in range(4):
                v = min(max(np.float64(A[b, i]), -1.0), 1.0)
                X[b, i] = v
                effort += v * v
            k0 = K[b]
            run_lane(b, a, k0, k0 + n, 0, False, buf)
            K[b] = min(k0 + n, n_steps)
        s = carry[b, CA_S : CA_S + 12]
        _reference_full(a.segs[b], a.nseg[b], K[b] * dt, ref)
        o = obs[b]
        for i in range(3):
            o[i] = s[i] - ref[i]
            o[6 + i] = s[6 + i] - ref[4 + i]
            o[12 + i] = ref[4 + i]
            o[15 + i] = ref[8 + i]
        o[3] = s[3]
        o[4] = s[4]
        o[5] = s[5] - ref[3]
        o[9] = s[9]
        o[10] = s[10]
        o[11] = s[11] - ref[7]
        finite = True
        for i in range(18):
            v = np.float64(o[i])
            if not math.isfinite(v):
                finite = False
                o[i] = 0.0
            elif v > {omax}:
                o[i] = {omax}
            elif v < -{omax}:
                o[i] = -{omax}
        e = math.sqrt((s[0] - ref[0]) ** 2 + (s[1] - ref[1]) ** 2 + (s[2] - ref[2]) ** 2)
        if not math.isfinite(e) or e > cfg[4]:
            e = cfg[4]
            finite = False
        if not active[b]:
            continue
        dead = carry[b, CA_STATUS] != 0.0 or not finite
        r = cfg[0] - cfg[1] * e - cfg[2] * effort
        if dead:
            r -= cfg[3]
        rew[b] = r
        term[b] = dead
        trunc[b] = (not dead) and K[b] + n > n_steps
"""


def driver_for(loop_module: Any) -> Any:
    """The generated, cached ``step_lanes`` of the loop module ``loop_module``."""
    text = _DRIVER.format(loop=loop_module.__name__, opts=options_source(JIT), omax=OBS_MAX)
    stem = "envdrv_" + loop_module.__name__.rsplit(".", 1)[-1].rsplit("_", 1)[0][5:]
    return load_module(stem[:40], text, [loop_module]).step_lanes


# -- domain randomisation ---------------------------------------------------------------
_DISTS = ("uniform", "normal", "list")  # a grid has no meaning per reset


class Randomizer:
    """Draws a scenario per reset: ``{"vehicle.mass": {"dist": "uniform", "low": .., "high":
    ..}, ...}`` with the distributions of a sweep's ``[parameters]`` (uniform, normal, list;
    a grid has no meaning per reset), and, when ``reseed``, a fresh ``seed`` (sensor noise,
    turbulence) from the same generator."""

    def __init__(self, base: Scenario, table: dict[str, Any] | None, reseed: bool) -> None:
        self.base = base
        self.params = [Parameter.parse(path, spec, "randomize", _DISTS)
                       for path, spec in (table or {}).items()]  # fmt: skip
        self.reseed = reseed
        self._dict = base.to_dict() if self.params else None
        if self.params:  # a bad path fails here, not at the first reset
            self.draw(np.random.default_rng(0))

    @property
    def active(self) -> bool:
        return bool(self.params) or self.reseed

    def draw(self, rng: np.random.Generator) -> Scenario:
        seed = int(rng.integers(2**63 - 1)) if self.reseed else self.base.seed
        if not self.params:
            return self.base.replace(seed=seed)
        d = copy.deepcopy(self._dict)
        assert d is not None
        for par in self.params:
            set_path(d, par.path, par.draw(rng, 0), "randomize")
        d["seed"] = seed
        return Scenario.from_dict(d, name=self.base.name)


# -- the lanes ----------------------------------------------------------------------------
_ROWS = ("P", "X", "SP", "SS", "AP", "AS", "WP", "WS", "EP", "ES", "AUX", "carry")
_PLANT_ROWS = ("x0", "vp", "dist", "nd", "segs", "nseg", "bounds")


class Lanes:
    """B lanes of ``scenario`` under ``controller``, ``n_env`` plant steps per env step."""

    def __init__(self, scenario: Scenario, controller: Any, batch: int, action_repeat: int,
                 cfg: np.ndarray) -> None:  # fmt: skip
        self.scenario = scenario
        self.controller = controller
        self.sim = sim = Simulation([scenario] * batch, controller)
        self.module = sim.module
        self.driver = driver_for(sim.module)
        self.batch = batch
        self.n_env = scenario.control_every * action_repeat
        self.control_dt = scenario.dt * self.n_env
        self.K = np.zeros(batch, dtype=np.int64)
        self.A = np.zeros((batch, 4), dtype=np.float32)
        self.active = np.ones(batch, dtype=np.uint8)
        self.idle = np.zeros(batch, dtype=np.uint8)
        self.obs = np.zeros((batch, N_OBS), dtype=np.float32)
        self.rew = np.zeros(batch)
        self.term = np.zeros(batch, dtype=np.bool_)
        self.trunc = np.zeros(batch, dtype=np.bool_)
        self.cfg = np.ascontiguousarray(cfg, dtype=np.float64)
        out = empty_series(batch, 1, sim.probe_idx.size, len(sim.aux_names))
        self._n_valid = np.zeros(batch, dtype=np.int64)
        self._init = {k: getattr(sim, k).copy() for k in _ROWS}
        self._head = (sim.record(out, self._n_valid), self.K, self.n_env, self.A)
        self._args_step = (*self._head, self.active, self.cfg, self.obs, self.rew, self.term,
                           self.trunc)  # fmt: skip
        self._args_look = (*self._head, self.idle, self.cfg, self.obs, self.rew, self.term,
                           self.trunc)  # fmt: skip

    def step(self) -> None:
        """Advance every lane whose ``active`` flag is set by one env step; refresh the
        observation of all, the reward and end flags of the active ones (the others' are
        left as they were)."""
        _run_threaded(self.driver, self.batch, self._args_step)

    def look(self) -> None:
        """Refresh every lane's observation without advancing any."""
        _run_threaded(self.driver, self.batch, self._args_look)

    def reset(self, idx: np.ndarray | slice, scenario: Scenario | None = None) -> None:
        """Restart lanes ``idx`` from t = 0: the batch's initial rows, or ``scenario``'s
        (another draw of the same structure), then refresh the observations."""
        sim = self.sim
        if scenario is None:
            for k in _ROWS:
                getattr(sim, k)[idx] = self._init[k][idx]
        else:
            one = Simulation([scenario], self.controller)
            if one.module is not self.module:
                why = "draws with the base scenario's sensors, actuators and wind"
                raise ConfigError("randomize", scenario.name, why)
            for k in _ROWS:
                dst, src = getattr(sim, k), getattr(one, k)
                if src.shape[1:] != dst.shape[1:]:
                    raise ConfigError(f"randomize ({k})", src.shape, f"the shape {dst.shape[1:]}")
                dst[idx] = src[0]
            for k in _PLANT_ROWS:
                dst, src = getattr(sim.plant, k), getattr(one.plant, k)
                if src.ndim > 1 and src.shape[1:] != dst.shape[1:]:
                    if src.ndim == 3 and src.shape[1] <= dst.shape[1]:
                        dst[idx] = 0.0
                        dst[idx, : src.shape[1]] = src[0]
                        continue
                    raise ConfigError(f"randomize ({k})", src.shape, f"the shape {dst.shape[1:]}")
                dst[idx] = src[0]
        self.K[idx] = 0

    @property
    def state(self) -> np.ndarray:
        """Plant state of every lane (B, 12), float64."""
        return self.sim.state

    def time(self) -> np.ndarray:
        return self.K * self.sim.plant.dt
