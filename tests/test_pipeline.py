"""The pipeline (quadafc/sim/pipeline.py): one description of the loop's stages from which
both the scalar loop and the lane loop are generated.

Adding a part is writing it once: a disturbance kind and a sensor model defined here, in
this test module only, run in the lane kernel through the lane rewrite of their scalar
source, with no line of lane code, and give the scalar loop's numbers.
"""

from __future__ import annotations

import ast
import math
from pathlib import Path

import numba
import numpy as np
import pytest

from quadafc import ConfigError, Scenario, Simulation
from quadafc._layout import D_AMP, D_CHANNEL, D_KIND, D_START
from quadafc.model.dynamics import _derivative
from quadafc.records import M_ACC, M_STATE, M_T, M_TS, M_UPREV
from quadafc.signals.disturbances import Step, _disturbance_at
from quadafc.sim.engine import controller_for
from quadafc.sim.loop import LANE_WIDTH, Plant
from quadafc.sim.pipeline import ROLES, Pipeline
from quadafc.sim.stages import stages_for

KIND_RAMP = 7.0  # a kind the package does not have
QUANTUM = 0.01  # m: the test sensor's position resolution

JIT = {"nogil": True, "error_model": "numpy", "_nrt": False}


@numba.njit(**JIT)
def ramp_disturbance_at(table, n, t, out):
    """The package's disturbance kernel, plus a ramp kind: amp (t - start_time) after start_time."""
    _disturbance_at(table, n, t, out)
    for j in range(n):
        if table[j, D_KIND] == KIND_RAMP:
            v = table[j, D_AMP] * max(t - table[j, D_START], 0.0)
            mask = int(table[j, D_CHANNEL])
            for c in range(6):
                if mask & (1 << c):
                    out[c] += v


@numba.njit(**JIT)
def quantized_sensors(sp, ss, as_, c, t, ts, s, u, wr, vp, d, meas, scratch, aux):
    """The ideal sensors with positions rounded to QUANTUM (a coarse position fix)."""
    meas[M_T] = t
    meas[M_TS] = ts
    for i in range(12):
        meas[M_STATE + i] = s[i]
    for i in range(3):
        meas[M_STATE + i] = QUANTUM * math.floor(s[i] / QUANTUM + 0.5)
    _derivative(s, u[0], u[1], u[2], u[3], wr, vp, d, scratch)
    for i in range(6):
        meas[M_ACC + i] = scratch[6 + i]
    for i in range(4):
        meas[M_UPREV + i] = u[i]


def _run(scns, ctrl, pipeline, kernel, ramp):
    plant = Plant(scns)
    if ramp:  # the Step components become ramps of the same amplitude and start
        plant.dist[:, 0, D_KIND] = KIND_RAMP
    sim = Simulation(scns, ctrl, plant=plant, kernel=kernel, pipeline=pipeline)
    return sim.advance(None, save_every=5), sim


@pytest.fixture(scope="module")
def custom():
    n = 2 * LANE_WIDTH + 3
    scns = [Scenario(scheme="pid-afc", duration=1.5,
                     disturbances=(Step(amplitude=0.5 + 0.1 * i, start_time=0.2 + 0.05 * i,
                                        channels=("z", "x")),))
            for i in range(n)]  # fmt: skip
    ctrl = controller_for(scns[0])
    base = Pipeline.of(stages_for(scns[0], ctrl))
    pipe = base.replace(disturbance=ramp_disturbance_at, sensors=quantized_sensors)
    return scns, ctrl, base, pipe


