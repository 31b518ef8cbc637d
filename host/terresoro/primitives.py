"""Motion primitives of the 16-state curl graph: the CSV table, edge numbering, per-edge model.

The robot's state is a 4-bit number (limb0 = most significant bit, 1 = curled). Every ordered
pair of distinct states is an edge of the complete digraph, 240 in all, numbered row-major over
(from, to) with to != from: ``edge = 15*from + (to if to < from else to - 1)``.

A *primitives table* holds measured transitions (one row per trial and edge) in the format of
``data/primitives/*.csv``: the body-frame motion (dx_cm, dy_cm, dtheta_rad) of one transition,
expressed in the frame of the pose before it. An :class:`EdgeModel` is what is learned from one
or more tables: the mean (3,) and covariance (3x3) of that motion per edge, over trials.

This module sits below the ground floors (it imports only ``terresoro.se2``), so the
simulator's truth model and gait synthesis share one definition.
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from terresoro import se2
from terresoro.docfile import read_json
from terresoro.outfile import atomic_write

N_STATES = 16
N_EDGES = N_STATES * (N_STATES - 1)   # 240
# Each state lasts this long from the start of its transition: the firmware's TSR_TRANSITION_MS
# (firmware/core/config.h; a test checks they agree). A gait cycle of n states lasts n times this.
TRANSITION_MS = 450
# Bounds on one row's motion. The measured transitions move the 22 cm body at most 3.3 cm and
# 0.28 rad (terresoro-exp2.csv); a row beyond these is in another unit (mm, pixels, degrees),
# and 1e300 overflowed the covariances to inf with only numpy's warnings to say so.
MAX_TRANSITION_CM = 50.0          # [cm] |dx_cm|, |dy_cm|
MAX_TRANSITION_RAD = math.pi      # [rad] |dtheta_rad|
COLUMNS = ("trial", "edge", "from_state", "to_state", "from_bits", "to_bits",
           "dx_cm", "dy_cm", "dtheta_rad")


class PrimitivesError(ValueError):
    """A primitives table or model that cannot be used; the message names the file and the field."""


def _check_state(s, name: str = "state") -> int:
    if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or not 0 <= int(s) < N_STATES:
        raise PrimitivesError(f"{name} must be an integer 0..{N_STATES - 1}, got {s!r}")
    return int(s)


def edge_index(from_state: int, to_state: int) -> int:
    """Edge number of the transition from_state -> to_state (0..239)."""
    f = _check_state(from_state, "from_state")
    t = _check_state(to_state, "to_state")
    if f == t:
        raise PrimitivesError(f"no edge from state {f} to itself")
    return 15 * f + (t if t < f else t - 1)


def edge_states(edge: int) -> tuple[int, int]:
    """(from_state, to_state) of an edge number, the inverse of :func:`edge_index`."""
    if isinstance(edge, bool) or not isinstance(edge, (int, np.integer)) or not 0 <= int(edge) < N_EDGES:
        raise PrimitivesError(f"edge must be an integer 0..{N_EDGES - 1}, got {edge!r}")
    f, r = divmod(int(edge), 15)
    return f, (r if r < f else r + 1)


def state_bits(state: int) -> str:
    """The 4-character bit string of a state, limb0 first: 2 -> '0010'."""
    return format(_check_state(state), "04b")


def cycle_edges(states: Sequence[int]) -> list[int]:
    """Edge numbers of the closed cycle s0 -> s1 -> ... -> s_{n-1} -> s0."""
    n = len(states)
    return [edge_index(states[i], states[(i + 1) % n]) for i in range(n)]


def path_edges(states: Sequence[int]) -> list[int]:
    """Edge numbers of the open state sequence s0 -> s1 -> ... -> s_{n-1}."""
    return [edge_index(a, b) for a, b in zip(states[:-1], states[1:])]


# ---- the table ---------------------------------------------------------------------------

@dataclass
class PrimitivesTable:
    """Measured transitions: parallel arrays, one entry per (trial, edge) row."""
    trial: np.ndarray          # (n,) int
    edge: np.ndarray           # (n,) int 0..239
    motion: np.ndarray         # (n, 3) float: dx_cm, dy_cm, dtheta_rad (body frame of from-state)
    comments: list[str] = field(default_factory=list)   # '#' header lines, without the '# '
    source: str = ""

    def __post_init__(self):
        self.trial = np.asarray(self.trial, dtype=int).reshape(-1)
        self.edge = np.asarray(self.edge, dtype=int).reshape(-1)
        self.motion = np.asarray(self.motion, dtype=float).reshape(-1, 3)
        n = len(self.trial)
        if len(self.edge) != n or len(self.motion) != n:
            raise PrimitivesError(f"{self.source or 'primitives table'}: trial, edge and motion "
                                  f"lengths differ ({n}, {len(self.edge)}, {len(self.motion)})")
        if n and (self.edge.min() < 0 or self.edge.max() >= N_EDGES):
            raise PrimitivesError(f"{self.source or 'primitives table'}: edge numbers must be 0..{N_EDGES - 1}")

    def __len__(self) -> int:
        return len(self.trial)

    @property
    def trials(self) -> list[int]:
        return sorted(set(self.trial.tolist()))

    @staticmethod
    def concat(tables: Iterable["PrimitivesTable"]) -> "PrimitivesTable":
        """Several tables as one. Trial numbers are renumbered so trials of different files stay apart."""
        tables = list(tables)
        if not tables:
            raise PrimitivesError("no primitives tables given")
        trials, offset = [], 0
        for t in tables:
            trials.append(t.trial - (t.trial.min() if len(t) else 0) + offset + 1)
            offset = int(trials[-1].max()) if len(t) else offset
        return PrimitivesTable(np.concatenate(trials), np.concatenate([t.edge for t in tables]),
                               np.concatenate([t.motion for t in tables]),
                               comments=[c for t in tables for c in t.comments],
                               source=" + ".join(t.source for t in tables if t.source))


def read_primitives(path: str | Path) -> PrimitivesTable:
    """Read a primitives CSV; every error names the file, the line and the column."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise PrimitivesError(f"{path}: primitives file not found") from None
    comments, body = [], []
    for lineno, line in enumerate(text.splitlines(), start=1):
        if line.startswith("#"):
            comments.append(line[1:].strip())
        elif line.strip():
            body.append((lineno, line))
    if not body:
        raise PrimitivesError(f"{path}: no header line with columns {','.join(COLUMNS)}")
    header = next(csv.reader([body[0][1]]))
    header = [h.strip() for h in header]
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise PrimitivesError(f"{path}: line {body[0][0]}: missing column(s) {', '.join(missing)}")
    col = {c: header.index(c) for c in COLUMNS}
    trial, edge, motion = [], [], []
    for lineno, line in body[1:]:
        row = next(csv.reader([line]))
        if len(row) < len(header):
            raise PrimitivesError(f"{path}: line {lineno}: expected {len(header)} fields, got {len(row)}")

        def get_int(c):
            try:
                return int(row[col[c]])
            except ValueError:
                raise PrimitivesError(f"{path}: line {lineno}: column '{c}' must be an integer, "
                                      f"got {row[col[c]]!r}") from None

        def get_float(c):
            try:
                v = float(row[col[c]])
            except ValueError:
                v = math.nan
            if not math.isfinite(v):
                raise PrimitivesError(f"{path}: line {lineno}: column '{c}' must be a finite number, "
                                      f"got {row[col[c]]!r}")
            return v

        t, e, f, to = get_int("trial"), get_int("edge"), get_int("from_state"), get_int("to_state")
        try:
            expected = edge_index(f, to)
        except PrimitivesError as exc:
            raise PrimitivesError(f"{path}: line {lineno}: {exc}") from None
        if e != expected:
            raise PrimitivesError(f"{path}: line {lineno}: column 'edge' is {e} but {f}->{to} is edge {expected}")
        for c, s in (("from_bits", f), ("to_bits", to)):
            if row[col[c]].strip() != state_bits(s):
                raise PrimitivesError(f"{path}: line {lineno}: column '{c}' is {row[col[c]]!r}, "
                                      f"state {s} is {state_bits(s)!r}")
        trial.append(t)
        edge.append(e)
        row_motion = (get_float("dx_cm"), get_float("dy_cm"), get_float("dtheta_rad"))
        for c, v, bound, unit in (("dx_cm", row_motion[0], MAX_TRANSITION_CM, "cm"),
                                  ("dy_cm", row_motion[1], MAX_TRANSITION_CM, "cm"),
                                  ("dtheta_rad", row_motion[2], MAX_TRANSITION_RAD, "rad")):
            if abs(v) > bound:
                raise PrimitivesError(f"{path}: line {lineno}: column '{c}' is {v:g}, beyond the"
                                      f" {bound:.4g} {unit} one transition can move (another unit?)")
        motion.append(row_motion)
    return PrimitivesTable(np.array(trial, dtype=int), np.array(edge, dtype=int),
                           np.array(motion, dtype=float).reshape(-1, 3), comments, str(path))


