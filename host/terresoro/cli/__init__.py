"""The one command-line entry point: `terresoro <command> ...`.

Thin by design: each area contributes a module with `add_commands(subparsers)` that declares its
sub-commands and sets `func` on each; this file only collects them and dispatches. Commands
return an exit code (0 = success) and print their own messages.
"""
from __future__ import annotations

import argparse
import importlib
import sys

# Each entry is a module under terresoro.cli; add one line per area.
_COMMAND_MODULES: list[str] = [
    "link",
    "gaits",
    "localize",
    "plan",
    "loop",
    "twin",
    "world",
    "sweep",
]


class CommandError(Exception):
    """A user-facing failure: printed as one line, exit code 2 unless given."""

    def __init__(self, message: str, exit_code: int = 2):
        super().__init__(message)
        self.exit_code = exit_code


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="terresoro", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in _COMMAND_MODULES:
        importlib.import_module(f"terresoro.cli.{name}").add_commands(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except CommandError as exc:
        print(f"terresoro {args.command}: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f"terresoro {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
