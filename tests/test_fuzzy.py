"""The exact-centroid Mamdani engine against scikit-fuzzy."""

from __future__ import annotations

import numpy as np
import pytest
import skfuzzy as fuzz

from quadafc import ConfigError
from quadafc.control.fuzzy import MamdaniSystem

SML = ((-0.5, 0.0, 0.5), (0.0, 0.5, 1.0), (0.5, 1.0, 1.5))
TABLE1 = ((2, 2, 1), (2, 1, 1), (1, 1, 0))  # paper Table 1: S=0, M=1, L=2

SYSTEMS = {
    "flafc": MamdaniSystem(SML, SML, SML, TABLE1, (0.0, 1.0)),
    "zhao-alpha": MamdaniSystem(
        tuple((c - 0.5, c, c + 0.5) for c in (-1.0, -0.5, 0.0, 0.5, 1.0)),
        tuple((c - 0.5, c, c + 0.5) for c in (-1.0, -0.5, 0.0, 0.5, 1.0)),
        ((1.0, 2.0, 3.0), (2.0, 3.0, 4.0), (3.0, 4.0, 5.0), (4.0, 5.0, 6.0)),
        # Zhao's alpha table at the 5 x 5 sampling (values 2..5 as set indices 0..3)
        ((0, 0, 0, 0, 0), (1, 1, 0, 1, 1), (3, 2, 1, 2, 3), (1, 1, 0, 1, 1), (0, 0, 0, 0, 0)),
        (2.0, 5.0),
    ),
    "trapezoids": MamdaniSystem(
        ((0.0, 0.0, 0.2, 0.5), (0.2, 0.5, 0.5, 0.8), (0.5, 0.8, 1.0, 1.0)),
        ((-1.0, -1.0, -0.4, 0.1), (-0.4, 0.1, 0.3, 1.0)),
        ((0.0, 0.1, 0.2, 0.4), (0.2, 0.4, 0.4, 0.6), (0.5, 0.6, 0.8, 0.9), (0.7, 0.95, 1.0, 1.0)),
        ((1, -1), (2, 0), (0, 3)),
        (0.0, 1.0),
    ),
    "asymmetric": MamdaniSystem(
        ((0.0, 0.0, 0.7), (0.2, 0.5, 0.9), (0.4, 1.0, 1.0)),
        ((0.0, 0.3, 0.6), (0.1, 0.6, 1.0)),
        ((-1.0, -0.2, 0.3), (-0.5, 0.1, 0.9), (0.2, 0.25, 1.4)),
        ((2, 0), (1, 1), (0, 2)),
        (-1.0, 1.2),
    ),
}


def _mf(x: np.ndarray, m) -> np.ndarray:
    """scikit-fuzzy membership: trimf for a triangle (stored as a, b, b, c), else trapmf."""
    if m[1] == m[2]:
        return fuzz.trimf(x, [m[0], m[1], m[3]])
    return fuzz.trapmf(x, list(m))


def _skfuzzy(system: MamdaniSystem, x1: np.ndarray, x2: np.ndarray, n: int = 10_001) -> np.ndarray:
    """Reference: scikit-fuzzy membership functions, min/max inference, centroid on a
    10,001-point universe."""
    lo, hi = system.output_range
    u = np.linspace(lo, hi, n)
    out_mf = [_mf(u, m) for m in system.output]
    mu1 = np.array([_mf(x1, m) for m in system.input1])  # (n1, N)
    mu2 = np.array([_mf(x2, m) for m in system.input2])
    result = np.empty(x1.size)
    for s in range(x1.size):
        clip = np.zeros(len(system.output))
        for i, row in enumerate(system.rules):
            for j, k in enumerate(row):
                if k >= 0:
                    clip[k] = max(clip[k], min(mu1[i, s], mu2[j, s]))
        agg = np.zeros_like(u)
        for k, mf in enumerate(out_mf):
            agg = np.fmax(agg, np.fmin(clip[k], mf))
        result[s] = 0.5 * (lo + hi) if agg.sum() == 0 else fuzz.defuzz(u, agg, "centroid")
    return result


@pytest.mark.parametrize("name", SYSTEMS)
def test_exact_centroid_matches_skfuzzy(name):
    system = SYSTEMS[name]
    rng = np.random.default_rng(11)
    lo1 = min(m[0] for m in system.input1)
    hi1 = max(m[3] for m in system.input1)
    lo2 = min(m[0] for m in system.input2)
    hi2 = max(m[3] for m in system.input2)
    n = 2000 if name == "flafc" else 300
    x1 = rng.uniform(lo1, hi1, n)
    x2 = rng.uniform(lo2, hi2, n)
    ours = system(x1, x2)
    theirs = _skfuzzy(system, x1, x2)
    diff = np.abs(ours - theirs)
    if name != "asymmetric":
        assert np.max(diff) <= 1e-6
    else:
        # A 0.05-wide output set: the sampled centroid's O(h^2) error shows at 10,001
        # points. The worst case must converge to our exact value as the grid refines.
        i = int(np.argmax(diff))
        fine = _skfuzzy(system, x1[i : i + 1], x2[i : i + 1], n=1_000_001)[0]
        assert abs(fine - ours[i]) < 1e-8 < diff[i] / 100
        assert np.max(diff) <= 1e-5


def test_fuzzy_system_validation():
    with pytest.raises(ConfigError, match=r"fuzzy\.rules"):
        MamdaniSystem(SML, SML, SML, ((0, 1), (1, 2)), (0.0, 1.0))
    with pytest.raises(ConfigError, match=r"fuzzy\.input1"):
        MamdaniSystem(((0.5, 0.0, 1.0),), SML, SML, ((0, 0, 0),), (0.0, 1.0))


@pytest.mark.parametrize("name", ["flafc", "zhao-alpha"])
def test_closed_form_for_ordered_sets_equals_the_kink_sweep(name):
    """The paper's systems take the closed-form path; it must equal the general sweep."""
    from quadafc.control import fuzzy as F

    system = SYSTEMS[name]
    p = np.ravel(system.output)
    n = len(system.output)
    assert F._ordered_pairs(p, 0, n)
    lo, hi = system.output_range
    rng = np.random.default_rng(4)
    w = np.zeros(8 + F._MAX_CAND)
    for _ in range(5000):
        w[:n] = rng.uniform(0, 1, n) * (rng.uniform(0, 1, n) < 0.7)
        fast = F._centroid_ordered(p, 0, n, w, 0, lo, hi)
        general = F._centroid_general(p, 0, n, w, 0, lo, hi, 8)
        assert fast == pytest.approx(general, abs=1e-12)


def test_unordered_sets_take_the_general_path():
    from quadafc.control import fuzzy as F

    system = SYSTEMS["asymmetric"]
    assert not F._ordered_pairs(np.ravel(system.output), 0, len(system.output))
