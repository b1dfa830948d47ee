"""The way in, reversed: a route over the configurations the run went through (SI units: m, rad).

Along the learned path (flexopt.sim.retraction, paper §6.2; ``along: learned``), with the body
held where it has been (QPController.hold_to_swept). Where the body cannot follow its own past
with the tip on that path (a smoothed path runs a few mm off where the tip was, and constant-
curvature modules cannot take every shape), the hold's slack grows; let go, the body swung onto
an organ in 4 of 500 generated scenes (benchmarks/retraction.py). The configurations of the way in
are shapes that kept the trocar and every limit and touched nothing the body had not touched: a
route back through them is a way out. So the retraction (``along: recorded``, the default)
drives the whole configuration along such a route, its tip and tangent those of the route's shapes.

The route is a shortest path (scipy.sparse.csgraph) over the recorded configurations, kept as
the run goes once a body point has moved ``link`` / 2 (ShapeHistory): consecutive ones are
linked, and so is each to its NEIGHBOURS nearest (a visit and a revisit) whose body points all
lie within ``link`` of its own, so that the wiggles of a long operation are skipped, not
replayed. An edge costs the
largest distance a body point moves along it; the route is parametrised by that distance summed
(m), so that no body point moves faster than the retraction's speed. Body points are the fixed
body indices ``sigma`` (the controller's safety points), compared point by point. Hand-written:
the graph search is scipy's, the graph of shapes is ours.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from ..errors import InputError

#: Shortcuts kept per recorded shape: its nearest ones within the link.
NEIGHBOURS = 8


@dataclass(frozen=True)
class RecordedRoute:
    """Configurations ``waypoints`` (K, n_dof) from the current one to the way in's first, and
    ``arc`` (K,) m: the largest body-point distance moved up to each, summed (0 at the first)."""

    waypoints: np.ndarray
    arc: np.ndarray

    @classmethod
    def plan(cls, robot, history: np.ndarray, start: np.ndarray, sigma: tuple[float, ...],
             link: float) -> "RecordedRoute":
        """The route from ``start`` (n_dof,) back to ``history[0]`` through the recorded
        configurations ``history`` (N, n_dof), in time order, of ``robot`` (flexopt.robot.Robot):
        see the module docstring. It enters the history at the configuration whose body lies
        nearest ``start``'s (the largest point distance); ``link`` (m, > 0)."""
        history = np.asarray(history, float).reshape(-1, robot.n_dof)
        if not (np.isfinite(link) and link > 0):
            raise InputError(f"recorded route: link must be a positive distance in m, got {link!r}")
        if len(sigma) == 0:
            raise InputError("recorded route: sigma must name at least one body index")
        if len(history) == 0:
            raise InputError("recorded route: the history holds no configuration")
        shapes = robot.fixed_points_of(history, sigma)
        # thinned by the largest point motion summed since the last kept one (>= its distance
        # from it): a body at rest adds nothing
        flat_all = shapes.reshape(len(history), 3 * len(sigma))
        moved = np.concatenate([[0.0], _apart_rows(flat_all[1:], flat_all[:-1])])
        kept, since = [0], 0.0
        for i, step in enumerate(moved[1:].tolist(), start=1):
            since += step
            if since >= link / 2:
                kept.append(i)
                since = 0.0
        if kept[-1] != len(history) - 1:
            kept.append(len(history) - 1)
        q_kept = history[kept]
        flat = flat_all[kept]
        n = len(kept)
        # each shape linked to its NEIGHBOURS nearest within the link (all of them would be
        # quadratic where an operation dwells), and to the next one in time
        k = min(NEIGHBOURS + 1, n)
        _, near = cKDTree(flat).query(flat, k=k, p=np.inf, distance_upper_bound=link)
        near = near.reshape(n, k)
        rows = np.repeat(np.arange(n), k)
        found = near.ravel() < n  # n: none that near
        pairs = np.stack([rows[found], near.ravel()[found]], axis=1)
        pairs = np.concatenate([np.sort(pairs, axis=1), np.stack([np.arange(n - 1), np.arange(1, n)], axis=1)])
        pairs = pairs[pairs[:, 0] != pairs[:, 1]]
        # (each once: a repeated entry would be summed into the graph's edge)
        code = np.unique(pairs[:, 0] * n + pairs[:, 1])
        pairs = np.stack([code // n, code % n], axis=1)
        cost = _apart_rows(flat[pairs[:, 0]], flat[pairs[:, 1]])
        near = (cost <= link) | (pairs[:, 1] - pairs[:, 0] == 1)
        pairs, cost = pairs[near], np.maximum(cost[near], 1e-12)  # 0 would drop the edge
        graph = coo_matrix((cost, (pairs[:, 0], pairs[:, 1])), shape=(n, n)).tocsr()
        here = robot.fixed_points(np.asarray(start, float), sigma).ravel()
        entry = int(np.argmin(_apart_rows(flat, here[None])))
        _, before = dijkstra(graph, directed=False, indices=entry, return_predecessors=True)
        route = [0]
        while route[-1] != entry:
            route.append(int(before[route[-1]]))
        route.reverse()  # entry ... 0
        waypoints = np.concatenate([np.asarray(start, float)[None], q_kept[route]])
        points = np.concatenate([here[None], flat[route]])
        moved = _apart_rows(points[1:], points[:-1])
        keep = np.concatenate([[True], moved > 0])  # the start is often the entry itself
        return cls(waypoints[keep], np.concatenate([[0.0], np.cumsum(moved[moved > 0])]))

    @property
    def length(self) -> float:
        """The route's arc (m): the largest body-point distance moved, summed over its edges."""
        return float(self.arc[-1])

    def tip_path(self, robot, u: float) -> "RecordedTipPath":
        """The route's tip from ``u`` (m) on, as a path of the tip's distance from the trocar
        (flexopt.sim.retraction.RetractionPath takes it for a learned path)."""
        later = self.arc > u
        qs = np.concatenate([self(u)[None], self.waypoints[later]])
        m = float(robot.n_modules)
        tips = np.stack([robot.point(q, m) for q in qs])
        tangents = np.stack([robot.frame(q, m)[0][:, 2] for q in qs])
        distance = np.array([robot.distance_from_trocar(q, m) for q in qs])
        return RecordedTipPath.of(distance, tips, tangents)

    def __call__(self, u: float) -> np.ndarray:
        """The configuration (n_dof,) at ``u`` (m) along the route, linear between waypoints."""
        if len(self.arc) == 1:
            return self.waypoints[0].copy()
        u = float(np.clip(u, 0.0, self.length))
        i = int(np.clip(np.searchsorted(self.arc, u, side="right") - 1, 0, len(self.arc) - 2))
        span = self.arc[i + 1] - self.arc[i]
        w = 0.0 if span <= 0 else (u - self.arc[i]) / span
        return (1.0 - w) * self.waypoints[i] + w * self.waypoints[i + 1]


class ShapeHistory:
    """The rows of a run whose shapes a recorded route is planned over, kept as the run goes (a
    plan over every row took 8 s for 20 000 of them): row k is kept when a point of the body at
    its configuration lies ``link`` / 2 (m) or more from where it was at the last kept row. Body
    points: the fixed body indices ``sigma``. ``rows`` the kept row indices, in order."""

    def __init__(self, robot, sigma: tuple[float, ...], link: float):
        self.robot, self.sigma, self.link = robot, tuple(sigma), float(link)
        self.rows: list[int] = []
        self._last: np.ndarray | None = None

    def add(self, row: int, q: np.ndarray) -> bool:
        """Consider row ``row`` with configuration ``q`` (n_dof,); whether it was kept."""
        shape = self.robot.fixed_points(q, self.sigma)
        if self._last is not None and np.max(np.sum((shape - self._last) ** 2, axis=1)) < (self.link / 2) ** 2:
            return False
        self.rows.append(int(row))
        self._last = shape
        return True

    def restore(self, rows, q_last: np.ndarray | None) -> None:
        """Continue from saved ``rows`` and the configuration of the last of them (None: none)."""
        self.rows = [int(r) for r in rows]
        self._last = None if q_last is None or not self.rows else self.robot.fixed_points(q_last, self.sigma)


def _apart_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The largest distance (m) between corresponding points of each row pair of flattened
    shapes (n, 3S) ``a`` and ``b`` (one of them may be a single row)."""
    d = a - b
    d = d.reshape(len(d), d.shape[1] // 3, 3)
    return np.sqrt(np.max(np.sum(d ** 2, axis=2), axis=1))


@dataclass(frozen=True)
class RecordedTipPath:
    """The tip's distance from the trocar (m) -> its position (m) and unit tangent along a
    recorded route, from where it starts to the port: ``distance`` (K,) strictly decreasing,
    ``points`` (K, 3), ``tangents`` (K, 3). Beyond the first distance, the first point; below
    the last, the carrier's axis line toward it (a route ends with the tip at the port)."""

    distance: np.ndarray
    points: np.ndarray
    tangents: np.ndarray

    @classmethod
    def of(cls, distance: np.ndarray, points: np.ndarray, tangents: np.ndarray) -> "RecordedTipPath":
        """The path of a route's tip samples in route order: a sample whose distance is not below
        every earlier one's is dropped (a route may go back a little: only the way out is kept)."""
        keep = [0]
        for i in range(1, len(distance)):
            if distance[i] < distance[keep[-1]]:
                keep.append(i)
        return cls(np.asarray(distance)[keep], np.asarray(points)[keep], np.asarray(tangents)[keep])

    def _at(self, values: np.ndarray, distance: float) -> np.ndarray:
        d = self.distance[::-1]  # increasing, for np.interp
        return np.array([np.interp(distance, d, values[::-1, k]) for k in range(values.shape[1])])

    def __call__(self, distance: float) -> np.ndarray:
        if distance < self.distance[-1]:
            end = self.points[-1]
            tangent = self.tangents[-1]
            return end + (distance - self.distance[-1]) * tangent
        return self._at(self.points, distance)

    def direction(self, distance: float) -> np.ndarray:
        """The unit tangent (3,) at ``distance`` (m), pointing away from the port."""
        t = self.tangents[-1] if distance < self.distance[-1] else self._at(self.tangents, distance)
        return t / np.linalg.norm(t)
