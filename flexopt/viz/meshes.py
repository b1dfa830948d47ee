"""Surface grids for plotting (same length unit in as out): ellipsoids and tubes."""
from __future__ import annotations

import numpy as np

from ..control.zones import Zone

#: Half the side (m) of the square drawn for a half-space zone's boundary plane.
PLANE_HALF_SIZE = 0.04


def ellipsoid(center: np.ndarray, axes: np.ndarray, n: int = 24) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Grid (x, y, z), each (n, n // 2 + 1), of the surface center + axes @ unit sphere: ``axes``
    (3, 3) has the semi-axis vectors as columns (rotation times diag(semi-axes))."""
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, n), np.linspace(0, np.pi, n // 2 + 1), indexing="ij")
    sphere = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)], axis=-1)
    pts = sphere @ np.asarray(axes).T + np.asarray(center)
    return pts[..., 0], pts[..., 1], pts[..., 2]


def covariance_axes(covariance: np.ndarray, n_sigma: float = 1.0) -> np.ndarray:
    """Semi-axis vectors (columns, (3, 3)) of the n_sigma ellipsoid of a 3x3 covariance: the
    eigenvectors scaled by n_sigma sqrt(eigenvalue) (same unit as sqrt(covariance))."""
    w, V = np.linalg.eigh(0.5 * (covariance + covariance.T))
    return V * (n_sigma * np.sqrt(np.clip(w, 0.0, None)))[None, :]


def tube(points: np.ndarray, radius: float, n: int = 14) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Grid (x, y, z), each (S, n), of a tube of ``radius`` around the polyline ``points`` (S, 3).
    The ring frames are parallel-transported along the line, so the grid does not twist."""
    points = np.asarray(points, float)
    tangent = np.gradient(points, axis=0) if len(points) > 1 else np.array([[0.0, 0.0, 1.0]])
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
    normal = np.cross(tangent[0], [1.0, 0.0, 0.0] if abs(tangent[0, 0]) < 0.9 else [0.0, 1.0, 0.0])
    normals = np.empty_like(points)
    for i, t in enumerate(tangent):
        normal = normal - (normal @ t) * t  # transport: keep the previous normal, made orthogonal
        normal /= max(np.linalg.norm(normal), 1e-12)
        normals[i] = normal
    binormals = np.cross(tangent, normals)
    phi = np.linspace(0, 2 * np.pi, n)
    ring = np.cos(phi)[None, :, None] * normals[:, None, :] + np.sin(phi)[None, :, None] * binormals[:, None, :]
    pts = points[:, None, :] + radius * ring
    return pts[..., 0], pts[..., 1], pts[..., 2]


def plane_patch(point: np.ndarray, normal: np.ndarray, half_size: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Grid (x, y, z), each (2, 2), of the square of side 2 ``half_size`` around ``point`` in the
    plane of ``normal`` (a half-space zone's boundary)."""
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    u = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    a, b = np.meshgrid([-half_size, half_size], [-half_size, half_size], indexing="ij")
    pts = np.asarray(point, float) + a[..., None] * u + b[..., None] * v
    return pts[..., 0], pts[..., 1], pts[..., 2]


def zone_mesh(zone: Zone, n: int = 24) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Grid (x, y, z) in m of a forbidden zone's surface: the sphere or ellipsoid, or a square of
    side 2 PLANE_HALF_SIZE of a half-space's boundary plane around its point."""
    if zone.type == "halfspace":
        return plane_patch(np.asarray(zone.center), np.asarray(zone.normal), PLANE_HALF_SIZE)
    axes = (np.eye(3) * zone.radius if zone.type == "sphere"
            else zone.rotation_matrix * np.asarray(zone.semi_axes))
    return ellipsoid(np.asarray(zone.center), axes, n)
