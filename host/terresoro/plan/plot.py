"""A picture of a plan in the style of the paper's Fig. 5 (matplotlib, imported lazily), and of
a search that found none: where it stopped and what it had explored."""
from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np

# One colour per translation gait, as in Fig. 5 (cyan, yellow, light green, orange, ...).
_GAIT_COLOURS = ["#00c8ff", "#ffd700", "#90ee90", "#ff8c00", "#ff69b4", "#9370db"]


def _figure(planner):
    """Figure and axes with the cost map, its colour bar and the c-space edge."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cm = planner.costmap
    h, w = cm.shape
    extent = (cm.origin_cm[0], cm.origin_cm[0] + w * cm.cell_cm,
              cm.origin_cm[1], cm.origin_cm[1] + h * cm.cell_cm)
    fig, ax = plt.subplots(figsize=(12, 10 * h / w + 1.2), dpi=110)
    im = ax.imshow(cm.cost, origin="lower", extent=extent, cmap="viridis", vmin=0, vmax=1)
    bar = fig.colorbar(im, ax=ax, fraction=0.035, pad=0.02)
    bar.set_label("cost C = exp(-d / cost_decay_cm)  (1 on obstacles)")
    ax.contour(cm.occupied.astype(float), levels=[0.5], colors="white", linewidths=0.6,
               origin="lower", extent=extent)
    ax.plot([], [], color="white", lw=0.6, label="c-space edge (robot centre)")
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x (cm)")
    ax.set_ylabel("y (cm)")
    return plt, fig, ax


def _explored(ax, planner, explored) -> None:
    if explored is None or not len(explored):
        return
    for i, gait in enumerate(planner.lattice.trans):
        sel = explored[:, 2] == i
        colour = _GAIT_COLOURS[i % len(_GAIT_COLOURS)]
        ax.scatter(explored[sel, 0], explored[sel, 1], s=1.0, c=colour, alpha=0.5, linewidths=0)
        ax.plot([], [], "o", color=colour, ms=4, label=f"explored {gait.name}")


def _start_goal(ax, plt, start, goal, radius) -> None:
    sx, sy, st = start
    ax.plot(sx, sy, "o", color="white", mec="black", ms=8, label="start")
    ax.arrow(sx, sy, 5 * math.cos(math.radians(st)), 5 * math.sin(math.radians(st)),
             color="white", head_width=1.5, length_includes_head=True)
    ax.plot(*goal, "x", color="lime", ms=12, mew=3, label=f"goal (radius {radius:g} cm)")
    ax.add_patch(plt.Circle(goal, radius, fill=False, color="lime"))


def _save(plt, fig, ax, out) -> None:
    # The legend under the map: inside it would cover the plan.
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=4, fontsize=7, facecolor="0.75",
              framealpha=1.0)   # grey: the white c-space edge shows
    fig.tight_layout()
    fig.savefig(str(out))
    plt.close(fig)


def plot_plan(planner, plan, out: str | Path, title: str | None = None) -> None:
    """Cost map (yellow = obstacle cost, dark blue = far) with its colour bar, c-space edge,
    explored successor ends coloured by translation gait, the chosen trajectory (dark red),
    start and goal."""
    plt, fig, ax = _figure(planner)
    _explored(ax, planner, plan.explored)
    path = plan.path_xy()
    ax.plot(path[:, 0], path[:, 1], color="#8b0000", lw=2.0, label="plan")
    # heading arrows every 20 cycles
    for p in plan.poses[::20]:
        t = math.radians(p.theta_deg)
        ax.arrow(p.x_cm, p.y_cm, 3 * math.cos(t), 3 * math.sin(t), color="#8b0000",
                 head_width=1.2, length_includes_head=True)
    _start_goal(ax, plt, plan.start, plan.goal, plan.goal_radius_cm)
    ax.set_title(title or f"{plan.world}: {plan.search} search, {plan.n_cycles} cycles,"
                          f" {plan.length_cm:.0f} cm, {plan.expansions} expansions")
    _save(plt, fig, ax, out)


def where_it_stopped(planner, search: str, goal):
    """(expanded (E, 3) x_cm, y_cm, theta_rad; explored rows; the pose it stopped at (x_cm, y_cm,
    theta_deg) or None) of the planner's last search, after it raised PlanningError: the greedy
    search stops at its last expansion (the dead end), the complete search is shown by its
    expanded pose of least cost-to-go (how far it got towards the goal)."""
    expanded, explored = getattr(planner, "last_search", ([], []))
    expanded = np.asarray(expanded, dtype=float).reshape(-1, 3)
    explored = np.concatenate(explored) if len(explored) else np.zeros((0, 3))
    if not len(expanded):
        return expanded, explored, None
    if search == "greedy":
        k = len(expanded) - 1
    else:
        ctg = planner.cost_to_go(goal)
        iy, ix = planner.costmap.cell_of(expanded[:, 0], expanded[:, 1])
        h, w = ctg.shape
        inside = (iy >= 0) & (iy < h) & (ix >= 0) & (ix < w)
        c = np.where(inside, ctg[np.clip(iy, 0, h - 1), np.clip(ix, 0, w - 1)], np.inf)
        k = int(np.argmin(c))
    x, y, th = expanded[k]
    return expanded, explored, (float(x), float(y), math.degrees(th))


def plot_failure(planner, error, search: str, start, goal, goal_radius_cm: float, out: str | Path) -> None:
    """The same map for a PlanningError: what the search explored, its expanded poses, where it
    stopped (a red cross) and the reason as the title."""
    plt, fig, ax = _figure(planner)
    expanded, explored, at = where_it_stopped(planner, search, goal)
    _explored(ax, planner, explored)
    if len(expanded):
        ax.plot(expanded[:, 0], expanded[:, 1], ".", color="#8b0000", ms=2, alpha=0.6,
                label=f"expanded ({len(expanded)})")
    _start_goal(ax, plt, start, goal, goal_radius_cm)
    if at is not None:
        ax.plot(at[0], at[1], "X", color="red", mec="black", ms=14, label="search stopped here")
    ax.set_title("\n".join(textwrap.wrap(f"{planner.world.name}: no plan: {error}", 110)), fontsize=9)
    _save(plt, fig, ax, out)
