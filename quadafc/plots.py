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
