"""Organs and exact clearances (coal, from the ``pin`` package): the scene side of the simulator.

Only the simulated surgeon and the metrics see this module: controllers never know the organs.
The body is a tube of the robot's radius around its backbone, modelled as capsules between
backbone samples (exact for the chords, which deviate from the arcs by far less than the
sampling); distances are signed (negative = penetration depth), in metres. Separation distances
are exact; penetration depths come from coal's EPA, exact near contact (1e-9 m at 1 mm deep)
and an estimate deeper in (5 % off at the centre of a sphere).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import coal
import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import ConfigError
from ..validation import check_keys, real, vector


@dataclass(frozen=True)
class Obstacle:
    """An organ: an ellipsoid with centre (m), semi-axes (m) and rotation [roll, pitch, yaw]
    (rad, R = Rz(yaw) Ry(pitch) Rx(roll))."""

    center: tuple[float, float, float]
    semi_axes: tuple[float, float, float]
    rotation: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def matrix(self) -> np.ndarray:
        """Rotation matrix of the ellipsoid's axes in the trocar frame."""
        return Rotation.from_euler("ZYX", self.rotation[::-1]).as_matrix()

    def to_dict(self) -> dict[str, Any]:
        return {"type": "ellipsoid", "center": list(self.center), "semi_axes": list(self.semi_axes),
                "rotation": list(self.rotation)}

    def coal_object(self) -> tuple[coal.Ellipsoid, coal.Transform3s]:
        geom = coal.Ellipsoid(*self.semi_axes)
        tf = coal.Transform3s(self.matrix, np.asarray(self.center, float))
        return geom, tf

    def contains(self, point: np.ndarray, margin: float = 0.0) -> bool:
        """Whether ``point`` lies inside the ellipsoid grown by ``margin`` (m)."""
        return point_distance(self, point) < margin


def obstacle_from_dict(data: Any, source: str, where: str) -> Obstacle:
    """Validate one obstacle entry: {type: ellipsoid, center, semi_axes, rotation} or
    {type: sphere, center, radius}."""
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: {where} must be a mapping, got {data!r}")
    kind = data.get("type")
    if kind == "sphere":
        check_keys(source, data, ("type", "center", "radius"), (), prefix=f"{where}.")
        r = real(source, f"{where}.radius", data["radius"], gt=0)
        return Obstacle(tuple(vector(source, f"{where}.center", data["center"], 3)), (r, r, r))
    if kind != "ellipsoid":
        raise ConfigError(f"{source}: {where}.type must be ellipsoid or sphere, got {kind!r}")
    check_keys(source, data, ("type", "center", "semi_axes"), ("rotation",), prefix=f"{where}.")
    axes = vector(source, f"{where}.semi_axes", data["semi_axes"], 3)
    for i, a in enumerate(axes):
        real(source, f"{where}.semi_axes[{i}]", a, gt=0)
    rot = vector(source, f"{where}.rotation", data.get("rotation", [0.0, 0.0, 0.0]), 3)
    return Obstacle(tuple(vector(source, f"{where}.center", data["center"], 3)), tuple(axes), tuple(rot))


def point_distance(obstacle: Obstacle, point: np.ndarray) -> float:
    """Signed distance (m) from a point to the ellipsoid's surface (negative inside)."""
    geom, tf = obstacle.coal_object()
    return _distance(geom, tf, coal.Sphere(1e-12), _translation(np.asarray(point, float)))


def _translation(p: np.ndarray) -> coal.Transform3s:
    tf = coal.Transform3s()
    tf.setTranslation(p)
    return tf


def _z_to(axis: np.ndarray, length: float) -> np.ndarray:
    """A rotation taking e_z to the direction of ``axis`` (a capsule lies along its local z)."""
    if length < 1e-12:
        return np.eye(3)
    u = axis / length
    c = u[2]
    if c < -1 + 1e-12:
        return np.diag([1.0, -1.0, -1.0])
    k = np.array([[0.0, 0.0, u[0]], [0.0, 0.0, u[1]], [-u[0], -u[1], 0.0]])  # skew(e_z x u)
    return np.eye(3) + k + k @ k / (1 + c)


# A request only holds settings and can be shared; a result keeps what earlier calls found and
# changes the answer of the next one, so each call gets a fresh result.
_REQUEST = coal.DistanceRequest()


def _distance(g1, t1, g2, t2) -> float:
    return float(coal.distance(g1, t1, g2, t2, _REQUEST, coal.DistanceResult()))


