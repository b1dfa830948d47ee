"""Forbidden zones in a run, on the scene's side: the warning before the run when a zone lies on
the surgeon's scripted tip path or covers the start pose, the body's clearance from the zones in
force at each step, and the zones with their times as ``trajectory.npz`` saves them.

Distances are exact and signed (negative: inside), in m: spheres and half-spaces in closed form,
ellipsoids by coal (as the organs, flexopt.sim.geometry: its GJK separation holds to about 1 um). The body is the tube of the robot's
radius around its backbone inside the patient (the rigid shaft too, once inside).
"""
from __future__ import annotations

import math
import warnings
from typing import Sequence

import numpy as np

from ..control.zone_log import ZoneSpan
from ..control.zones import Zone
from ..errors import ZoneWarning
from .geometry import ClearanceModel, Obstacle
from .scene import Problem
from .surgeon import tip_trace


class ZoneDistance:
    """Exact signed distances (m) of the robot's tube, or of spheres of its radius, to one zone."""

    def __init__(self, zone: Zone, radius: float):
        self.zone, self.radius = zone, radius
        self._model = (ClearanceModel((Obstacle(zone.center, zone.semi_axes, zone.rotation),), radius)
                       if zone.type == "ellipsoid" else None)

    def points(self, points: np.ndarray) -> np.ndarray:
        """(n,) signed distance of a sphere of the body radius at each of ``points`` (n, 3) m."""
        if self._model is None:  # Zone.signed_distance is exact for these two
            return self.zone.signed_distance(points)[0] - self.radius
        return self._model.points(points)

    def tube(self, points: np.ndarray) -> float:
        """The smallest signed distance of the tube around the polyline ``points`` (S, 3) m
        (+inf without points; one point: its sphere)."""
        points = np.asarray(points, float)
        if len(points) == 0:
            return math.inf
        if len(points) == 1 or self.zone.type == "halfspace":  # a half-space is nearest at a vertex
            return float(self.points(points).min())
        if self.zone.type == "sphere":  # the segments' nearest points to the centre
            a, ab = points[:-1], np.diff(points, axis=0)
            rel = np.asarray(self.zone.center) - a
            t = np.clip(np.einsum("ij,ij->i", rel, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300), 0, 1)
            nearest = np.linalg.norm(rel - t[:, None] * ab, axis=1)
            return float(nearest.min()) - self.zone.radius - self.radius
        return self._model.minimum(points)


class ZoneClearance:
    """The body's clearance from the zones in force at a step (the ``zone_clearance`` column)."""

    def __init__(self, radius: float):
        self.radius = radius
        self._distances: dict[Zone, ZoneDistance] = {}

    def __call__(self, zones: Sequence[Zone], inside: np.ndarray) -> float:
        """Smallest signed distance (m) between the tube around ``inside`` (S, 3), the backbone
        inside the patient, and ``zones``; +inf with none."""
        best = math.inf
        for zone in zones:
            if zone not in self._distances:
                self._distances[zone] = ZoneDistance(zone, self.radius)
            best = min(best, self._distances[zone].tube(inside))
        return best


def zone_name(index: int, zone: Zone) -> str:
    """"forbidden[i] (sphere at [x, y, z] m)", as the warnings name a zone of the problem file."""
    where = "through" if zone.type == "halfspace" else "at"
    return f"forbidden[{index}] ({zone.type} {where} {[round(float(c), 4) for c in zone.center]} m)"


