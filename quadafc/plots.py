"""Figures. Every function returns a matplotlib Figure and never calls ``show``."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO

import numpy as np

from quadafc.vocabulary import DOF

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from quadafc.sim.result import SimulationResult

__all__ = [
    "FIGURE_FORMATS",
    "RESPONSE_PANELS",
    "ResponseRun",
    "render_figure",
    "response_figure",
    "save_figure",
    "serve_response_figure",
]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def response_figure(result: SimulationResult, b: int = 0, title: str | None = None) -> Figure:
    """Run ``b`` in nine panels.

    Left, the translation: x, y, z [m] against their references, then the zoom on the
    steady state, the error r - y [mm] of x, y, z over the second half of the run with the
    window steady_state_error is taken over shaded. Right, the rotation and the actuation:
    phi, theta, psi [deg] in one panel (psi is often a flat zero, so it gets no panel of its
    own), U1 [N], U2 and U3 [N] with U4 [N m] on a second scale (eqs. 9, 17), the four rotor
    speeds [rad/s]. Below, across both columns, the applied disturbance (no panel when there
    is none: the title says so). A derivative kick
    at the set-point step would flatten the input and rotor panels: their scale leaves out
    the first 0.5 s and the panel states the peak it leaves out. Panels are found by their
    y labels, :data:`RESPONSE_PANELS`.
    """
    plt = _pyplot()
    s = result.series(b)
    scn = result.scenarios[b]
    t = s["t"]
    disturbed = bool(np.any(s["disturbance"] != 0))
    fig = plt.figure(figsize=(12, 12 if disturbed else 10), layout="constrained")
    ratios = [1, 1, 1, 1.15] + ([0.9] if disturbed else [])
    gs = fig.add_gridspec(len(ratios), 2, height_ratios=ratios)
    first = fig.add_subplot(gs[0, 0])
    left = [first] + [fig.add_subplot(gs[i, 0], sharex=first) for i in (1, 2)]
    right = [fig.add_subplot(gs[i, 1], sharex=first) for i in range(4)]
    zoom = fig.add_subplot(gs[3, 0])
    for ax, (i, name) in zip(left, enumerate("xyz"), strict=True):
        ax.plot(t, s["reference"][:, i], "--", color="0.4", lw=1.2, label="reference")
        ax.plot(t, s["state"][:, i], color="C0", lw=1.4, label="response")
        ax.set_ylabel(f"{name} [m]")
    left[0].legend(loc="lower right", fontsize=8)
    _error_zoom(zoom, t, s, scn.metrics.steady_state_window)

    deg = 180 / math.pi
    att = right[0]
    for i, (name, ls) in enumerate(zip(("phi", "theta", "psi"), ("-", "--", "-."), strict=True)):
        att.plot(t, s["state"][:, 3 + i] * deg, ls=ls, lw=1.2, color=f"C{i}", label=name)
    if np.any(s["reference"][:, 3] != 0):
        att.plot(t, s["reference"][:, 3] * deg, ":", color="0.3", lw=1.2, label="psi reference")
    att.legend(loc="upper right", fontsize=8, ncol=4)
    att.set_ylabel("attitude [deg]")
    u, w = s["u"], s["rotor_speed"]
    right[1].plot(t, u[:, 0], color="C0", lw=1.2)
    right[1].set_ylabel("U1 [N]")
    _skip_kick(right[1], t, u[:, :1], "N")
    right[2].plot(t, u[:, 1], color="C1", lw=1.2, label="U2")
    right[2].plot(t, u[:, 2], color="C2", lw=1.2, ls="--", label="U3")
    right[2].set_ylabel("U2, U3 [N]")
    _skip_kick(right[2], t, u[:, 1:3], "N")
    if np.any(u[:, 3] != 0):
        twin = right[2].twinx()
        twin.plot(t, u[:, 3], color="C3", lw=1.0, ls=":", label="U4")
        twin.set_ylabel("U4 [N m]")
        _skip_kick(twin, t, u[:, 3:], "N m", corner="lower right")
        twin.legend(loc="upper left", fontsize=8)
        right[2].legend(loc="upper center", fontsize=8, ncol=2)
    else:
        right[2].legend(loc="upper center", fontsize=8, ncol=3, title="U4 = 0 N m throughout",
                        title_fontsize=8)  # fmt: skip
    for i, ls in enumerate(("-", "--", "-.", ":")):
        right[3].plot(t, w[:, i], lw=1.1, ls=ls, label=f"omega{i + 1}")
    right[3].set_ylabel("rotor speed [rad/s]")
    right[3].legend(loc="upper center", fontsize=8, ncol=4)
    _skip_kick(right[3], t, w, "rad/s")
    bottom = [zoom, right[3]]
    if disturbed:
        bottom[1] = fig.add_subplot(gs[4, :], sharex=first)
        _disturbance_panel(bottom[1], t, s["disturbance"])
    for ax in fig.axes:
        ax.grid(alpha=0.3)
    for ax in [*left, *right[:3]]:  # the zoom has its own time axis: the rotor panel keeps it
        ax.tick_params(labelbottom=False)
    for ax in bottom:
        ax.set_xlabel("time [s]")
    div = result.divergences[b]
    how = result.outcomes[b].value + ("" if div is None else f" at t = {div.time:.4g} s")
    what = f"{scn.name} ({how}{'' if disturbed else ', no disturbance'})"
    # the paper's scheme names in capitals (PID-AFC); a user's import path as written
    label = scn.scheme if ":" in scn.scheme else scn.scheme.upper()
    fig.suptitle(title or f"{label} response: {what}")
    return fig


class ResponseRun:
    """What :func:`response_figure` draws of run ``b`` of a result, on its own: picklable,
    so a worker process can draw the figure (``quadafc run``); it stands in for a
    one-run result (``response_figure(ResponseRun(result, b), 0)``)."""

    def __init__(self, result: SimulationResult, b: int = 0) -> None:
        self._series = {k: np.ascontiguousarray(v) for k, v in result.series(b).items()}
        self.scenarios = [result.scenarios[b]]
        self.divergences = [result.divergences[b]]
        self.outcomes = [result.outcomes[b]]

    def series(self, b: int = 0) -> dict[str, np.ndarray]:
        return self._series


def serve_response_figure() -> None:
    """The body of ``quadafc run``'s figure worker process: import matplotlib at once (what
    the worker overlaps with the simulation), then read one pickled ``(ResponseRun, stem,
    formats)`` from stdin, draw and save it (:func:`save_figure`) and print the files
    written, one a line. ``None`` in place of the tuple: exit, nothing drawn."""
    import os
    import pickle
    import sys

    _pyplot()
    parent = os.getppid()
    job = pickle.load(sys.stdin.buffer)  # from the parent process only: trusted
    if job is None:
        return
    run, stem, formats = job
    fig = response_figure(run, 0)
    if os.getppid() != parent:  # the command died meanwhile: write nothing into its folder
        return
    for path in save_figure(fig, stem, formats):
        sys.stdout.write(f"{path}\n")
    sys.stdout.flush()


#: The y labels of :func:`response_figure`'s panels (U4 [N m] too, on a second scale, when
#: U4 is not zero throughout).
RESPONSE_PANELS = (
    "x [m]", "y [m]", "z [m]", "error r - y [mm]", "attitude [deg]", "U1 [N]", "U2, U3 [N]",
    "rotor speed [rad/s]", "disturbance [m/s², rad/s²]",
)  # fmt: skip

#: Seconds left out of the input and rotor panels' scale (the derivative kick of a step).
KICK = 0.5


def _skip_kick(ax, t: np.ndarray, ys: np.ndarray, unit: str, corner: str = "lower left") -> None:
    """Scale ``ax`` to ``ys`` after the first :data:`KICK` s when the kick would squash the
    rest (its range more than 3 times the later one), and state the peak left out."""
    late = t >= KICK
    if t.size < 2 or t[-1] < 4 * KICK or not late.any():
        return
    lo, hi = float(ys[late].min()), float(ys[late].max())
    full_lo, full_hi = float(ys.min()), float(ys.max())
    span = max(hi - lo, 1e-9 * max(abs(hi), 1.0))
    if full_hi - full_lo <= 3 * span:
        return
    pad = 0.15 * span
    ax.set_ylim(lo - pad, hi + pad)
    k = np.unravel_index(np.argmax(np.abs(ys)), ys.shape)[0]
    peak = ys[k][np.argmax(np.abs(ys[k]))]
    x = 0.01 if "left" in corner else 0.99
    y = 0.04 if "lower" in corner else 0.96
    ax.text(x, y, f"first {KICK:g} s off scale: peak {peak:.3g} {unit} at t = {t[k]:.3g} s",
            transform=ax.transAxes, fontsize=7.5, ha="left" if x < 0.5 else "right",
            va="bottom" if y < 0.5 else "top", color="0.25",
            bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.8})  # fmt: skip


def _error_zoom(ax, t: np.ndarray, s: dict, window: float) -> None:
    """x, y, z tracking error over the second half of the run, in mm, the last ``window``
    fraction of the samples (where steady_state_error is taken) shaded."""
    if t.size == 0:  # a run that diverged at its first sample: nothing to zoom on
        return
    half = t >= t[-1] / 2
    e = (s["reference"][:, :3] - s["state"][:, :3]) * 1000
    for i, (name, ls) in enumerate(zip("xyz", ("-", "--", "-."), strict=True)):
        ax.plot(t[half], e[half, i], ls=ls, lw=1.1, color=f"C{i}", label=name)
    n_tail = max(1, round(window * t.size))
    ax.axvspan(t[-n_tail], t[-1], color="0.88", zorder=0,
               label=f"steady-state-error window (last {window:.0%})")  # fmt: skip
    ax.axhline(0, color="0.4", lw=0.8)
    ax.set_ylabel("error r - y [mm]")
    ax.legend(loc="lower center", bbox_to_anchor=(0.5, 1.0), fontsize=8, ncol=4,
              title=f"zoom on the steady state: tracking error from t = {t[-1] / 2:g} s",
              title_fontsize=9, frameon=False)  # fmt: skip


def _disturbance_panel(ax, t: np.ndarray, dist: np.ndarray) -> None:
    names = ("d1 (x)", "d2 (y)", "d3 (z)", "M_dp (phi)", "M_dq (theta)", "M_dr (psi)")
    styles = ("-", "--", ":", "-.", (0, (5, 1)), (0, (1, 3)))
    shown = 0
    for i in range(6):
        if np.any(dist[:, i] != 0):  # identical channels overlap: tell them apart by dash
            ax.plot(t, dist[:, i], lw=1.2, ls=styles[shown], label=names[i])
            shown += 1
    ax.legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), fontsize=8, ncol=6)
    ax.set_ylabel("disturbance [m/s², rad/s²]")


def save_figure(fig: Figure, path, formats: Sequence[str] | None = None) -> list[Path]:
    """Save ``fig`` atomically and close it; return the files written.

    With ``formats`` (e.g. ``("png", "svg", "pdf")``) one file per format is written:
    ``path`` with that format's suffix appended (or replacing a figure suffix it has, so
    ``response`` and ``response.png`` both give ``response.svg``); without, the format is
    ``path``'s suffix. SVG and PDF carry no
    creation date, so the same run gives the same bytes.
    """
    from quadafc.io import atomic_write

    plt = _pyplot()
    path = Path(path)
    fmts = list(formats) if formats else [path.suffix.lstrip(".") or "png"]
    bad = [f for f in fmts if f not in FIGURE_FORMATS]
    if bad:
        plt.close(fig)
        raise ValueError(f"figure formats {bad}; allowed: {', '.join(FIGURE_FORMATS)}")
    # "box_z.rms_error" is a stem, not a name with a suffix: only a figure format is replaced
    stem = path.with_suffix("") if path.suffix.lstrip(".") in FIGURE_FORMATS else path
    written = []
    try:
        for fmt in fmts:
            target = stem.parent / f"{stem.name}.{fmt}" if formats else path
            meta = {"svg": {"Date": None}, "pdf": {"CreationDate": None}}.get(fmt)
            atomic_write(target, lambda p, fmt=fmt, meta=meta: _savefig(fig, p, fmt, meta))
            written.append(target)
    finally:
        plt.close(fig)
    return written


def render_figure(fig: Figure, formats: Sequence[str] = ("png",)) -> dict[str, bytes]:
    """The files :func:`save_figure` would write for ``fig``, as bytes per format (the same
    bytes), and close it: for drawing in one process and writing in another."""
    import io

    plt = _pyplot()
    try:
        bad = [f for f in formats if f not in FIGURE_FORMATS]
        if bad:
            raise ValueError(f"figure formats {bad}; allowed: {', '.join(FIGURE_FORMATS)}")
        out = {}
        for fmt in formats:
            buf = io.BytesIO()
            if fmt == "png" and not out:
                _png_one_draw(fig, buf)
            else:
                meta = {"svg": {"Date": None}, "pdf": {"CreationDate": None}}.get(fmt)
                _savefig(fig, buf, fmt, meta)
            out[fmt] = buf.getvalue()
        return out
    finally:
        plt.close(fig)


def _png_one_draw(fig: Figure, out: BinaryIO) -> None:
    """``fig.savefig(out, dpi=110, format="png")`` in one draw instead of two: savefig
    draws a figure with a layout engine once without rendering to lay it out, then again;
    drawing it once with the layout engine on gives the same pixels and the same file
    (tests/test_study_figures.py) for about 15 % less time. A new figure only: it is left
    at 110 dpi."""
    import matplotlib.image as mimage
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig.set_dpi(110)
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    mimage.imsave(out, canvas.buffer_rgba(), format="png", origin="upper", dpi=110)


def _savefig(fig: Figure, path: Path | BinaryIO, fmt: str, meta: dict | None) -> None:
    import matplotlib

    # SVG element ids are hashed with a random salt unless one is set: fix it, so the same
    # figure gives the same file.
    with matplotlib.rc_context({"svg.hashsalt": "quadafc"}):
        fig.savefig(path, dpi=110, format=fmt, metadata=meta)


#: The formats :func:`save_figure` writes.
FIGURE_FORMATS = ("png", "svg", "pdf")


#: One colour per scheme, kept across every figure.
SCHEME_COLORS = {
    "pid": "#4d4d4d",
    "pid-afc": "#1f77b4",
    "pid-ilafc": "#d62728",
    "pid-flafc": "#2ca02c",
    "st-fpid": "#9467bd",
    "st-fpid-afc": "#ff7f0e",
}
_STATE = DOF


def disturbances_figure(t: np.ndarray, sine: np.ndarray, pulse: np.ndarray, unit: str) -> Figure:
    """Paper Fig. 11: the sinusoidal and the pulsating disturbance."""
    plt = _pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True, constrained_layout=True)
    axes[0].plot(t, sine, color="C0")
    axes[0].set_title(f"(a) sinusoidal: amplitude 1, 1 {unit}")
    axes[1].plot(t, pulse, color="C3")
    axes[1].set_title("(b) pulsating: amplitude 1, period 2 s, width 30 %, delay 1 s")
    for ax in axes:
        ax.set_ylabel("disturbance\n[m/s² or rad/s²]")
        ax.grid(alpha=0.3)
    axes[1].set_xlabel("time [s]")
    return fig


def responses_figure(result: SimulationResult, runs: dict[str, int], title: str) -> Figure:
    """Paper Figs. 12-13: x, y, z and psi of every scheme against the reference."""
    plt = _pyplot()
    fig, axes = plt.subplots(4, 1, figsize=(9, 10), sharex=True, constrained_layout=True)
    first = next(iter(runs.values()))
    step = max(1, result.t.size // 4000)  # a 20 s run at 1 kHz: every 5th sample is plenty
    for ax, (si, ri, label) in zip(
        axes, [(0, 0, "x [m]"), (1, 1, "y [m]"), (2, 2, "z [m]"), (5, 3, "psi [deg]")], strict=True
    ):
        scale = 180 / math.pi if si == 5 else 1.0
        s = result.series(first)
        ax.plot(s["t"][::step], s["reference"][::step, ri] * scale, "--", color="black", lw=1,
                label="reference")  # fmt: skip
        for scheme, b in runs.items():
            s = result.series(b)
            ax.plot(s["t"][::step], s["state"][::step, si] * scale, lw=1.2,
                    color=SCHEME_COLORS[scheme], label=scheme.upper())  # fmt: skip
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(ncol=4, fontsize=8, loc="lower right")
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title)
    return fig


def characteristics_figure(ch, disturbance: str, title: str) -> Figure:
    """Paper Figs. 14-15: settling time, peak time and steady-state error per scheme and axis."""
    plt = _pyplot()
    metrics = [
        ("settling_time", "TS [s]"),
        ("peak_time", "TP [s]"),
        ("steady_state_error", "SSE [m]"),
    ]
    axes_names = ["x", "y", "z"]
    sub = ch[(ch.disturbance == disturbance) & ch.axis.isin(axes_names)]
    schemes = list(dict.fromkeys(sub.scheme))
    fig, axes = plt.subplots(1, 3, figsize=(12, 4), constrained_layout=True)
    width = 0.8 / len(schemes)
    for ax, (col, label) in zip(axes, metrics, strict=True):
        for k, scheme in enumerate(schemes):
            vals = [sub[(sub.scheme == scheme) & (sub.axis == a)][col].iloc[0] for a in axes_names]
            vals = [np.nan if v is None else v for v in vals]
            xs = np.arange(3) + (k - (len(schemes) - 1) / 2) * width
            ax.bar(xs, vals, width, color=SCHEME_COLORS[scheme], label=scheme.upper())
        ax.set_xticks(range(3), axes_names)
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
        if col == "steady_state_error":
            ax.set_yscale("log")
    axes[0].legend(fontsize=7)
    fig.suptitle(title + " (a missing bar: never settles within the 2 % band)")
    return fig


def jerk_figure(result: SimulationResult, runs: dict[str, int], method: str, title: str) -> Figure:
    """Paper Figs. 16-17: body jerk x, y, z of PID without and with the disturbance and of
    PID-ILAFC with it. The first 0.5 s (derivative kick) is drawn in a separate scale."""
    from quadafc.analysis.jerk import jerk

    plt = _pyplot()
    fig, axes = plt.subplots(3, 2, figsize=(11, 8), sharex="col", constrained_layout=True,
                             gridspec_kw={"width_ratios": [1, 3]})  # fmt: skip
    colors = ["#4d4d4d", "#1f77b4", "#d62728"]
    for (label, b), color in zip(runs.items(), colors, strict=True):
        s = result.series(b)
        j = jerk(s["accel"][:, :3], result.sample_time, method)
        early = s["t"] <= 0.5
        for i, axis in enumerate("xyz"):
            axes[i, 0].plot(s["t"][early], j[early, i], color=color, lw=1)
            axes[i, 1].plot(s["t"][~early], j[~early, i], color=color, lw=0.8, label=label)
            axes[i, 0].set_ylabel(f"jerk {axis} [m/s³]")
    for ax in axes.ravel():
        ax.grid(alpha=0.3)
    axes[0, 1].legend(fontsize=8, loc="upper right")
    axes[2, 0].set_xlabel("time [s] (0-0.5 s)")
    axes[2, 1].set_xlabel("time [s]")
    fig.suptitle(title)
    return fig


def inertia_figure(
    result: SimulationResult, runs: dict[str, int], nominal: dict[str, float]
) -> Figure:
    """The ILAFC estimated inertia over time, relative to the nominal value, per channel."""
    plt = _pyplot()
    fig, axes = plt.subplots(len(runs), 1, figsize=(9, 3.2 * len(runs)), sharex=True,
                             constrained_layout=True, squeeze=False)  # fmt: skip
    for ax, (label, b) in zip(axes[:, 0], runs.items(), strict=True):
        s = result.series(b)
        for i, ch in enumerate(_STATE[2:], 2):
            ax.plot(s["t"], s["inertia"][:, i] / nominal[ch], lw=1.2, label=f"IN_{ch} / nominal")
        ax.set_ylabel("IN / nominal")
        ax.set_title(label)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, ncol=4)
    axes[-1, 0].set_xlabel("time [s]")
    return fig


#: The panels of :func:`realism_figure`: (column prefix, y label, scale, schemes drawn).
REALISM_PANELS = (
    ("z_rms", "z RMS error after the transient [m]", 1.0, "all"),
    ("z_ratio", "z RMS error / PID's (< 1: better than PID)", 1.0, "others"),
    ("att_rms", "attitude deviation, RMS of phi, theta [deg]", 180 / math.pi, "all"),
    ("z_jerk", "z RMS jerk after the transient [m/s³]", 1.0, "all"),
)


def realism_figure(
    table, factor: str, title: str, order: Sequence[str] | None = None, connect: bool = True
) -> Figure:
    """One factor of the realism study (:mod:`quadafc.study.realism`): z RMS error, its
    ratio to PID's, the attitude deviation and the z jerk against the factor's level, one
    line per scheme (the mean over seeds, the bar the range from the lowest to the highest
    seed). A level where a run diverged is marked with a cross and the share of seeds at
    the panel's top; with every seed diverged the line has no point there. ``order``: the
    levels from left to right (default: as in the table); ``connect``: join the levels with
    lines (not for settings that are side by side rather than a sweep)."""
    import collections
    import textwrap

    plt = _pyplot()
    sub = table[table.factor == factor]
    levels = list(order) if order is not None else list(dict.fromkeys(sub.level))
    xs = np.arange(len(levels))
    schemes = list(dict.fromkeys(sub.scheme))
    many = len(levels) > 7  # side-by-side settings: a wider figure, narrower label lines
    fig, axes = plt.subplots(2, 2, figsize=(17 if many else 13, 9.5 if many else 8.5),
                             sharex=True, constrained_layout=True)  # fmt: skip
    offsets = (np.arange(len(schemes)) - (len(schemes) - 1) / 2) * 0.06
    shares: dict[int, set[str]] = collections.defaultdict(set)
    for ax, (col, label, scale, which) in zip(axes.ravel(), REALISM_PANELS, strict=True):
        for k, scheme in enumerate(schemes):
            if which == "others" and scheme == "pid":
                continue
            s = sub[sub.scheme == scheme].set_index("level").reindex(levels)
            mean = s[f"{col}_mean"].to_numpy(dtype=float) * scale
            lo = s[f"{col}_min"].to_numpy(dtype=float) * scale
            hi = s[f"{col}_max"].to_numpy(dtype=float) * scale
            mean = np.where(mean > 0, mean, np.nan)  # a log scale shows no zero
            err = np.vstack([mean - lo, hi - mean])  # rounding may leave -1 ulp: clip
            ax.errorbar(xs + offsets[k], mean, yerr=np.clip(np.nan_to_num(err), 0, None),
                        color=SCHEME_COLORS.get(scheme), marker="o", ms=4, lw=1.4, capsize=2,
                        ls="-" if connect else "none", label=scheme.upper())  # fmt: skip
            div = s.diverged_runs.to_numpy() > 0
            for i in np.nonzero(div)[0]:
                ax.plot(xs[i] + offsets[k], 1.0, "x", color=SCHEME_COLORS.get(scheme), ms=9,
                        mew=2, transform=ax.get_xaxis_transform(), clip_on=False)  # fmt: skip
                shares[i].add(f"{int(s.diverged_runs.iloc[i])}/{int(s.seeds.iloc[i])}")
        for i, share in shares.items():  # one label per level: the crosses' colours say whose
            ax.annotate(
                ", ".join(sorted(share)),
                (xs[i], 1.0),
                xycoords=ax.get_xaxis_transform(),
                xytext=(0, 6),
                textcoords="offset points",
                ha="center",
                fontsize=7,
            )
        shares.clear()
        if col == "z_ratio":
            ax.axhline(1.0, color="0.3", lw=1, ls="--")
            ax.text(0.01, 1.0, "no advantage", transform=ax.get_yaxis_transform(), fontsize=7,
                    va="bottom", color="0.3")  # fmt: skip
        ax.set_yscale("log")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, which="both")
    for ax in axes[1]:
        ax.set_xticks(xs, ["\n".join(textwrap.wrap(lv, 14 if many else 18,
                                                   break_long_words=False)) for lv in levels],
                      fontsize=7 if many else 8)  # fmt: skip
    axes[0, 0].legend(fontsize=7, ncol=2, loc="best")
    fig.suptitle(title + "  (x: a diverged run, with the share of seeds)")
    return fig


def _color(scheme: str, i: int) -> str:
    """A built-in scheme's colour, else one of matplotlib's cycle (user and baseline schemes)."""
    return SCHEME_COLORS.get(scheme, f"C{(i + 6) % 10}")


def benchmark_heatmap(norm, title: str, raw=None) -> Figure:
    """Schemes x scenarios of a measure over PID's (:func:`quadafc.study.benchmark.normalised`),
    on a log colour scale centred on 1. A cell without a ratio is grey: labelled with the
    measure itself in m (``raw``, the same shape) where PID diverged there, else "div"."""
    from matplotlib.colors import LogNorm

    plt = _pyplot()
    vals = norm.to_numpy(dtype=float)
    fig, ax = plt.subplots(figsize=(1.3 * vals.shape[1] + 3, 0.55 * vals.shape[0] + 2),
                           constrained_layout=True)  # fmt: skip
    finite = vals[np.isfinite(vals) & (vals > 0)]
    decades = float(np.max(np.abs(np.log10(finite)))) if finite.size else 1.0
    span = 10.0 ** min(max(math.ceil(decades), 1), 3)  # 1 to 3 decades either side of 1
    im = ax.imshow(np.where(np.isfinite(vals) & (vals > 0), vals, np.nan), cmap="RdYlGn_r",
                   norm=LogNorm(1 / span, span), aspect="auto")  # fmt: skip
    ax.set_facecolor("0.85")
    rv = raw.to_numpy(dtype=float) if raw is not None else np.full_like(vals, np.nan)
    for i in range(vals.shape[0]):
        for j in range(vals.shape[1]):
            v = vals[i, j]
            if np.isfinite(v):
                text = f"{v:.2g}"
            else:
                text = f"{rv[i, j]:.2g} m" if np.isfinite(rv[i, j]) else "div"
            ax.text(j, i, text, ha="center", va="center", fontsize=8)
    ax.set_xticks(range(vals.shape[1]), list(norm.columns), rotation=30, ha="right")
    ax.set_yticks(range(vals.shape[0]), list(norm.index))
    fig.colorbar(im, ax=ax, label="x PID (log scale; < 1 better than PID)")
    ax.set_title(title)
    return fig


def benchmark_response(t: np.ndarray, errors: dict, transient: float, title: str) -> Figure:
    """Each scheme's position error norm over time in one scenario (log scale), the
    metrics window shaded."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(9, 4), constrained_layout=True)
    for i, (scheme, e) in enumerate(errors.items()):
        ax.semilogy(t[: e.size], np.maximum(e, 1e-6), lw=1, color=_color(scheme, i),
                    label=scheme)  # fmt: skip
    ax.axvspan(transient, t[-1], color="0.9", zorder=0, label="metrics window")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("|position error| [m]")
    ax.grid(alpha=0.3, which="both")
    ax.legend(ncol=4, fontsize=8)
    ax.set_title(title)
    return fig


