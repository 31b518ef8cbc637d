"""Gait synthesis as a binary integer program (paper, eq. (2)-(3)), solved with HiGHS.

A gait is a simple cycle of the 240-edge curl graph, written as a binary vector z (z_e = 1 if the
cycle uses edge e). With the learned per-edge means and covariances, the paper's linear costs are

    translation:  J_t(z) = (-alpha * d^T P + beta * S_p + gamma * 1) z   s.t. |Theta z| <= eps_theta
    rotation:     J_r(z) = (-alpha * s Theta + beta * S_theta + gamma * 1) z  s.t. |P_x z|, |P_y z| <= eps_p

where P (2 x 240) and Theta (1 x 240) are the mean body-frame displacement and rotation of each edge,
S_p = tr(Sigma_pp), S_theta = Sigma_thetatheta their variances, d the unit vector of the wanted
heading and s = +1 (counter-clockwise) or -1. Summing body-frame motions is the paper's
small-rotation approximation; every result also carries the exact SE(2) composition of its mean
motions so the error of that approximation is visible.

Simple-cycle constraints (3): flow balance B z = 0 and at most one edge into each state, so z is a
union of disjoint simple cycles; the "only one cycle" condition is enforced lazily. When a solution
splits into cycles C_1..C_k, for each C_i (node set S, a node k in it, a node m of another cycle)
we add the cut

    sum_{e leaving S} z_e >= y_k + y_m - 1,     y_v = sum_{e into v} z_e  (1 if v is visited)

(valid for every single cycle: one that visits k inside S and m outside must leave S) and re-solve.
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, replace

import numpy as np
from scipy.optimize import LinearConstraint, milp

from terresoro.primitives import N_EDGES, N_STATES, EdgeModel, cycle_edges, edge_index, edge_states

KINDS = ("translation", "rotation")


class SynthesisError(ValueError):
    """A gait request that cannot be met (infeasible constraints, bad weights, solver failure)."""


@dataclass(frozen=True)
class Objective:
    """What one gait is optimised for, with the weights and tolerance of eq. (2)-(3).

    Units: translation alpha per cm, beta per cm^2, eps in degrees of total rotation;
    rotation alpha per rad, beta per rad^2, eps in cm of total translation (each of x, y).
    gamma is per edge (per 450 ms transition) for both.
    """
    kind: str
    alpha: float = 1.0
    beta: float = 1.0
    gamma: float = 0.0
    eps: float = 5.0
    direction_deg: float = 0.0     # translation: body-frame heading to move along (0 = +x)
    ccw: bool = True               # rotation: sense of the wanted rotation
    min_length: int = 2
    max_length: int = N_STATES

    def __post_init__(self):
        if self.kind not in KINDS:
            raise SynthesisError(f"objective kind must be one of {KINDS}, got {self.kind!r}")
        for name in ("alpha", "beta", "gamma", "eps", "direction_deg"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise SynthesisError(f"objective field '{name}' must be a finite number, got {v!r}")
        if self.alpha <= 0:
            raise SynthesisError(f"objective field 'alpha' must be > 0 (it rewards motion), got {self.alpha}")
        if self.eps < 0:
            raise SynthesisError(f"objective field 'eps' must be >= 0, got {self.eps}")
        if not 2 <= self.min_length <= self.max_length <= N_STATES:
            raise SynthesisError(f"objective needs 2 <= min_length <= max_length <= {N_STATES}; got "
                                 f"min_length={self.min_length}, max_length={self.max_length}")

    def describe(self) -> str:
        if self.kind == "translation":
            return (f"translation along {self.direction_deg:g} deg, |total rotation| <= {self.eps:g} deg, "
                    f"alpha={self.alpha:g}/cm beta={self.beta:g}/cm^2 gamma={self.gamma:g}/edge")
        return (f"rotation {'ccw' if self.ccw else 'cw'}, |total x|,|total y| <= {self.eps:g} cm, "
                f"alpha={self.alpha:g}/rad beta={self.beta:g}/rad^2 gamma={self.gamma:g}/edge")


# ---- the linear program data ---------------------------------------------------------------

def incidence() -> tuple[np.ndarray, np.ndarray]:
    """(B, B_in): B[v, e] = +1 if e leaves v, -1 if e enters v; B_in[v, e] = 1 if e enters v."""
    B = np.zeros((N_STATES, N_EDGES))
    B_in = np.zeros((N_STATES, N_EDGES))
    for e in range(N_EDGES):
        f, t = edge_states(e)
        B[f, e] += 1.0
        B[t, e] -= 1.0
        B_in[t, e] = 1.0
    return B, B_in


def cost_vector(model: EdgeModel, obj: Objective) -> np.ndarray:
    """The per-edge linear cost c of eq. (2), so that J(z) = c z."""
    if obj.kind == "translation":
        d = np.array([math.cos(math.radians(obj.direction_deg)), math.sin(math.radians(obj.direction_deg))])
        reward = model.mean[:, :2] @ d
        variance = model.cov[:, 0, 0] + model.cov[:, 1, 1]
    else:
        reward = (1.0 if obj.ccw else -1.0) * model.mean[:, 2]
        variance = model.cov[:, 2, 2]
    return -obj.alpha * reward + obj.beta * variance + obj.gamma


def _motion_rows(model: EdgeModel, obj: Objective) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows (A, lb, ub) of the gait-kind constraint of eq. (3)."""
    if obj.kind == "translation":
        eps = math.radians(obj.eps)
        return model.mean[:, 2][None, :], np.array([-eps]), np.array([eps])
    return model.mean[:, :2].T.copy(), np.full(2, -obj.eps), np.full(2, obj.eps)


