"""``flexopt robot-sim``: a problem's surgeon and plant on the robot's side of a DDS link.

The scripted tip reference, the plant, the sensing and the record are flexopt.sim's
(:class:`~flexopt.sim.Simulation`); only the controller is the node's, across the wire
(flexopt.ros.remote). In lockstep the run is the one ``flexopt run`` makes with the node's
controller, and it writes the same ``trajectory.npz`` and ``metrics.json``, with the link's
figures added under ``metrics["link"]``: the counts of what was dropped or refused and, with
--realtime, the latency from the state's stamp to the command's arrival (median and p99, ms).
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..control import ControllerSettings
from ..errors import ConfigError
from ..sim import Simulation
from ..sim.metrics import write_run
from ..sim.scene import Problem
from .bus import Bus
from .remote import LinkError, RemoteController


def check_supported(problem: Problem) -> None:
    """ConfigError when the problem needs what does not travel: a retraction (it plans with the
    controller's own tasks) or a tip direction (``/tip_cmd`` carries a velocity)."""
    for i, segment in enumerate(problem.tip_path):
        if segment.kind == "retract":
            raise ConfigError(f"{problem.source}: tip_path[{i}] is a retraction, which plans with the controller's "
                              f"own tasks; robot-sim runs the other segments (run this problem with flexopt run)")
        if segment.tip_direction is not None:
            raise ConfigError(f"{problem.source}: tip_path[{i}] sets tip_direction, which /tip_cmd does not carry "
                              f"(a TwistStamped's linear velocity); run this problem with flexopt run")


def check_node(identity: dict[str, Any], problem: Problem, dt: float, realtime: bool) -> None:
    """LinkError when the node cannot reproduce ``flexopt run`` on ``problem``: another robot,
    period or settings, or (in lockstep) a controller that has already taken steps."""
    if identity["robot"] != problem.robot.name:
        raise LinkError(f"the node drives robot {identity['robot']!r}, {problem.source} robot {problem.robot.name!r}: "
                        f"start it as flexopt node {problem.robot.name}")
    if abs(identity["dt"] - dt) > 1e-12:
        raise LinkError(f"the node runs at dt {identity['dt']} s, {problem.source} at {dt} s: start it with --dt {dt}")
    wanted = ControllerSettings.from_dict(problem.controller, source=f"{problem.source}: controller").to_dict()
    differ = sorted(k for k in wanted if identity["settings"].get(k) != wanted[k])
    if differ:
        raise LinkError(f"the node's controller settings differ from {problem.source}'s controller section in "
                        f"{', '.join(differ[:5])}: start it with --settings holding that section")
    if identity["steps"] and not realtime:
        raise LinkError(f"the node has taken {identity['steps']} steps already (a checkpoint or another robot); "
                        f"a lockstep run needs a fresh node: restart it without --checkpoint")


def run_robot(problem: Problem, bus: Bus, out: Path, realtime: bool = False, timeout: float = 60.0,
              deadline: int = 5, on_step: Callable[[Simulation], None] | None = None,
              stopped: Callable[[], bool] = lambda: False) -> dict[str, Any]:
    """Play ``problem`` against the node on ``bus``; write ``out``/trajectory.npz and metrics.json;
    the metrics (with ``link``). ``stopped()`` true ends a wait for the node (KeyboardInterrupt)."""
    check_supported(problem)
    from ..robot import Robot

    remote = RemoteController(bus, Robot(problem.robot), problem.dt, realtime, timeout, deadline, stopped=stopped)
    identity = remote.connect()
    check_node(identity, problem, problem.dt, realtime)
    remote.log(f"node found: {identity['controller']} on {identity['robot']}; running {problem.name} "
               f"({'real time' if realtime else 'lockstep'})")
    sim = Simulation(problem, identity["controller"], ctrl=remote)
    record = sim.run(on_step)
    metrics = write_run(record, out)
    metrics["link"] = link_figures(remote, realtime)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    return metrics


def link_figures(remote: RemoteController, realtime: bool) -> dict[str, Any]:
    """The link's counts and latencies (ms, from the state's stamp to the command's arrival)."""
    lat = np.asarray(remote.latency_ns, float) / 1e6
    out: dict[str, Any] = {"mode": "realtime" if realtime else "lockstep", "deadline_steps": remote.deadline,
                           "answered_steps": int(lat.size), **{k: int(v) for k, v in sorted(remote.counts.items())}}
    if lat.size:
        out["latency_ms"] = {"median": float(np.median(lat)), "p99": float(np.percentile(lat, 99)),
                             "max": float(lat.max())}
    return out
