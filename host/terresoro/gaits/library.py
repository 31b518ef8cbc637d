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
from terresoro.primitives import TRANSITION_MS, EdgeModel

from .synthesis import (Objective, SynthesisError, SynthesisResult, evaluate, limb_shift_between, permute_gait,
                        shift_symmetric, synthesize, synthesize_best_rate, synthesize_family)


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


# ---- the default: fastest gaits per second (gaits/speed.py) -------------------------------

@dataclass
class FastestLibrary:
    library: GaitLibrary
    results: dict            # gait name -> speed.SpeedResult
    objectives: dict         # gait name -> speed.SpeedObjective (with the spread bound used)


def reference_spreads(model: EdgeModel, reference: GaitLibrary) -> dict[str, float]:
    """Per-cycle spread of each reference gait on ``model``: tr Sigma_pp (cm^2) for T, Sigma_thetatheta (deg^2) for R.

    The default spread bound of a synthesized gait is the spread of the reference gait of the same
    name on the same primitives: the authors' gaits are cycles of the same 16-state graph, so this
    is defined for any robot's data ("no more random per cycle than their gait would be here").
    """
    from .speed import SpeedObjective, measure
    out = {}
    for g in reference.gaits:
        out[g.name] = measure(model, SpeedObjective(g.kind), list(g.states)).spread
    return out


def fastest_objectives(model: EdgeModel, reference: GaitLibrary | None = None, heading_deg: float = 0.0,
                       ccw: bool = True, max_drift_deg_s: float | None = None,
                       max_translation_cm_s: float | None = None, max_spread_t: float | None = None,
                       max_spread_r: float | None = None, min_length: int = 2,
                       max_length: int = 16) -> dict:
    """The objectives of R and T1..T4 (T_{k+1} in the sector centred on heading_deg + 90 k).

    A spread bound given here (absolute) wins over the reference's; with neither there is none.
    """
    from .speed import MAX_DRIFT_DEG_S, MAX_TRANSLATION_CM_S, SpeedObjective
    spreads = reference_spreads(model, reference) if reference is not None else {}
    drift = MAX_DRIFT_DEG_S if max_drift_deg_s is None else max_drift_deg_s
    trans = MAX_TRANSLATION_CM_S if max_translation_cm_s is None else max_translation_cm_s
    objs = {"R": SpeedObjective("rotation", ccw=ccw, max_translation_cm_s=trans,
                                max_spread=max_spread_r if max_spread_r is not None else spreads.get("R"),
                                min_length=min_length, max_length=max_length)}
    for k in range(4):
        name = f"T{k + 1}"
        objs[name] = SpeedObjective("translation", heading_deg=heading_deg + 90.0 * k, max_drift_deg_s=drift,
                                    max_spread=max_spread_t if max_spread_t is not None else spreads.get(name),
                                    min_length=min_length, max_length=max_length)
    return objs


def synthesize_fastest_library(model: EdgeModel, objectives: dict, name: str = "synthesized",
                               source: str = "", progress=None) -> FastestLibrary:
    """R and T1..T4, each the fastest simple cycle per second for its objective (gaits/speed.py).

    ``progress(name)`` is called before each gait is synthesized (for the CLI's progress lines).
    """
    from .speed import synthesize_fastest
    results, gaits = {}, []
    for gname, obj in objectives.items():
        if progress is not None:
            progress(gname)
        res = synthesize_fastest(model, obj)
        for other, prev in results.items():       # four sectors give four cycles; say so if not
            if prev.states == res.states:
                raise SynthesisError(f"{gname} and {other} are the same cycle {res.states}")
        results[gname] = res
        gaits.append(gait_from_states(gname, obj.kind, res.states, model, {"synthesis": res.to_json()}))
    lib = GaitLibrary(
        name=name, transition_ms=TRANSITION_MS, gaits=tuple(gaits),
        description=("Gaits synthesized by `terresoro gaits synthesize` (default: fastest per second by exact SE(2) "
                     "composition, BILP with Dinkelbach iterations, HiGHS): rotation gait R and translation gaits "
                     "T1..T4, T_k fastest within +-45 deg of its heading."),
        provenance=(f"PREDICTED from the primitives model {source or '(in memory)'}: motion_per_cycle is the exact "
                    "SE(2) composition of the per-edge mean motions; not yet characterized on a robot "
                    "(run `terresoro gaits characterize`)."))
    return FastestLibrary(lib, results, objectives)


