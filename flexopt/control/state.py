"""The whole state of a controller as plain data, and atomic files that hold it.

A :class:`ControllerState` holds everything that changes from one control step to the next: the
online mixture (the learned free space, the data we must not lose), the step counter and, for the
closest-point baseline, its buffer of demonstrated points; plus the settings and the robot it was
learned on, so that a state is never restored onto a different controller. ``restore(state())``
gives bit-identical subsequent commands: every number is stored as a float64 array, never
through text.

Files are written atomically (a temporary file in the same folder, flushed and fsynced, then
``os.replace``): a crash at any instant leaves either the old file or the new one, never a
half-written one.
"""
from __future__ import annotations

import glob
import json
import os
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..errors import ConfigError

#: Version of the state layout in a file; a file of another version is refused.
STATE_VERSION = 1


@dataclass
class ControllerState:
    """Everything a controller needs to continue exactly where it was.

    controller: its name ("qp", "pinv", "closest", "ik").
    robot: the robot's model fields (RobotSpec.to_dict()).
    settings: the controller settings (ControllerSettings.to_dict()).
    steps: control steps taken since the last reset.
    model: the online mixture (OnlineGMM.to_dict(): means m, covariances m^2, ...), None before
        the first step or reset.
    demos: (n, 4) demonstrated points [L, P] (m) of the closest-point baseline, None otherwise.
    explored: (n, 3) vertices (m) of the path the tip explored (``qp``'s explored-space rule),
        None otherwise.
    zones: the forbidden zones in force, as mappings (Zone.to_dict()).
    swept: where the body has been (``qp``: SweptSpace.to_dict(), m, and "bending": each
        module's largest bending then, rad), None otherwise.
    held: whether the body is held to it (QPController.hold_to_swept).
    zone_log: when each zone given was in force (``qp``: ZoneLog.to_dict(), steps and s), None
        otherwise.
    """

    controller: str
    robot: dict[str, Any]
    settings: dict[str, Any]
    steps: int
    model: dict[str, Any] | None
    demos: np.ndarray | None = None
    explored: np.ndarray | None = None
    zones: list[dict[str, Any]] = field(default_factory=list)
    swept: dict[str, Any] | None = None
    held: bool = False
    zone_log: dict[str, Any] | None = None

    def to_arrays(self, prefix: str = "") -> dict[str, np.ndarray]:
        """Flat mapping of arrays for ``np.savez`` (keys start with ``prefix``)."""
        meta = {"version": STATE_VERSION, "controller": self.controller, "robot": self.robot,
                "settings": self.settings, "steps": self.steps, "has_model": self.model is not None,
                "has_demos": self.demos is not None, "has_explored": self.explored is not None,
                "zones": list(self.zones), "has_swept": self.swept is not None, "held": bool(self.held),
                "zone_log": self.zone_log}
        out = {prefix + "meta": np.array(json.dumps(meta))}
        for key, value in (self.model or {}).items():
            out[f"{prefix}model.{key}"] = np.asarray(value)
        if self.demos is not None:
            out[prefix + "demos"] = np.asarray(self.demos, float)
        if self.explored is not None:
            out[prefix + "explored"] = np.asarray(self.explored, float)
        for key, value in (self.swept or {}).items():
            out[f"{prefix}swept.{key}"] = np.asarray(value, float)
        return out

    @classmethod
    def from_arrays(cls, data: Mapping[str, np.ndarray], prefix: str = "",
                    source: str = "<state>") -> "ControllerState":
        """Inverse of :meth:`to_arrays`; ConfigError naming ``source`` on a missing or bad entry."""
        try:
            meta = json.loads(str(data[prefix + "meta"]))
            if meta.get("version") != STATE_VERSION:
                raise ConfigError(f"{source}: controller state version {meta.get('version')!r} is not "
                                  f"{STATE_VERSION}")
            model = None
            if meta["has_model"]:
                head = f"{prefix}model."
                model = {key[len(head):]: np.asarray(data[key]) for key in data if key.startswith(head)}
            demos = np.asarray(data[prefix + "demos"], float) if meta["has_demos"] else None
            explored = np.asarray(data[prefix + "explored"], float) if meta.get("has_explored") else None
            swept = None
            if meta.get("has_swept"):
                swept = {key: np.asarray(data[f"{prefix}swept.{key}"], float) for key in ("spacing", "vertices", "last", "bending")}
                if f"{prefix}swept.traces" in data:  # (states saved before the traces were kept have none)
                    swept["traces"] = np.asarray(data[f"{prefix}swept.traces"], np.int64)
            return cls(str(meta["controller"]), dict(meta["robot"]), dict(meta["settings"]),
                       int(meta["steps"]), model, demos, explored, list(meta.get("zones", [])), swept,
                       bool(meta.get("held", False)), meta.get("zone_log"))
        except (KeyError, TypeError, ValueError) as exc:
            if isinstance(exc, ConfigError):
                raise
            raise ConfigError(f"{source}: controller state is incomplete or invalid ({exc!r})") from None

    def save(self, path: str | Path) -> Path:
        """Write this state atomically to an .npz file; return its path."""
        return atomic_savez(path, self.to_arrays())

    @classmethod
    def load(cls, path: str | Path) -> "ControllerState":
        """Read a state written by :meth:`save`."""
        return cls.from_arrays(load_npz(path), source=str(path))


def atomic_savez(path: str | Path, arrays: Mapping[str, np.ndarray]) -> Path:
    """Write ``arrays`` to the .npz file ``path`` atomically: a temporary file in the same folder,
    flushed and fsynced, then renamed over ``path`` (and the folder fsynced so that the rename
    itself survives a power loss). On any error the temporary file is removed and ``path`` keeps
    its old content."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _remove_orphans(path)
    # a unique name in the same folder (os.replace is atomic only within one file system);
    # opened with "x" so that it gets the usual permissions and never clobbers another writer's
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex}.tmp")
    try:
        with open(tmp, "xb") as fh:
            np.savez(fh, **arrays)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)
    return path


def _remove_orphans(path: Path) -> None:
    """Remove the temporary files of ``path`` left by writers that no longer run (a process
    killed between creating its temporary file and the rename); a live writer's are kept."""
    for tmp in path.parent.glob(f".{glob.escape(path.name)}.*.tmp"):
        pid = tmp.name[len(path.name) + 2:].split(".", 1)[0]
        if not pid.isdigit() or int(pid) == os.getpid():
            continue
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            tmp.unlink(missing_ok=True)
        except OSError:  # alive but another user's (PermissionError), or unknown: keep it
            continue


def load_npz(path: str | Path) -> dict[str, np.ndarray]:
    """Every array of an .npz file (no pickles), or a ConfigError naming the file when it is
    missing, truncated or not an npz archive."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            return {key: data[key] for key in data.files}
    except OSError as exc:
        raise ConfigError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    except Exception as exc:  # zipfile.BadZipFile, ValueError, EOFError: a damaged file
        raise ConfigError(f"{path}: is not a complete checkpoint ({type(exc).__name__}: {exc})") from None


def first_difference(mine, theirs, at: str = "") -> str:
    """In one line, the first key (dotted through nested mappings) where a saved value ``theirs``
    differs from this controller's ``mine`` (the two differ), and both values."""
    if isinstance(mine, dict) and isinstance(theirs, dict):
        key = next(k for k in [*mine, *theirs] if k not in mine or k not in theirs or mine[k] != theirs[k])
        return first_difference(mine.get(key, "(none)"), theirs.get(key, "(none)"), f"{at}{key}.")
    return (f"{at[:-1]!r}: " if at else "") + f"{theirs!r} in the state, {mine!r} here"
