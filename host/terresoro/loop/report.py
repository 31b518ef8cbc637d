"""report.png, like the paper's Fig. 7: the run over the world, and the tracking errors.

Left: the world's obstacles and the c-space borders the planner kept the robot's centre out of
(the world's own and the loop's largest safety margin), every plan sent (the first solid,
replans dashed; the part a replan abandoned faded), the measured path (localizer) and, in
simulation, the true path over it; gait switches (dots), replans (crosses), where the robot
was lost (triangles), collisions, start and goal radius. Right: position and heading error
between the measured and the expected pose at each gait cycle over run time, replans as
vertical lines, the replan threshold dotted, lost periods shaded.

Drawn from a run's folder alone (log.jsonl, summary.json and the world file the summary
names), so `terresoro report RUN_DIR` remakes the figure of an old run after a fix.
"""
from __future__ import annotations

import json
import math
import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from terresoro.outfile import OutputError, atomic_path, check_output, refuse_inputs  # noqa: E402
from terresoro.plan.costmap import build_costmap  # noqa: E402
from terresoro.plan.world import WorldError, check_planner_params, inflation_cm, load_world  # noqa: E402


class ReportError(Exception):
    """The run folder cannot be drawn (no log, no world); the message names the file."""


def read_run(run_dir) -> tuple[list[dict], dict]:
    """(records, summary) of a run folder."""
    run_dir = Path(run_dir)
    log, summ = run_dir / "log.jsonl", run_dir / "summary.json"
    if not run_dir.is_dir():
        raise ReportError(f"{run_dir}: no such run folder")
    try:
        records = [json.loads(line) for line in log.read_text().splitlines() if line.strip()]
    except OSError as exc:
        raise ReportError(f"{log}: {exc.strerror}") from None
    except json.JSONDecodeError as exc:
        raise ReportError(f"{log}: not a run log (line {exc.lineno}: {exc.msg})") from None
    try:
        summary = json.loads(summ.read_text())
    except OSError:
        summary = {}      # a run that died before its summary: draw what the log has
    except json.JSONDecodeError as exc:
        raise ReportError(f"{summ}: not JSON ({exc.msg})") from None
    return records, summary


def run_world(summary: dict, world_path=None):
    """The run's world with the run's task (a --goal override is in summary['task'])."""
    path = world_path or summary.get("world_path")
    if not path:
        raise ReportError("the run's summary names no world file (an older run): give --world")
    try:
        world = load_world(path)
    except (WorldError, OSError) as exc:
        raise ReportError(str(exc)) from None
    task = summary.get("task") or {}
    if task:
        world = world.with_task(start=task.get("start"), goal=task.get("goal"),
                                goal_radius_cm=task.get("goal_radius_cm"))
    return world


def report_run_dir(run_dir, out=None, world_path=None) -> Path:
    """Draw RUN_DIR/report.png (or out) from the folder; returns the path written."""
    records, summary = read_run(run_dir)
    world = run_world(summary, world_path)
    if out is None:
        out = Path(run_dir) / "report.png"
    else:
        out = Path(out)
        _check_figure_out(out, run_dir, world)
    write_report(out, world, records, summary)
    return out


def _check_figure_out(out: Path, run_dir, world) -> None:
    """ReportError unless ``--out`` names a new figure: a folder that exists, a format
    matplotlib writes, and none of the run's record or its world. Why: a figure is a PNG like
    the world's map, and ``--out`` over it replaced the map; into a folder it wrote FOLDER.png
    and said it wrote FOLDER."""
    record = [p for p in sorted(Path(run_dir).iterdir()) if p.is_file() and p.name != "report.png"]
    try:
        refuse_inputs({"--out": out}, {"--world": world.path, "the world's image": world.image_file,
                                       "the run folder": record})
        check_output(out, "--out")
    except OutputError as exc:
        raise ReportError(str(exc)) from None
    probe = plt.figure()
    kinds = probe.canvas.get_supported_filetypes()
    plt.close(probe)
    if out.suffix.lower().lstrip(".") not in kinds:
        raise ReportError(f"--out {out}: not a figure format (give one of {', '.join(sorted(kinds))})")