def split_cycles(z: np.ndarray) -> list[list[int]]:
    """The disjoint simple cycles (as state lists) of a 0/1 edge vector with in/out-degree <= 1."""
    succ = {}
    for e in np.flatnonzero(z > 0.5):
        f, t = edge_states(int(e))
        if f in succ:
            raise SynthesisError(f"solution has two edges out of state {f}: not a union of simple cycles")
        succ[f] = t
    cycles, seen = [], set()
    for s in sorted(succ):
        if s in seen:
            continue
        cyc, v = [], s
        while v not in seen:
            seen.add(v)
            cyc.append(v)
            if v not in succ:
                raise SynthesisError(f"solution path breaks at state {v}: flow balance violated")
            v = succ[v]
        if v != s:
            raise SynthesisError("solution is not a union of simple cycles")
        cycles.append(cyc)
    return cycles


def canonical_cycle(states) -> list[int]:
    """The cycle rotated so it ends at its lowest state (the reference T gaits end at rest state 0)."""
    states = list(states)
    i = states.index(min(states))
    return states[i + 1:] + states[:i + 1]


def _subtour_cut(cycle: list[int], other: list[int], B_in: np.ndarray) -> np.ndarray:
    """Row a with a z >= -1: leaving S = nodes(cycle) at least once if both cycle[0] and other[0] are visited."""
    S = set(cycle)
    row = np.zeros(N_EDGES)
    for e in range(N_EDGES):
        f, t = edge_states(e)
        if f in S and t not in S:
            row[e] += 1.0
    row -= B_in[cycle[0]]
    row -= B_in[other[0]]
    return row


# ---- results -------------------------------------------------------------------------------

@dataclass
class GaitEvaluation:
    """A cycle scored with eq. (2) and checked against eq. (3)."""
    states: list[int]
    cost: float                   # J(z), the linear cost
    linear_motion: list[float]    # sum of mean motions (dx_cm, dy_cm, dtheta_rad): small-rotation approx.
    exact_motion: list[float]     # exact SE(2) composition from states[0]
    variance: float               # sum of S_p (translation) or S_theta (rotation)
    length: int
    feasible: bool
    violations: list[str] = field(default_factory=list)

    def to_json(self) -> dict:
        return asdict(self)


