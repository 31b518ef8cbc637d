"""Planner timings per world: cost map, cost-to-go and search, greedy against complete.

    .venv/bin/python bench/plan_timing.py [--quick]

Grids: the authors' 336 x 336 cells of 0.67 cm (our ~204 x 115 cm worlds padded with free space
to 225 x 225 cm, so the cell count matches theirs), the worlds as they are at 0.67 cm, and 1 mm
cells. Baseline, measured in the same run: the cost-to-go (Dijkstra) of the open field at the
authors' grid; replans are also printed as multiples of it. Times are the best of several
repeats (the machine is shared: the best is the least disturbed by other work).
A *replan* is cost-to-go + search (the cost map is built once per world); target < 20 ms at the
authors' grid.
"""
from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "host"))

from terresoro.gaitlib import load_library  # noqa: E402
from terresoro.plan import Planner, PlanningError, load_world  # noqa: E402
from terresoro.plan.costmap import cost_to_go  # noqa: E402

WORLDS = ["world1", "world2", "world3", "open", "deadend", "maze"]


def padded_to_authors_grid(world):
    """The world on a 336 x 336 grid of 0.67 cm: pad the image with free space above/right."""
    side_px = int(336 * 0.67 / world.resolution_cm)   # floor: 336 cells, not 337
    h, w = world.obstacle_mask.shape
    mask = np.zeros((side_px, side_px), bool)
    mask[side_px - h:, :w] = world.obstacle_mask          # keep the bottom-left origin
    image = np.where(mask, 0, 255).astype(np.uint8)
    # outside the original image the border was an obstacle: keep it one (walls of 1 px)
    mask[side_px - h - 1, :w + 1] = True
    mask[side_px - h - 1:, w] = True
    return replace(world, obstacle_mask=mask, image=image, name=world.name + "@336")


def timed(fn, repeats):
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def run(world, library, cell_cm, repeats):
    t0 = time.perf_counter()
    planner = Planner(world, library, cell_cm=cell_cm)
    t_build = time.perf_counter() - t0
    t_map = planner.costmap_time_s
    t_ctg, _ = timed(lambda: cost_to_go(planner.costmap, world.goal), repeats)
    rows = {}
    for search in ("greedy", "complete"):
        try:
            t_search, plan = timed(lambda: planner.plan(search=search), repeats)
            rows[search] = (t_search, plan.n_cycles, plan.length_cm, plan.expansions)
        except PlanningError as exc:
            rows[search] = (None, str(exc).split(":")[0], None, None)
    return planner.costmap.shape, t_map, t_build - t_map, t_ctg, rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="skip the 1 mm grid, fewer repeats")
    args = ap.parse_args()
    library = load_library()
    worlds = {n: load_world(REPO / "worlds" / f"{n}.yaml") for n in WORLDS}
    reps = 3 if args.quick else 7

    base_planner = Planner(padded_to_authors_grid(worlds["open"]), library)
    baseline, _ = timed(lambda: cost_to_go(base_planner.costmap, worlds["open"].goal), 15)
    print(f"baseline: cost-to-go of the open field on the 336x336 grid = {baseline * 1e3:.2f} ms\n")

    configs = [("authors' 336x336 @ 0.67 cm", lambda w: padded_to_authors_grid(w), 0.67, reps, library),
               ("world @ 0.67 cm", lambda w: w, 0.67, reps, library)]
    if not args.quick:
        configs.append(("world @ 0.1 cm (1 mm)", lambda w: w, 0.1, 1, library))
    sim = REPO / "gaits" / "sim.json"
    if sim.exists():   # the gaits measured on the simulated robot (another library, same planner)
        configs.append(("authors' 336x336 @ 0.67 cm, gaits/sim.json",
                        lambda w: padded_to_authors_grid(w), 0.67, 1 if args.quick else 3,
                        load_library(sim)))
    head = (f"{'world':9} {'grid':>10} {'costmap':>9} {'ctg':>8} {'greedy':>8} {'complete':>9}"
            f" {'replan':>8} {'x base':>7}  greedy cycles/cm  complete cycles/cm (expansions)")
    for title, make, cell, r, lib in configs:
        print(f"== {title}: ms (replan = cost-to-go + complete search; x base = replan / baseline)")
        print(head)
        for name, world in worlds.items():
            shape, t_map, t_lat, t_ctg, rows = run(make(world), lib, cell, r)
            g, c = rows["greedy"], rows["complete"]

            def ms(v):
                return f"{v * 1e3:8.1f}" if v is not None else f"{'fail':>8}"
            replan = t_ctg + c[0] if c[0] is not None else None
            gtxt = f"{g[1]:4d}/{g[2]:6.1f}" if g[0] is not None else f"{'stuck':>11}"
            ctxt = f"{c[1]:4d}/{c[2]:6.1f} ({c[3]})" if c[0] is not None else "fail"
            print(f"{name:9} {shape[1]:>4}x{shape[0]:<5} {t_map * 1e3:9.1f} {t_ctg * 1e3:8.1f}"
                  f" {ms(g[0])} {ms(c[0]):>9} {ms(replan)} {replan / baseline if replan else 0:7.1f}"
                  f"  {gtxt:>16}  {ctxt}")
        print()


if __name__ == "__main__":
    main()
