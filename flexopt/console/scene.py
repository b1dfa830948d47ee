"""The console's 3-D view in viser: organs, trocar, the body's tube, the explored space (the
learned mixture), forbidden zones, the tip and the target's handle, in the colours of the
figures (flexopt.viz.scene). The world is the trocar frame in metres, z into the patient
drawn downward; surfaces come from flexopt.viz.meshes' grids, cut here into triangles.
"""
from __future__ import annotations

import time
from typing import Any, Callable, Sequence

import numpy as np
from matplotlib.colors import to_rgb

from ..sim.scene import Problem
from ..viz.meshes import covariance_axes, ellipsoid, tube, zone_mesh
from ..viz.scene import MIXTURE_COLOUR, ORGAN_COLOUR, OUTSIDE_RADII, TROCAR_COLOUR, ZONE_COLOUR
from .loop import ConsoleState

BODY_COLOUR = "#3a6fc4"
TIP_COLOUR = "#111111"
#: The reference the controller is given: red, as the figures' LQR curve and attractors.
REFERENCE_COLOUR = "#d62728"
#: The default view: from outside the patient (elevation, rad) and from the side (azimuth, rad),
#: as the figures' (flexopt.viz.scene.SceneAxes), the whole scene within the field of view.
ELEVATION, AZIMUTH, FOV = np.radians(20.0), np.radians(-62.0), np.radians(50.0)
#: Seconds between two redraws of the explored space (a mixture changes slowly; each is a mesh).
MIXTURE_EVERY = 0.5


def rgb(colour: str) -> tuple[int, int, int]:
    """A matplotlib colour as viser's 0-255 RGB."""
    r, g, b = to_rgb(colour)
    return int(round(255 * r)), int(round(255 * g)), int(round(255 * b))


def grid_mesh(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (R C, 3), faces (2 (R-1)(C-1), 3)) of the surface grids x, y, z, each (R, C)
    (flexopt.viz.meshes): two triangles per cell."""
    rows, cols = np.shape(x)
    vertices = np.stack([np.ravel(x), np.ravel(y), np.ravel(z)], axis=1).astype(np.float32)
    i, j = np.meshgrid(np.arange(rows - 1), np.arange(cols - 1), indexing="ij")
    a = (i * cols + j).ravel()
    b, c, d = a + 1, a + cols, a + cols + 1
    faces = np.concatenate([np.stack([a, c, b], axis=1), np.stack([b, c, d], axis=1)]).astype(np.uint32)
    return vertices, faces


def merged(meshes: Sequence[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """Several (vertices, faces), at least one, as one mesh (one scene node)."""
    offsets = np.cumsum([0] + [len(v) for v, _ in meshes[:-1]])
    return (np.concatenate([v for v, _ in meshes]),
            np.concatenate([f + np.uint32(o) for (_, f), o in zip(meshes, offsets)]))


def body_mesh(state: ConsoleState, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """The tube of ``radius`` m around the body from OUTSIDE_RADII radii outside the port to
    the tip, resampled evenly along the body to the backbone's fixed sample count, so that
    its faces stay from step to step while the part outside the port shortens."""
    s, points = state.backbone_s, state.backbone
    even = np.linspace(max(float(s[0]), -OUTSIDE_RADII * radius), float(s[-1]), len(s))
    return grid_mesh(*tube(np.stack([np.interp(even, s, points[:, i]) for i in range(3)], axis=1), radius))


def view_pose(points: np.ndarray, fov: float = FOV) -> tuple[np.ndarray, np.ndarray]:
    """(camera position, look-at point), m: the default view, from ELEVATION above the
    patient and AZIMUTH, far enough that the sphere around ``points`` (N, 3) m fills the
    field of view ``fov`` (rad)."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre, radius = (lo + hi) / 2, max(float(np.linalg.norm(hi - lo)) / 2, 1e-3)
    distance = 1.15 * radius / np.sin(fov / 2)
    # z points into the patient, so "above" is -z
    direction = np.array([np.cos(ELEVATION) * np.cos(AZIMUTH), np.cos(ELEVATION) * np.sin(AZIMUTH),
                          -np.sin(ELEVATION)])
    return centre + distance * direction, centre


