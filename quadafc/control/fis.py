"""Load a MATLAB Fuzzy Logic Toolbox ``.fis`` file as a :class:`MamdaniSystem`.

Supported: Mamdani type, two inputs, one output, ``trimf`` and ``trapmf`` sets, AND = min,
implication = min, aggregation = max, centroid defuzzification, rule weights of 1 and the
AND connection; a 0 ("don't care") antecedent expands to every set of that input. Anything
else is refused with a :class:`~quadafc.errors.ConfigError` naming the unsupported feature.

Limits, checked before the part they bound is parsed: a file of at most
:data:`MAX_FIS_BYTES`, at most :data:`MAX_INPUT_SETS` sets per input and
:data:`~quadafc.control.fuzzy.MAX_OUT_SETS` output sets. Parsing is linear in the file size:
repeated rules are merged before they are expanded, so the expansion is bounded by the
number of distinct rules, not the number of lines. Messages name the section, key and line
number; a line of a file that is not a ``.fis`` file is never quoted.
"""

from __future__ import annotations

import itertools
import math
import re
from pathlib import Path

from quadafc.control.fuzzy import MAX_OUT_SETS, MamdaniSystem
from quadafc.errors import ConfigError
from quadafc.io import read_text

__all__ = ["MAX_FIS_BYTES", "MAX_INPUT_SETS", "load_fis", "parse_fis"]

#: Largest .fis file read, bytes (the paper's system is 0.7 kB).
MAX_FIS_BYTES = 256 * 1024
#: Most membership functions per input. The rule table has n1 x n2 cells; 32 x 32 keeps it
#: small while allowing far more sets than a two-input controller uses.
MAX_INPUT_SETS = 32

_REQUIRED = {
    "Type": "mamdani",
    "AndMethod": "min",
    "ImpMethod": "min",
    "AggMethod": "max",
    "DefuzzMethod": "centroid",
}
_SECTION = re.compile(r"\[(\w+)\]")
_MF = re.compile(r"'([^']*)'\s*:\s*'(\w+)'\s*,\s*(\[[^\]]*\])")
_RULE = re.compile(r"([-\d\s]+),\s*([-\d\s]+)\(([\d.]+)\)\s*:\s*(\d+)")


def _sections(text: str) -> dict[str, dict[str, str] | list[tuple[int, str]]]:
    out: dict[str, dict[str, str] | list[tuple[int, str]]] = {}
    current = None
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = raw.strip()
        if not line or line.startswith("%"):
            continue
        m = _SECTION.fullmatch(line)
        if m:
            current = m.group(1)
            if current in out:
                raise ConfigError(f"fis.[{current}]", f"line {lineno}", "each section once")
            out[current] = [] if current == "Rules" else {}
            continue
        if current is None:  # not a .fis file (or a damaged one): do not quote it
            raise ConfigError("fis", f"line {lineno}", "a .fis file, starting with [System]")
        if current == "Rules":
            out[current].append((lineno, line))  # type: ignore[union-attr]
        else:
            key, eq, value = line.partition("=")
            if not eq:
                raise ConfigError(f"fis.{current}", f"line {lineno}", "Key=value lines")
            out[current][key.strip()] = value.strip()  # type: ignore[index]
    return out


def _unquote(v: str) -> str:
    return v.strip().strip("'")


def _numbers(field: str, v: str) -> list[float]:
    m = re.fullmatch(r"\[([^\]]*)\]", v.strip())
    if not m:
        raise ConfigError(field, v, "a bracketed list of numbers")
    try:
        values = [float(x) for x in m.group(1).replace(",", " ").split()]
    except ValueError:
        raise ConfigError(field, v, "a bracketed list of numbers") from None
    if not all(math.isfinite(x) for x in values):
        raise ConfigError(field, v, "a bracketed list of finite numbers")
    return values


def _count(field: str, v: str | None, lo: int, hi: int) -> int:
    """An integer count in [lo, hi] written as ``3`` (MATLAB writes no decimals)."""
    text = (v or "").strip()
    if not re.fullmatch(r"\d+", text) or not lo <= int(text) <= hi:
        raise ConfigError(field, v, f"an integer from {lo} to {hi}")
    return int(text)


def _variable(
    sec: dict[str, str], name: str, max_sets: int
) -> tuple[list[tuple[float, ...]], tuple[float, float]]:
    if not isinstance(sec, dict):
        raise ConfigError(f"fis.[{name}]", None, f"a [{name}] section")
    rng = _numbers(f"fis.{name}.Range", sec.get("Range", ""))
    if len(rng) != 2 or not rng[0] < rng[1]:
        raise ConfigError(f"fis.{name}.Range", sec.get("Range"), "[low high] with low < high")
    n = _count(f"fis.{name}.NumMFs", sec.get("NumMFs"), 1, max_sets)
    sets = []
    for i in range(1, n + 1):
        key = f"MF{i}"
        field = f"fis.{name}.{key}"
        if key not in sec:
            raise ConfigError(field, None, f"{n} membership functions (NumMFs={n})")
        m = _MF.fullmatch(sec[key])
        if not m:
            raise ConfigError(field, sec[key], "'name':'type',[params]")
        kind, params = m.group(2), _numbers(field, m.group(3))
        if kind not in ("trimf", "trapmf"):
            raise ConfigError(field, kind, "an unsupported feature; allowed: trimf, trapmf")
        if len(params) != (3 if kind == "trimf" else 4):
            raise ConfigError(field, params, f"{3 if kind == 'trimf' else 4} parameters for {kind}")
        if any(b < a for a, b in itertools.pairwise(params)) or params[0] == params[-1]:
            raise ConfigError(field, params, "non-decreasing parameters with a non-zero width")
        sets.append(tuple(params))
    return sets, (rng[0], rng[1])


