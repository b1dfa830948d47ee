"""Pressures out, the gravity feedforward and the honest status: the pressure model against a
hand-computed cantilever, the pressures of every step of the insertion scene in [0, max], a pose
the actuators cannot hold reported and not commanded, the status of step k describing step k,
the trajectory's keys and shapes, and (slow) the feedforward holding a loaded pose on the rod."""
from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from flexopt.control.qp_controller import QPController
from flexopt.robot import Robot
from flexopt.robot.pressure import ActuatorModel, rest_configuration, second_moment
from flexopt.robot.spec import RobotSpec, load_spec
from flexopt.validation import read_yaml
from flexopt.sim.following import follow_reason
from flexopt.sim.metrics import run_metrics, write_run
from flexopt.sim.problem import load_problem, problem_from_dict, problem_path
from flexopt.sim.simulator import Simulation

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
#: the shipped stiff-flop-2: three chambers a module
CHAMBERS = Path(__file__).resolve().parent.parent / "models" / "stiff-flop-2.yaml"
THIN_ARM_SCENE = EXAMPLES / "problems" / "thin-arm-organs.yaml"
G = (0.0, 9.81, 0.0)


def chambered(tmp_path: Path, **actuation) -> Path:
    """The chambered stiff-flop-2 with its actuation block changed, written to tmp_path."""
    data = read_yaml(CHAMBERS)
    data["actuation"].update(actuation)
    path = tmp_path / "robot.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def scene(robot: Path, **changes):
    data = yaml.safe_load(problem_path("insertion").read_text())
    data["robot"] = str(robot)
    data.update(changes)
    return problem_from_dict(data, "scene.yaml")


@pytest.fixture(scope="module")
def insertion_run(tmp_path_factory):
    sim = Simulation(scene(CHAMBERS))
    record = sim.run()
    out = tmp_path_factory.mktemp("run")
    write_run(record, out)
    return sim, record, np.load(out / "trajectory.npz"), out


def test_the_feedforward_bends_the_rest_shape_against_a_hand_computed_moment():
    # the last module of a straight body along z, gravity along y: its rest shape bends toward
    # -y by the integral of its own weight's moment, (w / L) (L - s)^2 / 2 at s, over E I / e^2 (the
    # weight lumped at 4 points a module, the moment integrated by the trapezoid rule)
    data = load_spec("stiff-flop-2").to_dict()
    data.update(actuation={"type": "pneumatic", "chambers": 3, "offset": 0.01, "strain": [0.0, 0.8],
                                      "pressure": {"max": 1.5e5}})
    robot = Robot(RobotSpec.from_dict(data, "one.yaml"))
    q = robot.initial_configuration()
    _, forces = ActuatorModel(robot, G)(q)
    bending, _ = rest_configuration(robot.actuation, forces, q[robot.layout.lengths], robot.rest_length,
                                    robot.radius, 1e6)
    length = q[robot.layout.lengths][1]
    w = 1100 * math.pi * robot.radius ** 2 * robot.rest_length * 9.81  # N, the module's weight
    # integral of w (L - s)^2 / (2 L) / (E I), the section stretched by e = L / L0: I = I0 / e^2
    exact = w / length * length ** 3 / 6 / (1e6 * second_moment(robot.radius)) * (length / robot.rest_length) ** 2
    assert bending[1, 0] == pytest.approx(0.0, abs=1e-12)
    assert -bending[1, 1] == pytest.approx(exact, rel=0.05)  # 4 lumped sections: within 5 %


def test_without_gravity_the_pressures_are_the_chambers_strains_scaled():
    robot = Robot(load_spec(str(CHAMBERS)))
    q = robot.initial_configuration()
    q[robot.layout.bending[0]] = (0.4, -0.3)
    lengths, forces = ActuatorModel(robot)(q)
    lo, hi = robot.actuation.strain
    np.testing.assert_allclose(forces, 1.5e5 * (lengths / robot.rest_length - 1 - lo) / (hi - lo), rtol=1e-12)
    bending, back = rest_configuration(robot.actuation, forces, q[robot.layout.lengths], robot.rest_length,
                                       robot.radius, 1e6)
    np.testing.assert_allclose(bending, q[robot.layout.bending], atol=1e-12)  # the plant's inverse
    np.testing.assert_allclose(back, q[robot.layout.lengths], atol=1e-12)


