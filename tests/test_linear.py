"""quadafc.linear: the plant's Jacobians, the linear cascade against the nonlinear simulation
and the margins against python-control and textbook values."""

import math
import subprocess
import sys

import control
import numpy as np
import pytest

import quadafc
from quadafc import CascadePIDConfig, Scenario, StepReference, VehicleParams, simulate
from quadafc._layout import STATE_NAMES
from quadafc.linear import (
    closed_loop,
    hover_trim,
    jacobians,
    linearize,
    loop_analysis,
    loop_transfer,
    margins,
    plant_rhs,
)
from quadafc.model.dynamics import state_derivative

P = VehicleParams()
# Off hover: tilted, turning, unequal rotors (omega_r != 0), so every term of eqs. 10-21 counts.
X_OFF = np.array([0.3, -0.2, 1.0, 0.2, -0.15, 0.4, 0.5, -0.3, 0.2, 0.7, -0.4, 0.3])
U_OFF = np.array([7.0, 0.05, -0.08, 0.004])


def _fd_jacobians(x0, u0, h=1e-6):
    """Central differences of the engine's Numba kernel."""

    def f(x, u):
        return state_derivative(x[None], u[None], P)[0]

    a = np.column_stack([(f(x0 + h * e, u0) - f(x0 - h * e, u0)) / (2 * h) for e in np.eye(12)])
    b = np.column_stack([(f(x0, u0 + h * e) - f(x0, u0 - h * e)) / (2 * h) for e in np.eye(4)])
    return a, b


@pytest.mark.parametrize("where", ["hover", "off"])
def test_jacobians_match_finite_differences_of_the_kernel(where):
    x0, u0 = hover_trim(P) if where == "hover" else (X_OFF, U_OFF)
    # The NumPy copy of eqs. 10-21 is the engine's kernel.
    np.testing.assert_allclose(plant_rhs(x0, u0, P), state_derivative(x0[None], u0[None], P)[0],
                               rtol=1e-13, atol=1e-13)  # fmt: skip
    a, b, f0 = jacobians(x0, u0, P)
    a_fd, b_fd = _fd_jacobians(x0, u0)
    np.testing.assert_allclose(a, a_fd, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(b, b_fd, rtol=1e-6, atol=1e-6)
    if where == "hover":
        assert np.all(f0 == 0)  # a trim
        # textbook hover model: x'' = g theta, y'' = -g phi, z'' = U1/m, phi'' = l U2 / Ixx
        assert a[6, 4] == pytest.approx(P.gravity) and a[7, 3] == pytest.approx(-P.gravity)
        assert b[8, 0] == pytest.approx(1 / P.mass)
        assert b[9, 1] == pytest.approx(P.arm_length / P.ixx)


def test_linearize_names_and_operating_point():
    sys_ = linearize(Scenario())
    assert isinstance(sys_, control.StateSpace)
    assert sys_.state_labels == list(STATE_NAMES) == sys_.output_labels
    assert sys_.input_labels == ["U1", "U2", "U3", "U4"]
    np.testing.assert_array_equal(sys_.C, np.eye(12))
    assert sys_.u0[0] == pytest.approx(P.mass * P.gravity)
    tilted = linearize(Scenario(), at=X_OFF)
    assert tilted.u0[0] == pytest.approx(P.hover_thrust / (math.cos(0.2) * math.cos(-0.15)))
    assert np.any(tilted.f0 != 0)  # not a trim, and the model says so
    cl = linearize(Scenario(), closed_loop=True)
    assert cl.input_labels == ["x_ref", "y_ref", "z_ref", "psi_ref"]
    assert cl.output_labels == list(STATE_NAMES)
    assert cl.state_labels[:12] == list(STATE_NAMES) and "z_I" in cl.state_labels


def test_import_quadafc_does_not_import_control():
    code = "import sys, quadafc; quadafc.linearize; print('control' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False"], out.stderr
    assert quadafc.linearize is linearize


def _step_scenario(derivative="error", **ref):
    reference = StepReference(**{"x": 0.0, "y": 0.0, "z": 0.0, "psi": 0.0, **ref})
    return Scenario(reference=reference, duration=6.0, pid=CascadePIDConfig(derivative=derivative))


