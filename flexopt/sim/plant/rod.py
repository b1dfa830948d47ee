"""A Cosserat-rod plant (PyElastica): a body that sags, bends between its arcs and lags.

One rod spans the modules, ``n`` elements per module, each of rest length L0 / n. The controller's
command q sets the rod's *rest* shape: the strains (rest_sigma, rest_kappa) of a PCC body
discretised at the rod's nodes and element midpoints, so that without gravity the rod at rest
*is* that PCC body (each element the chord of its arc, its director the arc's frame at its
midpoint). On a model without an actuation block that body is the command's; on an actuated
model it is what the actuators' pressures (tensions) make of each module
(:func:`flexopt.robot.pressure.rest_configuration`: the rest strains of the pressures' chambers,
or the tendons' moment over the rod's own E I): the command's feedforward for gravity, delivered
within [0, max], and the rod's own weight and stiffness then make the shape. The carrier moves the rod's base: node 0 and element 0's director are prescribed
(element 0's director is the frame at its midpoint, half an element into module 1, as every
element's director is), interpolated over the control period. Gravity, a uniform linear damping and a
frictionless ring at the trocar (a spring pulling the body's crossing of the port plane onto
the trocar axis, with its normal velocity damped; flexopt.sim.plant.supports) act on it. Each
module's rest curvature follows the command at most at ``actuator_bending_rate``
(:meth:`ElasticaPlant.follow`): faster large bends make the rod go NaN.

Time: PositionVerlet at a step of 0.8 dl sqrt(rho / E) (the stable step measured here), a whole
number of steps per control period. Units: SI (m, s, kg, Pa, N).
"""
from __future__ import annotations

import math
from functools import lru_cache

import casadi as ca
import numpy as np

from ...compiled import Buffered
from ...errors import PlantError
from ...robot import Robot, pcc
from ...robot.configuration import Layout
from ...robot.pressure import rest_configuration
from .base import BodySample, Plant
from .kinematic import BackboneSampler
from .settings import PlantSettings
from .supports import BaseMotion, constraint_class, ring_class

#: beta_1 L of a cantilever's first bending mode: w1 = BETA1^2 sqrt(E I / (rho A)) / l^2.
BETA1 = 1.8751040687
#: Default damping rate in units of w1 (2 w1 let loaded poses go NaN, 6 w1 was stable in every case tried).
DAMPING_W1 = 6.0
#: Time step as a fraction of dl sqrt(rho / E), the time a sound wave takes along one element.
STEP_FRACTION = 0.8
#: Longest time (s) the rod is given to settle under gravity before a run, and the node speed
#: (m/s) at which it counts as settled.
SETTLE, SETTLED_SPEED = 3.0, 1e-4
#: A node faster than this (m/s) means the rod has blown up: the body moves at cm/s.
BLOW_UP_SPEED = 50.0


@lru_cache(maxsize=16)
def _shape_function(layout: Layout, n: int) -> ca.Function:
    """q -> (nodes (3, M n + 1) m, directors (9, M n)): the PCC body of q at the rod's nodes
    (fractions k / n of every module) and the frames at its element midpoints (k + 1/2) / n,
    each column R flattened column-major, i.e. the rows d1, d2, d3 of Elastica's director."""
    q = ca.SX.sym("q", layout.n_dof)
    ends = pcc.module_ends(q, layout)
    nodes, frames = [], []
    for m in range(layout.n_modules):
        r0, p0 = ends[m]
        coords = layout.module_coordinates(q, m)
        for k in range(n):
            nodes.append(p0 if k == 0 else p0 + r0 @ pcc.module_transform(*coords, k / n)[1])
            frames.append(ca.vec(r0 @ pcc.module_transform(*coords, (k + 0.5) / n)[0]))
    nodes.append(ends[-1][1])
    return ca.Function("rod_shape", [q], [ca.densify(ca.horzcat(*nodes)), ca.densify(ca.horzcat(*frames))],
                       ["q"], ["nodes", "directors"])