def _rule(lineno: int, line: str, n1: int, n2: int, n_out: int) -> tuple[int, int, int]:
    field = f"fis.Rules (line {lineno})"
    m = _RULE.fullmatch(line)
    if not m:
        raise ConfigError(field, line, "'i j, k (weight) : connection'")
    ante = [int(v) for v in m.group(1).split()]
    cons = [int(v) for v in m.group(2).split()]
    if len(ante) != 2 or len(cons) != 1:
        raise ConfigError(field, line, "two antecedents and one consequent")
    if float(m.group(3)) != 1.0:
        raise ConfigError(field, line, "an unsupported feature (rule weight); allowed: 1")
    if m.group(4) != "1":
        raise ConfigError(field, line, "an unsupported feature (OR connection); allowed: AND (1)")
    if min(ante) < 0 or cons[0] < 0:
        raise ConfigError(field, line, "an unsupported feature (NOT); allowed: indices >= 0")
    if ante[0] > n1 or ante[1] > n2 or cons[0] > n_out:
        raise ConfigError(field, line, f"set indices up to {n1} {n2}, {n_out} (0 = any)")
    return ante[0], ante[1], cons[0]


def parse_fis(text: str) -> MamdaniSystem:
    """Parse the text of a ``.fis`` file (see the module docstring for what is supported)."""
    if len(text) > MAX_FIS_BYTES:
        raise ConfigError("fis", f"{len(text)} characters", f"at most {MAX_FIS_BYTES}")
    sec = _sections(text)
    system = sec.get("System")
    if not isinstance(system, dict):
        raise ConfigError("fis", None, "a [System] section")
    for key, want in _REQUIRED.items():
        got = _unquote(system.get(key, "")).lower()
        if got != want:
            raise ConfigError(f"fis.System.{key}", _unquote(system.get(key, "")),
                              f"an unsupported feature; allowed: {want!r}")  # fmt: skip
    for key, want in (("NumInputs", "2"), ("NumOutputs", "1")):
        if (system.get(key) or "").strip() != want:
            raise ConfigError(f"fis.System.{key}", system.get(key),
                              "an unsupported feature; allowed: 2 inputs and 1 output")  # fmt: skip
    in1, _ = _variable(sec.get("Input1"), "Input1", MAX_INPUT_SETS)  # type: ignore[arg-type]
    in2, _ = _variable(sec.get("Input2"), "Input2", MAX_INPUT_SETS)  # type: ignore[arg-type]
    out, out_range = _variable(sec.get("Output1"), "Output1", MAX_OUT_SETS)  # type: ignore[arg-type]
    n1, n2 = len(in1), len(in2)
    # Merge repeated rules first (one dict entry per distinct rule, first line kept for the
    # message): expanding every line's don't-cares made parsing cubic in the file size.
    distinct: dict[tuple[int, int, int], int] = {}
    for lineno, line in sec.get("Rules", []):  # type: ignore[misc]
        rule = _rule(lineno, line, n1, n2, len(out))
        distinct.setdefault(rule, lineno)
    table = [[-1] * n2 for _ in range(n1)]
    for (a1, a2, c), lineno in distinct.items():
        if c == 0:
            continue
        for i in range(n1) if a1 == 0 else (a1 - 1,):
            for j in range(n2) if a2 == 0 else (a2 - 1,):
                if table[i][j] not in (-1, c - 1):
                    raise ConfigError(f"fis.Rules (line {lineno})", f"{a1} {a2}, {c}",
                                      "one consequent per pair of input sets")  # fmt: skip
                table[i][j] = c - 1
    return MamdaniSystem(tuple(in1), tuple(in2), tuple(out), tuple(map(tuple, table)), out_range)


def load_fis(path: str | Path, field: str = "fis") -> MamdaniSystem:
    """Load a ``.fis`` file; see the module docstring for what is supported.

    Errors are :class:`ConfigError` naming ``field`` (the key that gave the path) or the
    .fis key, and the path."""
    p = Path(path)
    text = read_text(p, field, ".fis file", MAX_FIS_BYTES)
    try:
        return parse_fis(text)
    except ConfigError as e:
        raise ConfigError(e.field, e.value, f"{e.allowed} (in {p})") from None
