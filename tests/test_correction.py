"""Curved hard limits held after the step (flexopt.control.correction): a ball a body point keeps
out of, pushed toward for hundreds of steps, is kept to 1e-9 m at q + dq on every optimal step,
whether the limit is written in CasADi, in numpy without a Jacobian or with one; a limit touched
at round-off is not reported relaxed; a limit that cannot be held says so in the status and the
command stays finite and within its bounds; a forbidden zone is held the same way."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import flexopt
from flexopt.control.limits.points import ForbiddenLimit

from test_controllers import DT, make_robot

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from curved import Ball  # noqa: E402

#: How far past a hard limit a configuration after an optimal step may be, m.
HELD = 1e-9


#: The ball of benchmarks/curved.py (g = radius - |P(q) - center|, in CasADi: AD Jacobian), the
#: limit the benchmark times, so that the test holds what the benchmark measures.
CasadiBall = Ball


class NumpyBall(CasadiBall):
    """The same ball in numpy, without a Jacobian: central finite differences."""

    def constraint(self, robot, q):
        return np.array([self.radius - np.linalg.norm(robot.point(q, self.sigma) - self.center)])


class NumpyBallWithJacobian(NumpyBall):
    """The same ball in numpy, with its Jacobian: -n' J_P, n the unit vector from the centre."""

    def jacobian(self, robot, q):
        d = robot.point(q, self.sigma) - self.center
        return -(d / np.linalg.norm(d)) @ robot.point_jacobian(q, self.sigma)


def start(robot) -> np.ndarray:
    """A bent body through the port."""
    q = robot.initial_configuration()
    q[robot.layout.insertion] = 0.05
    q[robot.layout.bending[:, 0]] = [0.113, 0.417, -0.46]
    q[robot.layout.bending[:, 1]] = [0.029, -0.041, -0.438]
    return q


def command(k: int) -> np.ndarray:
    """The tip's velocity at step k, m/s: 0.13 m/s on a slow sideways swing."""
    return np.array([-0.1309, -0.0729, -0.0077]) + np.array([-0.0472, -0.0049, 0.0048]) * np.sin(k / 15)


def ball_in_the_way(robot, q0, kind, sigma: float = 1.5, radius: float = 0.05, offset=(0.0, 0.0, 0.0)):
    """A ball that the body point at ``sigma`` would enter 1 mm deep after 40 free steps of
    :func:`command` from ``q0`` (its centre moved by ``offset``, m)."""
    free = flexopt.make_controller("qp", robot)
    free.reset(q0)
    q = q0.copy()
    for k in range(40):
        q = q + free.step(q, command(k), DT).dq
    p0, p = robot.point(q0, sigma), robot.point(q, sigma)
    u = (p - p0) / np.linalg.norm(p - p0)
    return kind(p + (radius - 0.001) * u + np.asarray(offset), radius, sigma)


def pushed(robot, q, ctrl, steps: int, g) -> tuple[float, dict, list]:
    """(worst g(q + dq) over the optimal steps, m; steps per status; the steps' results) of
    ``steps`` steps of :func:`command`."""
    worst, statuses, results = -np.inf, {}, []
    for k in range(steps):
        result = ctrl.step(q, command(k), DT)
        q = q + result.dq
        statuses[result.status] = statuses.get(result.status, 0) + 1
        if result.status == "optimal":
            worst = max(worst, g(q))
        results.append(result)
    return worst, statuses, results


@pytest.mark.parametrize("kind", [CasadiBall, NumpyBall, NumpyBallWithJacobian])
def test_a_ball_pushed_toward_for_hundreds_of_steps_is_held_to_1e_9_after_every_optimal_step(kind):
    robot = make_robot(3)
    q0 = start(robot)
    ball = ball_in_the_way(robot, q0, kind)
    ctrl = flexopt.make_controller("qp", robot, limits=[ball])
    ctrl.reset(q0)
    touching = []
    worst, statuses, results = pushed(robot, q0, ctrl, 300,
                                      lambda q: touching.append(ball.outside(robot, q)) or touching[-1])
    assert worst <= HELD  # first order alone: 1e-5 m past the ball
    assert statuses.get("optimal", 0) >= 0.9 * 300, statuses
    assert sum(g > -1e-6 for g in touching) >= 10  # the ball was pushed against, not missed
    assert all(np.isfinite(r.dq).all() for r in results)


