"""Problem files (``problems/*.yaml``): a scene of organs, a robot and what the surgeon does,
read into a flexopt.sim.scene.Problem.

The world frame is the trocar frame (origin at the port, z into the patient); metres, radians,
seconds. Every field is validated when the file is read; a bad file is refused with one line
naming the file, the field and the value.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..control import ControllerSettings
from ..data import shipped_dir
from ..errors import ConfigError
from ..robot import RobotSpec, load_spec
from ..robot.arm import load_arm
from ..units import check_scene_lengths
from ..validation import check_keys, integer, read_yaml, real, vector
from ..control.zones import zone_from_dict
from .geometry import obstacle_from_dict
from .plant.settings import PlantSettings, SensingSettings
from .scene import SEGMENT_KINDS, TIP_TOLERANCE, Problem, Segment, check_along
from .surgeon import check_tip_path

#: Most control steps in one segment (a longer one is a typo in duration or dt, not a scene).
MAX_SEGMENT_STEPS = 10_000_000
#: Largest angle (rad) a joint may turn in one control step at its rate bound: a step
#: linearises the kinematics, whose first-order error grows as angle^2 / 2 (2 % at 0.2 rad).
MAX_STEP_ANGLE = 0.2


def problems_dir() -> Path:
    """The folder of the shipped problem files."""
    return shipped_dir("problems")


def available_problems() -> list[str]:
    """Names of the shipped problems."""
    return sorted(p.stem for p in problems_dir().glob("*.yaml"))


def problem_path(name_or_path: str | Path) -> Path:
    """The file of a shipped problem name, or the path given (a name has no "/" and no .yaml)."""
    text = str(name_or_path)
    path = Path(text)
    if not (text.endswith((".yaml", ".yml")) or "/" in text):
        path = problems_dir() / f"{text}.yaml"
        if not path.is_file():
            raise ConfigError(f"unknown problem {text!r}: give a path to a problem file or one of "
                              f"{', '.join(available_problems())}")
    return path


def load_problem(name_or_path: str | Path) -> Problem:
    """A shipped problem name or a path to a problem file, validated."""
    path = problem_path(name_or_path)
    shown = f"problems/{path.name}" if path.parent.resolve() == problems_dir().resolve() else str(path)
    return problem_from_dict(read_yaml(path), source=shown, base=path.parent)


def problem_from_dict(data: Mapping[str, Any], source: str = "<problem>", base: Path | None = None) -> Problem:
    """Validate a problem mapping; model paths are relative to ``base``."""
    check_keys(source, data, ("name", "robot", "dt", "obstacles", "tip_path"),
               ("controller", "feedback_gain", "description", "forbidden", "plant", "sensing", "tip_tolerance",
                "allow_large"))
    check_scene_lengths(source, data)
    name = data["name"]
    if not isinstance(name, str) or not name:
        raise ConfigError(f"{source}: name must be a non-empty string, got {name!r}")
    if not isinstance(data["robot"], str):
        raise ConfigError(f"{source}: robot must be a model name or a path, got {data['robot']!r}")
    try:
        robot = load_spec(data["robot"], relative_to=base)
    except ConfigError as exc:
        raise ConfigError(f"{source}: robot: {exc}") from None
    dt = real(source, "dt", data["dt"], gt=0, le=1.0)
    obstacles = data["obstacles"]
    if not isinstance(obstacles, list):
        raise ConfigError(f"{source}: obstacles must be a list, got {obstacles!r}")
    obs = tuple(obstacle_from_dict(o, source, f"obstacles[{i}]") for i, o in enumerate(obstacles))
    for i, o in enumerate(obs):
        if o.contains(np.zeros(3), margin=robot.radius):
            raise ConfigError(f"{source}: obstacles[{i}] covers the trocar (the origin lies within "
                              f"one body radius of it): move its center or make it smaller")
    path = data["tip_path"]
    if not isinstance(path, list) or not path:
        raise ConfigError(f"{source}: tip_path must be a non-empty list of segments, got {path!r}")
    segments = tuple(_segment(source, f"tip_path[{i}]", s) for i, s in enumerate(path))
    for i, seg in enumerate(segments[:-1]):
        if seg.kind == "retract":
            raise ConfigError(f"{source}: tip_path[{i}] retract must be the last segment")
    # no tip reaches farther from the port than the farthest base plus every module at full length
    # (on an arm: the shaft's length, as far as the base may go in before the flange would)
    farthest = (max(abs(robot.insertion[0]), abs(robot.insertion[1])) if robot.carrier is None
                else robot.carrier.shaft_length)
    reach = farthest + robot.modules * robot.rest_length * (1 + robot.max_elongation)
    for i, seg in enumerate(segments):
        if seg.duration is not None and seg.duration / dt > MAX_SEGMENT_STEPS:
            raise ConfigError(f"{source}: tip_path[{i}].duration {seg.duration:g} s is more than "
                              f"{MAX_SEGMENT_STEPS} steps of dt = {dt:g} s: shorten it or split the segment")
        named = ([("to", seg.target)] if seg.target else []) + [(f"via[{j}]", v) for j, v in enumerate(seg.via)]
        for where, point in named:
            if np.linalg.norm(point) > reach:
                raise ConfigError(f"{source}: tip_path[{i}].{where} {[float(v) for v in point]} is "
                                  f"{np.linalg.norm(point):.3g} m from the port, beyond the robot's reach "
                                  f"({reach:.3g} m): unreachable tip target; bring it nearer")
            for k, o in enumerate(obs):
                if o.contains(np.asarray(point), margin=0.0):
                    raise ConfigError(f"{source}: tip_path[{i}].{where} {[float(v) for v in point]} lies "
                                      f"inside obstacles[{k}]: unreachable tip target; move it out of the organ")
    controller = data.get("controller") or {}
    if not isinstance(controller, dict):
        raise ConfigError(f"{source}: controller must be a mapping of settings, got {controller!r}")
    settings = ControllerSettings.from_dict(controller, source=f"{source}: controller")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ConfigError(f"{source}: description must be a string, got {description!r}")
    gain = real(source, "feedback_gain", data.get("feedback_gain", 10.0), gt=0)
    check_period(source, dt, gain, settings, robot)
    forbidden = data.get("forbidden") or []
    if not isinstance(forbidden, list):
        raise ConfigError(f"{source}: forbidden must be a list of zones, got {forbidden!r}")
    zones = tuple((real(source, f"forbidden[{i}].from", z.get("from", 0.0), ge=0) if isinstance(z, dict) else 0.0,
                   zone_from_dict(z, source, f"forbidden[{i}]", extra=("from",)))
                  for i, z in enumerate(forbidden))
    for i in range(1, len(zones)):
        if zones[i][0] < zones[i - 1][0]:
            raise ConfigError(f"{source}: forbidden[{i}].from {zones[i][0]:g} s is before forbidden[{i - 1}].from "
                              f"{zones[i - 1][0]:g} s: list the zones in the order they come")
    plant = PlantSettings.from_dict(data.get("plant"), source)
    sensing = SensingSettings.from_dict(data["sensing"], source) if data.get("sensing") is not None else None
    tolerance = real(source, "tip_tolerance", data.get("tip_tolerance", TIP_TOLERANCE), gt=0)
    problem = Problem(name, robot, dt, obs, segments, dict(controller), gain, description, source,
                      forbidden=zones, tip_tolerance=tolerance).with_plant(plant, sensing)
    check_tip_path(problem)
    return problem


def period_bound(feedback_gain: float, settings: ControllerSettings,
                 robot: RobotSpec | None = None) -> tuple[float, str]:
    """The largest sensible control period (s) and why, the smallest of:

    - 1 / feedback_gain and 1 / gain: the surgeon's feedback and the controller's pull toward
      its targets correct ``gain dt`` of their error per step; above 1 the discrete loop
      overshoots, above 2 it diverges (dt = 0.5 s with 10/s left the tip 264 mm off);
    - MAX_STEP_ANGLE / bending_rate and / pivot_rate (on a carrier arm of ``robot``: / its fastest
      joint's URDF velocity limit): the step's linearised kinematics hold while no joint turns
      more than MAX_STEP_ANGLE rad in one step.
    """
    reasons = [
        (1 / feedback_gain, f"the surgeon's feedback_gain {feedback_gain:g}/s x dt must be <= 1 or its "
                            f"correction overshoots"),
        (1 / settings.gain, f"the controller's gain {settings.gain:g}/s x dt must be <= 1 or its "
                            f"correction overshoots"),
        (MAX_STEP_ANGLE / settings.bending_rate, f"bending_rate {settings.bending_rate:g} rad/s x dt must be "
                                                 f"<= {MAX_STEP_ANGLE:g} rad for the step's linearisation"),
    ]
    if robot is None or robot.carrier is None:
        reasons.append((MAX_STEP_ANGLE / settings.pivot_rate, f"pivot_rate {settings.pivot_rate:g} rad/s x dt "
                                                              f"must be <= {MAX_STEP_ANGLE:g} rad for the step's "
                                                              f"linearisation"))
    else:
        arm = load_arm(robot.carrier)
        fastest = int(np.argmax(arm.velocity))
        reasons.append((MAX_STEP_ANGLE / arm.velocity[fastest],
                        f"the arm's {arm.joint_names[fastest]} at its {arm.velocity[fastest]:g} rad/s x dt must be "
                        f"<= {MAX_STEP_ANGLE:g} rad for the step's linearisation"))
    return min(reasons, key=lambda r: r[0])


def check_period(source: str, dt: float, feedback_gain: float, settings: ControllerSettings,
                 robot: RobotSpec | None = None) -> None:
    """Refuse a control period above :func:`period_bound`, in one line saying why."""
    bound, why = period_bound(feedback_gain, settings, robot)
    if dt > bound * (1 + 1e-12):
        raise ConfigError(f"{source}: dt must be <= {bound:.3g} s, got {dt:g}: {why}")


def _segment(source: str, where: str, data: Any) -> Segment:
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: {where} must be a mapping, got {data!r}")
    kinds = [k for k in SEGMENT_KINDS if k in data]
    if len(kinds) != 1:
        raise ConfigError(f"{source}: {where} must have exactly one of {', '.join(SEGMENT_KINDS)}, "
                          f"got keys {sorted(map(str, data))}")
    kind = kinds[0]
    optional = {"to": ("via", "direction"), "retract": ("duration",)}.get(kind, ())
    required = (kind,) if kind == "retract" else (kind, "duration")
    check_keys(source, data, required, optional, prefix=f"{where}.")
    duration = data.get("duration")
    if duration is not None or kind != "retract":  # null means "automatic" for a retraction only
        duration = real(source, f"{where}.duration", duration, gt=0)
    if kind == "to":
        target = tuple(vector(source, f"{where}.to", data["to"], 3))
        via = data.get("via", [])
        if not isinstance(via, list):
            raise ConfigError(f"{source}: {where}.via must be a list of points, got {via!r}")
        vias = tuple(tuple(vector(source, f"{where}.via[{j}]", p, 3)) for j, p in enumerate(via))
        tip_direction = None
        if data.get("direction") is not None:
            d = vector(source, f"{where}.direction", data["direction"], 3)
            if np.linalg.norm(d) == 0:
                raise ConfigError(f"{source}: {where}.direction must not be zero, got {d.tolist()}")
            tip_direction = tuple(d / np.linalg.norm(d))
        return Segment(kind, duration, target=target, via=vias, tip_direction=tip_direction)
    body = data[kind] if data[kind] is not None else {}
    if not isinstance(body, dict):
        raise ConfigError(f"{source}: {where}.{kind} must be a mapping, got {body!r}")
    p = f"{where}.{kind}."
    if kind == "explore":
        check_keys(source, body, ("amplitude", "cycles"), (), prefix=p)
        return Segment(kind, duration, amplitude=real(source, p + "amplitude", body["amplitude"], gt=0),
                       cycles=real(source, p + "cycles", body["cycles"], gt=0))
    if kind == "random":
        check_keys(source, body, ("count", "radius"), ("seed",), prefix=p)
        return Segment(kind, duration, count=integer(source, p + "count", body["count"], ge=1, le=10000),
                       radius=real(source, p + "radius", body["radius"], gt=0),
                       seed=integer(source, p + "seed", body.get("seed", 0), ge=0))
    if kind == "cut":
        check_keys(source, body, ("direction", "amplitude", "cycles"), (), prefix=p)
        direction = vector(source, p + "direction", body["direction"], 3)
        if np.linalg.norm(direction) == 0:
            raise ConfigError(f"{source}: {p}direction must not be zero, got {direction.tolist()}")
        return Segment(kind, duration, direction=tuple(direction / np.linalg.norm(direction)),
                       amplitude=real(source, p + "amplitude", body["amplitude"], gt=0),
                       cycles=real(source, p + "cycles", body["cycles"], gt=0))
    check_keys(source, body, (), ("speed", "along"), prefix=p)
    along = check_along(f"{source}: {p}along", body.get("along", "recorded"))
    return Segment(kind, duration, speed=real(source, p + "speed", body.get("speed", 0.02), gt=0), along=along)
