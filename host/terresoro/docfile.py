"""Reading the project's document files (JSON, YAML) with errors that name the file.

Every file format of the project (gait libraries, worlds, plans, edge models) starts the same way:
read the text, parse it, and turn a missing file or a syntax error into that format's own error
class with a message that names the file. This module sits below the ground floors.
"""
from __future__ import annotations

import json
from pathlib import Path

import yaml


def read_json(path: str | Path, what: str, error: type[Exception]):
    """The decoded JSON document at `path`; `what` names the kind of file in messages."""
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise error(f"{path}: {what} not found") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise error(f"{path}: not valid JSON ({exc})") from None


def read_yaml(path: str | Path, what: str, error: type[Exception]):
    """The decoded YAML document at `path`; `what` names the kind of file in messages."""
    path = Path(path)
    try:
        return yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise error(f"{path}: {what} not found") from None
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise error(f"{path}: not valid YAML ({exc})") from None
