"""numba kernels of flexopt.learning.index (SI units: m): a k-d tree over the first vertices of
a buffer, built as a median split along the widest extent with leaves of at most LEAF vertices
and a bounding box a node; the nearest vertex over the tree and the vertices added since
(searched one by one); the nearest point of a cloud or of a polyline; and the rows of the
distance's first-order change along a point's Jacobian."""
from __future__ import annotations

import numba
import numpy as np

#: Vertices in a leaf of the tree.
LEAF = 8


@numba.njit(cache=True)
def build(vertices, n):  # pragma: no cover (numba)
    """The tree of vertices 0..n - 1: (order (n,), the vertices' permutation that makes each
    node's a contiguous range; the vertices in that order (n, 3) m, so that a leaf's are read
    from one place; nodes (m, 3) int64: start, stop, first child (-1 for a leaf); boxes (m, 2, 3)
    m: each node's bounding box, low and high corners)."""
    order = np.arange(n)
    size = n + 1  # a split leaves halves of at least LEAF / 2 vertices: at most n / 4 leaves
    nodes = np.full((size, 3), -1, np.int64)
    boxes = np.zeros((size, 2, 3))
    nodes[0, 0], nodes[0, 1] = 0, n
    count = 1
    stack = [0]
    while stack:
        node = stack.pop()
        start, stop = nodes[node, 0], nodes[node, 1]
        axis, widest = 0, -1.0
        for c in range(3):
            low, high = np.inf, -np.inf
            for i in range(start, stop):
                x = vertices[order[i], c]
                low, high = min(low, x), max(high, x)
            boxes[node, 0, c], boxes[node, 1, c] = low, high
            if high - low > widest:
                axis, widest = c, high - low
        if stop - start <= LEAF:
            continue
        keys = np.empty(stop - start)
        for i in range(start, stop):
            keys[i - start] = vertices[order[i], axis]
        order[start:stop] = order[start:stop][np.argsort(keys, kind="mergesort")]
        middle = (start + stop) // 2
        nodes[node, 2] = count
        for child, (a, b) in enumerate(((start, middle), (middle, stop))):
            nodes[count + child, 0], nodes[count + child, 1] = a, b
            stack.append(count + child)
        count += 2
    return order, vertices[order], nodes[:count], boxes[:count]


@numba.njit(cache=True, inline="always")
def _box_distance(boxes, node, px, py, pz):  # pragma: no cover (numba)
    """Squared distance from (px, py, pz) to a node's bounding box (0 inside)."""
    d2 = 0.0
    for c, x in enumerate((px, py, pz)):
        gap = max(boxes[node, 0, c] - x, x - boxes[node, 1, c], 0.0)
        d2 += gap * gap
    return d2


@numba.njit(cache=True, inline="always")
def _closer(vertex, i, px, py, pz, best, best_i):  # pragma: no cover (numba)
    """(squared distance, index) of the nearer of vertex i (``vertex`` (3,) m) and the best so
    far (ties: the lower index, so that the answer depends on the vertices only, not on how the
    tree split them)."""
    dx, dy, dz = px - vertex[0], py - vertex[1], pz - vertex[2]
    d2 = dx * dx + dy * dy + dz * dz
    if d2 < best or (d2 == best and i < best_i):
        return d2, i
    return best, best_i


@numba.njit(cache=True)
def _nearest_vertex(vertices, n, order, ordered, nodes, boxes, px, py, pz):  # pragma: no cover (numba)
    """The index of the vertex (of 0..n - 1) nearest to (px, py, pz): the tree's, nearer child
    first and a node pruned when its bounding box is farther than the best so far, then the
    vertices after the tree's."""
    best, best_i = np.inf, np.int64(-1)
    n_tree = len(order)
    if n_tree:
        stack = np.empty(64, np.int64)  # a depth-first search holds one node a level and two
        gaps = np.empty(64)
        stack[0], gaps[0], top = 0, 0.0, 1
        while top:
            top -= 1
            node = stack[top]
            if gaps[top] > best:  # (equal: a tie to a lower index may be in it)
                continue
            first = nodes[node, 2]
            if first < 0:
                for i in range(nodes[node, 0], nodes[node, 1]):
                    best, best_i = _closer(ordered[i], order[i], px, py, pz, best, best_i)
                continue
            near, far = _box_distance(boxes, first, px, py, pz), _box_distance(boxes, first + 1, px, py, pz)
            a, b = (first, first + 1) if near <= far else (first + 1, first)
            stack[top], gaps[top] = b, max(near, far)
            stack[top + 1], gaps[top + 1] = a, min(near, far)
            top += 2
    # the tail in index order, so a strict < keeps the lower index of a tie (and the loop is
    # branch-free enough to vectorise)
    for i in range(n_tree, n):
        dx, dy, dz = px - vertices[i, 0], py - vertices[i, 1], pz - vertices[i, 2]
        d2 = dx * dx + dy * dy + dz * dz
        if d2 < best:
            best, best_i = d2, i
    return best_i


