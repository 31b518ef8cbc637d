"""The cost-to-go carries the obstacle cost: a larger cost_weight raises every free cell's
cost-to-go (the radial cost exp(-d / decay) is positive everywhere), and raises it more along
some paths (those near obstacles) than along others."""
import numpy as np

from terresoro.gaitlib import load_library
from terresoro.plan import Planner, load_world


def test_the_cost_weight_raises_the_cost_to_go_most_near_obstacles():
    world = load_world("worlds/world1.yaml")
    lib = load_library("gaits/sim.json")
    weighted = Planner(world, lib, cost_weight=4.0).cost_to_go()
    plain = Planner(world, lib, cost_weight=1e-6).cost_to_go()
    free = np.isfinite(weighted) & np.isfinite(plain) & (plain > 5.0)
    assert free.sum() > 1000
    ratio = weighted[free] / plain[free]
    assert (ratio > 1.0 + 1e-6).all()          # the cost is felt everywhere
    assert ratio.max() > ratio.min() + 0.05    # and more along some paths than others
