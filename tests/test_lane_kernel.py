"""The lane kernel (quadafc/sim/_lane_template.py) against the scalar loop.

The scalar loop is the reference: it reproduces the frozen engine outputs
(tests/test_engine_reference.py). The lane kernel runs the same model with the plant, the
metrics and (where the rewrite applies) the controller vectorised across chunks of
``LANE_WIDTH`` scenarios; it may differ by roundoff (its disturbance sine is the package's
polynomial ``sincos``, and LLVM contracts vector code on its own terms), so the comparison
is to 1e-12 relative with an absolute floor of 1e-12 of each quantity's scale (the frozen
reference's own tolerance), or, for a scheme that amplifies roundoff, to a few times what a
one-ulp change of the initial state does to the scalar loop itself. Outcomes, divergence
times, clipped-rotor counts and the number of recorded samples must match exactly.
"""

from __future__ import annotations

import numba
import numpy as np
import pytest

from quadafc import (
    ConfigError,
    NumbaController,
    Scenario,
    Simulation,
    paper_disturbance,
    simulate,
)
from quadafc._jit import lanes_assume, same_in_every_lane
from quadafc.control import SCHEMES
from quadafc.model.dynamics import _derivative
from quadafc.model.params import VehicleParams
from quadafc.model.sensors import SensorConfig
from quadafc.records import M_STATE
from quadafc.signals.disturbances import Pulse, Sine, Step, evaluate
from quadafc.sim._lanify import Lanifier, NotLaneable
from quadafc.sim.engine import controller_for
from quadafc.sim.loop import LANE_MIN_BATCH, LANE_WIDTH, lane_module

RTOL = 1e-12
B = 2 * LANE_WIDTH + 3  # two full chunks and a padded one


def _scale(a: np.ndarray) -> np.ndarray:
    """Each quantity's (last axis) largest finite |a|, floored at 1e-3 of the array's."""
    scale = np.max(np.where(np.isfinite(a), np.abs(a), 0.0), axis=tuple(range(a.ndim - 1)),
                   initial=0.0)  # fmt: skip
    return np.maximum(scale, 1e-3 * max(scale.max(initial=0.0), 1e-300))


def _close(a: np.ndarray, b: np.ndarray, what: str, rtol: float = RTOL) -> None:
    """|b - a| <= rtol |a| or <= rtol of the quantity's scale; NaN where NaN."""
    ok = np.isclose(b, a, rtol=rtol, atol=0.0, equal_nan=True) | (np.abs(b - a) <= rtol * _scale(a))
    assert ok.all(), f"{what}: {(~ok).sum()} values differ, max {np.nanmax(np.abs(b - a))}"


def _batch(scheme: str, n: int = B, duration: float = 3.0, **kw) -> list[Scenario]:
    rng = np.random.default_rng(7)
    out = []
    for i in range(n):
        x0 = np.zeros(12)
        x0[:3] = rng.normal(0.0, 0.4, 3)
        x0[5] = rng.normal(0.0, 0.2)
        dist = [Sine(amplitude=rng.uniform(0.5, 2.0), frequency=rng.uniform(0.2, 2.0),
                     phase=rng.uniform(0, 3), channels=("z", "x")),
                Pulse(amplitude=rng.uniform(-1, 1), period=1.3, width=40.0, start_time=0.25,
                      channels=("y", "theta"))]  # fmt: skip
        if i % 3 == 0:
            dist.append(Step(amplitude=0.3, start_time=0.7, channels=("psi",)))
        out.append(Scenario(scheme=scheme, duration=duration, initial_state=tuple(x0),
                            disturbances=tuple(dist[: 1 + i % 3]), **kw))  # fmt: skip
    return out


def _both(scns: list[Scenario], save_every: int = 7, **kw):
    a = simulate(scns, save_every=save_every, kernel="scalar", **kw)
    b = simulate(scns, save_every=save_every, kernel="lanes", **kw)
    return a, b


KEYS = ("state", "u", "rotor_speed", "accel", "disturbance", "reference", "probes")


