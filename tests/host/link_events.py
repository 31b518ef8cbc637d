"""What the firmware's event stream should look like, for the link tests (imported by them)."""
from terresoro import gaitlib

STATES = {g.name: g.states for g in gaitlib.load_library().gaits}


def expected_events(steps, plan_id, first_step=0):
    """(kind, plan_id, step, cycle, state) of every event a plan of whole gait cycles causes,
    up to its last STEP_DONE."""
    out = []
    for i, (gait, cycles) in enumerate(steps, start=first_step):
        for c in range(cycles):
            out += [("STATE_ENTERED", plan_id, i, c, s) for s in STATES[gait]]
            out.append(("CYCLE_DONE", plan_id, i, c, None))
        out.append(("STEP_DONE", plan_id, i, cycles - 1, None))
    return out


def shape(events):
    """Received LinkEvents in the form expected_events() gives."""
    return [(e.kind, e.plan_id, e.step_index, e.cycle_index,
             e.state if e.kind == "STATE_ENTERED" else None) for e in events]
