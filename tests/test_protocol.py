"""The one protocol of tasks and limits: a limit written in CasADi and the same limit in numpy
(with and without its Jacobian) give the same rows and are held the same way; a CasADi task; the
older forms; an object of neither form refused in one line."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import flexopt
from flexopt.control.step_state import StepState
from flexopt.robot import pcc

from test_controllers import DT, make_robot


def tip_height(robot, q):
    """The tip's z (m) at q, in CasADi for a symbolic q, else the robot's numbers."""
    if isinstance(q, ca.SX):
        return pcc.build_points_function(robot.layout, (float(robot.n_modules),))(q)[2]
    return robot.point(q, float(robot.n_modules))[2]


class Reach(flexopt.Limit):
    """The tip's distance along the manipulator at most ``cap`` (m): g = L_tip(q) - cap, linear."""

    name = "reach"

    def __init__(self, cap: float):
        self.cap = cap

    def constraint(self, robot, q):
        lay = robot.layout
        total = q[lay.insertion]
        for j in lay.lengths:
            total = total + q[int(j)]
        return [total - self.cap]


class CasadiDepth(flexopt.Limit):
    """The tip no deeper than ``depth`` (m), in CasADi: g = z_tip(q) - depth."""

    name = "depth"

    def __init__(self, depth: float):
        self.depth = depth

    def constraint(self, robot, q):
        return pcc.build_points_function(robot.layout, (float(robot.n_modules),))(q)[2] - self.depth


class NumpyDepth(CasadiDepth):
    """The same limit in numpy: differentiated by finite differences."""

    def constraint(self, robot, q):
        return np.array([robot.point(q, float(robot.n_modules))[2] - self.depth])


class NumpyDepthWithJacobian(NumpyDepth):
    """The same limit in numpy, with its Jacobian."""

    def jacobian(self, robot, q):
        return robot.point_jacobian(q, float(robot.n_modules))[2:3]


def inserted(robot):
    q = robot.initial_configuration()
    q[robot.layout.insertion] = 0.02
    q[robot.layout.bending[0, 0]] = 0.3
    return q


def test_a_casadi_limit_and_its_numpy_twins_give_the_same_rows():
    robot = make_robot(3)
    q = inserted(robot)
    state = StepState(robot, q, DT)
    reference = None
    for limit in (CasadiDepth(0.1), NumpyDepth(0.1), NumpyDepthWithJacobian(0.1)):
        g, h = limit.qp_rows(state)
        assert g.shape == (1, robot.n_dof) and h.shape == (1,)
        if reference is None:
            reference = g, h
            np.testing.assert_allclose(h, 0.1 - robot.point(q, 3.0)[2], atol=1e-15)
        np.testing.assert_allclose(g, reference[0], atol=1e-6)
        np.testing.assert_allclose(h, reference[1], atol=1e-12)
        np.testing.assert_allclose(limit.inequalities(robot, q, DT)[0], g, atol=0)


@pytest.mark.parametrize("limit", [CasadiDepth, NumpyDepth, NumpyDepthWithJacobian])
def test_the_controller_holds_a_limit_of_either_kind(limit):
    robot = make_robot(3)
    q = inserted(robot)
    depth = robot.point(q, 3.0)[2] + 0.002  # 2 mm deeper than the tip is
    ctrl = flexopt.make_controller("qp", robot, limits=[limit(depth)])
    ctrl.reset(q)
    for _ in range(8):  # the surgeon pushes the tip straight in; the limit stops it
        result = ctrl.step(q, np.array([0.0, 0.0, 0.05]), DT)
        q = q + result.dq
        # first order: the tip's height at most the depth to second order in the step
        assert robot.point(q, 3.0)[2] <= depth + 1e-6
    assert result.tip_scale < 1  # the command gave way, not the limit


def test_a_linear_limit_is_held_exactly_by_either_kind():
    robot = make_robot(2)
    q = inserted(robot)
    cap = robot.layout.tip_distance(q) + 0.003
    ctrl = flexopt.make_controller("qp", robot, limits=[Reach(cap)])
    ctrl.reset(q)
    for _ in range(6):
        q = q + ctrl.step(q, np.array([0.0, 0.0, 0.05]), DT).dq
        assert robot.layout.tip_distance(q) <= cap + 1e-9


class HeightTask(flexopt.Task):
    """Keep the middle of the body at the height ``z`` (m), in CasADi."""

    name = "height"
    weight = 10.0

    def __init__(self, z: float):
        self.z = z

    def error(self, robot, q):
        return pcc.build_points_function(robot.layout, (1.5,))(q)[2] - self.z


def test_a_casadi_task_has_the_rows_of_its_error_and_pulls_the_body():
    robot = make_robot(3)
    q = inserted(robot)
    task = HeightTask(robot.point(q, 1.5)[2] - 0.01)
    a, b = task.qp_rows(StepState(robot, q, DT))
    np.testing.assert_allclose(a, robot.point_jacobian(q, 1.5)[2:3], atol=1e-12)
    np.testing.assert_allclose(b, [-0.01], atol=1e-12)  # b = -gain e: down by 1 cm
    free = flexopt.make_controller("qp", robot)
    pulled = flexopt.make_controller("qp", robot, tasks=[task])
    for ctrl in (free, pulled):
        ctrl.reset(q)
    v = np.zeros(3)
    moved = [robot.point(q + ctrl.step(q, v, DT).dq, 1.5)[2] - robot.point(q, 1.5)[2] for ctrl in (free, pulled)]
    assert moved[1] < moved[0] - 1e-5  # pulled down toward its height


