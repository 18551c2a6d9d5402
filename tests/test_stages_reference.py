"""The realistic stages (IMU and pose sensor, rotors and motors, wind) reproduce the frozen
outputs of tests/data/stages_v1_reference.npz, made by the scalar loop of commit 624f214
before the engine became a pipeline (tests/data/make_stages_reference.py builds the batches:
the one copy of them, imported here).

Tolerance: as tests/test_engine_reference.py (``rtol = 1e-12`` with an absolute floor of
1e-12 of each quantity's scale, per column of the last axis) for the scalar loop, and
``LANES_RTOL`` for the lane kernel, which reproduces the scalar loop to roundoff, not to the
bit (tests/test_lane_kernel.py says why): measured when engine v3 first ran the realistic
stages in lanes, at most 4.3e-13 of a quantity's scale (PID-FLAFC under all of them, the
stages' recorded columns), 2e-13 for PID-AFC; integer arrays exactly.

The lane kernel runs the batches with every stage at once (``all_*``): each stage's lane
code is in them, and each further combination would cost one more compile of about a
minute on a cold cache for no code that ``all_*`` and the ideal-stage lane tests do not run.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

DATA = Path(__file__).resolve().parent / "data"


def _load(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, DATA / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


ref_mod = _load("make_stages_reference")
with np.load(ref_mod.REFERENCE_FILE) as _npz:
    REF = {k: _npz[k] for k in _npz.files}
BATCHES = ref_mod.batches()
RTOL = 1e-12
LANES_RTOL = 2e-12  # about 5x the largest measured difference (see the module docstring)


def _check(actual: np.ndarray, ref: np.ndarray, key: str, rtol: float) -> None:
    assert actual.shape == ref.shape, f"{key}: shape {actual.shape}, reference {ref.shape}"
    if ref.dtype.kind != "f":
        np.testing.assert_array_equal(actual, ref, err_msg=key)
        return
    fin = np.where(np.isfinite(ref), np.abs(ref), 0.0)
    whole = float(fin.max(initial=0.0))
    cols = fin.max(axis=tuple(range(ref.ndim - 1)), initial=0.0) if ref.ndim > 1 else [whole]
    for j, scale in enumerate(np.atleast_1d(cols)):
        atol = rtol * max(float(scale), 1e-3 * whole)
        a = actual[..., j] if ref.ndim > 1 else actual
        r = ref[..., j] if ref.ndim > 1 else ref
        np.testing.assert_allclose(a, r, rtol=rtol, atol=atol, equal_nan=True,
                                   err_msg=f"{key}[..., {j}]")  # fmt: skip


@pytest.mark.parametrize("batch", sorted(BATCHES))
def test_scalar_loop_reproduces_the_frozen_stages(batch: str) -> None:
    out = ref_mod.outputs(BATCHES[batch], "scalar")
    for name, v in out.items():
        _check(v, REF[f"{batch}_{name}"], f"{batch}_{name}", RTOL)


@pytest.mark.parametrize("batch", sorted(b for b in BATCHES if b.startswith("all_")))
def test_lane_kernel_reproduces_the_frozen_stages(batch: str) -> None:
    out = ref_mod.outputs(BATCHES[batch], "lanes")
    for name, v in out.items():
        _check(v, REF[f"{batch}_{name}"], f"{batch}_{name}", LANES_RTOL)


def test_the_reference_holds_what_it_says() -> None:
    """Every batch and array is stored, and the runs completed (a frozen divergence would
    compare nothing after it)."""
    names = ("state", "u", "rotor_speed", "aux", "n_valid", "outcome", "metrics")
    assert {f"{b}_{n}" for b in BATCHES for n in names} <= set(REF)
    for b in BATCHES:
        assert REF[f"{b}_outcome"].all(), b
        assert REF[f"{b}_aux"].shape[2] > 0, b  # every combination records columns


def test_lanes_diverging_at_different_times_under_every_stage() -> None:
    """Some lanes of the all-stages PID-AFC batch leave a tight position bound at different
    times (their bound differs), the others run on: outcomes, failure times and states, the
    stage states written back and the samples before each failure are the scalar loop's."""
    from quadafc import simulate
    from quadafc.scenario import DivergenceCriteria

    scns = list(BATCHES["all_pid_afc"])
    for i in (0, 3, 8, 9, 17):
        scns[i] = scns[i].replace(divergence=DivergenceCriteria(max_position=0.4 + 0.1 * i))
    a = simulate(scns, save_every=10, kernel="scalar")
    b = simulate(scns, save_every=10, kernel="lanes")
    lost = [i for i, d in enumerate(a.divergences) if d is not None]
    assert len(lost) >= 3, lost  # the bounds are tight enough to be crossed
    assert len({a.divergences[i].time for i in lost}) == len(lost)  # at different times
    np.testing.assert_array_equal(a.n_valid, b.n_valid)
    for i in range(len(scns)):
        da, db = a.divergences[i], b.divergences[i]
        assert (da is None) == (db is None), i
        if da is not None:
            assert da.time == db.time, i
            np.testing.assert_allclose(db.state, da.state, rtol=LANES_RTOL, atol=1e-12)
        n = a.n_valid[i]
        for key in ("state", "u", "aux"):
            x, y = getattr(a, key)[i, :n], getattr(b, key)[i, :n]
            scale = max(float(np.abs(x).max(initial=0.0)), 1e-300)
            np.testing.assert_allclose(y, x, rtol=LANES_RTOL, atol=LANES_RTOL * scale,
                                       err_msg=f"{key} of lane {i}")  # fmt: skip