@pytest.mark.parametrize(
    ("ref", "out", "derivative", "tol"),
    [
        ({"z": 0.01}, "z", "error", 0.01),
        ({"z": 0.01}, "z", "measurement", 0.01),
        ({"x": 0.001}, "x", "error", 0.01),
        # the unstable cascade: the sim grows as the linear model says while still small
        ({"x": 0.001}, "x", "measurement", 0.03),
    ],
)
def test_linear_step_response_matches_the_nonlinear_simulation(ref, out, derivative, tol):
    """Small steps (1 cm in z, 1 mm in x: the theta loop's derivative kick stays below
    rotor clipping): the continuous linear model against the engine (RK4 at 1 ms, discrete
    PID): within ``tol`` of the step size over 6 s (measured: 0.2 %, 0.05 %, 0.12 %; 1.9 % for
    the unstable one, which has grown to 12 times the step by then)."""
    scn = _step_scenario(derivative, **ref)
    res = simulate(scn)
    t, y_nl = res.t, res.state[0, :, STATE_NAMES.index(out)]
    cl = closed_loop(scn)
    resp = control.forced_response(cl, T=t, U=np.outer([ref.get(k, 0.0) for k in "xyz"] + [0],
                                                       np.ones_like(t)))  # fmt: skip
    y_lin = resp.outputs[STATE_NAMES.index(out)]
    step = max(ref.values())
    err = np.max(np.abs(y_lin - y_nl)) / step
    assert err < tol, err
    assert np.max(np.abs(y_nl)) > 0.5 * step  # it moved


def test_linear_attitude_initial_condition_response_matches():
    """0.01 rad of roll from hover, reference at the origin (the y loop acts too)."""
    x0 = [0.0] * 12
    x0[3] = 0.01
    scn = _step_scenario().replace(initial_state=tuple(x0), duration=3.0)
    res = simulate(scn)
    cl = closed_loop(scn)
    xc0 = np.zeros(cl.nstates)
    xc0[3] = 0.01
    resp = control.initial_response(cl, T=res.t, X0=xc0)
    for name in ("phi", "y"):
        i = STATE_NAMES.index(name)
        scale = np.max(np.abs(res.state[0, :, i]))
        assert np.max(np.abs(resp.outputs[i] - res.state[0, :, i])) < 0.02 * scale, name


def test_closed_loop_poles_agree_with_the_nonlinear_simulation():
    """Table 4: stable with D on the error, unstable with D on the measurement; the
    simulation settles, resp. grows at the rate of the rightmost poles."""
    p_err = control.poles(closed_loop(Scenario(), derivative="error"))
    p_meas = control.poles(closed_loop(Scenario(), derivative="measurement"))
    assert p_err.real.max() < -0.3
    rate = p_meas.real.max()
    assert 0.4 < rate < 0.6
    ok = simulate(_step_scenario("error", x=0.01).replace(duration=15.0))
    assert abs(ok.state[0, -1, 0] - 0.01) < 1e-4
    bad = simulate(_step_scenario("measurement", x=0.001).replace(duration=15.0))
    e = np.abs(bad.state[0, : bad.n_valid[0], 0] - 0.001)
    t = bad.t[: e.size]
    # envelope growth between the peaks of two windows 4 s apart, while still small
    peak = [e[(t > a) & (t < a + 3.3)].max() for a in (2.0, 6.0)]
    assert math.log(peak[1] / peak[0]) / 4.0 == pytest.approx(rate, rel=0.05)  # 0.486 vs 0.483
    assert e.max() > 0.05 or bad.outcomes[0] == "diverged"


def test_margins_textbook_loop():
    """L = K / (s (s + 1) (s + 2)): phase crossover at sqrt 2 with |L| = K / 6; the gain
    crossover solves w^2 (w^2 + 1) (w^2 + 4) = K^2."""
    for k in (1.0, 2.0):
        lt = control.tf([k], [1, 3, 2, 0])
        m = margins(lt)
        assert m["wpc"] == pytest.approx(math.sqrt(2), rel=1e-6)
        assert m["gm"] == pytest.approx(6 / k, rel=1e-6)
        assert m["gm_db"] == pytest.approx(20 * math.log10(6 / k), rel=1e-6)
        w2 = [r.real for r in np.roots([1, 5, 4, -(k**2)]) if abs(r.imag) < 1e-12 and r.real > 0]
        wgc = math.sqrt(w2[0])
        pm = 180 - 90 - math.degrees(math.atan(wgc) + math.atan(wgc / 2))
        assert m["wgc"] == pytest.approx(wgc, rel=1e-6)
        assert m["pm_deg"] == pytest.approx(pm, rel=1e-6)
        gm, pm_c, _, wpc, wgc_c, _ = control.stability_margins(lt)
        assert (m["gm"], m["pm_deg"], m["wpc"], m["wgc"]) == pytest.approx((gm, pm_c, wpc, wgc_c))


