"""The grid of a sweep: worlds x settings x seeds, each run with a stable, filesystem-safe name.

    grid = Grid.build(["worlds/world1.yaml"], parse_seeds("1-20"),
                      [("replan_every", [5, 10])], fixed={"camera_scale": 0.4})
    for run in grid.runs: run.name, run.options_kwargs()

A run's name is `<world>-<key>=<value>-...-seed<N>` (keys sorted, values in their canonical text,
characters outside [A-Za-z0-9._=+-] replaced by '_'), so the same run always lands in the same
folder whatever order the --set options came in; the name alone says what the run was.
"""
from __future__ import annotations

import hashlib
import itertools
import re
from dataclasses import dataclass
from pathlib import Path

from terresoro.plan.world import WorldError, load_world

from .settings import SettingError, absolute, value_text

MAX_NAME = 120          # characters of a run's folder name before the tail becomes a hash
MAX_SEEDS = 100_000


class GridError(ValueError):
    """Bad --world or --seeds; the message names it."""


def parse_seeds(text: str) -> list[int]:
    """'1-20', '3', '1,4,9-12' -> sorted unique seeds >= 0; GridError names the bad part."""
    seeds: set[int] = set()
    for part in text.split(","):
        part = part.strip()
        m = re.fullmatch(r"(\d+)(?:-(\d+))?", part)
        if not m:
            raise GridError(f"--seeds {text!r}: {part!r} is not N or N-M (seeds are integers >= 0)")
        lo, hi = int(m[1]), int(m[2] if m[2] is not None else m[1])
        if hi < lo:
            raise GridError(f"--seeds {text!r}: range {part} runs backwards")
        if hi - lo + 1 + len(seeds) > MAX_SEEDS:
            raise GridError(f"--seeds {text!r}: more than {MAX_SEEDS} seeds")
        seeds.update(range(lo, hi + 1))
    return sorted(seeds)


def _safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._=+-]", "_", text)


@dataclass(frozen=True)
class Run:
    world_id: str                   # the world file's stem: the `world` column
    world_path: str                 # absolute path of the world file
    setting: tuple                  # ((key, value), ...) in the --set order: this run's setting
    seed: int
    fixed: tuple = ()               # ((key, value), ...) the same for every run (--gaits, ...)

    @property
    def name(self) -> str:
        parts = [_safe(self.world_id)]
        parts += [_safe(f"{k}={value_text(v)}") for k, v in sorted(self.setting)]
        head = "-".join(parts)
        if len(head) > MAX_NAME:
            head = head[:MAX_NAME - 9] + "~" + hashlib.sha1(head.encode()).hexdigest()[:8]
        return f"{head}-seed{self.seed}"

    @property
    def setting_label(self) -> str:
        return " ".join(f"{k}={value_text(v)}" for k, v in self.setting) or "defaults"

    def options_kwargs(self) -> dict:
        """The session.Options keyword arguments of this run (without `out`), JSON-friendly."""
        # No report figure and no run.mcap by default: a sweep of hundreds of runs would write
        # gigabytes of camera frames (--set mcap=true or report=true asks for them).
        kw = {"world": self.world_path, "seed": self.seed, "sim": True,
              "progress": False, "report": False, "mcap": False}
        kw.update((k, absolute(k, v)) for k, v in self.fixed + self.setting)
        return kw


@dataclass(frozen=True)
class Grid:
    runs: tuple
    keys: tuple                     # the --set keys, in their command-line order
    worlds: tuple                   # world ids in command-line order
    settings: tuple                 # every setting (tuple of (key, value)) in grid order

    @staticmethod
    def build(worlds: list[str], seeds: list[int], sets: list[tuple[str, list]],
              fixed: dict | None = None) -> "Grid":
        keys = [k for k, _ in sets]
        dup = next((k for k in keys if keys.count(k) > 1), None)
        if dup is not None:
            raise SettingError(f"--set {dup}: given twice (list all values in one --set {dup}=a,b)")
        clash = next((k for k in keys if k in (fixed or {})), None)
        if clash is not None:
            raise SettingError(f"--set {clash}: also given as --{clash}; give one")
        ids, paths = [], []
        for w in worlds:
            p = Path(w)
            if not p.is_file():
                raise GridError(f"--world {w}: no such file")
            try:
                load_world(p)        # a world that does not load would fail every run of it
            except (WorldError, OSError) as exc:
                raise GridError(f"--world {w}: {exc}") from None
            if p.stem in ids:
                raise GridError(f"--world {w}: another world is also named {p.stem!r} "
                                "(runs are named by the world file's stem)")
            ids.append(p.stem)
            paths.append(str(p.resolve()))
        if not seeds:
            raise GridError("--seeds: no seeds")
        settings = [tuple(zip(keys, combo)) for combo in itertools.product(*(v for _, v in sets))]
        fixed_t = tuple(sorted((fixed or {}).items()))
        runs = tuple(Run(wid, wpath, setting, seed, fixed_t)
                     for (wid, wpath), setting, seed in itertools.product(zip(ids, paths), settings, seeds))
        return Grid(runs=runs, keys=tuple(keys), worlds=tuple(ids), settings=tuple(settings))
