"""Mamdani fuzzy inference with an exact centroid, compiled and vectorised over the batch.

Two inputs, triangular membership functions, min for AND and implication, max for
aggregation, centroid defuzzification (MATLAB Fuzzy Logic Toolbox defaults, used by the
paper). The aggregate of clipped triangles is piecewise linear, so its centroid is computed
exactly: the kinks are the triangles' vertices, the points where an edge meets a clip level,
and the crossings of edges of different sets; between consecutive kinks the aggregate is
linear and integrates in closed form. tests/test_fuzzy.py checks it against scikit-fuzzy.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numba as nb
import numpy as np

from quadafc._jit import JIT
from quadafc.errors import ConfigError

__all__ = ["MamdaniSystem", "mamdani"]

MAX_OUT_SETS = 5
_MAX_CAND = 3 * MAX_OUT_SETS + 2 * MAX_OUT_SETS + 4 * 10 + 2 * MAX_OUT_SETS * MAX_OUT_SETS + 2


@nb.njit(**JIT)
def tri(x, a, b, c):
    """Triangular membership (a <= b <= c); a == b or b == c gives a right triangle."""
    if x < a or x > c:
        return 0.0
    if x == b:
        return 1.0
    if x < b:
        return (x - a) / (b - a)
    return (c - x) / (c - b)


@nb.njit(**JIT)
def _agg(x, out_mf, clip, n):
    m = 0.0
    for k in range(n):
        if clip[k] > 0.0:
            v = min(clip[k], tri(x, out_mf[k, 0], out_mf[k, 1], out_mf[k, 2]))
            m = max(m, v)
    return m


@nb.njit(**JIT)
def _edge(mf, k, rising):
    """Slope and intercept of a triangle edge; slope 0 and NaN intercept if degenerate."""
    a, b, c = mf[k, 0], mf[k, 1], mf[k, 2]
    if rising:
        if b > a:
            return 1.0 / (b - a), -a / (b - a)
    elif c > b:
        return -1.0 / (c - b), c / (c - b)
    return 0.0, np.nan


@nb.njit(**JIT)
def centroid(out_mf, clip, lo, hi, cand):
    """Exact centroid over [lo, hi] of max_k min(clip_k, tri_k); (lo + hi) / 2 if empty."""
    n = out_mf.shape[0]
    m = 0
    cand[m] = lo
    m += 1
    cand[m] = hi
    m += 1
    for k in range(n):
        ck = clip[k]
        if ck <= 0.0:
            continue
        for v in range(3):
            cand[m] = out_mf[k, v]
            m += 1
        for e in range(2):
            s1, t1 = _edge(out_mf, k, e == 0)
            if s1 == 0.0:
                continue
            for j in range(n):  # edge of k against every clip level (its own included)
                if clip[j] > 0.0:
                    cand[m] = (clip[j] - t1) / s1
                    m += 1
            for j in range(k + 1, n):  # edge of k against the edges of later sets
                if clip[j] <= 0.0:
                    continue
                for f in range(2):
                    s2, t2 = _edge(out_mf, j, f == 0)
                    if s2 != 0.0 and s1 != s2:
                        cand[m] = (t2 - t1) / (s1 - s2)
                        m += 1
    # Keep the candidates inside [lo, hi], then insertion-sort them.
    w = 0
    for i in range(m):
        x = cand[i]
        if x >= lo and x <= hi:
            cand[w] = x
            w += 1
    for i in range(1, w):
        x = cand[i]
        j = i - 1
        while j >= 0 and cand[j] > x:
            cand[j + 1] = cand[j]
            j -= 1
        cand[j + 1] = x
    area = 0.0
    moment = 0.0
    x0 = cand[0]
    y0 = _agg(x0, out_mf, clip, n)
    for i in range(1, w):
        x1 = cand[i]
        if x1 > x0:
            y1 = _agg(x1, out_mf, clip, n)
            h = x1 - x0
            area += 0.5 * h * (y0 + y1)
            moment += h * (x0 * (2.0 * y0 + y1) + x1 * (y0 + 2.0 * y1)) / 6.0
            x0, y0 = x1, y1
    if area <= 0.0:
        return 0.5 * (lo + hi)
    return moment / area


@nb.njit(**JIT)
def fire(x1, x2, mf1, mf2, rules, clip):
    """Rule strengths: clip[k] = max over rules (i, j) -> k of min(mu1_i(x1), mu2_j(x2))."""
    for k in range(clip.shape[0]):
        clip[k] = 0.0
    for i in range(mf1.shape[0]):
        m1 = tri(x1, mf1[i, 0], mf1[i, 1], mf1[i, 2])
        if m1 <= 0.0:
            continue
        for j in range(mf2.shape[0]):
            w = min(m1, tri(x2, mf2[j, 0], mf2[j, 1], mf2[j, 2]))
            k = int(rules[i, j])
            if w > clip[k]:
                clip[k] = w


@nb.njit(**JIT)
def infer(x1, x2, mf1, mf2, rules, out_mf, lo, hi, clip, cand):
    """Crisp output of a two-input Mamdani system (inputs are not clipped here)."""
    fire(x1, x2, mf1, mf2, rules, clip)
    return centroid(out_mf, clip, lo, hi, cand)


@nb.njit(**JIT)
def _infer_many(x1, x2, mf1, mf2, rules, out_mf, lo, hi, out):
    clip = np.empty(out_mf.shape[0])
    cand = np.empty(_MAX_CAND)
    for i in range(x1.shape[0]):
        out[i] = infer(x1[i], x2[i], mf1, mf2, rules, out_mf, lo, hi, clip, cand)


def _mf_array(name: str, mfs: Sequence[Sequence[float]]) -> np.ndarray:
    arr = np.asarray(mfs, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3 or arr.shape[0] < 1:
        raise ConfigError(name, mfs, "a list of triangles [a, b, c]")
    if (
        np.any(arr[:, 0] > arr[:, 1])
        or np.any(arr[:, 1] > arr[:, 2])
        or np.any(arr[:, 0] == arr[:, 2])
    ):
        raise ConfigError(name, mfs, "triangles with a <= b <= c and a < c")
    return arr


@dataclass(frozen=True)
class MamdaniSystem:
    """A two-input, one-output Mamdani system on given universes.

    Parameters
    ----------
    input1, input2 : list of [a, b, c]
        Triangular sets of each input.
    output : list of [a, b, c]
        Triangular output sets (at most 5).
    rules : n1 x n2 nested list of int
        ``rules[i][j]`` is the index of the output set fired by (input1 set i AND input2 set j).
    output_range : (lo, hi)
        Output universe for the centroid.
    """

    input1: tuple
    input2: tuple
    output: tuple
    rules: tuple
    output_range: tuple[float, float]

    def __post_init__(self) -> None:
        m1 = _mf_array("fuzzy.input1", self.input1)
        m2 = _mf_array("fuzzy.input2", self.input2)
        mo = _mf_array("fuzzy.output", self.output)
        if mo.shape[0] > MAX_OUT_SETS:
            raise ConfigError("fuzzy.output", self.output, f"at most {MAX_OUT_SETS} sets")
        r = np.asarray(self.rules)
        if r.shape != (m1.shape[0], m2.shape[0]) or not np.issubdtype(r.dtype, np.integer):
            raise ConfigError(
                "fuzzy.rules", self.rules, f"a {m1.shape[0]} x {m2.shape[0]} table of set indices"
            )
        if r.min() < 0 or r.max() >= mo.shape[0]:
            raise ConfigError("fuzzy.rules", self.rules, f"indices 0..{mo.shape[0] - 1}")
        lo, hi = self.output_range
        if not lo < hi:
            raise ConfigError("fuzzy.output_range", self.output_range, "lo < hi")
        for name, v in (("input1", m1), ("input2", m2), ("output", mo)):
            object.__setattr__(self, name, tuple(map(tuple, v.tolist())))
        object.__setattr__(self, "rules", tuple(map(tuple, r.astype(int).tolist())))
        object.__setattr__(self, "output_range", (float(lo), float(hi)))

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return (
            np.array(self.input1),
            np.array(self.input2),
            np.array(self.rules, dtype=np.int64),
            np.array(self.output),
        )

    def __call__(self, x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
        """Evaluate for arrays of inputs (same shape); returns the crisp outputs."""
        a = np.ascontiguousarray(np.broadcast_to(x1, np.broadcast(x1, x2).shape), dtype=float)
        b = np.ascontiguousarray(np.broadcast_to(x2, a.shape), dtype=float)
        mf1, mf2, rules, out_mf = self.arrays()
        out = np.empty(a.size)
        _infer_many(a.ravel(), b.ravel(), mf1, mf2, rules, out_mf, *self.output_range, out)
        return out.reshape(a.shape)


def mamdani(system: MamdaniSystem, x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """Functional form of ``system(x1, x2)``."""
    return system(x1, x2)
