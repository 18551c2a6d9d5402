"""The code in the README and the docs runs as printed."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def _python_blocks(path: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)


def _run(doc: str, monkeypatch) -> dict:
    monkeypatch.chdir(ROOT)
    monkeypatch.setattr(sys, "path", list(sys.path))  # a block may add examples/ to it
    blocks = _python_blocks(ROOT / doc)
    assert blocks, f"no python example in {doc}"
    namespace: dict = {}
    for code in blocks:
        exec(compile(code, doc, "exec"), namespace)
    return namespace


@pytest.mark.parametrize("doc", ["README.md", "docs/architecture.md", "docs/flight-code.md"])
def test_python_examples_run(doc, monkeypatch, capsys):
    namespace = _run(doc, monkeypatch)
    if doc == "docs/flight-code.md":  # "about 1e-14 m": the exported C equals the Numba step
        ns = namespace
        assert abs(ns["c_run"].state - ns["numba_run"].state).max() < 1e-12
        assert ns["c_run"].scenarios[0].scheme == "c"
    if doc == "docs/architecture.md":
        result = namespace["result"]
        assert result.outcomes[0] == "completed"
        assert abs(result.state[0, -1, 2] - 1.0) < 0.01  # the example controller holds z = 1


def test_controllers_page_runs_and_says_what_it_shows(monkeypatch, capsys):
    doc = ROOT / "docs" / "controllers.md"
    # the 30-line PD on the page is examples/user_pd.py itself, not a copy that may drift
    assert _python_blocks(doc)[0] == (ROOT / "examples" / "user_pd.py").read_text()
    ns = _run("docs/controllers.md", monkeypatch)
    assert ns["result"].outcomes[0] == "completed" and ns["batch"].state.shape[0] == 64
    assert np.array_equal(ns["by_name"].state, ns["result"].state)  # registered = direct
    assert ns["composed"].outcomes[0] == "completed"
    e_afc, e_pd = (r.metrics()["axes"]["z"]["rms_error"] for r in (ns["with_afc"], ns["without"]))
    assert e_afc < 0.2 * e_pd, (e_afc, e_pd)  # "removes most of the error the PD leaves"
    assert ns["report"].ok
