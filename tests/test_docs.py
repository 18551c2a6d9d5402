"""The code in the README and docs/architecture.md runs as printed."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _python_blocks(path: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)


@pytest.mark.parametrize("doc", ["README.md", "docs/architecture.md"])
def test_python_examples_run(doc, monkeypatch, capsys):
    monkeypatch.chdir(ROOT)
    blocks = _python_blocks(ROOT / doc)
    assert blocks, f"no python example in {doc}"
    for code in blocks:
        namespace: dict = {}
        exec(compile(code, doc, "exec"), namespace)
    if doc == "docs/architecture.md":
        result = namespace["result"]
        assert result.outcomes[0] == "completed"
        assert abs(result.state[0, -1, 2] - 1.0) < 0.01  # the example controller holds z = 1
