"""Draw docs/img/pipeline.png: the pipeline's stages and the two loops generated from it.

Run from the repository root: ``.venv/bin/python docs/scripts/pipeline_diagram.py``.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch

OUT = Path(__file__).resolve().parents[1] / "img" / "pipeline.png"

# (role, kernel of the paper's stages, of the realistic ones, when it runs)
STAGES = [
    ("wind_step", "no_wind", "wind (Dryden, gusts)", "every plant step"),
    ("sensor_step", "ideal_sensors", "imu_sensors", "every control sample"),
    ("ctl_step", "the scheme's step", "(a user's step)", "every control sample"),
    ("actuator_step", "ideal_actuators", "rotor_actuators", "every control sample"),
    ("motor_step", "no_motors", "motors (lag, limits)", "every plant step"),
    ("derivative, bad_accel", "eqs. (10)-(21)", "", "every plant step"),
    ("online metrics", "accumulate", "", "every plant step"),
    ("plant_step (RK4)", "disturbance_at + wind_force", "+ derivative, x3", "every plant step"),
    ("diverged", "bounds test", "", "every plant step"),
]


def box(ax, x, y, w, h, text, color, size=9, weight="normal"):
    ax.add_patch(FancyBboxPatch((x, y), w, h, boxstyle="round,pad=0.02,rounding_size=0.08",
                                fc=color, ec="#333333", lw=1.0))  # fmt: skip
    ax.text(x + w / 2, y + h / 2, text, ha="center", va="center", fontsize=size, weight=weight)


def arrow(ax, a, b, text=""):
    ax.add_patch(FancyArrowPatch(a, b, arrowstyle="-|>", mutation_scale=14, lw=1.2,
                                 color="#333333"))  # fmt: skip
    if text:
        ax.text((a[0] + b[0]) / 2, (a[1] + b[1]) / 2 + 0.15, text, ha="center", fontsize=8,
                style="italic")  # fmt: skip


def main() -> None:
    fig, ax = plt.subplots(figsize=(12, 7.2))
    ax.set_xlim(0, 12)
    ax.set_ylim(0, 7.6)
    ax.axis("off")
    ax.text(3.0, 7.25, "Pipeline: one scalar kernel per role (quadafc/sim/pipeline.py)",
            ha="center", fontsize=11, weight="bold")  # fmt: skip
    h = 0.56
    for i, (role, ideal, real, when) in enumerate(STAGES):
        y = 6.5 - i * 0.7
        box(ax, 0.2, y, 1.9, h, role, "#dfe9f5", size=8, weight="bold")
        box(ax, 2.2, y, 2.5, h, ideal + ("\n" + real if real else ""), "#f4f4f4", size=8)
        ax.text(4.8, y + h / 2, when, va="center", fontsize=7.5, color="#555555")
    ax.text(3.45, 0.15, "kernels: quadafc/sim/stages.py, model/, signals/, control/",
            ha="center", fontsize=8, color="#555555")  # fmt: skip

    box(ax, 7.0, 4.6, 4.7, 2.2,
        "scalar loop (sim/_loop_template.py)\n\nbinds each role's kernel under its name;\n"
        "per lane, for k: the stages in order;\nbreak on divergence\n(lanes one after another, "
        "on threads)", "#e3f2e1")  # fmt: skip
    box(ax, 7.0, 1.5, 4.7, 2.5,
        "lane loop (sim/_lane_template.py)\n\nLanifier rewrites the same kernels\n"
        "(and the scalar loop's plant_step) for a\nchunk buffer Z[row * 8 + lane]; "
        "8 scenarios\nin lock-step, vectorised; divergence\nmasks a lane; shared disturbance "
        "once", "#fdf0d8")  # fmt: skip
    box(ax, 7.0, 0.3, 4.7, 0.8, "the same carry, states and outputs: a run may switch\n"
        "kernels between segments (Simulation.advance)", "#f4f4f4", size=8)  # fmt: skip
    arrow(ax, (5.9, 5.7), (7.0, 5.7), "generate")
    arrow(ax, (5.9, 2.75), (7.0, 2.75), "rewrite")
    arrow(ax, (9.35, 4.6), (9.35, 4.0), "its bindings")
    fig.savefig(OUT, dpi=110, bbox_inches="tight")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