def read_many(paths: Iterable[str | Path]) -> PrimitivesTable:
    """Read and concatenate several primitives CSVs."""
    return PrimitivesTable.concat(read_primitives(p) for p in paths)


def write_primitives(path: str | Path, table: PrimitivesTable, comments: Iterable[str] | None = None) -> None:
    """Write a table in the format of data/primitives/*.csv (rows sorted by trial, then edge)."""
    comments = list(table.comments if comments is None else comments)
    order = np.lexsort((table.edge, table.trial))
    lines = [f"# {c}" for c in comments] + [",".join(COLUMNS)]
    for i in order:
        f, t = edge_states(int(table.edge[i]))
        dx, dy, dth = table.motion[i]
        lines.append(f"{table.trial[i]},{table.edge[i]},{f},{t},{state_bits(f)},{state_bits(t)},"
                     f"{dx:.6f},{dy:.6f},{dth:.6f}")
    atomic_write(path, "\n".join(lines) + "\n")


# ---- the learned model -------------------------------------------------------------------

@dataclass
class EdgeModel:
    """Per-edge Gaussian motion model over (dx_cm, dy_cm, dtheta_rad), body frame of the from-state."""
    mean: np.ndarray     # (240, 3)
    cov: np.ndarray      # (240, 3, 3), sample covariance over trials (ddof=1); 0 where < 2 trials
    count: np.ndarray    # (240,) trials per edge
    source: str = ""

    def __post_init__(self):
        self.mean = np.asarray(self.mean, dtype=float)
        self.cov = np.asarray(self.cov, dtype=float)
        self.count = np.asarray(self.count, dtype=int)
        if self.mean.shape != (N_EDGES, 3) or self.cov.shape != (N_EDGES, 3, 3) or self.count.shape != (N_EDGES,):
            raise PrimitivesError(f"EdgeModel needs mean (240,3), cov (240,3,3), count (240,); got "
                                  f"{self.mean.shape}, {self.cov.shape}, {self.count.shape}")

    def sample(self, edge, rng: np.random.Generator) -> np.ndarray:
        """One random motion of an edge (or an array of edges -> (n, 3)) from its Gaussian."""
        edges = np.atleast_1d(np.asarray(edge, dtype=int))
        # Cholesky of a covariance learned from few trials can fail on a near-singular matrix;
        # the symmetric square root from eigh is always defined for a PSD matrix.
        w, v = np.linalg.eigh(self.cov[edges])
        root = v * np.sqrt(np.clip(w, 0.0, None))[..., None, :]
        z = rng.standard_normal((len(edges), 3))
        out = self.mean[edges] + np.einsum("nij,nj->ni", root, z)
        return out[0] if np.ndim(edge) == 0 else out

    def chain(self, states: Sequence[int], closed: bool = True) -> np.ndarray:
        """Exact SE(2) composition of the mean motions along a state sequence.

        ``closed=True`` treats ``states`` as a cycle (adds the edge back to the first state);
        the result is the motion in the body frame of the pose at the first state.
        """
        edges = cycle_edges(states) if closed else path_edges(states)
        pose = np.zeros(3)
        for e in edges:
            pose = se2.compose(pose, self.mean[e])
        return pose

    def linear_sum(self, states: Sequence[int], closed: bool = True) -> np.ndarray:
        """Plain sum of the mean motions: the small-rotation approximation of :meth:`chain`."""
        edges = cycle_edges(states) if closed else path_edges(states)
        return self.mean[edges].sum(axis=0)


