"""Each chamber (or tendon) of an actuated module within its strain range: exact rows of the
configuration-to-actuator map (m).

The map l_mi = L_m - d (theta_xm cos phi_i + theta_ym sin phi_i) (:mod:`flexopt.robot.actuation`,
Webster & Jones 2010) is linear in q, so its rows are exact, not a first-order approximation:

    (1 + lo) L0 <= l_mi(q) + a_i . dq_m <= (1 + hi) L0,   a_i = (-d cos phi_i, -d sin phi_i, 1),

on module m's (theta_x, theta_y, L): n rows per side per module. On an actuated model they
replace the bending polygon (:mod:`.polygon`): a module at rest or full length cannot bend, and
the bend it reaches in every direction, min(L - (1 + lo) L0, (1 + hi) L0 - L) / d, is largest at
mid range. The right-hand sides are clipped at 0, as the polygon's: a q measured past a range
may not go further, and the projection onto the limits (``project_to_limits``) brings it back.
The map's numbers are inputs (``chamber_dirs``, ``chamber_low``, ``chamber_high``), so one
compiled function serves every actuated robot of a size. A controller that holds the body against
a known gravity opens the range (:func:`held_range`): the pressure limit (limits.pressure) bounds
the actuators then.
"""
from __future__ import annotations

import casadi as ca

from ..protocol import Limit

#: How far (m) beyond an actuator's range the chamber rows are set when they give way to the
#: pressure limit: far past any length a module reaches, so the rows never bind.
OPEN = 1.0


def held_range(robot, gravity) -> tuple[float, float]:
    """The range (m) the chamber rows hold each actuator of ``robot`` in: its strain range when the
    controller knows no gravity; open (OPEN beyond it) when it holds the body against ``gravity``
    (m/s^2). The actuators' limit is on the pressures, which bound the chambers of the *rest* shape
    (flexopt.robot.pressure): with no load the rest shape is the command, and both limits are
    one; under a known load the commanded, loaded chambers are not what the range bounds, and
    holding them in it too cuts the body's reach where it must lean on its weight."""
    low, high = robot.actuation.length_range(robot.rest_length)
    return (low, high) if gravity is None else (low - OPEN, high + OPEN)


class ChamberLimit(Limit):
    """Every actuator of every module within [(1 + lo) L0, (1 + hi) L0] (m), its ``qp_rows``
    the exact rows G dq <= h, n per side per module."""

    name = "chambers"
    compiled = True

    def __init__(self, chambers: int):
        self.chambers = chambers

    def qp_rows(self, ctx):
        n, n_dof = self.chambers, ctx.n_dof
        # (n, 2): -d (cos phi_i, sin phi_i), m/rad, given row-major
        dirs = ca.reshape(ctx.input("chamber_dirs", 2 * n), 2, n).T
        low, high = ctx.param("chamber_low"), ctx.param("chamber_high")
        rows, rhs = [], []
        for m in range(ctx.layout.n_modules):
            tx, ty, length = range(ctx.layout.module(m).start, ctx.layout.module(m).stop)
            a = ca.SX.zeros(n, n_dof)
            a[:, tx], a[:, ty], a[:, length] = dirs[:, 0], dirs[:, 1], 1
            actuators = dirs @ ca.vertcat(ctx.q[tx], ctx.q[ty]) + ctx.q[length]  # l_mi at q, m
            rows += [a, -a]
            rhs += [ca.fmax(high - actuators, 0), ca.fmax(actuators - low, 0)]
        return ca.vertcat(*rows), ca.vertcat(*rhs)

    def labels(self, layout, n_rows):
        return [f"chambers{m + 1}" for m in range(layout.n_modules) for _ in range(2 * self.chambers)]
