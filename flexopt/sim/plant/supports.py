"""What holds the Cosserat rod (flexopt.sim.plant.rod) in place: the carrier, which moves its
base (node 0 and element 0's director) over each control period, and the frictionless ring at
the trocar, which pulls its crossing of the port plane onto the trocar axis. The PyElastica
classes are built by functions of the ``elastica`` module so that it is imported only when a
rod is used. Units: SI (m, s, N).
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np


def _rodrigues(a: np.ndarray) -> np.ndarray:
    """exp([a]x) of rotation vectors a (n, 3), rad: rotation matrices (n, 3, 3)."""
    angle = np.linalg.norm(a, axis=1)
    unit = a / np.where(angle > 1e-12, angle, 1.0)[:, None]
    k = np.zeros((len(a), 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -unit[:, 2], unit[:, 1], -unit[:, 0]
    k[:, 1, 0], k[:, 2, 0], k[:, 2, 1] = unit[:, 2], -unit[:, 1], unit[:, 0]
    return (np.eye(3) + np.sin(angle)[:, None, None] * k
            + (1 - np.cos(angle))[:, None, None] * np.einsum("nij,njk->nik", k, k))


def _log(r: np.ndarray) -> np.ndarray:
    """The rotation vector (rad) of a rotation matrix r (angle < pi: per period it is small)."""
    cos = min(1.0, max(-1.0, (np.trace(r) - 1) / 2))
    angle = math.acos(cos)
    axis = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    return 0.5 * axis if angle < 1e-9 else angle / (2 * math.sin(angle)) * axis


class BaseMotion:
    """The carrier's motion of node 0 and element 0 over one control period [t0, t0 + T]: the
    position moves linearly, the frame turns at a constant rate (world rotation vector a). The
    integrator asks at whole and half time steps: positions, directors and the material angular
    velocity are tabulated on that grid once per period (``grid`` + 1 points), so that a call
    is an index (the integrator makes three a step)."""

    def __init__(self, position: np.ndarray, directors: np.ndarray, grid: int):
        self.t0, self.period, self.grid = 0.0, 1.0, grid
        self.velocity = np.zeros(3)
        self.positions = np.repeat(position[None], grid + 1, axis=0)
        self.directors = np.repeat(directors[None], grid + 1, axis=0)
        self.omegas = np.zeros((grid + 1, 3))

    def plan(self, t0: float, period: float, position: np.ndarray, directors: np.ndarray) -> None:
        """From where the base is now to ``position``, ``directors`` (Elastica's Q = R^T) at t0 + T."""
        p0, r0 = self.positions[-1], self.directors[-1].T
        self.t0, self.period = t0, period
        self.velocity = (position - p0) / period
        turn = _log(directors.T @ r0.T)
        s = np.linspace(0.0, 1.0, self.grid + 1)[:, None]
        self.positions = p0 + s * (position - p0)
        self.directors = np.einsum("nij,jk->nki", _rodrigues(s * turn[None, :]), r0)  # (R(s) r0)^T
        # Elastica's angular velocity is in the material frame: Q w, w = a / T in the world
        self.omegas = self.directors @ (turn / period)

    def index(self, t: float) -> int:
        """The grid point of time t (s) within the period."""
        return min(max(int(round((t - self.t0) / self.period * self.grid)), 0), self.grid)


def constraint_class(ea: Any) -> type:
    class MovingBase(ea.ConstraintBase):
        """Node 0 and element 0 follow the carrier (a BaseMotion)."""

        def __init__(self, *args: Any, motion: BaseMotion, **kwargs: Any):
            super().__init__(**kwargs)
            self.motion = motion

        def constrain_values(self, system: Any, time: float) -> None:
            motion = self.motion
            j = motion.index(float(time))
            system.position_collection[:, 0] = motion.positions[j]
            system.director_collection[:, :, 0] = motion.directors[j]

        def constrain_rates(self, system: Any, time: float) -> None:
            motion = self.motion
            system.velocity_collection[:, 0] = motion.velocity
            system.omega_collection[:, 0] = motion.omegas[motion.index(float(time))]

    return MovingBase


def ring_class(ea: Any) -> type:
    import numba

    @numba.njit(cache=True)
    def ring_forces(position, velocity, forces, stiffness, damping, reach):  # pragma: no cover (numba)
        n = position.shape[1]
        k, w = -1, 1.0
        for j in range(n - 1):
            z0, z1 = position[2, j], position[2, j + 1]
            if z0 < 0.0 <= z1:  # the first segment to cross the port plane
                k, w = j, -z0 / (z1 - z0)
                break
        if k < 0:
            if not -reach <= position[2, n - 1] < 0.0:
                return  # the rigid shaft crosses the port, or the tip is not at it yet
            k = n - 2  # the tip in the cannula, just outside the port plane
        chord = position[:, k + 1] - position[:, k]
        tangent = chord / np.sqrt(np.sum(chord * chord))
        point = position[:, k] + w * chord
        point -= np.sum(point * tangent) * tangent  # from the trocar point, across the body
        offset = np.sqrt(np.sum(point * point))
        if offset > reach:  # the spring saturates: a body far off the port is not flung onto it
            point *= reach / offset
        speed = (1 - w) * velocity[:, k] + w * velocity[:, k + 1]
        force = -stiffness * point - damping * speed
        force -= np.sum(force * tangent) * tangent
        forces[:, k] += (1 - w) * force
        forces[:, k + 1] += w * force

    class TrocarRing(ea.NoForces):
        """A frictionless ring at the port: where the rod crosses the plane z = 0 (the first
        segment whose nodes straddle it), or at the tip while it lies within ``reach`` m before
        that plane (in the cannula: the robot starts with its tip at the port), a spring of
        ``stiffness`` N/m pulls the body across onto the trocar point, saturating at ``reach``
        m of offset, and a damper of ``damping`` N s/m slows it; the force is normal to the
        segment (no friction along the body) and shared by the segment's two nodes. Nothing
        acts while the rigid shaft crosses the port."""

        def __init__(self, stiffness: float, damping: float, reach: float):
            super().__init__()
            self.stiffness, self.damping, self.reach = stiffness, damping, reach

        def apply_forces(self, system: Any, time: float = 0.0) -> None:
            ring_forces(system.position_collection, system.velocity_collection, system.external_forces,
                        self.stiffness, self.damping, self.reach)

    return TrocarRing
