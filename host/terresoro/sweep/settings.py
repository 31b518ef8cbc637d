"""`--set key=v1,v2`: which session.Options fields a sweep may vary, and their values from text.

A key is a field of terresoro.loop.session.Options; its value text is parsed by the field's
declared type (int, float, bool, str, tuple, list), then checked against the few ranges the
session relies on. Commas separate the values of one key; a tuple or list value separates its
items with ':' (goal=22:78, start=10:60:90, firmware_resets_s=30:90).

Every value also has one canonical text (`value_text`): it names the run's folder and fills the
results.csv column, so the same value always gives the same name whatever way it was typed.
"""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

from terresoro.loop import session
from terresoro.plan.world import EPSILON_BELOW


class SettingError(ValueError):
    """A --set key or value the sweep cannot use; the message names it."""


# Fields the sweep fills itself, or that cannot be given as text: why, for the error line.
NOT_SWEEPABLE = {
    "world": "the sweep's --world",
    "seed": "the sweep's --seeds",
    "out": "the sweep's --out (each run writes DIR/runs/<run>/)",
    "sim": "a sweep runs the simulator",
    "port": "a sweep runs the simulator",
    "camera": "a sweep runs the simulator",
    "progress": "runs are quiet; the sweep shows its own progress",
    "faults": "camera faults are objects, not a --set value",
    "force": "the sweep decides which runs it redoes",
    "record_interrupt": "the sweep redoes a run Ctrl-C cut off",
}
# Ranges the session does not check itself (it would fail deep inside the run, or hang).
POSITIVE = {"camera_scale", "fps", "lost_timeout_s", "max_duration_s"}
NON_NEGATIVE = {"replan_every", "replan_threshold_cm", "margin_cm", "max_resets",
                "frame_latency_ms", "plan_latency_ms"}
CHOICES = {"search": ("complete", "greedy"), "loop": session.LOOPS}
TUPLE_LENGTH = {"goal": 2, "start": 3}      # (x_cm, y_cm); (x_cm, y_cm, theta_deg)
FLOAT_LISTS = {"firmware_resets_s"}          # list fields whose items are numbers
PATH_FIELDS = {"gaits", "robot", "elf", "primitives"}   # files: must exist, passed on absolute
_TRUE, _FALSE = ("true", "yes", "on", "1"), ("false", "no", "off", "0")


def option_fields() -> dict[str, str]:
    """Options field name -> its declared type, as text ('int', 'str | None', ...)."""
    return {f.name: str(f.type) for f in dataclasses.fields(session.Options)}


def check_key(key: str) -> str:
    fields = option_fields()
    if key not in fields:
        raise SettingError(f"--set {key}: not an option of a run (options: "
                           f"{', '.join(k for k in fields if k not in NOT_SWEEPABLE)})")
    if key in NOT_SWEEPABLE:
        raise SettingError(f"--set {key}: cannot be swept ({NOT_SWEEPABLE[key]})")
    return key


def parse_value(key: str, text: str, where: str | None = None):
    """The value of Options.<key> that `text` stands for; SettingError names `where` (the
    option as typed: '--set key=text' unless told)."""
    kind = option_fields()[check_key(key)].replace(" ", "")
    base = kind.split("|")[0]
    where = where or f"--set {key}={text}"
    if text.lower() == "none":
        if "None" in kind.split("|"):
            return None
        raise SettingError(f"{where}: {key} cannot be none")
    try:
        if key == "speed":                          # declared 'object': an integer or 'auto'
            if text == "auto":
                return "auto"
            value = int(text)
            if value < 1:
                raise SettingError(f"{where}: speed must be an integer >= 1 or auto")
            return value
        if base == "bool":
            if text.lower() in _TRUE:
                return True
            if text.lower() in _FALSE:
                return False
            raise SettingError(f"{where}: {key} must be true or false")
        if base == "int":
            value = int(text)
        elif base == "float":
            value = float(text)
            if math.isnan(value):
                raise ValueError
        elif base == "str":
            if not text:
                raise ValueError
            value = text
        elif base == "tuple":
            value = tuple(float(v) for v in text.split(":"))
            if not all(math.isfinite(v) for v in value):
                raise ValueError
            n = TUPLE_LENGTH.get(key)
            if n is not None and len(value) != n:
                raise SettingError(f"{where}: {key} takes {n} numbers separated by ':'")
        elif base == "list":
            items = text.split(":")
            value = [float(v) for v in items] if key in FLOAT_LISTS else items
        else:
            raise SettingError(f"--set {key}: its type ({kind}) has no text form")
    except ValueError:
        raise SettingError(f"{where}: not a valid {base} for {key}") from None
    if key in PATH_FIELDS:
        check_file(key, value, where)
    if key in POSITIVE and not value > 0:
        raise SettingError(f"{where}: {key} must be > 0")
    if key in NON_NEGATIVE and not value >= 0:
        raise SettingError(f"{where}: {key} must be >= 0")
    if key == "epsilon" and value is not None and not 0.0 < value < EPSILON_BELOW:
        # the session refuses it too, but every run of the grid would be a refused row
        raise SettingError(f"{where}: epsilon must be in (0, {EPSILON_BELOW:g})")
    if key in CHOICES and value not in CHOICES[key]:
        raise SettingError(f"{where}: {key} must be one of {', '.join(CHOICES[key])}")
    return value


def parse_set(spec: str) -> tuple[str, list]:
    """'replan_every=5,10,20' -> ('replan_every', [5, 10, 20]); one key, one or more values."""
    key, eq, values = spec.partition("=")
    key = key.strip()
    if not eq or not key or not values:
        raise SettingError(f"--set {spec!r}: expected key=value[,value...]")
    check_key(key)
    parsed = [parse_value(key, v.strip()) for v in values.split(",")]
    texts = [value_text(v) for v in parsed]
    dup = next((t for t in texts if texts.count(t) > 1), None)
    if dup is not None:
        raise SettingError(f"--set {key}: value {dup} is given twice")
    return key, parsed


def check_file(key: str, value, where: str) -> None:
    """A file option's files exist and read as what they are (a gait library, primitives, a
    robot file): a bad one would fail every run of the sweep, so it is bad input instead."""
    from terresoro import gaitlib, primitives
    from terresoro.localize.robot import RobotFileError, load_robot
    paths = value if isinstance(value, list) else [value]
    missing = next((p for p in paths if not Path(p).is_file()), None)
    if missing is not None:
        raise SettingError(f"{where}: no such file {missing}")
    try:
        if key == "gaits":
            gaitlib.load_library(value)
        elif key == "primitives":
            primitives.read_many(paths)
        elif key == "robot":
            load_robot(value)
    except (gaitlib.GaitLibraryError, primitives.PrimitivesError, RobotFileError, OSError) as exc:
        raise SettingError(f"{where}: {exc}") from None


def absolute(key: str, value):
    """The value a run is given: files as absolute paths (a Ray worker need not share our cwd)."""
    if key not in PATH_FIELDS or value is None:
        return value
    if isinstance(value, list):
        return [str(Path(p).resolve()) for p in value]
    return str(Path(value).resolve())


def value_text(value) -> str:
    """The canonical text of a setting's value: folder names and results.csv cells."""
    if value is None:
        return "none"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "inf" if value == math.inf else "-inf" if value == -math.inf else format(value, ".12g")
    if isinstance(value, (tuple, list)):
        return ":".join(value_text(v) for v in value)
    return str(value)
