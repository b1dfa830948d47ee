"""Organs and exact clearances (coal, from the ``pin`` package): the scene side of the simulator.

Only the simulated surgeon and the metrics see this module: controllers never know the organs.
The body is a tube of the robot's radius around its backbone, modelled as capsules between
backbone samples (exact for the chords, which deviate from the arcs by far less than the
sampling); distances are signed (negative = penetration depth), in metres. Separation distances
are exact; penetration depths come from coal's EPA, exact near contact (1e-9 m at 1 mm deep)
and an estimate deeper in (5 % off at the centre of a sphere).
"""
from __future__ import annotations

import math
import threading
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import casadi as ca
import coal
import numpy as np
from scipy.spatial.transform import Rotation

from ..compiled import Buffered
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


_EYE = np.eye(3)


def _z_to(axis: np.ndarray, length: float) -> np.ndarray:
    """A rotation taking e_z to the direction of ``axis`` (a capsule lies along its local z)."""
    if length < 1e-12:
        return np.eye(3)
    u0, u1, c = (axis / length).tolist()
    if c < -1 + 1e-12:
        return np.diag([1.0, -1.0, -1.0])
    k = np.array([[0.0, 0.0, u0], [0.0, 0.0, u1], [-u0, -u1, 0.0]])  # skew(e_z x u)
    return _EYE + k + k @ k / (1 + c)


# A request only holds settings and can be shared; a result keeps what earlier calls found and
# changes the answer of the next one, so each call gets a fresh result.
_REQUEST = coal.DistanceRequest()


def _distance(g1, t1, g2, t2) -> float:
    return float(coal.distance(g1, t1, g2, t2, _REQUEST, coal.DistanceResult()))


#: Polylines are padded to a multiple of this many points, so that a few compiled bound
#: functions serve every length.
_BOUND_BLOCK = 8


@lru_cache(maxsize=None)
def _bound_function(n_organs: int, n_points: int) -> ca.Function:
    """(P (3, n) points, R (3, 3 K) organ axes, C (3, K) centres, W (3, K) 1 / semi-axes^2,
    offset) -> (K (n - 1),) lower bounds (m) on the signed distance from each segment between
    consecutive points to each organ, less offset, organ-minor; -inf where a point is at an
    organ's centre.

    The bound of a segment is that of a supporting plane of the ellipsoid: E lies behind the
    tangent plane at any surface point y (outward normal nu), so a segment S has
    sd(S, E) >= min over S of nu.(p - y) = min over its ends (apart, the plane separates them
    by that much; overlapping, moving S by that much along nu separates them). The planes
    tried are those at the radial projections y = x / rho of the two ends, x = R'(p - c) and
    rho = |x / a|, where nu ~ g = x / a^2 and nu.(x - y) = rho (rho - 1) / |g|: the convexity
    bound (rho - 1) / |grad rho| of the end itself."""
    n, k = n_points, n_organs
    P = ca.SX.sym("P", 3, n)
    R = ca.SX.sym("R", 3, 3 * k)
    C = ca.SX.sym("C", 3, k)
    W = ca.SX.sym("W", 3, k)
    offset = ca.SX.sym("offset")
    bounds = [[None] * k for _ in range(n - 1)]
    for o in range(k):
        x = [R[:, 3 * o:3 * o + 3].T @ (P[:, j] - C[:, o]) for j in range(n)]
        g = [x[j] * W[:, o] for j in range(n)]
        rho = [ca.sqrt(ca.dot(x[j], g[j])) for j in range(n)]
        norm_g = [ca.norm_2(g[j]) for j in range(n)]
        plane = [ca.if_else(rho[j] > 1e-6, rho[j] * (rho[j] - 1) / norm_g[j], -ca.inf) for j in range(n)]
        for j in range(n - 1):
            dx = x[j + 1] - x[j]
            from_a = plane[j] + ca.fmin(0, ca.dot(g[j], dx) / norm_g[j])
            from_b = plane[j + 1] - ca.fmax(0, ca.dot(g[j + 1], dx) / norm_g[j + 1])
            bounds[j][o] = ca.fmax(ca.if_else(rho[j] > 1e-6, from_a, -ca.inf),
                                   ca.if_else(rho[j + 1] > 1e-6, from_b, -ca.inf)) - offset
    flat = [b for row in bounds for b in row]
    return ca.Function("segment_bounds", [P, R, C, W, offset], [ca.vertcat(ca.SX(0, 1), *flat)])


