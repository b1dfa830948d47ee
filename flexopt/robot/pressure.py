"""What the actuators must do to hold a configuration: chamber pressures (tendon tensions), with
the feedforward that holds each module's shape against the weight of the body beyond it.

**The rest shape.** A soft module loaded by the weight of everything beyond it bends by that
load: by Euler-Bernoulli its curvature is its rest curvature plus M(s) / (E I) (reference notes
§15), M(s) the moment about the section at s of the weight distal to it, I = pi r^4 / (4 e^2) of
a solid section of the body's radius r stretched by e = L / L0 (an incompressible body: the
section's area is A0 / e, so I = I0 / e^2; the Cosserat rod bends so, reference notes §10). For the module to take the commanded shape (bending vector b,
length L), its rest shape (the shape it would take unloaded) must be

    b_rest = b - db,   db = (e^2 / (E I0)) integral over the module of (M_y(s), -M_x(s)) ds,

M(s) = sum_j (x_j - x(s)) x m_j g in the frame of the section (M_x, M_y its bending components;
the bending vector (theta_x, theta_y) and the curvature vector (-theta_y, theta_x) / L, as in
:mod:`flexopt.robot.pcc`). The weight is lumped at :data:`SECTIONS` points per module (mass rho
pi r^2 L0 each module: the rod's mass does not change when it stretches) and the integral is the
trapezoid rule over the sections between them. E and rho are the actuation block's
(``youngs_modulus``, ``density``); the gravity vector g (m/s^2, trocar frame) is what the
controller is told (None: no feedforward, b_rest = b).

**Pressures.** A chamber's gauge pressure is linear in its rest strain: the pressure at which
an unloaded module's chamber takes the length l_i of the rest shape (the actuation map of
:mod:`flexopt.robot.actuation`, applied to (b_rest, L)),

    p_i = p_max (eps_i - lo) / (hi - lo),   eps_i = l_i / L0 - 1,

so that [0, p_max] is the chamber's strain range [lo, hi] exactly when nothing loads the module,
and a chamber only inflates (p >= 0). **Tensions.** A tendon at the offset d and the angle phi_i
pulls the module toward itself: n tendons of tensions T_i make the bending moment d sum_i T_i
u_i (u_i = (cos phi_i, sin phi_i)), which must be E I b_rest / L. The least tensions that make it
with every T_i >= 0 (tendons only pull) are

    T_i = k (b_rest . u_i - min_j b_rest . u_j),   k = 2 E I / (n d L),

the slackest tendon at 0. Units: m, rad, Pa, N, kg/m^3, m/s^2.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, Sequence

import casadi as ca
import numpy as np

from ..errors import ConfigError
from .actuation import ActuationSpec, actuator_lengths, configuration_of
from .pcc import module_ends, module_transform

if TYPE_CHECKING:
    from .robot import Robot

#: Points per module at which the weight is lumped (at fractions (j + 1/2) / SECTIONS).
SECTIONS = 4
#: How far past its range (a fraction of the maximum) a command's force may be and count as in
#: it (the QP holds the range to first order), and the bisections of ActuatorModel.hold.
HOLD_TOLERANCE, HOLD_BISECTIONS = 1e-6, 30


def second_moment(radius: float) -> float:
    """I = pi r^4 / 4 (m^4) of a solid circular section of radius r (m)."""
    return math.pi * radius ** 4 / 4


def gravity_bending(robot: "Robot", q: ca.SX, gravity: Sequence[float], youngs_modulus: float,
                    density: float) -> list[ca.SX]:
    """db (2,) rad of every module: how much the weight of the body beyond each section bends
    it (module docstring), symbolic in q, for gravity g (3,) m/s^2 in the trocar frame."""
    layout = robot.layout
    if layout.arm is not None:
        raise ConfigError(f"robot {robot.name}: the gravity feedforward needs the ideal carrier (an arm's "
                          f"frames are numbers of its joints, not CasADi expressions)")
    g = ca.DM(list(gravity))
    ends = module_ends(q, layout)
    weight = density * math.pi * robot.radius ** 2 * robot.rest_length / SECTIONS * g  # (3,) N per point
    sections, masses = [], []  # per module: [(R, p) at fractions k / SECTIONS], [p at (j + 1/2) / SECTIONS]
    for m in range(layout.n_modules):
        r0, p0 = ends[m]
        coords = layout.module_coordinates(q, m)
        frames = [module_transform(*coords, k / SECTIONS) for k in range(SECTIONS + 1)]
        sections.append([(r0 @ r, p0 + r0 @ p) for r, p in frames])
        masses.append([p0 + r0 @ module_transform(*coords, (j + 0.5) / SECTIONS)[1] for j in range(SECTIONS)])
    stiffness = youngs_modulus * second_moment(robot.radius)
    out = []
    for m in range(layout.n_modules):
        length = layout.module_coordinates(q, m)[2]
        distal_points = [p for later in masses[m + 1:] for p in later]
        moments = []
        for k, (rot, pos) in enumerate(sections[m]):
            beyond = [p for j, p in enumerate(masses[m]) if (j + 0.5) / SECTIONS > k / SECTIONS] + distal_points
            moment = ca.SX.zeros(3)
            for p in beyond:
                moment += ca.cross(p - pos, weight)
            moments.append(rot.T @ moment)  # in the section's frame
        trapezoid = (sum(moments[1:-1], ca.SX.zeros(3)) + (moments[0] + moments[-1]) / 2) / SECTIONS
        stretch = length / robot.rest_length
        integral = trapezoid * length * stretch ** 2 / stiffness  # integral of M / (E I) ds, rad
        out.append(ca.vertcat(integral[1], -integral[0]))
    return out


def actuator_forces(spec: ActuationSpec, rest_bending: ca.SX, lengths: ca.SX, rest_length: float,
                    radius: float) -> ca.SX:
    """(M, n) pressures (Pa) or tensions (N) that hold the rest shapes (``rest_bending`` (M, 2)
    rad, ``lengths`` (M,) m; module docstring), CasADi."""
    if spec.type == "pneumatic":
        lo, hi = spec.strain
        strain = actuator_lengths(spec, rest_bending, lengths) / rest_length - 1
        return spec.max_force * (strain - lo) / (hi - lo)
    u = ca.DM(np.column_stack([np.cos(spec.angles), np.sin(spec.angles)]).T)  # (2, n)
    along = ca.mtimes(rest_bending, u)  # (M, n): b_rest . u_i
    gain = 2 * spec.youngs_modulus * second_moment(radius) / (spec.chambers * spec.offset) / lengths  # (M,)
    least = ca.vertcat(*[ca.mmin(along[m, :]) for m in range(along.shape[0])])
    return ca.repmat(gain, 1, spec.chambers) * (along - ca.repmat(least, 1, spec.chambers))


def forces_expr(robot: "Robot", q: ca.SX, gravity: Sequence[float] | None) -> ca.SX:
    """(M, n) pressures or tensions of the command q (symbolic), with the feedforward of
    ``gravity`` (m/s^2; None or zero: none)."""
    spec = robot.actuation
    layout = robot.layout
    bending = ca.horzcat(ca.vertcat(*[q[int(i)] for i in layout.bending[:, 0]]),
                         ca.vertcat(*[q[int(i)] for i in layout.bending[:, 1]]))
    lengths = ca.vertcat(*[q[int(i)] for i in layout.lengths])
    if gravity is not None and any(gravity):
        sag = gravity_bending(robot, q, gravity, spec.youngs_modulus, spec.density)
        bending = bending - ca.horzcat(*sag).T
    return actuator_forces(spec, bending, lengths, robot.rest_length, robot.radius)


class ActuatorModel:
    """The actuators of ``robot`` (one with an ``actuation`` block) as a function of the command
    q, with the gravity ``gravity`` (m/s^2, trocar frame; None: not known, no feedforward):
    ``model(q)`` gives (chamber lengths (M, n) m, pressures (M, n) Pa or tensions N)."""

    def __init__(self, robot: "Robot", gravity: Sequence[float] | None = None):
        if robot.actuation is None:
            raise ConfigError(f"robot {robot.name}: has no actuation block: add one to the model file")
        self.robot, self.spec = robot, robot.actuation
        self.gravity = None if gravity is None else tuple(float(x) for x in gravity)
        q = ca.SX.sym("q", robot.n_dof)
        self._function = ca.Function("flexopt_forces", [q], [ca.densify(forces_expr(robot, q, self.gravity))])

    def __call__(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(chamber lengths (M, n) m, forces (M, n) Pa or N) of the command q (n_dof,)."""
        return self.robot.actuator_lengths(q), np.asarray(self._function(q)).reshape(self.robot.n_modules, -1)

    def within(self, q: np.ndarray, tolerance: float = HOLD_TOLERANCE) -> bool:
        """Whether every force of the command q is in [0, max] (within ``tolerance`` of max)."""
        forces = np.asarray(self._function(q))
        slack = tolerance * self.spec.max_force
        return bool(forces.min() >= -slack and forces.max() <= self.spec.max_force + slack)

    def hold(self, start: np.ndarray, end: np.ndarray) -> tuple[np.ndarray, bool]:
        """(the command, whether ``end`` was kept): ``end`` when its forces are in range, else
        the farthest command toward it from ``start`` whose are (bisection along the step, to
        2^-HOLD_BISECTIONS of it); ``end`` when ``start``'s are not (the pose cannot be held:
        the actuators deliver their range's end, :meth:`clipped`)."""
        kept = self.within(end)
        if kept or not self.within(start):
            return end, kept
        low, high = 0.0, 1.0
        for _ in range(HOLD_BISECTIONS):
            mid = (low + high) / 2
            if self.within(start + mid * (end - start)):
                low = mid
            else:
                high = mid
        return start + low * (end - start), False

    def clipped(self, forces: np.ndarray) -> np.ndarray:
        """``forces`` within [0, max]: what the actuators' regulators deliver."""
        return np.clip(forces, 0.0, self.spec.max_force)


def rest_configuration(spec: ActuationSpec, forces: np.ndarray, lengths: np.ndarray, rest_length: float,
                       radius: float, youngs_modulus: float) -> tuple[np.ndarray, np.ndarray]:
    """The rest shape (bending (M, 2) rad, lengths (M,) m) that ``forces`` (M, n) make of modules
    of backbone lengths ``lengths`` (M,) m: the pressure model inverted (chambers of the rest
    strains of the pressures, then :func:`configuration_of`), or the tendons' moment over the
    body's E I (``youngs_modulus`` Pa: the plant's own), b_rest = d L sum_i T_i u_i / (E I)."""
    if spec.type == "pneumatic":
        lo, hi = spec.strain
        chambers = (1 + lo + (hi - lo) * forces / spec.max_force) * rest_length
        return configuration_of(spec, chambers)
    u = np.column_stack([np.cos(spec.angles), np.sin(spec.angles)])  # (n, 2)
    moment = spec.offset * forces @ u  # (M, 2) N m along the bend
    return moment * lengths[:, None] / (youngs_modulus * second_moment(radius)), lengths.copy()
