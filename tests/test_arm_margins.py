"""The carrier arm's margins: the controller keeps every joint at most carrier.velocity_margin of
its URDF velocity limit and carrier.position_margin inside its URDF position limits, as hard step
bounds, checked on a Franka Panda and a UR5 over long random runs against the URDF's own numbers
(read from its XML here, not through flexopt.robot.arm)."""
from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest

import flexopt
from flexopt.cli import main
from flexopt.errors import ConfigError
from flexopt.robot import load_spec

PANDA = "stiff-flop-2-panda"
DT = 0.01


def write_model(tmp_path, arm: str = "panda", **carrier) -> str:
    """The shipped panda model, on ``arm`` (ur5: its tool0 flange, from the middle of its
    limits), with ``carrier`` keys changed; its path."""
    data = flexopt.load_robot(PANDA).spec.to_dict()
    if arm == "ur5":
        data["name"] = "stiff-flop-2-ur5"
        data["carrier"] = {**data["carrier"], "arm": "ur5", "flange": "tool0"}
        del data["carrier"]["home"]
    data["carrier"] = {**data["carrier"], **carrier}
    path = tmp_path / f"{arm}.yaml"
    path.write_text(json.dumps(data))
    return str(path)


def urdf_limits(robot) -> np.ndarray:
    """(n, 3) lower, upper, velocity of the arm's joints, from the URDF's XML."""
    # the robot's own joints (a transmission's joint entries repeat the names without limits)
    joints = {j.get("name"): j.find("limit") for j in ET.parse(robot.spec.carrier.urdf).getroot().findall("joint")}
    names = robot.layout.names[:robot.arm.n_joints]
    return np.array([[float(joints[n].get(k)) for k in ("lower", "upper", "velocity")] for n in names])


def test_the_margins_are_the_arm_s_and_the_step_bounds_hold_them(tmp_path):
    robot = flexopt.load_robot(PANDA)
    assert robot.layout.arm.velocity_margin == 0.9 and robot.arm.position_margin == 0.02  # the defaults
    limits = urdf_limits(robot)
    np.testing.assert_allclose(robot.lower[:7], limits[:, 0] + 0.02)
    np.testing.assert_allclose(robot.upper[:7], limits[:, 1] - 0.02)
    q = robot.initial_configuration()
    problem = flexopt.make_controller("qp", robot).build(q, np.zeros(3), DT)
    np.testing.assert_allclose(problem.ub[:7], np.minimum(0.9 * limits[:, 2] * DT, limits[:, 1] - 0.02 - q[:7]))
    np.testing.assert_allclose(problem.lb[:7], np.maximum(-0.9 * limits[:, 2] * DT, limits[:, 0] + 0.02 - q[:7]))
    given = flexopt.load_robot(write_model(tmp_path, velocity_margin=0.5, position_margin=0.1))
    assert given.arm.velocity_margin == 0.5 and given.arm.position_margin == 0.1
    np.testing.assert_allclose(given.upper[:7], limits[:, 1] - 0.1)
    assert flexopt.RobotSpec.from_dict(given.spec.to_dict()) == given.spec
    assert "velocity_margin" not in robot.spec.to_dict()["carrier"]  # a default is not written out


@pytest.mark.parametrize("change, message", [
    (dict(velocity_margin=0), "carrier.velocity_margin must be > 0, got 0"),
    (dict(velocity_margin=1.2), "carrier.velocity_margin must be <= 1, got 1.2"),
    (dict(velocity_margin="90%"), "carrier.velocity_margin must be a number, got '90%'"),
    (dict(position_margin=-0.01), "carrier.position_margin must be >= 0, got -0.01"),
    (dict(position_margin=1.6), "carrier.position_margin 1.6 leaves no range to panda_joint4"),
])
def test_a_bad_margin_is_refused_in_one_line_naming_the_key(tmp_path, capsys, change, message):
    path = write_model(tmp_path, **change)
    with pytest.raises(ConfigError) as err:
        load_spec(path)
    assert str(err.value).startswith(f"{path}: ") and message in str(err.value) and "\n" not in str(err.value)
    assert main(["robot", path]) == 2
    assert message in capsys.readouterr().err


def random_run(robot, steps: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """The arm's joints (steps + 1, n) and their steps (steps, n) over a run of random tip
    commands: a new target every 25 steps within a box in front of the port, the command a pull
    toward it of up to 0.15 m/s (faster than the arm's joints allow on long levers), the
    controller stepping and a perfect robot applying its dq."""
    ctrl = flexopt.make_controller("qp", robot)
    q = robot.initial_configuration()
    ctrl.reset(q)
    rng = np.random.default_rng(seed)
    n = robot.arm.n_joints
    joints, steps_taken = [q[:n].copy()], []
    for k in range(steps):
        if k % 25 == 0:
            target = np.array([0.0, 0.0, 0.07]) + rng.uniform(-1.0, 1.0, 3) * [0.05, 0.05, 0.04]
        v = 3.0 * (target - robot.point(q, robot.n_modules))
        v *= min(1.0, 0.15 / max(float(np.linalg.norm(v)), 1e-12))
        dq = ctrl.step(q, v, DT).dq
        q = q + dq
        joints.append(q[:n].copy())
        steps_taken.append(dq[:n])
    return np.array(joints), np.array(steps_taken)


@pytest.mark.slow
@pytest.mark.parametrize("arm, position_margin", [("ur5", None), ("panda", 0.3), ("ur5", 1.5)])
def test_a_long_random_run_keeps_every_joint_within_its_margins(tmp_path, arm, position_margin):
    """3000 steps (30 s): every joint's speed at most 0.9 of its URDF velocity limit (the UR5 and
    the panda reached 100 % without the margin) and within its URDF position limits less the
    margin (None: the default 0.02 rad), each bound reached: the run asks for more than the arm
    may do. A margin given is chosen per arm to lie where the run's joints go."""
    given = {} if position_margin is None else {"position_margin": position_margin}
    robot = flexopt.load_robot(write_model(tmp_path, arm, **given))
    limits = urdf_limits(robot)
    joints, steps = random_run(robot, 3000, seed=0)
    speed = np.abs(steps) / DT
    assert np.all(speed <= 0.9 * limits[:, 2] + 1e-9), (speed / limits[:, 2]).max()
    assert (speed / limits[:, 2]).max() >= 0.9 - 1e-6
    room = np.minimum(joints - limits[:, 0], limits[:, 1] - joints)
    assert np.all(room >= (position_margin or 0.02) - 1e-9), room.min()
    if position_margin is not None:
        assert room.min() <= position_margin + 1e-3
