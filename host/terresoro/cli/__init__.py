"""The one command-line entry point: `terresoro <command> ...`.

Thin by design: each area contributes a module with `add_commands(subparsers)` that declares its
sub-commands and sets `func` on each; this file only collects them and dispatches. Commands
return an exit code (0 = success, 1 = ran but did not succeed) and print their own messages.

This file is also the CLI's one error boundary (main): every expected failure -- a bad option
value, a file that cannot be read or written, an OpenCV or link error, any of the project's own
error classes -- ends as one line `terresoro <command>: <what>` and exit code 2; Ctrl-C is 130.
Tracebacks only with --debug (or TERRESORO_DEBUG=1).
"""
from __future__ import annotations

import argparse
import importlib
import os
import re
import sys

from terresoro import __version__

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

EXIT_FAILED = 1        # the command ran and did not succeed (no plan, goal not reached)
EXIT_USAGE = 2         # bad input: an option, a file; nothing was done or written
EXIT_INTERNAL = 3      # a bug: an exception no input check expected (see --debug)
EXIT_INTERRUPTED = 130


class CommandError(Exception):
    """A user-facing failure: printed as one line, exit code 2 unless given."""

    def __init__(self, message: str, exit_code: int = EXIT_USAGE):
        super().__init__(message)
        self.exit_code = exit_code


# argparse takes '-5' and '-.5' as values, but '-5,62' (a point) for an unknown option: accept
# anything that starts like a negative number as a value (no option of ours starts with a digit).
_NEGATIVE_VALUE = re.compile(r"^-\.?\d")


class HelpFormatter(argparse.HelpFormatter):
    """Shows every option's default, unless its help already says what the default is."""

    def _get_help_string(self, action):
        text = action.help or ""
        default = action.default
        if (not action.option_strings or "default" in text.lower() or default is None
                or default is False or default == [] or default == argparse.SUPPRESS):
            return text
        return text + " (default: %(default)s)"

    def _format_args(self, action, default_metavar):
        # an action that takes its value in more than one spelling shows only the documented one
        if getattr(action, "single_metavar", False):
            return action.metavar
        return super()._format_args(action, default_metavar)


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors, negative-number values and the defaults in --help.

    Sub-command parsers are made of the same class (argparse's add_subparsers default)."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE_VALUE
        # The deepest sub-command's prog wins ("terresoro gaits euler"): it names the command in
        # the error line.
        self.set_defaults(command_prog=self.prog)

    def error(self, message):
        self.exit(EXIT_USAGE, f"{self.prog}: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="terresoro", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"terresoro {__version__}")
    parser.add_argument("--debug", action="store_true",
                        help="show the traceback of a failure (anywhere on the command line)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in _COMMAND_MODULES:
        importlib.import_module(f"terresoro.cli.{name}").add_commands(sub)
    return parser


def describe_failure(exc: BaseException) -> tuple[str, int] | None:
    """(one-line message, exit code) of an expected failure; None for a bug."""
    if isinstance(exc, CommandError):
        return str(exc), exc.exit_code
    if isinstance(exc, OSError):
        what = exc.strerror or str(exc) or type(exc).__name__
        name = exc.filename
        return (f"{name}: {what}" if name else what), EXIT_USAGE
    if isinstance(exc, MemoryError):
        return "out of memory (a size option or the world's resolution too large?)", EXIT_USAGE
    kind = type(exc)
    if kind.__module__ == "cv2" or kind.__name__ == "error" and hasattr(exc, "err"):
        return f"OpenCV: {getattr(exc, 'err', exc)} (in {getattr(exc, 'func', '?')})", EXIT_USAGE
    if kind.__module__.startswith("terresoro") or isinstance(exc, ValueError):
        code = EXIT_FAILED if kind.__name__ == "PlanningError" else EXIT_USAGE
        return str(exc) or kind.__name__, code
    return None


def _one_line(text: str) -> str:
    return " ".join(text.split())


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    # --debug counts wherever it stands (after the sub-command too).
    debug = "--debug" in argv or bool(os.environ.get("TERRESORO_DEBUG"))
    argv = [a for a in argv if a != "--debug"]
    try:
        args, extra = build_parser().parse_known_args(argv)
    except SystemExit as exc:       # --help, --version, or a usage error (already printed)
        return exc.code if isinstance(exc.code, int) else EXIT_USAGE
    name = args.command_prog
    if extra:                       # named by the sub-command, not by the top-level parser
        print(f"{name}: unrecognized arguments: {' '.join(extra)} (see {name} --help)", file=sys.stderr)
        return EXIT_USAGE
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        if debug:
            raise
        print(f"{name}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:       # the error boundary: one line, no traceback
        if debug:
            raise
        known = describe_failure(exc)
        if known is None:
            print(f"{name}: internal error (please report, with the output of --debug):"
                  f" {type(exc).__name__}: {_one_line(str(exc))}", file=sys.stderr)
            return EXIT_INTERNAL
        message, code = known
        print(f"{name}: {_one_line(message)}", file=sys.stderr)
        return code


if __name__ == "__main__":
    sys.exit(main())
