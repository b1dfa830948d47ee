"""Checkpoints of a run (``DIR/checkpoint.npz``): a killed run continues where it was.

A checkpoint holds the controller's whole state (flexopt.control.state), the simulator's
position in the tip path (segment, step in segment, the segment's start reference, the
retraction in progress with what rebuilds its learned path), q, t and the tip, all as
float64/int/bool arrays (bit-exact). The recorded rows go to chunk files beside it
(``checkpoint.rows/000000100.npz`` holds rows 100 onwards up to the next chunk), each written
once: a checkpoint writes only the rows since the previous one, so a long run's checkpoints
cost time linear in its length. Every file is written atomically and the checkpoint, written
last, names the chunks it covers, so a crash leaves the previous checkpoint intact and whole.
A resumed run issues the same commands as an uninterrupted one and writes the same
trajectory.npz and metrics.json (step times aside).
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..control import ControllerSettings
from ..control.state import ControllerState, atomic_savez, load_npz
from ..errors import ConfigError
from .history import pack_history, unpack_history
from .record import status_array
from .scene import Problem
from .retrace import RecordedRoute
from .retraction_phase import RetractionState
from .simulator import Simulation

CHECKPOINT = "checkpoint.npz"
#: Version of the checkpoint layout; a file of another version is refused.
VERSION = 2

_RETRACTION_ARRAYS = ("q0", "start_tip")
_RETRACTION_NUMBERS = ("distance0", "distance", "k", "first_row", "stalled", "route_u")
#: Kept only when set (None otherwise).
_RETRACTION_OPTIONAL = ("previous", "swept", "exit_u")


def fingerprint(problem: Problem) -> str:
    """sha256 of the scene (every field but the file name it was read from): a checkpoint is
    resumed only on the scene that wrote it."""
    return hashlib.sha256(repr(dataclasses.replace(problem, source="")).encode()).hexdigest()


def checkpoint_arrays(sim: Simulation, chunks: list[list[Any]],
                      run: Mapping[str, Any] | None = None) -> dict[str, np.ndarray]:
    """Everything ``sim`` needs to continue but its rows, as arrays; ``chunks`` lists the row
    chunk files [first row, end row, file name] that hold its rows (see the module docstring).
    ``run``: what started it (JSON: the problem file, the --set overrides), so that
    ``flexopt run --resume DIR`` needs nothing else."""
    meta = {"version": VERSION, "problem": fingerprint(sim.problem), "controller": sim.controller_name,
            "steps": sim.steps, "segment": sim.segment, "k": sim.k, "chunks": chunks,
            "retraction": sim.retraction, "retracting": sim.retraction_state is not None,
            "run": dict(run or {})}
    out: dict[str, np.ndarray] = {"meta": np.array(json.dumps(meta)), "q": sim.q, "tip": sim.tip,
                                  "reference": np.asarray(sim.reference, float), "t": np.array(sim.t)}
    out.update(sim.ctrl.state().to_arrays(prefix="ctrl."))
    out.update(pack_history(sim.mixture_history))
    if sim.shapes is not None:
        out["shape_rows"] = np.asarray(sim.shapes.rows, dtype=np.int64)
    r = sim.retraction_state
    if r is not None:
        for key in _RETRACTION_ARRAYS:
            out[f"retraction.{key}"] = getattr(r, key)
        for key in _RETRACTION_NUMBERS:
            out[f"retraction.{key}"] = np.array(getattr(r, key))
        for key, value in r.mixture.items():
            out[f"retraction.mixture.{key}"] = value
        for key in _RETRACTION_OPTIONAL:
            if getattr(r, key) is not None:
                out[f"retraction.{key}"] = np.asarray(getattr(r, key))
        if r.route is not None:
            out["retraction.route"], out["retraction.route_arc"] = r.route.waypoints, r.route.arc
    return out


def _rows(sim: Simulation, first: int, end: int) -> dict[str, np.ndarray]:
    return {key: status_array(values[first:end]) if key == "status" else np.asarray(values[first:end])
            for key, values in sim.rows.items()}


def save_checkpoint(sim: Simulation, path: str | Path, run: Mapping[str, Any] | None = None) -> Path:
    """Write the checkpoint of ``sim`` atomically to ``path`` (.npz), after a chunk file with
    the rows recorded since its previous checkpoint (``sim.row_chunks``, which this extends);
    ``run`` as in :func:`checkpoint_arrays`."""
    path = Path(path)
    first = sim.row_chunks[-1][1] if sim.row_chunks else 0
    if sim.steps > first:
        name = f"{path.stem}.rows/{first:09d}.npz"
        atomic_savez(path.parent / name, _rows(sim, first, sim.steps))
        sim.row_chunks.append([first, sim.steps, name])
    return atomic_savez(path, checkpoint_arrays(sim, sim.row_chunks, run))


def read_checkpoint(path: str | Path, version: int = VERSION) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """(meta, arrays) of a checkpoint file; ConfigError naming the file when it is missing,
    damaged or of another ``version`` (a run's; flexopt.ros.node_checkpoint's for a node's)."""
    data = load_npz(path)
    try:
        meta = json.loads(str(data["meta"]))
    except (KeyError, ValueError):
        raise ConfigError(f"{path}: is not a flexopt checkpoint (no readable meta entry)") from None
    if meta.get("version") != version:
        raise ConfigError(f"{path}: checkpoint version {meta.get('version')!r} is not {version}")
    return meta, data


def _shown(value: Any) -> str:
    return "null" if value is None else json.dumps(value) if isinstance(value, (list, bool)) else str(value)


def resume(path: str | Path, problem: Problem, controller: str = "qp",
           overrides: Mapping[str, Any] | None = None) -> Simulation:
    """The simulation of ``problem`` continued from the checkpoint at ``path``; refused (ConfigError
    naming the file) when it was written for another scene, controller or settings."""
    meta, data = read_checkpoint(path)
    if problem.plant.type != "kinematic" or problem.sensing_settings().type != "exact":
        raise ConfigError(f"{path}: a run on the {problem.plant.type} plant with "
                          f"{problem.sensing_settings().type} sensing cannot be resumed (the rod's and the "
                          f"sensor's state are not in checkpoints); run it again")
    if meta["problem"] != fingerprint(problem):
        raise ConfigError(f"{path}: was written for another scene than {problem.source}")
    if meta["controller"] != controller:
        raise ConfigError(f"{path}: was written by controller {meta['controller']!r}, not {controller!r}")
    saved = ControllerState.from_arrays(data, prefix="ctrl.", source=str(path)).settings
    now = ControllerSettings.from_dict({**problem.controller, **dict(overrides or {})},
                                       source=f"{problem.source}: controller").to_dict()
    differ = [f"{key}: {_shown(saved.get(key))} vs {_shown(now[key])}" for key in now if saved.get(key) != now[key]]
    if differ:
        raise ConfigError(f"{path}: was written with other controller settings ({', '.join(differ)}; "
                          f"checkpoint vs now)")
    sim = Simulation(problem, controller, overrides)
    try:
        sim.ctrl.restore(ControllerState.from_arrays(data, prefix="ctrl.", source=str(path)))
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc} (were the --set overrides the same?)") from None
    try:
        sim.q = np.array(data["q"], float)
        # exact sensing (the only one resumed) reads the command itself
        sim.q_measured = sim.sensor.reset(sim.plant.reset(sim.q), sim.q)
        sim.tip = np.array(data["tip"], float)
        sim.reference = np.array(data["reference"], float)
        sim.t = float(data["t"])
        sim.segment, sim.k = int(meta["segment"]), int(meta["k"])
        sim.retraction = dict(meta["retraction"])
        sim.rows = {key: [] for key in Simulation.COLUMNS}
        sim.row_chunks = [list(c) for c in meta["chunks"]]
        sim.mixture_history = unpack_history(data) or sim.mixture_history  # older files: the initial one
        for first, end, name in meta["chunks"]:
            chunk = load_npz(Path(path).parent / name)
            if len(chunk["t"]) != end - first:
                raise ConfigError(f"{path}: row chunk {name} holds {len(chunk['t'])} rows, not {end - first}")
            for key in Simulation.COLUMNS:
                sim.rows[key].extend(chunk[key])
        if sim.shapes is not None:
            kept = data["shape_rows"]
            sim.shapes.restore(kept, sim.rows["q"][int(kept[-1])] if len(kept) else None)
        if meta["retracting"]:
            head = "retraction.mixture."
            mixture = {key[len(head):]: data[key] for key in data if key.startswith(head)}
            optional = {key: data.get(f"retraction.{key}") for key in _RETRACTION_OPTIONAL}
            if optional["exit_u"] is not None:
                optional["exit_u"] = float(optional["exit_u"])
            if "retraction.route" in data:
                optional["route"] = RecordedRoute(data["retraction.route"], data["retraction.route_arc"])
            sim.retraction_state = r = RetractionState(
                data["retraction.q0"], mixture, data["retraction.start_tip"],
                float(data["retraction.distance0"]), float(data["retraction.distance"]),
                int(data["retraction.k"]), int(data["retraction.first_row"]),
                stalled=int(data["retraction.stalled"]) if "retraction.stalled" in data else 0,
                route_u=float(data["retraction.route_u"]) if "retraction.route_u" in data else 0.0, **optional)
            # the retraction's limits and task are the simulator's, not in the controller's state;
            # its hold on the swept space is (it may have been let go)
            sim._straighten(True, r.previous, hold=getattr(sim.ctrl, "held", False))
            if r.route is not None:
                sim._follow_route(r)
    except KeyError as exc:
        raise ConfigError(f"{path}: checkpoint is missing {exc.args[0]}") from None
    if len(sim.rows["t"]) != meta["steps"] or sim.q.shape != (sim.robot.n_dof,):
        raise ConfigError(f"{path}: checkpoint is inconsistent (rows or q do not match its step count)")
    return sim
