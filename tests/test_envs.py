"""The Gymnasium environments (quadafc.envs, docs/envs.md)."""

import subprocess
import sys

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import quadafc as qa  # noqa: E402
import quadafc.envs  # noqa: E402  (registers the ids)
from quadafc.envs.core import QuadAFCEnv, QuadAFCVectorEnv  # noqa: E402

MASS = {"vehicle.mass": {"dist": "uniform", "low": 0.55, "high": 0.75}}


def short(task="hover", duration=0.3):
    return quadafc.envs.task_scenario(task).replace(duration=duration)


def rollout(env, actions, seed):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, r, term, trunc, _ = env.step(a)
        out.append(np.r_[obs, r, term, trunc])
        if term or trunc:
            break
    return out


@pytest.mark.parametrize("env_id", ["QuadAFC-Hover-v0", "QuadAFC-Track-v0"])
def test_check_env(env_id):
    from gymnasium.utils.env_checker import check_env

    env = gym.make(env_id, render_mode="rgb_array").unwrapped
    check_env(env)
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert env.observation_space.dtype == np.float32 and env.action_space.dtype == np.float32


def test_zero_residual_reproduces_simulate():
    """The PID-AFC through the residual action with a zero residual is simulate() to the bit
    (allowed: 1e-12), the state sampled at every env step."""
    for task in ("hover", "track"):
        scn = short(task, 2.0)
        env = QuadAFCEnv(scn, action="residual")
        env.reset(seed=0)
        states = [env.state.copy()]
        trunc = False
        while not trunc:
            _, _, term, trunc, _ = env.step(np.zeros(4, np.float32))
            assert not term
            states.append(env.state.copy())
        ref = qa.simulate(scn, save_every=scn.control_every).state[0]
        assert np.array(states).shape == ref.shape
        np.testing.assert_allclose(np.array(states), ref, rtol=0, atol=1e-12)


def test_action_repeat_and_truncation():
    env = QuadAFCEnv(short(duration=0.3), action_repeat=3)
    assert env.dt == pytest.approx(0.03)
    env.reset(seed=0)
    n = 0
    while True:
        *_, term, trunc, info = env.step(np.zeros(4, np.float32))
        n += 1
        if term or trunc:
            break
    assert (n, trunc, info["t"]) == (10, True, pytest.approx(0.3))


def test_determinism_per_seed():
    rng = np.random.default_rng(5)
    acts = rng.uniform(-0.3, 0.3, (30, 4)).astype(np.float32)
    a = rollout(QuadAFCEnv(short(), randomize=MASS), acts, seed=3)
    b = rollout(QuadAFCEnv(short(), randomize=MASS), acts, seed=3)
    c_env = QuadAFCEnv(short(), randomize=MASS)
    c = rollout(c_env, acts, seed=4)
    np.testing.assert_array_equal(np.array(a[1:]), np.array(b[1:]))
    assert not np.array_equal(np.array(a[1:]), np.array(c[1:]))
    assert 0.55 <= c_env.scenario.vehicle.mass <= 0.75
    assert c_env.scenario.vehicle.mass != qa.VehicleParams().mass


def test_vector_lanes_equal_single_envs():
    """Lane i of the vector env (seed s + i) equals a single env reset with s + i, across
    next-step autoresets (with randomisation: each lane draws with its own generator)."""
    b, n = 3, 45
    rng = np.random.default_rng(1)
    acts = rng.uniform(-0.5, 0.5, (n, b, 4)).astype(np.float32)
    scn = short(duration=0.2)  # 20 env steps per episode
    vec = QuadAFCVectorEnv(b, scn, randomize=MASS)
    obs, _ = vec.reset(seed=10)
    v_obs, v_rew, v_done = [obs], [], []
    for k in range(n):
        o, r, te, tr, _ = vec.step(acts[k])
        v_obs.append(o)
        v_rew.append(r)
        v_done.append(te | tr)
    for i in range(b):
        env = QuadAFCEnv(scn, randomize=MASS)
        o, _ = env.reset(seed=10 + i)
        np.testing.assert_array_equal(o, v_obs[0][i])
        done = False
        for k in range(n):
            if done:  # the vector env restarts this lane now, ignoring the action
                o, _ = env.reset()
                r, d = 0.0, False
            else:
                o, r, te, tr, _ = env.step(acts[k, i])
                d = te or tr
            np.testing.assert_array_equal(o, v_obs[k + 1][i])
            assert r == v_rew[k][i] and d == v_done[k][i]
            done = d
    assert any(d.any() for d in v_done)


