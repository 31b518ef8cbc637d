"""The gait library file: load, validate, hash.

The gait library (JSON, format ``terresoro-gait-library/1``) is the single source from which the
firmware's gait table is generated and with which the host plans. The firmware and the host meet
only in ``proto/`` and in this file, so both compute the same *library hash* over what the
firmware carries (names and states, in file order) and the host refuses to plan against a
firmware that carries another library. The motions are the host's business only: two libraries
with the same gaits but other measured motions (the reference robot, the simulated one) share a
hash.

Hash (see docs/protocol.md): CRC-32 (zlib's, IEEE 802.3) of the bytes, for each gait in order,
``name (ASCII) 0x00 n_states state_0 ... state_{n-1}``.

This module sits below the ground floors (plan, link, localize) and imports none of them.
"""
from __future__ import annotations

import json
import math
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from terresoro.outfile import atomic_write

from .docfile import read_json

FORMAT = "terresoro-gait-library/1"
KINDS = ("rotation", "translation")
MAX_NAME_LEN = 8       # proto/terresoro.options: Step.gait max_size
MAX_STATES = 16        # a simple cycle visits each of the 16 states at most once
DEFAULT_LIBRARY = Path(__file__).resolve().parents[2] / "gaits" / "reference.json"


class GaitLibraryError(ValueError):
    """A gait library file that cannot be used; the message names the file and the field."""


@dataclass(frozen=True)
class Gait:
    name: str
    kind: str                      # "rotation" or "translation"
    states: tuple[int, ...]        # a simple cycle of curl states
    period_s: float                # one full cycle
    dx_cm: float                   # mean motion per cycle, body frame at the cycle's start
    dy_cm: float
    dtheta_deg: float
    covariance: np.ndarray | None  # 3x3 over (dx_cm, dy_cm, dtheta_deg), or None if unknown
    extra: dict = field(default_factory=dict, compare=False, repr=False)
    # The first cycle after a switch: entered from another state than the gait's own last one,
    # its first transition is another edge with another motion (R entered from rest, state 0,
    # turns 12.4 deg on the simulated robot against 3.3 deg a cycle after that). from_state ->
    # EntryMotion; a state missing here is taken to move like the gait's own cycle.
    entries: dict = field(default_factory=dict, compare=False, repr=False)
    # The switch cycles a run learned (GaitEstimator.library, ``--learn-out``), from_state ->
    # EntryMotion: the steering's, which takes them over ``entries``; plans keep ``entries``.
    learned_entries: dict = field(default_factory=dict, compare=False, repr=False)
    # The gait's own cycle transition by transition, in the order it runs them: into states[0]
    # (from states[-1]), into states[1], ..., into states[-1], which ends the cycle; each
    # Transition's motion in the body frame at its own start. Empty when not known. Why: the
    # exp2 robot's transitions take it up to 1.5 cm out and largely back within a cycle
    # (T3: 1.42, 1.47 cm from the cycle's start after its first two, 0.85 at its end), so a body
    # that clears the walls at every cycle's end may touch between them (plan/steer_value.py).
    transitions: tuple = field(default=(), compare=False, repr=False)

    @property
    def motion(self) -> tuple[float, float, float]:
        """Mean motion per cycle as (dx_cm, dy_cm, dtheta_rad)."""
        return (self.dx_cm, self.dy_cm, math.radians(self.dtheta_deg))

    def cycle_from(self, from_state: int | None, learned: bool = False):
        """(mean motion (dx_cm, dy_cm, dtheta_rad), covariance over (cm, cm, deg) or None) of one
        cycle entered from ``from_state``: the gait's own cycle when that is its own last state,
        unknown (None) or not characterized. ``learned``: a switch cycle a run learned
        (``learned_entries``) over the measured one."""
        table = {**self.entries, **self.learned_entries} if learned else self.entries
        e = None if from_state is None or from_state == self.states[-1] else table.get(int(from_state))
        if e is None:
            return self.motion, self.covariance
        return (e.dx_cm, e.dy_cm, math.radians(e.dtheta_deg)), e.covariance