def _same(a, b, rtol: dict[str, float] | None = None) -> None:
    assert a.outcomes == b.outcomes
    np.testing.assert_array_equal(a.n_valid, b.n_valid)
    np.testing.assert_array_equal(a.clipped_rotors, b.clipped_rotors)
    for key in KEYS:
        _close(getattr(a, key), getattr(b, key), key, (rtol or {}).get(key, RTOL))
    for i in range(len(a)):
        if a.divergences[i] is None:
            ma, mb = a.metrics(i), b.metrics(i)
            for axis in ("x", "y", "z", "psi"):
                for k, v in ma["axes"][axis].items():
                    if v is None:
                        assert mb["axes"][axis][k] is None, (i, axis, k)
                    else:
                        np.testing.assert_allclose(mb["axes"][axis][k], v, rtol=1e-10, atol=1e-14,
                                                   err_msg=f"{i} {axis} {k}")  # fmt: skip


def _ulp_spread(scns: list[Scenario], a) -> dict[str, float]:
    """How far the scalar loop itself moves when every initial state moves by one ulp: per
    recorded quantity, the largest change over its scale. A scheme that amplifies roundoff
    cannot be held closer than that by any other arithmetic (measured on the state in 3 s:
    4.9e-15 for PID up to 4.5e-13 for ST-FPID-AFC; ST-FPID's was 1.8e-11 before its
    faster inference)."""
    nudged = [s.replace(initial_state=tuple(np.nextafter(np.array(s.initial_state), np.inf)))
              for s in scns]  # fmt: skip
    c = simulate(nudged, save_every=7, kernel="scalar")
    out = {}
    for key in KEYS:
        x, y = getattr(a, key), getattr(c, key)
        out[key] = float(np.nanmax(np.abs(y - x) / _scale(x), initial=0.0)) if x.size else 0.0
    return out


@pytest.mark.parametrize("scheme", [*sorted(SCHEMES), "indi", "adrc", "smc"])
def test_every_scheme_matches_the_scalar_loop(scheme):
    """To 1e-12, or to four times the scalar loop's own one-ulp spread where that is larger
    (measured on the state: lanes - scalar 2.3e-15 to 6.4e-14 of the scale, never more
    than the spread)."""
    scns = _batch(scheme)
    a, b = _both(scns)
    _same(a, b, {k: max(RTOL, 4.0 * v) for k, v in _ulp_spread(scns, a).items()})


def test_user_controller_runs_per_lane(user_pd):
    scns = _batch("pid", duration=2.0)
    ctrl = user_pd.CascadedPD()
    a = simulate(scns, controller=ctrl, kernel="scalar")
    b = simulate(scns, controller=ctrl, kernel="lanes")
    _same(a, b)


def test_diverging_lanes_are_masked_and_reported():
    """Some lanes diverge early (a roll moment step far beyond what the PID holds, at
    different times), the others run on; each lane's outcome, failure time and state, and
    its samples up to the failure, are those of the scalar loop."""
    scns = _batch("pid", duration=2.0)
    for i in (0, 5, 9, 17):
        kick = Step(amplitude=-4000.0, start_time=0.1 * (1 + i % 4), channels=("phi",))
        scns[i] = scns[i].replace(disturbances=(kick,))
    a, b = _both(scns, save_every=3)
    assert sum(d is not None for d in a.divergences) == 4
    _same(a, b)
    for i in range(len(scns)):
        if a.divergences[i] is not None:
            assert a.divergences[i].time == b.divergences[i].time
            np.testing.assert_allclose(b.divergences[i].state, a.divergences[i].state,
                                       rtol=1e-12, atol=1e-12)  # fmt: skip


def test_every_lane_of_a_chunk_diverging_stops_the_chunk():
    scns = [s.replace(disturbances=(Step(amplitude=-4000.0, start_time=0.05, channels=("phi",)),))
            for s in _batch("pid", n=LANE_WIDTH, duration=1.0)]  # fmt: skip
    a, b = _both(scns)
    assert all(d is not None for d in b.divergences)
    _same(a, b)


def test_control_slower_than_the_plant():
    a, b = _both(_batch("pid-ilafc", duration=2.0, dt=5e-4, control_dt=2e-3), save_every=5)
    _same(a, b)


def test_segments_of_the_lane_kernel_equal_one_go():
    scns = _batch("pid-flafc", duration=1.0)
    ctrl = controller_for(scns[0])
    whole = Simulation(scns, ctrl, kernel="lanes").advance(None, save_every=4)
    sim = Simulation(scns, ctrl, kernel="lanes")
    parts = [sim.advance(n, save_every=4) for n in (1, 250, 333, None)]
    for key in ("state", "u", "accel"):
        np.testing.assert_array_equal(np.concatenate([p[key] for p in parts], axis=1),
                                      whole[key])  # fmt: skip