def tuning_figure(history: list[dict], name: str, multi: bool = False) -> Figure:
    """Best and mean objective per generation of a tuning run (``quadafc tune``); for a
    Pareto search (``multi``), the size of the front and the feasible candidates."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
    gen = [h["generation"] for h in history]
    if multi:
        ax.plot(gen, [h["front"] for h in history], "-o", ms=3, label="front size (all so far)")
        ax.plot(gen, [h["feasible"] for h in history], "-", alpha=0.6,
                label="feasible candidates in the generation")  # fmt: skip
        ax.set_ylabel("candidates")
    else:
        ax.semilogy(gen, [h["best"] for h in history], "-o", ms=3, label="best")
        ax.semilogy(gen, [h["mean"] for h in history], "-", alpha=0.6,
                    label="generation mean (feasible)")  # fmt: skip
        ax.set_ylabel("objective")
    ax.set_xlabel("generation (0: the initial population)")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    ax.set_title(f"quadafc tune: {name}")
    return fig


def front_figure(front: Any, goals: Sequence[str], knee: int, name: str,
                 others: dict[str, Any] | None = None) -> Figure:  # fmt: skip
    """The Pareto front ``front`` (n, k) of a tuning run with its knee marked: one panel
    for two goals, every pair for more. ``others``: more fronts to overlay, by label."""
    import itertools

    plt = _pyplot()
    f = np.asarray(front, dtype=float)
    k = f.shape[1]
    pairs = list(itertools.combinations(range(k), 2))
    cols = min(len(pairs), 3)
    rows = -(-len(pairs) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols, 4.0 * rows), squeeze=False,
                             constrained_layout=True)  # fmt: skip
    for ax, (a, b) in zip(axes.flat, pairs, strict=False):
        order = np.argsort(f[:, a])
        ax.plot(f[order, a], f[order, b], "-o", ms=3, label=name)
        ax.plot(f[knee, a], f[knee, b], "r*", ms=12, label="knee")
        for label, g in (others or {}).items():
            g = np.asarray(g, dtype=float)
            o = np.argsort(g[:, a])
            ax.plot(g[o, a], g[o, b], "-s", ms=3, alpha=0.7, label=label)
        ax.set_xlabel(goals[a])
        ax.set_ylabel(goals[b])
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    for ax in list(axes.flat)[len(pairs) :]:
        ax.set_visible(False)
    fig.suptitle(f"quadafc tune: {name}, the Pareto front")
    return fig


def design_figure(fronts: dict[str, Any], held: dict[str, dict[str, Any]],
                  goals: Sequence[str], title: str) -> Figure:  # fmt: skip
    """One setting of the design study: each scheme's training front (left), then for each
    held-out case its held-out points with their 95 % intervals, knees starred.

    ``fronts``: scheme -> (n, 2) training objectives; ``held``: panel title -> scheme ->
    dict with arrays ``x``, ``y``, ``xerr``, ``yerr`` (means and interval half-widths) and
    ``knee`` (an index or None)."""
    from matplotlib.ticker import LogFormatter

    class Plain(LogFormatter):  # matplotlib's choice of labelled ticks, written as 0.02, 30
        def _num_to_string(self, x: float, vmin: float, vmax: float) -> str:
            return f"{x:g}"

    plt = _pyplot()
    n = 1 + len(held)
    fig, axes = plt.subplots(1, n, figsize=(5.2 * n, 4.8), constrained_layout=True)
    axes = np.atleast_1d(axes)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    order = list(fronts)
    for k, (scheme, f) in enumerate(fronts.items()):
        f = np.asarray(f, dtype=float)
        if f.size:
            o = np.argsort(f[:, 0])
            axes[0].plot(f[o, 0], f[o, 1], "-o", ms=3, color=colors[k % len(colors)],
                         label=scheme)  # fmt: skip
    for ax, (panel, by_scheme) in zip(axes[1:], held.items(), strict=True):
        for scheme, h in by_scheme.items():
            c = colors[order.index(scheme) % len(colors)] if scheme in order else None
            if not len(h["x"]):
                continue
            ax.errorbar(h["x"], h["y"], xerr=h["xerr"], yerr=h["yerr"], fmt="o", ms=4,
                        color=c, alpha=0.8, capsize=2, label=scheme)  # fmt: skip
            if h["knee"] is not None:
                ax.plot(h["x"][h["knee"]], h["y"][h["knee"]], "*", ms=14, color=c, mec="k")
        ax.set_title(f"held out: {panel} (mean, 95 % interval; star: knee)", fontsize=10)
    axes[0].set_title("training cases (the search's aggregate)", fontsize=10)
    for ax in axes:
        ax.set_xscale("log")
        ax.set_yscale("log")
        for axis in (ax.xaxis, ax.yaxis):
            axis.set_major_formatter(Plain())
            axis.set_minor_formatter(Plain(labelOnlyBase=False, minor_thresholds=(1, 0.5)))
        ax.set_xlabel(goals[0])
        ax.set_ylabel(goals[1])
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    fig.suptitle(title)
    return fig


def fit_numbers_figure(numbers: Any, title: str) -> Figure:
    """The paper-fit's numbers (:meth:`quadafc.study.paper_fit.FitResult.numbers`): ours
    over the paper's per number on a log axis, the 10 % band shaded."""
    plt = _pyplot()
    n = len(numbers)
    fig, ax = plt.subplots(figsize=(8, 0.3 * n + 1.4), constrained_layout=True)
    y = np.arange(n)[::-1]
    ratio = np.asarray(numbers["ratio"], dtype=float)
    colors = ["#4c72b0" if k == "cell" else "#dd8452" for k in numbers["kind"]]
    ax.axvline(1.0, color="k", lw=0.8)
    ax.barh(y, np.log10(np.where(ratio > 0, ratio, np.nan)), left=0, color=colors)
    ax.set_yticks(y, list(numbers["number"]), fontsize=7)
    span = np.nanmax(np.abs(np.log10(ratio[ratio > 0]))) if np.any(ratio > 0) else 1.0
    lim = max(0.1, 1.1 * float(span))
    ticks = [
        t
        for t in (0.1, 0.2, 0.3, 0.5, 0.7, 0.8, 0.9, 1, 1.1, 1.25, 1.5, 2, 3, 5, 10)
        if abs(math.log10(t)) <= lim
    ]
    ax.set_xticks([math.log10(t) for t in ticks], [f"{t:g}" for t in ticks])
    ax.set_xlim(-lim, lim)
    ax.axvspan(math.log10(1 / 1.1), math.log10(1.1), color="#2ca02c", alpha=0.2,
               label="within 10 %")  # fmt: skip
    ax.legend(fontsize=7, loc="lower right")
    ax.set_xlabel("ours / the paper's (log scale)\nblue: table cells; orange: the improvements, "
                  "as the fraction of PID's jerk ILAFC keeps", fontsize=8)  # fmt: skip
    ax.grid(axis="x", alpha=0.3)
    ax.set_title(title, fontsize=10)
    return fig


