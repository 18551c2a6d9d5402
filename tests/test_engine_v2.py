"""Engine v2: user compiled controllers, the registry and its three ways in, composed
schemes, segments, the disk cache, a light import."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from quadafc import (
    AFCConfig,
    CascadeScheme,
    ConfigError,
    Scenario,
    Simulation,
    paper_disturbance,
    simulate,
)
from quadafc.cli import main
from quadafc.control import SCHEMES, get_scheme, register_scheme, unregister_scheme
from quadafc.control.registry import make_controller
from quadafc.sweeps import SweepSpec, run_sweep

ROOT = Path(__file__).resolve().parents[1]
SINE = paper_disturbance("sine")


def test_user_compiled_controller_equals_python_engine(user_pd):
    scn = Scenario(disturbances=SINE, duration=3.0)
    ctrl = user_pd.CascadedPD()
    a = simulate(scn, controller=ctrl)
    b = simulate(scn, controller=ctrl, engine="python")
    assert (a.engine, b.engine) == ("compiled", "python")
    for key in ("state", "u", "accel", "rotor_speed"):
        np.testing.assert_allclose(getattr(a, key), getattr(b, key), rtol=1e-12, atol=1e-12)
    assert a.outcomes[0] == "completed" and abs(a.state[0, -1, 2] - 1.0) < 0.05


def test_user_controller_sees_reference_derivatives(user_pd):
    """The PD feeds the reference's velocity and acceleration forward: along a
    minimum-jerk path it tracks far closer than without them."""
    from quadafc import MinimumJerk

    scn = Scenario(reference=MinimumJerk(2.0, -1.0, 1.5, 0.0, duration=3.0), duration=3.0)
    r = simulate(scn, controller=user_pd.CascadedPD())
    err = np.abs(r.reference[0, :, :3] - r.state[0, :, :3]).max()
    no_ff = user_pd.CascadedPD()
    no_ff.step = staticmethod(_pd_without_feed_forward(user_pd))
    no_ff.state_size = 12  # scratch for the reference without its derivatives
    r0 = simulate(scn, controller=no_ff, engine="python")
    err0 = np.abs(r0.reference[0, :, :3] - r0.state[0, :, :3]).max()
    assert err < 0.25 * err0, (err, err0)


def _pd_without_feed_forward(user_pd):
    import numba

    inner = user_pd.pd_step

    @numba.njit
    def step(p, x, meas, ref, u):  # the protocol allows no allocation: x is the scratch
        for i in range(12):
            x[i] = ref[i] if i < 4 else 0.0
        inner(p, x, meas, x, u)

    return step


def test_mixed_schemes_in_one_batch_equal_single_runs(user_pd):
    names = [*SCHEMES, "user_pd:CascadedPD"]
    scns = [Scenario(scheme=s, disturbances=SINE, duration=1.5, name=s) for s in names]
    batch = simulate(scns)
    for i, s in enumerate(scns):
        one = simulate(s)
        assert np.array_equal(batch.state[i], one.state[0]), s.scheme
        assert np.array_equal(batch.inertia[i], one.inertia[0]), s.scheme
    assert batch.probe_names[names.index("pid-ilafc")][:1] == ("IN_x",)
    assert batch.probe_names[names.index("pid")] == ()


@pytest.mark.parametrize("scheme", ["pid", "pid-ilafc", "st-fpid-afc", "user_pd:CascadedPD"])
def test_segments_continue_bit_identically(scheme, user_pd):
    scns = [Scenario(scheme=scheme, disturbances=d, duration=2.0, control_dt=0.002)
            for d in (SINE, paper_disturbance("pulse"), ())]  # fmt: skip
    ctrl = make_controller(scheme)
    whole = Simulation(scns, ctrl, metrics=True)
    ref = whole.advance(None, save_every=3)
    parts = Simulation(scns, ctrl, metrics=True)
    segs = [parts.advance(n, save_every=3) for n in (1, 776, 2, 500)]
    segs.append(parts.advance(None, save_every=3))
    assert parts.done and whole.done
    for key in ("state", "u", "probes", "accel"):
        joined = np.concatenate([s[key] for s in segs], axis=1)
        assert np.array_equal(joined, ref[key]), key
    assert np.array_equal(parts.carry, whole.carry) and np.array_equal(parts.X, whole.X)
    assert np.array_equal(parts.acc, whole.acc)
    # snapshot / restore: going back and stepping again gives the same bits
    again = Simulation(scns, ctrl)
    again.advance(900, save_every=0)
    snap = again.snapshot()
    first = again.advance(300)
    again.restore(snap)
    second = again.advance(300)
    assert np.array_equal(first["state"], second["state"])


def test_registered_scheme_runs_by_name_and_is_listed(user_pd, capsys):
    register_scheme("my-pd", user_pd.CascadedPD, "a user PD")
    try:
        with pytest.raises(ConfigError, match="not yet registered"):
            register_scheme("my-pd", user_pd.CascadedPD)
        a = simulate(Scenario(scheme="my-pd", controller={"kp": 5.0}, duration=1.0))
        b = simulate(Scenario(duration=1.0), controller=user_pd.CascadedPD(kp=5.0))
        assert np.array_equal(a.state, b.state)
        assert main(["schemes"]) == 0
        out = capsys.readouterr().out
        assert "my-pd" in out and "a user PD" in out and "pid-ilafc" in out
    finally:
        unregister_scheme("my-pd")
    with pytest.raises(ConfigError, match="scheme"):
        Scenario(scheme="my-pd")


def test_builtins_are_registered_like_any_scheme():
    for name, scheme in SCHEMES.items():
        entry = get_scheme(name)
        assert entry.source == "built-in" and entry.factory() is scheme
        assert isinstance(scheme, CascadeScheme)


def test_toml_import_path_with_options(tmp_path, user_pd, monkeypatch):
    monkeypatch.setenv("QUADAFC_ALLOW_IMPORT", "user_pd")  # the module is not beside the file
    f = tmp_path / "s.toml"
    f.write_text('scheme = "user_pd:CascadedPD"\nduration = 1.0\n[controller]\nkp = 5.0\n')
    scn = Scenario.from_toml(f)
    a = simulate(scn)
    b = simulate(Scenario(duration=1.0), controller=user_pd.CascadedPD(kp=5.0))
    assert np.array_equal(a.state, b.state)
    assert main(["run", str(f), "--out", str(tmp_path / "out"), "--no-plot"]) == 0
    f.write_text('scheme = "user_pd:CascadedPD"\nduration = 1.0\n[controller]\ngain = 5.0\n')
    with pytest.raises(ConfigError) as e:
        simulate(Scenario.from_toml(f))
    assert e.value.field == "controller.gain"  # the unknown option named
    f.write_text('scheme = "user_pd:Nope"\n')
    with pytest.raises(ConfigError, match="attribute 'Nope'"):
        Scenario.from_toml(f)


def test_a_composition_the_paper_does_not_have():
    """Fuzzy gain schedule + learned inertia, composed without editing the package."""
    mix = CascadeScheme(gains="fuzzy", afc=True, inertia="learned", name="st-fpid-ilafc")
    assert "from quadafc.control.learning import learn" in mix.source()
    assert "fuzzy_inertia import" not in mix.source()
    assert "afc import" not in SCHEMES["pid"].source()
    scn = Scenario(disturbances=SINE, duration=3.0, afc=AFCConfig(inertia_factor=1.4))
    r = simulate(scn, controller=mix)
    st = simulate(scn.replace(scheme="st-fpid-afc"))
    il = simulate(scn.replace(scheme="pid-ilafc"))
    assert r.outcomes[0] == "completed"
    assert not np.array_equal(r.state, st.state) and not np.array_equal(r.state, il.state)
    z_in = r.inertia[0, :, 2]
    # recorded after the first sample's update: within 1 % of the crude IN, then it learns
    assert z_in[0] == pytest.approx(1.4 * 0.65, rel=0.01) and np.ptp(z_in) > 0.05


def test_dependencies_follow_the_composition():
    from quadafc._jit import dependencies

    def files(name):
        mod = SCHEMES[name].module()
        return {p.name for p in dependencies([mod])}

    pid, ilafc, st = files("pid"), files("pid-ilafc"), files("st-fpid")
    assert "pid.py" in pid and "learning.py" not in pid and "fuzzy.py" not in pid
    assert "learning.py" in ilafc and "fuzzy_inertia.py" not in ilafc
    assert {"selftuning.py", "fuzzy.py"} <= st and "cli.py" not in st | ilafc | pid


def test_entry_point_scheme(installed_plugin):
    code = (
        "import quadafc as qa\n"
        "print('test-pd' in qa.scheme_names())\n"
        "print(qa.simulate(qa.Scenario(scheme='test-pd', duration=0.5)).outcomes[0])\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["True", "completed"], out.stderr
    listing = subprocess.run([sys.executable, "-m", "quadafc.cli", "schemes"],
                             capture_output=True, text=True, check=True).stdout  # fmt: skip
    assert "test-pd" in listing and "entry point" in listing
    # installed into a temporary target, not into this environment: a process without
    # that target on its path (a `quadafc benchmark` run beside the tests) never sees it
    from importlib.metadata import distribution

    clean = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    listing = subprocess.run([sys.executable, "-m", "quadafc.cli", "schemes"], env=clean,
                             capture_output=True, text=True, check=True).stdout  # fmt: skip
    assert "test-pd" not in listing
    where = Path(distribution("quadafc-testpd").locate_file("")).resolve()
    assert not where.is_relative_to(Path(sys.prefix).resolve()), where


def test_user_scheme_on_a_dask_cluster_equals_in_process(installed_plugin, tmp_path):
    spec = SweepSpec.from_dict({
        "samples": 4, "seed": 5, "chunk_size": 2,
        "schemes": ["test-pd", "quadafc_testpd:CascadedPD", "pid-afc"],
        "base": {"duration": 1.0},
        "parameters": {"vehicle.mass": {"dist": "uniform", "low": 0.5, "high": 0.8}},
    })  # fmt: skip
    local = run_sweep(spec)
    dask = run_sweep(spec, tmp_path / "d", workers=2)
    pd.testing.assert_frame_equal(local, dask, check_exact=True)
    assert set(local.outcome) == {"completed"} and len(local) == 12


_STALE_PKG = {
    "stalepkg/__init__.py": "",
    # a sibling top-level module, not part of the controller's package: still hashed
    "stalehelper.py": "import numba\n\n\n@numba.njit\ndef thrust():\n    return {value}\n",
    "stalepkg/ctl.py": textwrap.dedent("""\
        import numba
        import numpy as np

        import quadafc as qa
        from stalehelper import thrust


        @numba.njit
        def step(p, x, meas, ref, u):
            u[0] = thrust()
            u[1] = u[2] = u[3] = 0.0


        class Const(qa.NumbaController):
            step = staticmethod(step)
            needs_accel = False
        """),
}
_PROBE = textwrap.dedent("""\
    import sys
    import quadafc as qa
    from quadafc.sim.loop import loop_module
    if len(sys.argv) > 1:
        import quadafc.cli  # more of quadafc imported: the key must not change
    from stalepkg.ctl import Const
    r = qa.simulate(qa.Scenario(duration=0.01), controller=Const())
    stats = loop_module(Const()).run_batch.stats
    print(r.u[0, 0, 0], sum(stats.cache_hits.values()), sum(stats.cache_misses.values()))
    """)


def _probe(pkg_root: Path, cache: Path, *extra: str) -> tuple[list[str], str]:
    env = {**os.environ, "QUADAFC_CACHE_DIR": str(cache), "PYTHONPATH": str(pkg_root)}
    p = subprocess.run([sys.executable, "-c", _PROBE, *extra], capture_output=True, text=True,
                       env=env, check=True)  # fmt: skip
    return p.stdout.split(), p.stderr


def test_cache_is_reused_across_processes_and_never_stale(tmp_path):
    """Process 1 compiles (and says so), process 2 loads the machine code (Numba's cache
    statistics, no timing), and after an edit of a module the loop inlines, process 3 runs
    the new code instead of the cached one."""
    for rel, text in _STALE_PKG.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text.format(value=1.5) if "{value}" in text else text)
    cache = tmp_path / "cache"
    out1, err1 = _probe(tmp_path, cache)
    assert out1[0] == "1.5" and int(out1[2]) > 0 and "compiling kernels for Const" in err1
    out2, err2 = _probe(tmp_path, cache, "with-cli")
    assert out2 == ["1.5", out2[1], "0"] and int(out2[1]) > 0 and "compiling" not in err2
    (tmp_path / "stalehelper.py").write_text(_STALE_PKG["stalehelper.py"].format(value=2.5))
    out3, _ = _probe(tmp_path, cache)
    assert out3[0] == "2.5"


_TWIN = textwrap.dedent("""\
    import quadafc as qa
    from quadafc.sim.loop import loop_module
    from user_pd import CascadedPD
    print("ready", flush=True)
    qa.simulate(qa.Scenario(duration=0.01), controller=CascadedPD())
    stats = loop_module(CascadedPD()).run_batch.stats
    print(sum(stats.cache_hits.values()), sum(stats.cache_misses.values()))
    """)


def test_processes_needing_a_kernel_at_once_compile_it_once(tmp_path, monkeypatch, user_pd):
    """Two processes start the same uncompiled loop together: one compiles it (a cache
    miss), the other waits on the module's lock and loads that machine code (hits only).
    The test holds the lock until both have started, so without it they would both
    compile."""
    import fcntl

    from quadafc.sim.loop import loop_module

    cache = tmp_path / "cache"
    monkeypatch.setenv("QUADAFC_CACHE_DIR", str(cache))
    lock = Path(loop_module(user_pd.CascadedPD()).__file__).with_suffix(".lock")
    env = {**os.environ, "PYTHONPATH": str(ROOT / "examples")}
    with open(lock, "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        procs = [subprocess.Popen([sys.executable, "-c", _TWIN], stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True, env=env)
                 for _ in range(2)]  # fmt: skip
        for p in procs:
            assert p.stdout.readline().strip() == "ready", p.stderr.read()
    outs = [p.communicate() for p in procs]
    assert all(p.returncode == 0 for p in procs), [e for _, e in outs]
    (hits_a, misses_a), (hits_b, misses_b) = sorted(
        (int(h), int(m)) for h, m in (o.split() for o, _ in outs)
    )
    assert hits_a == 0 and misses_a > 0  # compiled
    assert hits_b > 0 and misses_b == 0  # loaded what the other compiled


def test_import_is_light_and_versioned():
    code = ("import sys, quadafc, importlib.metadata as m\n"
            "print('numba' in sys.modules, 'pandas' in sys.modules, 'dask' in sys.modules)\n"
            "print(quadafc.__version__ == m.version('quadafc'))\n")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False", "False", "True"], out.stderr


class _OnlyThrust:
    """A compiled controller that writes only U1 and allocates nothing."""

    needs_accel = False

    def params(self, scenario):
        return np.array([scenario.vehicle.mass * scenario.vehicle.gravity])

    def init_state(self, scenario):
        return np.zeros(0)


def test_outputs_left_unwritten_are_zero_and_engines_agree():
    import numba

    @numba.njit
    def step(p, x, meas, ref, u):
        u[0] = p[0]

    ctrl = _OnlyThrust()
    ctrl.step = step
    scn = Scenario(duration=0.5, initial_state=(0.0, 0.0, 1.0) + (0.0,) * 9)
    a = simulate(scn, controller=ctrl)
    b = simulate(scn, controller=ctrl, engine="python")
    assert np.array_equal(a.u, b.u) and np.all(a.u[0, :, 1:] == 0.0)
    assert a.outcomes[0] == "completed"


def test_broken_compiled_steps_are_refused_in_one_line():
    import numba

    @numba.njit
    def allocating(p, x, meas, ref, u):
        tmp = np.zeros(4)
        u[:] = tmp

    @numba.njit
    def three(p, x, u):
        u[0] = 0.0

    for step, needle in ((allocating, "allocating no array"), (three, "step(p, x, meas, ref, u)")):
        ctrl = _OnlyThrust()
        ctrl.step = step
        with pytest.raises(ConfigError, match=re.escape(needle)) as e:
            simulate(Scenario(duration=0.01), controller=ctrl)
        assert "\n" not in str(e.value)


def test_a_registered_scheme_with_per_scenario_options_is_one_batch(user_pd):
    register_scheme("pd-opts", user_pd.CascadedPD, overwrite=True)
    try:
        scns = [Scenario(scheme="pd-opts", controller={"kp": kp}, duration=1.0, name=str(kp))
                for kp in (3.0, 4.0, 5.0)]  # fmt: skip
        from quadafc.sim import engine

        ctrls = [engine.controller_for(s) for s in scns]
        assert len(engine._groups(ctrls, scns)) == 1  # one compiled call, three parameter rows
        batch = simulate(scns)
        for i, s in enumerate(scns):
            assert np.array_equal(batch.state[i], simulate(s).state[0]), s.name
        assert not np.array_equal(batch.state[0], batch.state[2])
    finally:
        unregister_scheme("pd-opts")


def test_precompile_workers_fill_the_cache(tmp_path):
    """The worker interpreters really compile (their failures are only logged, so this
    checks the cache afterwards), also for scenarios with a metrics window."""
    (tmp_path / "twoctl.py").write_text(
        textwrap.dedent("""\
        from user_pd import CascadedPD


        class WithAccel(CascadedPD):
            needs_accel = True  # another loop (the sensor stage computes alpha')
        """)
    )
    code = textwrap.dedent("""\
        import quadafc as qa
        from quadafc._jit import is_compiled
        from quadafc.analysis.metrics import MetricsConfig
        from quadafc.sim.loop import _lane_module_for, loop_module, precompile
        from twoctl import CascadedPD, WithAccel
        scn = qa.Scenario(duration=2.0, metrics=MetricsConfig(window=(1.0, 2.0)))
        pairs = [(CascadedPD(), scn), (WithAccel(), scn, True)]  # the second also in lanes
        precompile(pairs)
        print(*[is_compiled(loop_module(p[0]), "run_batch") for p in pairs])
        print(*[is_compiled(_lane_module_for(p[0], scn), "run_batch") for p in pairs])
        """)
    env = {**os.environ, "QUADAFC_CACHE_DIR": str(tmp_path / "cache"), "QUADAFC_NUM_THREADS": "2",
           "PYTHONPATH": os.pathsep.join([str(tmp_path), str(ROOT / "examples")])}  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         check=True)  # fmt: skip
    assert out.stdout.split() == ["True", "True", "False", "True"], out.stderr
    assert "in 2 processes" in out.stderr


def test_sweep_refuses_bad_controller_options_before_writing(tmp_path, user_pd):
    spec = SweepSpec.from_dict({
        "samples": 2, "seed": 1, "schemes": ["user_pd:CascadedPD"],
        "base": {"duration": 0.5, "controller": {"gain": 1.0}},
        "parameters": {"vehicle.mass": {"dist": "uniform", "low": 0.5, "high": 0.8}},
    })  # fmt: skip
    with pytest.raises(ConfigError) as e:
        run_sweep(spec, tmp_path / "out")
    assert e.value.field == "controller.gain" and not (tmp_path / "out").exists()


def test_segments_recorded_differently_are_refused():
    ctrl = make_controller("pid")
    sim = Simulation([Scenario(duration=0.1)], ctrl)
    segs = [sim.advance(30, save_every=1), sim.advance(None, save_every=10)]
    with pytest.raises(ConfigError, match="segments"):
        sim.result(segs)