def _margin_outlines(ax, world, records):
    """The c-space borders (robot centre) of the world's planner and of the largest margin the
    loop's plans were made with (their records' margin_cm); legend handles."""
    try:
        base = check_planner_params(world.planner, "world")
    except WorldError:
        return []
    margins = [p.get("margin_cm") for p in records if p["type"] == "plan"]
    margins = [m for m in margins if isinstance(m, (int, float))] or [0.0]   # plans say theirs
    handles = []
    d0, decay, m = inflation_cm(base), base["cost_decay_cm"], max(margins)
    levels = [(0.0, "0.45", "-", "world c-space border (robot centre)")]
    if m > 0:
        levels.append((m, "tab:olive", "--", f"planning margin +{m:g} cm"))
    for margin, colour, ls, label in levels:
        cm = build_costmap(world, dict(base, occupancy_threshold=math.exp(-(d0 + margin) / decay)))
        h, w = cm.shape
        extent = (cm.origin_cm[0], cm.origin_cm[0] + w * cm.cell_cm,
                  cm.origin_cm[1], cm.origin_cm[1] + h * cm.cell_cm)
        ax.contour(cm.occupied.astype(float), levels=[0.5], colors=[colour], linewidths=0.8,
                   linestyles=ls, origin="lower", extent=extent)
        handles.append(Line2D([], [], color=colour, lw=0.8, ls=ls, label=label))
    return handles


def _lost_spans(records, t_end):
    """(t0, t1, last pose) of each period the robot was lost (a 'lost' to its 'reacquired')."""
    spans, t0, last = [], None, None
    for r in records:
        if r["type"] == "lost" and t0 is None:
            t0, last = r["t"], r.get("last_pose")
        elif r["type"] == "reacquired" and t0 is not None:
            spans.append((t0, r["t"], last))
            t0 = None
    if t0 is not None:
        spans.append((t0, t_end, last))
    return spans


