"""A picture of a plan in the style of the paper's Fig. 5 (matplotlib, imported lazily)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from terresoro.outfile import atomic_path

# One colour per translation gait, as in Fig. 5 (cyan, yellow, light green, orange, ...).
_GAIT_COLOURS = ["#00c8ff", "#ffd700", "#90ee90", "#ff8c00", "#ff69b4", "#9370db"]


def plot_plan(planner, plan, out: str | Path, title: str | None = None) -> None:
    """Cost map (yellow = obstacle cost, dark blue = far), c-space edge, explored successor
    ends coloured by translation gait, the chosen trajectory (dark red), start and goal."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cm = planner.costmap
    h, w = cm.shape
    extent = (cm.origin_cm[0], cm.origin_cm[0] + w * cm.cell_cm,
              cm.origin_cm[1], cm.origin_cm[1] + h * cm.cell_cm)
    fig, ax = plt.subplots(figsize=(10, 10 * h / w + 0.8), dpi=110)
    ax.imshow(cm.cost, origin="lower", extent=extent, cmap="viridis", vmin=0, vmax=1)
    ax.contour(cm.occupied.astype(float), levels=[0.5], colors="white", linewidths=0.6,
               origin="lower", extent=extent)
    ex = plan.explored
    if len(ex):
        for i, gait in enumerate(planner.lattice.trans):
            sel = ex[:, 2] == i
            colour = _GAIT_COLOURS[i % len(_GAIT_COLOURS)]
            ax.scatter(ex[sel, 0], ex[sel, 1], s=1.0, c=colour, alpha=0.5, linewidths=0)
            ax.plot([], [], "o", color=colour, ms=4, label=f"explored {gait.name}")
    path = plan.path_xy()
    ax.plot(path[:, 0], path[:, 1], color="#8b0000", lw=2.0, label="plan")
    # heading arrows every 20 cycles
    for p in plan.poses[::20]:
        t = math.radians(p.theta_deg)
        ax.arrow(p.x_cm, p.y_cm, 3 * math.cos(t), 3 * math.sin(t), color="#8b0000",
                 head_width=1.2, length_includes_head=True)
    sx, sy, st = plan.start
    ax.plot(sx, sy, "o", color="white", mec="black", ms=8, label="start")
    ax.arrow(sx, sy, 5 * math.cos(math.radians(st)), 5 * math.sin(math.radians(st)),
             color="white", head_width=1.5, length_includes_head=True)
    ax.plot(*plan.goal, "x", color="lime", ms=12, mew=3, label="goal")
    ax.add_patch(plt.Circle(plan.goal, plan.goal_radius_cm, fill=False, color="lime"))
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x (cm)")
    ax.set_ylabel("y (cm)")
    ax.set_title(title or f"{plan.world}: {plan.search} search, {plan.n_cycles} cycles,"
                          f" {plan.length_cm:.0f} cm, {plan.expansions} expansions")
    ax.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    with atomic_path(out) as tmp:
        fig.savefig(str(tmp))
    plt.close(fig)
