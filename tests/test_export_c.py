"""``quadafc export-c`` and scheme ``c``: the controller as C, proven equal in the loop.

Every exportable scheme is written as C (double and float), compiled warning-free with the
strictest flags the issue names, checked to call nothing but libm, and run against its own
Numba step: one control sample from the same inputs (to 1e-12 of each output's scale, the
frozen engine reference's tolerance) and the paper's 20 s closed loop through
``scheme = "c"`` (the same tolerance on every state), the reference being the Numba step
quadafc simulates. float32 is held to the tolerance measured for it (docs/flight-code.md).
"""

from __future__ import annotations

import ctypes
import json
import shutil
import subprocess
from pathlib import Path

import numba
import numpy as np
import pytest

from quadafc import ConfigError, NumbaController, Scenario, paper_disturbance, simulate
from quadafc.cli import main
from quadafc.control.c_library import CLibraryController, c_compiler
from quadafc.control.protocol import step_function
from quadafc.control.registry import make_controller
from quadafc.export.c_emit import NotExportable, emit_step
from quadafc.export.c_library import library_files, write_library
from quadafc.records import M_ACC, M_STATE, M_T, M_TS, M_UPREV, N_MEAS, N_REF

PAPER = ("pid", "pid-afc", "pid-ilafc", "pid-flafc", "st-fpid", "st-fpid-afc")
SCHEMES = (*PAPER, "adrc", "indi", "smc")
STRICT = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2")
#: what the library may call: libm (and the compiler's own helpers for 64-bit integers)
LIBM = {f + s for f in ("sqrt", "rint", "fabs", "floor", "exp", "atan2", "sin", "cos", "tanh",
                        "pow") for s in ("", "f")}  # fmt: skip
CC = c_compiler()


def _export(name: str, real: str, root: Path, scenario: Scenario | None = None) -> Path:
    folder = root / f"{name}-{real}"
    files = library_files(make_controller(name), scenario or Scenario(), real=real, scheme=name)
    write_library(folder, files)
    return folder


@pytest.fixture(scope="module")
def libs(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[str, str], Path]:
    root = tmp_path_factory.mktemp("export")
    return {(n, r): _export(n, r, root) for n in SCHEMES for r in ("double", "float")}