def learn(primitives: PrimitivesTable | Iterable[PrimitivesTable]) -> EdgeModel:
    """Per-edge mean and covariance over trials, from one or more primitives tables.

    Raises PrimitivesError if any edge has no measurement: a model with holes would let gait
    synthesis or the simulator invent motion for an edge nobody measured.
    """
    if not isinstance(primitives, PrimitivesTable):
        primitives = PrimitivesTable.concat(primitives)
    t = primitives
    mean = np.zeros((N_EDGES, 3))
    cov = np.zeros((N_EDGES, 3, 3))
    count = np.bincount(t.edge, minlength=N_EDGES)
    if (count == 0).any():
        missing = np.flatnonzero(count == 0)
        shown = ", ".join(f"{e} ({edge_states(int(e))[0]}->{edge_states(int(e))[1]})" for e in missing[:5])
        raise PrimitivesError(f"{t.source or 'primitives'}: {len(missing)} edge(s) have no measurement: "
                              f"{shown}{' ...' if len(missing) > 5 else ''}")
    for e in range(N_EDGES):
        m = t.motion[t.edge == e]
        mean[e] = m.mean(axis=0)
        if len(m) >= 2:
            cov[e] = np.cov(m, rowvar=False, ddof=1)
    return EdgeModel(mean, cov, count, source=t.source)