@dataclass(frozen=True)
class EntryMotion:
    """A gait's first cycle entered from ``from_state`` (measured over ``cycles`` switches)."""
    from_state: int
    dx_cm: float
    dy_cm: float
    dtheta_deg: float
    covariance: np.ndarray | None
    cycles: int = 0

    def to_json(self) -> dict:
        return {"from_state": self.from_state, "cycles": self.cycles,
                "dx_cm": self.dx_cm, "dy_cm": self.dy_cm, "dtheta_deg": self.dtheta_deg,
                "covariance": None if self.covariance is None else np.asarray(self.covariance).tolist()}


@dataclass(frozen=True)
class Transition:
    """One transition of a gait's cycle, into ``to_state``: mean motion in the body frame at
    its start and covariance over (dx_cm, dy_cm, dtheta_deg) (None if unknown)."""
    to_state: int
    dx_cm: float
    dy_cm: float
    dtheta_deg: float
    covariance: np.ndarray | None

    @property
    def motion(self) -> tuple[float, float, float]:
        """Mean motion as (dx_cm, dy_cm, dtheta_rad)."""
        return (self.dx_cm, self.dy_cm, math.radians(self.dtheta_deg))

    def to_json(self) -> dict:
        return {"to_state": self.to_state, "dx_cm": self.dx_cm, "dy_cm": self.dy_cm,
                "dtheta_deg": self.dtheta_deg,
                "covariance": None if self.covariance is None else np.asarray(self.covariance).tolist()}


@dataclass(frozen=True)
class GaitLibrary:
    name: str
    transition_ms: int
    gaits: tuple[Gait, ...]
    path: Path | None = None
    description: str = ""
    provenance: str = ""

    def __getitem__(self, name: str) -> Gait:
        for g in self.gaits:
            if g.name == name:
                return g
        raise KeyError(f"no gait named {name!r} in gait library {self.name!r}"
                       f" ({', '.join(g.name for g in self.gaits)})")

    def names(self) -> list[str]:
        return [g.name for g in self.gaits]

    def by_kind(self, kind: str) -> list[Gait]:
        return [g for g in self.gaits if g.kind == kind]

    @property
    def hash(self) -> int:
        return library_hash((g.name, g.states) for g in self.gaits)

    def to_json(self) -> dict:
        out = {"format": FORMAT, "name": self.name, "description": self.description,
               "provenance": self.provenance, "transition_ms": self.transition_ms,
               "units": {"dx_cm": "cm, body frame at the start of the cycle", "dy_cm": "cm",
                         "dtheta_deg": "deg, counter-clockwise positive",
                         "covariance": "3x3 over (dx_cm, dy_cm, dtheta_deg)"},
               "gaits": []}
        for g in self.gaits:
            entry = {"name": g.name, "kind": g.kind, **g.extra, "states": list(g.states),
                     "period_s": g.period_s,
                     "motion_per_cycle": {"dx_cm": g.dx_cm, "dy_cm": g.dy_cm,
                                          "dtheta_deg": g.dtheta_deg},
                     "covariance": None if g.covariance is None else g.covariance.tolist()}
            if g.entries:
                entry["entry_motions"] = [g.entries[k].to_json() for k in sorted(g.entries)]
            if g.learned_entries:
                entry["learned_entry_motions"] = [g.learned_entries[k].to_json()
                                                  for k in sorted(g.learned_entries)]
            if g.transitions:
                entry["transitions"] = [t.to_json() for t in g.transitions]
            out["gaits"].append(entry)
        return out

    def save(self, path: str | Path) -> None:
        atomic_write(path, json.dumps(self.to_json(), indent=2) + "\n")


def library_hash(entries) -> int:
    """CRC-32 over (name, states) pairs, exactly as the firmware's generated table reports it."""
    buf = bytearray()
    for name, states in entries:
        buf += name.encode("ascii") + b"\x00" + bytes([len(states)]) + bytes(states)
    return zlib.crc32(bytes(buf)) & 0xFFFFFFFF


def _require(obj: dict, key: str, where: str, path):
    if not isinstance(obj, dict) or key not in obj:
        raise GaitLibraryError(f"{path}: missing field '{where}{key}'")
    return obj[key]


def _number(value, where: str, path) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise GaitLibraryError(f"{path}: field '{where}' must be a finite number, got {value!r}")
    return float(value)