@dataclass
class SynthesisResult:
    evaluation: GaitEvaluation
    objective: Objective
    cuts: int                     # lazy subtour cuts added
    solves: int                   # MILP solves (cuts + 1)
    solve_s: float                # wall time of all solves
    rejected: list[list[list[int]]] = field(default_factory=list)  # the multi-cycle solutions cut off
    optimal: bool = True          # False if HiGHS hit the time limit with a feasible incumbent

    @property
    def states(self) -> list[int]:
        return self.evaluation.states

    def to_json(self) -> dict:
        return {"objective": asdict(self.objective), "cost": self.evaluation.cost,
                "linear_motion": self.evaluation.linear_motion, "exact_motion": self.evaluation.exact_motion,
                "variance": self.evaluation.variance, "lazy_cuts": self.cuts, "solves": self.solves,
                "solve_s": round(self.solve_s, 4), "optimal": self.optimal}


def evaluate(model: EdgeModel, obj: Objective, states) -> GaitEvaluation:
    """Score any cycle (e.g. a reference gait) with the same cost and constraints as the synthesis."""
    states = [int(s) for s in states]
    if len(set(states)) != len(states) or len(states) < 2:
        raise SynthesisError(f"gait {states} is not a simple cycle of >= 2 distinct states")
    edges = cycle_edges(states)
    c = cost_vector(model, obj)
    lin = model.mean[edges].sum(axis=0)
    if obj.kind == "translation":
        var = float((model.cov[edges, 0, 0] + model.cov[edges, 1, 1]).sum())
    else:
        var = float(model.cov[edges, 2, 2].sum())
    violations = []
    if obj.kind == "translation":
        if abs(math.degrees(lin[2])) > obj.eps + 1e-9:
            violations.append(f"|total rotation| {abs(math.degrees(lin[2])):.2f} deg > eps {obj.eps:g} deg")
    else:
        for axis, v in zip("xy", lin[:2]):
            if abs(v) > obj.eps + 1e-9:
                violations.append(f"|total {axis}| {abs(v):.3f} cm > eps {obj.eps:g} cm")
    if not obj.min_length <= len(states) <= obj.max_length:
        violations.append(f"length {len(states)} outside {obj.min_length}..{obj.max_length}")
    return GaitEvaluation(states=states, cost=float(c[edges].sum()), linear_motion=lin.tolist(),
                          exact_motion=model.chain(states).tolist(), variance=var, length=len(states),
                          feasible=not violations, violations=violations)


def synthesize(model: EdgeModel, obj: Objective, max_cuts: int = 500, time_limit_s: float = 60.0,
               exclude=()) -> SynthesisResult:
    """The optimal simple cycle for ``obj`` (eq. (2)-(3)), with lazy subtour elimination.

    ``exclude``: cycles (state lists) the answer must not be.
    """
    A_kind, lb_kind, ub_kind = _with_exclusions(*_motion_rows(model, obj), exclude)
    return _solve(cost_vector(model, obj), A_kind, lb_kind, ub_kind, model, obj, max_cuts, time_limit_s,
                  what=obj.describe())


def _with_exclusions(A, lb, ub, exclude, perm=None):
    """Append one no-good row per excluded cycle: it may use at most len-1 of its edges."""
    rows, lbs, ubs = [A], [lb], [ub]
    for cyc in exclude:
        row = np.zeros(N_EDGES)
        row[cycle_edges(list(cyc))] = 1.0
        rows.append((row if perm is None else row[perm])[None, :])
        lbs.append([-np.inf])
        ubs.append([len(cyc) - 1.0])
    return np.vstack(rows), np.concatenate([np.asarray(x, float) for x in lbs]), \
        np.concatenate([np.asarray(x, float) for x in ubs])


