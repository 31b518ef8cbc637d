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


def max_rotation_cycles(rot: Gait) -> int:
    """N_R: the most cycles with |omega_R| * N_R below pi/2 (strictly), whatever the sign."""
    return max(0, math.ceil(90.0 / abs(rot.dtheta_deg)) - 1)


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


def _interpolate(a: np.ndarray, b: np.ndarray, s: int) -> np.ndarray:
    """s points from a (exclusive) to b (inclusive) along the straight segment; xy only."""
    t = (np.arange(1, s + 1) / s)[:, None]
    return a[..., None, :2] + t * (b[..., None, :2] - a[..., None, :2])


def build_lattice(library: GaitLibrary, n_t: int, sample_cm: float) -> Lattice:
    """Tabulate the successors; collision samples no more than sample_cm apart along a cycle."""
    rot, trans = choose_gaits(library)
    n_r = max_rotation_cycles(rot)
    d = len(trans)
    rot_poses = np.array([se2.power(rot.motion, k) for k in range(n_r + 1)])            # (K+1, 3)
    t_poses = np.array([[se2.power(g.motion, m) for m in range(n_t + 1)] for g in trans])  # (d, N_T+1, 3)
    max_step = max(math.hypot(g.dx_cm, g.dy_cm) for g in [rot, *trans])
    s = max(1, math.ceil(max_step / sample_cm))

    # Translation poses after the rotation prefix: compose(rot[k], t[i][m]).
    full = se2.compose(rot_poses[:, None, None, :], t_poses[None, :, :, :])   # (K+1, d, N_T+1, 3)
    end = full[:, :, 1:, :]
    trans_samples = _interpolate(full[:, :, :-1, :], full[:, :, 1:, :], s)     # (K+1, d, N_T, s, 2)
    rot_samples = _interpolate(rot_poses[:-1], rot_poses[1:], s)               # (K, s, 2)

    k = np.arange(n_r + 1)[:, None, None]
    m = np.arange(1, n_t + 1)[None, None, :]
    cycles = np.broadcast_to(k + m, (n_r + 1, d, n_t)).astype(int)
    periods = np.array([g.period_s for g in trans])[None, :, None]
    duration = k * rot.period_s + m * periods
    rot_len = math.hypot(rot.dx_cm, rot.dy_cm)
    t_len = np.array([math.hypot(g.dx_cm, g.dy_cm) for g in trans])[None, :, None]
    length = k * rot_len + m * t_len

    # Spread: R's cycles chained, then each T's cycles after every rotation prefix.
    def q(g):
        return np.zeros((3, 3)) if g.covariance is None else to_rad_cov(g.covariance)
    rot_cov = np.zeros((n_r + 1, 3, 3))
    for j in range(n_r):
        _, rot_cov[j + 1] = compose_cov(rot_poses[j], rot_cov[j], rot.motion, q(rot))
    trans_cov = np.zeros((n_r + 1, d, n_t, 3, 3))
    for i, g in enumerate(trans):
        cov = rot_cov.copy()
        for j in range(n_t):
            _, cov = compose_cov(full[:, i, j, :], cov, np.asarray(g.motion), q(g))
            trans_cov[:, i, j] = cov
    switches = np.broadcast_to((k > 0).astype(float), cycles.shape).copy()
    return Lattice(rot, trans, n_r, n_t, end, rot_samples, trans_samples, cycles,
                   np.broadcast_to(duration, cycles.shape).copy(),
                   np.broadcast_to(length, cycles.shape).copy(), max_step,
                   trans_cov.copy(), rot_cov[1:], trans_cov, switches)


def successors(lattice: Lattice, pose, occupied_at):
    """End poses (world) of all successors of pose, and which of them are collision-free.

    occupied_at(x, y) is the vectorised c-space test. A successor is free when every sample
    of its rotation prefix and of its translation run, up to its end, is free.
    """
    c, s = math.cos(pose[2]), math.sin(pose[2])
    pts = lattice.flat_samples                      # rotation samples, then translation ones
    hit = occupied_at(pose[0] + c * pts[:, 0] - s * pts[:, 1],
                      pose[1] + s * pts[:, 0] + c * pts[:, 1])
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


