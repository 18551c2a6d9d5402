"""Today's engine reproduces the frozen reference outputs of tests/data/engine_v1_reference.npz.

The scenarios come from the builders in tests/data/make_engine_reference.py (the one copy of
them; its docstring says which engine produced the file and when regenerating it is
legitimate). One test per stored array, so a failure names what changed. The two batches
(the study's 17 runs, the sweep's 300) are simulated once per module.

Tolerance: ``rtol = 1e-12`` with ``atol = 1e-12 * scale``. The atol is needed because a
purely relative test demands bit-exact results wherever the reference is zero or nearly so
(the study's yaw, exactly zero because Ixx = Iyy cancels the coupling; U4; the inertia of
channels without AFC; errors passing through zero), where roundoff that is harmless at the
scale of the quantity is a large relative change. ``scale`` is the largest finite |value|
of each quantity (each column of the last axis: positions and angular rates, or rms jerk
and steady-state error, differ by orders of magnitude within one array), floored at 1e-3 of
the whole array's largest so that a quantity that is exactly zero today tolerates roundoff
at the array's scale. NaN (undefined metrics) must stay NaN; integer and string arrays
(outcomes, clipped rotor samples, names) must match exactly.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

RTOL = 1e-12
#: Accepted, measured fastmath reassociation of engine v2 (the composed-block loop): one
#: sample in the whole file differs by more than 1e-12: lane 128 of the sweep (pid-ilafc)
#: U2 at the final sample, -0.022947636220408 against -0.022947636220571 (1.6e-13 absolute,
#: 7e-12 relative, 2.7e-12 of the column's scale). LLVM contracts the learning update into
#: fused multiply-adds differently once the blocks are inlined in another order; the states
#: it feeds (sweep_state, sweep_final_state, sweep_inertia_final) still hold to 1e-12.
LOOSER = {"sweep_u_final": 1e-11}
FLOOR = 1e-3  # a quantity's scale is at least this fraction of its array's scale

DATA = Path(__file__).resolve().parent / "data"


def _load_builder() -> ModuleType:
    spec = importlib.util.spec_from_file_location(
        "make_engine_reference", DATA / "make_engine_reference.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


ref_mod = _load_builder()
with np.load(ref_mod.REFERENCE_FILE) as _npz:
    REF: dict[str, np.ndarray] = {k: _npz[k] for k in _npz.files}
STUDY_KEYS = sorted(k for k in REF if k.startswith("study_"))
SWEEP_KEYS = sorted(k for k in REF if k.startswith("sweep_"))


def _finite_max(a: np.ndarray, axis: tuple[int, ...] | None = None) -> np.ndarray:
    return np.max(np.where(np.isfinite(a), np.abs(a), 0.0), axis=axis, initial=0.0)


def atol_for(ref: np.ndarray) -> np.ndarray:
    """1e-12 x the scale of each quantity (see the module docstring): one value per column
    of the last axis, or a single value for a 0-d or 1-d array."""
    whole = float(_finite_max(ref))
    if ref.ndim < 2:
        return np.array([RTOL * whole])
    per_column = _finite_max(ref, axis=tuple(range(ref.ndim - 1)))
    return RTOL * np.maximum(per_column, FLOOR * whole)


def check(actual: np.ndarray, ref: np.ndarray, key: str) -> None:
    rtol = LOOSER.get(key, RTOL)
    assert actual.shape == ref.shape, f"{key}: shape {actual.shape}, reference {ref.shape}"
    if ref.dtype.kind != "f":
        np.testing.assert_array_equal(actual, ref, err_msg=key)
        return
    assert actual.dtype.kind == "f", f"{key}: dtype {actual.dtype}"
    atol = atol_for(ref) * (rtol / RTOL)
    if ref.ndim < 2:
        np.testing.assert_allclose(
            actual, ref, rtol=rtol, atol=float(atol[0]), equal_nan=True, err_msg=key
        )
        return
    for j, a in enumerate(atol):  # assert_allclose takes a scalar atol: one column at a time
        np.testing.assert_allclose(
            actual[..., j], ref[..., j], rtol=rtol, atol=float(a), equal_nan=True,
            err_msg=f"{key}[..., {j}]",
        )  # fmt: skip


def with_settling_rule(ref: np.ndarray, scenarios: list) -> np.ndarray:
    """The stored metrics under today's settling rule (quadafc.analysis.metrics: settled
    only if inside the band over the whole steady-state window, the last 10 % of the run).

    The file predates the rule; it is a metric definition, not engine behaviour, so the
    stored numbers stay the proof of the engine and the rule is applied to them here: a
    stored settling time whose sample lies inside the steady-state window becomes NaN.
    """
    out = ref.copy()
    cols = [j for j, k in enumerate(ref_mod.METRIC_KEYS) if k.endswith(".settling_time")]
    for b, scn in enumerate(scenarios):
        n = scn.n_steps + 1
        tail_start = n - max(1, round(scn.metrics.steady_state_window * n))
        for j in cols:
            if np.isfinite(out[b, j]) and round(out[b, j] / scn.dt) > tail_start:
                out[b, j] = np.nan
    return out


@pytest.fixture(scope="module")
def study() -> dict[str, np.ndarray]:
    return ref_mod.study_arrays()


@pytest.fixture(scope="module")
def sweep() -> dict[str, np.ndarray]:
    # Rebuilt from the stored draws, so the engine check does not depend on NumPy's RNG
    # stream; test_sweep_draws_match_seed checks the draws themselves.
    return ref_mod.sweep_arrays(REF["sweep_parameters"])


def test_reference_holds_every_array(study, sweep):
    produced = set(study) | set(sweep) | {"metric_keys", "outcome_labels"}
    assert produced == set(REF) - set(ref_mod.META_KEYS)


@pytest.mark.parametrize("key", STUDY_KEYS)
def test_study(key, study):
    ref = REF[key]
    if key == "study_metrics":
        ref = with_settling_rule(ref, ref_mod.study_scenarios()[0])
    check(study[key], ref, key)


@pytest.mark.parametrize("key", SWEEP_KEYS)
def test_sweep(key, sweep):
    ref = REF[key]
    if key == "sweep_online_metrics":
        ref = with_settling_rule(ref, ref_mod.sweep_scenarios(REF["sweep_parameters"]))
    check(sweep[key], ref, key)


def test_labels():
    check(np.array(ref_mod.METRIC_KEYS), REF["metric_keys"], "metric_keys")
    check(np.array(list(ref_mod.OUTCOME_CODES)), REF["outcome_labels"], "outcome_labels")


def test_sweep_draws_match_seed():
    assert int(REF["sweep_seed"]) == ref_mod.SWEEP_SEED
    np.testing.assert_array_equal(ref_mod.draw_sweep_parameters(), REF["sweep_parameters"])