def first_mode(robot: Robot, settings: PlantSettings) -> float:
    """w1 (rad/s): the first bending mode of the body as a straight cantilever of M modules at
    nominal length, solid section of radius r (I / A = r^2 / 4)."""
    length = robot.n_modules * robot.nominal_length
    return BETA1 ** 2 * math.sqrt(settings.youngs_modulus * robot.radius ** 2 / (4 * settings.density)) / length ** 2


class ElasticaPlant(Plant):
    """The Cosserat-rod plant; see the module docstring. ``sampler`` is the run's
    BackboneSampler (the rod's body is sampled at its body indices)."""

    def __init__(self, robot: Robot, settings: PlantSettings, dt: float, sampler: BackboneSampler,
                 q0: np.ndarray, forces0: np.ndarray | None = None):
        import elastica as ea  # numba compiles its kernels on first use (~40 s, then cached on disk)

        self.robot, self.settings, self.dt, self.sampler = robot, settings, dt, sampler
        layout = robot.layout
        # elements up to one body radius long at full length: the rod's cost grows as n^2 (n
        # elements, each step ~ dl), and the body between nodes is read along a cubic (body())
        self.n = n = settings.elements_per_module or math.ceil(robot.max_length / robot.radius - 1e-9)
        self.n_elements = n_el = robot.n_modules * n
        dl = robot.rest_length / n
        step = settings.time_step or STEP_FRACTION * dl * math.sqrt(settings.density / settings.youngs_modulus)
        self.substeps = max(1, math.ceil(dt / step - 1e-9))
        self.time_step = dt / self.substeps
        self.damping = first_mode(robot, settings) * DAMPING_W1 if settings.damping_rate is None else settings.damping_rate
        self._shape = Buffered(_shape_function(layout, n))
        self._max_bend = settings.actuator_bending_rate * dt
        # body index of every node, and of the base, middle and tip samples
        self._node_sigma = np.arange(n_el + 1) / n
        self._track_sigma = np.array([0.0, robot.n_modules / 2, float(robot.n_modules)])

        class Rod(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.Damping):
            pass

        self.system = Rod()
        self.rod = rod = ea.CosseratRod.straight_rod(
            n_el, np.zeros(3), np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]),
            robot.n_modules * robot.rest_length, robot.radius, settings.density,
            youngs_modulus=settings.youngs_modulus, shear_modulus=settings.youngs_modulus / 3)
        self.system.append(rod)
        nodes, directors = self._pcc_shape(q0)
        self.motion = BaseMotion(nodes[:, 0], directors[:, :, 0], 2 * self.substeps)
        self.system.constrain(rod).using(constraint_class(ea), motion=self.motion,
                                         constrained_position_idx=(0,), constrained_director_idx=(0,))
        if any(settings.gravity):
            self.system.add_forcing_to(rod).using(ea.GravityForces, acc_gravity=np.array(settings.gravity))
        node_mass = settings.density * math.pi * robot.radius ** 2 * dl
        ring_damping = 2 * math.sqrt(settings.trocar_stiffness * node_mass)  # critical for one node
        self.system.add_forcing_to(rod).using(ring_class(ea), stiffness=settings.trocar_stiffness,
                                              damping=ring_damping, reach=robot.radius)
        self.system.dampen(rod).using(ea.AnalyticalLinearDamper, uniform_damping_constant=self.damping,
                                      time_step=self.time_step)
        self.system.finalize()
        self._stepper = ea.PositionVerlet()
        self._inv_rotate = ea._rotations._inv_rotate
        # start at rest in the commanded shape (else the first periods are a violent transient);
        # after finalize() the rod's arrays are views into one block: write them in place
        rod.position_collection[:] = nodes
        rod.director_collection[:] = directors
        self.q_rest = q0.copy()
        self._rest = self._strains(*self._rest_shape(q0, forces0, nodes, directors))
        rod.rest_sigma[:], rod.rest_kappa[:] = self._rest
        self.time = self.start = 0.0
        # then let it sag to rest under gravity with the carrier still: the run starts from the
        # robot at rest, not from a body released as the surgeon begins (its tip drops 6-29 mm at 1e6 Pa)
        for _ in range(int(round(SETTLE / dt))):
            self.step(q0, forces0)
            if np.abs(rod.velocity_collection).max() < SETTLED_SPEED:
                break
        #: the rod's clock (s) when the run starts
        self.start = self.time

    def _pcc_shape(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        nodes, directors = self._shape(q)
        return (nodes.reshape(-1, 3).T.copy(),
                directors.reshape(self.n_elements, 3, 3).transpose(1, 2, 0).copy())

    def _strains(self, nodes: np.ndarray, directors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(sigma (3, N), kappa (3, N - 1)) of a rod shape, as Elastica computes them: sigma =
        Q (x_k+1 - x_k) / dl_rest - e3, kappa = log(Q_k+1 Q_k^T) / (rest Voronoi length)."""
        rod = self.rod
        chords = np.diff(nodes, axis=1) / rod.rest_lengths
        sigma = np.einsum("ijk,jk->ik", directors, chords)
        sigma[2] -= 1.0
        return sigma, self._inv_rotate(directors) / rod.rest_voronoi_lengths

    def reset(self, q: np.ndarray) -> BodySample:
        """The body at the start (the rod was built in q's shape and settled under gravity)."""
        return self.body(q)

    def follow(self, q: np.ndarray) -> np.ndarray:
        """The command q as the modules follow it this period: each module's bending vector
        moves toward q's by at most actuator_bending_rate dt rad (along the straight line, so it stays
        within the bending limit); the carrier and the lengths follow as commanded."""
        target = q.copy()
        bending = self.robot.layout.bending
        step = q[bending] - self.q_rest[bending]  # (M, 2)
        size = np.linalg.norm(step, axis=1)
        scale = np.minimum(1.0, self._max_bend / np.maximum(size, 1e-300))
        target[bending] = self.q_rest[bending] + scale[:, None] * step
        return target

    def _rest_shape(self, q: np.ndarray, forces: np.ndarray | None, nodes: np.ndarray,
                    directors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(nodes, directors) of the rest shape under command q (whose PCC shape is ``nodes``,
        ``directors``): that shape itself, or with ``forces`` (M, n) the shape they make of each
        module (module docstring)."""
        if forces is None or self.robot.actuation is None:
            return nodes, directors
        layout, rest = self.robot.layout, q.copy()
        rest[layout.bending], rest[layout.lengths] = rest_configuration(
            self.robot.actuation, forces, q[layout.lengths], self.robot.rest_length, self.robot.radius,
            self.settings.youngs_modulus)
        return self._pcc_shape(rest)

    def step(self, q: np.ndarray, forces: np.ndarray | None = None) -> BodySample:
        """One control period toward the command q (n_dof,; as :meth:`follow` returned it), on an
        actuated model with the actuators' ``forces`` (M, n) Pa or N; the rod's body at its end."""
        target = q.copy()
        nodes, directors = self._pcc_shape(target)
        start = self._rest
        end = self._strains(*self._rest_shape(target, forces, nodes, directors))
        self.motion.plan(self.time, self.dt, nodes[:, 0], directors[:, :, 0])
        rod, system, h = self.rod, self.system, self.time_step
        d_sigma, d_kappa = end[0] - start[0], end[1] - start[1]
        t = self.time
        for i in range(1, self.substeps + 1):
            # the rest shape moves with the command over the period, not in one jolt
            f = i / self.substeps
            np.add(start[0], f * d_sigma, out=rod.rest_sigma)
            np.add(start[1], f * d_kappa, out=rod.rest_kappa)
            t = self._stepper.step(system, t, h)
        self.time += self.dt
        self.q_rest, self._rest = target, end
        self._check()
        return self.body(q)

    def _check(self) -> None:
        rod = self.rod
        speed = np.abs(rod.velocity_collection).max()
        if not (np.isfinite(rod.position_collection).all() and speed < BLOW_UP_SPEED):
            what = "NaN" if not np.isfinite(speed) else f"a node at {speed:.3g} m/s"
            raise PlantError(f"elastica plant: the rod blew up ({what}) at t = {self.time - self.start:.3f} s; "
                             f"lower plant.actuator_bending_rate ({self.settings.actuator_bending_rate:g} rad/s) or "
                             f"plant.time_step, or raise plant.damping_rate ({self.damping:.3g} 1/s)")

    def body(self, q: np.ndarray) -> BodySample:
        """The rod's body behind the carrier of q, sampled as the simulator samples a PCC body:
        at its body indices, along the cubic through the nodes and their tangents (an element is
        up to a body radius long: a chord would cut a bent module's arc by up to 1.7 mm)."""
        rod, sampler = self.rod, self.sampler
        nodes = rod.position_collection.T
        tangents = _node_tangents(rod.director_collection[2].T, self.n)
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(nodes, axis=0), axis=1))])
        s_nodes = q[self.robot.layout.insertion] + arc
        soft = _hermite(sampler.sigma, self._node_sigma, nodes, tangents)
        s_soft = np.interp(sampler.sigma, self._node_sigma, s_nodes)
        crossing = s_nodes[0] < 0 < s_nodes[-1]
        port = _hermite(np.interp([0.0], s_nodes, self._node_sigma), self._node_sigma, nodes, tangents)[0] \
            if crossing else None
        track = _hermite(self._track_sigma, self._node_sigma, nodes, tangents)
        return sampler.assemble(q, soft, s_soft, port, track,
                                np.interp(self._track_sigma, self._node_sigma, s_nodes) >= 0)


def _node_tangents(d3: np.ndarray, n: int) -> np.ndarray:
    """Unit tangents (N + 1, 3) at the nodes from the elements' d3 (N, 3), n elements a module:
    inside a module, the mean of the two elements' (the arc's tangent at the node between two
    equal chords); at the ends and between modules (two arcs meet), an element's mirrored about
    the tangent at its other node, as on its arc (the mean of both sides' between modules)."""
    mean = d3[:-1] + d3[1:]
    tangents = np.concatenate([d3[:1], mean / np.linalg.norm(mean, axis=1)[:, None], d3[-1:]])
    joints = n * np.arange(1, len(d3) // n)
    # on an arc an element's d3 bisects its two nodes' tangents: each is the other mirrored about it
    after = _mirror(tangents[:-1], d3)  # at node k + 1, from element k and node k
    before = _mirror(tangents[1:], d3)  # at node k, from element k and node k + 1
    tangents[0], tangents[-1] = before[0], after[-1]
    tangents[joints] = after[joints - 1] + before[joints]
    return tangents / np.linalg.norm(tangents, axis=1)[:, None]


def _mirror(v: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Rows of v reflected about the unit rows of axis: 2 (a . v) a - v."""
    return 2 * np.sum(axis * v, axis=1)[:, None] * axis - v


def _hermite(x: np.ndarray, xp: np.ndarray, points: np.ndarray, tangents: np.ndarray) -> np.ndarray:
    """The curve through ``points`` (n, 3) at the increasing parameters xp, with unit
    ``tangents`` there, at parameters x (m,): on each segment the cubic Hermite whose end
    derivatives are the tangents times the chord (m, 3)."""
    j = np.clip(np.searchsorted(xp, x, side="right") - 1, 0, len(xp) - 2)
    u = ((x - xp[j]) / (xp[j + 1] - xp[j]))[:, None]
    p0, p1 = points[j], points[j + 1]
    chord = np.linalg.norm(p1 - p0, axis=1)[:, None]
    u2, u3 = u * u, u * u * u
    return ((2 * u3 - 3 * u2 + 1) * p0 + (u3 - 2 * u2 + u) * chord * tangents[j]
            + (3 * u2 - 2 * u3) * p1 + (u3 - u2) * chord * tangents[j + 1])
