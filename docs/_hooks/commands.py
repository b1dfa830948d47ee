"""MkDocs hook: a page shows what a ``flexopt`` command prints by writing ``<!-- flexopt: ARGS -->``
on a line of its own (e.g. ``<!-- flexopt: list settings -->``, ``<!-- flexopt: run --help -->``);
the build replaces it with that output in a code block, so the page cannot drift from the CLI.

Every marked command of the site runs in one Python process (one import of flexopt, ~2 s), through
``flexopt.cli.main``, the console script's entry point. A command that fails fails the build.
"""
from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

MARK = re.compile(r"^<!-- flexopt: (.+?) -->$", re.MULTILINE)

# Runs each argument list through flexopt.cli.main, capturing stdout; argparse's --help exits 0.
_RUNNER = r"""
import contextlib, io, json, sys
from flexopt.cli import main
out = {}
for args in json.loads(sys.argv[1]):
    buf = io.StringIO()
    code = 0
    with contextlib.redirect_stdout(buf):
        try:
            code = main(args) or 0
        except SystemExit as exc:
            code = exc.code or 0
    out[" ".join(args)] = [code, buf.getvalue()]
print(json.dumps(out))
"""

_outputs: dict[str, list] = {}


def on_pre_build(config, **kwargs) -> None:
    """Run every command marked in the site's pages, once."""
    docs = Path(config["docs_dir"])
    commands = sorted({m for page in docs.rglob("*.md") for m in MARK.findall(page.read_text())})
    if not commands:
        return
    env = dict(os.environ, COLUMNS="100")  # argparse wraps help to the terminal's width
    done = subprocess.run([sys.executable, "-c", _RUNNER, json.dumps([shlex.split(c) for c in commands])],
                          capture_output=True, text=True, env=env, check=True)
    _outputs.update(json.loads(done.stdout.strip().splitlines()[-1]))


def on_page_markdown(markdown: str, page, **kwargs) -> str:
    """Replace each mark with ``$ flexopt ARGS`` and its output."""
    def block(match: re.Match) -> str:
        key = " ".join(shlex.split(match.group(1)))
        code, text = _outputs[key]
        if code != 0:
            raise RuntimeError(f"{page.file.src_path}: flexopt {key} exited with status {code}")
        return f"```text\n$ flexopt {key}\n{text.rstrip()}\n```"
    return MARK.sub(block, markdown)