# ---- the model file ----------------------------------------------------------------------

MODEL_FORMAT = "terresoro-edge-model/1"


def model_to_json(model: EdgeModel) -> dict:
    edges = []
    for e in range(N_EDGES):
        f, t = edge_states(e)
        edges.append({"edge": e, "from_state": f, "to_state": t, "trials": int(model.count[e]),
                      "mean": [round(float(v), 6) for v in model.mean[e]],
                      "cov": [[round(float(v), 9) for v in row] for row in model.cov[e]]})
    return {"format": MODEL_FORMAT, "source": model.source,
            "units": "mean and cov over (dx_cm, dy_cm, dtheta_rad), body frame of the from-state; "
                     "cov is the sample covariance over trials (ddof=1)",
            "edges": edges}


def save_model(path: str | Path, model: EdgeModel) -> None:
    import json
    atomic_write(path, json.dumps(model_to_json(model), indent=1) + "\n")


def load_model(path: str | Path) -> EdgeModel:
    """Read a model file written by :func:`save_model`; errors name the file and the field."""
    path = Path(path)
    doc = read_json(path, "edge model file", PrimitivesError)
    if not isinstance(doc, dict) or doc.get("format") != MODEL_FORMAT:
        raise PrimitivesError(f"{path}: field 'format' must be {MODEL_FORMAT!r}")
    edges = doc.get("edges")
    if not isinstance(edges, list) or len(edges) != N_EDGES:
        raise PrimitivesError(f"{path}: field 'edges' must list all {N_EDGES} edges")
    mean, cov, count = np.zeros((N_EDGES, 3)), np.zeros((N_EDGES, 3, 3)), np.zeros(N_EDGES, dtype=int)
    for i, e in enumerate(edges):
        try:
            k = int(e["edge"])
            mean[k] = np.asarray(e["mean"], dtype=float).reshape(3)
            cov[k] = np.asarray(e["cov"], dtype=float).reshape(3, 3)
            count[k] = int(e["trials"])
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise PrimitivesError(f"{path}: field 'edges[{i}]' is malformed ({exc})") from None
    if not (np.isfinite(mean).all() and np.isfinite(cov).all()):
        raise PrimitivesError(f"{path}: field 'edges' holds a non-finite number")
    return EdgeModel(mean, cov, count, source=str(doc.get("source", path)))