def test_tendons_pull_the_least_that_makes_the_bend_and_the_rod_reads_it_back():
    data = load_spec("stiff-flop-2").to_dict()
    data["actuation"] = {"type": "tendon", "chambers": 4, "offset": 0.012, "strain": [-0.3, 0.9],
                         "tension": {"max": 50.0}, "youngs_modulus": 1e6}
    robot = Robot(RobotSpec.from_dict(data, "tendons.yaml"))
    q = robot.initial_configuration()
    q[robot.layout.bending[0]], q[robot.layout.bending[1]] = (0.5, 0.2), (-0.3, 0.0)
    _, tensions = ActuatorModel(robot)(q)
    assert tensions.min() == pytest.approx(0.0, abs=1e-12)  # tendons only pull: the slackest is slack
    np.testing.assert_allclose(tensions.min(axis=1), 0.0, atol=1e-12)
    bending, _ = rest_configuration(robot.actuation, tensions, q[robot.layout.lengths], robot.rest_length,
                                    robot.radius, 1e6)
    np.testing.assert_allclose(bending, q[robot.layout.bending], atol=1e-12)


def test_every_pressure_of_the_insertion_scene_stays_in_range(insertion_run):
    sim, record, saved, _ = insertion_run
    pressures = saved["pressures"]
    assert pressures.min() >= -1e-6 and pressures.max() <= 1.5e5 * (1 + 1e-9)
    assert pressures.max() - pressures.min() > 5e4  # the scene bends the modules: pressures move


def test_the_trajectory_holds_the_commanded_chambers_and_their_pressures(insertion_run):
    sim, record, saved, _ = insertion_run
    steps = len(saved["t"])
    assert saved["actuator_lengths"].shape == (steps, 2, 3) and saved["pressures"].shape == (steps, 2, 3)
    assert saved["actuation_error"].shape == (steps,) and saved["actuation_error"].max() < 1e-12  # kinematic plant
    # the commanded chambers of each step are those of the step's commanded configuration
    robot = sim.robot
    k = steps // 2
    np.testing.assert_allclose(saved["actuator_lengths"][k], robot.actuator_lengths(saved["q"][k]), atol=1e-15)
    np.testing.assert_allclose(saved["actuator_lengths"].mean(axis=2), saved["module_lengths"], atol=1e-12)


def test_the_plots_show_the_pressures_and_the_reachable_set(insertion_run, tmp_path):
    from flexopt.viz.plot import plot_run

    written = {path.name for path in plot_run(insertion_run[3], tmp_path, html=False)}
    assert {"pressures.png", "reach.png"} <= written
    assert (tmp_path / "pressures.png").stat().st_size > 10_000


def test_a_model_without_actuation_writes_no_pressures(tmp_path):
    insertion = load_problem("insertion")
    boxed = dataclasses.replace(insertion.robot, name="stiff-flop-2-boxed", actuation=None)
    problem = dataclasses.replace(insertion, robot=boxed, tip_path=insertion.tip_path[:1])
    record = Simulation(problem).run()
    write_run(record, tmp_path)
    saved = np.load(tmp_path / "trajectory.npz")
    assert "pressures" not in saved and "actuator_lengths" not in saved
    assert "actuation_error" in saved


def test_a_straight_tendon_module_may_bend_toward_every_direction_under_the_tension_rows():
    """The slackest tendon is at 0 by construction (the least tensions): rows on T >= 0 would be
    the linearisation of a minimum where it switches, and at a straight module, whose tendons are
    all at 0, they let it bend toward a 60-degree cone of directions only (on tendon-3 the hard
    level then had no answer with the trocar, and the body touched an organ with the trocar
    relaxed). The rows are the upper ones alone: every small bend of a straight module keeps them."""
    from flexopt.control.limits.pressure import PressureLimit
    from flexopt.robot import load_robot

    robot = load_robot("tendon-3")
    q = robot.initial_configuration()
    limit = PressureLimit()
    step = type("Step", (), {"q": q, "robot": robot})()
    G, h = limit.qp_rows(step)
    assert G.shape[0] == robot.n_modules * robot.actuation.chambers  # T <= T_max alone
    for angle in np.linspace(0.0, 2 * np.pi, 12, endpoint=False):
        dq = np.zeros(robot.n_dof)
        dq[robot.layout.bending[1]] = 0.02 * np.array([np.cos(angle), np.sin(angle)])
        assert np.all(G @ dq <= h + 1e-12), angle


def test_the_controller_never_commands_a_pressure_past_its_range_against_gravity():
    # a soft body (E = 40 kPa in the controller's model) whose weight needs over 1 rad of rest
    # bending straight: the tip pushed sideways as far as it goes needs more than the chambers give
    data = read_yaml(CHAMBERS)
    data["actuation"]["youngs_modulus"] = 4e4
    robot = Robot(RobotSpec.from_dict(data, "soft.yaml"))
    ctrl = QPController(robot)
    ctrl.gravity = G
    model = ActuatorModel(robot, G)
    q = robot.initial_configuration()
    q[robot.layout.insertion] = 0.0
    ctrl.reset(q)
    assert 0 <= model(q)[1].min() and model(q)[1].max() <= 1.5e5
    statuses, top = [], 0.0
    for _ in range(300):
        step = ctrl.step(q, np.array([0.1, 0.0, 0.0]), 0.01)
        q = q + step.dq
        forces = model(q)[1]
        assert forces.min() >= -1e-3 * 1.5e5 and forces.max() <= 1.5e5 * (1 + 1e-3)
        top = max(top, forces.max())
        statuses.append(step.status)
    assert top > 0.99 * 1.5e5  # it did reach the range's end, and went no further
    assert any(s != "optimal" for s in statuses)  # and said so


