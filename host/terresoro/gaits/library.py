"""From synthesized cycles to a gait library, and the comparison with the authors' reference gaits.

The library holds a rotation gait R and translation gaits T1..T4, T_{k+1} being T1 with every
state's limbs shifted by k (limb i -> limb i+k mod 4), as in the reference library. Motions
written by ``synthesize`` are *predicted* from the primitives model (exact SE(2) composition of
the per-edge means); ``characterize`` replaces them with measured per-cycle statistics.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import numpy as np

from terresoro.gaitlib import Gait, GaitLibrary
from terresoro.primitives import EdgeModel

from .synthesis import (Objective, SynthesisError, SynthesisResult, evaluate, limb_shift_between, permute_gait,
                        shift_symmetric, synthesize, synthesize_best_rate, synthesize_family)

TRANSITION_MS = 450
PERMUTATION_MODES = ("joint", "shift")
COST_MODES = ("cycle", "rate")

DEFAULT_TRANSLATION = Objective("translation", alpha=1.0, beta=1.0, gamma=0.05, eps=2.0, direction_deg=0.0)
DEFAULT_ROTATION = Objective("rotation", alpha=1.0, beta=1.0, gamma=0.01, eps=1.5, ccw=True)


def objective_for_shift(obj: Objective, k: int) -> Objective:
    """T_{k+1}'s objective: the same weights, the heading turned by 90 deg per limb shift.

    Shifting the curl pattern by one limb turns the motion by +90 deg (the reference T2 moves
    along +y where T1 moves along +x).
    """
    return replace(obj, direction_deg=obj.direction_deg + 90.0 * k)


def gait_from_states(name: str, kind: str, states, model: EdgeModel, extra: dict | None = None) -> Gait:
    """A gait whose per-cycle motion is predicted by composing the model's mean edge motions."""
    dx, dy, dth = model.chain(states)
    return Gait(name=name, kind=kind, states=tuple(int(s) for s in states),
                period_s=TRANSITION_MS * len(states) / 1000.0, dx_cm=round(float(dx), 4),
                dy_cm=round(float(dy), 4), dtheta_deg=round(math.degrees(dth), 3), covariance=None,
                extra=dict(extra or {}))


@dataclass
class SynthesizedLibrary:
    library: GaitLibrary
    rotation: SynthesisResult
    translation: SynthesisResult      # T1 (from the joint family or alone)
    permutations: str

    @property
    def objectives(self) -> tuple[Objective, Objective]:
        """(translation, rotation) objectives the gaits are optimal for (rate mode: gamma = best rate)."""
        return self.translation.objective, self.rotation.objective


def synthesize_library(model: EdgeModel, translation: Objective = DEFAULT_TRANSLATION,
                       rotation: Objective = DEFAULT_ROTATION, permutations: str = "joint",
                       name: str = "synthesized", source: str = "", cost: str = "cycle") -> SynthesizedLibrary:
    """Synthesize R and T1, derive T2..T4 as limb shifts of T1, and assemble the library.

    ``permutations='shift'`` is the paper's method (T1 optimised alone, then shifted);
    ``'joint'`` chooses T1 so that all four shifts together are best and each meets the rotation
    bound, which matters on a robot that is not symmetric.
    ``cost='cycle'`` is eq. (2) as written (per cycle, gamma per edge); ``'rate'`` maximises the
    same reward per transition (see :func:`synthesize_best_rate`; gamma becomes the best rate).
    """
    if permutations not in PERMUTATION_MODES:
        raise ValueError(f"permutations must be one of {PERMUTATION_MODES}, got {permutations!r}")
    if cost not in COST_MODES:
        raise ValueError(f"cost must be one of {COST_MODES}, got {cost!r}")
    family = permutations == "joint"
    if cost == "rate":
        r = synthesize_best_rate(model, rotation)
    else:
        r = synthesize(model, rotation)
    # A T1 that some limb shift maps onto itself (e.g. 15 -> 0 -> 15) gives T1..T4 that are not
    # four gaits: exclude it and solve again (each exclusion counts as a lazy cut).
    excluded: list[list[int]] = []
    for _ in range(50):
        if cost == "rate":
            t = synthesize_best_rate(model, translation, family=family, exclude=excluded)
        elif family:
            t = synthesize_family(model, translation, exclude=excluded)
        else:
            t = synthesize(model, translation, exclude=excluded)
        if not shift_symmetric(t.states):
            break
        excluded.append(t.states)
    else:
        raise SynthesisError("every T1 found maps onto itself under a limb shift (50 excluded)")
    t = replace(t, cuts=t.cuts + len(excluded))
    translation = t.objective
    gaits = [gait_from_states("R", "rotation", r.states, model, {"synthesis": r.to_json()})]
    for k in range(4):
        states = permute_gait(t.states, k)
        ok = objective_for_shift(translation, k)
        ev = evaluate(model, ok, states)
        info = {"objective": asdict(ok), "cost": ev.cost, "linear_motion": ev.linear_motion,
                "exact_motion": ev.exact_motion, "variance": ev.variance, "feasible": ev.feasible,
                "violations": ev.violations}
        if k == 0:
            info.update({"lazy_cuts": t.cuts, "excluded_symmetric": excluded, "solves": t.solves,
                         "solve_s": round(t.solve_s, 4),
                         "optimal": t.optimal, "permutations": permutations, "cost_mode": cost})
        extra = {"synthesis": info} if k == 0 else {"limb_shift_of_T1": k, "synthesis": info}
        gaits.append(gait_from_states(f"T{k + 1}", "translation", states, model, extra))
    lib = GaitLibrary(
        name=name, transition_ms=TRANSITION_MS, gaits=tuple(gaits),
        description=("Gaits synthesized by `terresoro gaits synthesize` (eq. (2)-(3) of the paper, HiGHS): "
                     f"rotation gait R, translation gait T1 and its limb shifts T2..T4 (permutations {permutations}, "
                     f"cost per {'transition (best rate)' if cost == 'rate' else 'cycle'})."),
        provenance=(f"PREDICTED from the primitives model {source or '(in memory)'}: motion_per_cycle is the exact "
                    "SE(2) composition of the per-edge mean motions; not yet characterized on a robot "
                    "(run `terresoro gaits characterize`)."))
    return SynthesizedLibrary(lib, r, t, permutations)


