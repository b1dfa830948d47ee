"""``flexopt node`` and ``flexopt robot-sim``: the controller and a simulated robot over ROS 2's DDS."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from .options import Command
from .run import _Stopped, _StopOnSignal

_DDS = ("DDS: CYCLONEDDS_URI if set, else flexopt's loopback configuration (this machine only; "
        "docs: ROS 2). Topics, types and QoS: docs/ros2.md.")


def register(command: Command) -> None:
    """Add the ``node`` and ``robot-sim`` commands."""
    p = command("node", "run the controller as a ROS 2 node on a DDS domain until SIGINT or SIGTERM")
    p.epilog = _DDS
    p.add_argument("robot", help="a model name from models/ or a path to a model file")
    p.add_argument("--domain", type=int, required=True, metavar="N", help="the DDS domain (ROS_DOMAIN_ID), 0-232")
    p.add_argument("--controller", default="qp", help="qp, pinv, closest or ik")
    p.add_argument("--settings", metavar="FILE", help="a YAML mapping of controller settings (a problem's "
                   "controller section; flexopt list settings) (default: the robot's defaults)")
    p.add_argument("--dt", type=float, default=0.01, metavar="S", help="the control period, s")
    p.add_argument("--deadline", type=int, default=5, metavar="STEPS",
                   help="periods without a state after which the status says state_lost, and beyond which "
                        "a tip command is too old to use")
    p.add_argument("--markers-every", type=int, default=10, metavar="N",
                   help="publish the body's markers every N steps (0: never)")
    p.add_argument("--record", metavar="FILE.mcap", help="record every message sent and received to MCAP")
    p.add_argument("--checkpoint", metavar="DIR", help="save the controller after every step to DIR/node.npz "
                   "and resume from it when it is there")
    p.set_defaults(func=_node)

    p = command("robot-sim", "play a problem's surgeon and robot against a flexopt node over DDS; write its results")
    p.epilog = _DDS
    p.add_argument("problem", help="a problem name from problems/ or a path to a problem file")
    p.add_argument("--domain", type=int, required=True, metavar="N", help="the DDS domain of the node, 0-232")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder: trajectory.npz and metrics.json")
    p.add_argument("--force", action="store_true", help="replace a previous run in the output folder")
    p.add_argument("--realtime", action="store_true",
                   help="pace the steps at the problem's dt on the wall clock (default: lockstep, which "
                        "waits for each command and reproduces flexopt run)")
    p.add_argument("--timeout", type=float, default=60.0, metavar="S",
                   help="seconds to wait for the node (and, in lockstep, for each command)")
    p.add_argument("--deadline", type=int, default=5, metavar="STEPS",
                   help="with --realtime: periods without a command after which the robot says link_lost "
                        "(it holds its pose from the first missed period)")
    p.add_argument("--record", metavar="FILE.mcap", help="record every message sent and received to MCAP")
    p.set_defaults(func=_robot_sim)


def _positive(flag: str, value: float) -> None:
    if not value > 0:
        raise ConfigError(f"{flag} must be > 0, got {value}")


def _open_bus(domain: int, record: str | None) -> tuple[Any, Any]:
    from ..ros.bus import Bus, check_domain
    from ..ros.recorder import McapRecorder

    check_domain(domain)
    recorder = McapRecorder(record) if record else None
    return Bus(domain, recorder), recorder


def _settings(path: str | None) -> dict[str, Any]:
    if path is None:
        return {}
    from ..validation import parse_yaml

    try:
        data = parse_yaml(Path(path).read_text())
    except OSError as exc:
        raise ConfigError(f"--settings {path}: cannot be read ({exc.strerror or exc})") from None
    except Exception as exc:  # yaml's errors: a file that is not YAML
        raise ConfigError(f"--settings {path}: is not YAML ({type(exc).__name__})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"--settings {path}: must hold a mapping of controller settings (flexopt list settings)")
    from ..control import ControllerSettings

    ControllerSettings.from_dict(data, source=f"--settings {path}")
    return data


def _node(args: argparse.Namespace) -> int:
    from ..control import CONTROLLERS
    from ..robot import load_robot
    from ..ros.bus import refuse_second
    from ..ros.node import ControllerNode

    if args.controller not in CONTROLLERS or args.controller == "oracle":
        raise ConfigError(f"--controller {args.controller!r}: choose qp, pinv, closest or ik")
    _positive("--dt", args.dt)
    _positive("--deadline", args.deadline)
    settings = _settings(args.settings)
    robot = load_robot(args.robot)
    bus, recorder = _open_bus(args.domain, args.record)
    try:
        refuse_second(bus, "/joint_commands", "a node")
        node = ControllerNode(robot, bus, args.controller, settings, args.dt,
                              Path(args.checkpoint) if args.checkpoint else None, args.deadline, args.markers_every)
        print(f"flexopt node: {args.controller} on {robot.spec.name}, dt {args.dt} s, DDS domain {args.domain}; "
              f"waiting for /joint_states and /tip_cmd (Ctrl-C to stop)", file=sys.stderr, flush=True)
        with _StopOnSignal() as stop:
            node.run(lambda: stop.signal is not None)
        print(f"flexopt node: stopped by signal {stop.signal} after {node.steps} steps"
              + (f"; {node.checkpoint} holds step {node.steps}" if node.checkpoint else ""), file=sys.stderr)
        return 0
    finally:
        bus.close()
        if recorder is not None:
            recorder.close()


def _robot_sim(args: argparse.Namespace) -> int:
    from .. import outputs
    from ..ros.bus import refuse_second
    from ..ros.robot_sim import check_supported, run_robot
    from ..sim import load_problem
    from .summary import summary

    _positive("--timeout", args.timeout)
    _positive("--deadline", args.deadline)
    problem = load_problem(args.problem)
    check_supported(problem)
    out = Path(args.out)
    outputs.prepare(out, "run", args.force)
    bus, recorder = _open_bus(args.domain, args.record)
    stop = _StopOnSignal()

    def on_step(sim: Any) -> None:
        if stop.signal is not None:
            raise _Stopped()

    try:
        refuse_second(bus, "/joint_states", "a robot")
        started = time.monotonic()
        with stop:
            metrics = run_robot(problem, bus, out, args.realtime, args.timeout, args.deadline, on_step,
                                lambda: stop.signal is not None)
    except _Stopped:
        print(f"flexopt robot-sim: stopped by signal {stop.signal}; no results written", file=sys.stderr)
        return 128 + stop.signal
    finally:
        bus.close()
        if recorder is not None:
            recorder.close()
    print(summary(metrics))
    link = metrics["link"]
    lat = link.get("latency_ms")
    shown = f"; latency median {lat['median']:.2f} ms, p99 {lat['p99']:.2f} ms" if lat and args.realtime else ""
    lost = {k: link[k] for k in ("command_late", "link_lost", "refused", "stale") if link.get(k)}
    print(f"  link              {link['mode']}, {link['answered_steps']} commands in {time.monotonic() - started:.1f} s"
          f"{shown}{'; ' + ', '.join(f'{k} {v}' for k, v in lost.items()) if lost else ''}")
    print(f"  written           {out}/trajectory.npz, {out}/metrics.json")
    return 0