def test_a_pose_the_actuators_cannot_hold_is_reported(tmp_path):
    # the same soft body on the kinematic plant, the controller and the actuators told gravity:
    # the tip led sideways until the pressures run out; the steps that miss say why
    robot = chambered(tmp_path, youngs_modulus=4e4)
    problem = scene(robot, tip_path=[{"to": [0.0, 0.0, 0.08], "duration": 1.0},
                                     {"to": [0.25, 0.0, 0.08], "duration": 2.0}], obstacles=[])
    sim = Simulation(problem)
    sim.ctrl.gravity = G
    sim.actuators = ActuatorModel(sim.robot, G)
    record = sim.run()
    a = record.arrays
    pressures = a["pressures"]
    assert pressures.min() >= -1e-3 * 1.5e5 and pressures.max() <= 1.5e5 * (1 + 1e-3)
    missed = np.linalg.norm(a["tip"] - a["tip_ref"], axis=1) > problem.tip_tolerance
    assert missed.any()
    marked = np.array(["cannot_follow" in s for s in a["status"]])
    np.testing.assert_array_equal(marked, missed)
    # an actuator's range is the reason: the pressures', or the commanded chambers' that the
    # simulator clamps the command into (limits.chambers)
    assert any("cannot_follow:pressure_limit" in s or "cannot_follow:chamber_limit" in s for s in a["status"])
    assert run_metrics(record)["cannot_follow_steps"] == missed.sum()


def test_the_status_of_step_k_describes_step_k(tmp_path):
    # a fault injected into step k's plant (its body dropped 5 mm) shows in row k, and only there
    problem = scene(CHAMBERS, tip_path=[{"to": [0.0, 0.0, 0.04], "duration": 0.3}], obstacles=[])
    sim = Simulation(problem)
    k, step = 12, sim.plant.step

    def faulty(q, forces=None):
        body = step(q, forces)
        if sim.steps == k:
            body.points = body.points + np.array([0.0, 0.005, 0.0])
        return body
    sim.plant.step = faulty
    record = sim.run()
    status = record.arrays["status"]
    assert status[k] == "cannot_follow:sag"
    assert all("cannot_follow" not in s for i, s in enumerate(status) if i != k)


def test_the_reasons_are_tried_in_order():
    spec = Robot(load_spec(str(CHAMBERS))).actuation
    inside, mid = np.full((2, 3), 0.4), np.full((2, 3), 7.5e4)
    assert follow_reason(0.001, 0.0, 0.0, 0.002, spec, inside, mid) is None
    assert follow_reason(0.003, 0.0, 0.003, 0.002, spec, inside, mid) == "sag"
    assert follow_reason(0.003, 0.004, 0.003, 0.002, spec, inside, mid) == "sag"  # the body is off its command
    assert follow_reason(0.003, 0.003, 0.0, 0.002, spec, inside, mid) == "command"
    top = np.where(np.eye(2, 3) > 0, 1.5e5, 7.5e4)
    assert follow_reason(0.003, 0.0, 0.003, 0.002, spec, inside, top) == "pressure_limit"
    assert follow_reason(0.003, 0.0, 0.003, 0.002, spec, np.where(np.eye(2, 3) > 0, 0.8, 0.4), mid) == "chamber_limit"


@pytest.mark.slow
def test_the_feedforward_holds_a_loaded_pose_on_the_rod_better_than_none():
    # the thin arm straight, its base at the port, on the rod with 1 g sideways, the pressures of
    # the command held for 1 s: its tip's sag from the commanded arc with the feedforward and without
    sys.path.insert(0, str(Path(__file__).parents[1] / "benchmarks"))
    from thin_arm import static_sag

    sag = static_sag(load_problem(THIN_ARM_SCENE).plant)
    assert sag["none"] > 0.05  # a cantilever that soft sags by centimetres (reference notes §15)
    assert sag["feedforward"] < 0.002  # held within the tip tolerance


@pytest.mark.slow
def test_the_thin_arm_on_the_rod_says_where_it_cannot_follow():
    # (its figures, collisions included, are benchmarks/thin_arm.py's, on docs/pressures.md)
    problem = load_problem(THIN_ARM_SCENE)
    a = Simulation(problem).run().arrays
    missed = np.linalg.norm(a["tip"] - a["tip_ref"], axis=1) > problem.tip_tolerance
    assert missed.any()
    assert all("cannot_follow" in s for s in a["status"][missed])
    assert a["pressures"].min() >= 0 and a["pressures"].max() <= 1.5e5 * (1 + 1e-6)