def parse_library(doc: dict, path: str | Path = "<gait library>") -> GaitLibrary:
    """Validate a decoded gait library document; every error names the file and the field."""
    if not isinstance(doc, dict):
        raise GaitLibraryError(f"{path}: expected a JSON object at the top level")
    fmt = doc.get("format", FORMAT)
    if fmt != FORMAT:
        raise GaitLibraryError(f"{path}: field 'format' is {fmt!r}, expected {FORMAT!r}")
    name = _require(doc, "name", "", path)
    transition_ms = _require(doc, "transition_ms", "", path)
    if not isinstance(transition_ms, int) or transition_ms <= 0:
        raise GaitLibraryError(f"{path}: field 'transition_ms' must be a positive integer")
    raw = _require(doc, "gaits", "", path)
    if not isinstance(raw, list) or not raw:
        raise GaitLibraryError(f"{path}: field 'gaits' must be a non-empty list")
    gaits, seen = [], set()
    for i, g in enumerate(raw):
        w = f"gaits[{i}]."
        gname = _require(g, "name", w, path)
        # the firmware generator's rule (firmware/tools/gen_gait_table.py): printable, no space;
        # any ASCII passed here (a NUL too, which ends the name in the library hash's bytes)
        if (not isinstance(gname, str) or not gname or len(gname) > MAX_NAME_LEN
                or not all(0x21 <= ord(c) <= 0x7e for c in gname)):
            raise GaitLibraryError(f"{path}: field '{w}name' must be 1..{MAX_NAME_LEN} printable ASCII"
                                   f" characters (no space), got {gname!r}")
        if gname in seen:
            raise GaitLibraryError(f"{path}: field '{w}name': gait {gname!r} appears twice")
        seen.add(gname)
        kind = _require(g, "kind", w, path)
        if kind not in KINDS:
            raise GaitLibraryError(f"{path}: field '{w}kind' must be one of {KINDS}, got {kind!r}")
        states = _require(g, "states", w, path)
        if (not isinstance(states, list) or not 2 <= len(states) <= MAX_STATES
                or not all(isinstance(s, int) and not isinstance(s, bool) and 0 <= s <= 15 for s in states)):
            raise GaitLibraryError(f"{path}: field '{w}states' must be a list of 2..{MAX_STATES} states 0..15")
        if len(set(states)) != len(states):
            raise GaitLibraryError(f"{path}: field '{w}states' repeats a state: a gait is a simple cycle")
        period = _number(g.get("period_s", transition_ms * len(states) / 1000.0), w + "period_s", path)
        if not period > 0:
            raise GaitLibraryError(f"{path}: field '{w}period_s' must be positive (one cycle's seconds),"
                                   f" got {period!r}")
        m = _require(g, "motion_per_cycle", w, path)
        dx = _number(_require(m, "dx_cm", w + "motion_per_cycle.", path), w + "motion_per_cycle.dx_cm", path)
        dy = _number(_require(m, "dy_cm", w + "motion_per_cycle.", path), w + "motion_per_cycle.dy_cm", path)
        dth = _number(_require(m, "dtheta_deg", w + "motion_per_cycle.", path), w + "motion_per_cycle.dtheta_deg", path)
        cov = g.get("covariance")
        if cov is not None:
            cov = _covariance(cov, w + "covariance", path)
        entries = _entries(g.get("entry_motions", []), w + "entry_motions", path)
        learned = _entries(g.get("learned_entry_motions", []), w + "learned_entry_motions", path)
        transitions = _transitions(g.get("transitions", []), states, w + "transitions", path)
        known = {"name", "kind", "states", "period_s", "motion_per_cycle", "covariance", "bits",
                 "entry_motions", "learned_entry_motions", "transitions"}
        extra = {k: v for k, v in g.items() if k not in known}
        gaits.append(Gait(gname, kind, tuple(states), period, dx, dy, dth, cov, extra, entries,
                          learned, transitions))
    return GaitLibrary(name=str(name), transition_ms=transition_ms, gaits=tuple(gaits),
                       path=Path(path) if not str(path).startswith("<") else None,
                       description=str(doc.get("description", "")),
                       provenance=str(doc.get("provenance", "")))


