"""A small TOML writer for the data quadafc's tables hold.

Scenario tables are nested dicts and lists of strings, booleans, integers and floats (inf
included); this writes them so that :func:`tomllib.loads` gives the same data back
(tests/test_provenance.py checks it over every example and many built scenarios). Floats
are written with ``repr``, Python's shortest exact form, so every float reads back to the
same bits. Not a general TOML library: dates, ``None`` and multi-line strings are not
needed and are refused.
"""

from __future__ import annotations

import math
import numbers
import re
from typing import Any

import numpy as np

from quadafc.errors import ConfigError

__all__ = ["dumps"]

_INLINE_CHARS = 100  # a longer inline table becomes a section of its own
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")
_ESCAPES = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f",
            "\r": "\\r"}  # fmt: skip


def dumps(data: dict[str, Any], header: str = "") -> str:
    """TOML text of ``data`` (a table), after ``header`` comment lines if given.

    Top-level tables become ``[sections]`` and lists of tables ``[[sections]]``; a table
    inside a section whose values are all plain (no tables below) is written inline,
    ``x = { kp = 5.0, ki = 0.0, kd = 1.0 }``, if that fits on a line. A value TOML cannot
    hold raises :class:`~quadafc.errors.ConfigError` naming its dotted key.
    """
    lines = [f"# {h}" if h else "#" for h in header.splitlines()]
    _section(lines, (), data)
    return "\n".join(lines).lstrip("\n") + "\n"


def _section(lines: list[str], path: tuple[str, ...], table: dict[str, Any]) -> None:
    # TOML wants a section's own keys before its sub-tables.
    subtables, arrays = [], []
    for key, value in table.items():
        if not isinstance(key, str):
            raise ConfigError(_dotted((*path, str(key))), key, "a string key")
        if isinstance(value, dict) and (not path or not _plain(value)):
            subtables.append((key, value))
        elif _table_array(value) and not path:
            arrays.append((key, value))
        else:
            line = f"{_key(key)} = {_value(value, (*path, key))}"
            if isinstance(value, dict) and len(line) > _INLINE_CHARS:
                subtables.append((key, value))
            else:
                lines.append(line)
    for key, value in subtables:
        lines += ["", f"[{_dotted((*path, key))}]"]
        _section(lines, (*path, key), value)
    for key, items in arrays:
        for item in items:
            lines += ["", f"[[{_dotted((*path, key))}]]"]
            _section(lines, (*path, key), item)


def _plain(table: dict[str, Any]) -> bool:
    """No table below this one (lists of numbers and strings are fine)."""
    return not any(isinstance(v, dict) or _holds_table(v) for v in table.values())


def _holds_table(value: Any) -> bool:
    return isinstance(value, (list, tuple)) and any(
        isinstance(v, dict) or _holds_table(v) for v in value
    )


def _table_array(value: Any) -> bool:
    return (
        isinstance(value, (list, tuple)) and bool(value) and all(isinstance(v, dict) for v in value)
    )


def _key(key: str) -> str:
    return key if _BARE_KEY.fullmatch(key) else _string(key)


def _dotted(path: tuple[str, ...]) -> str:
    return ".".join(_key(k) for k in path)


def _string(s: str) -> str:
    out = []
    for c in s:
        if c in _ESCAPES:
            out.append(_ESCAPES[c])
        elif ord(c) < 0x20 or ord(c) == 0x7F:
            out.append(f"\\u{ord(c):04x}")
        else:
            out.append(c)
    return '"' + "".join(out) + '"'


def _value(v: Any, path: tuple[str, ...]) -> str:
    if isinstance(v, str):
        return _string(v)
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, numbers.Integral):
        return str(int(v))
    if isinstance(v, numbers.Real):
        f = float(v)
        if math.isnan(f):
            return "nan"
        return repr(f)  # "inf", "-inf" and every finite float in its shortest exact form
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x, (*path, str(i))) for i, x in enumerate(v)) + "]"
    if isinstance(v, dict):
        for k in v:
            if not isinstance(k, str):
                raise ConfigError(_dotted((*path, str(k))), k, "a string key")
        items = ", ".join(f"{_key(k)} = {_value(x, (*path, k))}" for k, x in v.items())
        return "{ " + items + " }" if items else "{}"
    raise ConfigError(_dotted(path), v, "a value TOML can hold: a string, boolean, number, "
                      "list or table")  # fmt: skip