def test_switching_kernels_between_segments():
    """The carry is the scalar loop's: a run may start in one kernel and go on in the other."""
    scns = _batch("pid-afc", duration=1.0)
    ctrl = controller_for(scns[0])
    ref = Simulation(scns, ctrl, kernel="scalar").advance(None, save_every=10)
    sim = Simulation(scns, ctrl, kernel="lanes")
    first = sim.advance(400, save_every=10)
    sim.kernel = "scalar"
    rest = sim.advance(None, save_every=10)
    _close(ref["state"], np.concatenate([first["state"], rest["state"]], axis=1), "state")


def test_auto_picks_lanes_for_large_batches_of_any_stages():
    scn = Scenario(duration=0.01)
    ctrl = controller_for(scn)
    assert not Simulation([scn] * (LANE_MIN_BATCH - 1), ctrl, kernel="auto").uses_lanes
    assert Simulation([scn] * LANE_MIN_BATCH, ctrl, kernel="auto").uses_lanes
    real = scn.replace(sensors=SensorConfig(model="imu"))
    assert Simulation([real] * LANE_MIN_BATCH, ctrl, kernel="auto").uses_lanes
    assert not Simulation([real] * 64, ctrl, kernel="scalar").uses_lanes


def test_refusals():
    scn = Scenario(duration=0.01)
    with pytest.raises(ConfigError, match=r"kernel.*one of auto, scalar, lanes"):
        simulate(scn, kernel="vector")
    with pytest.raises(ConfigError, match=r"kernel.*engine=.python."):
        simulate(scn, kernel="lanes", engine="python")


def test_lane_derivative_equals_the_scalar_kernel():
    """The rewritten eqs. (10)-(21) against the scalar kernel on random states, inputs and
    disturbances (a column of Z per lane)."""
    m = lane_module(controller_for(Scenario()))
    w = m.W
    rng = np.random.default_rng(3)
    vp = VehicleParams().as_array()
    z = np.zeros(m.Z_END * w)
    rows = z.reshape(-1, w)
    rows[m.Z_S : m.Z_S + 12] = rng.normal(0, 1, (12, w))
    rows[m.Z_U : m.Z_U + 4] = rng.normal(10, 5, (4, w))
    rows[m.Z_WR] = rng.normal(0, 50, w)
    rows[m.Z_D : m.Z_D + 6] = rng.normal(0, 1, (6, w))
    rows[m.Z_VP : m.Z_VP + vp.size] = vp[:, None]
    m.derivative_lanes(z, m.Z_S, m.Z_U, m.Z_U1, m.Z_U2, m.Z_U3, m.Z_WR, m.Z_VP, m.Z_D, m.Z_K1)
    for lane in range(w):
        out = np.empty(12)
        u = rows[m.Z_U : m.Z_U + 4, lane]
        _derivative(np.ascontiguousarray(rows[m.Z_S : m.Z_S + 12, lane]), u[0], u[1], u[2], u[3],
                    rows[m.Z_WR, lane], vp, np.ascontiguousarray(rows[m.Z_D : m.Z_D + 6, lane]),
                    out)  # fmt: skip
        np.testing.assert_allclose(rows[m.Z_K1 : m.Z_K1 + 12, lane], out, rtol=4e-16, atol=1e-15)


@pytest.mark.parametrize("shared", [False, True])
def test_lane_disturbances_equal_the_scalar_evaluation(shared):
    """Pulse edges, steps and sines of every lane at times around their edges, through the
    lane rewrite of the disturbance kernel (each lane its own components, or lane 0's for
    all, evaluated once and broadcast), against quadafc.signals.disturbances.evaluate."""
    from quadafc._layout import N_DIST_FIELDS
    from quadafc.sim.loop import Plant

    m = lane_module(controller_for(Scenario()))
    w = m.W
    comps = [Sine(amplitude=2.0, frequency=1.5, phase=0.3, bias=0.1, channels=("x", "psi")),
             Pulse(amplitude=-1.5, period=0.4, width=25.0, start_time=0.2, channels=("z",)),
             Step(amplitude=0.7, start_time=0.3, channels=("phi", "y"))]  # fmt: skip
    scns = [Scenario(disturbances=tuple(comps[: 1 + (0 if shared else lane) % 3]))
            for lane in range(w)]  # fmt: skip
    plant = Plant(scns)
    o_dist = m.Z_END
    z = np.zeros((o_dist + plant.dist.shape[1] * N_DIST_FIELDS) * w)
    rows = z.reshape(-1, w)
    for lane in range(w):
        rows[m.Z_ND, lane] = plant.nd[lane]
        rows[o_dist:, lane] = plant.dist[lane].ravel()
    rows[m.Z_DSHARED, 0] = 1.0 if shared else 0.0
    for t in (0.0, 0.2, 0.2999999999, 0.3, 0.3000000001, 0.29, 0.3 + 1e-12, 0.6, 0.61, 7.3):
        m.signals_lanes(z, o_dist, m.Z_ND, t, m.Z_D)
        for lane in range(w):
            want = evaluate(scns[lane].disturbances, np.array([t]))[0]
            np.testing.assert_allclose(rows[m.Z_D : m.Z_D + 6, lane], want, rtol=0, atol=5e-16)


