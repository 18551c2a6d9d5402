"""Sweep specifications: a base scenario, schemes, and distributions to draw from.

A spec is a TOML file (docs/sweeps.md lists every key)::

    samples = 200            # draws; every draw runs under every scheme
    seed = 2020              # one SeedSequence makes the whole sweep reproducible
    chunk_size = 25          # samples per chunk (a unit of work and a Parquet part)
    on_invalid = "error"     # an invalid draw: "error" | "skip" | "resample"
    schemes = ["pid", "pid-afc"]
    [base]                   # any scenario-file keys (or base_file = "scenario.toml")
    duration = 20.0
    [parameters]             # dotted path into the scenario -> distribution
    "vehicle.mass" = { dist = "uniform", low = 0.455, high = 0.845 }

Sample i draws from ``numpy.random.default_rng(SeedSequence(seed).spawn(samples)[i])``, so
its parameters depend only on the seed and i, never on chunking or worker count. Every
sample's scenarios are built (not simulated) before anything runs; a draw that makes an
invalid scenario is refused, skipped or redrawn as ``on_invalid`` says.
"""

from __future__ import annotations

import copy
import hashlib
import json
import os
from dataclasses import dataclass
from dataclasses import field as _field
from pathlib import Path
from typing import Any

import numpy as np

from quadafc.analysis.online import supports
from quadafc.control.registry import check_file_scheme, get_scheme, make_controller
from quadafc.draws import Parameter
from quadafc.errors import ConfigError, hide_value, require_seed
from quadafc.io import read_toml, set_path
from quadafc.scenario import Scenario, check_table, load_table

__all__ = ["Parameter", "SweepSpec", "load_spec"]

_ON_INVALID = ("error", "skip", "resample")
_MAX_REDRAWS = 100  # resample gives up (ConfigError) after this many invalid redraws
_SECURITY_KEYS = ("tls_ca_file", "tls_client_cert", "tls_client_key")


_SUB_BATCH = 32  # runs simulated together; bounds memory at full-rate recording (~7 MB each)
#: Largest sweep accepted: drawing and checking cost ~1 ms per sample before any run.
MAX_SAMPLES = 10_000_000
#: Plant steps one run of a sweep may take (2e9: a day of wall time per run or more).
MAX_STEPS = 2_000_000_000


def _check_size(scn: Scenario) -> None:
    """Refuse a base whose single run would take forbiddingly long, or (with metric
    settings the in-loop accumulators do not cover, so every run records every step) more
    memory than the machine has, naming the field and the numbers."""
    steps = scn.n_steps
    if steps > MAX_STEPS:
        raise ConfigError("base.duration", scn.duration,
                          f"at most {MAX_STEPS:,} steps of dt = {scn.dt:g} s per run "
                          f"(this is {steps:.3g})")  # fmt: skip
    if not supports(scn):
        need = 2048 * (steps + 1) * _SUB_BATCH  # bytes per recorded sample, measured for run
        try:
            avail = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_AVPHYS_PAGES")
        except (ValueError, OSError, AttributeError):
            return
        if need > avail:
            raise ConfigError(
                "base.metrics", scn.metrics.jerk_method,
                f"settings the in-loop metrics support (backward jerk, final value = "
                f"reference, no jerk filter) for runs this long: recording {_SUB_BATCH} runs "
                f"of {steps + 1:.3g} samples needs {need / 1e9:.3g} GB, {avail / 1e9:.3g} GB "
                "available",
            )  # fmt: skip


