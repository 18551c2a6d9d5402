"""What a user puts in a paper: the figures' panels, units and formats; the CLI's tables and
its --quiet / --verbose levels."""

from __future__ import annotations

import re

import numpy as np
import pandas as pd
import pytest

from quadafc.cli import main, metrics_table
from quadafc.plots import RESPONSE_PANELS, _pyplot, response_figure, save_figure
from quadafc.scenario import Scenario, paper_disturbance
from quadafc.signals.references import StepReference
from quadafc.sim.engine import simulate
from quadafc.sweeps.report import describe_metric, sweep_figures

MAGIC = {"png": b"\x89PNG\r\n\x1a\n", "pdf": b"%PDF-", "svg": b"<?xml"}


def _is(path, fmt: str) -> bool:
    head = path.read_bytes()[:400]
    return head.startswith(MAGIC[fmt]) and (fmt != "svg" or b"<svg" in head)


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    _pyplot().close("all")


def _labels(fig) -> list[str]:
    return [ax.get_ylabel() for ax in fig.axes]


def test_response_figure_has_every_panel_with_units():
    scn = Scenario(duration=0.3, disturbances=paper_disturbance("sine", ("z",), "Hz"))
    fig = response_figure(simulate(scn))
    labels = _labels(fig)
    assert set(RESPONSE_PANELS) <= set(labels)
    assert all(re.search(r"\[.+\]$", label) for label in labels if label), labels
    assert "psi [deg]" not in labels  # psi is drawn with phi and theta, not alone
    att = fig.axes[labels.index("attitude [deg]")]
    assert {ln.get_label() for ln in att.get_lines()} >= {"phi", "theta", "psi"}
    rotor = fig.axes[labels.index("rotor speed [rad/s]")]
    assert len(rotor.get_lines()) == 4
    zoom = fig.axes[labels.index("error r - y [mm]")]
    assert zoom.get_xlim()[0] >= 0.14 and "steady state" in zoom.get_legend().get_title().get_text()


def test_response_figure_without_disturbance_drops_the_panel_and_says_so():
    fig = response_figure(simulate(Scenario(duration=0.2)))
    assert not any("disturbance" in label for label in _labels(fig))
    assert "no disturbance" in fig.get_suptitle()


def test_u4_gets_its_own_scale_when_not_zero():
    fig = response_figure(simulate(Scenario(duration=0.2, reference=StepReference(psi=0.5))))
    labels = _labels(fig)
    assert "U4 [N m]" in labels
    att = fig.axes[labels.index("attitude [deg]")]
    assert "psi reference" in {ln.get_label() for ln in att.get_lines()}


def test_the_derivative_kick_does_not_flatten_the_input_panels():
    scn = Scenario(duration=2.5)
    result = simulate(scn)
    fig = response_figure(result)
    u1 = fig.axes[_labels(fig).index("U1 [N]")]
    peak = float(np.abs(result.u[0, :, 0]).max())
    assert u1.get_ylim()[1] < peak / 3  # the scale is the flight's, not the kick's
    (note,) = [t.get_text() for t in u1.texts]
    assert "off scale" in note and f"{peak:.3g} N" in note


def test_save_figure_writes_each_format_the_same_twice(tmp_path):
    plt = _pyplot()

    def fig():
        f, ax = plt.subplots()
        ax.plot([0, 1], [0, 1])
        return f

    first = save_figure(fig(), tmp_path / "a" / "box_z.rms_error", ["png", "svg", "pdf"])
    again = save_figure(fig(), tmp_path / "b" / "box_z.rms_error.png", ["png", "svg", "pdf"])
    assert [p.name for p in first] == [f"box_z.rms_error.{f}" for f in ("png", "svg", "pdf")]
    for p, q in zip(first, again, strict=True):
        assert _is(p, p.suffix[1:]) and p.name == q.name
        assert p.read_bytes() == q.read_bytes(), p.name  # no date, no random ids
    with pytest.raises(ValueError, match="jpg"):
        save_figure(fig(), tmp_path / "c", ["jpg"])