def test_a_disturbance_kind_and_a_sensor_of_a_test_run_in_lanes(custom):
    scns, ctrl, base, pipe = custom
    a, sim_a = _run(scns, ctrl, pipe, "scalar", True)
    b, sim_b = _run(scns, ctrl, pipe, "lanes", True)
    assert sim_b.uses_lanes and not sim_a.uses_lanes
    for key in ("state", "u", "disturbance", "accel"):
        scale = np.abs(a[key]).max(axis=(0, 1))
        np.testing.assert_allclose(b[key], a[key], rtol=1e-12,
                                   atol=1e-12 * max(scale.max(), 1e-300), err_msg=key)  # fmt: skip
    np.testing.assert_array_equal(sim_a.status, sim_b.status)
    # and they are in effect: the disturbance grows as a ramp, and the sensor's rounding
    # changes the flight against the package's own stages
    t = np.arange(a["state"].shape[1]) * 5 * scns[0].dt
    late = t > 1.0
    want = (0.5 + 0.1 * np.arange(len(scns)))[:, None] * np.maximum(
        t[None, late] - (0.2 + 0.05 * np.arange(len(scns)))[:, None], 0.0
    )
    np.testing.assert_allclose(a["disturbance"][:, late, 2], want, rtol=1e-12)
    plain, _ = _run(scns, ctrl, base.replace(disturbance=ramp_disturbance_at), "scalar", True)
    assert np.abs(plain["state"] - a["state"]).max() > 1e-4


def test_roles_are_checked():
    base = Pipeline.of(stages_for(Scenario(), controller_for(Scenario())))
    with pytest.raises(ConfigError, match=r"pipeline.*roles among"):
        base.replace(gyro=quantized_sensors)
    with pytest.raises(ConfigError, match=r"pipeline.sensors.*14 positional"):
        base.replace(sensors=ramp_disturbance_at)
    sim_stages = stages_for(Scenario(), controller_for(Scenario()))._replace(wind=True)
    with pytest.raises(ConfigError, match=r"pipeline.*stages"):
        Simulation([Scenario()], controller_for(Scenario()), pipeline=Pipeline.of(sim_stages))


_LANE_NAMES = {
    "wind_lanes": "wind_step", "sensor_lanes": "sensor_step", "ctl_lanes": "ctl_step",
    "actuator_lanes": "actuator_step", "omega_r_lanes": "omega_r", "motor_lanes": "motor_step",
    "derivative_lanes": "derivative", "bad_accel_lanes": "bad_accel",
    "accumulate_lanes": "accumulate", "plant_lanes": "plant_step",
    "diverged_lanes": "diverged", "signals_lanes": "signals_at",
    "estimator_lanes": "estimator_step",
}  # fmt: skip


def _calls(path: Path, function: str, expand: dict[str, list[str]] | None = None) -> list[str]:
    """The stage calls of ``function`` in source order (lane names mapped to the scalar
    loop's), calls of ``expand``'s keys replaced by their own sequences."""
    tree = ast.parse(path.read_text())
    fn = next(n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == function)
    known = {r.alias for r in ROLES.values()} | {"ctl_step", "accumulate", "plant_step",
                                                  "signals_at"}  # fmt: skip
    out: list[str] = []

    class V(ast.NodeVisitor):
        def visit_Call(self, node: ast.Call) -> None:
            self.generic_visit(node)
            name = node.func.id if isinstance(node.func, ast.Name) else ""
            if expand and name in expand:
                out.extend(expand[name])
                return
            name = _LANE_NAMES.get(name, name)
            if name in known and (not out or out[-1] != name):
                out.append(name)

    V().visit(fn)
    return out


def test_both_loops_call_the_stages_in_one_order():
    """The two templates are the only places the order is written: they must agree."""
    sim = Path(__file__).resolve().parents[1] / "quadafc" / "sim"
    scalar = _calls(sim / "_loop_template.py", "run_lane")
    control = _calls(sim / "_lane_template.py", "_control_lanes")
    lanes = _calls(sim / "_lane_template.py", "_run_chunk", {"_control_lanes": control})
    assert scalar == lanes
    assert scalar[:5] == ["signals_at", "wind_step", "sensor_step", "estimator_step", "ctl_step"]