@dataclass(frozen=True)
class Sample:
    """One resolved sample: its draws and scenarios (one per scheme), or why it is invalid.

    ``redraws`` counts the invalid draws replaced under ``on_invalid = "resample"``;
    ``invalid`` is the reason (the ConfigError's text) under ``on_invalid = "skip"``, and
    then ``scenarios`` is empty.
    """

    index: int
    draws: dict[str, Any]
    scenarios: tuple[Scenario, ...] = _field(repr=False)
    invalid: str | None = None
    redraws: int = 0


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
    on_invalid: str = "error"
    security: dict[str, str] | None = None  # Dask TLS files ([dask] security); not in digest
    #: The base's keys read from base_file: errors show their type, not their value.
    private: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        # The name becomes a folder name (results-sweep-NAME): it must not leave that folder.
        if (
            not isinstance(self.name, str)
            or not self.name
            or any(c in self.name for c in "/\\\0")
            or ".." in self.name
        ):
            raise ConfigError("name", self.name, "a non-empty name without '/', '\\' or '..'")
        if self.on_invalid not in _ON_INVALID:
            raise ConfigError("on_invalid", self.on_invalid, "one of " + ", ".join(_ON_INVALID))
        for key in ("samples", "chunk_size"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(key, v, "an integer >= 1")
        if self.samples > MAX_SAMPLES:  # drawing and checking alone would take days
            raise ConfigError("samples", self.samples, f"at most {MAX_SAMPLES:,} (split it)")
        require_seed("seed", self.seed)
        if not self.schemes:
            raise ConfigError("schemes", list(self.schemes), "a non-empty list of schemes")
        for s in self.schemes:
            get_scheme(s, "schemes")
        grid = self.grid_shape
        if grid and self.samples % int(np.prod(grid)) != 0:
            raise ConfigError(
                "samples", self.samples, f"a multiple of the grid size {int(np.prod(grid))}"
            )
        # Fail now, not in a worker: the base alone (its errors are the base's, not a
        # draw's), then the base and one draw must make valid scenarios (check() builds
        # every sample's before a sweep runs).
        try:
            base = self._build(0, copy.deepcopy(self.base))
        except ConfigError as e:
            raise private_error(e, self.private) from None
        _check_size(base[0])
        self.sample(0)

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
        if self.on_invalid != "error":  # changes the table; the default keeps older digests
            data["on_invalid"] = self.on_invalid
        return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()

    def draws(self, i: int, redraw: int = 0) -> dict[str, Any]:
        """The drawn parameters of sample ``i`` (``redraw`` r > 0: its r-th redraw)."""
        # The i-th child of SeedSequence(seed), built directly: spawn(samples)[i] has this
        # entropy and spawn key, but spawning all of them for every sample is quadratic.
        # Redraw r uses that child's (r-1)-th child, spawn(samples)[i].spawn(r)[r - 1].
        key = (i,) if redraw == 0 else (i, redraw - 1)
        rng = np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=key))
        grid = self.grid_shape
        idx = list(np.unravel_index(i % int(np.prod(grid)), grid)) if grid else []
        out, g = {}, 0
        for p in self.parameters:
            out[p.path] = p.draw(rng, int(idx[g]) if p.dist == "grid" else 0)
            g += p.dist == "grid"
        return out

    def _build(self, i: int, d: dict) -> tuple[Scenario, ...]:
        if not any(p.path == "seed" for p in self.parameters):
            # Each sample its own noise and turbulence, the same for every scheme (common
            # random numbers): from the spec's seed, the base's seed and i only.
            ss = np.random.SeedSequence([self.seed, int(d.get("seed", 0))], spawn_key=(i,))
            d["seed"] = int(ss.generate_state(1, np.uint32)[0])
        out = []
        for scheme in self.schemes:
            d["scheme"] = scheme
            out.append(Scenario.from_dict(d, name=f"{self.name}-{i}-{scheme}"))
        return tuple(out)

    def sample(self, i: int) -> Sample:
        """Sample ``i`` resolved under ``on_invalid``: its draws and scenarios, built (not
        simulated). Raises :class:`ConfigError` naming the field and the sample when a draw
        is invalid and the policy is ``"error"`` (or ``"resample"`` gives up)."""
        random = any(p.dist != "grid" for p in self.parameters)
        redraw = 0
        while True:
            draws = self.draws(i, redraw)
            d = copy.deepcopy(self.base)
            for path, value in draws.items():
                set_path(
                    d, path, value, "parameters"
                )  # a path the base lacks: refused whatever the policy
            try:
                return Sample(i, draws, self._build(i, d), redraws=redraw)
            except ConfigError as e:
                mine = e.field in draws or _top(e.field) not in self.private
                why = e if mine else hide_value(e, "base_file")
            if self.on_invalid == "skip":
                return Sample(i, draws, (), invalid=str(why))
            if self.on_invalid == "resample" and random and redraw < _MAX_REDRAWS:
                redraw += 1
                continue
            tried = f" after {redraw} redraws" if redraw else ""
            raise ConfigError(
                why.field,
                why.value,
                f"{why.allowed} (sample {i}'s draw{tried}; on_invalid = "
                '"skip" or "resample" handles such draws, docs/sweeps.md)',
            ) from None

    def scenarios(self, i: int) -> list[Scenario]:
        """Sample ``i``'s scenario under every scheme (same draws for all: paired runs);
        empty for a sample skipped as invalid."""
        return list(self.sample(i).scenarios)

    def check(self) -> dict[str, int]:
        """Build every sample's scenarios before anything runs (about 0.13 ms per scenario).

        Returns the number of samples ``"skipped"`` and ``"redrawn"``; raises
        :class:`ConfigError` on the first invalid sample under ``on_invalid = "error"``, or
        when every sample is invalid under ``"skip"`` (a mistake in the base, not a draw).
        """
        skipped = redrawn = 0
        first = None
        for i in range(self.samples):
            s = self.sample(i)
            if s.invalid is not None:
                skipped += 1
                first = first or f"sample {i}: {s.invalid}"
            redrawn += s.redraws > 0
        if skipped == self.samples:
            raise ConfigError("on_invalid", self.on_invalid, f"some valid samples ({first})")
        for i in range(self.samples):  # each scheme's controller takes its options
            s = self.sample(i)
            if s.invalid is None:
                for scn in s.scenarios:
                    make_controller(scn.scheme, scn.controller).params(scn)
                break
        return {"skipped": skipped, "redrawn": redrawn}

    def dask_security(self):
        """The ``distributed.security.Security`` of the spec's ``[dask] security`` table
        (TLS with these files, encryption required), or None."""
        if not self.security:
            return None
        from distributed.security import Security

        return Security(require_encryption=True, **self.security)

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
            "on_invalid",
            "dask",
        }
        for k in data:
            if k not in allowed:
                raise ConfigError(k, data[k], "a sweep key: " + ", ".join(sorted(allowed)))
        base, private = load_base(data, base_dir)
        params = data.get("parameters", {})
        if not isinstance(params, dict):
            raise ConfigError("parameters", params, "a table of path = { dist = ... }")
        schemes = data.get("schemes", ["pid"])
        if not isinstance(schemes, list):
            raise ConfigError("schemes", schemes, "a list of scheme names")
        if base_dir is not None:  # read from a file: its import paths must be trusted
            for i, s in enumerate(schemes):
                check_file_scheme(s, f"schemes[{i}]", base_dir)
        return cls(
            on_invalid=data.get("on_invalid", "error"),
            security=_security(data.get("dask", {}), base_dir),
            samples=data.get("samples", 1),
            seed=data.get("seed", 0),
            chunk_size=data.get("chunk_size", 25),
            schemes=tuple(schemes),
            base=base,
            parameters=tuple(Parameter.parse(k, v) for k, v in params.items()),
            name=data.get("name", "sweep"),
            private=private,
        )


