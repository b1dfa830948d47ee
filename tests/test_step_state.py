"""The step state and learning apart from solving: a step with learn=False leaves the model as it
is, and a step is, bit for bit, the step without learning followed by observe."""
from __future__ import annotations

import numpy as np
import pytest

import flexopt
from flexopt.control.step_state import StepState

from test_controllers import DT, make_robot


def inserted(robot):
    q = robot.initial_configuration()
    q[robot.layout.insertion] = 0.03
    q[robot.layout.bending[0, 0]] = 0.2
    return q


def run(ctrl, q, steps: int, learn: bool):
    """``steps`` steps from q; without learning, each followed by observe(state) of its q."""
    out = []
    for k in range(steps):
        v = np.array([0.01 * np.cos(k), 0.01 * np.sin(k), 0.02])
        if learn:
            result = ctrl.step(q, v, DT)
        else:
            result = ctrl.step(q, v, DT, learn=False)
            ctrl.observe(q)
        out.append(result.dq)
        q = q + result.dq
    return np.array(out)


@pytest.mark.parametrize("name", ["qp", "pinv", "closest", "ik"])
def test_a_step_without_learning_leaves_the_model_as_it_is(name):
    robot = make_robot(3)
    q = inserted(robot)
    ctrl = flexopt.make_controller(name, robot, explored_rule=name == "qp")
    ctrl.reset(q)
    before = ctrl.state()
    ctrl.step(q, np.array([0.0, 0.0, 0.02]), DT, learn=False)
    after = ctrl.state()
    assert after.steps == before.steps == 0
    assert after.model["n_points"] == before.model["n_points"]
    for key in ("priors", "means", "covariances", "counts"):
        np.testing.assert_array_equal(after.model[key], before.model[key])
    if name == "qp":
        np.testing.assert_array_equal(after.explored, before.explored)
        assert after.swept["vertices"].shape == before.swept["vertices"].shape


@pytest.mark.parametrize("name", ["qp", "closest"])
def test_a_step_is_the_step_without_learning_then_observe_bit_for_bit(name):
    robot = make_robot(3)
    q = inserted(robot)
    runs = []
    for learn in (True, False):
        ctrl = flexopt.make_controller(name, robot, explored_rule=name == "qp")
        ctrl.reset(q)
        runs.append((run(ctrl, q, 12, learn), ctrl.state()))
    (a, state_a), (b, state_b) = runs
    np.testing.assert_array_equal(a, b)
    assert state_a.steps == state_b.steps == 12
    for key in ("priors", "means", "covariances"):
        np.testing.assert_array_equal(np.asarray(state_a.model[key]), np.asarray(state_b.model[key]))
    if name == "qp":
        np.testing.assert_array_equal(state_a.explored, state_b.explored)
        np.testing.assert_array_equal(state_a.swept["vertices"], state_b.swept["vertices"])


def test_the_state_computes_once_and_falls_back_to_the_robot():
    robot = make_robot(2)
    q = inserted(robot)
    state = StepState(robot, q, DT)
    assert state.tip is state.tip  # made once
    np.testing.assert_allclose(state.tip, robot.point(q, 2.0), atol=1e-12)
    assert state.tip_distance == robot.layout.tip_distance(q)
    np.testing.assert_array_equal(state.tip_sample[1:], state.tip)
    assert state.safety is None and state.compiled is None