def fit_profiles_figure(profiles: Any, best: float, default: float, title: str) -> Figure:
    """The paper-fit's profiles: the misfit as each setting moves alone from the best fit
    (one panel per setting; the best's value filled, quadafc's default ringed)."""
    plt = _pyplot()
    names = list(dict.fromkeys(profiles["setting"]))
    cols = 4
    rows = math.ceil(len(names) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(11, 2.2 * rows + 0.6), constrained_layout=True,
                             squeeze=False)  # fmt: skip
    for ax, name in zip(axes.flat, names, strict=False):
        p = profiles[profiles["setting"] == name]
        vals = list(p["value"])
        m = np.asarray(p["misfit"], dtype=float)
        numeric = all(isinstance(v, (int, float, np.number)) for v in vals)
        x = np.asarray(vals, dtype=float) if numeric else np.arange(len(vals))
        ax.plot(x, m, "-o", ms=3, color="#4c72b0")
        b = np.asarray(p["is_best"], dtype=bool)
        d = np.asarray(p["is_default"], dtype=bool)
        ax.plot(x[b], m[b], "o", ms=7, color="#c44e52", label="best fit")
        ax.plot(x[d], m[d], "o", ms=10, mfc="none", color="k", label="quadafc default")
        if numeric and np.all(x > 0) and x.max() / x.min() > 20:
            ax.set_xscale("log")
        if not numeric:
            ax.set_xticks(x, [str(v).replace("_step", "").replace(",", ",\n") for v in vals],
                          fontsize=6)  # fmt: skip
        ax.axhline(best, color="#c44e52", lw=0.6, ls=":")
        ax.set_title(name, fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(names) :]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=6)
    fig.suptitle(f"{title} (dotted: the best fit's misfit {best:.3f}; quadafc's default "
                 f"{default:.3f})", fontsize=9)  # fmt: skip
    return fig


