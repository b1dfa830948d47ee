"""The node's checkpoint (``DIR/node.npz``): a restarted node resumes exactly.

It holds the controller's whole state (flexopt.control.state: the learned model, the zones and
their log, the step's memory), bit-exact, and the node's place in the loop: the stamp of the
last state it answered, that answer (the command and status), its counts. It is written
atomically after every step, before the command goes out, so a node killed at any point
restarts from the step it last answered: a state it answered before gets the same answer again,
the next one is served from the same controller state as without the restart.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..control.state import ControllerState, atomic_savez
from ..errors import ConfigError
from ..sim.checkpoint import read_checkpoint

NODE_CHECKPOINT = "node.npz"
VERSION = 1


def save_node(path: Path, ctrl: Any, meta: Mapping[str, Any], command: Mapping[str, np.ndarray]) -> Path:
    """Write the controller's state, ``meta`` (JSON: robot, controller, settings, dt, the last
    stamp, its status, counts) and the last ``command`` arrays to ``path`` atomically."""
    arrays = {"meta": np.array(json.dumps({"version": VERSION, **meta}))}
    arrays.update(ctrl.state().to_arrays(prefix="ctrl."))
    arrays.update({f"command.{k}": np.asarray(v, float) for k, v in command.items()})
    return atomic_savez(path, arrays)


def load_node(path: Path, expected: Mapping[str, Any]) -> tuple[dict[str, Any], ControllerState, dict[str, np.ndarray]]:
    """(meta, controller state, last command) of a node checkpoint; ConfigError naming the file
    when it is damaged or was written for another robot, controller, settings or dt than ``expected``."""
    meta, data = read_checkpoint(path, VERSION)
    for key, value in expected.items():
        if meta.get(key) != value:
            raise ConfigError(f"{path}: was written with {key} {meta.get(key)!r}, not {value!r}; "
                              f"start the node as it was or use another --checkpoint folder")
    state = ControllerState.from_arrays(data, prefix="ctrl.", source=str(path))
    command = {k[len("command."):]: v for k, v in data.items() if k.startswith("command.")}
    return meta, state, command
