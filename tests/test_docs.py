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


def test_the_readme_script_runs_as_written_on_a_model_the_user_writes(tmp_path, capsys):
    """A new user's first steps: a 2-module model of 40 mm modules written from the keys of Robots
    and scenes (not a shipped one), given to the README's first script by its path; what the
    script's comments promise holds on it: the last step optimal, the tip 6 cm inside (2 s at
    3 cm/s)."""
    (tmp_path / "mine.yaml").write_text(
        "name: mine\nmodules: 2\nrest_length: 0.04   # m\nradius: 0.01   # m\nmax_elongation: 0.8\n"
        "max_bending: 3.14   # rad\nnominal_elongation: 0.4\ninsertion: [-0.2, 0.2]   # m\npivot: 0.5   # rad\n")
    block = re.search(r"## From a script\n\n```python\n(.*?)```", README, re.S).group(1)
    script, count = re.subn(r'load_robot\("[^"]+"\)', f'load_robot("{tmp_path / "mine.yaml"}")', block)
    assert count == 1, "the README's script loads its model with flexopt.load_robot(NAME)"
    names: dict = {}
    exec(compile(script, "README.md", "exec"), names)
    robot, q, step = names["robot"], names["q"], names["step"]
    assert robot.name == "mine" and robot.rest_length == 0.04
    assert step.status == "optimal" and capsys.readouterr().out.startswith("optimal")
    tip = robot.point(q, robot.n_modules)
    assert abs(tip[2] - 0.06) < 1e-3 and abs(tip[:2]).max() < 1e-3, tip