@numba.njit(cache=True, inline="always")
def _closest(vertices, n, order, ordered, nodes, boxes, polyline, px, py, pz):  # pragma: no cover (numba)
    """(the closest point (x, y, z), squared distance) to (px, py, pz): the nearest vertex j of
    a cloud, or of a polyline the nearest point of its segments next to j, (j - 1, j) and
    (j, j + 1) (a lone vertex: itself)."""
    j = _nearest_vertex(vertices, n, order, ordered, nodes, boxes, px, py, pz)
    cx, cy, cz = vertices[j, 0], vertices[j, 1], vertices[j, 2]
    dx, dy, dz = px - cx, py - cy, pz - cz
    best = dx * dx + dy * dy + dz * dz
    if polyline:
        for a in (j - 1, j):
            if a < 0 or a + 1 >= n:
                continue
            abx = vertices[a + 1, 0] - vertices[a, 0]
            aby = vertices[a + 1, 1] - vertices[a, 1]
            abz = vertices[a + 1, 2] - vertices[a, 2]
            l2 = abx * abx + aby * aby + abz * abz
            dx, dy, dz = px - vertices[a, 0], py - vertices[a, 1], pz - vertices[a, 2]
            t = min(max((dx * abx + dy * aby + dz * abz) / l2, 0.0), 1.0) if l2 > 0 else 0.0
            dx, dy, dz = dx - t * abx, dy - t * aby, dz - t * abz
            d2 = dx * dx + dy * dy + dz * dz
            if d2 < best:
                best, cx, cy, cz = d2, px - dx, py - dy, pz - dz
    return cx, cy, cz, best


@numba.njit(cache=True)
def nearest(points, vertices, n, order, ordered, nodes, boxes, polyline):  # pragma: no cover (numba)
    """(closest points (m, 3) m, distances (m,) m) of ``points`` (m, 3) m (_closest)."""
    m = len(points)
    closest = np.empty((m, 3))
    distance = np.empty(m)
    for p in range(m):
        cx, cy, cz, d2 = _closest(vertices, n, order, ordered, nodes, boxes, polyline,
                                  points[p, 0], points[p, 1], points[p, 2])
        closest[p, 0], closest[p, 1], closest[p, 2] = cx, cy, cz
        distance[p] = np.sqrt(d2)
    return closest, distance


@numba.njit(cache=True)
def distance_rows(points, jacobians, select, delta, vertices, n, order, ordered, nodes, boxes,
                  polyline):  # pragma: no cover (numba)
    """For the ``select``ed (n,) of ``points`` (n, 3) m with Jacobians (n, 3, n_dof): the rows
    u' J_i dq <= delta - d_i, d_i the distance to the closest point c_i and u the unit vector
    from c_i to the point, a point nearer than 1 nm left out (it has no direction): (G (r,
    n_dof), h (r,) m, the rows' points (r,), the largest d_i of the selected, m)."""
    k, n_dof = int(select.sum()), jacobians.shape[2]
    G = np.zeros((k, n_dof))
    h = np.empty(k)
    kept = np.empty(k, np.int64)
    r, measure = 0, 0.0
    for i in range(len(points)):
        if not select[i]:
            continue
        px, py, pz = points[i, 0], points[i, 1], points[i, 2]
        cx, cy, cz, d2 = _closest(vertices, n, order, ordered, nodes, boxes, polyline, px, py, pz)
        d = np.sqrt(d2)
        measure = max(measure, d)
        if not d > 1e-9:
            continue
        for c, u in enumerate(((px - cx) / d, (py - cy) / d, (pz - cz) / d)):
            for j in range(n_dof):
                G[r, j] += u * jacobians[i, c, j]
        h[r] = delta - d
        kept[r] = i
        r += 1
    return G[:r], h[:r], kept[:r], measure