def fit_front_figure(z: Any, xy: Any, front_z: Any, front_xy: Any) -> Figure:
    """The paper-fit's candidates by z misfit against x, y misfit, the trade-off front
    joined (diverged or unbuildable candidates, misfit 10, left out)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4.8), constrained_layout=True)
    z, xy = np.asarray(z, dtype=float), np.asarray(xy, dtype=float)
    ok = (z < 10) & (xy < 10)
    ax.plot(z[ok], xy[ok], ".", ms=2, alpha=0.3, color="#8c8c8c", label="every candidate")
    ax.plot(front_z, front_xy, "-o", ms=4, color="#c44e52", label="the trade-off front")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("misfit, z numbers only (RMS ln ratio)")
    ax.set_ylabel("misfit, x and y numbers only")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    ax.set_title("Can the z and the x, y numbers hold together?", fontsize=10)
    return fig


def flight_code_figure(traces: dict[str, dict[str, np.ndarray]]) -> Figure:
    """For each scheme, |z of the C run - z of the Numba run| over time, double and float,
    on a log scale (zeros drawn at 1e-17)."""
    plt = _pyplot()
    n = len(traces)
    cols = min(3, n)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 2.6 * rows), squeeze=False,
                             sharex=True, sharey=True, constrained_layout=True)  # fmt: skip
    for ax, (name, tr) in zip(axes.flat, traces.items(), strict=False):
        for real, color in (("double", "#4c72b0"), ("float", "#c44e52")):
            d = np.maximum(np.abs(tr[real] - tr["numba"]), 1e-17)
            ax.plot(tr["t"], d, lw=0.8, color=color, label=f"C {real}")
        ax.set_yscale("log")
        ax.set_title(name, fontsize=9)
        ax.grid(alpha=0.3, which="both")
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    axes[0, 0].legend(fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    for ax in axes[:, 0]:
        ax.set_ylabel("|z(C) - z(Numba)| [m]")
    fig.suptitle("The exported C in the loop against the Numba step (paper's pulse)", fontsize=10)
    return fig
