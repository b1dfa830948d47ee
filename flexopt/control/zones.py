"""Forbidden zones: regions that become forbidden during surgery (the paper's future work, §7),
given to a controller online by a surgeon or a sensor (``ctrl.forbid(zone)``, ``ctrl.allow(zone)``).

The controller still never sees the organs; a zone is information it is told. Each zone gives,
for body points, a signed distance (positive outside, m) that never exceeds the true one, and its
gradient: the QP keeps it above the body radius (:mod:`flexopt.control.limits.points`).

- ``sphere``: center (3,) m, radius m; exact.
- ``ellipsoid``: center (3,) m, semi_axes (3,) m, rotation (3,) rad (roll, pitch, yaw:
  R = Rz(yaw) Ry(pitch) Rx(roll), as the scenes' organs); the bound a_min (|y| - 1) with y the point in the unit-sphere frame: scaling
  by the semi-axes stretches distances by at most a_min, so the bound is exact for a sphere and
  conservative otherwise (never reports more room than there is).
- ``halfspace``: point (3,) m on its plane, normal (3,) pointing into the forbidden side; exact.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..validation import check_keys, real, vector


@dataclass(frozen=True)
class Zone:
    """A forbidden zone (see the module docstring for the kinds and their fields)."""

    type: str
    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    radius: float = 0.0
    semi_axes: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)

    def signed_distance(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lower bound of the signed distance (n,) m, its gradient (n, 3)) at ``points`` (n, 3) m."""
        p = np.asarray(points, float).reshape(-1, 3) - np.asarray(self.center)
        if self.type == "halfspace":
            n = np.asarray(self.normal) / np.linalg.norm(self.normal)
            return -(p @ n), np.broadcast_to(-n, p.shape).copy()
        if self.type == "sphere":
            norm = np.linalg.norm(p, axis=1)
            safe = np.where(norm > 0, norm, 1.0)
            grad = np.where(norm[:, None] > 0, p / safe[:, None], np.array([0.0, 0.0, 1.0]))
            return norm - self.radius, grad
        rot = self.rotation_matrix
        axes = np.asarray(self.semi_axes)
        y = (p @ rot) / axes
        f = np.linalg.norm(y, axis=1)
        a_min = float(axes.min())
        # d/dx |y| = R diag(1/a) y / |y|
        safe = np.where(f > 0, f, 1.0)
        grad = ((y / axes) @ rot.T) / safe[:, None]
        grad[f == 0] = rot[:, int(np.argmin(axes))]
        return a_min * (f - 1.0), a_min * grad

    @property
    def rotation_matrix(self) -> np.ndarray:
        """The ellipsoid's axes in the trocar frame, R = Rz(yaw) Ry(pitch) Rx(roll), as the organs'."""
        from scipy.spatial.transform import Rotation  # (on first use: ~0.1 s of import)

        return Rotation.from_euler("ZYX", self.rotation[::-1]).as_matrix()

    def to_dict(self) -> dict[str, Any]:
        """The zone as a problem file writes it."""
        if self.type == "sphere":
            return {"type": "sphere", "center": list(self.center), "radius": self.radius}
        if self.type == "ellipsoid":
            return {"type": "ellipsoid", "center": list(self.center), "semi_axes": list(self.semi_axes),
                    "rotation": list(self.rotation)}
        return {"type": "halfspace", "point": list(self.center), "normal": list(self.normal)}


ZONE_KEYS = {"sphere": (("type", "center", "radius"), ()),
             "ellipsoid": (("type", "center", "semi_axes"), ("rotation",)),
             "halfspace": (("type", "point", "normal"), ())}


def zone_from_dict(data: Any, source: str = "zone", where: str = "zone", extra: tuple[str, ...] = ()) -> Zone:
    """A Zone from a mapping (``{type: sphere, center, radius}``, ...); ``extra``: further keys
    the caller reads (e.g. ``from``). Bad input raises ConfigError naming the field."""
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: {where} must be a mapping with a type, got {data!r}")
    kind = data.get("type")
    if kind not in ZONE_KEYS:
        raise ConfigError(f"{source}: {where}.type must be one of {', '.join(ZONE_KEYS)}, got {kind!r}")
    required, optional = ZONE_KEYS[kind]
    check_keys(source, data, required, optional + extra, prefix=f"{where}.")
    if kind == "sphere":
        return Zone("sphere", center=_v3(vector(source, f"{where}.center", data["center"], 3)),
                    radius=real(source, f"{where}.radius", data["radius"], gt=0))
    if kind == "ellipsoid":
        axes = _v3(vector(source, f"{where}.semi_axes", data["semi_axes"], 3))
        if min(axes) <= 0:
            raise ConfigError(f"{source}: {where}.semi_axes must be positive (m), got {list(axes)}")
        return Zone("ellipsoid", center=_v3(vector(source, f"{where}.center", data["center"], 3)), semi_axes=axes,
                    rotation=_v3(vector(source, f"{where}.rotation", data.get("rotation", [0.0, 0.0, 0.0]), 3)))
    normal = _v3(vector(source, f"{where}.normal", data["normal"], 3))
    if np.linalg.norm(normal) == 0:
        raise ConfigError(f"{source}: {where}.normal must not be the zero vector")
    return Zone("halfspace", center=_v3(vector(source, f"{where}.point", data["point"], 3)), normal=normal)


def as_zone(zone: Zone | dict) -> Zone:
    """A Zone, or one built from its mapping (as a problem file writes it)."""
    return zone if isinstance(zone, Zone) else zone_from_dict(zone)


def _v3(values: np.ndarray) -> tuple[float, float, float]:
    return tuple(float(v) for v in values)