def write_report(path, world, records, summary) -> None:
    fig = plt.figure(figsize=(13, 6.2))
    ax = fig.add_axes([0.06, 0.24, 0.58, 0.68])
    w_cm, h_cm = world.size_cm
    ox, oy = world.origin_cm
    ax.imshow(np.where(world.obstacle_mask, 0.25, 1.0), cmap="gray", vmin=0, vmax=1,
              extent=(ox, ox + w_cm, oy, oy + h_cm), origin="upper")
    handles = [Patch(color="0.25", label="obstacle")] + _margin_outlines(ax, world, records)
    plans = [r for r in records if r["type"] == "plan"]
    for i, p in enumerate(plans):
        xy = np.asarray(p.get("path") or [], dtype=float).reshape(-1, 2)
        if not len(xy):
            continue
        nxt = plans[i + 1] if i + 1 < len(plans) else None
        ran = len(xy)
        if nxt is not None:
            ran = 1 + sum(1 for c in records if c["type"] == "cycle" and c.get("plan_no") == p.get("plan_no"))
        style = "-" if i == 0 else "--"
        ax.plot(xy[:ran, 0], xy[:ran, 1], style, color="tab:blue", lw=1.2,
                label="planned" if i == 0 else ("replanned" if i == 1 else None))
        if ran < len(xy):
            ax.plot(xy[ran - 1:, 0], xy[ran - 1:, 1], style, color="tab:blue", lw=0.8, alpha=0.25,
                    label="abandoned" if i == 1 else None)
    frames = [r for r in records if r["type"] == "frame"]
    meas = np.array([f["pose"][:2] for f in frames if f.get("pose")], dtype=float).reshape(-1, 2)
    truth = np.array([f["truth"][:2] for f in frames if f.get("truth")], dtype=float).reshape(-1, 2)
    # The measured path wide and light, the true one thin and dark on top: where they agree
    # both stay visible.
    if len(meas):
        ax.plot(meas[:, 0], meas[:, 1], color="tab:red", lw=2.2, alpha=0.55, label="measured path", zorder=3)
    if len(truth):
        ax.plot(truth[:, 0], truth[:, 1], color="darkgreen", lw=0.9, ls=(0, (4, 2)), label="true path", zorder=4)
    sw = np.array([r["measured"][:2] for r in records if r["type"] == "gait_switch" and r.get("measured")],
                  dtype=float).reshape(-1, 2)
    if len(sw):
        ax.plot(sw[:, 0], sw[:, 1], "o", ms=4, color="k", label="gait switch", zorder=5)
    rp = np.array([p["start"][:2] for p in plans[1:] if p.get("start")], dtype=float).reshape(-1, 2)
    if len(rp):
        ax.plot(rp[:, 0], rp[:, 1], "x", ms=7, mew=2, color="tab:orange", label="replan", zorder=5)
    t_end = records[-1]["t"] if records else 0.0
    lost = _lost_spans(records, t_end)
    lp = np.array([s[2][:2] for s in lost if s[2]], dtype=float).reshape(-1, 2)
    if len(lp):
        ax.plot(lp[:, 0], lp[:, 1], "v", ms=8, color="tab:purple", label="lost here", zorder=6)
    col = [r["truth"][:2] for r in records if r["type"] == "collision" and r.get("truth")]
    if col:
        col = np.asarray(col)
        ax.plot(col[:, 0], col[:, 1], "*", ms=12, color="m", label="collision", zorder=6)
    gx, gy = world.goal
    ax.add_patch(plt.Circle((gx, gy), world.goal_radius_cm, fill=False, color="tab:green", lw=2))
    handles_goal = [Line2D([], [], marker="o", ls="", ms=10, mfc="none", mec="tab:green", mew=2,
                           label=f"goal radius ({world.goal_radius_cm:g} cm)")]
    if plans and plans[0].get("start"):
        sx, sy = plans[0]["start"][:2]
        ax.plot([sx], [sy], "s", color="tab:blue", ms=6, label="start", zorder=5)
    ax.set_xlim(ox, ox + w_cm)
    ax.set_ylim(oy, oy + h_cm)
    ax.set_aspect("equal")
    ax.set_xlabel("x (cm)")
    ax.set_ylabel("y (cm)")
    verdict = "reached" if summary.get("reached") else f"FAILED: {summary.get('failure')}"
    title = (f"{world.name}: {verdict}; {summary.get('replans', 0)} replans, "
             f"{summary.get('collisions', 0)} collisions")
    ax.set_title("\n".join(textwrap.wrap(title, 95)), fontsize=9)
    drawn, labels = ax.get_legend_handles_labels()
    # Under the map: a legend inside would cover the path.
    ax.legend(handles=handles + drawn + handles_goal, fontsize=7, framealpha=0.9, ncol=4,
              loc="upper center", bbox_to_anchor=(0.5, -0.1), borderaxespad=0.0)

    cyc = [r for r in records if r["type"] == "cycle" and isinstance(r.get("pos_err_cm"), (int, float))]
    tc = [c["t"] for c in cyc]
    replan_t = [p["t"] for p in plans[1:]]
    thr = summary.get("config", {}).get("replan_threshold_cm")
    for k, (key, label) in enumerate((("pos_err_cm", "position error (cm)"),
                                      ("heading_err_deg", "heading error (deg)"))):
        a = fig.add_axes([0.72, 0.56 - 0.47 * k, 0.265, 0.36])
        a.plot(tc, [c.get(key) for c in cyc], ".-", ms=3, lw=0.8, color="tab:blue",
               label="measured - expected, per cycle")
        for j, rt in enumerate(replan_t):
            a.axvline(rt, color="tab:orange", lw=0.8, alpha=0.7, label="replan" if j == 0 else None)
        for j, (t0, t1, _) in enumerate(lost):
            a.axvspan(t0, t1, color="tab:purple", alpha=0.15, lw=0, label="robot lost" if j == 0 else None)
        if key == "pos_err_cm" and isinstance(thr, (int, float)) and math.isfinite(thr):
            a.axhline(thr, color="k", ls=":", lw=0.8, label=f"replan threshold ({thr:g} cm)")
            top = max([thr] + [c.get(key) or 0.0 for c in cyc])
            a.set_ylim(0.0, 1.35 * top)      # room for the legend above the threshold
        a.set_ylabel(label)
        a.grid(alpha=0.3)
        if k == 0:
            a.legend(fontsize=6.5, loc="upper left", framealpha=0.85, ncol=2)
        else:
            a.set_xlabel("run time (s)")
    with atomic_path(path) as tmp:
        fig.savefig(str(tmp), dpi=110)
    plt.close(fig)
