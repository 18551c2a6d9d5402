"""Mamdani fuzzy inference with an exact centroid, compiled and vectorised over the batch.

Two inputs, triangular or trapezoidal membership functions, min for AND and implication, max for
aggregation, centroid defuzzification (MATLAB Fuzzy Logic Toolbox defaults, used by the
paper). The aggregate of clipped trapezoids is piecewise linear, so its centroid is computed
exactly: the kinks are the sets' vertices, the points where an edge meets a clip level,
and the crossings of edges of different sets; between consecutive kinks the aggregate is
linear and integrates in closed form. tests/test_fuzzy.py checks it against scikit-fuzzy.

Ordered sets (each overlapping only its neighbours, edge to edge: the paper's systems) have
a faster closed form whose constants depend on the sets only: :func:`centroid_plan`
computes them when a scheme is packed and :func:`centroid_terms` evaluates them
(tests/test_fuzzy_schedule.py checks it against the per-call closed form).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from quadafc._jit import kernel, lanes_assume
from quadafc.errors import ConfigError, require_number

__all__ = ["MamdaniSystem"]

MAX_OUT_SETS = 5
_MAX_CAND = 4 * MAX_OUT_SETS + 2 * MAX_OUT_SETS * MAX_OUT_SETS + 4 * 10 + 2


@kernel(forceinline=True)
def trap(x, a, b, c, d):
    """Trapezoidal membership (a <= b <= c <= d); a triangle is (a, b, b, c). An edge of
    zero width (a == b or c == d) is a vertical side.

    Written as selects and one division (of the edge x is on; a vertical edge's gives inf
    or NaN, never selected), so that inside the lane kernel's loop it vectorises: with
    early returns, or a division per edge, LLVM kept the loop scalar. Inlined
    into every caller: Numba compiles a function before it links its callees, so a call
    would stay a call."""
    rising = x < b
    m = (x - a if rising else d - x) / (b - a if rising else d - c)
    m = 1.0 if (x >= b) & (x <= c) else m
    return 0.0 if (x < a) | (x > d) else m


@kernel
def _agg(x, p, o_out, n, w, o_clip):
    m = 0.0
    for k in range(n):
        ck = w[o_clip + k]
        if ck > 0.0:
            o = o_out + 4 * k
            m = max(m, min(ck, trap(x, p[o], p[o + 1], p[o + 2], p[o + 3])))
    return m


@kernel
def _edge(p, o, rising):
    """Slope and intercept of an edge of the trapezoid at p[o:o+4]; slope 0 if vertical."""
    if rising:
        a, b = p[o], p[o + 1]
        if b > a:
            return 1.0 / (b - a), -a / (b - a)
    else:
        c, d = p[o + 2], p[o + 3]
        if d > c:
            return -1.0 / (d - c), d / (d - c)
    return 0.0, 0.0


@kernel
def _segment(x0, x1, y0, y1):
    """Area and first moment of the line from (x0, y0) to (x1, y1), x1 >= x0."""
    h = x1 - x0
    return 0.5 * h * (y0 + y1), h * (x0 * (2.0 * y0 + y1) + x1 * (y0 + 2.0 * y1)) / 6.0


@kernel
def _integrate(p, o, c, u, v, lo, hi):
    """Area and first moment of min(c, mf) (the set at p[o:o+4]) over [u, v] n [lo, hi]."""
    u = max(u, lo)
    v = min(v, hi)
    area = 0.0
    moment = 0.0
    if c <= 0.0 or v <= u:
        return area, moment
    a, b, cc, d = p[o], p[o + 1], p[o + 2], p[o + 3]
    # Breakpoints of the clipped set: it rises from 0 at a to c at x1, stays at c to x2,
    # falls to 0 at d; the three pieces are linear, so their ends give the integrals.
    x1 = a + c * (b - a)
    x2 = d - c * (d - cc)
    s0 = max(a, u)
    s1 = min(x1, v)
    if s1 > s0:  # rising (x1 > a here)
        da, dm = _segment(s0, s1, c * (s0 - a) / (x1 - a), c * (s1 - a) / (x1 - a))
        area += da
        moment += dm
    s0 = max(x1, u)
    s1 = min(x2, v)
    if s1 > s0:  # plateau
        area += (s1 - s0) * c
        moment += 0.5 * (s1 * s1 - s0 * s0) * c
    s0 = max(x2, u)
    s1 = min(d, v)
    if s1 > s0:  # falling (d > x2 here)
        da, dm = _segment(s0, s1, c * (d - s0) / (d - x2), c * (d - s1) / (d - x2))
        area += da
        moment += dm
    return area, moment


@kernel
def _ordered_pairs(p, o_out, n):
    """True when consecutive sets overlap only edge to edge (set k falling, set k+1 rising)
    and no point lies in three sets: then the aggregate integrates in closed form."""
    for k in range(n - 1):
        o = o_out + 4 * k
        q = o + 4
        if p[q] < p[o + 2] or p[o + 3] > p[q + 1] or p[q] < p[o]:
            return False
        if k + 2 < n and p[o + 3] > p[q + 4]:
            return False
    return True


@kernel
def _centroid_ordered(p, o_out, n, w, o_clip, lo, hi):
    """Exact centroid for ordered, pairwise-overlapping sets: the sum of each clipped set's
    integral minus, on each overlap, the integral of the smaller of the two (inclusion-
    exclusion; the falling and the rising edge cross once)."""
    area = 0.0
    moment = 0.0
    for k in range(n):
        ak, mk = _integrate(p, o_out + 4 * k, w[o_clip + k], -np.inf, np.inf, lo, hi)
        area += ak
        moment += mk
    for k in range(n - 1):
        o = o_out + 4 * k
        q = o + 4
        ck = w[o_clip + k]
        cq = w[o_clip + k + 1]
        if ck <= 0.0 or cq <= 0.0:
            continue
        start = p[q]  # where set k+1 starts rising
        end = p[o + 3]  # where set k stops falling
        if end <= start:
            continue
        # Crossing of f_k = min(ck, falling edge) and f_q = min(cq, rising edge).
        fall_w = p[o + 3] - p[o + 2]
        rise_w = p[q + 1] - p[q]
        if fall_w <= 0.0:
            x0 = end
        elif rise_w <= 0.0:
            x0 = start
        else:
            x0 = (end / fall_w + start / rise_w) / (1.0 / fall_w + 1.0 / rise_w)
        v0 = 1.0 if rise_w <= 0.0 else (x0 - start) / rise_w
        if fall_w <= 0.0:
            v0 = min(v0, 1.0)
        if v0 > min(ck, cq):
            x0 = start + ck * rise_w if ck <= cq else end - cq * fall_w
        a1, m1 = _integrate(p, q, cq, start, x0, lo, hi)  # f_q is the smaller left of x0
        a2, m2 = _integrate(p, o, ck, x0, end, lo, hi)  # f_k right of it
        area -= a1 + a2
        moment -= m1 + m2
    if area <= 1e-300:
        return 0.5 * (lo + hi)
    return moment / area


# -- the closed-form centroid with its constants computed once ----------------------------
#
# For ordered sets the aggregate's integral is the sum of each clipped set's integral minus,
# on each overlap, the integral of the smaller of the two (:func:`_centroid_ordered`). Each
# of these is the integral of min(c, f) for a trapezoid-like f: a set, or on an overlap the
# "tent" min(falling edge of set k, rising edge of set k+1), clipped at the smaller of their
# levels. For a shape rising from a with width Wr per unit height, falling to d with Wf,
# clipped at c no higher than its top, the area and first moment are polynomials in c:
#
#     A(c) = c (d - a) - c^2 (Wr + Wf) / 2
#     M(c) = c (d^2 - a^2) / 2 - c^2 (a Wr + d Wf) / 2 + c^3 (Wf^2 - Wr^2) / 6
#
# A shape cut by [lo, hi] is one such polynomial with its end moved (a = lo, Wr = 0 where
# lo is past the rising edge) minus the polynomial of the part outside (a "tail", where lo
# cuts the rising edge), each with c capped at the shape's height where it is cut. The
# coefficients depend on the sets only: :func:`centroid_plan` computes them once (sign
# included, x measured from the middle of [lo, hi] to keep the moments small), and
# :func:`centroid_terms` evaluates each term with one cap and two Horner polynomials and
# divides once. The kernel it replaces recomputed the crossings and the pieces' ends with
# about four divisions per piece on every call.
#
# Layout, chosen so the compiled loop loads contiguously: set k's term reads clip level k
# and overlap k's the smaller of levels k and k+1, so neither needs an index; their six
# numbers (cap, A1, A2, M1, M2, M3) are stored as six rows of n (structure of arrays). A
# plan with two set indices per term made ST-FPID's gain schedule 65 instead of 55 ns per
# loop and sample. A shape has at most two tails, one where lo cuts its rising edge and
# one where hi cuts its falling edge; they follow in four more blocks of six rows of n (the
# sets' lo and hi tails, the overlaps' lo and hi tails), zero where a shape has none. A
# tail's level is its shape's, so no term takes an index from the plan: the lane rewrite
# unrolls the loops (constant n) into code that vectorises; a term of cap 0 adds exactly 0.

#: Rows of a term in a centroid plan: the cap on its clip level, then A1, A2, M1, M2, M3.
T_CAP, T_A1, T_A2, T_M1, T_M2, T_M3 = range(6)
#: Blocks of 6 x n numbers in a plan: set terms, overlap terms, then the tails of the sets
#: (lo, hi) and of the overlaps (lo, hi).
PLAN_BLOCKS = 6


def plan_size(n: int) -> int:
    """Length of the centroid plan of ``n`` output sets: the reference x and the number of
    tails, then :data:`PLAN_BLOCKS` blocks of 6 rows of n terms."""
    return 2 + PLAN_BLOCKS * 6 * n


def ordered(sets: Any) -> bool:
    """:func:`_ordered_pairs` in Python: whether the closed form applies to ``sets`` (n, 4)."""
    m = np.asarray(sets, dtype=np.float64).reshape(-1, 4)
    for k in range(len(m) - 1):
        o, q = m[k], m[k + 1]
        if q[0] < o[2] or o[3] > q[1] or q[0] < o[0]:
            return False
        if k + 2 < len(m) and o[3] > m[k + 2][0]:
            return False
    return True


_NO_TERM = (0.0,) * 6
_Term = list[float]


def _shape_terms(a: float, b: float, c: float, d: float, h: float, lo: float, hi: float,
                 x_ref: float) -> tuple[_Term, _Term | None, _Term | None]:  # fmt: skip
    """The main term and the lo and hi tails (None where lo or hi cuts no sloped edge) of
    the integral over [lo, hi] of min(level, f), f rising from (a, 0) to (b, h), flat to c,
    falling to (d, 0): (cap, A1, A2, M1, M2, M3) each."""
    if hi <= a or lo >= d:
        return list(_NO_TERM), None, None
    wr, wf = (b - a) / h, (d - c) / h

    def f(x: float) -> float:
        return min(h, (x - a) / wr if x < b else h, (d - x) / wf if x > c else h)

    def term(sign: float, a: float, wr: float, d: float, wf: float, cap: float) -> list[float]:
        a, d = a - x_ref, d - x_ref
        return [cap, sign * (d - a), -sign * (wr + wf) / 2, sign * (d * d - a * a) / 2,
                -sign * (a * wr + d * wf) / 2, sign * (wf * wf - wr * wr) / 6]  # fmt: skip

    lo_tail = hi_tail = None
    cap = h
    if lo > a:
        if lo < b:  # lo cuts the rising edge: subtract the part left of it
            lo_tail = term(-1.0, a, wr, lo, 0.0, f(lo))
        else:  # lo is past the rising edge: the shape starts at lo with a vertical side
            a, wr, cap = lo, 0.0, min(cap, f(lo))
    if hi < d:
        if hi > c:  # hi cuts the falling edge
            hi_tail = term(-1.0, hi, 0.0, d, wf, f(hi))
        else:
            d, wf, cap = hi, 0.0, min(cap, f(hi))
    return term(1.0, a, wr, d, wf, cap), lo_tail, hi_tail


def centroid_plan(sets: Any, lo: float, hi: float) -> np.ndarray:
    """The terms of :func:`centroid_terms` for ordered output sets (n, 4) on [lo, hi],
    shape (:func:`plan_size`,). Raises ValueError if the sets are not ordered
    (:func:`ordered`)."""
    m = np.asarray(sets, dtype=np.float64).reshape(-1, 4)
    if not ordered(m):
        raise ValueError("centroid_plan: the sets are not ordered (use the general centroid)")
    n = len(m)
    x_ref = 0.5 * (lo + hi)
    # blocks: set terms, overlap terms, set lo/hi tails, overlap lo/hi tails; rows cap,
    # A1, A2, M1, M2, M3
    blocks = np.zeros((PLAN_BLOCKS, 6, n))
    tails = 0
    for k, (a, b, c, d) in enumerate(m):
        main, lo_tail, hi_tail = _shape_terms(a, b, c, d, 1.0, lo, hi, x_ref)
        blocks[0, :, k] = main
        for block, t in ((2, lo_tail), (3, hi_tail)):
            if t is not None:
                blocks[block, :, k] = t
                tails += 1
    for k in range(n - 1):
        (_, _, c, d), (a, b, _, _) = m[k], m[k + 1]  # set k falls over [c, d], k+1 rises
        if d <= a:
            continue
        wf, wr = d - c, b - a  # both > 0 unless a vertical side ends the overlap
        v0 = (d - a) / (wr + wf)  # the tent's top, where the two edges cross
        x0 = a + v0 * wr
        main, lo_tail, hi_tail = _shape_terms(a, x0, x0, d, v0, lo, hi, x_ref)
        for block, t in ((1, main), (4, lo_tail), (5, hi_tail)):
            if t is not None:  # subtracted: the signs go into the terms, the cap stays
                blocks[block, :, k] = [t[0], *(-v for v in t[1:])]
                tails += block > 1
    out = np.zeros(plan_size(n))
    out[0], out[1] = x_ref, tails
    out[2:] = blocks.ravel()
    return out


def has_tails(p: np.ndarray, o_plan: int) -> np.ndarray:
    """Per row of parameter rows ``p`` (..., n), whether the plan at ``o_plan`` has tails."""
    return np.asarray(p)[..., o_plan + 1] != 0.0


@kernel
def _term(c, p, q, stride):
    """Area and moment of one term at level ``c`` (already capped); its rows A1..M3 are
    ``p[q + stride * j]``, j = 1..5."""
    da = c * (p[q + stride * T_A1] + c * p[q + stride * T_A2])
    dm = c * (p[q + stride * T_M1] + c * (p[q + stride * T_M2] + c * p[q + stride * T_M3]))
    return da, dm


@kernel
def _set_terms(p, q, n, w, o_clip, area, moment):
    """``area`` and ``moment`` plus the set terms in the block at ``p[q:]``: term k at set
    k's level (added one by one, in order)."""
    for k in range(n):
        da, dm = _term(min(w[o_clip + k], p[q + k]), p, q + k, n)
        area += da
        moment += dm
    return area, moment


