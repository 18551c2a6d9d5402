"""Sweep specifications: a base scenario, schemes, and distributions to draw from.

A spec is a TOML file (docs/sweeps.md lists every key)::

    samples = 200            # draws; every draw runs under every scheme
    seed = 2020              # one SeedSequence makes the whole sweep reproducible
    chunk_size = 25          # samples per chunk (a unit of work and a Parquet part)
    schemes = ["pid", "pid-afc"]
    [base]                   # any scenario-file keys (or base_file = "scenario.toml")
    duration = 20.0
    [parameters]             # dotted path into the scenario -> distribution
    "vehicle.mass" = { dist = "uniform", low = 0.455, high = 0.845 }

Sample i draws from ``numpy.random.default_rng(SeedSequence(seed).spawn(samples)[i])``, so
its parameters depend only on the seed and i, never on chunking or worker count.
"""

from __future__ import annotations

import copy
import hashlib
import json
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quadafc.control.registry import get_scheme
from quadafc.errors import ConfigError, require_number
from quadafc.scenario import Scenario

__all__ = ["Parameter", "SweepSpec", "load_spec"]

_DISTS = ("uniform", "normal", "list", "grid")


@dataclass(frozen=True)
class Parameter:
    """One drawn parameter: where it goes and how it is drawn."""

    path: str
    dist: str
    args: dict[str, Any]

    @classmethod
    def parse(cls, path: str, table: Any) -> Parameter:
        field = f"parameters.{path}"
        if not isinstance(table, dict) or "dist" not in table:
            raise ConfigError(field, table, "a table with dist = " + " | ".join(_DISTS))
        dist = table["dist"]
        if dist not in _DISTS:
            raise ConfigError(f"{field}.dist", dist, "one of " + ", ".join(_DISTS))
        need = {
            "uniform": ("low", "high"),
            "normal": ("mean", "std"),
            "list": ("values",),
            "grid": ("values",),
        }[dist]
        args = {k: v for k, v in table.items() if k != "dist"}
        for k in args:
            if k not in need:
                raise ConfigError(f"{field}.{k}", args[k], f"a {dist} key: " + ", ".join(need))
        for k in need:
            if k not in args:
                raise ConfigError(
                    f"{field}.{k}", None, f"a value (a {dist} needs {', '.join(need)})"
                )
        if dist == "uniform":
            lo = require_number(f"{field}.low", args["low"])
            hi = require_number(f"{field}.high", args["high"])
            if not lo <= hi:
                raise ConfigError(f"{field}.high", hi, f"a number >= low ({lo:g})")
        elif dist == "normal":
            require_number(f"{field}.mean", args["mean"])
            require_number(f"{field}.std", args["std"], nonneg=True)
        elif not isinstance(args["values"], list) or not args["values"]:
            raise ConfigError(f"{field}.values", args["values"], "a non-empty list")
        return cls(path, dist, args)

    def draw(self, rng: np.random.Generator, grid_index: int) -> Any:
        a = self.args
        if self.dist == "uniform":
            return float(rng.uniform(a["low"], a["high"]))
        if self.dist == "normal":
            return float(rng.normal(a["mean"], a["std"]))
        if self.dist == "list":
            return a["values"][int(rng.integers(len(a["values"])))]
        return a["values"][grid_index]


def _set_path(d: dict, path: str, value: Any) -> None:
    """Set ``value`` at a dotted path such as ``disturbance[0].amplitude`` in ``d``."""
    parts = path.split(".")
    node: Any = d
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        name, _, idx = part.partition("[")
        if idx:
            k = int(idx.rstrip("]"))
            lst = node.get(name)
            if not isinstance(lst, list) or k >= len(lst):
                raise ConfigError(
                    f"parameters.{path}",
                    value,
                    f"a path into the base scenario ({name}[{k}] does not exist)",
                )
            if last:
                lst[k] = value
            else:
                node = lst[k]
            continue
        if last:
            node[name] = value
        else:
            nxt = node.setdefault(name, {})
            if not isinstance(nxt, dict):
                raise ConfigError(
                    f"parameters.{path}", value, f"a path into tables ({name} is not one)"
                )
            node = nxt


