"""The tip's reference of the automatic retraction (paper §6.2), planned at its start.

The tip comes back along the learned path (the LQR curve of the GMR, flexopt.control.reference),
as the paper does, except at the end: constant-curvature modules leave through a point-like port
straight (flexopt.control.limits.port), so once the last module's base is at the port the whole
body inside is that one module, straight, and its tip lies on a ray from the trocar within the
carrier's tilt. The learned path need not come back to such a ray (the tip may have entered
sideways), and a body held to it there has no way out. So the reference leaves the path for a ray
from the trocar, blending over the ``blend`` (m) before the distance ``exit`` (m, the last
module's nominal length): the tip reaches the ray as the last module reaches the port, planned,
not discovered when the rows become infeasible. The ray points where the path is at ``exit``,
tilted back toward the insertion axis to within ``tilt`` (rad) of it. Distances are the tip's
distance from the trocar along the manipulator; units m, rad.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..control.reference import LearnedPath
from .surgeon import min_jerk


@dataclass(frozen=True)
class RetractionPath:
    """distance (m) -> tip reference (m), and its unit tangent: the learned path down to
    ``exit + blend``, then blended into the ray ``distance * ray`` (see the module docstring)."""

    learned: LearnedPath
    exit: float
    blend: float
    ray: np.ndarray

    @classmethod
    def plan(cls, learned: LearnedPath, exit: float, blend: float, tilt: float) -> "RetractionPath":
        """The path for a learned path, the last module's length ``exit`` (m), a ``blend`` (m)
        and the largest tilt of the ray from the insertion axis (rad)."""
        axis = np.array([0.0, 0.0, 1.0])
        toward = learned(exit)
        norm = float(np.linalg.norm(toward))
        ray = toward / norm if norm > 1e-9 else axis
        angle = float(np.arccos(np.clip(ray @ axis, -1.0, 1.0)))
        if angle > tilt:  # turned back toward the axis, in the plane of both
            side = ray - (ray @ axis) * axis
            ray = np.cos(tilt) * axis + np.sin(tilt) * side / np.linalg.norm(side)
        return cls(learned, float(exit), float(blend), ray)

    def weight(self, distance: float) -> float:
        """How much of the ray the reference is at ``distance`` (0: the learned path, 1: the ray)."""
        return float(min_jerk(np.clip((self.exit + self.blend - distance) / self.blend, 0.0, 1.0)))

    def __call__(self, distance: float) -> np.ndarray:
        w = self.weight(distance)
        on_ray = max(distance, 0.0) * self.ray
        return on_ray if w >= 1.0 else (1.0 - w) * self.learned(distance) + w * on_ray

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