@dataclass
class SpeedRow:
    gait: str
    kind: str
    states: list[int]
    speed: float           # T: cm/s along its own heading; R: deg/s in the wanted sense
    heading_deg: float
    unwanted: float        # T: drift deg/s; R: translation cm/s
    spread: float          # T: tr Sigma_pp cm^2; R: Sigma_thetatheta deg^2 (per cycle)
    reference_states: list[int] | None
    reference_speed: float | None
    reference_unwanted: float | None
    reference_spread: float | None


def compare_speeds(model: EdgeModel, synthesized: GaitLibrary, reference: GaitLibrary,
                   ccw: bool = True) -> list[SpeedRow]:
    """Each gait and the reference gait of the same name, measured the same way (exact SE(2), per second).

    A reference T_k's speed is taken along its nominal heading 90 (k-1) deg (what it is for: the
    reference T1..T4 are one gait and its limb shifts, meant to move along +x, +y, -x, -y).
    """
    from .speed import SpeedObjective, measure
    rows = []
    for g in synthesized.gaits:
        obj = SpeedObjective(g.kind, ccw=ccw)
        ev = measure(model, obj, list(g.states))
        ref = reference[g.name] if g.name in reference.names() else None
        rs = ru = rsp = None
        if ref is not None:
            rev = measure(model, obj, list(ref.states))
            rs, ru, rsp = rev.speed, rev.unwanted, rev.spread
            if g.kind == "translation" and g.name[1:].isdigit():
                a = math.radians(90.0 * (int(g.name[1:]) - 1))
                rs = (rev.exact_motion[0] * math.cos(a) + rev.exact_motion[1] * math.sin(a)) / rev.period_s
        rows.append(SpeedRow(g.name, g.kind, list(g.states), ev.speed, ev.heading_deg, ev.unwanted, ev.spread,
                             None if ref is None else list(ref.states), rs, ru, rsp))
    return rows


def best_ratios(rows: list[SpeedRow]) -> dict[str, float]:
    """Fastest synthesized gait over fastest reference gait, per kind (the acceptance figure)."""
    out = {}
    for kind in ("translation", "rotation"):
        ours = [r.speed for r in rows if r.kind == kind]
        theirs = [r.reference_speed for r in rows if r.kind == kind and r.reference_speed is not None]
        if ours and theirs and max(theirs) > 0:
            out[kind] = max(ours) / max(theirs)
    return out


def format_speed_comparison(rows: list[SpeedRow]) -> str:
    """A Markdown table: speed per second, unwanted motion per second, spread per cycle, ours vs reference."""
    out = ["| gait | states | speed | heading | unwanted /s | spread | ref. states | ref. speed | ref. unwanted /s "
           "| ref. spread | speed ratio |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        u, w, sp = ("cm/s", "deg/s", "cm^2") if r.kind == "translation" else ("deg/s", "cm/s", "deg^2")
        ratio = (f"{r.speed / r.reference_speed:.2f}x" if r.reference_speed and r.reference_speed > 0 else "-")
        ref = ("| - | - | - | - " if r.reference_states is None else
               f"| {r.reference_states} | {r.reference_speed:+.3f} {u} | {r.reference_unwanted:.3f} {w} | "
               f"{r.reference_spread:.4g} {sp} ")
        out.append(f"| {r.gait} | {r.states} | {r.speed:+.3f} {u} | {r.heading_deg:+.0f} deg | {r.unwanted:.3f} {w} | "
                   f"{r.spread:.4g} {sp} {ref}| {ratio} |")
    ratios = best_ratios(rows)
    out.append("")
    out.append("fastest synthesized / fastest reference: " + ", ".join(f"{k} {v:.2f}x" for k, v in ratios.items()))
    return "\n".join(out)