def test_run_writes_the_figure_in_every_requested_format(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["run", "--duration", "0.05", "--out", str(out), "--svg", "--pdf"]) == 0
    for fmt in ("png", "svg", "pdf"):
        assert _is(out / f"response.{fmt}", fmt), fmt
    assert main(["run", "--duration", "0.05", "--out", str(tmp_path / "p")]) == 0
    assert sorted(p.name for p in (tmp_path / "p").glob("response.*")) == ["response.png"]


# -- sweeps -------------------------------------------------------------------------------


def _sweep_frame() -> pd.DataFrame:
    rng = np.random.default_rng(0)
    rows = []
    for scheme, sse, spread in (("pid", 2e-2, 0.1), ("pid-afc", 5e-5, 1e-4)):
        for i in range(30):
            rows.append({
                "sample": i, "scheme": scheme, "outcome": "completed",
                "param.vehicle.mass": 0.5 + 0.01 * i,
                "z.steady_state_error": sse * rng.uniform(0.5, 2.0),
                "z.rms_error": 0.08 + spread * rng.uniform(),
                "z.settling_time": np.nan if scheme == "pid" and i % 3 == 0 else 2 + i / 10,
            })  # fmt: skip
    return pd.DataFrame(rows)


def test_sweep_figures_have_units_titles_and_log_scale_where_boxes_collapse():
    figs = sweep_figures(_sweep_frame(), ("z.steady_state_error", "z.rms_error", "z.settling_time"))
    assert set(figs) >= {"box_z.steady_state_error", "ecdf_z.rms_error", "scatter_vehicle.mass"}
    box = figs["box_z.steady_state_error"].axes[0]
    assert box.get_yscale() == "log"  # 1e-5 .. 4e-2: more than two decades
    assert box.get_ylabel() == "z steady-state error (mean |r - y|, end of run) [m]"
    assert "by scheme" in box.get_title() and "log scale" in box.get_title()
    assert figs["ecdf_z.steady_state_error"].axes[0].get_xscale() == "log"
    narrow = figs["box_z.rms_error"].axes[0]
    assert narrow.get_yscale() == "linear" and narrow.get_ylabel() == "z RMS tracking error [m]"
    ticks = [t.get_text() for t in figs["box_z.settling_time"].axes[0].get_xticklabels()]
    assert ticks[0].startswith("PID\nn = 20\nmedian") and "n = 30" in ticks[1]
    scatter = figs["scatter_vehicle.mass"].axes[0]
    assert scatter.get_xlabel() == "drawn vehicle.mass [kg]"
    assert describe_metric("psi.rms_jerk") == "psi RMS jerk [rad/s^3]"


