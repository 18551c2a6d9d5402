"""The axis and channel names are defined once (quadafc/vocabulary.py): the layout's
channel and loop tuples are that one tuple, and no other module of the package spells one
of the name tuples out again (where they were retyped, a rename would miss copies)."""

from __future__ import annotations

import ast
from pathlib import Path

import quadafc
from quadafc import _layout, vocabulary

PACKAGE = Path(quadafc.__file__).resolve().parent


def test_channels_and_loops_are_the_one_tuple_of_the_six_degrees_of_freedom() -> None:
    assert _layout.CHANNELS is _layout.LOOPS is vocabulary.DOF
    assert vocabulary.DOF == ("x", "y", "z", "phi", "theta", "psi")  # the paper's order
    assert _layout.STATE_NAMES[:6] == vocabulary.DOF
    assert _layout.STATE_NAMES[6:] == tuple(f"{n}_dot" for n in vocabulary.DOF)
    assert len(_layout.STATE_NAMES) == _layout.N_STATE


def test_no_module_retypes_a_name_tuple() -> None:
    tuples = {
        vocabulary.DOF: "DOF",
        vocabulary.TRACKED: "TRACKED",
        vocabulary.INPUT_CHANNELS: "INPUT_CHANNELS",
        vocabulary.POSITIONS: "POSITIONS",
    }
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        if path.name == "vocabulary.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Tuple) and all(
                isinstance(e, ast.Constant) and isinstance(e.value, str) for e in node.elts
            ):
                value = tuple(e.value for e in node.elts)
                if value in tuples:
                    rel = path.relative_to(PACKAGE)
                    found.append(f"{rel}:{node.lineno} spells {tuples[value]}")
    assert not found, "\n".join(found)
