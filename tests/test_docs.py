"""The documentation: the site builds with ``mkdocs build --strict`` (broken links, missing
anchors and API identifiers that do not resolve fail it), and the README's front page holds what
it promises: at most 300 lines, links to pages that exist, a script that runs."""
from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("mkdocs") is None and not os.environ.get("CI"),
                    reason='mkdocs is not installed: pip install -e ".[docs]"')  # (CI installs it: never skipped there)
def test_the_site_builds_strictly(tmp_path):
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1")
    done = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
                          cwd=ROOT, capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    assert (tmp_path / "site" / "api" / "control" / "index.html").is_file()
    cli = (tmp_path / "site" / "cli" / "index.html").read_text()
    assert "usage: flexopt run" in cli  # the help blocks were made from the installed command


def test_the_readme_is_a_front_page():
    assert len(README.splitlines()) <= 300
    assert "make run" in README and "make test" in README
    images = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", README)
    assert images and all((ROOT / path).is_file() for path in images)
    links = [target.split("#")[0] for target in re.findall(r"\]\(([^)]+)\)", README)]
    missing = [t for t in links if not t.startswith("http") and not (ROOT / t).exists()]
    assert not missing, missing


def test_the_readme_script_runs():
    block = re.search(r"```python\n(.*?)```", README, re.S).group(1)
    done = subprocess.run([sys.executable, "-c", block], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.startswith("optimal")
