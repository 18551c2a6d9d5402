"""Blocks that size themselves, and the layout that places them.

A compiled controller keeps all its numbers in two flat float64 vectors: parameters ``p``
(constant during a run) and state ``x`` (advanced by its step). A :class:`Block` declares
how many slots of each it needs and how to fill its parameters from a scenario; a
:class:`Layout` assigns offsets in the order the blocks are given. Nothing is hand-chained:
adding a block never moves a constant in another file.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["Block", "Layout"]


@dataclass(frozen=True)
class Block:
    """One part of a compiled controller.

    Parameters
    ----------
    name : str
        Unique within a layout; the key of its offsets.
    n_param, n_state : int
        Slots in the parameter and state vectors.
    pack : callable (scenario) -> array (n_param,), optional
        Fills the parameter slots; zeros when None.
    init : callable (scenario) -> array (n_state,), optional
        Initial state; zeros when None.
    """

    name: str
    n_param: int = 0
    n_state: int = 0
    pack: Callable[[Any], np.ndarray] | None = None
    init: Callable[[Any], np.ndarray] | None = None


class Layout:
    """Offsets of a sequence of blocks in the parameter and state vectors.

    ``layout.p[name]`` and ``layout.x[name]`` are a block's first slots;
    ``layout.n_param`` and ``layout.n_state`` the totals.
    """

    def __init__(self, blocks: Sequence[Block]) -> None:
        self.blocks = tuple(blocks)
        names = [b.name for b in self.blocks]
        if len(set(names)) != len(names):
            raise ValueError(f"block names repeat: {names}")
        self.p: dict[str, int] = {}
        self.x: dict[str, int] = {}
        po = xo = 0
        for b in self.blocks:
            self.p[b.name], self.x[b.name] = po, xo
            po += b.n_param
            xo += b.n_state
        self.n_param = po
        self.n_state = xo

    def pack(self, scenario: Any) -> np.ndarray:
        """The parameter vector for ``scenario``, shape (n_param,)."""
        out = np.zeros(self.n_param)
        for b in self.blocks:
            if b.pack is not None and b.n_param:
                v = np.asarray(b.pack(scenario), dtype=np.float64)
                if v.shape != (b.n_param,):
                    raise ValueError(f"block {b.name!r} packed {v.shape}; expected ({b.n_param},)")
                out[self.p[b.name] : self.p[b.name] + b.n_param] = v
        return out

    def init(self, scenario: Any) -> np.ndarray:
        """The initial state vector, shape (n_state,)."""
        out = np.zeros(self.n_state)
        for b in self.blocks:
            if b.init is not None and b.n_state:
                out[self.x[b.name] : self.x[b.name] + b.n_state] = b.init(scenario)
        return out

    def __repr__(self) -> str:
        parts = ", ".join(f"{b.name}(p{self.p[b.name]}+{b.n_param}, x{self.x[b.name]}+{b.n_state})"
                          for b in self.blocks)  # fmt: skip
        return f"Layout({parts})"
