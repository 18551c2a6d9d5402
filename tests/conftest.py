"""Shared fixtures and helper controllers for the tests."""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from quadafc.control.base import Observation


class ConstantInput:
    """A user-written controller (the documented interface): constant U1..U4."""

    def __init__(self, u: tuple[float, float, float, float]) -> None:
        self.u = np.asarray(u, dtype=float)

    def init(self, batch: int) -> np.ndarray:
        return np.zeros((batch, 0))

    def step(self, state: np.ndarray, obs: Observation) -> tuple[np.ndarray, np.ndarray]:
        return np.broadcast_to(self.u, (obs.state.shape[0], 4)).copy(), state


@pytest.fixture
def constant_input():
    return ConstantInput


ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def user_pd():
    """examples/user_pd.py, imported by name (as a user's module would be): its compiled
    loop is cached on disk like any importable controller's."""
    sys.path.insert(0, str(ROOT / "examples"))
    try:
        yield importlib.import_module("user_pd")
    finally:
        sys.path.remove(str(ROOT / "examples"))


@pytest.fixture(scope="session")
def installed_plugin(tmp_path_factory):
    """A tiny package installed with pip into a temporary folder (``--target``), never into
    the environment the tests run in: it registers the examples/user_pd.py controller as
    the entry point ``test-pd`` of ``quadafc.schemes``. The folder is put on ``sys.path``
    and ``PYTHONPATH`` (for the subprocesses and Dask workers the tests start) for the
    session only; a killed pytest leaves nothing installed, and a ``quadafc benchmark``
    run beside the tests never sees ``test-pd``."""
    src = tmp_path_factory.mktemp("plugin")
    target = tmp_path_factory.mktemp("plugin-site")
    pkg = src / "quadafc_testpd"
    pkg.mkdir()
    (pkg / "__init__.py").write_text((ROOT / "examples" / "user_pd.py").read_text())
    (src / "pyproject.toml").write_text(
        '[build-system]\nrequires = ["setuptools>=61"]\nbuild-backend = "setuptools.build_meta"\n'
        '[project]\nname = "quadafc-testpd"\nversion = "0.1"\n'
        '[project.entry-points."quadafc.schemes"]\ntest-pd = "quadafc_testpd:CascadedPD"\n'
        '[tool.setuptools]\npackages = ["quadafc_testpd"]\n'
    )
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run([*pip, "install", "--no-deps", "--target", str(target), str(src)], check=True)
    mp = pytest.MonkeyPatch()
    mp.syspath_prepend(str(target))  # also invalidates the import caches
    mp.setenv(
        "PYTHONPATH", os.pathsep.join(filter(None, [str(target), os.environ.get("PYTHONPATH")]))
    )
    try:
        yield "quadafc_testpd"
    finally:
        mp.undo()
        sys.modules.pop("quadafc_testpd", None)
        importlib.invalidate_caches()


#: The test files that cost the most (mostly Numba compiling their kernels; measured with
#: --durations from a cold cache, docs/performance.md), largest first. pytest-xdist hands
#: out whole files (--dist loadfile) in collection order when told not to reorder them
#: (--no-loadscope-reorder, the Makefile): started first, they leave the short files for
#: the end, so neither worker idles while the other finishes a long one.
SLOW_FIRST = (
    "test_estimators.py", "test_stages_reference.py", "test_engine_reference.py",
    "test_lane_kernel.py", "test_engine_v2.py", "test_realism_study.py", "test_pipeline.py",
    "test_tune_robust.py", "test_paper_fit.py", "test_export_c.py", "test_realism_stages.py",
    "test_benchmark.py",
    "test_indi.py", "test_fuzzy.py", "test_ownership.py", "test_study.py",
)  # fmt: skip


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """The files of SLOW_FIRST first, in its order; the others after them as collected (a
    stable sort: the order within a file never changes)."""
    rank = {name: i for i, name in enumerate(SLOW_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))