@kernel
def _overlap_terms(p, q, n, w, o_clip, area, moment):
    """``area`` and ``moment`` plus the overlap terms in the block at ``p[q:]``: term k at
    the smaller of the levels of sets k and k + 1 (its sign is in its coefficients)."""
    for k in range(n - 1):
        da, dm = _term(min(w[o_clip + k], w[o_clip + k + 1], p[q + k]), p, q + k, n)
        area += da
        moment += dm
    return area, moment


@kernel(lane_call=True)
def centroid_terms(p, o_plan, n, w, o_clip, lo, hi):
    """Exact centroid over [lo, hi] of max_k min(clip_k, mf_k) for ``n`` ordered sets, from
    their plan ``p[o_plan:]`` (:func:`centroid_plan`); clip levels ``w[o_clip:]``;
    (lo + hi) / 2 if the aggregate is empty. The same value as :func:`_centroid_ordered` to
    roundoff (tests/test_fuzzy_schedule.py). A term at level 0 adds exactly 0, so none is
    skipped (a branch on it measured slower); a constant ``n`` lets the loops unroll. The
    tails are evaluated only when the plan has any (none do in the paper's systems); the
    lane kernel, where that branch would be a select that every lane pays for (a sixth of
    FLAFC's controller), leaves them out (:func:`~quadafc._jit.lanes_assume`): a batch
    with a plan that has tails (:func:`has_tails`) calls its scheme per lane."""
    q = o_plan + 2
    b = 6 * n
    area, moment = _set_terms(p, q, n, w, o_clip, 0.0, 0.0)
    area, moment = _overlap_terms(p, q + b, n, w, o_clip, area, moment)
    if lanes_assume(p[o_plan + 1] == 0.0):  # no tails unless the universe cuts an edge:
        pass  # none in the paper's systems, and the lane kernel takes none (has_tails)
    else:
        area, moment = _set_terms(p, q + 2 * b, n, w, o_clip, area, moment)
        area, moment = _set_terms(p, q + 3 * b, n, w, o_clip, area, moment)
        area, moment = _overlap_terms(p, q + 4 * b, n, w, o_clip, area, moment)
        area, moment = _overlap_terms(p, q + 5 * b, n, w, o_clip, area, moment)
    if area <= 1e-300:
        return 0.5 * (lo + hi)
    return p[o_plan] + moment / area


