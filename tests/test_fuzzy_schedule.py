"""The fast paths of the fuzzy kernels against the generic ones and scikit-fuzzy.

ST-FPID's gain schedule fuzzifies only the two sets each input can be in, fires only the
2 x 2 rule block they span, and takes its centroids from terms precomputed at pack time
(:func:`quadafc.control.fuzzy.centroid_plan`). Each helper is checked against the
implementation it replaced on many random inputs: bit for bit where the arithmetic is the
same, to 1e-12 where only the order of operations differs.
"""

from __future__ import annotations

import numpy as np
import pytest
import skfuzzy as fuzz

from quadafc import Scenario
from quadafc._jit import materialize
from quadafc._layout import LOOPS
from quadafc.control import fuzzy as F
from quadafc.control import fuzzy_inertia as fi
from quadafc.control import selftuning as st
from quadafc.control._config import unclipped_sets
from quadafc.control.afc import A_ON, A_PER
from quadafc.control.fuzzy_inertia import SML
from quadafc.control.selftuning import SelfTuningConfig

materialize()  # call the kernels' dispatchers directly (compiled once per test process)


def _st_params(output_sets: str = "clipped") -> np.ndarray:
    scn = Scenario(scheme="st-fpid", self_tuning=SelfTuningConfig(output_sets=output_sets))
    return st.pack(scn.self_tuning, scn.pid.gains)


def _edges_and_random(rng: np.random.Generator, n: int) -> np.ndarray:
    peaks = np.array([-1.0, -0.5, 0.0, 0.5, 1.0])
    near = np.concatenate([np.nextafter(peaks, -2.0), np.nextafter(peaks, 2.0)])
    return np.concatenate([peaks, near[(near >= -1) & (near <= 1)], rng.uniform(-1, 1, n)])


def test_partition_pair_is_trap_bit_for_bit():
    p = _st_params()
    w = np.zeros(5)
    for x in _edges_and_random(np.random.default_rng(0), 20_000):
        F.memberships(x, p, st.ST_IN, 5, w, 0)
        k, mu0, mu1 = st._partition_pair(x, p, st.ST_IN)
        fast = np.zeros(5)
        fast[k], fast[k + 1] = mu0, mu1
        assert np.array_equal(fast, w), x


def _trap_branches(x, a, b, c, d):
    """The membership as early returns (what the select form in F.trap replaced)."""
    if x < a or x > d:
        return 0.0
    if x >= b and x <= c:
        return 1.0
    if x < b:
        return (x - a) / (b - a)
    return (d - x) / (d - c)


def test_trap_as_selects_is_the_branches_bit_for_bit():
    """On every breakpoint, next to it, between and outside, with vertical edges (a == b,
    c == d) and triangles (b == c)."""
    rng = np.random.default_rng(8)
    for _ in range(400):
        a, b, c, d = np.sort(rng.choice([0.0, 0.5, 1.0, 2.0, 3.5, 4.0], 4))
        if a == d:
            continue
        pts = np.array([a, b, c, d])
        xs = np.concatenate([pts, np.nextafter(pts, -9.0), np.nextafter(pts, 9.0),
                             rng.uniform(a - 1.0, d + 1.0, 20)])  # fmt: skip
        for x in xs:
            assert F.trap(x, a, b, c, d) == _trap_branches(x, a, b, c, d), (x, a, b, c, d)
    assert np.isnan(F.trap(np.nan, 0.0, 1.0, 1.0, 2.0))


def _ordered_random(rng: np.random.Generator, n: int) -> np.ndarray:
    """Ordered sets from sorted breakpoints; some rounded (vertical sides, touching feet),
    some triangles."""
    while True:
        pts = np.sort(rng.uniform(0.0, 10.0, 2 * n + 2))
        if rng.uniform() < 0.3:
            pts = np.round(pts)
        sets = np.array([pts[2 * k : 2 * k + 4] for k in range(n)])
        tri = rng.uniform(size=n) < 0.5
        sets[tri, 2] = sets[tri, 1]
        if np.all(sets[:, 3] > sets[:, 0]) and F.ordered(sets):
            return sets


