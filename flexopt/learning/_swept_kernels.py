"""numba kernels of flexopt.learning.swept (SI units: m): the per-trace grid cells as a hash set
of (trace, cx, cy, cz) keys, open addressing with linear probing, and the thinning of a step's
safety points into it. A step adds about a dozen points, for which numpy's and a Python set's
per-call costs were most of the swept space's time (about 5 % of every qp step)."""
from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, inline="always")
def _slot(keys, used, t, cx, cy, cz):  # pragma: no cover (numba)
    """The slot of key (t, cx, cy, cz): its own, or the free one where it would go."""
    mask = len(used) - 1
    s = ((t * 2654435761) ^ (cx * 73856093) ^ (cy * 19349663) ^ (cz * 83492791)) & mask
    while used[s] and not (keys[s, 0] == t and keys[s, 1] == cx and keys[s, 2] == cy and keys[s, 3] == cz):
        s = (s + 1) & mask
    return s


@numba.njit(cache=True)
def mark(keys, used, t, cx, cy, cz):  # pragma: no cover (numba)
    """Put the key in the set; return whether it was new."""
    s = _slot(keys, used, t, cx, cy, cz)
    if used[s]:
        return False
    used[s] = True
    keys[s, 0], keys[s, 1], keys[s, 2], keys[s, 3] = t, cx, cy, cz
    return True


@numba.njit(cache=True)
def fill(keys, used, vertices, owner, n, n_traces, cell):  # pragma: no cover (numba)
    """Mark the cells of vertices 0..n - 1, each in its owner's trace (every trace for owner -1,
    a space saved before traces were kept); return how many keys are in the set."""
    count = 0
    for i in range(n):
        cx = np.int64(np.floor(vertices[i, 0] / cell))
        cy = np.int64(np.floor(vertices[i, 1] / cell))
        cz = np.int64(np.floor(vertices[i, 2] / cell))
        first, stop = (owner[i], owner[i] + 1) if owner[i] >= 0 else (0, n_traces)
        for t in range(first, stop):
            count += mark(keys, used, t, cx, cy, cz)
    return count


@numba.njit(cache=True)
def add(points, inside, last, spacing2, cell, keys, used, vertices, owner, n):  # pragma: no cover (numba)
    """Keep each point i (in order) that is inside, at least sqrt(``spacing2``) from ``last[i]`` (NaN:
    none yet) and in a cell its trace has not marked: appended to ``vertices`` / ``owner`` from
    row n (room for every point), its cell marked, ``last[i]`` set; return how many were kept."""
    k = 0
    for i in range(len(points)):
        dx, dy, dz = points[i, 0] - last[i, 0], points[i, 1] - last[i, 1], points[i, 2] - last[i, 2]
        if not inside[i] or dx * dx + dy * dy + dz * dz < spacing2:
            continue
        cx = np.int64(np.floor(points[i, 0] / cell))
        cy = np.int64(np.floor(points[i, 1] / cell))
        cz = np.int64(np.floor(points[i, 2] / cell))
        if mark(keys, used, i, cx, cy, cz):
            vertices[n + k] = points[i]
            owner[n + k] = i
            last[i] = points[i]
            k += 1
    return k