@dataclass
class ComparisonRow:
    gait: str
    objective: str
    reference_states: list[int]
    reference_cost: float
    reference_feasible: bool
    reference_violations: list[str]
    synthesized_states: list[int]
    synthesized_cost: float
    synthesized_feasible: bool
    reference_exact: list[float]
    synthesized_exact: list[float]
    reference_rate: float         # T: cm/s along the heading; R: deg/s in the wanted sense (exact SE(2))
    synthesized_rate: float

    @property
    def at_least_as_good(self) -> bool:
        return self.synthesized_feasible and (self.synthesized_cost <= self.reference_cost + 1e-9
                                              or not self.reference_feasible)


def compare_with_reference(model: EdgeModel, synthesized: GaitLibrary, reference: GaitLibrary,
                           translation: Objective = DEFAULT_TRANSLATION,
                           rotation: Objective = DEFAULT_ROTATION) -> list[ComparisonRow]:
    """Score reference and synthesized gaits of the same name with the same cost and constraints.

    R is scored with the rotation objective; T_{k+1} with the translation objective turned by
    90k deg (see :func:`objective_for_shift`).
    """
    rows = []
    t1 = reference["T1"].states
    for g in reference.gaits:
        if g.kind == "rotation":
            obj = rotation
        else:
            k = limb_shift_between(t1, g.states)
            if k is None:
                raise ValueError(f"reference gait {g.name} {list(g.states)} is no limb shift of T1 {list(t1)}")
            obj = objective_for_shift(translation, k)
        ref = evaluate(model, obj, g.states)
        syn = evaluate(model, obj, synthesized[g.name].states)
        rows.append(ComparisonRow(g.name, obj.describe(), list(g.states), ref.cost, ref.feasible, ref.violations,
                                  syn.states, syn.cost, syn.feasible, ref.exact_motion, syn.exact_motion,
                                  rate(obj, ref), rate(obj, syn)))
    return rows


def rate(obj: Objective, ev) -> float:
    """What the gait is for, per second of running it: cm/s along the heading, or deg/s of turning."""
    period = TRANSITION_MS * ev.length / 1000.0
    m = ev.exact_motion
    if obj.kind == "translation":
        a = math.radians(obj.direction_deg)
        return (m[0] * math.cos(a) + m[1] * math.sin(a)) / period
    return (1.0 if obj.ccw else -1.0) * math.degrees(m[2]) / period


def format_comparison(rows: list[ComparisonRow]) -> str:
    """A Markdown table of the comparison (costs: lower is better)."""
    def unit(r):
        return "deg/s" if r.gait == "R" else "cm/s"

    def motion(m):
        return f"({m[0]:+.2f}, {m[1]:+.2f}, {math.degrees(m[2]):+.1f} deg)"
    out = ["| gait | reference states | ref. cost | ref. feasible | synthesized states | synth. cost | "
           "synth. feasible | ref. exact motion | synth. exact motion | ref. rate | synth. rate |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        feas = "yes" if r.reference_feasible else "no: " + "; ".join(r.reference_violations)
        out.append(f"| {r.gait} | {r.reference_states} | {r.reference_cost:+.4f} | {feas} | "
                   f"{r.synthesized_states} | {r.synthesized_cost:+.4f} | "
                   f"{'yes' if r.synthesized_feasible else 'no'} | {motion(r.reference_exact)} | "
                   f"{motion(r.synthesized_exact)} | {r.reference_rate:+.3f} {unit(r)} | "
                   f"{r.synthesized_rate:+.3f} {unit(r)} |")
    ref_t = sum(r.reference_cost for r in rows if r.gait.startswith("T"))
    syn_t = sum(r.synthesized_cost for r in rows if r.gait.startswith("T"))
    out.append(f"| T1..T4 total | | {ref_t:+.4f} | | | {syn_t:+.4f} | | | | | |")
    return "\n".join(out)


def covariance_deg(samples: np.ndarray) -> np.ndarray:
    """Sample covariance (ddof=1) over (dx_cm, dy_cm, dtheta) with theta in degrees."""
    s = np.asarray(samples, dtype=float).copy()
    s[:, 2] = np.degrees(s[:, 2])
    return np.cov(s, rowvar=False, ddof=1)