def _paper_plans() -> dict[str, tuple[np.ndarray, float, float]]:
    gain = np.array([F.as_trapezoid(m) for m in st.GAIN_SETS])
    sml = np.array([F.as_trapezoid(m) for m in SML])
    return {
        "gain": (gain, 0.0, 1.0),
        "gain-unclipped": (unclipped_sets(gain, 0.0, 1.0)[0], 0.0, 1.0),
        "alpha": (np.array([F.as_trapezoid(m) for m in st.ALPHA_SETS]), 2.0, 5.0),
        "flafc": (sml, 0.0, 1.0),
        "flafc-unclipped": (unclipped_sets(sml, 0.0, 1.0)[0], 0.0, 1.0),
    }


def _compare(sets: np.ndarray, lo: float, hi: float, rng: np.random.Generator, draws: int):
    n = len(sets)
    plan = F.centroid_plan(sets, lo, hi)
    p = np.concatenate([sets.ravel(), plan])
    w = np.zeros(n)
    worst = 0.0
    for _ in range(draws):
        w[:] = rng.uniform(0, 1, n) * (rng.uniform(0, 1, n) < 0.7)
        if rng.uniform() < 0.2:
            w[:] = np.round(w * 2) / 2  # levels 0, 1/2, 1: caps and tops exactly
        fast = F.centroid_terms(p, 4 * n, n, w, 0, lo, hi)
        ref = F._centroid_ordered(p, 0, n, w, 0, lo, hi)
        worst = max(worst, abs(fast - ref) / max(1.0, abs(ref)))
    return worst


@pytest.mark.parametrize("name", list(_paper_plans()))
def test_centroid_terms_equal_the_closed_form_they_replace(name):
    sets, lo, hi = _paper_plans()[name]
    assert F.ordered(sets) and F._ordered_pairs(np.ravel(sets), 0, len(sets))
    assert _compare(sets, lo, hi, np.random.default_rng(1), 20_000) <= 1e-14


def test_centroid_terms_on_random_ordered_systems():
    """Any ordered system, any universe cutting it anywhere (edges, plateaus, outside)."""
    rng = np.random.default_rng(2)
    worst = 0.0
    for _ in range(1500):
        n = int(rng.integers(1, F.MAX_OUT_SETS + 1))
        sets = _ordered_random(rng, n)
        lo, hi = np.sort(rng.uniform(-1.0, 11.0, 2))
        if rng.uniform() < 0.3:
            lo, hi = sets.min(), sets.max()
        if hi - lo > 1e-3:
            plan = F.centroid_plan(sets, lo, hi)
            tails = plan[2 + 12 * n :].reshape(4, 6, n)  # set lo, hi; overlap lo, hi
            assert int(plan[1]) == np.count_nonzero(np.any(tails != 0.0, axis=1))
            assert not np.any(tails[2:, :, n - 1])  # (n - 1 overlaps)
            assert plan.size == F.plan_size(n)
            worst = max(worst, _compare(sets, lo, hi, rng, 20))
    assert worst <= 1e-12


def test_ordered_matches_the_kernel_and_the_plan_refuses_unordered_sets():
    rng = np.random.default_rng(3)
    for _ in range(2000):
        n = int(rng.integers(1, 6))
        sets = np.sort(rng.choice(np.arange(8.0), (n, 4)), axis=1)
        sets = sets[np.argsort(sets[:, 0])]
        assert F.ordered(sets) == F._ordered_pairs(np.ravel(sets), 0, n)
    with pytest.raises(ValueError, match="not ordered"):
        F.centroid_plan(np.array([[0.0, 1.0, 1.0, 2.0], [0.5, 1.0, 1.0, 1.5]]), 0.0, 2.0)