@pytest.mark.parametrize("above", [4e-14, 4e-12, 4e-10])
@pytest.mark.parametrize("up", [0.0, 0.05])
def test_a_limit_touched_at_round_off_is_on_its_boundary_not_relaxed(above, up):
    robot = make_robot(3)
    q = start(robot)
    height = robot.point(q, 3.0)[2] - above  # the tip ``above`` m above its ceiling

    class Ceiling(flexopt.Limit):
        name = "ceiling"

        def constraint(self, robot, q):
            return np.array([robot.point(q, 3.0)[2] - height])

    ctrl = flexopt.make_controller("qp", robot, limits=[Ceiling()])
    ctrl.reset(q)
    result = ctrl.step(q, np.array([0.0, 0.0, up]), DT)  # held where it is, or pushed up into it
    assert result.status in ("optimal", "tip_scaled") and result.relaxed == []
    assert robot.point(q + result.dq, 3.0)[2] - height <= HELD


def within_bounds(ctrl, q, v, dq) -> bool:
    problem = ctrl.build(q, v, DT)
    n = problem.n_dq
    return bool(np.isfinite(dq).all() and (dq >= problem.lb[:n] - 1e-12).all() and (dq <= problem.ub[:n] + 1e-12).all())


def test_a_limit_that_cannot_be_kept_is_relaxed_and_the_command_stays_within_bounds():
    robot = make_robot(3)
    q = start(robot)

    class Broken(flexopt.Limit):
        name = "broken"

        def constraint(self, robot, q):
            return np.array([1e-3 + 0.0 * q[0]])  # broken by 1 mm wherever the robot goes

    ctrl = flexopt.make_controller("qp", robot, limits=[Broken()])
    ctrl.reset(q)
    v = command(0)
    result = ctrl.step(q, v, DT)
    assert result.status != "optimal" and "broken" in result.relaxed
    assert within_bounds(ctrl, q, v, result.dq)


def test_a_limit_that_the_correction_cannot_hold_says_limit_unheld_and_keeps_the_step():
    robot = make_robot(3)
    q = start(robot)
    v = command(0)
    free = flexopt.make_controller("qp", robot)
    free.reset(q)
    p0, p1 = robot.point(q, 1.5), robot.point(q + free.step(q, v, DT).dq, 1.5)
    u = (p1 - p0) / np.linalg.norm(p1 - p0)
    depth = (p0 + p1) @ u / 2  # half way along the middle's free step

    class Cliff(flexopt.Limit):
        """Broken by 1 mm once the body's middle passes ``depth`` along u, with no slope to
        step back along (a step function: its finite differences are 0 away from the edge)."""

        name = "cliff"

        def constraint(self, robot, q):
            ahead = robot.point(q, 1.5) @ u > depth
            return np.array([1e-3 if ahead else -1e-3])

    ctrl = flexopt.make_controller("qp", robot, limits=[Cliff()])
    ctrl.reset(q)
    result = ctrl.step(q, v, DT)
    assert result.status == "limit_unheld"
    assert within_bounds(ctrl, q, v, result.dq)


def test_a_forbidden_zone_is_held_to_1e_9_after_every_step_without_slack():
    robot = make_robot(3)
    q0 = start(robot)
    ball = ball_in_the_way(robot, q0, CasadiBall, radius=0.03)
    ctrl = flexopt.make_controller("qp", robot)
    # the zone grown by the body radius is the ball: the backbone keeps out of it
    ctrl.forbid({"type": "sphere", "center": ball.center.tolist(), "radius": ball.radius - robot.radius})
    ctrl.reset(q0)
    zone = ForbiddenLimit(ctrl.zones, ctrl.settings.safety_points)
    q, worst, optimal, deepest = q0.copy(), -np.inf, 0, -np.inf
    for k in range(150):
        result = ctrl.step(q, command(k), DT)
        q = q + result.dq
        entry = zone.qp_rows(ctrl.step_state(q)).measure  # the deepest entry into the grown zone, m
        deepest = max(deepest, entry)
        if result.status == "optimal" and result.forbidden_slack == 0.0:
            optimal += 1
            worst = max(worst, entry)
    assert worst <= HELD and optimal >= 100 and deepest > -1e-6


@settings(max_examples=8, deadline=None)
@given(st.floats(-0.02, 0.02), st.floats(-0.02, 0.02), st.floats(0.02, 0.08), st.sampled_from([1.5, 2.0, 2.5]))
def test_any_ball_in_the_way_is_held_after_every_optimal_step(dx, dy, radius, sigma):
    robot = make_robot(3)
    q0 = start(robot)
    ball = ball_in_the_way(robot, q0, CasadiBall, sigma, radius, (dx, dy, 0.0))
    ctrl = flexopt.make_controller("qp", robot, limits=[ball])
    ctrl.reset(q0)
    worst, _, results = pushed(robot, q0, ctrl, 150, lambda q: ball.outside(robot, q))
    assert worst <= HELD
    assert all(np.isfinite(r.dq).all() for r in results)
