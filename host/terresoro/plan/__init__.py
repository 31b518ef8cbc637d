"""terresoro.plan: worlds, the cost map and cost-to-go, and the gait-lattice planner.

Ground floor: imports only the basement modules (terresoro.gaitlib, terresoro.se2).

    world = load_world("worlds/world1.yaml")
    planner = Planner(world, load_library(), **overrides)   # cost map + cost-to-go, once
    plan = planner.plan(start=(x_cm, y_cm, theta_deg), search="complete")  # or "greedy"
    save_plan(plan, "plan.json", world_file=world.path, library=library)
"""
from .costmap import CostMap, build_costmap, cost_to_go, rasterise_obstacles
from .lattice import Lattice, build_lattice, choose_gaits, max_rotation_cycles
from .planfile import FORMAT as PLAN_FORMAT, PlanFileError, load_plan, plan_to_json, save_plan
from .planner import Plan, PlannedPose, Planner, PlanningError, PlanStep
from .world import PLANNER_DEFAULTS, World, WorldError, inflation_cm, load_world, parse_world

__all__ = [
    "CostMap", "build_costmap", "cost_to_go", "rasterise_obstacles",
    "Lattice", "build_lattice", "choose_gaits", "max_rotation_cycles",
    "PLAN_FORMAT", "PlanFileError", "load_plan", "plan_to_json", "save_plan",
    "Plan", "PlannedPose", "Planner", "PlanningError", "PlanStep",
    "PLANNER_DEFAULTS", "World", "WorldError", "inflation_cm", "load_world", "parse_world",
]