def _generic_gains(p: np.ndarray, i: int, e: float, e_prev: float, ts: float):
    """The schedule as it was computed before the fast path: five memberships per input,
    25 rules per table, the generic centroid."""
    sb = i * st.S_PER
    w = np.zeros(15 + F._MAX_CAND)
    de = (e - e_prev) / ts
    en = min(max(e / p[sb + st.S_ESCALE], -1.0), 1.0)
    dn = min(max(de / p[sb + st.S_DESCALE], -1.0), 1.0)
    F.memberships(en, p, st.ST_IN, 5, w, 0)
    F.memberships(dn, p, st.ST_IN, 5, w, 5)
    out = []
    for rules, sets, n, lo, hi in ((st.ST_KP_RULES, st.ST_GAIN_OUT, 2, 0.0, 1.0),
                                   (st.ST_KD_RULES, st.ST_GAIN_OUT, 2, 0.0, 1.0),
                                   (st.ST_AL_RULES, st.ST_AL_OUT, 4, 2.0, 5.0)):  # fmt: skip
        F.fire_memberships(w, 0, 5, 5, 5, p, rules, 10, n)
        out.append(F.centroid(p, sets, n, w, 10, lo, hi, 15))
    kpn, kdn, alpha = out
    kp = p[sb + st.S_KPMIN] + (p[sb + st.S_KPMAX] - p[sb + st.S_KPMIN]) * kpn
    kd = p[sb + st.S_KDMIN] + (p[sb + st.S_KDMAX] - p[sb + st.S_KDMIN]) * kdn
    ki = kp * kp / (alpha * kd) if p[sb + st.S_KIMODE] != 0.0 and kd > 0.0 else 0.0
    return kp, ki, kd


@pytest.mark.parametrize("output_sets", ["clipped", "unclipped"])
def test_st_gains_equal_the_generic_inference(output_sets):
    p = _st_params(output_sets)
    w = np.zeros(15 + F._MAX_CAND)
    rng = np.random.default_rng(5)
    ts = 1e-3
    for _ in range(4000):
        i = int(rng.integers(2, 6))  # z, phi, theta, psi
        e = rng.uniform(-1.5, 1.5) * p[i * st.S_PER + st.S_ESCALE]
        de = rng.uniform(-1.5, 1.5) * p[i * st.S_PER + st.S_DESCALE]
        if rng.uniform() < 0.2:  # on the sets' peaks and feet
            e = np.round(e / p[i * st.S_PER + st.S_ESCALE] * 2) / 2 * p[i * st.S_PER + st.S_ESCALE]
        fast = st.st_gains(p, 0, i, e, e - de * ts, ts, False, w, 0, 10, 15)
        ref = _generic_gains(p, i, e, e - de * ts, ts)
        np.testing.assert_allclose(fast, ref, rtol=1e-12, atol=0.0)


def test_schedule_outputs_against_skfuzzy():
    """Kp', Kd' and alpha (the three inferences) against scikit-fuzzy's sampled centroid."""
    p = _st_params()
    u_gain = np.linspace(0.0, 1.0, 10_001)
    u_alpha = np.linspace(2.0, 5.0, 10_001)
    gain_mf = [fuzz.trimf(u_gain, list(m)) for m in st.GAIN_SETS]
    alpha_mf = [fuzz.trimf(u_alpha, list(m)) for m in st.ALPHA_SETS]
    in_mf = lambda x: [fuzz.trimf(np.array([x]), list(m))[0] for m in st.INPUT_SETS]  # noqa: E731
    rng = np.random.default_rng(6)
    i, sb, ts = 2, 2 * st.S_PER, 1e-3
    w = np.zeros(15 + F._MAX_CAND)
    for _ in range(200):
        en, dn = rng.uniform(-1, 1, 2)
        e = en * p[sb + st.S_ESCALE]
        de = dn * p[sb + st.S_DESCALE]
        kp, ki, kd = st.st_gains(p, 0, i, e, e - de * ts, ts, False, w, 0, 10, 15)
        # invert the affine maps of the kernel back to Kp', Kd', alpha
        kpn = (kp - p[sb + st.S_KPMIN]) / (p[sb + st.S_KPMAX] - p[sb + st.S_KPMIN])
        kdn = (kd - p[sb + st.S_KDMIN]) / (p[sb + st.S_KDMAX] - p[sb + st.S_KDMIN])
        alpha = kp * kp / (ki * kd)
        m1, m2 = in_mf(e / p[sb + st.S_ESCALE]), in_mf(de / p[sb + st.S_DESCALE])
        cases = (
            (st.KP_RULES, kpn, u_gain, gain_mf, 0),
            (st.KD_RULES, kdn, u_gain, gain_mf, 0),
            (st.ALPHA_RULES, alpha, u_alpha, alpha_mf, 2),
        )
        for table, value, u, mfs, off in cases:
            agg = np.zeros_like(u)
            for a in range(5):
                for b in range(5):
                    k = table[a][b] - off
                    agg = np.fmax(agg, np.fmin(min(m1[a], m2[b]), mfs[k]))
            assert value == pytest.approx(fuzz.defuzz(u, agg, "centroid"), abs=1e-6)


