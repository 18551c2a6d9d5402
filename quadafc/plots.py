"""Figures. Every function returns a matplotlib Figure and never calls ``show``."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from quadafc.sim.result import SimulationResult

__all__ = ["response_figure"]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def response_figure(result: SimulationResult, b: int = 0, title: str | None = None) -> Figure:
    """x, y, z and psi of run ``b`` against their references, plus the applied disturbance."""
    plt = _pyplot()
    s = result.series(b)
    t = s["t"]
    fig, axes = plt.subplots(5, 1, figsize=(8, 10), sharex=True, constrained_layout=True)
    panels = [
        (0, 0, "x [m]"),
        (1, 1, "y [m]"),
        (2, 2, "z [m]"),
        (5, 3, "psi [deg]"),
    ]
    for ax, (si, ri, label) in zip(axes[:4], panels, strict=True):
        scale = 180 / math.pi if si == 5 else 1.0
        ax.plot(t, s["reference"][:, ri] * scale, "--", color="0.4", lw=1.2, label="reference")
        ax.plot(t, s["state"][:, si] * scale, color="C0", lw=1.4, label="response")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="lower right", fontsize=8)
    names = ("d1 (x)", "d2 (y)", "d3 (z)", "M_dp (phi)", "M_dq (theta)", "M_dr (psi)")
    dist = s["disturbance"]
    styles = ("-", "--", ":", "-.", (0, (5, 1)), (0, (1, 3)))
    shown = 0
    for i in range(6):
        if np.any(dist[:, i] != 0):  # identical channels overlap: tell them apart by dash
            axes[4].plot(t, dist[:, i], lw=1.2, ls=styles[shown], label=names[i])
            shown += 1
    if shown:
        axes[4].legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), fontsize=8, ncol=3)
    else:
        axes[4].text(0.5, 0.5, "no disturbance", ha="center", va="center",
                     transform=axes[4].transAxes)  # fmt: skip
    axes[4].set_ylabel("disturbance\n[m/s², rad/s²]")
    axes[4].set_xlabel("time [s]")
    axes[4].grid(alpha=0.3)
    scn = result.scenarios[b]
    fig.suptitle(title or f"{scn.scheme.upper()} response: {scn.name} ({result.outcomes[b].value})")
    return fig


def save_figure(fig: Figure, path) -> None:
    """Save atomically and close the figure."""
    from quadafc.io import atomic_write

    plt = _pyplot()
    try:
        atomic_write(path, lambda p: fig.savefig(p, dpi=110, format=p.suffix.lstrip(".") or "png"))
    finally:
        plt.close(fig)


#: One colour per scheme, kept across every figure.
SCHEME_COLORS = {
    "pid": "#4d4d4d",
    "pid-afc": "#1f77b4",
    "pid-ilafc": "#d62728",
    "pid-flafc": "#2ca02c",
    "st-fpid": "#9467bd",
    "st-fpid-afc": "#ff7f0e",
}
_STATE = ("x", "y", "z", "phi", "theta", "psi")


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