def _entries(raw, where: str, path) -> dict:
    """``entry_motions``: a list of {from_state, dx_cm, dy_cm, dtheta_deg, covariance, cycles}."""
    if not isinstance(raw, list):
        raise GaitLibraryError(f"{path}: field '{where}' must be a list")
    out = {}
    for j, e in enumerate(raw):
        w = f"{where}[{j}]."
        s = _require(e, "from_state", w, path)
        if not isinstance(s, int) or isinstance(s, bool) or not 0 <= s <= 15:
            raise GaitLibraryError(f"{path}: field '{w}from_state' must be a state 0..15, got {s!r}")
        if s in out:
            raise GaitLibraryError(f"{path}: field '{w}from_state': state {s} appears twice")
        n = e.get("cycles", 0)
        if not isinstance(n, int) or isinstance(n, bool) or n < 0:
            raise GaitLibraryError(f"{path}: field '{w}cycles' must be a count >= 0, got {n!r}")
        dx, dy, dth = (_number(_require(e, k, w, path), w + k, path) for k in ("dx_cm", "dy_cm", "dtheta_deg"))
        cov = e.get("covariance")
        out[s] = EntryMotion(s, dx, dy, dth, None if cov is None else _covariance(cov, w + "covariance", path), n)
    return out


def _transitions(raw, states, where: str, path) -> tuple:
    """``transitions``: none, or one {to_state, dx_cm, dy_cm, dtheta_deg, covariance} per state
    of the cycle, in its order (Gait.transitions)."""
    if not isinstance(raw, list):
        raise GaitLibraryError(f"{path}: field '{where}' must be a list")
    if raw and len(raw) != len(states):
        raise GaitLibraryError(f"{path}: field '{where}' must have one entry per state of the cycle"
                               f" ({len(states)}), got {len(raw)}")
    out = []
    for j, (e, state) in enumerate(zip(raw, states)):
        w = f"{where}[{j}]."
        to = _require(e, "to_state", w, path)
        if to != state or isinstance(to, bool):
            raise GaitLibraryError(f"{path}: field '{w}to_state' must be the cycle's state {state}"
                                   f" (transitions follow 'states'), got {to!r}")
        dx, dy, dth = (_number(_require(e, k, w, path), w + k, path) for k in ("dx_cm", "dy_cm", "dtheta_deg"))
        cov = e.get("covariance")
        out.append(Transition(state, dx, dy, dth,
                              None if cov is None else _covariance(cov, w + "covariance", path)))
    return tuple(out)


PSD_ROUNDING_TOLERANCE = 1.5e-6   # [cm^2 or deg^2] what rounding each entry to 1e-6 can move an eigenvalue


def _covariance(raw, where: str, path) -> np.ndarray:
    """A 3x3 covariance: finite, symmetric and positive semi-definite (no negative variance)."""
    try:
        cov = np.asarray(raw, dtype=float)
    except (TypeError, ValueError):
        cov = None
    if cov is None or cov.shape != (3, 3) or not np.all(np.isfinite(cov)):
        raise GaitLibraryError(f"{path}: field '{where}' must be a 3x3 matrix of numbers or null")
    scale = max(1.0, float(np.abs(cov).max()))
    if not np.allclose(cov, cov.T, rtol=0.0, atol=1e-9 * scale):
        raise GaitLibraryError(f"{path}: field '{where}' must be symmetric")
    low = float(np.linalg.eigvalsh(cov).min())
    # A covariance measured from few cycles can be singular, and written with 6 decimals
    # (gaits characterize) its smallest eigenvalue may then come out a few 1e-7 below zero:
    # tolerate what rounding to 1e-6 can do (3 entries of +-0.5e-6 per row), not a real
    # negative variance.
    if low < -(1e-9 * scale + PSD_ROUNDING_TOLERANCE):
        raise GaitLibraryError(f"{path}: field '{where}' is not positive semi-definite (smallest"
                               f" eigenvalue {low:.3g}; a variance cannot be negative)")
    return cov


def load_library(path: str | Path | None = None) -> GaitLibrary:
    """Load and validate a gait library file (default: the repo's reference library)."""
    path = Path(path) if path is not None else DEFAULT_LIBRARY
    return parse_library(read_json(path, "gait library file", GaitLibraryError), path)