@kernel
def centroid(p, o_out, n, w, o_clip, lo, hi, o_cand):
    """Exact centroid over [lo, hi] of max_k min(clip_k, mf_k), (lo + hi) / 2 if empty.

    Flat layout, so the compiled loop creates no array views: the n output trapezoids are
    ``p[o_out : o_out + 4n]``, the clip levels ``w[o_clip : o_clip + n]``, and
    ``w[o_cand:]`` is scratch for the candidate kinks. Ordered partitions (the paper's
    systems) take the closed form of :func:`_centroid_ordered`; any other system the
    general kink sweep below.
    """
    if _ordered_pairs(p, o_out, n):
        return _centroid_ordered(p, o_out, n, w, o_clip, lo, hi)
    return _centroid_general(p, o_out, n, w, o_clip, lo, hi, o_cand)


@kernel
def _centroid_general(p, o_out, n, w, o_clip, lo, hi, o_cand):
    """The kink sweep: every vertex, edge-meets-clip and edge-meets-edge point, sorted; the
    aggregate is linear between consecutive ones."""
    m = o_cand
    w[m] = lo
    w[m + 1] = hi
    m += 2
    for k in range(n):
        ck = w[o_clip + k]
        if ck <= 0.0:
            continue
        ok = o_out + 4 * k
        for v in range(4):
            w[m] = p[ok + v]
            m += 1
        for e in range(2):
            s1, t1 = _edge(p, ok, e == 0)
            if s1 == 0.0:
                continue
            for j in range(n):  # against its own clip level and those of overlapping sets
                oj = o_out + 4 * j
                if w[o_clip + j] > 0.0 and (j == k or (p[oj] < p[ok + 3] and p[ok] < p[oj + 3])):
                    w[m] = (w[o_clip + j] - t1) / s1
                    m += 1
            for j in range(k + 1, n):  # against the edges of later, overlapping sets
                oj = o_out + 4 * j
                if w[o_clip + j] <= 0.0 or not (p[oj] < p[ok + 3] and p[ok] < p[oj + 3]):
                    continue
                for f in range(2):
                    s2, t2 = _edge(p, oj, f == 0)
                    if s2 != 0.0 and s1 != s2:
                        w[m] = (t2 - t1) / (s1 - s2)
                        m += 1
    # Keep the candidates inside [lo, hi], insertion-sorted.
    end = o_cand
    for i in range(o_cand, m):
        x = w[i]
        if x >= lo and x <= hi:
            j = end - 1
            while j >= o_cand and w[j] > x:
                w[j + 1] = w[j]
                j -= 1
            w[j + 1] = x
            end += 1
    area = 0.0
    moment = 0.0
    x0 = w[o_cand]
    y0 = _agg(x0, p, o_out, n, w, o_clip)
    for i in range(o_cand + 1, end):
        x1 = w[i]
        if x1 > x0:
            y1 = _agg(x1, p, o_out, n, w, o_clip)
            da, dm = _segment(x0, x1, y0, y1)
            area += da
            moment += dm
            x0, y0 = x1, y1
    if area <= 0.0:
        return 0.5 * (lo + hi)
    return moment / area


