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
least ``spacing`` from that trace's last one, so a body at rest adds nothing, and when no vertex
of any trace lies in its cell of a grid of side ``spacing`` / (2 sqrt(3)), so a body that comes
back where it has been adds nothing either: the cloud grows with the volume swept, not with the
time spent (a periodic motion of 100,000 steps would otherwise keep a vertex per moving point and
step). The cells' diagonal is half the spacing so that where traces overlap (a body following
itself) the cloud stays about as dense as one trace: with the diagonal a whole spacing, a 5-module
retraction held to the sparser cloud grazed an organ. Every sampled position is within
``spacing`` of a vertex (its trace's last, or its cell's, within half of it); distances are to the nearest vertex, never less than the distance to the sampled
traces, at most ``spacing`` more. The cloud grows while the body moves and is frozen while it is
held to; the index (a scipy cKDTree) is rebuilt at the first query after a growth.
Hand-written for the same reason as flexopt.learning.explored: the thinning per trace is ours,
the KD-tree scipy's.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ..errors import InputError


class SweptSpace:
    """The swept space: ``spacing`` (m) between kept vertices of a trace, ``vertices`` (N, 3) m
    and each trace's last kept vertex ``last`` (S, 3) m (NaN before its first).

    Build with :meth:`add` (the safety points of one step); query with :meth:`nearest`. Saved and
    loaded as plain data (:meth:`to_dict`, :meth:`from_dict`)."""

    def __init__(self, spacing: float, n_traces: int, vertices=None, last=None):
        if not (isinstance(spacing, (int, float)) and np.isfinite(spacing) and spacing > 0):
            raise InputError(f"swept space: spacing must be a positive number of metres, got {spacing!r}")
        self.spacing = float(spacing)
        self.last = np.full((int(n_traces), 3), np.nan) if last is None else np.array(last, float).reshape(-1, 3)
        given = np.zeros((0, 3)) if vertices is None else np.asarray(vertices, float).reshape(-1, 3)
        if not (np.isfinite(given).all() and len(self.last) == n_traces):
            raise InputError(f"swept space: vertices must be finite (m) and last must have {n_traces} rows")
        self._buffer = np.empty((max(4096, 2 * len(given)), 3))
        self._buffer[:len(given)] = given
        self._n = len(given)
        # cells of a grid whose diagonal is half the spacing, each holding at least one vertex
        self._cell = self.spacing / (2 * np.sqrt(3.0))
        self._cells = set(map(tuple, np.floor(given / self._cell).astype(np.int64).tolist()))
        self._tree: cKDTree | None = None
        self._n_tree = 0

    @property
    def vertices(self) -> np.ndarray:
        """(N, 3) m, a view: copy it to keep it."""
        return self._buffer[:self._n]

    def __len__(self) -> int:
        return self._n

    def add(self, points: np.ndarray, inside: np.ndarray) -> int:
        """Keep the safety points ``points`` (S, 3) m that are ``inside`` (S,) bool the patient,
        at least ``spacing`` from their trace's last vertex and in a grid cell with no vertex yet;
        return how many were kept."""
        step = points - self.last
        far = np.flatnonzero(inside & ~(np.einsum("ij,ij->i", step, step) < self.spacing ** 2))  # NaN: a first
        if not far.size:
            return 0
        new = []
        for i, cell in zip(far.tolist(), np.floor(points[far] / self._cell).astype(np.int64).tolist()):
            cell = tuple(cell)
            if cell not in self._cells:
                self._cells.add(cell)
                new.append(i)
        k = len(new)
        if k:
            if self._n + k > len(self._buffer):
                grown = np.empty((2 * (self._n + k), 3))
                grown[:self._n] = self._buffer[:self._n]
                self._buffer = grown
            self._buffer[self._n:self._n + k] = points[new]
            self._n += k
            self.last[new] = points[new]
        return k

    def nearest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(nearest vertices (n, 3) m, distances (n,) m) for ``points`` (n, 3) m. With no vertex
        yet, the points themselves and distances 0 (nothing is known to be off)."""
        points = np.asarray(points, float).reshape(-1, 3)
        if self._n == 0:
            return points.copy(), np.zeros(len(points))
        if self._tree is None or self._n_tree != self._n:
            self._tree, self._n_tree = cKDTree(self._buffer[:self._n].copy()), self._n
        d, i = self._tree.query(points, k=1)
        return self._buffer[i], d

    def to_dict(self) -> dict[str, np.ndarray | float]:
        """Plain data (copies): {spacing (m), vertices (N, 3) m, last (S, 3) m}."""
        return {"spacing": self.spacing, "vertices": self.vertices.copy(), "last": self.last.copy()}

    @classmethod
    def from_dict(cls, data) -> "SweptSpace":
        """The space of :meth:`to_dict`; it answers and grows as the saved one would."""
        last = np.asarray(data["last"], float).reshape(-1, 3)
        return cls(float(np.asarray(data["spacing"])), len(last), np.asarray(data["vertices"], float), last)
