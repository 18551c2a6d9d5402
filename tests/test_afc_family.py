"""The AFC family: disturbance rejection physics, mismatch, learning, fuzzy, self-tuning.

Tolerances are derived in each test from the physics, not copied from a run.
"""

from __future__ import annotations

import numpy as np
import pytest

from quadafc import (
    AFCConfig,
    CascadePIDConfig,
    Scenario,
    SchemeController,
    Step,
    StepReference,
    paper_disturbance,
    simulate,
)
from quadafc.control import SCHEMES
from quadafc.control.selftuning import scheduled_gains

AFC_SCHEMES = [k for k, v in SCHEMES.items() if v.afc]
TS = 1e-3


def _z_rms(r, after=0.0):
    sel = r.t >= after
    return float(np.sqrt(np.mean((r.reference[0, sel, 2] - r.state[0, sel, 2]) ** 2)))


def test_afc_with_true_inertia_holds_hover_exactly():
    """At hover T' = IN alpha' exactly (both -m g before the first command), so Q* = 0."""
    r = simulate(Scenario(scheme="pid-afc", reference=StepReference(0, 0, 0, 0), duration=5.0))
    assert np.max(np.abs(r.state)) < 1e-12


def test_afc_removes_a_constant_z_disturbance():
    """2 m/s^2 on z from t = 10 s. PID's integrator (Ki = 4) has not removed it 8 s later;
    AFC with the true mass cancels it within a sample, leaving the one-sample-delay residue."""
    scn = Scenario(reference=StepReference(0, 0, 1, 0), disturbances=(Step(2.0, 10.0, ("z",)),))
    pid = simulate(scn).metrics()["axes"]["z"]["steady_state_error"]
    afc = simulate(scn.replace(scheme="pid-afc")).metrics()["axes"]["z"]["steady_state_error"]
    assert afc < 1e-3
    assert pid > 3 * afc and pid > 1e-3


@pytest.mark.parametrize("dist", ["sine", "pulse"])
@pytest.mark.parametrize("scheme", AFC_SCHEMES)
def test_every_afc_scheme_beats_pid_in_z(scheme, dist):
    scn = Scenario(disturbances=paper_disturbance(dist))
    pid = simulate(scn)
    afc = simulate(scn.replace(scheme=scheme))
    assert afc.outcomes[0] == "completed"
    # Whole run (the paper's comparison)...
    assert _z_rms(afc) < _z_rms(pid)
    # ...and the disturbance-rejection regime after the 5 s step transient, where a
    # one-sample-delayed estimate of a 1 Hz disturbance leaves ~omega Ts = 0.6 % of it:
    # demand at least a factor 5.
    assert _z_rms(afc, 5.0) < 0.2 * _z_rms(pid, 5.0)


@pytest.mark.parametrize("factor", [0.5, 1.5])
@pytest.mark.parametrize("dist", ["sine", "pulse"])
def test_afc_beats_pid_with_inertia_mismatched_by_half(factor, dist):
    """With IN = rho m the AFC loop still rejects the disturbance (the estimate
    T' - IN alpha' scales the PID command by 1/rho instead); only the step transient is
    slower (rho > 1) or faster (rho < 1). So the disturbance-rejection regime is compared."""
    scn = Scenario(disturbances=paper_disturbance(dist))
    pid = simulate(scn)
    for scheme in ("pid-afc", "st-fpid-afc"):
        afc = simulate(scn.replace(scheme=scheme, afc=AFCConfig(inertia_factor=factor)))
        assert afc.outcomes[0] == "completed"
        assert _z_rms(afc, 5.0) < 0.5 * _z_rms(pid, 5.0), scheme