@kernel
def fire(x1, x2, p, o_mf1, n1, o_mf2, n2, o_rules, w, o_clip, n_out):
    """Rule strengths into ``w[o_clip:o_clip+n_out]``: max over rules (i, j) -> k of
    min(mu1_i(x1), mu2_j(x2)); the rule table ``p[o_rules:]`` is n1 x n2, row-major, -1
    where no rule fires.

    Every rule is compared with every output set (a select, no index taken from the table),
    as in :func:`fire_memberships`, which the lane kernel runs (an index read from the table
    would be a scatter, which does not vectorise)."""
    for k in range(n_out):
        w[o_clip + k] = 0.0
    for i in range(n1):
        o = o_mf1 + 4 * i
        m1 = trap(x1, p[o], p[o + 1], p[o + 2], p[o + 3])
        for j in range(n2):
            q = o_mf2 + 4 * j
            v = min(m1, trap(x2, p[q], p[q + 1], p[q + 2], p[q + 3]))
            r = p[o_rules + i * n2 + j]
            for k in range(n_out):
                c = w[o_clip + k]
                w[o_clip + k] = v if r == k and v > c else c


@kernel
def memberships(x, p, o_mf, n, w, o_mu):
    """mu_i(x) of the n trapezoids ``p[o_mf:]`` into ``w[o_mu:o_mu+n]``."""
    for i in range(n):
        o = o_mf + 4 * i
        w[o_mu + i] = trap(x, p[o], p[o + 1], p[o + 2], p[o + 3])


