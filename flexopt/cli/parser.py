"""The ``flexopt`` parser and entry point: each command group registers its commands."""
from __future__ import annotations

import argparse
import os
import sys
import warnings
from typing import Sequence

from ..errors import FlexoptError, ZoneWarning
from . import batch, console, files, robot, ros, run


class _Help(argparse.ArgumentDefaultsHelpFormatter):
    """Options show their default, unless it is None (the help says what happens then) or a flag's."""

    def _get_help_string(self, action: argparse.Action) -> str:
        if action.default is None or action.default is False or action.default == []:
            return action.help or ""
        return super()._get_help_string(action)


DESCRIPTION = """\
Learned, constraint-aware body control for flexible surgical robots. A simulated surgeon moves
the tip of a soft multi-module robot inserted through a trocar; flexopt learns online where the
body may go and drives the body there without breaking a hard limit. Run a controller on a scene,
compare controllers, run random scenes, and draw the results."""

EPILOG = """\
Scenes and robot models: flexopt list problems, flexopt list robots (or a path to a YAML file).
Bad input is refused in one line on stderr with exit status 2. See README.md."""


def build_parser() -> argparse.ArgumentParser:
    """The parser of every command, each group's from its module."""
    from .. import __version__

    parser = argparse.ArgumentParser(prog="flexopt", description=DESCRIPTION, epilog=EPILOG,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"flexopt {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def command(name: str, help: str) -> argparse.ArgumentParser:
        return sub.add_parser(name, help=help, description=help[0].upper() + help[1:] + ".", formatter_class=_Help)

    for group in (robot, run, batch, files, console, ros):  # the order of ``flexopt --help``
        group.register(command)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command of ``argv`` (default: sys.argv); the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with warnings.catch_warnings():  # (restores the hook on the way out)
            warnings.showwarning = _warning_line
            return args.func(args) or 0
    except FlexoptError as exc:
        print(f"flexopt: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("flexopt: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader (e.g. head) has gone: end quietly; stdout points at /dev/null so that the
        # interpreter's final flush does not fail again
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141  # 128 + SIGPIPE, as a shell reports a process ended by it


_SHOW_WARNING = warnings.showwarning


def _warning_line(message, category, filename, lineno, file=None, line=None) -> None:
    """A flexopt warning about the user's scene as one line on stderr, as errors print; any
    other warning as Python shows it."""
    if issubclass(category, ZoneWarning):
        print(f"flexopt: warning: {message}", file=sys.stderr)
    else:
        _SHOW_WARNING(message, category, filename, lineno, file, line)
