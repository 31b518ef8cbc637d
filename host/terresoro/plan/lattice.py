"""The rotate-then-translate gait lattice (Sec. III-C): every successor of an expansion pose.

One successor is the pair (R for n_R cycles, then T_i for n_T cycles) with n_R = 0..N_R and
n_T = 1..N_T. All successors of a pose are the same rigid motions in the pose's body frame, so
they are tabulated once (exact SE(2) composition, closed form for n cycles of one gait) and an
expansion only transforms the table by the expansion pose and looks the points up in the c-space.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from terresoro import se2
from terresoro.gaitlib import Gait, GaitLibrary

from .spread import compose_cov, directional_var, to_rad_cov


class LatticeError(ValueError):
    """A gait library the lattice cannot be built from."""


def choose_gaits(library: GaitLibrary) -> tuple[Gait, list[Gait]]:
    """R = the rotation gait of largest |omega|; the translation gaits in library order."""
    where = library.path or library.name
    rotations = [g for g in library.by_kind("rotation") if g.dtheta_deg != 0.0]
    translations = library.by_kind("translation")
    if not rotations:
        raise LatticeError(f"gait library {where}: needs a rotation gait that turns (dtheta_deg != 0)")
    if not translations:
        raise LatticeError(f"gait library {where}: needs at least one translation gait")
    rot = max(rotations, key=lambda g: abs(g.dtheta_deg) / g.period_s)
    return rot, translations


# N_R's bound: the lattice's spread tables grow as N_R^2 (3.5 GB for one of them at N_R = 3600,
# the learned R of a robot that cannot move, 0.025 deg a cycle), and a gait that turns less
# than 0.75 deg a cycle would take over MAX_ROTATION_CYCLES cycles for a quarter turn. The
# slowest R of a library here, the sim robot's 2.6 deg a cycle, has N_R = 34. Beyond the
# bound a successor turns less than a quarter turn; the search chains successors for more.
MAX_ROTATION_CYCLES = 120


def max_rotation_cycles(rot: Gait) -> int:
    """N_R: the most cycles with |omega_R| * N_R below pi/2 (strictly), whatever the sign, and
    at most MAX_ROTATION_CYCLES."""
    return min(MAX_ROTATION_CYCLES, max(0, math.ceil(90.0 / abs(rot.dtheta_deg)) - 1))


@dataclass
class Lattice:
    rot: Gait
    trans: list[Gait]
    n_r: int                    # N_R
    n_t: int                    # N_T
    end: np.ndarray             # (N_R+1, d, N_T, 3) successor end poses, body frame
    rot_samples: np.ndarray     # (N_R, s, 2) points checked along each rotation cycle
    trans_samples: np.ndarray   # (N_R+1, d, N_T, s, 2) points along each translation cycle
    cycles: np.ndarray          # (N_R+1, d, N_T) gait cycles of the successor
    duration_s: np.ndarray      # (N_R+1, d, N_T)
    length_cm: np.ndarray       # (N_R+1, d, N_T) path length (sum of per-cycle chords)
    max_step_cm: float          # most displacement of any single cycle
    # Spread (cm, rad) in the expansion's body frame, from the gaits' per-cycle covariances:
    end_cov: np.ndarray         # (N_R+1, d, N_T, 3, 3) of each successor's end pose
    rot_cov: np.ndarray         # (N_R, 3, 3) after each rotation cycle (its samples use it)
    trans_cov: np.ndarray       # (N_R+1, d, N_T, 3, 3) after each translation cycle
    switches: np.ndarray        # (N_R+1, d, N_T) gait switches inside the successor (R -> T)
    spread: "SpreadTables | None" = None   # the same spread per growth budget (chance check)

    @property
    def flat_samples(self) -> np.ndarray:
        """All sample points, rotation ones first, as one (P, 2) array (cached)."""
        if not hasattr(self, "_flat"):
            self._flat = np.concatenate([self.rot_samples.reshape(-1, 2),
                                         self.trans_samples.reshape(-1, 2)])
        return self._flat

    @property
    def shape(self):
        return self.cycles.shape


@dataclass
class SpreadTables:
    """The successors' own spread when it may grow for only b more cycles (b = 0..B), then holds.

    A plan's spread grows for ``spread_horizon_cycles`` cycles from its start and then holds
    (spread.propagate), so a node of age a has budget b = horizon - a: along a successor, a
    sample in chain cycle j (rotation cycles first, then translation cycles) has the spread of
    chain cycle e = min(j, b). Past the budget (j > b) it is the whole spread at cycle b, so
    the node's spread is carried to the chain's pose at cycle b, not to the sample. Per budget
    b, for every flat sample (``Lattice.flat_samples`` order) and every successor end:

      off[b]      (P, 2)   body-frame point the node's spread is carried to (J(v), spread.py)
      norm[b]     (P,)     |off|
      cov[b]      (P, 3)   the successor's own xy spread there, body frame: (xx, xy, yy)
      lam[b]      (P,)     its largest eigenvalue (for the cheap bound in successors_chance)
      end_off[b], end_cov[b]: the same at each successor's end, (K+1, d, N_T, 3) / (..., 3, 3)

    b = 0 is not tabulated (the spread is the node's, the same at every sample); budgets past
    the longest successor (N_R + N_T cycles) are that one.
    """
    off: np.ndarray
    norm: np.ndarray
    cov: np.ndarray
    lam: np.ndarray
    end_off: np.ndarray
    end_cov: np.ndarray

    @property
    def max_budget(self) -> int:
        return len(self.off) - 1

    def at(self, budget: int) -> int:
        return min(int(budget), self.max_budget)


def _budget_row(tab: SpreadTables | None, budget: int) -> int:
    """The SpreadTables row for a node's growth budget; 0: the spread holds at the node's
    (no budget left, or nothing tabulated)."""
    return 0 if budget <= 0 or tab is None or tab.max_budget == 0 else tab.at(budget)


def _spread_tables(rot_poses, rot_cov_full, full, trans_cov, rot_samples, trans_samples,
                   horizon: int) -> SpreadTables:
    """Tabulate SpreadTables for budgets 1..min(horizon, N_R + N_T) (vectorised)."""
    n_r = rot_poses.shape[0] - 1
    _, d, n_t1, _ = full.shape
    n_t = n_t1 - 1
    n_s = rot_samples.shape[1]
    # The chain of successor (k, i): cycle j <= k is R's j-th, j > k is T_i's (j - k)-th.
    jmax = n_r + n_t
    j = np.arange(jmax + 1)
    k = np.arange(n_r + 1)[:, None]
    in_rot = j[None, :] <= k                                          # (K+1, J+1)
    ti = np.clip(j[None, :] - k, 0, n_t)                              # T cycle index
    tc = np.concatenate([rot_cov_full[:, None, None].repeat(d, axis=1), trans_cov], axis=2)
    kk = np.broadcast_to(k, in_rot.shape)
    chain_pose = np.where(in_rot[:, None, :, None], rot_poses[np.minimum(j, n_r)][None, None],
                          full[kk[:, None, :], np.arange(d)[None, :, None], ti[:, None, :]])
    chain_cov = np.where(in_rot[:, None, :, None, None],
                         rot_cov_full[np.minimum(j, n_r)][None, None],
                         tc[kk[:, None, :], np.arange(d)[None, :, None], ti[:, None, :]])
    # chain cycle of every sample: rotation samples (K, s), translation samples (K+1, d, N_T, s)
    rj = np.repeat(np.arange(1, n_r + 1), n_s)
    tj = np.broadcast_to((np.arange(n_r + 1)[:, None, None] + np.arange(1, n_t + 1))[..., None],
                         trans_samples.shape[:4]).reshape(-1)
    tk = np.broadcast_to(np.arange(n_r + 1)[:, None, None, None], trans_samples.shape[:4]).reshape(-1)
    tidx = np.broadcast_to(np.arange(d)[None, :, None, None], trans_samples.shape[:4]).reshape(-1)
    own_pts = np.concatenate([rot_samples.reshape(-1, 2), trans_samples.reshape(-1, 2)])
    own_cov = np.concatenate([np.repeat(rot_cov_full[1:], n_s, axis=0),
                              np.repeat(trans_cov.reshape(-1, 3, 3), n_s, axis=0)])
    sj = np.concatenate([rj, tj])
    sk = np.concatenate([np.full(len(rj), n_r), tk])      # rotation samples: any k >= r works
    si = np.concatenate([np.zeros(len(rj), dtype=int), tidx])
    ek = np.broadcast_to(np.arange(n_r + 1)[:, None, None], full[:, :, 1:, 0].shape)
    ei = np.broadcast_to(np.arange(d)[None, :, None], ek.shape)
    ejj = ek + np.arange(1, n_t + 1)[None, None, :]
    nb = max(0, min(int(horizon), jmax))
    P = len(own_pts)
    off = np.zeros((nb + 1, P, 2))
    cov = np.zeros((nb + 1, P, 3))
    end_off = np.zeros((nb + 1,) + full[:, :, 1:].shape)
    end_cov = np.zeros((nb + 1,) + trans_cov.shape)
    def xy3(c):                      # the xy block as (xx, xy, yy)
        return np.stack([c[..., 0, 0], c[..., 0, 1], c[..., 1, 1]], axis=-1)
    chain_xy, own_xy = xy3(chain_cov), xy3(own_cov)
    for b in range(1, nb + 1):
        e = np.minimum(sj, b)
        past = (sj > b)[:, None]
        cov[b] = np.where(past, chain_xy[sk, si, e], own_xy)
        off[b] = np.where(past, chain_pose[sk, si, e, :2], own_pts)
        ee = np.minimum(ejj, b)
        end_off[b] = chain_pose[ek, ei, ee]
        end_cov[b] = chain_cov[ek, ei, ee]
    lam = 0.5 * (cov[..., 0] + cov[..., 2]) + np.sqrt(0.25 * (cov[..., 0] - cov[..., 2]) ** 2
                                                      + cov[..., 1] ** 2)
    return SpreadTables(off, np.hypot(off[..., 0], off[..., 1]), cov, lam, end_off, end_cov)


def _interpolate(a: np.ndarray, b: np.ndarray, s: int) -> np.ndarray:
    """s points from a (exclusive) to b (inclusive) along the straight segment; xy only."""
    t = (np.arange(1, s + 1) / s)[:, None]
    return a[..., None, :2] + t * (b[..., None, :2] - a[..., None, :2])


def build_lattice(library: GaitLibrary, n_t: int, sample_cm: float,
                  spread_horizon: int | None = None, prev_state: int | None = None) -> Lattice:
    """Tabulate the successors; collision samples no more than sample_cm apart along a cycle.

    ``spread_horizon``: also tabulate the spread per growth budget up to it (SpreadTables).
    ``prev_state``: the curl state the robot is in at the expansion (the last state of the gait
    before; None: unknown). A pair's first R cycle is entered from it, and its T's first cycle
    from R's last state (or from it when n_R = 0): each moves as ``Gait.cycle_from`` says."""
    rot, trans = choose_gaits(library)
    n_r = max_rotation_cycles(rot)
    d = len(trans)

    # The motion and spread of every cycle: R's j-th (the first one entered from prev_state);
    # T_i's j-th after no rotation (v = 0: entered from prev_state) or after some (v = 1).
    rot_cycles = [rot.cycle_from(prev_state if j == 0 else rot.states[-1]) for j in range(n_r)]
    rot_mot = np.array([m for m, _ in rot_cycles]).reshape(-1, 3)
    rot_q = np.array([to_rad_cov(c) for _, c in rot_cycles]).reshape(-1, 3, 3)
    t_mot = np.empty((2, d, n_t, 3))
    t_q = np.empty((2, d, n_t, 3, 3))
    for i, g in enumerate(trans):
        for v, first in enumerate((prev_state, rot.states[-1])):
            for j in range(n_t):
                m, c = g.cycle_from(first if j == 0 else g.states[-1])
                t_mot[v, i, j], t_q[v, i, j] = m, to_rad_cov(c)
    rot_poses = np.zeros((n_r + 1, 3))
    for j in range(n_r):
        rot_poses[j + 1] = se2.compose(rot_poses[j], rot_mot[j])
    t_poses = np.zeros((2, d, n_t + 1, 3))
    for j in range(n_t):
        t_poses[:, :, j + 1] = se2.compose(t_poses[:, :, j], t_mot[:, :, j])
    variant = (np.arange(n_r + 1) > 0).astype(int)          # (K+1,): which T chain follows R^k
    max_step = float(max(np.hypot(rot_mot[:, 0], rot_mot[:, 1]).max(initial=0.0),
                         np.hypot(t_mot[..., 0], t_mot[..., 1]).max()))
    s = max(1, math.ceil(max_step / sample_cm))

    # Translation poses after the rotation prefix: compose(rot[k], t[v(k)][i][m]).
    full = se2.compose(rot_poses[:, None, None, :], t_poses[variant])          # (K+1, d, N_T+1, 3)
    end = full[:, :, 1:, :]
    trans_samples = _interpolate(full[:, :, :-1, :], full[:, :, 1:, :], s)     # (K+1, d, N_T, s, 2)
    rot_samples = _interpolate(rot_poses[:-1], rot_poses[1:], s)               # (K, s, 2)

    k = np.arange(n_r + 1)[:, None, None]
    m = np.arange(1, n_t + 1)[None, None, :]
    cycles = np.broadcast_to(k + m, (n_r + 1, d, n_t)).astype(int)
    periods = np.array([g.period_s for g in trans])[None, :, None]
    duration = k * rot.period_s + m * periods
    rot_len = np.concatenate([[0.0], np.cumsum(np.hypot(rot_mot[:, 0], rot_mot[:, 1]))])       # (K+1,)
    t_len = np.cumsum(np.hypot(t_mot[..., 0], t_mot[..., 1]), axis=-1)                       # (2, d, N_T)
    length = rot_len[:, None, None] + t_len[variant]

    # Spread: R's cycles chained, then each T's cycles after every rotation prefix.
    rot_cov = np.zeros((n_r + 1, 3, 3))
    for j in range(n_r):
        _, rot_cov[j + 1] = compose_cov(rot_poses[j], rot_cov[j], rot_mot[j], rot_q[j])
    trans_cov = np.zeros((n_r + 1, d, n_t, 3, 3))
    for i in range(d):
        cov = rot_cov.copy()
        for j in range(n_t):
            _, cov = compose_cov(full[:, i, j, :], cov, t_mot[variant, i, j], t_q[variant, i, j])
            trans_cov[:, i, j] = cov
    switches = np.broadcast_to((k > 0).astype(float), cycles.shape).copy()
    spread = None
    if spread_horizon is not None:
        spread = _spread_tables(rot_poses, rot_cov, full, trans_cov, rot_samples, trans_samples,
                                spread_horizon)
    return Lattice(rot, trans, n_r, n_t, end, rot_samples, trans_samples, cycles,
                   np.broadcast_to(duration, cycles.shape).copy(),
                   np.broadcast_to(length, cycles.shape).copy(), max_step,
                   trans_cov.copy(), rot_cov[1:], trans_cov, switches, spread)


def successors(lattice: Lattice, pose, occupied_at):
    """End poses (world) of all successors of pose, and which of them are collision-free.

    occupied_at(x, y) is the vectorised c-space test. A successor is free when every sample
    of its rotation prefix and of its translation run, up to its end, is free.
    """
    c, s = math.cos(pose[2]), math.sin(pose[2])
    pts = lattice.flat_samples                      # rotation samples, then translation ones
    hit = occupied_at(pose[0] + c * pts[:, 0] - s * pts[:, 1],
                      pose[1] + s * pts[:, 0] + c * pts[:, 1])
    return _ends_and_free(lattice, pose, hit)


def _ends_and_free(lattice: Lattice, pose, hit):
    """End poses (world) of every successor of pose, and which are free, from ``hit`` (per
    sample of lattice.flat_samples: rotation samples, then translation ones): a successor is
    free when no sample of its rotation prefix and of its translation run, up to its end, hits."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    n_rot = lattice.rot_samples.shape[0] * lattice.rot_samples.shape[1]
    rot_hit = hit[:n_rot].reshape(lattice.rot_samples.shape[:2]).any(axis=1)
    t_hit = hit[n_rot:].reshape(lattice.trans_samples.shape[:4]).any(axis=-1)
    rot_ok = np.concatenate([[True], np.cumprod(~rot_hit).astype(bool)])          # (K+1,)
    t_ok = np.cumprod(~t_hit, axis=-1).astype(bool)                               # (K+1, d, N_T)
    ok = t_ok & rot_ok[:, None, None]
    e = lattice.end
    end = np.empty_like(e)
    end[..., 0] = pose[0] + c * e[..., 0] - s * e[..., 1]
    end[..., 1] = pose[1] + s * e[..., 0] + c * e[..., 1]
    end[..., 2] = se2.wrap_angle(pose[2] + e[..., 2])
    return end, ok


def successors_chance(lattice: Lattice, pose, cov, budget: int, costmap, touch_cm: float,
                      z: float, floor_cm=None):
    """End poses, and which successors satisfy the chance constraint.

    A sample passes when the footprint's clearance there, c = d - touch_cm (d the distance
    field of ``costmap``), is at least z sigma, sigma the spread towards the obstacle
    (spread.directional_var); a successor passes when every sample of its rotation prefix and
    its translation run up to its end passes. ``budget``: cycles the spread may still grow
    (SpreadTables; 0: it holds at ``cov``, the plan is past its spread horizon).
    ``floor_cm``: the escape of a start that is already closer than that: a sample also
    passes when its clearance is at least floor_cm.

    Cost: most samples are far from any obstacle. A cheap upper bound of each sample's
    variance (below) clears them from the distance alone; the exact directional variance,
    which needs the gradient and the sample's full spread, is computed for the rest only. The
    bound never passes a sample the exact test fails, so the result is the exact test's.
    """
    c, s = math.cos(pose[2]), math.sin(pose[2])
    pts = lattice.flat_samples
    flat = costmap.flat_index(pose[0] + c * pts[:, 0] - s * pts[:, 1],
                              pose[1] + s * pts[:, 0] + c * pts[:, 1])
    clear = costmap.distance_flat[flat] - touch_cm
    cxx, cxy, cyy = cov[0, 0], cov[0, 1], cov[1, 1]
    lam_node = 0.5 * (cxx + cyy) + math.sqrt(0.25 * (cxx - cyy) ** 2 + cxy * cxy)
    tab = lattice.spread
    b = _budget_row(tab, budget)
    # Upper bound of any directional variance at a sample (1e-9: rounding of the unit gradient):
    # without growth the node's largest eigenvalue; with growth, along a unit n the spread is
    # Var(n.x + (n.u) theta) + n^T B n <= (sqrt(lam_node) + |v| sd_theta)^2 + lam(B), with v the
    # offset the node's heading spread acts over (|u| = |v|) and B the successor's own spread.
    if b:
        bound = (math.sqrt(lam_node) + tab.norm[b] * math.sqrt(max(cov[2, 2], 0.0))) ** 2 + tab.lam[b]
    else:
        bound = lam_node
    zz = z * z
    cand = np.flatnonzero(clear * np.abs(clear) < zz * (1.0 + 1e-9) * bound)
    hit = np.zeros(len(pts), dtype=bool)
    if len(cand):
        cl = clear[cand]
        grad = costmap.gradient_flat[flat[cand]]
        if b:
            off = tab.off[b][cand]
            vx = c * off[:, 0] - s * off[:, 1]
            vy = s * off[:, 0] + c * off[:, 1]
            ux, uy = -vy, vx
            bc = tab.cov[b][cand]
            ba, bb, bd = bc[:, 0], bc[:, 1], bc[:, 2]
            # J cov J^T (xy block) + R B R^T, written out (spread.compose_cov)
            sxy = np.empty((len(cand), 2, 2))
            sxy[:, 0, 0] = (cxx + 2 * ux * cov[0, 2] + ux * ux * cov[2, 2]
                            + c * c * ba - 2 * c * s * bb + s * s * bd)
            sxy[:, 0, 1] = sxy[:, 1, 0] = (cxy + ux * cov[1, 2] + uy * cov[0, 2] + ux * uy * cov[2, 2]
                                           + c * s * (ba - bd) + (c * c - s * s) * bb)
            sxy[:, 1, 1] = (cyy + 2 * uy * cov[1, 2] + uy * uy * cov[2, 2]
                            + s * s * ba + 2 * c * s * bb + c * c * bd)
        else:
            sxy = cov[:2, :2]
        h = cl * np.abs(cl) < zz * directional_var(sxy, grad)
        if floor_cm is not None:
            h &= cl < floor_cm
        hit[cand] = h
    return _ends_and_free(lattice, pose, hit)


def child_spread(lattice: Lattice, pose, cov, budget: int, idx):
    """World-frame spread (n, 3, 3) at the ends of the successors idx = (k, i, m) arrays of a
    node with spread ``cov`` and growth ``budget`` (as in successors_chance)."""
    tab = lattice.spread
    n = len(idx[0])
    b = _budget_row(tab, budget)
    if not b:
        return np.broadcast_to(cov, (n, 3, 3))
    _, out = compose_cov(pose, cov, tab.end_off[b][idx], tab.end_cov[b][idx])
    return out