@kernel(lane_call=True)
def fire_memberships(w, o_mu1, n1, o_mu2, n2, p, o_rules, o_clip, n_out):
    """Rule strengths from precomputed memberships (several rule tables, one fuzzification);
    the same selects as :func:`fire`."""
    for k in range(n_out):
        w[o_clip + k] = 0.0
    for i in range(n1):
        m1 = w[o_mu1 + i]
        for j in range(n2):
            v = min(m1, w[o_mu2 + j])
            r = p[o_rules + i * n2 + j]
            for k in range(n_out):
                c = w[o_clip + k]
                w[o_clip + k] = v if r == k and v > c else c


@kernel
def infer(x1, x2, p, o_mf1, n1, o_mf2, n2, o_rules, o_out, n_out, lo, hi, w, o_clip, o_cand):
    """Crisp output of a two-input Mamdani system stored flat in ``p`` (see :func:`fire`,
    :func:`centroid`); ``w`` is scratch."""
    fire(x1, x2, p, o_mf1, n1, o_mf2, n2, o_rules, w, o_clip, n_out)
    return centroid(p, o_out, n_out, w, o_clip, lo, hi, o_cand)


@kernel(nrt=True)
def _infer_many(x1, x2, p, n1, n2, n_out, lo, hi, out):
    o_mf2 = 4 * n1
    o_rules = o_mf2 + 4 * n2
    o_out = o_rules + n1 * n2
    w = np.empty(MAX_OUT_SETS + _MAX_CAND)
    for i in range(x1.shape[0]):
        out[i] = infer(x1[i], x2[i], p, 0, n1, o_mf2, n2, o_rules, o_out, n_out, lo, hi, w, 0,
                       MAX_OUT_SETS)  # fmt: skip


