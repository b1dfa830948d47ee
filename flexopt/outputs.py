"""Output folders of the commands: never overwrite a previous result unasked, never leave stale
files beside new ones.

``flexopt run`` writes into runs/PROBLEM-CONTROLLER by default, ``compare`` into
runs/PROBLEM-compare, ``montecarlo`` into runs/montecarlo: a second problem file with the same
``name`` would land in the same folder. A folder that holds a previous result is refused unless
``--force``; with it, every file the command writes (figures included) is removed first, and
only those: a folder given with ``--out`` may hold other things.
"""
from __future__ import annotations

import shutil
from pathlib import Path

from .errors import ConfigError

#: What ``flexopt run`` (and ``flexopt plot`` into a run folder) writes: data, checkpoint, figures
#: (flexopt.viz.plot's names).
RUN = ("trajectory.npz", "metrics.json", "checkpoint.npz", "checkpoint.rows", "scene.png", "clearance.png",
       "length_ratio.png", "retraction.png", "retraction_port.png", "view.html", "animation.gif")
#: What ``flexopt compare`` writes; ``runs/`` holds one run folder per row (RUN files).
COMPARE = ("comparison.json", "comparison.md", "compare_scene.png", "compare_clearance.png",
           "compare_length_ratio.png", "runs")
#: What ``flexopt montecarlo`` writes.
MONTECARLO = ("montecarlo.json", "montecarlo.md")
KINDS = {"run": RUN, "compare": COMPARE, "montecarlo": MONTECARLO}


def previous(folder: Path, kind: str) -> list[str]:
    """The names of ``kind``'s outputs already in ``folder``."""
    return [name for name in KINDS[kind] if (folder / name).exists()]


def prepare(folder: str | Path, kind: str, force: bool) -> Path:
    """``folder``, ready for a new ``kind`` ("run", "compare", "montecarlo") result: refused
    (ConfigError naming the folder and --force) when it holds a previous one, unless ``force``,
    which removes the previous result's files first."""
    folder = Path(folder)
    found = previous(folder, kind)
    if found and not force:
        raise ConfigError(f"{folder} already holds a previous {kind} ({', '.join(found)}); pass --force "
                          f"to replace it or --out another folder")
    for name in found:
        _remove(folder / name, kind)
    return folder


def _remove(path: Path, kind: str) -> None:
    if path.name == "runs" and kind == "compare":  # the kept runs: only their files, only in run folders
        for run in sorted(p for p in path.iterdir() if p.is_dir() and previous(p, "run")):
            for name in previous(run, "run"):
                _remove(run / name, "run")
            _rmdir_if_empty(run)
        _rmdir_if_empty(path)
    elif path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    else:
        path.unlink()


def _rmdir_if_empty(path: Path) -> None:
    try:
        path.rmdir()
    except OSError:  # not empty: the user's own files stay
        pass
