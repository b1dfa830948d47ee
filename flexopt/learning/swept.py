"""Where the body has been: the space its safety points swept, as a point cloud with a spatial
index (SI units: m).

The tip's samples tell where free space is (paper §4); the body's own past positions tell where
the body itself went, on the controller's model of it. On the way out (the retraction, paper
§6.2) the body has nowhere to go that it has not been: the way in, reversed, is a shape sequence
that kept the trocar and every limit. Holding the body within a distance of this space during the
retraction (QPController.hold_to_swept) keeps it off what it never touched on the way in, where
holding it to the tip's path alone cannot: constant-curvature modules straightened for the port
cannot lie along the tip's curve, but they were, one by one, on the way in.

Each safety point (a fixed body index) leaves a trace; a trace keeps a new vertex when it is at
least ``spacing`` from that trace's last one, so a body at rest adds nothing, and when none of the
same trace's vertices lies in its cell of a grid whose cells' diagonal is ``spacing``, so a point
that comes back where it has been adds nothing either: each trace grows with the volume it swept,
not with the time spent (a periodic motion of 100,000 steps would otherwise keep a vertex per
moving point and step). The cells are a trace's own: where one trace passes where another has
been (a body following itself, the retraction's case) both keep their vertices, as on a single
pass, where the grid keeps everything the spacing keeps. Every sampled position is within
``spacing`` of a vertex (its trace's last, or one in its cell); distances are to the nearest
vertex, never less than the distance to the sampled traces, at most ``spacing`` more. The cloud
grows while the body moves and is frozen while it is held to; the index (flexopt.learning.index,
the explored path's) is rebuilt at the first query after a growth.
The thinning runs at every qp step, in Python floats over the step's dozen points with a Python
set of (trace, cell) keys, so that a step needs no numba (its import and kernels weigh ~100 MB of
a process). Hand-written for the same reason as
flexopt.learning.explored: the thinning per trace is ours.
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import InputError
from .index import PointIndex, with_room


class SweptSpace:
    """The swept space: ``spacing`` (m) between kept vertices of a trace, ``vertices`` (N, 3) m
    and each trace's last kept vertex ``last`` (S, 3) m (NaN before its first).

    Build with :meth:`add` (the safety points of one step); query with :meth:`nearest`. Saved and
    loaded as plain data (:meth:`to_dict`, :meth:`from_dict`)."""

    def __init__(self, spacing: float, n_traces: int, vertices=None, last=None, traces=None):
        if not (isinstance(spacing, (int, float)) and np.isfinite(spacing) and spacing > 0):
            raise InputError(f"swept space: spacing must be a positive number of metres, got {spacing!r}")
        self.spacing = float(spacing)
        self.last = np.full((int(n_traces), 3), np.nan) if last is None else np.array(last, float).reshape(-1, 3)
        given = np.zeros((0, 3)) if vertices is None else np.asarray(vertices, float).reshape(-1, 3)
        if not (np.isfinite(given).all() and len(self.last) == n_traces):
            raise InputError(f"swept space: vertices must be finite (m) and last must have {n_traces} rows")
        # each vertex's trace (a space saved before traces were kept: every vertex in every trace)
        owner = np.full(len(given), -1, np.int64) if traces is None else np.asarray(traces, np.int64).reshape(-1)
        if len(owner) != len(given) or np.any((owner < -1) | (owner >= n_traces)):
            raise InputError(f"swept space: traces must give each of the {len(given)} vertices one of {n_traces} traces")
        self._buffer = np.empty((max(4096, 2 * len(given)), 3))
        self._buffer[:len(given)] = given
        self._trace = np.empty(len(self._buffer), np.int64)
        self._trace[:len(given)] = owner
        self._n = len(given)
        # (trace, cx, cy, cz): the cells, of a grid whose diagonal is the spacing, in which each
        # trace kept a vertex (a vertex of a space saved before traces were kept: in every trace)
        self._cell = self.spacing / np.sqrt(3.0)
        cells = np.floor(given / self._cell).astype(np.int64).tolist()
        self._cells = {(t, *c) for c, o in zip(cells, owner.tolist()) for t in ((o,) if o >= 0 else range(n_traces))}
        self._index = PointIndex(polyline=False)

    @property
    def vertices(self) -> np.ndarray:
        """(N, 3) m, a view: copy it to keep it."""
        return self._buffer[:self._n]

    def __len__(self) -> int:
        return self._n

    def add(self, points: np.ndarray, inside: np.ndarray) -> int:
        """Keep the safety points ``points`` (S, 3) m that are ``inside`` (S,) bool the patient,
        at least ``spacing`` from their trace's last vertex and in a grid cell with none of that
        trace's vertices yet; return how many were kept."""
        points = np.ascontiguousarray(points, float)
        if points.shape != self.last.shape or np.shape(inside) != (len(self.last),):
            raise InputError(f"swept space: add takes the {len(self.last)} traces' points (shape "
                             f"{self.last.shape}) and as many inside flags, got {points.shape} and {np.shape(inside)}")
        self._buffer, self._trace = with_room((self._buffer, self._trace), self._n, len(points))
        # in Python floats: a dozen points, for which numpy's per-call costs were most of the time
        s2, cell, last, kept = self.spacing ** 2, self._cell, self.last, 0
        for i, (x, y, z), (lx, ly, lz), inner in zip(range(len(points)), points.tolist(), last.tolist(),
                                                    np.asarray(inside, bool).tolist()):
            dx, dy, dz = x - lx, y - ly, z - lz  # (NaN before a trace's first vertex: not near it)
            if not inner or dx * dx + dy * dy + dz * dz < s2:
                continue
            key = (i, math.floor(x / cell), math.floor(y / cell), math.floor(z / cell))
            if key not in self._cells:
                self._cells.add(key)
                self._buffer[self._n] = last[i] = points[i]
                self._trace[self._n] = i
                self._n += 1
                kept += 1
        return kept

    def nearest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(nearest vertices (n, 3) m, distances (n,) m) for ``points`` (n, 3) m. With no vertex
        yet, the points themselves and distances 0 (nothing is known to be off)."""
        return self._indexed().nearest(self._buffer, self._n, points)

    def distance_rows(self, points: np.ndarray, jacobians: np.ndarray, select: np.ndarray,
                      delta: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """Rows keeping the ``select``ed points within ``delta`` (m) of the swept space to first
        order (:meth:`flexopt.learning.index.PointIndex.distance_rows`)."""
        return self._indexed().distance_rows(self._buffer, self._n, points, jacobians, select, delta)

    def _indexed(self) -> PointIndex:
        """The index, rebuilt if the space grew since its last build."""
        if self._index.size != self._n:
            self._index.build(self._buffer, self._n)
        return self._index

    def to_dict(self) -> dict[str, np.ndarray | float]:
        """Plain data (copies): {spacing (m), vertices (N, 3) m, last (S, 3) m, traces (N,): each
        vertex's trace}."""
        return {"spacing": self.spacing, "vertices": self.vertices.copy(), "last": self.last.copy(),
                "traces": self._trace[:self._n].copy()}

    @classmethod
    def from_dict(cls, data) -> "SweptSpace":
        """The space of :meth:`to_dict`; it answers and grows as the saved one would."""
        last = np.asarray(data["last"], float).reshape(-1, 3)
        traces = data.get("traces") if hasattr(data, "get") else None
        return cls(float(np.asarray(data["spacing"])), len(last), np.asarray(data["vertices"], float), last, traces)