@dataclass(frozen=True)
class SweepSpec:
    """A parsed, validated sweep specification (see the module docstring)."""

    samples: int
    seed: int
    chunk_size: int
    schemes: tuple[str, ...]
    base: dict
    parameters: tuple[Parameter, ...]
    name: str = "sweep"

    def __post_init__(self) -> None:
        for key in ("samples", "chunk_size"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(key, v, "an integer >= 1")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError("seed", self.seed, "an integer >= 0")
        if not self.schemes:
            raise ConfigError("schemes", list(self.schemes), "a non-empty list of schemes")
        for s in self.schemes:
            get_scheme(s, "schemes")
        grid = self.grid_shape
        if grid and self.samples % int(np.prod(grid)) != 0:
            raise ConfigError(
                "samples", self.samples, f"a multiple of the grid size {int(np.prod(grid))}"
            )
        # Fail now, not in a worker: the base and one draw must make valid scenarios.
        self.scenarios(0)

    @property
    def grid_shape(self) -> tuple[int, ...]:
        return tuple(len(p.args["values"]) for p in self.parameters if p.dist == "grid")

    @property
    def n_chunks(self) -> int:
        return -(-self.samples // self.chunk_size)

    def digest(self) -> str:
        """SHA-256 of the canonical spec: what resuming must match."""
        data = {
            "samples": self.samples,
            "seed": self.seed,
            "chunk_size": self.chunk_size,
            "schemes": list(self.schemes),
            "base": self.base,
            "parameters": [[p.path, p.dist, p.args] for p in self.parameters],
        }
        return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()

    def draws(self, i: int) -> dict[str, Any]:
        """The drawn parameters of sample ``i``."""
        # The i-th child of SeedSequence(seed), built directly: spawn(samples)[i] has this
        # entropy and spawn key, but spawning all of them for every sample is quadratic.
        rng = np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(i,)))
        grid = self.grid_shape
        idx = list(np.unravel_index(i % int(np.prod(grid)), grid)) if grid else []
        out, g = {}, 0
        for p in self.parameters:
            out[p.path] = p.draw(rng, int(idx[g]) if p.dist == "grid" else 0)
            g += p.dist == "grid"
        return out

    def scenarios(self, i: int) -> list[Scenario]:
        """Sample ``i``'s scenario under every scheme (same draws for all: paired runs)."""
        d = copy.deepcopy(self.base)
        for path, value in self.draws(i).items():
            _set_path(d, path, value)
        out = []
        for scheme in self.schemes:
            d["scheme"] = scheme
            out.append(Scenario.from_dict(d, name=f"{self.name}-{i}-{scheme}"))
        return out

    @classmethod
    def from_dict(cls, data: dict, base_dir: Path | None = None) -> SweepSpec:
        allowed = {
            "name",
            "samples",
            "seed",
            "chunk_size",
            "schemes",
            "base",
            "base_file",
            "parameters",
        }
        for k in data:
            if k not in allowed:
                raise ConfigError(k, data[k], "a sweep key: " + ", ".join(sorted(allowed)))
        base = dict(data.get("base", {}))
        if "base_file" in data:
            p = Path(data["base_file"])
            p = p if p.is_absolute() or base_dir is None else base_dir / p
            try:
                base = {**tomllib.loads(p.read_text()), **base}
            except (OSError, tomllib.TOMLDecodeError) as e:
                raise ConfigError("base_file", str(p), f"a readable scenario file ({e})") from None
        params = data.get("parameters", {})
        if not isinstance(params, dict):
            raise ConfigError("parameters", params, "a table of path = { dist = ... }")
        schemes = data.get("schemes", ["pid"])
        if not isinstance(schemes, list):
            raise ConfigError("schemes", schemes, "a list of scheme names")
        return cls(
            samples=data.get("samples", 1),
            seed=data.get("seed", 0),
            chunk_size=data.get("chunk_size", 25),
            schemes=tuple(schemes),
            base=base,
            parameters=tuple(Parameter.parse(k, v) for k, v in params.items()),
            name=data.get("name", "sweep"),
        )


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a sweep spec file."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except OSError as e:
        raise ConfigError("spec", str(p), f"a readable TOML file ({e.strerror})") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError("spec", str(p), f"valid TOML ({e})") from None
    return SweepSpec.from_dict(data, base_dir=p.parent)