def test_ilafc_inertia_bounded_and_error_does_not_grow_over_60_s():
    scn = Scenario(scheme="pid-ilafc", duration=60.0, disturbances=paper_disturbance("sine"))
    r = simulate(scn)
    assert r.outcomes[0] == "completed"
    lo, hi = scn.learning.bounds
    nominal = (0.65, 0.65, 0.65, 7.5e-3, 7.5e-3, 1.3e-2)
    for c in (2, 3, 4, 5):
        assert np.all(r.inertia[0, :, c] >= lo * nominal[c] - 1e-15)
        assert np.all(r.inertia[0, :, c] <= hi * nominal[c] + 1e-15)
    e = r.reference[0, :, 2] - r.state[0, :, 2]
    windows = [np.sqrt(np.mean(e[(r.t >= a) & (r.t < a + 10)] ** 2)) for a in (10, 20, 30, 40, 50)]
    # Not growing: the last window is no worse than the first (plus rounding).
    assert windows[-1] <= windows[0] * 1.05 + 1e-9, windows


def test_ilafc_learns_and_freezes_inside_the_band():
    scn = Scenario(scheme="pid-ilafc", disturbances=paper_disturbance("pulse"), duration=10.0)
    r = simulate(scn)
    in_z = r.inertia[0, :, 2]
    assert np.ptp(in_z) > 0.01  # it learns
    e = np.abs(r.reference[0, :, 2] - r.state[0, :, 2])
    # The recorded IN at sample k already includes that sample's update from e_k: where
    # |e_k| is inside the band it equals the value at k - 1.
    quiet = e[1:] < scn.learning.band["z"]
    assert quiet.sum() > 100
    np.testing.assert_array_equal(in_z[1:][quiet], in_z[:-1][quiet])


def test_flafc_inertia_stays_in_its_range_and_follows_table1():
    scn = Scenario(scheme="pid-flafc", disturbances=paper_disturbance("sine"))
    r = simulate(scn)
    lo, hi = scn.fuzzy_inertia.inertia_range
    in_z = r.inertia[0, 1:, 2]
    assert np.all(in_z >= lo * 0.65 - 1e-12) and np.all(in_z <= hi * 0.65 + 1e-12)
    # At rest on target |e| is Small and |y| = 1 m is Large: rule (S, L) -> M, the middle.
    assert in_z[-1] == pytest.approx(0.65, rel=0.02)


def test_outer_loop_afc_option_rejects_an_x_force():
    dist = (Step(1.0, 8.0, ("x",)),)
    base = Scenario(scheme="pid-afc", disturbances=dist)
    inner = simulate(base)
    outer = simulate(base.replace(afc=AFCConfig(channels=("x", "y", "z", "phi", "theta", "psi"))))
    ex_inner = inner.metrics()["axes"]["x"]["steady_state_error"]
    ex_outer = outer.metrics()["axes"]["x"]["steady_state_error"]
    assert ex_outer < 0.2 * ex_inner


def test_st_fpid_schedule_at_the_origin_is_the_closed_form_centroids():
    """At e = de/dt = 0 only the centre rule fires fully: Kp' = Kd' = centroid of the Big
    triangle (0, 1, 2) cut to [0, 1] = 2/3; alpha = centroid of the triangle (2, 3, 4) = 3."""
    scn = Scenario(scheme="st-fpid")
    kp, ki, kd = scheduled_gains(scn, "z", 0.0, 0.0)
    assert kp == pytest.approx(5.0 + 10.0 * 2 / 3, rel=1e-12)
    assert kd == pytest.approx(2.5 + 5.0 * 2 / 3, rel=1e-12)
    assert ki == pytest.approx(kp**2 / (3.0 * kd), rel=1e-12)
    # A PD loop of Table 4 (Ki = 0) stays PD.
    assert scheduled_gains(scn, "phi", 0.0, 0.0)[1] == 0.0