def _sliced(a, b):
    b[0] = a[1:3][0]


def _whole(a, b):
    b[0] = a.shape[0]


def _builtin(a, b):
    b[0] = len(a)


def _returns(a, b):
    if a[0] > 0.0:
        return  # an early return: the lanes would part ways
    b[0] = a[1]


def _lane_named_local(a, b):
    l = a[0] + 1.0  # the lane rewrite's own index name, on purpose
    b[0] = l


def _helper_with_l(a, i):
    l = a[i]
    return l


def _calls_helper_with_l(a, b):
    b[0] = _helper_with_l(a, 0)


def _final_return(a, k):
    return k * a[0] + a[1]


def test_lanify_refuses_what_it_cannot_rewrite():
    with pytest.raises(NotLaneable, match="slice as a value"):
        Lanifier().top(_sliced, "f", ("a", "b"))
    with pytest.raises(NotLaneable, match="used whole"):
        Lanifier().top(_whole, "f", ("a", "b"))
    with pytest.raises(NotLaneable, match="hands an array to 'len'"):
        Lanifier().top(_builtin, "f", ("a", "b"))
    with pytest.raises(NotLaneable, match="return"):
        Lanifier().top(_returns, "f", ("a", "b"))
    # a local named l (the lane index) would silently overwrite it, in the kernel or a callee
    for fn in (_lane_named_local, _calls_helper_with_l):
        with pytest.raises(NotLaneable, match="assigns 'l', a name the rewrite uses"):
            Lanifier().top(fn, "f", ("a", "b"))


def test_a_final_return_is_stored_in_a_row():
    lz = Lanifier()
    lz.top(_final_return, "f", ("a",), options="")
    text = lz.source()
    ns = {"W": 4, "np": np}
    exec(text.split("\n\n\n", 1)[1], ns)  # plain Python: the rewrite's semantics
    z = np.zeros(4 * 4)
    rows = z.reshape(-1, 4)
    rows[0], rows[1], rows[2] = [1.0, 2, 3, 4], [10.0, 20, 30, 40], [2.0, 3, 4, 5]
    ns["f"](z, 0, 2, 3)  # a at row 0, k at row 2, the result to row 3
    np.testing.assert_array_equal(rows[3], rows[2] * rows[0] + rows[1])


def _assumes_positive(a, out):
    if lanes_assume(a[0] > 0.0):
        out[0] = a[0] * 2.0
    else:  # a fallback with a loop: the scalar loop's only
        for _ in range(int(a[1])):
            out[0] += a[0]


def test_lanes_assume_keeps_the_fast_branch_only():
    """``if lanes_assume(c): A else: B`` is A in the lanes (no loop left, B never
    compiled there) and the whole branch in the scalar kernel."""
    lz = Lanifier()
    lz.top(_assumes_positive, "f", ("a", "out"), options="", loop_free=True)
    body = lz.source().split("\n\n\n", 1)[1]
    assert "range(int(" not in body and "lanes_assume" not in body
    ns = {"W": 4, "np": np}
    exec(body, ns)
    z = np.zeros(3 * 4)
    rows = z.reshape(-1, 4)
    rows[0] = [1.0, 2.0, 3.0, 4.0]
    ns["f"](z, 0, 2)  # a at rows 0-1, out at row 2
    np.testing.assert_array_equal(rows[2], 2.0 * rows[0])
    out = np.zeros(1)
    numba.njit(_assumes_positive)(np.array([-1.5, 3.0]), out)  # scalar: the fallback runs
    assert out[0] == -4.5