def test_cli_sweep_report_formats_and_sweep_quiet(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text(
        'name = "tiny"\nsamples = 2\nchunk_size = 1\nschemes = ["pid"]\n[base]\nduration = 0.2\n'
        '[parameters]\n"vehicle.mass" = { dist = "uniform", low = 0.6, high = 0.7 }\n'
    )
    capsys.readouterr()
    assert main(["sweep", str(spec), "--out", str(tmp_path / "loud")]) == 0
    assert "2/2 samples" in capsys.readouterr().err  # progress lines (no terminal: no bar)
    out = tmp_path / "o"
    assert main(["sweep", str(spec), "--out", str(out), "--quiet"]) == 0
    quiet = capsys.readouterr()
    assert quiet.err == "" and "tiny: 2 runs" in quiet.out
    assert main(["sweep-report", str(out), "--svg", "--pdf", "-q"]) == 0
    assert capsys.readouterr().err == ""
    for fmt in ("png", "svg", "pdf"):
        assert _is(out / "figures" / f"box_z.rms_error.{fmt}", fmt)
        assert _is(out / "figures" / f"scatter_vehicle.mass.{fmt}", fmt)
    summary = pd.read_csv(out / "summary.csv")
    assert dict(zip(summary.metric, summary.unit, strict=True))["z.rms_jerk"] == "m/s^3"
    assert "| unit |" in (out / "summary.md").read_text()


# -- the CLI's tables and levels ----------------------------------------------------------


def test_metrics_table_header_has_units():
    row = dict.fromkeys(("settling_time", "peak_time", "overshoot", "rms_jerk"), 1.0)
    lines = metrics_table({"axes": {"z": row, "psi": row}}).splitlines()
    want = {"settling_time": "[s]", "overshoot": "[%]", "steady_state_error": "[m]",
            "iae": "[m s]", "ise": "[m^2 s]", "rms_jerk": "[m/s^3]"}  # fmt: skip
    for m in re.finditer(r"\S+", lines[0]):  # each unit right-aligned under its name
        if m.group() in want:
            unit = want.pop(m.group())
            assert lines[1][m.end() - len(unit) : m.end()] == unit, m.group()
    assert not want
    assert lines[2].split()[0] == "z" and "psi: rad in place of m" in lines[-1]


ARGS = ["run", "--duration", "0.05", "--no-plot", "--out"]


def test_quiet_keeps_only_the_results(tmp_path, capsys):
    assert main([*ARGS, str(tmp_path / "a")]) == 0
    loud = capsys.readouterr()
    assert "quadafc: wrote" in loud.err
    assert main([*ARGS, str(tmp_path / "b"), "--quiet"]) == 0
    quiet = capsys.readouterr()
    assert quiet.err == ""
    assert "[m/s^3]" in quiet.out and "settling_time" in quiet.out  # the table stays


def test_verbose_shows_settings_timings_and_sizes(tmp_path, capsys):
    assert main([*ARGS, str(tmp_path / "v"), "-v", "--disturbance", "pulse"]) == 0
    err = capsys.readouterr().err
    assert "dt 0.001 s" in err and "50 steps" in err and "disturbance pulse" in err
    assert re.search(r"simulated 50 steps in [\d.]+ s", err)
    assert re.search(r"timeseries\.csv: [\d.]+ kB", err)


def test_quiet_and_verbose_together_are_refused(capsys):
    with pytest.raises(SystemExit) as e:
        main(["run", "-q", "-v"])
    assert e.value.code == 2 and "--verbose" in capsys.readouterr().err


def test_the_compile_notice_is_a_log_line(tmp_path, capsys, monkeypatch):
    import quadafc.sim.loop as loop

    monkeypatch.setattr(loop, "is_compiled", lambda *a: False)  # as on a first run
    monkeypatch.setattr(loop, "_ANNOUNCED", set())
    assert main([*ARGS, str(tmp_path / "a")]) == 0
    assert "quadafc: compiling kernels for" in capsys.readouterr().err
    monkeypatch.setattr(loop, "_ANNOUNCED", set())
    assert main([*ARGS, str(tmp_path / "b"), "--quiet"]) == 0
    assert capsys.readouterr().err == ""


def test_the_logger_is_left_as_found(tmp_path):
    import logging

    log = logging.getLogger("quadafc")
    before = (log.level, log.propagate, list(log.handlers))
    assert main([*ARGS, str(tmp_path / "a"), "-v"]) == 0
    assert (log.level, log.propagate, list(log.handlers)) == before


# -- docs/fuzzy.md ------------------------------------------------------------------------


def test_the_fuzzy_docs_toml_loads(tmp_path):
    """Both TOML blocks of docs/fuzzy.md load as printed, the .fis copied beside them."""
    import shutil
    from pathlib import Path

    from quadafc import FuzzyInertiaConfig

    root = Path(__file__).resolve().parents[1]
    blocks = re.findall(r"```toml\n(.*?)```", (root / "docs" / "fuzzy.md").read_text(), re.S)
    assert len(blocks) == 2
    shutil.copy(root / "examples" / "flafc.fis", tmp_path / "flafc.fis")
    (tmp_path / "a.toml").write_text(blocks[0])
    fz = Scenario.from_toml(tmp_path / "a.toml").fuzzy_inertia
    assert fz.system == FuzzyInertiaConfig().system
    assert fz.output_scale["z"] == 0.5 and fz.output_scale["phi"] == 0.35
    (tmp_path / "b.toml").write_text('scheme = "pid-flafc"\n' + blocks[1])
    assert Scenario.from_toml(tmp_path / "b.toml").fuzzy_inertia == FuzzyInertiaConfig()
