"""`terresoro plan`: plan a gait sequence from a start pose to a world's goal."""
from __future__ import annotations

import sys
from pathlib import Path

from terresoro.cli import CommandError, argtypes


def add_commands(subparsers) -> None:
    p = subparsers.add_parser(
        "plan", help="plan rotate-then-translate gait pairs to the goal (writes plan.json)",
        description="Plan a collision-free sequence of rotate-then-translate gait pairs from the "
                    "start pose to the world's goal (paper Sec. III-C). Exits non-zero with the "
                    "reason when there is no plan.")
    p.add_argument("--world", required=True, help="world file (YAML, see docs/planner.md)")
    p.add_argument("--gaits", default=None,
                   help="gait library JSON (default: gaits/reference.json)")
    p.add_argument("--start", type=argtypes.pose, default=None, metavar="X,Y,THETA",
                   help="start pose in cm, cm, degrees (default: the world's start)")
    p.add_argument("--goal", type=argtypes.xy, default=None, metavar="X,Y",
                   help="goal in cm (default: the world's)")
    p.add_argument("--search", choices=("greedy", "complete"), default=None,
                   help="greedy (the paper's) or complete (A* over the lattice; default from the world)")
    p.add_argument("--objective", choices=("cycles", "length", "time"), default=None,
                   help="what the complete search minimises (default from the world)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a planner parameter, e.g. --set max_translation_cycles=8")
    p.add_argument("--out", required=True, help="write the plan here (plan.json)")
    p.add_argument("--plot", default=None, help="also draw the plan like the paper's Fig. 5 (PNG)")
    p.set_defaults(func=cmd_plan)


def _override(text: str):
    import yaml

    from terresoro.docfile import load_yaml_text
    key, sep, value = text.partition("=")
    if not sep:
        raise CommandError(f"--set needs KEY=VALUE, got {text!r}")
    try:
        return key.strip(), load_yaml_text(value)
    except yaml.YAMLError:
        return key.strip(), value       # the parameter's own check names it


def cmd_plan(args) -> int:
    from terresoro.gaitlib import GaitLibraryError, load_library
    from terresoro.plan import Planner, PlanningError, WorldError, load_world, save_plan
    from terresoro.plan.world import check_planner_params

    from terresoro.outfile import check_output, refuse_inputs
    from terresoro.plan.world import LARGE_GRID_CELLS, check_grid_size

    # Outputs first: nothing is computed that could not be written.
    refuse_inputs({"--out": args.out, "--plot": args.plot},
                  {"--world": args.world, "--gaits": args.gaits})
    check_output(args.out, "--out")
    plot = None
    if args.plot:
        check_output(args.plot, "--plot")
        plot = _plotter(args.plot)
    try:
        world = load_world(args.world)
        library = load_library(args.gaits)
    except (WorldError, GaitLibraryError) as exc:
        raise CommandError(str(exc)) from None
    refuse_inputs({"--out": args.out, "--plot": args.plot}, {"the world's image": world.image_file})
    start, goal = args.start, args.goal
    overrides = dict(_override(t) for t in args.set)
    try:
        params = check_planner_params({**world.planner, **overrides}, "--set")
        cells = check_grid_size(world.size_cm, params["cell_cm"], f"--set cell_cm={params['cell_cm']:g}")
    except WorldError as exc:
        raise CommandError(str(exc)) from None
    if cells > LARGE_GRID_CELLS:
        print(f"planning on a grid of {cells:,} cells (cell {params['cell_cm']:g} cm): the cost map"
              f" takes a while...", file=sys.stderr, flush=True)
    try:
        planner = Planner(world, library, **overrides)
    except PlanningError as exc:
        raise CommandError(f"no plan: {exc}", exit_code=1) from None
    try:
        plan = planner.plan(start=start, goal=goal, search=args.search, objective=args.objective)
    except PlanningError as exc:
        if plot is not None:
            # The figure helps most here: where the search stopped and what it had explored.
            plot.plot_failure(planner, exc, args.search or planner.params["search"], start or world.start,
                              goal or world.goal, world.goal_radius_cm, args.plot)
            print(f"wrote {args.plot} (the failed search)")
        raise CommandError(f"no plan: {exc}", exit_code=1) from None
    save_plan(plan, args.out, world_file=args.world, library=library)
    t = plan.timings_s
    print(f"{world.name}: {plan.search} search, {len(plan.steps)} steps, {plan.n_cycles} gait cycles,"
          f" {plan.duration_s(library):.0f} s, {plan.length_cm:.1f} cm; ends"
          f" {((plan.end[0] - plan.goal[0]) ** 2 + (plan.end[1] - plan.goal[1]) ** 2) ** 0.5:.1f} cm"
          f" from the goal")
    print(f"times: cost map {t['costmap'] * 1e3:.1f} ms, cost-to-go {t['cost_to_go'] * 1e3:.1f} ms,"
          f" search {t['search'] * 1e3:.1f} ms ({plan.expansions} expansions); wrote {args.out}")
    if plot is not None:
        plot.plot_plan(planner, plan, args.plot)
        print(f"wrote {args.plot}")
    return 0


def _plotter(path: str):
    """terresoro.plan.plot, once matplotlib is known to be there and to write this file's format."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        from matplotlib.figure import Figure

        from terresoro.plan import plot
    except ImportError:
        raise CommandError("--plot needs matplotlib (pip install 'terresoro[plot]')") from None
    suffix = Path(path).suffix.lstrip(".").lower()
    formats = Figure().canvas.get_supported_filetypes()
    if suffix not in formats:
        raise CommandError(f"--plot {path}: unknown picture format {suffix!r} (one of: "
                           f"{', '.join(sorted(formats))})")
    return plot