def test_a_hard_task_is_met_exactly():
    robot = make_robot(3)
    q = inserted(robot)
    task = HeightTask(robot.point(q, 1.5)[2])
    task.priority = "hard"
    ctrl = flexopt.make_controller("qp", robot, tasks=[task])
    ctrl.reset(q)
    result = ctrl.step(q, np.array([0.01, 0.0, 0.01]), DT)
    assert result.status == "optimal"
    a, b = task.qp_rows(StepState(robot, q, DT))
    assert abs(float((a @ result.dq - b)[0])) <= 1e-9


def test_an_object_of_neither_form_is_refused_in_one_line():
    robot = make_robot(2)
    ctrl = flexopt.make_controller("qp", robot)
    with pytest.raises(flexopt.ConfigError, match=r"^limit 'object' has no constraint\(robot, q\)[^\n]*$"):
        ctrl.add_limit(object())
    with pytest.raises(flexopt.ConfigError, match=r"^task 'object' has no error\(robot, q\)[^\n]*$"):
        ctrl.add_task(object())

    class Empty(flexopt.Limit):
        name = "empty"
    with pytest.raises(flexopt.ConfigError, match="limit 'empty' has no constraint"):
        ctrl.add_limit(Empty())
    with pytest.raises(flexopt.ConfigError, match="takes no tasks"):
        flexopt.make_controller("pinv", robot, tasks=[HeightTask(0.0)])


def test_the_older_forms_are_wrapped_and_removed_by_the_object_given():
    robot = make_robot(2)
    q = inserted(robot)

    class Old:
        name = "old"

        def inequalities(self, robot, q, dt):
            return Reach(robot.layout.tip_distance(q)).qp_rows(StepState(robot, q, dt))

    class OldTask:
        weight = 1.0

        def residual(self, robot, q, dt):
            return None
    ctrl = flexopt.make_controller("qp", robot)
    old, task = Old(), OldTask()
    ctrl.add_limit(old)
    ctrl.add_task(task)
    ctrl.reset(q)
    assert np.isfinite(ctrl.step(q, np.array([0.0, 0.0, 0.05]), DT).dq).all()
    ctrl.remove_limit(old)
    ctrl.remove_task(task)
    assert not ctrl.limits and not ctrl.tasks


def test_the_builder_refuses_a_block_of_no_known_kind():
    from flexopt.control.qp import Block, build_qp

    bounds = Block("bounds", "bounds", -np.ones(2), np.ones(2))
    for bad in (Block("mystery", "", np.zeros((1, 2)), np.zeros(1)), Block("", "inequality", np.zeros((1, 2)), np.zeros(1))):
        with pytest.raises(flexopt.ConfigError, match="QP block"):
            build_qp([bounds, bad], length_unit=1.0)
    row = Block("row", "inequality", np.ones((1, 2)), np.ones(1))
    problem = build_qp([bounds, row], length_unit=1.0)
    assert problem.g_rows == {"row": slice(0, 1)} and problem.hard_rows == slice(0, 1)
    # two blocks of one name would share its slices (the first one's rows lost), an empty block
    # would be a silent drop: both are refused
    with pytest.raises(flexopt.ConfigError, match="two QP blocks are named 'row'"):
        build_qp([bounds, row, Block("row", "slacked", np.ones((1, 2)), np.ones(1), 1.0)], length_unit=1.0)
    with pytest.raises(flexopt.ConfigError, match="QP block 'empty' has no rows"):
        build_qp([bounds, row, Block("empty", "slacked", np.zeros((0, 2)), np.zeros(0), 1.0)], length_unit=1.0)


def test_a_limit_subclass_of_the_older_form_only_is_wrapped():
    robot = make_robot(3)
    q = inserted(robot)

    class Old(flexopt.Limit):
        name = "old"

        def inequalities(self, robot, q, dt):
            return np.zeros((1, robot.n_dof)), np.ones(1)

    ctrl = flexopt.make_controller("qp", robot, limits=[Old()])
    assert ctrl.step(q, np.zeros(3), 0.01).status == "optimal"


def test_a_definition_that_is_not_finite_is_named_in_the_error():
    robot = make_robot(3)
    q = inserted(robot)

    class Bad(flexopt.Limit):
        name = "bad"

        def constraint(self, robot, q):
            return np.array([np.nan])

    ctrl = flexopt.make_controller("qp", robot, limits=[Bad()])
    with pytest.raises(flexopt.InputError, match="limit 'bad': constraint returned a value that is not finite"):
        ctrl.step(q, np.zeros(3), 0.01)


def test_an_object_with_error_and_weight_is_a_task_without_deriving_from_task():
    robot = make_robot(3)
    q = inserted(robot)

    class Duck:
        name, weight = "duck", 10.0

        def error(self, robot, q):
            return [robot.point(q, 1.5)[2] - 0.0]
    duck, casadi_twin = Duck(), HeightTask(0.0)
    ctrl = flexopt.make_controller("qp", robot, tasks=[duck])
    (task,) = ctrl.tasks
    a, b = task.qp_rows(StepState(robot, q, DT))
    a_ref, b_ref = casadi_twin.qp_rows(StepState(robot, q, DT))
    np.testing.assert_allclose(a, a_ref, atol=1e-6)
    np.testing.assert_allclose(b, b_ref, atol=1e-12)
    duck.weight = 5.0
    assert task.weight == 5.0  # read from the object at every step
    ctrl.remove_task(duck)
    assert not ctrl.tasks