@pytest.mark.parametrize("output_sets", ["clipped", "unclipped"])
def test_schedule_plans_have_no_tails(output_sets):
    """The schedule's universes cut its sets only at peaks: no tail terms (the general
    tail loop never runs), and the plans' ends are where the layout says."""
    p = _st_params(output_sets)
    assert p[st.ST_GAIN_PLAN + 1] == 0 and p[st.ST_AL_PLAN + 1] == 0
    assert st.ST_AL_PLAN - st.ST_GAIN_PLAN == F.plan_size(2)
    assert st.N_PARAM - st.ST_AL_PLAN == F.plan_size(4) and p.size == st.N_PARAM


def _flafc_params(system=None) -> np.ndarray:
    from quadafc.control.fuzzy_inertia import FuzzyInertiaConfig

    cfg = FuzzyInertiaConfig() if system is None else FuzzyInertiaConfig(system=system)
    scn = Scenario(scheme="pid-flafc", fuzzy_inertia=cfg)
    return fi.pack(scn.fuzzy_inertia, dict.fromkeys(LOOPS, 0.02))


def test_flafc_takes_the_plan_only_for_ordered_sets():
    p = _flafc_params()
    assert p[fi.FZ_ORDERED] == 1.0
    asym = F.MamdaniSystem(
        ((0.0, 0.0, 0.7), (0.2, 0.5, 0.9), (0.4, 1.0, 1.0)),
        ((0.0, 0.3, 0.6), (0.1, 0.6, 0.8), (0.5, 1.0, 1.0)),
        ((-1.0, -0.2, 0.3), (-0.5, 0.1, 0.9), (0.2, 0.25, 1.4)),
        ((2, 0, 1), (1, 1, 0), (0, 2, 2)),
        (-1.0, 1.2),
    )
    q = _flafc_params(asym)
    assert q[fi.FZ_ORDERED] == 0.0 and not np.any(q[fi.FZ_PLAN :])


def test_flafc_kernel_equals_the_generic_inference():
    p = _flafc_params()
    afc = np.zeros(6 * A_PER)
    afc[A_ON::A_PER] = 1.0
    pp = np.concatenate([p, afc])
    rng = np.random.default_rng(7)
    x = np.zeros(12)  # IN at 0..5, previous errors at 6..11
    meas = np.zeros(6)
    w = np.zeros(5 + F._MAX_CAND)
    for _ in range(3000):
        x[6:] = rng.uniform(-1.2, 1.2, 6) * np.array([1, 1, 1, 0.35, 0.35, 0.35])
        meas[:] = rng.uniform(-1.2, 1.2, 6) * np.array([1, 1, 1, 0.35, 0.35, 0.35])
        fi.fuzzy_inertia(pp, 0, fi.N_PARAM, meas, 0, x, 0, 6, False, w, 0, 5)
        for c in range(6):
            fb = c * fi.F_PER
            en = min(abs(x[6 + c]) / p[fb + fi.F_ESCALE], 1.0)
            yn = min(abs(meas[c]) / p[fb + fi.F_YSCALE], 1.0)
            n = F.infer(en, yn, p, fi.FZ_E, 3, fi.FZ_Y, 3, fi.FZ_RULES, fi.FZ_OUT, 3, 0.0, 1.0,
                        w, 0, 5)  # fmt: skip
            ref = p[fb + fi.F_INLO] + (p[fb + fi.F_INHI] - p[fb + fi.F_INLO]) * n
            assert x[c] == pytest.approx(ref, rel=1e-12, abs=0.0)
