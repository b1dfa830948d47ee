"""The path the tip has explored, as a polyline with a spatial index (SI units: m).

The tip's samples are the only direct evidence of free space the controller has (paper §4: the
surgeon drives the tip only through free space). The mixture summarises them coarsely; this keeps
them whole, so that the body can be held to within a distance of where the tip has actually been
(the explored-space rule, :mod:`flexopt.control.limits.points`).

Vertices are the tip positions, thinned to ``spacing`` (a new vertex is kept when it is at least
``spacing`` from the last one: a tip at rest adds nothing; a longer step is cut into pieces of at
most ``spacing``), joined in their order into segments. Distances are to the nearest of the
segments next to the query's nearest vertex: at most ``spacing`` / 2 more than the true distance
to the polyline, never less.

The index is a k-d tree over the vertices (flexopt.learning.index), rebuilt when the vertices
added since its last build (searched one by one) exceed a sixteenth of it (at least TAIL_MIN): a
query costs O(log N + tail), a rebuild O(N log^2 N) every N / 16 vertices, so the amortised cost
per sample stays O(log^2 N).
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import InputError
from .index import PointIndex, with_room

#: Vertices searched one by one before the first tree is built, and least tail between rebuilds.
TAIL_MIN = 256


class ExploredPath:
    """The explored polyline: ``spacing`` (m) between kept vertices and the ``vertices`` (N, 3) m.

    Build with :meth:`add` (one tip sample at a time); query with :meth:`nearest`. The first
    vertex is usually the trocar point (the tip enters through it). Saved and loaded as plain
    data (:meth:`to_dict`, :meth:`from_dict`): a loaded path answers every query as the saved one
    would."""

    def __init__(self, spacing: float, vertices=None):
        if not (isinstance(spacing, (int, float)) and np.isfinite(spacing) and spacing > 0):
            raise InputError(f"explored path: spacing must be a positive number of metres, got {spacing!r}")
        self.spacing = float(spacing)
        given = np.zeros((0, 3)) if vertices is None else np.asarray(vertices, float).reshape(-1, 3)
        if not np.isfinite(given).all():
            raise InputError("explored path: vertices must be finite (m)")
        self._buffer = np.empty((max(1024, 2 * len(given)), 3))
        self._buffer[:len(given)] = given
        self._n = len(given)
        self._index = PointIndex(polyline=True)
        self._index.build(self._buffer, self._n)

    @property
    def vertices(self) -> np.ndarray:
        """(N, 3) m, a view: copy it to keep it."""
        return self._buffer[:self._n]

    def __len__(self) -> int:
        return self._n

    def add(self, point: np.ndarray) -> bool:
        """Append the tip sample ``point`` (3,) m if it is at least ``spacing`` from the last
        vertex; return whether it was kept. A longer step is cut into pieces of at most
        ``spacing`` (vertices on the segment): every segment is then short, so the nearest
        vertices of a query lie next to its nearest segment, and a distance is never more than
        ``spacing`` above the true one."""
        n = self._n
        point = np.asarray(point, float)
        pieces = 1
        if n:
            step = point - self._buffer[n - 1]
            length = math.sqrt(step.dot(step))  # (np.sqrt's number: both are IEEE square roots)
            if length < self.spacing:
                return False
            pieces = math.ceil(length / self.spacing)
        self._buffer, = with_room((self._buffer,), n, pieces)
        for k in range(1, pieces):
            self._buffer[n + k - 1] = self._buffer[n - 1] + (k / pieces) * step
        self._buffer[n + pieces - 1] = point
        self._n = n + pieces
        if self._n - self._index.size > max(TAIL_MIN, self._index.size // 16):
            self._index.build(self._buffer, self._n)
        return True

    def nearest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(closest points on the polyline (n, 3) m, distances (n,) m) for ``points`` (n, 3) m.
        With no vertex yet, the points themselves and distances 0 (nothing is known to be off)."""
        return self._index.nearest(self._buffer, self._n, points)

    def distance_rows(self, points: np.ndarray, jacobians: np.ndarray, select: np.ndarray,
                      delta: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """Rows keeping the ``select``ed points within ``delta`` (m) of the path to first order
        (:meth:`flexopt.learning.index.PointIndex.distance_rows`)."""
        return self._index.distance_rows(self._buffer, self._n, points, jacobians, select, delta)

    def to_dict(self) -> dict[str, np.ndarray | float]:
        """Plain data (copies): {spacing (m), vertices (N, 3) m}."""
        return {"spacing": float(self.spacing), "vertices": self.vertices.copy()}

    @classmethod
    def from_dict(cls, data) -> "ExploredPath":
        """The path of :meth:`to_dict`; queries give the same numbers as the saved one's."""
        return cls(float(np.asarray(data["spacing"])), np.asarray(data["vertices"], float))