class ClearanceModel:
    """Signed clearances between the robot's tube and every organ, by coal (exact ellipsoids).

    coal is asked only about the capsule-organ (or sphere-organ) pairs that can hold the
    minimum: the pairs are visited in the order of a cheap lower bound on their distance until
    the bound passes the best exact distance found. The bounds come from the scaled coordinates
    u = A^-1 R'(p - c) of an organ (centre c, axes R, semi-axes A): a point whose u has norm
    rho > 1 is at least a_min (rho - 1) from the ellipsoid (the scaling is 1/a_min-Lipschitz),
    and one with rho < 1 at most a_max (1 - rho) deep in it. The answers are those of coal on
    every pair (coal's distance is never below the true one, which the bounds are below).
    """

    #: Subtracted from every bound (m), against the round-off in computing it.
    BOUND_SLACK = 1e-9

    def __init__(self, obstacles: tuple[Obstacle, ...], radius: float):
        self.obstacles = obstacles
        self.radius = radius
        self._objects = [o.coal_object() for o in obstacles]
        frames = np.array([o.matrix for o in obstacles]).reshape(-1, 3, 3)
        axes = np.array([o.semi_axes for o in obstacles]).reshape(-1, 3)
        centers = np.array([o.center for o in obstacles]).reshape(-1, 3)
        # u of every organ in one product: u_k = p @ W_k - c_k @ W_k, W_k = R_k A_k^-1
        scaled = frames / axes[:, None, :]
        self._scale = np.concatenate(list(scaled), axis=1) if obstacles else np.zeros((3, 0))
        self._offset = np.einsum("kj,kji->ki", centers, scaled).ravel()
        self._a_min = axes.min(axis=1)
        self._a_max = axes.max(axis=1)

    def _scaled(self, points: np.ndarray) -> np.ndarray:
        """(S, K, 3) scaled coordinates of ``points`` (S, 3) for every organ."""
        return (points @ self._scale - self._offset).reshape(len(points), -1, 3)

    def _point_bound(self, rho: np.ndarray) -> np.ndarray:
        """Lower bound (m) on the signed distance from points to the organs, from rho (..., K)."""
        return np.where(rho >= 1, self._a_min * (rho - 1), self._a_max * (rho - 1)) - self.BOUND_SLACK

    def minimum(self, points: np.ndarray) -> float:
        """Smallest signed distance (m) between the tube around the polyline ``points`` (S, 3)
        and any organ; +inf with fewer than two points or no organs: the smallest of
        :meth:`segments`, for a fraction of the coal calls.

        A capsule's bound is its segment's, less the radius. A segment that stays out of the
        ellipsoid (its nearest point to the centre in u has rho_min > 1) is at least
        a_min (rho_min - 1) from it. For one that enters it, the bound of its midpoint less its
        half-length (moving the segment by that much more than the midpoint's depth, along the
        normal at the nearest surface point, separates it).
        """
        if len(points) < 2 or not self._objects:
            return float("inf")
        a, b = points[:-1], points[1:]
        u = self._scaled(points)
        ua, du = u[:-1], u[1:] - u[:-1]
        dd = np.einsum("nki,nki->nk", du, du)
        t = np.clip(np.divide(-np.einsum("nki,nki->nk", ua, du), dd, out=np.zeros_like(dd), where=dd > 0),
                    0.0, 1.0)
        near = ua + t[..., None] * du
        rho_min = np.sqrt(np.einsum("nki,nki->nk", near, near))
        um = ua + 0.5 * du
        rho_mid = np.sqrt(np.einsum("nki,nki->nk", um, um))
        half = np.linalg.norm(b - a, axis=1) / 2
        bound = np.where(rho_min > 1, self._a_min * (rho_min - 1) - self.BOUND_SLACK,
                         self._point_bound(rho_mid) - half[:, None]) - self.radius
        flat = bound.ravel()
        order = np.argsort(flat)
        n_obstacles = len(self._objects)
        best = float("inf")
        for pair, low in zip(order.tolist(), flat[order].tolist()):
            if low >= best:
                break
            i, k = divmod(pair, n_obstacles)
            length = 2 * half[i]
            tf = coal.Transform3s(_z_to(b[i] - a[i], length), (a[i] + b[i]) / 2)
            g, t_obstacle = self._objects[k]
            best = min(best, _distance(g, t_obstacle, coal.Capsule(self.radius, length), tf))
        return best

    def segments(self, points: np.ndarray) -> np.ndarray:
        """(S - 1,) smallest signed distance (m) of each capsule between consecutive samples of
        ``points`` (S, 3) to any organ (+inf with no organs)."""
        out = np.full(max(len(points) - 1, 0), np.inf)
        if not self._objects:
            return out
        for i in range(len(points) - 1):
            a, b = points[i], points[i + 1]
            length = float(np.linalg.norm(b - a))
            rot = _z_to(b - a, length)
            tf = coal.Transform3s(rot, (a + b) / 2)
            capsule = coal.Capsule(self.radius, length)
            out[i] = min(_distance(g, t, capsule, tf) for g, t in self._objects)
        return out

    def points(self, points: np.ndarray) -> np.ndarray:
        """(S,) signed distance (m) of a sphere of the body radius at each point (S, 3) to any
        organ (+inf with no organs)."""
        points = np.asarray(points, float).reshape(-1, 3)
        out = np.full(len(points), np.inf)
        if not self._objects or not len(points):
            return out
        u = self._scaled(points)
        bound = self._point_bound(np.sqrt(np.einsum("nki,nki->nk", u, u))) - self.radius
        order = np.argsort(bound, axis=1)
        sphere = coal.Sphere(self.radius)
        for i, (ks, lows) in enumerate(zip(order.tolist(), np.take_along_axis(bound, order, 1).tolist())):
            tf = _translation(points[i])
            best = float("inf")
            for k, low in zip(ks, lows):
                if low >= best:
                    break
                g, t = self._objects[k]
                best = min(best, _distance(g, t, sphere, tf))
            out[i] = best
        return out