def test_table4_integral_keeps_the_configured_ki():
    """self_tuning.integral = "table4" schedules Kp and Kd and keeps each loop's configured
    Ki (Table 4's z: 4; a user's 2.5), as documented; before this was fixed it gave Ki = 0
    on every scheduled loop."""
    from quadafc.control.selftuning import SelfTuningConfig

    scn = Scenario(scheme="st-fpid", self_tuning=SelfTuningConfig(integral="table4"))
    _, ki, kd = scheduled_gains(scn, "z", 0.1, -0.3)
    assert ki == 4.0 and kd > 0.0
    assert scheduled_gains(scn, "phi", 0.0, 0.0)[1] == 0.0  # Table 4's PD loop
    user = scn.replace(pid=CascadePIDConfig(gains={"z": {"ki": 2.5}}))
    assert scheduled_gains(user, "z", 0.1, -0.3)[1] == 2.5
    # and the run: its z loop integrates (a constant disturbance leaves no offset)
    step = Step(amplitude=0.5, start_time=5.0, channels=("z",))
    for mode in ("zhao", "table4"):
        run = simulate(scn.replace(self_tuning=SelfTuningConfig(integral=mode), duration=15.0,
                                   disturbances=(step,)))  # fmt: skip
        assert abs(run.metrics()["axes"]["z"]["steady_state_error"]) < 5e-3, mode


def test_st_fpid_gains_stay_in_range():
    scn = Scenario(scheme="st-fpid")
    rng = np.random.default_rng(5)
    for _ in range(300):
        kp, _, kd = scheduled_gains(scn, "theta", rng.uniform(-1, 1), rng.uniform(-10, 10))
        assert 0.25 - 1e-12 <= kp <= 0.75 + 1e-12 and 0.25 - 1e-12 <= kd <= 0.75 + 1e-12