def as_trapezoid(mf: Sequence[float]) -> tuple[float, float, float, float]:
    """A triangle [a, b, c] as the trapezoid (a, b, b, c); a trapezoid unchanged."""
    if len(mf) == 3:
        return (float(mf[0]), float(mf[1]), float(mf[1]), float(mf[2]))
    return tuple(float(v) for v in mf)  # type: ignore[return-value]


def _mf_array(name: str, mfs: Sequence[Sequence[float]]) -> np.ndarray:
    if not isinstance(mfs, (list, tuple)) or len(mfs) < 1:
        raise ConfigError(name, mfs, "a list of triangles [a, b, c] or trapezoids [a, b, c, d]")
    rows = []
    for m in mfs:
        if not isinstance(m, (list, tuple)) or len(m) not in (3, 4):
            raise ConfigError(name, mfs, "a list of triangles [a, b, c] or trapezoids [a, b, c, d]")
        for v in m:
            require_number(name, v)
        rows.append(as_trapezoid(m))
    arr = np.asarray(rows, dtype=np.float64)
    if np.any(np.diff(arr, axis=1) < 0) or np.any(arr[:, 0] == arr[:, 3]):
        raise ConfigError(name, mfs, "sets with a <= b <= c (<= d) and a non-zero width")
    return arr


