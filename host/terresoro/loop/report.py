"""report.png, like the paper's Fig. 7: the run over the world, and the tracking errors.

Left: the world's obstacles, every plan sent (the first solid, replans dashed; the part a
replan abandoned faded), the measured path (localizer) and, in simulation, the true path; gait
switches (dots), replans (crosses), start and goal radius. Right: position and heading error
between the measured and the expected pose at each gait cycle, replans as vertical lines.
"""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from terresoro.outfile import atomic_path  # noqa: E402


def write_report(path, world, records, summary) -> None:
    fig = plt.figure(figsize=(13, 6.2))
    ax = fig.add_axes([0.04, 0.08, 0.56, 0.84])
    w_cm, h_cm = world.size_cm
    ox, oy = world.origin_cm
    ax.imshow(np.where(world.obstacle_mask, 0.25, 1.0), cmap="gray", vmin=0, vmax=1,
              extent=(ox, ox + w_cm, oy, oy + h_cm), origin="upper")
    plans = [r for r in records if r["type"] == "plan"]
    for i, p in enumerate(plans):
        xy = np.asarray(p["path"], dtype=float)
        nxt = plans[i + 1] if i + 1 < len(plans) else None
        ran = len(xy)
        if nxt is not None:
            ran = 1 + sum(1 for c in records if c["type"] == "cycle" and c["plan_no"] == p["plan_no"])
        style = "-" if i == 0 else "--"
        ax.plot(xy[:ran, 0], xy[:ran, 1], style, color="tab:blue", lw=1.2,
                label="planned" if i == 0 else ("replanned" if i == 1 else None))
        if ran < len(xy):
            ax.plot(xy[ran - 1:, 0], xy[ran - 1:, 1], style, color="tab:blue", lw=0.8, alpha=0.25,
                    label="abandoned" if i == 1 else None)
    frames = [r for r in records if r["type"] == "frame"]
    meas = np.array([f["pose"][:2] for f in frames if f.get("pose")], dtype=float).reshape(-1, 2)
    truth = np.array([f["truth"][:2] for f in frames if f.get("truth")], dtype=float).reshape(-1, 2)
    if len(truth):
        ax.plot(truth[:, 0], truth[:, 1], color="tab:green", lw=0.8, alpha=0.7, label="true path")
    if len(meas):
        ax.plot(meas[:, 0], meas[:, 1], color="tab:red", lw=1.0, label="measured path")
    sw = np.array([r["measured"][:2] for r in records if r["type"] == "gait_switch" and r.get("measured")],
                  dtype=float).reshape(-1, 2)
    if len(sw):
        ax.plot(sw[:, 0], sw[:, 1], "o", ms=4, color="k", label="gait switch")
    rp = np.array([p["start"][:2] for p in plans[1:]], dtype=float).reshape(-1, 2)
    if len(rp):
        ax.plot(rp[:, 0], rp[:, 1], "x", ms=7, mew=2, color="tab:orange", label="replan")
    col = [r["truth"][:2] for r in records if r["type"] == "collision"]
    if col:
        col = np.asarray(col)
        ax.plot(col[:, 0], col[:, 1], "*", ms=12, color="m", label="collision")
    gx, gy = world.goal
    ax.add_patch(plt.Circle((gx, gy), world.goal_radius_cm, fill=False, color="tab:green", lw=2))
    if plans:
        sx, sy = plans[0]["start"][:2]
        ax.plot([sx], [sy], "s", color="tab:blue", ms=6, label="start")
    ax.set_xlim(ox, ox + w_cm)
    ax.set_ylim(oy, oy + h_cm)
    ax.set_aspect("equal")
    ax.set_xlabel("x (cm)")
    ax.set_ylabel("y (cm)")
    verdict = "reached" if summary.get("reached") else f"FAILED: {str(summary.get('failure'))[:60]}"
    ax.set_title(f"{world.name}: {verdict}; {summary.get('replans', 0)} replans, "
                 f"{summary.get('collisions', 0)} collisions", fontsize=10)
    ax.legend(loc="lower right", fontsize=7, framealpha=0.85)

    cyc = [r for r in records if r["type"] == "cycle" and "pos_err_cm" in r]
    n = [c["cycle"] for c in cyc]
    replan_cycles = [sum(1 for c in records if c["type"] == "cycle" and c["t"] <= p["t"]) for p in plans[1:]]
    for k, (key, label) in enumerate((("pos_err_cm", "position error (cm)"),
                                      ("heading_err_deg", "heading error (deg)"))):
        a = fig.add_axes([0.67, 0.55 - 0.46 * k, 0.31, 0.37])
        a.plot(n, [c[key] for c in cyc], ".-", ms=3, lw=0.8)
        for rc in replan_cycles:
            a.axvline(rc, color="tab:orange", lw=0.8, alpha=0.6)
        if key == "pos_err_cm" and np.isfinite(summary.get("config", {}).get("replan_threshold_cm", np.inf)):
            a.axhline(summary["config"]["replan_threshold_cm"], color="k", ls=":", lw=0.8)
        a.set_ylabel(label)
        a.grid(alpha=0.3)
        if k == 1:
            a.set_xlabel("gait cycle")
    with atomic_path(path) as tmp:
        fig.savefig(str(tmp), dpi=110)
    plt.close(fig)
