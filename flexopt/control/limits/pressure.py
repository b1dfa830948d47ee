"""The actuators' force range, hard: every chamber pressure in [0, p_max] (every tendon tension in
[0, T_max], its lower end held by the tension model itself) at the command, with the gravity
feedforward of :mod:`flexopt.robot.pressure`.

g = L0 [MARGIN - f / f_max, f / f_max - 1 + MARGIN] <= 0 for the forces f (M n,) of q: rows in m
(the force's fraction of its range times L0, as the other limits' rows are lengths), one pair per
chamber. The rows keep :data:`MARGIN` of the range inside its ends: the forces are curved in q
(the feedforward's moments), so a step along an end overshoots it by its second-order term,
and the simulator holds the command within the range itself (it cuts a step back to where its
forces are in range): at the very end, every step along it would be cut to nothing.
The pressures are a CasADi function of q, so the QP's rows G dq <= -g(q) are the first-order rows
of the protocol (:mod:`flexopt.control.protocol`), with G = dg/dq by automatic differentiation,
taken at the command the actuators hold (``command``, when told: the step's dq is added to it)
rather than at the measured q.
Without gravity (or told none) a pneumatic module's pressures are its chambers' strains scaled:
the range is then the strain range exactly. Dimensionless forces times L0: m.
"""
from __future__ import annotations

from typing import Sequence

import casadi as ca
import numpy as np

from ...robot.pressure import forces_expr
from ..linearise import linearised
from ..protocol import Limit


#: The fraction of the force range the rows keep inside each of its ends (a tangent step's
#: overshoot of an end is of second order: far below it at a step's bending of 0.02 rad).
MARGIN = 1e-3


class PressureLimit(Limit):
    """0 <= f_i(q) <= f_max for every actuator of an actuated robot; ``gravity`` (m/s^2, the
    trocar frame) the feedforward's, None when the controller knows none."""

    name = "pressure"

    def __init__(self, gravity: Sequence[float] | None = None):
        self.gravity = None if gravity is None else tuple(float(x) for x in gravity)
        #: the command the actuators hold now (n_dof,), whose forces the step's dq changes; None:
        #: the step's q (the same on a plant that takes the commanded shape; on a rod the
        #: measured q is not the command, and the forces are the command's)
        self.command: np.ndarray | None = None

    def qp_rows(self, step):
        """(G, h) = (dg/dq, max(-g, 0)) at the command (or the step's q): first order in dq. A
        force already within MARGIN of an end (a module at rest length: its chambers at strain 0)
        may stay there but not go further (h = 0), so the current state stays admissible and the
        hard level feasible."""
        q = step.q if self.command is None else self.command
        g, jac = linearised(self, "constraint", step.robot)(step.robot, q)
        return jac, np.maximum(-g, 0.0)

    def constraint(self, robot, q):
        """L0 [MARGIN - f / f_max, f / f_max - 1 + MARGIN] (m) of the forces f of q (CasADi; none
        without actuation). A tendon model's rows are the upper ones alone: its tensions are the
        least that make the moment (:func:`flexopt.robot.pressure.actuator_forces`), the slackest
        tendon at 0, so T >= 0 holds at every q by construction, and a row on it would be the
        linearisation of that minimum where it switches: at a straight module, whose tendons are
        all at 0, such rows let it bend toward a 60-degree cone of directions only."""
        if robot.actuation is None:
            return ca.SX.zeros(0)
        fraction = ca.vec(forces_expr(robot, q, self.gravity).T) / robot.actuation.max_force
        upper = fraction - 1 + MARGIN
        if robot.actuation.type == "tendon":
            return robot.rest_length * upper
        return robot.rest_length * ca.vertcat(MARGIN - fraction, upper)

    def __repr__(self) -> str:
        return f"PressureLimit(gravity={self.gravity})"
