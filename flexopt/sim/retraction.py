"""The tip's reference of the automatic retraction's exit (paper §6.2), planned at its start.

The tip comes back along a path of its distance from the trocar: the learned path (the LQR curve
of the GMR, flexopt.control.reference), as the paper does (``along: learned``), or the recorded
route's own tip path over its last two module lengths (``along: recorded``, flexopt.sim.retrace),
except at the end: constant-curvature modules leave through a point-like port
straight (flexopt.control.limits.port), so once the last module's base is at the port the whole
body inside is that one module, straight, and its tip lies on a ray from the trocar within the
carrier's tilt. The learned path need not come back to such a ray (the tip may have entered
sideways), and a body held to it there has no way out. So the reference leaves the path for a ray
from the trocar, blending over the ``blend`` (m) before the distance ``exit`` (m, the last
module's nominal length): the tip reaches the ray as the last module reaches the port, planned,
not discovered when the rows become infeasible. The ray points where the path is at ``exit``,
tilted back toward the insertion axis to within ``tilt`` (rad) of it.

With the space the body swept on the way in (flexopt.learning.swept), the ray is the one of that
space (the body may have entered along another line than its learned path's direction at the
exit: blending toward that direction took a 2-module tip 4-5 mm off everything the body had
swept, onto an organ, in benchmarks/retraction.py's corner scenes), and the blend is kept within
a distance of the space. Distances are the tip's distance from the trocar along the manipulator;
units m, rad.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..control.reference import LearnedPath
from ..learning.swept import SweptSpace
from .surgeon import min_jerk


@dataclass(frozen=True)
class RetractionPath:
    """distance (m) -> tip reference (m), and its unit tangent: the learned path down to
    ``exit + blend``, then blended into the ray ``distance * ray`` (see the module docstring),
    the blend kept within ``within`` (m) of the swept ``space`` if one is given."""

    learned: LearnedPath
    exit: float
    blend: float
    ray: np.ndarray
    space: SweptSpace | None = None
    within: float = 0.0

    @classmethod
    def plan(cls, learned: LearnedPath, exit: float, blend: float, tilt: float,
             space: SweptSpace | None = None, within: float = 0.0) -> "RetractionPath":
        """The path for a learned path, the last module's length ``exit`` (m), a ``blend`` (m)
        and the largest tilt of the ray from the insertion axis (rad). With the swept ``space``
        (flexopt.learning.swept), the ray is the one within the tilt whose first ``exit`` lies
        nearest it (the largest distance of its points, among the path's own ray and the
        directions of the vertices there), and the blend is kept within ``within`` (m) of it."""
        axis = np.array([0.0, 0.0, 1.0])
        toward = learned(exit)
        norm = float(np.linalg.norm(toward))
        ray = _tilted(toward / norm if norm > 1e-9 else axis, axis, tilt)
        if space is not None and len(space):
            ray = _nearest_ray(space, ray, axis, exit, tilt)
        return cls(learned, float(exit), float(blend), ray, space, float(within))

    def weight(self, distance: float) -> float:
        """How much of the ray the reference is at ``distance`` (0: the learned path, 1: the ray)."""
        return float(min_jerk(np.clip((self.exit + self.blend - distance) / self.blend, 0.0, 1.0)))

    def __call__(self, distance: float) -> np.ndarray:
        w = self.weight(distance)
        on_ray = max(distance, 0.0) * self.ray
        if w >= 1.0:
            return on_ray
        point = (1.0 - w) * self.learned(distance) + w * on_ray
        if self.space is not None and w > 0.0:
            return _within(self.space, point[None], self.within)[0]
        return point

    def direction(self, distance: float) -> np.ndarray:
        """The unit tangent the tip is commanded at ``distance`` (m), pointing away from the port:
        the learned path's, the ray, or between them by the blend's weight (the blended
        position's own derivative would add the weight's rate times the gap between the two, a
        turn that no body could follow)."""
        w = self.weight(distance)
        if w >= 1.0:
            return self.ray.copy()
        d = (1.0 - w) * self.learned.direction(distance) + w * self.ray
        norm = float(np.linalg.norm(d))
        return d / norm if norm > 1e-9 else self.ray.copy()


def _within(space: SweptSpace, points: np.ndarray, within: float) -> np.ndarray:
    """``points`` (n, 3) m, each further than ``within`` (m) from its nearest vertex of ``space``
    moved onto the sphere of that radius about it."""
    vertex, distance = space.nearest(points)
    far = distance > within
    out = points.copy()
    out[far] = vertex[far] + within * (points[far] - vertex[far]) / distance[far, None]
    return out


def _tilted(ray: np.ndarray, axis: np.ndarray, tilt: float) -> np.ndarray:
    """The unit ``ray`` turned back toward ``axis``, in the plane of both, to within ``tilt``
    (rad) of it."""
    angle = float(np.arccos(np.clip(ray @ axis, -1.0, 1.0)))
    if angle <= tilt:
        return ray
    side = ray - (ray @ axis) * axis
    return np.cos(tilt) * axis + np.sin(tilt) * side / np.linalg.norm(side)


#: Points along a candidate exit ray, and candidate directions (at most), scored on the space.
RAY_SAMPLES, RAY_CANDIDATES = 16, 400


def _nearest_ray(space: SweptSpace, ray: np.ndarray, axis: np.ndarray, exit: float, tilt: float) -> np.ndarray:
    """Of ``ray`` and the directions (tilted to within ``tilt`` rad of ``axis``) of the vertices
    between exit / 2 and exit (m) from the trocar, the one whose points up to ``exit`` lie
    nearest the swept ``space``: the least largest distance (``ray`` itself on a tie)."""
    vertices = space.vertices
    reach = np.linalg.norm(vertices, axis=1)
    picked = vertices[(reach >= exit / 2) & (reach <= exit)]
    if len(picked) > RAY_CANDIDATES:  # evenly over the space, not over the first traces
        picked = picked[np.linspace(0, len(picked) - 1, RAY_CANDIDATES).astype(int)]
    candidates = [ray] + [_tilted(v / np.linalg.norm(v), axis, tilt) for v in picked]
    t = np.linspace(0.0, exit, RAY_SAMPLES + 1)[1:]
    points = np.concatenate([t[:, None] * c for c in candidates])
    worst = space.nearest(points)[1].reshape(len(candidates), RAY_SAMPLES).max(axis=1)
    return candidates[int(np.argmin(worst))]


