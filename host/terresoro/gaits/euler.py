"""Euler-cycle experiments: the circuit through all 240 edges, and cutting a pose track into primitives.

Learning the motion primitives means traversing every edge of the complete digraph on the 16 curl
states once and recording the motion of each transition (paper, Sec. II-B). Every state of the
complete digraph has in-degree = out-degree = 15, so an Eulerian circuit exists; Hierholzer's
algorithm finds one, and shuffling each state's out-edges (plus a random start) gives a different
edge order for each trial, as the paper's five trials had.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from terresoro import se2
from terresoro.primitives import N_EDGES, N_STATES, PrimitivesTable, path_edges


def euler_circuit(seed: int | None = None, start: int | None = None) -> list[int]:
    """A random Eulerian circuit of the complete digraph on 16 states: 241 states, first == last.

    ``seed`` fixes the shuffled edge order (and the start state unless ``start`` is given).
    """
    rng = np.random.default_rng(seed)
    if start is None:
        start = int(rng.integers(N_STATES))
    if not 0 <= start < N_STATES:
        raise ValueError(f"start state must be 0..{N_STATES - 1}, got {start}")
    # Each state's unused out-edges, in random order; popping from the end consumes them.
    unused = []
    for s in range(N_STATES):
        targets = [t for t in range(N_STATES) if t != s]
        rng.shuffle(targets)
        unused.append(targets)
    # Hierholzer, iterative: walk until stuck, then back up and splice in sub-circuits.
    stack, circuit = [start], []
    while stack:
        v = stack[-1]
        if unused[v]:
            stack.append(unused[v].pop())
        else:
            circuit.append(stack.pop())
    circuit.reverse()
    return circuit


def check_circuit(states: Sequence[int]) -> None:
    """Raise ValueError unless ``states`` is a closed walk using each of the 240 edges exactly once."""
    if len(states) != N_EDGES + 1 or states[0] != states[-1]:
        raise ValueError(f"an Euler circuit has {N_EDGES + 1} states with first == last; got "
                         f"{len(states)} states, first {states[0]}, last {states[-1]}")
    edges = path_edges(states)
    counts = np.bincount(edges, minlength=N_EDGES)
    if (counts != 1).any():
        raise ValueError(f"edges not used exactly once: {np.flatnonzero(counts != 1).tolist()[:10]}")


def cut_times_from_starts(start_times: Sequence[float], transition_s: float = 0.45) -> np.ndarray:
    """Cut times for a track from the start times of n transitions the firmware reported.

    The robot is at rest in state k when transition k starts; after the last transition it is at
    rest ``transition_s`` later. Returns n+1 times, one per state of the sequence.
    """
    t = np.asarray(start_times, dtype=float)
    return np.append(t, t[-1] + transition_s)


def poses_at(track_t: Sequence[float], track_poses: np.ndarray, times: Sequence[float]) -> np.ndarray:
    """Poses (x, y, theta) interpolated from a timestamped pose track at the given times.

    Angles are unwrapped before interpolating so a track crossing +-pi interpolates the short way.
    """
    track_t = np.asarray(track_t, dtype=float)
    track_poses = np.asarray(track_poses, dtype=float).reshape(-1, 3)
    times = np.asarray(times, dtype=float)
    if len(track_t) != len(track_poses) or len(track_t) < 2:
        raise ValueError(f"pose track needs >= 2 samples with one time each; got {len(track_t)} times "
                         f"and {len(track_poses)} poses")
    if np.any(np.diff(track_t) <= 0):
        raise ValueError("pose track times must be strictly increasing")
    if times.min() < track_t[0] or times.max() > track_t[-1]:
        raise ValueError(f"cut times {times.min():.3f}..{times.max():.3f} s fall outside the pose track "
                         f"{track_t[0]:.3f}..{track_t[-1]:.3f} s")
    th = np.unwrap(track_poses[:, 2])
    return np.stack([np.interp(times, track_t, track_poses[:, 0]),
                     np.interp(times, track_t, track_poses[:, 1]),
                     se2.wrap_angle(np.interp(times, track_t, th))], axis=-1)


def primitives_from_poses(states: Sequence[int], poses: np.ndarray, trial: int = 1) -> PrimitivesTable:
    """One primitives row per transition: the motion from poses[k] to poses[k+1] in the body frame of poses[k]."""
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    if len(poses) != len(states):
        raise ValueError(f"need one pose per state: {len(states)} states, {len(poses)} poses")
    edges = path_edges(states)
    motion = se2.between(poses[:-1], poses[1:])
    return PrimitivesTable(np.full(len(edges), trial), np.array(edges, dtype=int), motion)


def primitives_from_track(states: Sequence[int], cut_times: Sequence[float], track_t: Sequence[float],
                          track_poses: np.ndarray, trial: int = 1) -> PrimitivesTable:
    """Cut a pose track at the times the robot was at rest in each state and express each edge's motion
    in the body frame of its from-state.

    ``cut_times[k]`` is the time the robot was in ``states[k]`` (see :func:`cut_times_from_starts`).
    """
    if len(cut_times) != len(states):
        raise ValueError(f"need one cut time per state: {len(states)} states, {len(cut_times)} times")
    return primitives_from_poses(states, poses_at(track_t, track_poses, cut_times), trial)


def sample_tour_poses(model, states: Sequence[int], rng: np.random.Generator,
                      start_pose=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Poses along a state sequence when each transition's motion is drawn from an EdgeModel.

    A characterisation of the *model*, not of a robot: what the simulator's truth model would give
    with no camera noise. Used by tests and offline tools.
    """
    edges = path_edges(states)
    deltas = model.sample(np.array(edges, dtype=int), rng)
    poses = [np.asarray(start_pose, dtype=float)]
    for d in deltas:
        poses.append(se2.compose(poses[-1], d))
    return np.array(poses)