def _security(dask: Any, base_dir: Path | None) -> dict[str, str] | None:
    """The ``[dask]`` table: ``security = {tls_ca_file, tls_client_cert, tls_client_key}``,
    paths relative to the spec file, each an existing file."""
    if not isinstance(dask, dict):
        raise ConfigError("dask", dask, "a table with security = { ... }")
    for k in dask:
        if k != "security":
            raise ConfigError(f"dask.{k}", dask[k], "a [dask] key: security")
    sec = dask.get("security")
    if sec is None:
        return None
    if not isinstance(sec, dict):
        raise ConfigError("dask.security", sec, "a table of " + ", ".join(_SECURITY_KEYS))
    out = {}
    for k in _SECURITY_KEYS:
        if k not in sec:
            raise ConfigError(f"dask.security.{k}", None, "a file path (TLS needs all three)")
    for k, v in sec.items():
        if k not in _SECURITY_KEYS:
            raise ConfigError(f"dask.security.{k}", v, "a key from " + ", ".join(_SECURITY_KEYS))
        if not isinstance(v, str):
            raise ConfigError(f"dask.security.{k}", v, "a file path")
        p = Path(v)
        p = p if p.is_absolute() or base_dir is None else base_dir / p
        if not p.is_file():
            raise ConfigError(f"dask.security.{k}", str(p), "an existing file")
        out[k] = str(p)
    return out


def base_table(data: dict, base_dir: Path | None) -> dict:
    """A spec's base scenario: its ``[base]`` table over the keys of ``base_file``. A
    relative path in a table is relative to the file holding it: ``[base]`` to the spec,
    ``base_file``'s keys to ``base_file`` (as for a scenario file)."""
    return load_base(data, base_dir)[0]


def load_base(data: dict, base_dir: Path | None) -> tuple[dict, tuple[str, ...]]:
    """:func:`base_table` and the top-level keys it took from ``base_file`` (not given in
    ``[base]``): an error about one of those shows its type, not its value
    (:func:`private_error`), since ``base_file`` may name any file."""
    base = data.get("base", {})
    if not isinstance(base, dict):
        raise ConfigError("base", base, "a table of scenario keys")
    base = copy.deepcopy(base)
    check_table(base, base_dir if base_dir is not None else Path(), prefix="base.",
                from_file=base_dir is not None)  # fmt: skip
    private: tuple[str, ...] = ()
    if "base_file" in data:
        bf = data["base_file"]
        if not isinstance(bf, str) or not bf:
            raise ConfigError("base_file", bf, "the path of a scenario file")
        p = Path(bf).expanduser()
        p = p if p.is_absolute() or base_dir is None else base_dir / p
        try:
            table = load_table(p, "base_file")
        except ConfigError as e:
            if e.field == "base_file":  # the file itself: its path is the spec's own value
                raise
            field = e.field if e.field.startswith("base_file.") else f"base_file.{e.field}"
            raise hide_value(e, "base_file", field) from None
        private = tuple(sorted(k for k in table if k not in base))
        base = {**table, **base}
    return base, private


def _top(field: str) -> str:
    """The top-level scenario key of a dotted field (``disturbance[0].amplitude``: disturbance)."""
    return field.split(".")[0].split("[")[0]


def private_error(e: ConfigError, private: tuple[str, ...], prefix: str = "base.") -> ConfigError:
    """``e`` (about the merged base) naming where the key was: ``base_file.KEY`` with its
    value hidden when the key came from ``base_file``, else ``prefix`` + its field."""
    if _top(e.field) in private:
        return hide_value(e, "base_file", f"base_file.{e.field}")
    return ConfigError(f"{prefix}{e.field}", e.value, e.allowed)


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a sweep spec file."""
    p = Path(path)
    data = read_toml(p, "spec", "TOML sweep spec")
    return SweepSpec.from_dict(data, base_dir=p.parent)