@pytest.mark.parametrize("scheme", list(SCHEMES))
def test_python_and_compiled_engines_agree_for_every_scheme(scheme):
    scn = Scenario(scheme=scheme, disturbances=paper_disturbance("pulse"), duration=3.0)
    c = simulate(scn)
    p = simulate(scn, controller=SchemeController(scn))
    np.testing.assert_allclose(c.state, p.state, rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(c.inertia, p.inertia, rtol=1e-9, atol=1e-12)


def test_trial_to_trial_learning_reports_each_trial():
    """The classical mode: IN(t) learned across repeated trials, error norm per trial.
    (The paper's law has no convergence guarantee for a parameter; docs/paper-notes.md
    shows it drifting or diverging on the paper's scenario, so no convergence is asserted.)"""
    from quadafc.experiments import learn_over_trials

    scn = Scenario(disturbances=paper_disturbance("sine"), duration=5.0,
                   afc=AFCConfig(inertia_factor=1.5))  # fmt: skip
    res = learn_over_trials(scn, trials=3, phi=-0.1, psi=0.0)
    assert res.error_rms.shape == (3, 6) and res.outcomes == ["completed"] * 3
    assert not np.array_equal(res.inertia[0], res.inertia[-1])  # it learned
    lo, hi = scn.learning.bounds
    assert np.all(res.inertia[:, :, 2] >= lo * 0.65 - 1e-12)
    assert np.all(res.inertia[:, :, 2] <= hi * 0.65 + 1e-12)
    # Trial 0 is plain PID-AFC with the crude inertia.
    ref = simulate(scn.replace(scheme="pid-afc"))
    np.testing.assert_allclose(res.inertia[0, :, 2], 1.5 * 0.65)
    assert res.error_rms[0, 2] == pytest.approx(
        np.sqrt(np.mean((ref.reference[0, :, 2] - ref.state[0, :, 2]) ** 2)), rel=1e-3
    )


def test_trial_learning_stops_at_a_diverged_trial():
    from quadafc.experiments import learn_over_trials

    scn = Scenario(disturbances=paper_disturbance("sine"), duration=5.0,
                   afc=AFCConfig(inertia_factor=1.5))  # fmt: skip
    res = learn_over_trials(scn, trials=5, phi=-3.0, psi=0.0)
    assert res.outcomes[-1] == "diverged" and len(res.outcomes) < 5
    assert res.error_rms.shape[0] == len(res.outcomes)
    assert np.all(np.isfinite(res.error_rms))


def _flafc_inertia(scn, e, y, nominal=2.0):
    """IN / IN_nom per channel from the compiled FLAFC kernel at |e| = e, |y| = y."""
    from quadafc._layout import LOOPS
    from quadafc.control import fuzzy_inertia as fi
    from quadafc.control.afc import A_ON, A_PER
    from quadafc.control.fuzzy import _MAX_CAND, MAX_OUT_SETS

    p_fz = fi.pack(scn.fuzzy_inertia, dict.fromkeys(LOOPS, nominal))
    p_afc = np.zeros(6 * A_PER)
    p_afc[A_ON::A_PER] = 1.0
    x = np.zeros(12)
    x[6:] = e  # the previous sample's errors
    w = np.zeros(MAX_OUT_SETS + _MAX_CAND)
    fi.fuzzy_inertia(np.concatenate([p_fz, p_afc]), 0, p_fz.size, np.full(6, float(y)), 0, x,
                     0, 6, False, w, 0, MAX_OUT_SETS)  # fmt: skip
    return x[:6] / nominal


@pytest.mark.parametrize(("sets", "lo", "hi"), [("clipped", 2 / 3, 4 / 3), ("unclipped", 0.5, 1.5)])
def test_flafc_output_sets_effective_inertia_range(sets, lo, hi):
    """Table 1: |e|, |y| both Small fire L alone, both Large fire S alone. Clipped at 0..1,
    a lone S or L triangle (half-width 0.5) has its centroid 1/6 inside the range, so IN
    spans 0.5 + [1/6, 5/6] of the 0.5..1.5 range; unclipped sets reach its ends."""
    from quadafc import FuzzyInertiaConfig

    scn = Scenario(scheme="pid-flafc", fuzzy_inertia=FuzzyInertiaConfig(output_sets=sets))
    np.testing.assert_allclose(_flafc_inertia(scn, 0.0, 0.0), hi, rtol=1e-12)
    np.testing.assert_allclose(_flafc_inertia(scn, 5.0, 5.0), lo, rtol=1e-12)
    inner = [_flafc_inertia(scn, e, y)[2] for e in np.linspace(0, 1, 9) for y in (0.3, 0.7)]
    assert lo - 1e-12 <= min(inner) and max(inner) <= hi + 1e-12


@pytest.mark.parametrize(
    ("sets", "kp", "kd"), [("clipped", (25 / 3, 35 / 3), (25 / 6, 35 / 6)),
                           ("unclipped", (5.0, 15.0), (2.5, 7.5))],
)  # fmt: skip
def test_st_fpid_output_sets_effective_gain_range(sets, kp, kd):
    """z (Table 4: Kp 10, Kd 5, ranges 0.5..1.5 x): one rule fires alone at each extreme.
    Clipped, a lone Small or Big set's centroid is 1/3 or 2/3, so Kp spans 8.33 to 11.67;
    unclipped sets reach 5 to 15."""
    from quadafc import SelfTuningConfig

    scn = Scenario(scheme="st-fpid", self_tuning=SelfTuningConfig(output_sets=sets))
    # (e, de/dt) normalised: (S, VS) -> Kp' Small, Kd' Big; (M, M) -> Kp' Big; VS -> Kd' Small
    kp_lo, _, kd_hi = scheduled_gains(scn, "z", -0.5, -10.0)
    kp_hi, _, _ = scheduled_gains(scn, "z", 0.0, 0.0)
    _, _, kd_lo = scheduled_gains(scn, "z", -1.0, 0.0)
    np.testing.assert_allclose([kp_lo, kp_hi, kd_lo, kd_hi], [*kp, *kd], rtol=1e-12)
    rng = np.random.default_rng(3)
    for _ in range(200):
        g, _, d = scheduled_gains(scn, "z", rng.uniform(-1.2, 1.2), rng.uniform(-3, 3))
        assert kp[0] - 1e-9 <= g <= kp[1] + 1e-9 and kd[0] - 1e-9 <= d <= kd[1] + 1e-9


def test_output_sets_option_is_validated_and_defaults_to_clipped():
    from quadafc import ConfigError, FuzzyInertiaConfig, SelfTuningConfig

    assert FuzzyInertiaConfig().output_sets == SelfTuningConfig().output_sets == "clipped"
    for cls, field in ((FuzzyInertiaConfig, "fuzzy_inertia"), (SelfTuningConfig, "self_tuning")):
        with pytest.raises(ConfigError) as e:
            cls.from_dict({"output_sets": "shoulder"})
        assert e.value.field == f"{field}.output_sets"