def _world_xy_cov(pose, cov, offsets, body_cov):
    """xy block of the world-frame covariance at points ``offsets`` (body frame of ``pose``,
    (..., 2)) reached with body-frame spread ``body_cov`` (..., 3, 3) from ``pose`` with ``cov``.

    First order: S = J cov J^T + R body_cov R^T with J = [[1, 0, -vy], [0, 1, vx], [0, 0, 1]],
    v the offset in the world frame (spread.compose_cov, written out for the xy block only)."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    vx = c * offsets[..., 0] - s * offsets[..., 1]
    vy = s * offsets[..., 0] + c * offsets[..., 1]
    ux, uy = -vy, vx
    a = cov[0, 0] + 2 * ux * cov[0, 2] + ux * ux * cov[2, 2]
    b = cov[0, 1] + ux * cov[1, 2] + uy * cov[0, 2] + ux * uy * cov[2, 2]
    d = cov[1, 1] + 2 * uy * cov[1, 2] + uy * uy * cov[2, 2]
    r = np.array([[c, -s], [s, c]])
    bw = r @ body_cov[..., :2, :2] @ r.T
    out = np.empty(np.broadcast_shapes(np.shape(a), bw.shape[:-2]) + (2, 2))
    out[..., 0, 0] = a + bw[..., 0, 0]
    out[..., 0, 1] = out[..., 1, 0] = b + bw[..., 0, 1]
    out[..., 1, 1] = d + bw[..., 1, 1]
    return out


def successors_chance(lattice: Lattice, pose, cov, grows: bool, clearance_at, z: float,
                      floor_cm=None):
    """End poses, which successors satisfy the chance constraint, and their end covariances.

    clearance_at(x, y) -> (d - r, unit gradient): the footprint's clearance at the points.
    A sample passes when its clearance is at least z sigma, sigma the spread towards the
    obstacle (spread.directional_var); a successor passes when every sample of its rotation
    prefix and its translation run up to its end passes. ``grows`` False: the spread holds at
    ``cov`` (the plan is past its spread horizon). ``floor_cm``: the escape of a start that
    is already closer than that: a sample also passes when its clearance is at least floor_cm.
    """
    c, s = math.cos(pose[2]), math.sin(pose[2])
    pts = lattice.flat_samples
    n_s = lattice.rot_samples.shape[1]
    if grows:
        body = np.concatenate([np.repeat(lattice.rot_cov, n_s, axis=0),
                               np.repeat(lattice.trans_cov.reshape(-1, 3, 3), n_s, axis=0)])
        sxy = _world_xy_cov(pose, cov, pts, body)
    else:
        sxy = cov[:2, :2]          # the same at every sample (broadcasts in directional_var)
    clear, grad = clearance_at(pose[0] + c * pts[:, 0] - s * pts[:, 1],
                               pose[1] + s * pts[:, 0] + c * pts[:, 1])
    var = directional_var(sxy, grad)
    hit = clear * np.abs(clear) < (z * z) * var
    if floor_cm is not None:
        hit &= clear < floor_cm
    n_rot = lattice.rot_samples.shape[0] * n_s
    rot_hit = hit[:n_rot].reshape(lattice.rot_samples.shape[:2]).any(axis=1)
    t_hit = hit[n_rot:].reshape(lattice.trans_samples.shape[:4]).any(axis=-1)
    rot_ok = np.concatenate([[True], np.cumprod(~rot_hit).astype(bool)])
    t_ok = np.cumprod(~t_hit, axis=-1).astype(bool)
    ok = t_ok & rot_ok[:, None, None]
    e = lattice.end
    end = np.empty_like(e)
    end[..., 0] = pose[0] + c * e[..., 0] - s * e[..., 1]
    end[..., 1] = pose[1] + s * e[..., 0] + c * e[..., 1]
    end[..., 2] = se2.wrap_angle(pose[2] + e[..., 2])
    return end, ok