def test_inner_loop_transfer_is_the_textbook_pid_times_plant():
    g = CascadePIDConfig().gains["phi"]
    n = 100.0
    s = control.tf("s")
    expect = (g.kp + g.kd * n * s / (s + n)) * (P.arm_length / P.ixx) / (s * (s + P.k4))
    w = np.logspace(-2, 3, 50)
    for d in ("error", "measurement"):  # the same loop at the plant input
        got = loop_transfer(Scenario(), "phi", derivative=d)
        np.testing.assert_allclose(got(1j * w), expect(1j * w), rtol=1e-8)


def test_loop_analysis_and_cli(tmp_path):
    res = loop_analysis(Scenario(), figures=False)
    row = {(r["loop"], r["derivative"]): r for r in res.rows}
    assert res.stable("error") and not res.stable("measurement")
    assert row["x", "error"]["pm_deg"] > 10 and row["x", "measurement"]["pm_deg"] < 0
    assert row["x", "measurement"]["encirclements"] == 2  # the two unstable poles
    # the reason: D on the measurement makes the attitude loop 18 times slower
    assert row["theta", "measurement"]["bandwidth"] < row["x", "error"]["wgc"]
    assert row["theta", "error"]["bandwidth"] > 5 * row["x", "error"]["wgc"]
    from quadafc.cli import main

    assert main(["analyze-loops", "--out", str(tmp_path / "loops"), "-q"]) == 0
    names = sorted(p.name for p in (tmp_path / "loops").iterdir())
    assert names == sorted(
        ["loops.csv", "loops.md", "poles.csv", "poles.png", "manifest.json"]
        + [f"loop_{lp}.png" for lp in ("x", "y", "z", "phi", "theta", "psi")]
    )
    from quadafc.results_folder import read_manifest, verify

    assert verify(tmp_path / "loops") == []  # replaced as a whole, with its manifest
    assert read_manifest(tmp_path / "loops")["command"] == "analyze-loops"
    assert "| x | measurement |" in (tmp_path / "loops" / "loops.md").read_text()


def test_closed_loop_refuses_other_schemes():
    with pytest.raises(quadafc.ConfigError, match="scheme"):
        closed_loop(Scenario(scheme="pid-afc"))


def test_docs_table_is_what_loop_analysis_prints():
    """docs/linear.md's margins table is the command's output, not a stale copy."""
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[1] / "docs" / "linear.md").read_text()
    lines = loop_analysis(Scenario(), figures=False).markdown().splitlines()
    table = [ln for ln in lines if ln.startswith(("| loop |", "| x |", "| y |", "| z |",
                                                  "| phi |", "| theta |", "| psi |"))]  # fmt: skip
    assert len(table) == 13
    for ln in table:
        assert ln in doc, ln


def test_an_unstable_loop_has_no_stability_margin():
    """The x loop with D on the measurement is unstable (two right-half-plane poles,
    Nyquist N = 2); control.stability_margins still returns a healthy-looking min |1 + L|
    for it, which loops.csv must not report as a margin. A z gain of 60 makes the z loop
    unstable too. The stable loops keep theirs."""
    res = loop_analysis(None, figures=False)
    row = {(r["loop"], r["derivative"]): r for r in res.rows}
    x = row["x", "measurement"]
    assert not x["stable"] and x["encirclements"] == 2 and math.isnan(x["sm"])
    raw = control.stability_margins(loop_transfer(None, "x", derivative="measurement"))
    assert raw[2] > 0.5  # what loops.csv used to say
    assert x["pm_deg"] < 0 and x["wgc"] > 0  # the phase deficit and the crossover stay
    assert all(r["sm"] > 0 for r in res.rows if r["stable"])
    scn = Scenario(pid=CascadePIDConfig().with_gains(z={"kp": 60.0, "kd": 0.01}))
    z = [r for r in loop_analysis(scn, figures=False).rows if r["loop"] == "z"]
    assert z and all(not r["stable"] and math.isnan(r["sm"]) for r in z)