def _flag(a, out):
    bad = False  # assigned again below: each lane's own, never hoisted out of the lane loop
    bad = bad | (a[0] > 1.0)
    bad = bad | (a[1] > 1.0)
    out[0] = 1.0 if bad else 0.0


def _add(a, out):
    out[1] = a[0] + a[1]


def _flag_across_a_call(a, out):
    bad = False
    _add(a, out)
    bad = bad | (out[1] > 1.0)
    out[0] = 1.0 if bad else 0.0


def _shared_scale(a, out):
    out[0] = a[0] * same_in_every_lane(a[1])


def test_distributed_locals_stay_per_lane_and_uniform_reads_take_lane_0():
    """A local assigned more than once stays each lane's own (hoisting it leaked one lane's
    divergence flag into the next lanes); one that would cross a distributed call is
    refused; same_in_every_lane reads lane 0."""
    lz = Lanifier()
    lz.top(_flag, "flag", ("a", "out"), distribute=True)
    lz.top(_shared_scale, "scale", ("a", "out"), distribute=True)
    ns = {"W": 4, "np": np}
    exec(lz.source().split("\n\n\n", 1)[1], ns)  # plain Python: the rewrite's semantics
    z = np.zeros(4 * 4)
    rows = z.reshape(-1, 4)
    rows[0], rows[1] = [2.0, 0.0, 0.5, 0.0], [2.0, 0.0, 3.0, 0.5]
    ns["flag"](z, 0, 2)
    np.testing.assert_array_equal(rows[2], [1.0, 0.0, 1.0, 0.0])
    ns["scale"](z, 0, 3)
    np.testing.assert_array_equal(rows[3], rows[0] * rows[1, 0])
    with pytest.raises(NotLaneable, match="crosses"):
        Lanifier().top(_flag_across_a_call, "f", ("a", "out"), distribute=True)


def _pair(a, i):
    return a[i] * 2.0, a[i] + 1.0


def _accumulate(a, out, k):
    out[k] += a[0]
    return out[k]


def _scaled(a, out):
    g = same_in_every_lane(a[2])
    s = _accumulate(a, out, 3)
    return s * g


def _calls(a, out):
    x, y = _pair(a, 1)
    out[0] = x + y
    v = 0.5
    v += _accumulate(a, out, 1)
    out[2] = v
    out[4] = _scaled(a, out)


class _PlainNumba:
    """numba.njit as the identity: the generated text run as plain Python."""

    @staticmethod
    def njit(*args, **kw):
        return lambda f: f


def test_inlining_the_callees_keeps_the_semantics_and_hoists_lane_0_reads():
    """The callees spliced into the caller (tuple returns, += of a call, a returned call)
    compute what the calls did, lane by lane; the lane-0 read moves before the loop."""
    rng = np.random.default_rng(5)
    outs = []
    for inline in (False, True):
        lz = Lanifier()
        lz.top(_calls, "f", ("a", "out"))
        text = lz.source(inline=inline)
        body = text.split("\n\n\n", 1)[1]
        if inline:
            assert "def _" not in body  # every callee spliced in
            loop = body.index("for l in range(W)")
            assert body.index("* W + 0]") < loop  # same_in_every_lane, hoisted
        ns = {"W": 4, "np": np, "numba": _PlainNumba, "_CACHE": False}
        exec(body, ns)
        z = rng.uniform(1.0, 2.0, 8 * 4) if not outs else outs[0][0].copy()
        start = z.copy()
        ns["f"](z, 0, 3)  # a at rows 0-2, out at rows 3-7
        outs.append((start, z))
    (z0, z1), (_, z2) = outs
    np.testing.assert_array_equal(z1, z2)
    a, out = z0.reshape(-1, 4)[:3], z0.reshape(-1, 4)[3:]
    r = z2.reshape(-1, 4)[3:]
    np.testing.assert_allclose(r[0], a[1] * 2.0 + a[1] + 1.0)
    np.testing.assert_allclose(r[1], out[1] + a[0])
    np.testing.assert_allclose(r[2], 0.5 + out[1] + a[0])
    np.testing.assert_allclose(r[4], (out[3] + a[0]) * a[2, 0])


@numba.njit
def _looping_step(p, x, meas, ref, u):
    """A PD whose loop bound is a parameter (no constant range: the rewrite keeps the loop)."""
    n = int(p[2])
    for i in range(n):
        u[1 + i] = -p[1] * meas[M_STATE + 3 + i] - p[1] * 0.3 * meas[M_STATE + 9 + i]
    u[0] = p[0] * (9.81 + 2.0 * (ref[2] - meas[M_STATE + 2]) - 2.0 * meas[M_STATE + 8])