def same_cycle(a, b) -> bool:
    """True if two state lists are the same cycle (up to where it starts)."""
    a, b = list(a), list(b)
    return len(a) == len(b) and any(a[i:] + a[:i] == b for i in range(len(a)))


def shift_symmetric(states) -> bool:
    """True if some limb shift by 1..3 maps the cycle onto itself (its T1..T4 would not all differ)."""
    return any(same_cycle(permute_gait(states, k), states) for k in (1, 2, 3))


def _solve(c, A_kind, lb_kind, ub_kind, model, obj, max_cuts, time_limit_s, what) -> SynthesisResult:
    B, B_in = incidence()
    rows = [B, B_in, np.ones((1, N_EDGES)), A_kind]
    lbs = [np.zeros(N_STATES), np.full(N_STATES, -np.inf), [obj.min_length], lb_kind]
    ubs = [np.zeros(N_STATES), np.ones(N_STATES), [obj.max_length], ub_kind]
    cuts: list[np.ndarray] = []
    rejected = []
    t0 = time.perf_counter()
    solves = 0
    while True:
        A = np.vstack(rows + ([np.array(cuts)] if cuts else []))
        lb = np.concatenate([np.asarray(x, float) for x in lbs] + [np.full(len(cuts), -1.0)])
        ub = np.concatenate([np.asarray(x, float) for x in ubs] + [np.full(len(cuts), np.inf)])
        remaining = time_limit_s - (time.perf_counter() - t0)
        if remaining <= 0:
            raise SynthesisError(f"{what}: no single cycle within {time_limit_s:g} s ({len(cuts)} lazy cuts)")
        res = milp(c, integrality=np.ones(N_EDGES), bounds=(0, 1),
                   constraints=LinearConstraint(A, lb, ub), options={"time_limit": remaining})
        solves += 1
        if res.status == 2:
            hint = "--eps-theta" if obj.kind == "translation" else "--eps-p"
            raise SynthesisError(f"no simple cycle satisfies {what}, length {obj.min_length}..{obj.max_length}"
                                 f"{f' (after {len(cuts)} lazy cuts)' if cuts else ''}: infeasible; "
                                 f"loosen eps ({hint}) or widen the length range")
        if res.x is None:
            raise SynthesisError(f"{what}: HiGHS stopped without a solution ({res.message})")
        cycles = split_cycles(np.round(res.x))
        if len(cycles) == 1:
            break
        if len(cuts) >= max_cuts:
            raise SynthesisError(f"{what}: still {len(cycles)} cycles after {max_cuts} lazy cuts")
        rejected.append(cycles)
        for i, cyc in enumerate(cycles):
            cuts.append(_subtour_cut(cyc, cycles[(i + 1) % len(cycles)], B_in))
    elapsed = time.perf_counter() - t0
    ev = evaluate(model, obj, canonical_cycle(cycles[0]))
    return SynthesisResult(ev, obj, cuts=len(cuts), solves=solves, solve_s=elapsed, rejected=rejected,
                           optimal=res.status == 0)


# ---- limb permutations ---------------------------------------------------------------------

def shift_limbs(state: int, k: int = 1) -> int:
    """The state with limb i's curl moved to limb i+k (mod 4); limb0 is the most significant bit.

    With limb0 as the MSB this is a right rotation of the 4-bit number: 0b0010 -> 0b0001.
    """
    k %= 4
    return ((state >> k) | (state << (4 - k))) & 0xF


def permute_gait(states, k: int) -> list[int]:
    return [shift_limbs(s, k) for s in states]


def limb_shift_between(a, b) -> int | None:
    """k such that permute_gait(a, k) == b, or None if b is no limb permutation of a."""
    for k in range(4):
        if permute_gait(a, k) == list(b):
            return k
    return None


