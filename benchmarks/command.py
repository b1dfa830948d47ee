"""The command line that made a benchmark's output, written into its JSON as ``command`` so that
every stored result says how to make it again."""
from __future__ import annotations

import shlex
import sys
from pathlib import Path


def command_line(argv: list[str] | None = None) -> str:
    """``python benchmarks/SCRIPT.py ARGS`` for the running script, with ``argv`` (default: the
    process's arguments)."""
    args = sys.argv[1:] if argv is None else argv
    return " ".join(["python", f"benchmarks/{Path(sys.argv[0]).name}", *map(shlex.quote, args)])