class SceneView:
    """The 3-D scene of one console on a viser server; :meth:`update` redraws what moves.

    ``on_target(position)`` is called with the handle's position (m) when a person drags it.
    """

    def __init__(self, server: Any, problem: Problem, radius: float, state: ConsoleState,
                 on_target: Callable[[np.ndarray], None]):
        self.scene, self.radius = server.scene, radius
        scene = self.scene
        scene.set_up_direction("-z")
        organs = [grid_mesh(*ellipsoid(np.asarray(o.center), o.matrix * np.asarray(o.semi_axes), n=40))
                  for o in problem.obstacles]
        for i, (v, f) in enumerate(organs):
            scene.add_mesh_simple(f"/organs/{i}", v, f, color=rgb(ORGAN_COLOUR), opacity=0.6)
        self._trocar(radius)
        v, f = body_mesh(state, radius)
        self.body = scene.add_mesh_simple("/body", v, f, color=rgb(BODY_COLOUR), side="double")
        self.tip = scene.add_icosphere("/tip", radius=0.6 * radius, color=rgb(TIP_COLOUR), position=state.tip)
        self.reference = scene.add_icosphere("/reference", radius=0.4 * radius, color=rgb(REFERENCE_COLOUR),
                                             position=state.reference)
        self.handle = scene.add_transform_controls("/target", scale=5 * radius, disable_rotations=True,
                                                   depth_test=False, position=state.target)
        scene.add_icosphere("/target/ball", radius=0.5 * radius, color=(255, 255, 255))

        @self.handle.on_update
        def _(event: Any) -> None:
            on_target(np.array(self.handle.position, float))

        self._zones: tuple = ()
        self._nodes: dict[str, Any] = {}
        self._means = np.zeros((0, 4))
        self._mixture_time = -np.inf
        self.update(state)
        extent = [body_mesh(state, radius)[0], state.target[None], state.means[:, 1:4]]
        extent += [v for v, _ in organs]
        position, look_at = view_pose(np.vstack(extent))
        server.initial_camera.position, server.initial_camera.look_at = position, look_at
        server.initial_camera.fov, server.initial_camera.near = FOV, 1e-3

    def _trocar(self, radius: float) -> None:
        """The port, a ring of 1.5 body radii in the z = 0 plane, and its axis (z) drawn from
        the shaft's outside part to the deepest organ's level."""
        phi = np.linspace(0, 2 * np.pi, 48)
        ring = 1.5 * radius * np.stack([np.cos(phi), np.sin(phi), 0 * phi], axis=1)
        v, f = grid_mesh(*tube(ring, 0.15 * radius, n=8))
        self.scene.add_mesh_simple("/trocar", v, f, color=rgb(TROCAR_COLOUR))
        axis = np.array([[[0.0, 0.0, -OUTSIDE_RADII * radius], [0.0, 0.0, 0.0]]])
        self.scene.add_line_segments("/trocar/axis", axis, colors=rgb(TROCAR_COLOUR), thickness=0.2 * radius)

    def set_target(self, target: np.ndarray) -> None:
        """Put the handle at ``target`` (m), e.g. after a reset."""
        self.handle.position = tuple(float(x) for x in target)

    def update(self, state: ConsoleState) -> None:
        """Redraw the body, the tip, the reference, the zones in force and (at most every
        MIXTURE_EVERY s) the explored space."""
        self.body.vertices = body_mesh(state, self.radius)[0]
        self.tip.position = tuple(state.tip)
        self.reference.position = tuple(state.reference)
        if state.zones != self._zones:
            self._zones = state.zones
            self._replace("/zones", [grid_mesh(*zone_mesh(z, n=32)) for z in state.zones],
                          color=rgb(ZONE_COLOUR), opacity=0.45, side="double")
        now = time.monotonic()
        if now - self._mixture_time >= MIXTURE_EVERY and not np.array_equal(state.means, self._means):
            self._mixture_time, self._means = now, state.means
            self._replace("/explored", [grid_mesh(*ellipsoid(mu[1:4], covariance_axes(cov[1:4, 1:4]), n=16))
                                        for mu, cov in zip(state.means, state.covariances)],
                          color=rgb(MIXTURE_COLOUR), wireframe=True, opacity=0.7)

    def _replace(self, name: str, meshes: list[tuple[np.ndarray, np.ndarray]], **style: Any) -> None:
        """Draw ``meshes`` as the one node ``name`` in place of its previous drawing (none if empty)."""
        old = self._nodes.pop(name, None)
        if meshes:
            self._nodes[name] = self.scene.add_mesh_simple(name, *merged(meshes), **style)
        elif old is not None:
            old.remove()