def path_entries(problem: Problem, start: np.ndarray) -> list[str]:
    """One line per zone of ``problem.forbidden`` that the scripted tip path (the surgeon's
    reference at every control step, the tip a sphere of the body radius) enters once the zone
    holds, or that the body at rest ``start`` (its backbone inside the patient, (S, 3) m) is in
    when it comes at t = 0: the zone, the first time (s from the run's start) and how deep."""
    if not problem.forbidden:
        return []
    radius = problem.robot.radius
    zones = [(i, start_time, ZoneDistance(zone, radius)) for i, (start_time, zone) in enumerate(problem.forbidden)]
    found: dict[int, str] = {}
    for i, start_time, distance in zones:
        depth = distance.tube(start) if start_time <= 0 else math.inf
        if depth < 0:
            found[i] = (f"{problem.source}: {zone_name(i, distance.zone)} covers the start pose: the body at "
                        f"rest is {-1e3 * depth:.1f} mm inside it at t = 0.00 s")
    offset = 0.0
    organs = ClearanceModel(problem.obstacles, radius)  # random segments draw their targets clear of them
    for index, times, samples in tip_trace(problem.tip_path, organs, problem.source, problem.dt):
        absolute = offset + times
        for i, start_time, distance in zones:
            if i in found:
                continue
            held = absolute + 1e-9 >= start_time
            depth = distance.points(samples[held]) if held.any() else np.zeros(0)
            inside = np.flatnonzero(depth < 0)
            if inside.size:
                j = int(inside[0])
                found[i] = (f"{problem.source}: {zone_name(i, distance.zone)} lies on the scripted tip path: "
                            f"tip_path[{index}] ({problem.tip_path[index].kind}) takes the tip (a sphere of the "
                            f"body radius, {1e3 * radius:g} mm) into it at t = {absolute[held][j]:.2f} s, up to "
                            f"{-1e3 * depth.min():.1f} mm deep; a controller told the zone stops the tip at its boundary")
        offset += max(1, int(round(problem.tip_path[index].duration / problem.dt))) * problem.dt
    return [found[i] for i in sorted(found)]


def warn_zones_on_path(problem: Problem, start: np.ndarray) -> None:
    """A ZoneWarning for each line of :func:`path_entries` (shown on stderr)."""
    for line in path_entries(problem, start):
        warnings.warn(line, ZoneWarning, stacklevel=3)


def zone_arrays(spans: Sequence[ZoneSpan], steps: int) -> dict[str, np.ndarray]:
    """The zones given in a run of ``steps`` control steps and when they held, as
    ``trajectory.npz`` saves them (one entry a zone, in the order given; fields a kind does not
    use hold the Zone defaults): zone_types, zone_centers (m; a half-space's point),
    zone_radii (m), zone_semi_axes (m), zone_rotations (rad), zone_normals, zone_from (s) and
    zone_from_step (the first step it holds at), zone_until (s, +inf while it held to the end)
    and zone_until_step (the first step it no longer holds at; ``steps`` if it held to the end)."""
    zones = [s.zone for s in spans]
    return {
        "zone_types": np.array([z.type for z in zones], dtype=str),
        "zone_centers": np.array([z.center for z in zones], float).reshape(-1, 3),
        "zone_radii": np.array([z.radius for z in zones], float),
        "zone_semi_axes": np.array([z.semi_axes for z in zones], float).reshape(-1, 3),
        "zone_rotations": np.array([z.rotation for z in zones], float).reshape(-1, 3),
        "zone_normals": np.array([z.normal for z in zones], float).reshape(-1, 3),
        "zone_from": np.array([s.from_time for s in spans], float),
        "zone_from_step": np.array([s.from_step for s in spans], int),
        "zone_until": np.array([math.inf if s.until_time is None else s.until_time for s in spans], float),
        "zone_until_step": np.array([steps if s.until_step is None else s.until_step for s in spans], int),
    }


def saved_spans(arrays) -> list[ZoneSpan]:
    """The spans of :func:`zone_arrays` read back (none from a run file without zones)."""
    if "zone_types" not in arrays:
        return []
    out = []
    for k, kind in enumerate(arrays["zone_types"]):
        zone = Zone(str(kind), center=_t3(arrays["zone_centers"][k]), radius=float(arrays["zone_radii"][k]), semi_axes=_t3(arrays["zone_semi_axes"][k]),
                    rotation=_t3(arrays["zone_rotations"][k]), normal=_t3(arrays["zone_normals"][k]))
        until = float(arrays["zone_until"][k])
        held = math.isinf(until)  # to the end of the run
        out.append(ZoneSpan(zone, int(arrays["zone_from_step"][k]), float(arrays["zone_from"][k]),
                            None if held else int(arrays["zone_until_step"][k]), None if held else until))
    return out


def _t3(values) -> tuple[float, float, float]:
    return tuple(float(v) for v in values)