def permute_edge(edge: int, k: int) -> int:
    """The edge between the limb-shifted from- and to-states."""
    f, t = edge_states(edge)
    return edge_index(shift_limbs(f, k), shift_limbs(t, k))


def _permuted_columns(k: int) -> np.ndarray:
    """perm[e] = permute_edge(e, k): the edge that T_{k+1} uses where T1 uses e."""
    return np.array([permute_edge(e, k) for e in range(N_EDGES)])


def synthesize_family(model: EdgeModel, obj: Objective, max_cuts: int = 500,
                      time_limit_s: float = 60.0, exclude=()) -> SynthesisResult:
    """T1 chosen so that T1..T4 (its limb shifts by 0..3) are best *together*.

    Shift k of a gait moves (ideally) along direction_deg + 90 k; its cost with that direction
    is linear in T1's z (the shift only relabels edges), so the sum over k is one linear cost and
    each shift's rotation constraint is one more row. On a robot that is not symmetric this
    trades a little of T1's cost for permutations that still satisfy the constraints.
    """
    if obj.kind != "translation":
        raise SynthesisError("only translation gaits have a family of limb permutations")
    perms = [_permuted_columns(k) for k in range(4)]
    c = np.zeros(N_EDGES)
    kind_rows, kind_lb, kind_ub = [], [], []
    for k, perm in enumerate(perms):
        ok = Objective(**{**asdict(obj), "direction_deg": obj.direction_deg + 90.0 * k})
        c += cost_vector(model, ok)[perm]
        A, lb, ub = _motion_rows(model, ok)
        kind_rows.append(A[:, perm])
        kind_lb.append(lb)
        kind_ub.append(ub)
    A, lb, ub = _with_exclusions(np.vstack(kind_rows), np.concatenate(kind_lb), np.concatenate(kind_ub), exclude)
    what = f"family T1..T4 of {obj.describe()}"
    if exclude:
        what += f" (excluding {len(exclude)} cycle(s) that a limb shift maps onto themselves)"
    return _solve(c, A, lb, ub, model, obj, max_cuts, time_limit_s, what=what)


def synthesize_best_rate(model: EdgeModel, obj: Objective, family: bool = False, tol: float = 1e-9,
                         max_iter: int = 30, exclude=()) -> SynthesisResult:
    """The cycle with the best reward *per transition* (per 450 ms), by Dinkelbach's method.

    Eq. (2)'s cost is per cycle, so with a small length penalty gamma a long cycle wins even if
    it is slower per second. Maximising the ratio r(z) = (alpha reward - beta variance) z / 1 z
    over the same constraints is a sequence of eq. (2) problems with gamma = lambda: solve with
    lambda_k, set lambda_{k+1} = r(z_k); it stops when the best (alpha reward - beta variance -
    lambda) z is 0, i.e. no cycle beats rate lambda. ``obj.gamma`` is ignored; the result's
    objective carries the optimal lambda as gamma, and ``solves``/``cuts`` add up all rounds.
    """
    solve = synthesize_family if family else synthesize
    lam, cuts, solves, t = 0.0, 0, 0, 0.0
    for it in range(max_iter):
        res = solve(model, replace(obj, gamma=lam), exclude=exclude)
        cuts, solves, t = cuts + res.cuts, solves + res.solves, t + res.solve_s
        n = res.evaluation.length
        # cost = -(gain z) + lam * n, so the cycle's gain per transition is lam - cost / n
        value = -res.evaluation.cost                   # max (gain - lam) z
        rate = lam + value / n
        # After the first round lam is the rate of a feasible cycle, so value >= 0; value == 0
        # means no cycle beats it. (The first round, lam = 0, may be negative: keep going.)
        if it > 0 and value <= tol * max(1.0, abs(lam)) * n:
            break
        lam = rate
    else:
        raise SynthesisError(f"{obj.describe()}: best-rate iteration did not converge in {max_iter} rounds")
    return replace(res, cuts=cuts, solves=solves, solve_s=t)
