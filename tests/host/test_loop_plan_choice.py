"""plan_choice.choose: when a replan's new plan replaces what remains of the running one.

Expected answers are the rule's, worked by hand from its statement (docs/closed-loop.md): a
rest over epsilon is worse than one within it, the less risky of two over it is better, and
between two within it only a gain of more than one gait cycle and more than 9 % of the old
rest's time (plan_choice.TIME_ERROR) counts.
"""
import pytest

from terresoro.loop.plan_choice import Prospect, choose

EPS, CYCLE_S = 0.01, 2.25


@pytest.mark.parametrize("old, new, take, why", [
    # the old rest breaks the constraint: any safer plan replaces it, however slow
    (Prospect(0.12, 100.0), Prospect(0.001, 180.0), True, "safer"),
    (Prospect(0.12, 100.0), Prospect(0.05, 90.0), True, "safer"),
    # both break it and the new one is no safer (an escape no better than the rest): keep
    (Prospect(0.05, 100.0), Prospect(0.05, 50.0), False, "not safer"),
    (Prospect(0.05, 100.0), Prospect(0.08, 50.0), False, "not safer"),
    # the old rest keeps it and the new one does not: keep, however fast the new one is
    (Prospect(0.004, 100.0), Prospect(0.02, 50.0), False, "not safer"),
    # both keep it: only a gain of more than 9 % and more than one cycle replaces
    (Prospect(0.004, 100.0), Prospect(0.0, 92.0), False, "not faster"),
    (Prospect(0.004, 100.0), Prospect(0.009, 90.0), True, "faster"),
    (Prospect(0.0, 20.0), Prospect(0.0, 20.0 - CYCLE_S), False, "not faster"),
    (Prospect(0.0, 20.0), Prospect(0.0, 17.5), True, "faster"),
    # an old rest that can no longer reach the goal (its end cut off: inf) is replaced
    (Prospect(0.0, float("inf")), Prospect(0.0, 300.0), True, "faster"),
    (Prospect(0.0, float("inf")), Prospect(0.0, float("inf")), False, "not faster"),
])
def test_choose(old, new, take, why):
    assert choose(old, new, EPS, CYCLE_S) == (take, why)
