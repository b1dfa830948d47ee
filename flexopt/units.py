"""Lengths that are implausible in metres: a robot or scene file written in millimetres is refused
in one line instead of run at the scale of metres.

Every length of a model or problem file is in metres. A surgical robot's module is a few
centimetres long and a patient's abdomen well under a metre across, so a module of 22 "m" is a
file written in millimetres. The bounds below are far above any shipped model or scene and far
below what a file in millimetres gives; ``allow_large: true`` in the file lifts them
(docs/robots-and-scenes.md, "Units").
"""
from __future__ import annotations

import math
from typing import Any, Iterator, Mapping

from .errors import ConfigError

#: What every refusal says.
HINT = "lengths are in metres; did you write millimetres?"
#: Largest rest_length of a module, m.
MODULE_LENGTH = 1.0
#: Largest body radius, m (and no larger than rest_length).
RADIUS = 0.2
#: Largest carrier.shaft_length, m.
SHAFT_LENGTH = 1.0
#: Largest coordinate of carrier.base.position, m: the arm's base stands beside the patient.
ARM_BASE = 2.0
#: Farthest an insertion limit may be from the port beyond the body's own length at full
#: elongation, m (the base starts outside at about the body's length).
INSERTION_BEYOND_BODY = 1.0
#: Largest length of a scene, m: every coordinate of an organ's or a zone's center or point and
#: of a tip target, every radius and semi-axis, every amplitude and random radius of the tip path,
#: the tip tolerance (the size of a patient's abdomen).
SCENE = 1.0
#: Largest sensing.noise (a standard deviation), m.
NOISE = 0.05

#: The length keys of each entry of a problem file's lists, and of the tip path's segment kinds.
_ENTRY_KEYS = {"obstacles": ("center", "radius", "semi_axes"),
               "forbidden": ("center", "radius", "semi_axes", "point")}
_SEGMENT_KEYS = {"explore": ("amplitude",), "random": ("radius",), "cut": ("amplitude",)}


def allow_large(source: str, data: Mapping[str, Any]) -> bool:
    """The file's ``allow_large`` key (default false), or a ConfigError naming it."""
    value = data.get("allow_large", False)
    if not isinstance(value, bool):
        raise ConfigError(f"{source}: allow_large must be true or false, got {value!r}")
    return value


def too_large(source: str, key: str, value: float, bound: float, what: str) -> ConfigError:
    """The one-line refusal of ``key``'s ``value`` (m) above ``bound`` (m)."""
    return ConfigError(f"{source}: {key} {value:g} m is more than {bound:g} m ({what}): {HINT} "
                       f"(if it is meant, add allow_large: true to the file)")


def check_robot_lengths(source: str, spec: Any) -> None:
    """Refuse a :class:`flexopt.robot.RobotSpec` whose lengths are implausible in metres, unless
    its ``allow_large``: rest_length, radius (also against rest_length), the insertion limits, and
    on a carrier arm the shaft's length and the arm's base position."""
    if spec.allow_large:
        return
    if spec.rest_length > MODULE_LENGTH:
        raise too_large(source, "rest_length", spec.rest_length, MODULE_LENGTH, "a module's rest length")
    if spec.radius > RADIUS:
        raise too_large(source, "radius", spec.radius, RADIUS, "the body's radius")
    if spec.radius > spec.rest_length:
        raise too_large(source, "radius", spec.radius, spec.rest_length, "rest_length: a module thicker than long")
    if spec.carrier is None:
        body = spec.modules * spec.rest_length * (1 + spec.max_elongation)
        for i, end in enumerate(spec.insertion):
            if abs(end) > body + INSERTION_BEYOND_BODY:
                raise too_large(source, f"insertion[{i}]", abs(end), body + INSERTION_BEYOND_BODY,
                                f"the body's {body:.3g} m at full length + {INSERTION_BEYOND_BODY:g} m, from the port")
        return
    if spec.carrier.shaft_length > SHAFT_LENGTH:
        raise too_large(source, "carrier.shaft_length", spec.carrier.shaft_length, SHAFT_LENGTH, "a rigid shaft")
    for i, x in enumerate(spec.carrier.base_position):
        if abs(x) > ARM_BASE:
            raise too_large(source, f"carrier.base.position[{i}]", abs(x), ARM_BASE, "the arm's base from the port")


def check_scene_lengths(source: str, data: Mapping[str, Any]) -> None:
    """Refuse a problem mapping whose scene lengths are implausible in metres (see :data:`SCENE`,
    :data:`NOISE`), unless its ``allow_large``. Reads the raw mapping before the scene is parsed,
    so that a scene in millimetres is told so before any other check (a target "beyond the
    robot's reach") fires; values that are not numbers are left to the parser's own errors."""
    if allow_large(source, data):
        return
    for key, value in _scene_lengths(data):
        if value > SCENE:
            raise too_large(source, key, value, SCENE, "a patient's abdomen")
    sensing = data.get("sensing")
    noise = _number(sensing.get("noise")) if isinstance(sensing, Mapping) else None
    if noise is not None and noise > NOISE:
        raise too_large(source, "sensing.noise", noise, NOISE, "a sensor's standard deviation")


def _scene_lengths(data: Mapping[str, Any]) -> Iterator[tuple[str, float]]:
    """(key, |value| m) of every number among the length keys of a problem mapping."""
    yield from _numbers("tip_tolerance", data.get("tip_tolerance"))
    for section, keys in _ENTRY_KEYS.items():
        for i, entry in _items(data.get(section)):
            for key in keys:
                yield from _numbers(f"{section}[{i}].{key}", entry.get(key))
    for i, segment in _items(data.get("tip_path")):
        yield from _numbers(f"tip_path[{i}].to", segment.get("to"))
        via = segment.get("via")
        for j, point in enumerate(via if isinstance(via, list) else []):
            yield from _numbers(f"tip_path[{i}].via[{j}]", point)
        for kind, keys in _SEGMENT_KEYS.items():
            body = segment.get(kind)
            for key in keys if isinstance(body, Mapping) else ():
                yield from _numbers(f"tip_path[{i}].{kind}.{key}", body.get(key))


def _items(entries: Any) -> Iterator[tuple[int, Mapping[str, Any]]]:
    """The mappings of a list, with their indices (anything else is the parser's to refuse)."""
    for i, entry in enumerate(entries if isinstance(entries, list) else []):
        if isinstance(entry, Mapping):
            yield i, entry


def _numbers(key: str, value: Any) -> Iterator[tuple[str, float]]:
    """(key, |value|) of a number, (key[i], |value[i]|) of each coordinate of a point (a list of 3
    numbers; any other list is the parser's to refuse, with its own message)."""
    if isinstance(value, list):
        coordinates = [_number(v) for v in value]
        if len(value) == 3 and None not in coordinates:
            yield from ((f"{key}[{i}]", x) for i, x in enumerate(coordinates))
    elif (x := _number(value)) is not None:
        yield key, x


def _number(value: Any) -> float | None:
    """|value| of a finite number, else None."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return None
    return abs(float(value))
