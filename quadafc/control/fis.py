"""Load a MATLAB Fuzzy Logic Toolbox ``.fis`` file as a :class:`MamdaniSystem`.

Supported: Mamdani type, two inputs, one output, ``trimf`` and ``trapmf`` sets, AND = min,
implication = min, aggregation = max, centroid defuzzification, rule weights of 1 and the
AND connection; a 0 ("don't care") antecedent expands to every set of that input. Anything
else is refused with a :class:`~quadafc.errors.ConfigError` naming the unsupported feature.
"""

from __future__ import annotations

import re
from pathlib import Path

from quadafc.control.fuzzy import MamdaniSystem
from quadafc.errors import ConfigError

__all__ = ["load_fis", "parse_fis"]

_REQUIRED = {
    "Type": "mamdani",
    "AndMethod": "min",
    "ImpMethod": "min",
    "AggMethod": "max",
    "DefuzzMethod": "centroid",
}


def _sections(text: str) -> dict[str, dict[str, str] | list[str]]:
    out: dict[str, dict[str, str] | list[str]] = {}
    current = None
    for raw in text.splitlines():
        line = raw.strip()
        if not line or line.startswith("%"):
            continue
        m = re.fullmatch(r"\[(\w+)\]", line)
        if m:
            current = m.group(1)
            out[current] = [] if current == "Rules" else {}
            continue
        if current is None:
            raise ConfigError("fis", line, "a [System] section first")
        if current == "Rules":
            out[current].append(line)  # type: ignore[union-attr]
        else:
            key, _, value = line.partition("=")
            out[current][key.strip()] = value.strip()  # type: ignore[index]
    return out


def _unquote(v: str) -> str:
    return v.strip().strip("'")


def _numbers(field: str, v: str) -> list[float]:
    m = re.fullmatch(r"\[([^\]]*)\]", v.strip())
    if not m:
        raise ConfigError(field, v, "a bracketed list of numbers")
    try:
        return [float(x) for x in m.group(1).replace(",", " ").split()]
    except ValueError:
        raise ConfigError(field, v, "a bracketed list of numbers") from None


def _variable(
    sec: dict[str, str], name: str
) -> tuple[list[tuple[float, ...]], tuple[float, float]]:
    rng = _numbers(f"fis.{name}.Range", sec.get("Range", ""))
    n = int(float(sec.get("NumMFs", "0")))
    sets = []
    for i in range(1, n + 1):
        key = f"MF{i}"
        if key not in sec:
            raise ConfigError(f"fis.{name}.{key}", None, f"{n} membership functions")
        m = re.fullmatch(r"'([^']*)'\s*:\s*'(\w+)'\s*,\s*(\[.*\])", sec[key])
        if not m:
            raise ConfigError(f"fis.{name}.{key}", sec[key], "'name':'type',[params]")
        kind, params = m.group(2), _numbers(f"fis.{name}.{key}", m.group(3))
        if kind not in ("trimf", "trapmf"):
            raise ConfigError(
                f"fis.{name}.{key}", kind, "an unsupported feature; allowed: trimf, trapmf"
            )
        if len(params) != (3 if kind == "trimf" else 4):
            raise ConfigError(
                f"fis.{name}.{key}", params, f"{3 if kind == 'trimf' else 4} parameters for {kind}"
            )
        sets.append(tuple(params))
    return sets, (rng[0], rng[1])


def parse_fis(text: str) -> MamdaniSystem:
    """Parse the text of a ``.fis`` file."""
    sec = _sections(text)
    system = sec.get("System")
    if not isinstance(system, dict):
        raise ConfigError("fis", None, "a [System] section")
    for key, want in _REQUIRED.items():
        got = _unquote(system.get(key, "")).lower()
        if got != want:
            raise ConfigError(f"fis.System.{key}", _unquote(system.get(key, "")),
                              f"an unsupported feature; allowed: {want!r}")  # fmt: skip
    if (
        int(float(system.get("NumInputs", "0"))) != 2
        or int(float(system.get("NumOutputs", "0"))) != 1
    ):
        raise ConfigError("fis.System.NumInputs", system.get("NumInputs"),
                          "an unsupported feature; allowed: 2 inputs and 1 output")  # fmt: skip
    in1, _ = _variable(sec.get("Input1", {}), "Input1")  # type: ignore[arg-type]
    in2, _ = _variable(sec.get("Input2", {}), "Input2")  # type: ignore[arg-type]
    out, out_range = _variable(sec.get("Output1", {}), "Output1")  # type: ignore[arg-type]
    rules = [[-1] * len(in2) for _ in in1]
    for line in sec.get("Rules", []):  # type: ignore[union-attr]
        m = re.fullmatch(r"([-\d\s]+),\s*([-\d\s]+)\(([\d.]+)\)\s*:\s*(\d+)", line)
        if not m:
            raise ConfigError("fis.Rules", line, "'i j, k (weight) : connection'")
        ante = [int(v) for v in m.group(1).split()]
        cons = [int(v) for v in m.group(2).split()]
        if len(ante) != 2 or len(cons) != 1:
            raise ConfigError("fis.Rules", line, "two antecedents and one consequent")
        if float(m.group(3)) != 1.0:
            raise ConfigError("fis.Rules", line, "an unsupported feature (rule weight); allowed: 1")
        if m.group(4) != "1":
            raise ConfigError(
                "fis.Rules", line, "an unsupported feature (OR connection); allowed: AND (1)"
            )
        if min(ante) < 0 or cons[0] < 0:
            raise ConfigError(
                "fis.Rules", line, "an unsupported feature (NOT); allowed: indices >= 0"
            )
        if cons[0] == 0:
            continue
        rows = range(len(in1)) if ante[0] == 0 else [ante[0] - 1]
        cols = range(len(in2)) if ante[1] == 0 else [ante[1] - 1]
        for i in rows:
            for j in cols:
                if rules[i][j] not in (-1, cons[0] - 1):
                    raise ConfigError("fis.Rules", line, "one consequent per pair of input sets")
                rules[i][j] = cons[0] - 1
    return MamdaniSystem(tuple(in1), tuple(in2), tuple(out), tuple(map(tuple, rules)), out_range)


def load_fis(path: str | Path) -> MamdaniSystem:
    """Load a ``.fis`` file; see the module docstring for what is supported."""
    p = Path(path)
    try:
        return parse_fis(p.read_text(encoding="utf-8"))
    except OSError as e:
        raise ConfigError("fis", str(p), f"a readable .fis file ({e.strerror})") from None
