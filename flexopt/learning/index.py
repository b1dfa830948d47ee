"""A nearest-point index over a growing buffer of vertices, for a point cloud or a polyline
(SI units: m): the shared index of the explored path (flexopt.learning.explored) and the swept
space (flexopt.learning.swept).

A k-d tree over the first vertices (median splits, a bounding box a node) and the vertices added
since, searched one by one: the owner decides when to rebuild (:meth:`PointIndex.build`). A query
is exact (the nearest vertex, ties to the lower index), so an answer depends on the vertices
only, never on when the tree was built. Build, query and rows are numba kernels
(:mod:`._index_kernels`, compiled once and then loaded from numba's disk cache): a control step
asks for about a dozen points, for which scipy's cKDTree query and numpy's per-call costs were
most of the explored-space rule's time (benchmarks/run.py, ``qp_explored``: 1.8x qp's step with
them, 1.25x with the kernels).
Hand-written because no library keeps a growing polyline's nearest-segment queries fast (KD-trees
index points and are rebuilt to grow; the segment step and the rows are ours).
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from ..errors import InputError


class PointIndex:
    """Nearest points of a cloud (``polyline`` False: its vertices) or of a polyline (True: the
    segments next to the nearest vertex, at most half a segment's length farther than the true
    nearest point of the polyline when segments are short). Holds the tree only: the vertices are
    the owner's buffer, passed to every call with their count."""

    def __init__(self, polyline: bool):
        self.polyline = bool(polyline)
        self._tree = None  # no tree yet: made at the first build or query (numba imported then)

    @property
    def size(self) -> int:
        """Vertices in the tree (those after them are searched one by one)."""
        return 0 if self._tree is None else len(self._tree[0])

    def _trees(self) -> tuple:
        """The tree's arrays (an empty tree before the first build)."""
        if self._tree is None:
            self.build(np.zeros((0, 3)), 0)
        return self._tree

    def build(self, vertices: np.ndarray, n: int) -> None:
        """The tree of ``vertices``' first ``n`` rows (m)."""
        self._tree = _kernels().build(vertices, n)

    def nearest(self, vertices: np.ndarray, n: int, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(closest points (m, 3) m, distances (m,) m) of ``points`` (m, 3) m among the first
        ``n`` of ``vertices``; with none, the points themselves and 0 (nothing is known)."""
        points = np.ascontiguousarray(points, float).reshape(-1, 3)
        if n == 0:
            return points.copy(), np.zeros(len(points))
        return _kernels().nearest(points, vertices, n, *self._trees(), self.polyline)

    def distance_rows(self, vertices: np.ndarray, n: int, points: np.ndarray, jacobians: np.ndarray,
                      select: np.ndarray, delta: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """The first-order rows of "within ``delta`` (m) of the closest point" for the
        ``select``ed (bool (k,)) of ``points`` (k, 3) m with Jacobians (k, 3, n_dof):
        u_i' J_i dq <= delta - d_i (u_i the unit vector from the closest point, d_i the distance;
        the distance is convex, so this is its tangent plane). Returns (G (r, n_dof), h (r,) m,
        the rows' points (r,), the largest d_i of the selected, m); a point within 1 nm of the
        closest has no direction and no row; with no vertex, no row and 0."""
        points, jacobians = np.ascontiguousarray(points, float), np.ascontiguousarray(jacobians, float)
        select = np.ascontiguousarray(select, bool)
        k = len(points)
        if points.shape != (k, 3) or jacobians.shape[:2] != (k, 3) or jacobians.ndim != 3 or select.shape != (k,):
            # (the kernel indexes them unchecked)
            raise InputError(f"distance rows: points (k, 3), Jacobians (k, 3, n_dof) and select (k,) must agree, "
                             f"got {points.shape}, {jacobians.shape} and {select.shape}")
        if n == 0:
            return np.zeros((0, jacobians.shape[2])), np.zeros(0), np.zeros(0, np.int64), 0.0
        return _kernels().distance_rows(points, jacobians, select, float(delta), vertices, n, *self._trees(),
                                       self.polyline)


def warm() -> None:
    """Compile the kernels now (or load them from numba's cache: ~10 s the first time on a
    machine, ~0.3 s after), with the argument types of every later call, so that no step pays
    for it (QPController.prepare)."""
    vertices = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1e-3]])
    for polyline in (False, True):
        index = PointIndex(polyline)
        index.build(vertices, 2)
        index.nearest(vertices, 2, vertices)
        index.distance_rows(vertices, 2, vertices, np.zeros((2, 3, 1)), np.ones(2, bool), 1e-3)


def with_room(arrays: tuple[np.ndarray, ...], used: int, more: int) -> tuple[np.ndarray, ...]:
    """``arrays`` (buffers of the same length whose first ``used`` rows hold data), each grown to
    twice ``used + more`` rows when they lack room for ``more`` rows; the same arrays otherwise."""
    if used + more <= len(arrays[0]):
        return arrays
    out = []
    for a in arrays:
        grown = np.empty((2 * (used + more),) + a.shape[1:], a.dtype)
        grown[:used] = a[:used]
        out.append(grown)
    return tuple(out)


@lru_cache(maxsize=None)
def numba_kernels(module: str):
    """The numba kernels of ``flexopt.learning.<module>``, compiled (or loaded from numba's cache)
    at the first use, so that importing flexopt does not import numba."""
    import importlib

    return importlib.import_module(f"{__package__}.{module}")


def _kernels():
    return numba_kernels("_index_kernels")