def test_same_step_and_disabled_autoreset():
    scn = short(duration=0.05)  # 5 env steps
    vec = QuadAFCVectorEnv(2, scn, autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    first, _ = vec.reset(seed=0)
    a = np.full((2, 4), 0.2, np.float32)
    for k in range(4):
        _, _, _, trunc, info = vec.step(a)
        assert not trunc.any() and set(info) == {"t", "_t"} and info["_t"].all()
        np.testing.assert_allclose(info["t"], [0.01 * (k + 1)] * 2)  # 10 ms env steps
    obs, rew, _, trunc, info = vec.step(a)
    assert trunc.all() and info["_final_obs"].all() and rew.any()
    np.testing.assert_array_equal(obs, first)  # restarted in the same step
    assert not np.array_equal(info["final_obs"], first)
    # Gymnasium's SAME_STEP info: the ended lanes' own info, and the restarted lanes' time
    assert info["_final_info"].all() and info["final_info"]["_t"].all()
    np.testing.assert_allclose(info["final_info"]["t"], [0.05, 0.05])
    np.testing.assert_array_equal(info["t"], [0.0, 0.0])
    off = QuadAFCVectorEnv(2, scn, autoreset_mode="Disabled")
    off.reset(seed=0)
    for _ in range(5):
        off.step(a)
    obs, _ = off.reset(options={"reset_mask": np.array([True, False])})
    np.testing.assert_array_equal(obs[0], first[0])
    assert not np.array_equal(obs[1], first[1])


def test_terminated_on_divergence():
    env = QuadAFCEnv(short(duration=5.0), action="inputs")
    env.reset(seed=0)
    n = 0
    term = trunc = False
    while not (term or trunc):
        obs, r, term, trunc, _ = env.step(np.array([0.0, 1.0, 0.0, 0.0], np.float32))
        n += 1
    assert term and not trunc and n < 500
    assert np.isfinite(obs).all() and env.observation_space.contains(obs)
    assert r < -5.0  # the crash penalty


def test_rotor_speed_hover_and_registration():
    env = gym.make("QuadAFC-Hover-v0", action="rotor_speeds")
    env.reset(seed=0)
    for _ in range(50):  # a zero action is the hover speed: the vehicle only drifts with the
        obs, *_ = env.step(np.zeros(4, np.float32))  # disturbance
    assert np.abs(obs[:3]).max() < 0.5
    vec = gym.make_vec("QuadAFC-Track-v0", num_envs=4)
    assert isinstance(vec, QuadAFCVectorEnv) and vec.observation_space.shape == (4, 18)
    with pytest.raises(qa.ConfigError):
        QuadAFCEnv(action="torque")


def test_import_quadafc_without_gymnasium():
    code = "import sys, quadafc; assert 'gymnasium' not in sys.modules, 'gymnasium imported'"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_docs_page_runs(monkeypatch, capsys):
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    monkeypatch.chdir(root)
    ns: dict = {}
    for code in re.findall(r"```python\n(.*?)```", (root / "docs/envs.md").read_text(), re.S):
        exec(compile(code, "docs/envs.md", "exec"), ns)
    assert ns["obs"].shape == (1024, 18) and ns["total"] > 95.0
    assert len({s.vehicle.mass for s in ns["vec"].unwrapped.scenarios}) == 1024
