"""The path the tip has explored, as a polyline with a spatial index (SI units: m).

The tip's samples are the only direct evidence of free space the controller has (paper §4: the
surgeon drives the tip only through free space). The mixture summarises them coarsely; this keeps
them whole, so that the body can be held to within a distance of where the tip has actually been
(the explored-space rule, :mod:`flexopt.control.limits.points`).

Vertices are the tip positions, thinned to ``spacing`` (a new vertex is kept when it is at least
``spacing`` from the last one: a tip at rest adds nothing; a longer step is cut into pieces of at
most ``spacing``), joined in their order into segments. Distances are to the nearest of the
segments next to the query's nearest vertex: at most ``spacing`` / 2 more than the true distance
to the polyline, never less. The index is a scipy cKDTree over the vertices, rebuilt when
the vertices added since its last build (searched by brute force) exceed a sixteenth of it (at
least TAIL_MIN): a query costs O(log N + tail), a rebuild O(N log N) every N / 16 vertices, so
the amortised cost per sample stays O(log N). Hand-written because no library keeps a growing
polyline's nearest-segment queries fast (KD-trees index points; the segment step is ours).
"""
from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from ..errors import InputError

#: Vertices searched by brute force before the first tree is built, and least tail between rebuilds.
TAIL_MIN = 256


class ExploredPath:
    """The explored polyline: ``spacing`` (m) between kept vertices and the ``vertices`` (N, 3) m.

    Build with :meth:`add` (one tip sample at a time); query with :meth:`nearest`. The first
    vertex is usually the trocar point (the tip enters through it). Saved and loaded as plain
    data (:meth:`to_dict`, :meth:`from_dict`): a loaded path answers every query as the saved one
    would (its index is rebuilt on the same schedule)."""

    def __init__(self, spacing: float, vertices=None):
        if not (isinstance(spacing, (int, float)) and np.isfinite(spacing) and spacing > 0):
            raise InputError(f"explored path: spacing must be a positive number of metres, got {spacing!r}")
        self.spacing = float(spacing)
        given = np.zeros((0, 3)) if vertices is None else np.asarray(vertices, float).reshape(-1, 3)
        if not np.isfinite(given).all():
            raise InputError("explored path: vertices must be finite (m)")
        self._buffer = np.empty((max(1024, 2 * len(given)), 3))
        self._n = 0
        # per vertex i: the segment to vertex i + 1 (ab, |ab|^2; 0 and 1 for the last vertex) and
        # |v_i|^2, kept as vertices come so that a query only gathers them
        self._ab = np.zeros_like(self._buffer)
        self._l2 = np.ones(len(self._buffer))
        self._norm2 = np.zeros(len(self._buffer))
        for v in given:
            self._store(v)
        self._tree: cKDTree | None = None
        self._n_tree = 0
        n_tree = 0
        for n in range(1, self._n + 1):  # the rebuild schedule of add()
            if n - n_tree > _tail(n_tree):
                n_tree = n
        self._build(n_tree)

    @property
    def vertices(self) -> np.ndarray:
        """(N, 3) m, a view: copy it to keep it."""
        return self._buffer[:self._n]

    def _build(self, n_tree: int) -> None:
        self._n_tree = n_tree
        self._tree = cKDTree(self._buffer[:n_tree].copy()) if n_tree else None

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
        if n:
            step = point - self._buffer[n - 1]
            length = math.sqrt(step.dot(step))  # (np.sqrt's number: both are IEEE square roots)
            if length < self.spacing:
                return False
            pieces = math.ceil(length / self.spacing)
            for k in range(1, pieces):
                self._append(self._buffer[n - 1] + (k / pieces) * step)
        self._append(point)
        return True

    def _store(self, point: np.ndarray) -> None:
        n = self._n
        if n == len(self._buffer):
            self._buffer, self._ab = _grown(self._buffer), _grown(self._ab)
            self._l2, self._norm2 = _grown(self._l2, 1.0), _grown(self._norm2)
        self._buffer[n] = point
        self._norm2[n] = point @ point
        if n:
            ab = point - self._buffer[n - 1]
            self._ab[n - 1] = ab
            length2 = ab @ ab
            self._l2[n - 1] = length2 if length2 > 0 else 1.0
        self._n = n + 1

    def _append(self, point: np.ndarray) -> None:
        self._store(point)
        if self._n - self._n_tree > _tail(self._n_tree):
            self._build(self._n)

    def nearest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(closest points on the polyline (n, 3) m, distances (n,) m) for ``points`` (n, 3) m.
        With no vertex yet, the points themselves and distances 0 (nothing is known to be off)."""
        points = np.asarray(points, float).reshape(-1, 3)
        n = self._n
        if n == 0:
            return points.copy(), np.zeros(len(points))
        # the nearest vertex of the tree and of the tail: with segments of at most ``spacing``,
        # the segments next to it hold a point within spacing / 2 of the true nearest one
        candidates = []
        if self._tree is not None:
            candidates.append(self._tree.query(points, k=1)[1])
        if n > self._n_tree:
            tail = self._buffer[self._n_tree:n]
            # |v|^2 - 2 p.v ranks the vertices as |p - v|^2 does, by one matrix product
            rank = self._norm2[self._n_tree:n][None, :] - 2.0 * points @ tail.T
            candidates.append(self._n_tree + np.argmin(rank, axis=1))
        vertex = np.stack(candidates, axis=1)
        # the segments (j - 1, j) and (j, j + 1) of each candidate j (clipped: a lone vertex is
        # a segment of length 0)
        start = np.concatenate([vertex - 1, vertex], axis=1).clip(0, max(n - 2, 0))
        a, ab, l2 = self._buffer[start], self._ab[start], self._l2[start]
        d = points[:, None, :] - a
        t = np.clip(np.einsum("ncj,ncj->nc", d, ab) / l2, 0.0, 1.0)
        d -= t[..., None] * ab
        d2 = np.einsum("ncj,ncj->nc", d, d)
        best = np.argmin(d2, axis=1)
        rows = np.arange(len(points))
        return points - d[rows, best], np.sqrt(d2[rows, best])

    def to_dict(self) -> dict[str, np.ndarray | float]:
        """Plain data (copies): {spacing (m), vertices (N, 3) m}."""
        return {"spacing": float(self.spacing), "vertices": self.vertices.copy()}

    @classmethod
    def from_dict(cls, data) -> "ExploredPath":
        """The path of :meth:`to_dict`; queries give the same numbers as the saved one's."""
        return cls(float(np.asarray(data["spacing"])), np.asarray(data["vertices"], float))


def _tail(n_tree: int) -> int:
    """Vertices searched by brute force beyond a tree of ``n_tree`` before it is rebuilt."""
    return max(TAIL_MIN, n_tree // 16)


def _grown(a: np.ndarray, fill: float = 0.0) -> np.ndarray:
    """``a`` with twice the rows, the new ones ``fill``."""
    out = np.full((2 * len(a),) + a.shape[1:], fill)
    out[:len(a)] = a
    return out
