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
    return Lattice(rot, trans, n_r, n_t, end, rot_samples, trans_samples, cycles,
                   np.broadcast_to(duration, cycles.shape).copy(),
                   np.broadcast_to(length, cycles.shape).copy(), max_step)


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