class _LoopingPD(NumbaController):
    step = staticmethod(_looping_step)
    needs_accel = False

    def params(self, scenario: Scenario) -> np.ndarray:
        return np.array([scenario.vehicle.mass, 2.0, 3.0])


def test_which_controllers_are_rewritten_for_lanes(user_pd):
    """The cascade schemes but the fuzzy gain schedule's, and the user PD (straight-line
    code once constant loops are unrolled), are rewritten; a step with a loop of
    data-dependent length, or a kernel declared per lane (ST-FPID's schedule), is called
    per lane, with the same numbers either way."""
    for ctrl, want in ((controller_for(Scenario(scheme="pid")), True),
                       (controller_for(Scenario(scheme="pid-ilafc")), True),
                       (controller_for(Scenario(scheme="pid-flafc")), True),
                       (controller_for(Scenario(scheme="st-fpid")), False),  # lanes=False
                       (user_pd.CascadedPD(), True), (_LoopingPD(), False)):  # fmt: skip
        sim = Simulation([Scenario(duration=0.01)] * LANE_MIN_BATCH, ctrl, kernel="lanes")
        sim.advance(1)
        assert bool(sim._lanes.LANE_CTL) is want, ctrl
    scns = _batch("pid", n=LANE_WIDTH + 1, duration=1.0)
    a = simulate(scns, controller=_LoopingPD(), kernel="scalar")
    b = simulate(scns, controller=_LoopingPD(), kernel="lanes")
    _same(a, b)


def test_flafc_with_a_system_the_lanes_do_not_take_runs_per_lane():
    """PID-FLAFC's lane rewrite takes the closed-form centroid without tails. A batch in
    which one lane has unordered output sets (the general centroid), or sets that the
    output universe cuts on an edge (tails), calls the scheme per lane; either way the
    lanes equal the scalar loop."""
    from quadafc.control.fuzzy import MamdaniSystem
    from quadafc.control.fuzzy_inertia import SML, TABLE1, FuzzyInertiaConfig

    unordered = MamdaniSystem(SML, SML, ((-0.5, 0.0, 0.7), (0.0, 0.5, 1.0), (0.3, 1.0, 1.5)),
                              TABLE1, (0.0, 1.0))  # fmt: skip
    # ordered, but 0 cuts Small's rising edge and 1 Large's falling one: two tails
    tails = MamdaniSystem(SML, SML, ((-0.5, 0.1, 0.5), (0.1, 0.5, 0.9), (0.5, 0.9, 1.5)),
                          TABLE1, (0.0, 1.0))  # fmt: skip
    ctrl = controller_for(Scenario(scheme="pid-flafc"))
    for system, want in ((None, True), (unordered, False), (tails, False)):
        scns = _batch("pid-flafc", n=LANE_MIN_BATCH, duration=0.5)
        if system is not None:
            scns[3] = scns[3].replace(fuzzy_inertia=FuzzyInertiaConfig(system=system))
        sim = Simulation(scns, ctrl, kernel="lanes")
        sim.advance(1)
        assert bool(sim._lanes.LANE_CTL) is want
        if system is not None:
            _same(*_both(scns))


def test_paper_disturbances_through_lanes_match():
    scns = [Scenario(disturbances=paper_disturbance(k), duration=4.0) for k in ("sine", "pulse")]
    scns = [s.replace(scheme=sch) for s in scns for sch in ("pid", "pid-afc")] * 4
    a, b = _both(scns, save_every=1)
    _same(a, b)


def test_chunks_sharing_their_disturbance_and_reference():
    """Lanes that differ only in their initial state and gains share the disturbance and
    the reference, which the chunk then evaluates once (with the scalar loop's own libm
    sine): to 1e-12 of the scalar loop, and a chunk mixing shared and own disturbances
    too."""
    base = Scenario(scheme="pid-afc", duration=2.0, disturbances=paper_disturbance("sine"))
    scns = [s.replace(disturbances=base.disturbances, scheme="pid-afc")
            for s in _batch("pid-afc", duration=2.0)]  # fmt: skip
    scns[LANE_WIDTH + 2] = scns[LANE_WIDTH + 2].replace(disturbances=paper_disturbance("pulse"))
    a, b = _both(scns)
    _same(a, b)
