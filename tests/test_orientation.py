"""The tip orientation tasks: the tip frame's angular Jacobian against finite
differences, the tangent reaching a commanded direction with the tip held (M = 2..8), the full
6-D pose where the degrees of freedom allow it, the soft priority, and the commands' checks."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st
from scipy.spatial.transform import Rotation

from flexopt import ConfigError, InputError
from flexopt.control import make_controller
from flexopt.control.orientation import remaining_rotation, rotation_step, tip_turn

from test_controllers import DT, make_robot, random_configuration


def inside_configuration(robot, rng):
    """A configuration with limits kept, the whole body inside the patient (the port's
    changeover, base at the trocar, is the trocar's business) and the bends moderate."""
    q = random_configuration(robot, rng, "random")
    q[robot.layout.insertion] = rng.uniform(0.1, 0.5) * robot.rest_length
    for ix, iy in robot.bending_indices:
        q[[ix, iy]] *= 0.5
    return q


def turned(direction, angle, rng):
    """``direction`` turned by ``angle`` (rad) about a random axis normal to it."""
    axis = np.cross(direction, rng.normal(size=3))
    axis /= np.linalg.norm(axis)
    return Rotation.from_rotvec(angle * axis).apply(direction)


@pytest.mark.parametrize("modules", [2, 3, 5])
def test_the_tip_angular_jacobian_is_the_frames_turn_by_finite_differences(modules):
    robot = make_robot(modules)
    rng = np.random.default_rng(modules)
    q = random_configuration(robot, rng, "random")
    kin = robot.step_kinematics(q, [float(modules)])
    rot, _ = robot.frame(q, float(modules))
    np.testing.assert_allclose(kin.tip_rotation, rot, atol=1e-12)
    h = 1e-6
    for j in range(robot.n_dof):
        dq = np.zeros(robot.n_dof)
        dq[j] = h
        plus, minus = robot.frame(q + dq, float(modules))[0], robot.frame(q - dq, float(modules))[0]
        fd = (Rotation.from_matrix(plus @ rot.T).as_rotvec() - Rotation.from_matrix(minus @ rot.T).as_rotvec()) / (2 * h)
        np.testing.assert_allclose(kin.tip_angular_jacobian[:, j], fd, atol=1e-7, err_msg=f"column {j}")


def hold_tip_and_turn(ctrl, robot, q, steps, **command):
    """Steps with the tip held where it is (closed loop on the tip) and an orientation command."""
    m = float(robot.n_modules)
    start = robot.point(q, m)
    for _ in range(steps):
        result = ctrl.step(q, (start - robot.point(q, m)) / DT, DT, **command)
        assert result.status == "optimal"
        q = q + result.dq
    return q, float(np.linalg.norm(robot.point(q, m) - start))


@pytest.mark.slow
@settings(max_examples=14, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(modules=st.integers(2, 8), seed=st.integers(0, 2**32 - 1), angle=st.floats(0.02, 0.3))
def test_the_tip_tangent_reaches_a_commanded_direction_with_the_tip_held(modules, seed, angle):
    robot = make_robot(modules)
    rng = np.random.default_rng(seed)
    q = inside_configuration(robot, rng)
    # 7 and 8 modules in the VM: those sizes would otherwise compile for this test alone; the
    # body's own tasks at rest (gain ~ 0), so that the tip's drift is the turn's alone
    ctrl = make_controller("qp", robot, compiled=modules <= 6, gain=1e-9)
    ctrl.reset(q)
    goal = turned(robot.frame(q, float(modules))[0][:, 2], angle, rng)
    q, tip_error = hold_tip_and_turn(ctrl, robot, q, 300, tip_direction=goal)
    tangent = robot.frame(q, float(modules))[0][:, 2]
    assert np.arctan2(np.linalg.norm(np.cross(tangent, goal)), tangent @ goal) <= 1e-3
    assert tip_error <= 1e-9


@pytest.mark.parametrize("modules", [3, 4])
def test_a_full_6d_tip_pose_is_reached_where_the_degrees_of_freedom_allow_it(modules):
    robot = make_robot(modules)
    rng = np.random.default_rng(40 + modules)
    q = inside_configuration(robot, rng)
    ctrl = make_controller("qp", robot, gain=1e-9, compiled=False)  # sizes no other test compiles
    assert ctrl.orientation_hard(tip_turn(tip_orientation=np.eye(3)))  # 3 M + 3 - 8 >= 2
    ctrl.reset(q)
    axis = rng.normal(size=3)
    goal = Rotation.from_rotvec(0.2 * axis / np.linalg.norm(axis)).as_matrix() @ robot.frame(q, float(modules))[0]
    q, tip_error = hold_tip_and_turn(ctrl, robot, q, 300, tip_orientation=goal)
    assert Rotation.from_matrix(goal @ robot.frame(q, float(modules))[0].T).magnitude() <= 1e-3
    assert tip_error <= 1e-9


def test_without_the_degrees_of_freedom_the_orientation_is_soft_and_the_tip_stays_exact():
    robot = make_robot(2)  # 9 coordinates: tip 3, trocar 2, pose 3 leave 1
    ctrl = make_controller("qp", robot)
    turn = tip_turn(tip_orientation=np.eye(3))
    assert not ctrl.orientation_hard(turn) and ctrl.orientation_hard(tip_turn(tip_direction=[0, 0, 1]))
    rng = np.random.default_rng(5)
    q = inside_configuration(robot, rng)
    ctrl.reset(q)
    goal = Rotation.from_rotvec([0.05, -0.04, 0.1]).as_matrix() @ robot.frame(q, 2.0)[0]
    problem = ctrl.build(q, np.zeros(3), DT, tip_orientation=goal)
    assert "orientation" not in problem.eq_rows  # in the cost
    result = ctrl.step(q, np.zeros(3), DT, tip_orientation=goal)
    assert result.tip_residual <= 1e-12
    before = Rotation.from_matrix(goal @ robot.frame(q, 2.0)[0].T).magnitude()
    assert result.orientation_error < before  # it turned toward the goal


def test_a_hard_orientation_gives_way_before_the_trocar():
    robot = make_robot(2)
    rng = np.random.default_rng(8)
    q = inside_configuration(robot, rng)
    ctrl = make_controller("qp", robot, orientation_priority="hard", turn_rate=50.0)
    ctrl.reset(q)
    # a whole-frame turn of 0.5 rad in one step: the step bounds forbid it
    goal = Rotation.from_rotvec([0.5, 0.0, 0.0]).as_matrix() @ robot.frame(q, 2.0)[0]
    result = ctrl.step(q, np.zeros(3), DT, tip_orientation=goal)
    assert result.status == "orientation_relaxed" and not result.trocar_relaxed
    assert result.tip_residual <= 1e-12


def test_a_step_turns_along_the_shortest_rotation_at_most_the_turn_rate():
    rot = Rotation.from_rotvec([0.3, -0.2, 0.1]).as_matrix()
    goal = rot[:, 0]  # 90 degrees from the tangent
    turn = tip_turn(tip_direction=goal)
    r = remaining_rotation(rot, turn)
    assert np.linalg.norm(r) == pytest.approx(np.pi / 2) and abs(r @ rot[:, 2]) < 1e-12
    np.testing.assert_allclose(Rotation.from_rotvec(r).apply(rot[:, 2]), goal, atol=1e-12)
    assert np.linalg.norm(rotation_step(rot, turn, 0.01, 2.0)) == pytest.approx(0.02)
    opposite = remaining_rotation(rot, tip_turn(tip_direction=-rot[:, 2]))
    assert np.linalg.norm(opposite) == pytest.approx(np.pi)


def test_bad_orientation_commands_are_refused_by_name():
    robot = make_robot(2)
    q = robot.initial_configuration()
    ctrl = make_controller("qp", robot)
    ctrl.reset(q)
    with pytest.raises(InputError, match="tip_direction must be a unit vector"):
        ctrl.step(q, np.zeros(3), DT, tip_direction=[0, 0, 2])
    with pytest.raises(InputError, match="tip_orientation must be a rotation"):
        ctrl.step(q, np.zeros(3), DT, tip_orientation=np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(InputError, match="at most one"):
        ctrl.step(q, np.zeros(3), DT, tip_direction=[0, 0, 1], tip_angular_velocity=[0, 0, 1])
    with pytest.raises(InputError, match="tip_angular_velocity"):
        ctrl.step(q, np.zeros(3), DT, tip_angular_velocity=[0, np.nan, 1])
    oracle = make_controller("oracle", robot)
    oracle.reset(q)
    with pytest.raises(ConfigError, match="takes no tip orientation"):
        oracle.step(q, np.zeros(3), DT, tip_direction=[0, 0, 1])
    assert ctrl.steps == 0  # nothing was learned from a refused step


def test_a_to_segment_may_give_the_tip_direction_and_the_run_reaches_it():
    from flexopt.sim.problem import problem_from_dict
    from flexopt.sim.simulator import simulate

    scene = {"name": "turn", "robot": "stiff-flop-3", "dt": 0.02,
             "obstacles": [{"type": "sphere", "center": [0.1, 0.0, 0.1], "radius": 0.02}],
             "tip_path": [{"to": [0.0, 0.0, 0.06], "duration": 2.0},
                          {"to": [0.01, 0.0, 0.07], "direction": [0.3, 0.0, 1.0], "duration": 2.0}]}
    problem = problem_from_dict(scene)
    np.testing.assert_allclose(np.linalg.norm(problem.tip_path[1].tip_direction), 1.0)
    a = simulate(problem, "qp").arrays
    turning = a["tip_direction_error"][a["phase"] == 1]
    assert np.isnan(a["tip_direction_error"][a["phase"] == 0]).all()  # no command there
    assert turning[0] > 0.2 and turning[-1] <= 1e-3
    bad = dict(scene, tip_path=[{"to": [0.0, 0.0, 0.06], "direction": [0, 0, 0], "duration": 2.0}])
    with pytest.raises(ConfigError, match=r"tip_path\[0\]\.direction must not be zero"):
        problem_from_dict(bad)


@pytest.mark.parametrize("name", ["pinv", "ik"])
def test_the_pseudo_inverse_controllers_take_the_orientation_into_their_primary_task(name):
    robot = make_robot(3)
    rng = np.random.default_rng(12)
    q = inside_configuration(robot, rng)
    ctrl = make_controller(name, robot)
    ctrl.reset(q)
    goal = turned(robot.frame(q, 3.0)[0][:, 2], 0.005, rng)  # within one step's turn
    result = ctrl.step(q, np.zeros(3), DT, tip_direction=goal)
    # the whole turn in one step, to second order (the error of linearising the rotation)
    assert result.tip_residual <= 1e-12 and result.orientation_error <= 1e-4
