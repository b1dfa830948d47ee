"""The benchmark's step loop: a robot inside the patient following a smooth tip command.

Sizes are swept (modules M, mixture components K); everything is seeded, so two runs replay the
same configurations. Units: m, rad, s.
"""
from __future__ import annotations

import numpy as np

import flexopt
from flexopt.control.limits import project_to_limits
from flexopt.robot import RobotSpec

#: Control period, s (the loop is timed as fast as it runs; dt only scales the commands).
DT = 0.01
#: Fraction of the body inside the patient at the start: the trocar constraint is active.
INSERTED = 0.6


def make_robot(modules: int, chambers: bool = False) -> flexopt.Robot:
    """The STIFF-FLOP module (L0 = 50 mm, r = 20 mm, +80 %) chained M times, within the box of
    its arc parameters (the bending polygons); ``chambers``: with the three chambers a module of
    models/stiff-flop-3.yaml, whose strain ranges bound its bend in place of the polygons. The
    insertion range lets the whole body sit outside the patient."""
    data = flexopt.load_robot("stiff-flop-3").spec.to_dict()
    low = -modules * data["rest_length"] * (1 + data["max_elongation"]) - 0.01
    data.update(name=f"bench-{modules}", modules=modules, insertion=[low, 0.3])
    if not chambers:
        del data["actuation"]
    return flexopt.load_robot(RobotSpec.from_dict(data, f"bench-{modules}"))


def make_chambers_robot(modules: int) -> flexopt.Robot:
    """make_robot's chain with its three chambers a module."""
    return make_robot(modules, chambers=True)


def make_arm_robot(modules: int) -> flexopt.Robot:
    """The same chain of modules on the 7-joint Franka Panda of models/stiff-flop-2-panda.yaml."""
    body = make_robot(modules).spec.to_dict()
    del body["insertion"], body["pivot"]
    carrier = flexopt.load_robot("stiff-flop-2-panda").spec.carrier
    return flexopt.load_robot(RobotSpec.from_dict({**body, "name": f"bench-{modules}-panda",
                                                   "carrier": carrier.to_dict()}))


def start_configuration(robot: flexopt.Robot) -> np.ndarray:
    """Straight, nominal lengths, INSERTED of the body inside (base outside: trocar active); on
    an arm, the joints that put the base there with the shaft on the trocar axis."""
    q = robot.initial_configuration()
    if "insertion" in robot.layout.carrier:  # the ideal carrier
        q[robot.layout.insertion] *= 1.0 - INSERTED
    else:
        base = (1.0 - INSERTED) * robot.n_modules * robot.nominal_length
        q[robot.layout.arm_joints] = robot.arm.initial_joints(base)
    return q


def body_mixture(robot: flexopt.Robot, q: np.ndarray, k: int, seed: int = 0) -> flexopt.OnlineGMM:
    """K components spread along the body at q in the [L, P] space (m, m^2), as if the tip had
    explored the body's path: means on the backbone jittered by a tenth of a radius, covariances
    of one radius."""
    rng = np.random.default_rng(seed)
    sigma = np.linspace(0.0, robot.n_modules, k)
    r = robot.radius
    means = np.column_stack([robot.distance_from_trocar(q, sigma), robot.point(q, sigma)])
    means += rng.normal(0.0, 0.1 * r, means.shape)
    covariances = np.repeat((r ** 2 * np.eye(4))[None], k, axis=0)
    return flexopt.OnlineGMM.from_mixture(np.full(k, 1.0 / k), means, covariances, 10 * k,
                                          robot.rest_length, r ** 2 * np.eye(4))


def explored_path(robot: flexopt.Robot, q: np.ndarray, n: int, spacing: float, seed: int = 0):
    """An explored path of ``n`` vertices around the body at q, as a long exploration leaves it:
    a walk back and forth along the backbone from the port to the tip and beyond, jittered by a
    third of a radius (m)."""
    from flexopt.learning.explored import ExploredPath

    rng = np.random.default_rng(seed)
    sigma = robot.n_modules * (0.5 - 0.5 * np.cos(np.linspace(0.0, 40 * np.pi, n)))
    points = robot.point(q, sigma) + rng.normal(0.0, robot.radius / 3, (n, 3))
    return ExploredPath(spacing, points)


def tip_command(step: int) -> np.ndarray:
    """A smooth tip velocity (m/s): a slow circle across the port axis with a small in-out wave."""
    t = step * DT
    return 0.02 * np.array([np.cos(1.3 * t), np.sin(1.3 * t), 0.3 * np.sin(0.7 * t)])


class Loop:
    """One controller driving one simulated robot: q integrated with the returned dq (clamped to
    the hard limits as the hardware would; a no-op for ``qp``, which keeps them itself)."""

    def __init__(self, name: str, robot: flexopt.Robot, k: int, seed: int = 0, explored: int = 0, **settings):
        self.robot = robot
        self.ctrl = flexopt.make_controller(name, robot, **settings)
        self.q = start_configuration(robot)
        self.ctrl.reset(self.q)
        self.ctrl.model = body_mixture(robot, self.q, k, seed)
        if explored:
            self.ctrl.explored = explored_path(robot, self.q, explored, self.ctrl.explored.spacing, seed)
        self.ctrl.prepare(max_components=2 * k)  # no compilation inside the timed loop
        self.n = 0

    def step(self):
        """One control step; returns its StepResult."""
        result = self.ctrl.step(self.q, tip_command(self.n), DT)
        self.q = project_to_limits(self.robot, self.q + result.dq)
        self.n += 1
        return result