@dataclass(frozen=True)
class MamdaniSystem:
    """A two-input, one-output Mamdani system on given universes.

    Parameters
    ----------
    input1, input2 : list of [a, b, c] or [a, b, c, d]
        Triangular or trapezoidal sets of each input.
    output : list of [a, b, c] or [a, b, c, d]
        Output sets (at most 5).
    rules : n1 x n2 nested list of int
        ``rules[i][j]`` is the index of the output set fired by (input1 set i AND input2 set j),
        or -1 for no rule.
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
        shape = f"a {m1.shape[0]} x {m2.shape[0]} table of set indices"
        try:  # ragged rows: NumPy refuses them with a bare ValueError
            r = np.asarray(self.rules)
        except (ValueError, TypeError):
            want = shape + " (rows of equal length)"
            raise ConfigError("fuzzy.rules", self.rules, want) from None
        if r.shape != (m1.shape[0], m2.shape[0]) or not np.issubdtype(r.dtype, np.integer):
            raise ConfigError("fuzzy.rules", self.rules, shape)
        if r.min() < -1 or r.max() >= mo.shape[0]:
            raise ConfigError("fuzzy.rules", self.rules, f"indices 0..{mo.shape[0] - 1} or -1")
        rng = self.output_range
        if not isinstance(rng, (list, tuple)) or len(rng) != 2:
            raise ConfigError("fuzzy.output_range", rng, "(lo, hi) with lo < hi")
        lo = require_number("fuzzy.output_range", rng[0])
        hi = require_number("fuzzy.output_range", rng[1])
        if not lo < hi:
            raise ConfigError("fuzzy.output_range", self.output_range, "lo < hi")
        for name, v in (("input1", m1), ("input2", m2), ("output", mo)):
            object.__setattr__(self, name, tuple(map(tuple, v.tolist())))  # as trapezoids
        object.__setattr__(self, "rules", tuple(map(tuple, r.astype(int).tolist())))
        object.__setattr__(self, "output_range", (float(lo), float(hi)))

    @classmethod
    def from_dict(cls, data: Any, field: str = "fuzzy") -> MamdaniSystem:
        """Build from a table with keys input1, input2, output, rules, output_range (what
        :meth:`to_dict` gives); errors name ``field`` and the key."""
        names = ("input1", "input2", "output", "rules", "output_range")
        if not isinstance(data, dict):
            raise ConfigError(field, data, "a table with " + ", ".join(names))
        for k in names:
            if k not in data:
                raise ConfigError(f"{field}.{k}", None, "a value (a system needs "
                                  + ", ".join(names) + ")")  # fmt: skip
        for k in data:
            if k not in names:
                raise ConfigError(f"{field}.{k}", data[k], "one of " + ", ".join(names))
        try:
            return cls(**data)
        except ConfigError as e:
            raise ConfigError(f"{field}.{e.field.split('.')[-1]}", e.value, e.allowed) from None

    def to_dict(self) -> dict[str, Any]:
        """The sets (as trapezoids), rules and output range as lists: a table that
        :meth:`from_dict` (and a scenario's ``[fuzzy_inertia.system]``) reads back."""
        return {
            "input1": [list(m) for m in self.input1],
            "input2": [list(m) for m in self.input2],
            "output": [list(m) for m in self.output],
            "rules": [list(r) for r in self.rules],
            "output_range": list(self.output_range),
        }

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Input-1 sets (n1, 4), input-2 sets (n2, 4), rules (n1, n2), output sets (n, 4), with
        triangles as trapezoids (a, b, b, c)."""
        return (
            np.array(self.input1),
            np.array(self.input2),
            np.array(self.rules, dtype=np.int64),
            np.array(self.output),
        )

    def flat(self) -> np.ndarray:
        """The engine's flat layout: input-1 sets, input-2 sets, rules, output sets."""
        mf1, mf2, rules, out = self.arrays()
        return np.concatenate([mf1.ravel(), mf2.ravel(), rules.ravel().astype(float), out.ravel()])

    def __call__(self, x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
        """Evaluate for arrays of inputs (broadcast together); returns the crisp outputs."""
        a = np.ascontiguousarray(np.broadcast_to(x1, np.broadcast(x1, x2).shape), dtype=float)
        b = np.ascontiguousarray(np.broadcast_to(x2, a.shape), dtype=float)
        out = np.empty(a.size)
        n1, n2, n_out = len(self.input1), len(self.input2), len(self.output)
        _infer_many(a.ravel(), b.ravel(), self.flat(), n1, n2, n_out, *self.output_range, out)
        return out.reshape(a.shape)