class ClearanceModel:
    """Signed clearances between the robot's tube and every organ, by coal (exact ellipsoids)."""

    #: Subtracted from every bound (m), against the round-off in computing it.
    BOUND_SLACK = 1e-9

    def __init__(self, obstacles: tuple[Obstacle, ...], radius: float):
        self.obstacles = obstacles
        self.radius = radius
        self._objects = [o.coal_object() for o in obstacles]
        self._sphere = coal.Sphere(radius)
        axes = np.array([o.semi_axes for o in obstacles]).reshape(-1, 3)
        # the bound functions' inputs R, C and W (see _bound_function), flat in CasADi's
        # column-major order
        self._organs = (np.array([o.matrix.T for o in obstacles]).ravel(),
                        np.array([o.center for o in obstacles]).ravel(), (1.0 / axes ** 2).ravel())
        # the bound functions (compiled.Buffered) and their padded point arrays by length, per
        # thread: buffers are not to be shared
        self._local = threading.local()

    def _segment_bounds(self, points: np.ndarray) -> np.ndarray:
        """(S - 1, K) lower bounds (m) on the signed distance from the tube around each
        segment of ``points`` (S, 3) to each organ (see _bound_function); a view into a buffer
        that the next call overwrites."""
        n = len(points)
        size = -(-n // _BOUND_BLOCK) * _BOUND_BLOCK
        cache = self._local.__dict__
        if size not in cache:
            cache[size] = (Buffered(_bound_function(len(self._objects), size)), np.empty((size, 3)))
        fun, padded = cache[size]
        padded[:n] = points
        padded[n:] = points[-1]  # zero-length segments, cut off below
        bound = fun(padded, *self._organs, self.BOUND_SLACK + self.radius)[0]
        return bound[:(n - 1) * len(self._objects)].reshape(n - 1, -1)

    def minimum(self, points: np.ndarray) -> float:
        """Smallest signed distance (m) between the tube around the polyline ``points`` (S, 3)
        and any organ; +inf with fewer than two points or no organs: the smallest of
        :meth:`segments`, for a fraction of the coal calls.

        Exact (coal) but only for the capsule-organ pairs that can hold the minimum: the
        pairs are visited in the order of a cheap lower bound until the bound passes the best
        exact distance found. A pair's bound is that of a supporting plane of the organ
        (_bound_function) less the body radius; it is below the true distance, and coal's
        distances are not (separation by GJK from above, penetration depth by EPA from
        within), so the answer is coal's on every pair.
        """
        if len(points) < 2 or not self._objects:
            return float("inf")
        bound = self._segment_bounds(points).ravel()
        order = np.argsort(bound)
        n_organs = len(self._objects)
        best = float("inf")
        for pair, low in zip(order.tolist(), bound[order].tolist()):
            if low >= best:
                break
            i, k = divmod(pair, n_organs)
            a, b = points[i], points[i + 1]
            d0, d1, d2 = (b - a).tolist()
            length = math.sqrt((d0 * d0 + d1 * d1) + d2 * d2)  # as np.linalg.norm(..., axis=1)
            tf = coal.Transform3s(_z_to(b - a, length), (a + b) / 2)
            g, t = self._objects[k]
            best = min(best, _distance(g, t, coal.Capsule(self.radius, length), tf))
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
        """(S,) signed distance (m) of a sphere of the body radius at each point to any organ."""
        out = np.full(len(points), np.inf)
        for i, p in enumerate(points):
            tf = _translation(np.asarray(p, float))
            out[i] = min([_distance(g, t, self._sphere, tf) for g, t in self._objects], default=np.inf)
        return out
