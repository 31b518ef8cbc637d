"""Reading the project's document files (JSON, YAML) with errors that name the file.

Every file format of the project (gait libraries, worlds, plans, edge models) starts the same way:
read the text, parse it, and turn a missing file or a syntax error into that format's own error
class with a message that names the file. This module sits below the ground floors.
"""
from __future__ import annotations

import json
import re
from pathlib import Path

import yaml


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader, reading numbers as YAML 1.2 does. Why: PyYAML follows YAML 1.1,
    where a float needs a decimal point, so ``cell_cm: 1e-3`` (and ``--set cell_cm=1e-3``) was
    the string '1e-3' and refused as "must be a positive number, got '1e-3'". (ruamel.yaml
    reads YAML 1.2 whole; for this one rule it would be a second YAML library beside PyYAML,
    which Ray requires anyway.)"""


_Loader.add_implicit_resolver("tag:yaml.org,2002:float", re.compile(r"""^(?:
     [-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+
    |[-+]?\.[0-9_]+[eE][-+]?[0-9]+)$""", re.X), list("-+0123456789."))


def load_yaml_text(text: str):
    """A YAML document (the project's loader: safe, YAML 1.2 numbers); yaml.YAMLError if bad."""
    return yaml.load(text, Loader=_Loader)


def _read_text(path: Path, what: str, error: type[Exception]) -> str:
    try:
        return path.read_text()
    except FileNotFoundError:
        raise error(f"{path}: {what} not found") from None
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not a text file ({exc})") from None
    except OSError as exc:          # a folder, no permission
        raise error(f"{path}: cannot read {what} ({exc.strerror})") from None


def read_json(path: str | Path, what: str, error: type[Exception]):
    """The decoded JSON document at `path`; `what` names the kind of file in messages."""
    path = Path(path)
    text = _read_text(path, what, error)
    try:
        return json.loads(text)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise error(f"{path}: not valid JSON ({exc})") from None


def read_yaml(path: str | Path, what: str, error: type[Exception]):
    """The decoded YAML document at `path`; `what` names the kind of file in messages."""
    path = Path(path)
    text = _read_text(path, what, error)
    try:
        return load_yaml_text(text)
    except yaml.YAMLError as exc:
        raise error(f"{path}: not valid YAML ({exc})") from None
