"""The world of a run as the recorder's plain Scene: obstacles, the planner's margins, the goal."""
from __future__ import annotations

from terresoro.plan.world import inflation_cm
from terresoro.record import Scene
from terresoro.record.geometry import mask_boxes, mask_outlines


def margin_cm(planner, base) -> float:
    """The safety margin (cm beyond the world's own inflation) a planner plans with."""
    return round(inflation_cm(planner.params) - inflation_cm(base.params), 3)


def margin_name(m: float) -> str:
    return "world c-space" if m <= 1e-9 else f"planning margin +{m:g} cm"


def run_scene(world, planners) -> Scene:
    """planners: the loop's, largest margin first and the world's own last (session.make_planners),
    or one planner. Outlines: the c-space border of the largest margin and of the world's own."""
    planners = list(planners) if isinstance(planners, (list, tuple)) else [planners]
    base = planners[-1]
    outlines = {}
    for planner in ([planners[0], base] if len(planners) > 1 else [base]):
        cm = planner.costmap
        outlines[margin_name(margin_cm(planner, base))] = mask_outlines(cm.occupied, cm.origin_cm, cm.cell_cm)
    w_cm, h_cm = world.size_cm
    ox, oy = world.origin_cm
    cm = base.costmap
    return Scene(bounds_cm=(ox, oy, ox + w_cm, oy + h_cm),
                 obstacles_cm=mask_boxes(cm.obstacle, cm.origin_cm, cm.cell_cm),
                 outlines_cm=outlines, goal_cm=tuple(world.goal), goal_radius_cm=world.goal_radius_cm,
                 start_cm=tuple(world.start), robot_radius_cm=base.params["robot_radius_cm"],
                 clearance=(cm.distance_cm, cm.origin_cm, cm.cell_cm))