def _cc(args: list[str], cwd: Path) -> None:
    r = subprocess.run([CC, *args], cwd=cwd, capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr


@pytest.mark.parametrize("real", ["double", "float"])
@pytest.mark.parametrize("name", SCHEMES)
def test_compiles_strict_and_calls_only_libm(libs, name, real):
    folder = libs[(name, real)]
    n = name.replace("-", "_")
    for src in (f"{n}.c", f"{n}_sil.c"):
        _cc([*STRICT, "-c", src, "-o", f"{src}.o"], folder)
    out = subprocess.run(["nm", "-u", f"{n}.c.o"], cwd=folder, capture_output=True, text=True,
                         check=True).stdout  # fmt: skip
    undefined = {line.split()[-1] for line in out.splitlines() if line.strip()}
    assert undefined <= LIBM, undefined - LIBM
    text = (folder / f"{n}.c").read_text() + (folder / f"{n}.h").read_text()
    for word in ("malloc", "calloc", "free("):
        assert word not in text
    # the header is the documented API
    header = (folder / f"{n}.h").read_text()
    for decl in (f"void {n}_init({n}_state *s);",
                 f"void {n}_step({n}_state *s, const {n}_real meas[], const {n}_real ref[], "
                 f"{n}_real u[]);", f"typedef {real} {n}_real;"):  # fmt: skip
        assert decl in header


@pytest.mark.parametrize("name", ["pid", "pid-ilafc", "st-fpid-afc"])
def test_crazyflie_wrapper_compiles_against_the_stubs(libs, name):
    n = name.replace("-", "_")
    folder = libs[(name, "float")]
    _cc([*STRICT, "-Icrazyflie/stubs", "-I.", "-c", f"crazyflie/controller_{n}.c", "-o",
         "cf.o"], folder)  # fmt: skip
    _cc([*STRICT, "-Icrazyflie/stubs", "-I.", "-shared", "-fPIC", "-o", "cf.so",
         f"crazyflie/controller_{n}.c", f"{n}.c", "-lm"], folder)  # fmt: skip
    lib = ctypes.CDLL(str(folder / "cf.so"))  # the entry points exist and link
    for sym in ("controllerOutOfTreeInit", "controllerOutOfTreeTest", "controllerOutOfTree"):
        assert getattr(lib, sym)


def _records(rng: np.random.Generator, k: int) -> tuple[np.ndarray, np.ndarray]:
    meas = np.zeros(N_MEAS)
    meas[M_T], meas[M_TS] = 0.01 * k, 0.01
    meas[M_STATE : M_STATE + 12] = rng.normal(0.0, 0.3, 12)
    meas[M_ACC : M_ACC + 6] = rng.normal(0.0, 1.0, 6)
    meas[M_UPREV : M_UPREV + 4] = (15.0, 0.01, -0.01, 0.005)
    ref = np.zeros(N_REF)
    ref[:4] = rng.normal(0.0, 1.0, 4)
    return meas, ref


@pytest.mark.parametrize("name", SCHEMES)
def test_one_sample_equals_the_numba_step(libs, name, tmp_path):
    """200 samples from random records, the C state re-synchronised after each, so every
    sample is compared from the same inputs: u and x to 1e-12 of their scale."""
    folder = libs[(name, "double")]
    ctl = make_controller(name)
    c = CLibraryController(folder)
    sil = getattr(c._lib, f"{c.c_name}_sil")
    dp = ctypes.POINTER(ctypes.c_double)
    sil.argtypes = [dp] * 5
    p = np.asarray(ctl.params(Scenario()), dtype=np.float64)
    np.testing.assert_array_equal(c.params(Scenario())[1:], p)  # the baked table, exactly
    x_py = np.asarray(ctl.init_state(Scenario()), dtype=np.float64)
    np.testing.assert_array_equal(c.init_state(Scenario()), x_py)
    x_c = x_py.copy()
    step = step_function(ctl)
    rng = np.random.default_rng(7)
    changed = 0.0
    for k in range(200):
        meas, ref = _records(rng, k)
        u_py, u_c = np.zeros(4), np.zeros(4)
        x_before = x_py.copy()
        step(p, x_py, meas, ref, u_py)
        sil(*(a.ctypes.data_as(dp) for a in (p, x_c, meas, ref, u_c)))
        np.testing.assert_allclose(u_c, u_py, rtol=1e-12, atol=1e-12 * (1 + np.abs(u_py).max()))
        np.testing.assert_allclose(x_c, x_py, rtol=1e-12, atol=1e-12 * (1 + np.abs(x_py).max()))
        changed = max(changed, float(np.abs(x_py - x_before).max()))
        x_c[:] = x_py
    assert changed > 0.0 and np.abs(u_py).max() > 0.0  # the comparison saw a live controller


def _paper(name: str) -> Scenario:
    return Scenario(scheme=name, disturbances=paper_disturbance("pulse"))


def _loop_pair(folder: Path, name: str) -> tuple[np.ndarray, np.ndarray, object, object]:
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("QUADAFC_KERNEL", "scalar")
        ref = simulate(_paper(name), controller=make_controller(name))
        got = simulate(_paper(name), controller=CLibraryController(folder))
    return ref.state, got.state, ref, got


@pytest.mark.parametrize("name", SCHEMES)
def test_closed_loop_double_equals_numba(libs, name):
    """The paper's 20 s run under the pulse disturbance: every state to 1e-12 of its scale."""
    want, got, ref, run = _loop_pair(libs[(name, "double")], name)
    assert list(run.outcomes) == list(ref.outcomes)
    scale = np.abs(want).max(axis=(0, 1))
    assert np.all(np.abs(got - want) <= 1e-12 * (1 + scale)), np.abs(got - want).max()


#: float32 in the closed loop: the largest state difference measured over the paper's runs,
#: in units of each state's scale, was 2.4e-5 (ST-FPID; docs/flight-code.md has the table):
#: held to 4x that
FLOAT_TOL = 1e-4


@pytest.mark.parametrize("name", SCHEMES)
def test_closed_loop_float_within_the_measured_tolerance(libs, name):
    want, got, ref, run = _loop_pair(libs[(name, "float")], name)
    assert list(run.outcomes) == list(ref.outcomes)
    scale = np.abs(want).max(axis=(0, 1))
    d = np.abs(got - want).max(axis=(0, 1)) / (1 + scale)
    assert d.max() <= FLOAT_TOL
    assert d.max() > 1e-9  # float really ran: double would agree to 1e-14
    z_iae = [float(np.abs(r.state[0, :, 2] - 1.0).mean()) for r in (ref, run)]
    assert abs(z_iae[1] - z_iae[0]) <= 1e-3 * z_iae[0]


def test_scheme_c_in_a_batch_and_from_a_file(libs, tmp_path):
    """scheme = "c" in a scenario file (the library under its folder), in a batch of two."""
    lib = tmp_path / "lib"
    shutil.copytree(libs[("pid", "double")], lib)
    f = tmp_path / "s.toml"
    f.write_text('scheme = "c"\n[controller]\nlibrary = "lib"\n')
    scn = Scenario.from_toml(f)
    assert scn.controller["library"] == str(lib.resolve())
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("QUADAFC_KERNEL", "scalar")
        two = [scn, scn.replace(disturbances=paper_disturbance("pulse"))]
        got = simulate(two)
        want = simulate([s.replace(scheme="pid", controller={}) for s in two])
    assert np.abs(got.state - want.state).max() <= 1e-12 * (1 + np.abs(want.state).max())
    outside = tmp_path / "elsewhere" / "s.toml"
    outside.parent.mkdir()
    outside.write_text(f'scheme = "c"\n[controller]\nlibrary = "{lib}"\n')
    with pytest.raises(ConfigError, match=r"controller.library.*--allow-import c"):
        Scenario.from_toml(outside)


def test_export_is_reproducible_and_hashed(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    from quadafc.export import c_emit

    assert main(["export-c", "pid-ilafc", "--out", str(a), "-q"]) == 0
    c_emit._SOURCES.clear()  # the second export rewrites the step again, from nothing
    assert main(["export-c", "pid-ilafc", "--out", str(b), "-q"]) == 0
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    for rel in files:
        if rel.name != "manifest.json":  # (the results folder's record: time and argv)
            assert (a / rel).read_bytes() == (b / rel).read_bytes(), rel
    info = json.loads((a / "export.json").read_text())
    assert f"content hash: {info['content_hash']}" in (a / "pid_ilafc.h").read_text()
    # other parameters: another table and another hash
    s = tmp_path / "heavy.toml"
    s.write_text("[vehicle]\nmass = 3.0\n")
    assert main(["export-c", "pid-ilafc", str(s), "--out", str(tmp_path / "c"), "-q"]) == 0
    other = json.loads((tmp_path / "c" / "export.json").read_text())
    assert other["content_hash"] != info["content_hash"]
    assert (tmp_path / "c" / "pid_ilafc.c").read_text() != (a / "pid_ilafc.c").read_text()


def test_refusals_are_one_line(tmp_path, capsys):
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep")
    assert main(["export-c", "pid", "--out", str(foreign)]) == 2
    assert (foreign / "notes.txt").read_text() == "keep"
    assert main(["export-c", "c", "--out", str(tmp_path / "x")]) == 2
    assert main(["export-c", "pid", "--name", "9lives", "--out", str(tmp_path / "y")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all(e.startswith("quadafc: error:") for e in err)
    with pytest.raises(ConfigError, match="export-c"):
        CLibraryController(tmp_path)
    from quadafc.results_folder import locked

    busy = tmp_path / "busy"
    with locked(busy):  # another command writing there: refused at once, nothing written
        assert main(["export-c", "pid", "--out", str(busy)]) == 2
    assert not busy.exists()
    assert "another one holds" in capsys.readouterr().err


@numba.njit
def _allocating_step(p, x, meas, ref, u):
    buf = np.zeros(4)
    u[0] = buf[0] + p[0]


class _Allocating(NumbaController):
    step = staticmethod(_allocating_step)
    state_size = 1


@numba.njit
def _pd_step(p, x, meas, ref, u):
    e = ref[2] - meas[M_STATE + 2]
    d = e - x[0] if x[1] != 0.0 else 0.0
    x[0] = e
    x[1] = 1.0
    u[0] = p[0] + p[1] * e + p[2] * d / meas[M_TS]


class _PD(NumbaController):
    """A user's controller: exported like the built-in ones."""

    step = staticmethod(_pd_step)
    state_size = 2

    def params(self, scenario):
        return np.array([9.81 * scenario.vehicle.mass, 4.0, 0.5])


def test_a_users_controller_exports_and_one_outside_the_subset_is_refused(tmp_path):
    with pytest.raises(NotExportable, match=r"np\.zeros"):
        emit_step(_Allocating())
    ctl = _PD()
    files = library_files(ctl, Scenario(), name="user_pd")
    write_library(tmp_path, files)
    _cc([*STRICT, "-c", "user_pd.c", "-o", "o.o"], tmp_path)
    c = CLibraryController(tmp_path)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("QUADAFC_KERNEL", "scalar")
        want = simulate(Scenario(duration=2.0), controller=ctl)
        got = simulate(Scenario(duration=2.0), controller=c)
    assert np.abs(got.state - want.state).max() <= 1e-12 * (1 + np.abs(want.state).max())
    assert np.abs(want.state[0, :, 2]).max() > 0.1  # it flew


@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None,
                    reason="arm-none-eabi-gcc not installed (.ci/run installs it)")  # fmt: skip
def test_cortex_m4f_builds_and_float32_code_size(libs):
    """Every float library builds for a Cortex-M4F, warning-free; PID-ILAFC fits 4 KB of
    code (.text; the parameter tables are .rodata), built as the issue says."""
    flags = ["-mcpu=cortex-m4", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard", "-mthumb", *STRICT]
    for name in SCHEMES:  # every one builds warning-free for the Cortex-M4F
        n = name.replace("-", "_")
        r = subprocess.run(["arm-none-eabi-gcc", *flags, "-c", f"{n}.c", "-o", "m4.o"],
                           cwd=libs[(name, "float")], capture_output=True, text=True,
                           check=False)  # fmt: skip
        assert r.returncode == 0, (name, r.stderr)
    folder = libs[("pid-ilafc", "float")]
    out = subprocess.run(["arm-none-eabi-size", "-A", "m4.o"], cwd=folder, capture_output=True,
                         text=True, check=True).stdout  # fmt: skip
    sizes = {ln.split()[0]: int(ln.split()[1]) for ln in out.splitlines()
             if ln.startswith(".")}  # fmt: skip
    assert 1000 < sizes[".text"] <= 4096, sizes
    assert sizes.get(".data", 0) == 0 and sizes.get(".bss", 0) == 0  # nothing that changes


def test_flight_code_study(tmp_path):
    """The study's machinery on one scheme and 1 s runs: its numbers are the ones the tests
    above pin (double equal to Numba, float close but not equal), its files complete."""
    import dataclasses

    from quadafc.study.flight_code import FlightCodeConfig, run_flight_code
    from quadafc.study.flight_code_report import write_flight_code

    cfg = dataclasses.replace(FlightCodeConfig.quick_config(), schemes=("pid",), duration=1.0,
                              timing_calls=200)  # fmt: skip
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("QUADAFC_KERNEL", "scalar")
        res = run_flight_code(cfg, tmp_path / "build")
    p = res.precision
    assert len(p) == 2 * 3 and set(p.real) == {"double", "float"}
    assert p[p.real == "double"].max_state_diff.max() <= 1e-12
    assert 1e-9 < p[p.real == "float"].max_state_diff.max() <= FLOAT_TOL
    assert (res.timing[["numba_ns", "c_double_ns", "c_float_ns"]] > 0).all(axis=None)
    if shutil.which("arm-none-eabi-gcc"):
        m = res.mcu.iloc[0]
        assert 500 < m.text_bytes <= 4096 and m.step_instructions > 100 and m.step_loops == 0
    out = write_flight_code(res, tmp_path / "out")
    for rel in ("precision.csv", "timing.csv", "mcu.csv", "report.md", "report.html",
                "figures/flight_code.png", "libraries/pid-float/pid.h"):  # fmt: skip
        assert (out / rel).is_file(), rel
    assert "Cortex-M4F" in (out / "report.md").read_text()


def test_flight_code_flags_are_refused_in_one_line(tmp_path, capsys):
    assert main(["study", "--flight-code", "--fit-paper", "--out", str(tmp_path / "a")]) == 2
    assert main(["study", "--flight-code", "--seeds", "2", "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(e.startswith("quadafc: error:") for e in err)


def test_scheme_c_in_a_sweep(libs, tmp_path):
    """A sweep of scheme c over the vehicle's mass (the library's own gains fixed: how the
    flight code copes with the vehicle it meets), each run equal to a direct simulation."""
    import pandas as pd

    shutil.copytree(libs[("pid-ilafc", "double")], tmp_path / "lib")
    spec = tmp_path / "spec.toml"
    spec.write_text('name = "csil"\nsamples = 2\nseed = 1\nchunk_size = 2\nschemes = ["c"]\n'
                    '[base]\nduration = 2.0\n[base.controller]\nlibrary = "lib"\n[parameters]\n'
                    '"vehicle.mass" = { dist = "uniform", low = 0.6, high = 0.8 }\n')  # fmt: skip
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("QUADAFC_KERNEL", "scalar")
        assert main(["sweep", str(spec), "--out", str(tmp_path / "out"), "-q"]) == 0
        df = pd.concat(pd.read_parquet(f) for f in sorted((tmp_path / "out" / "parts").glob("*")))
        c = CLibraryController(tmp_path / "lib")
        for _, row in df.iterrows():
            scn = Scenario(duration=2.0)
            scn = scn.replace(vehicle=scn.vehicle.replace(mass=row["param.vehicle.mass"]))
            want = simulate(scn, controller=c).metrics(0)["axes"]["z"]["rms_error"]
            assert row["z.rms_error"] == pytest.approx(want, rel=1e-12)
    assert len(df) == 2 and (df.outcome == "completed").all()


def _data_module(name: str):
    import importlib.util
    import sys

    path = Path(__file__).parent / "data" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def test_the_subset_keeps_pythons_arithmetic(tmp_path):
    """Every construct the emitter accepts beyond the built-in schemes' (while, break,
    continue, run-time loops, // and % of negatives, powers, tuple helpers, min/max of
    three, chains, int() of negatives, a tuple indexed at run time), from 2,000 random
    records: the C equals the Numba step, sample by sample."""
    mod = _data_module("c_subset_controller")
    ctl = mod.Subset()
    write_library(tmp_path, library_files(ctl, Scenario(), name="subset"))
    _cc([*STRICT, "-c", "subset.c", "-o", "s.o"], tmp_path)
    c = CLibraryController(tmp_path)
    sil = c._lib.subset_sil
    dp = ctypes.POINTER(ctypes.c_double)
    sil.argtypes = [dp] * 5
    rng = np.random.default_rng(3)
    p = ctl.params(Scenario())
    seen = set()
    for _ in range(2000):
        meas = np.zeros(N_MEAS)
        meas[M_T], meas[M_TS] = rng.uniform(-0.5, 2.0), 0.01
        meas[M_STATE : M_STATE + 12] = rng.normal(0.0, 2.0, 12)
        ref = np.zeros(N_REF)
        ref[2] = rng.normal(0.0, 3.0)
        x_py = rng.normal(0.0, 1.0, 2)
        x_c, u_py, u_c = x_py.copy(), np.zeros(4), np.zeros(4)
        mod.step(p, x_py, meas, ref, u_py)
        sil(*(a.ctypes.data_as(dp) for a in (p, x_c, meas, ref, u_c)))
        np.testing.assert_allclose(u_c, u_py, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(x_c, x_py, rtol=1e-13, atol=1e-13)
        seen.add((u_py[2], x_py[1] > 0))  # n and the branch: many paths were taken
    assert len(seen) > 20


@pytest.mark.parametrize(("kind", "named"), [("whole", "np.sum"), ("shape", "shape"),
                                             ("random", "random")])  # fmt: skip
def test_constructs_outside_the_subset_are_named(kind, named):
    mod = _data_module("c_subset_controller")
    with pytest.raises(NotExportable, match=named):
        emit_step(mod.Refused(kind))
