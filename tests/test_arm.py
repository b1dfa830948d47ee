"""A URDF arm as the carrier: the model, the kinematics against finite differences, the
rows of the QP against their definitions, and whole runs checked from trajectory.npz against an
independent Pinocchio model of the arm (built here from the URDF, not through flexopt.robot.arm)."""
from __future__ import annotations

import dataclasses
import json
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

import flexopt
from flexopt.cli import main
from flexopt.control import make_controller
from flexopt.errors import ConfigError
from flexopt.robot import load_spec
from flexopt.sim.export import export_csv
from flexopt.sim.metrics import write_run
from flexopt.sim.problem import load_problem
from flexopt.sim.simulator import simulate

MODEL = "stiff-flop-2-panda"
#: What a run with an arm carrier must keep (m): the tip's error, the shaft line's distance from the trocar.
TIP_TOLERANCE, RCM_TOLERANCE = 5e-5, 5e-4


@pytest.fixture(scope="module")
def robot():
    return flexopt.load_robot(MODEL)


def independent_arm(urdf: str, flange: str, base: np.ndarray):
    """(model, data, flange id, base) from the URDF with Pinocchio alone: every joint that does
    not move the flange locked at 0, the base applied to the poses by hand."""
    full = pin.buildModelFromUrdf(urdf)
    fid = full.getFrameId(flange)
    keep = set(full.supports[full.frames[fid].parentJoint])
    model = pin.buildReducedModel(full, [j for j in range(1, full.njoints) if j not in keep], pin.neutral(full))
    return model, model.createData(), model.getFrameId(flange), base


def flange_pose(arm, q_arm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R, p) of the flange in the trocar frame."""
    model, data, fid, base = arm
    pin.framesForwardKinematics(model, data, q_arm)
    place = data.oMf[fid]
    return base[:3, :3] @ place.rotation, base[:3, :3] @ place.translation + base[:3, 3]


def urdf_limits(urdf: str, names) -> np.ndarray:
    """(n, 3) lower, upper, velocity of the named joints, read from the URDF's XML."""
    joints = {j.get("name"): j.find("limit") for j in ET.parse(urdf).getroot().iter("joint")}
    return np.array([[float(joints[n].get(k)) for k in ("lower", "upper", "velocity")] for n in names])


def test_the_arm_is_the_urdf_and_its_joints_lead_q(robot):
    spec = robot.spec.carrier
    names = robot.layout.names
    assert names[:7] == tuple(f"panda_joint{i}" for i in range(1, 8))  # the fingers are locked away
    assert names[7:] == ("theta_x1", "theta_y1", "L1", "theta_x2", "theta_y2", "L2") and robot.n_dof == 13
    limits = urdf_limits(str(spec.urdf), names[:7])
    np.testing.assert_array_equal(robot.arm.lower, limits[:, 0])
    np.testing.assert_array_equal(robot.arm.upper, limits[:, 1])
    np.testing.assert_array_equal(robot.arm.velocity, limits[:, 2])
    # the controller's box: the URDF's less the default position margin (test_arm_margins)
    np.testing.assert_allclose(robot.lower[:7], limits[:, 0] + 0.02)
    np.testing.assert_allclose(robot.upper[:7], limits[:, 1] - 0.02)
    assert flexopt.RobotSpec.from_dict(robot.spec.to_dict()) == robot.spec


def test_the_start_has_the_shaft_on_the_trocar_axis_and_the_tip_at_the_port(robot):
    q = robot.initial_configuration()
    arm = independent_arm(str(robot.spec.carrier.urdf), robot.spec.carrier.flange, robot.arm.base)
    rot, p = flange_pose(arm, q[:7])
    np.testing.assert_allclose(rot[:, 2], [0.0, 0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(p, [0.0, 0.0, -(0.3 + 2 * robot.nominal_length)], atol=1e-12)
    np.testing.assert_allclose(robot.point(q, 2.0), 0.0, atol=1e-15)
    assert robot.within_limits(q)
    home = np.asarray(robot.spec.carrier.home)
    assert np.linalg.norm(q[:7] - home) < 1.0  # found near home, not in another branch


def write_model(tmp_path, **carrier) -> str:
    data = flexopt.load_robot(MODEL).spec.to_dict()
    data["carrier"] = {**data["carrier"], **carrier}
    path = tmp_path / "arm.yaml"
    path.write_text(json.dumps(data))
    return str(path)


def test_an_arm_that_cannot_reach_the_port_is_refused_in_one_line(tmp_path, capsys):
    path = write_model(tmp_path, base={"position": [1.5, 0.0, 0.0], "rotation": [3.14159, 0.0, 0.0]})
    with pytest.raises(ConfigError) as err:
        load_spec(path)
    text = str(err.value)
    assert "\n" not in text and text.startswith(f"{path}:") and "'panda' cannot reach the port" in text
    assert main(["robot", path]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and path in lines[0] and "panda" in lines[0]


@pytest.mark.parametrize("change, message", [
    (dict(flange="panda_link9"), "carrier.flange 'panda_link9' is not a frame of the arm 'panda'; frames: "),
    (dict(arm="iiwa"), "carrier.arm 'iiwa' is neither a shipped arm (panda, ur3, ur5, ur10, xarm7, kinova, z1) "
                       "nor a URDF file: give one of those names or the path of a URDF"),
    (dict(arm="broken.urdf"), "does not contain a valid URDF model.): give a readable URDF file"),
    (dict(shaft_length=-0.1), "carrier.shaft_length must be > 0"),
    (dict(home=[0.0, 0.0]), "carrier.home must have 7 joint angles"),
    (dict(gripper=True), "carrier.gripper: unknown key"),
    (dict(base={"position": [1.5, 0.0, 0.0], "rotation": [3.14159, 0.0, 0.0]}),
     "mm off); move carrier.base, or change carrier.home or carrier.shaft_length"),
])
def test_a_bad_carrier_is_refused_naming_the_file_the_field_and_what_to_do(tmp_path, change, message):
    (tmp_path / "broken.urdf").write_text("<robot name='x'><link name='a'/>")
    path = write_model(tmp_path, **change)
    with pytest.raises(ConfigError) as err:
        load_spec(path)
    text = str(err.value)
    assert text.startswith(f"{path}: ") and message in text and "\n" not in text, text


def test_a_model_on_an_arm_has_no_ideal_carrier_fields(tmp_path):
    data = flexopt.load_robot(MODEL).spec.to_dict()
    data["insertion"] = [-0.3, 0.3]
    with pytest.raises(ConfigError, match="insertion: not a field of a model with a carrier arm"):
        flexopt.RobotSpec.from_dict(data, "m.yaml")
    with pytest.raises(ConfigError, match=r"m.yaml: insertion: .*: remove it$"):
        flexopt.RobotSpec.from_dict(data, "m.yaml")


def random_q(robot, rng, inside: bool) -> np.ndarray:
    """Near the start, bent, the body partly inside (``inside``) or wholly outside."""
    q = robot.initial_configuration()
    q[:7] += rng.normal(0.0, 0.05, 7)
    q[robot.layout.bending.ravel()] = rng.normal(0.0, 0.3, 4)
    q[robot.layout.lengths] = 0.08 if inside else 0.06
    return q


def finite_difference(f, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    return np.stack([(f(q + h * e) - f(q - h * e)) / (2 * h) for e in np.eye(len(q))], axis=-1)


def test_body_jacobians_on_the_arm_match_finite_differences(robot):
    rng = np.random.default_rng(0)
    sigma = np.array([0.0, 0.5, 1.3, 2.0])
    for _ in range(3):
        q = random_q(robot, rng, True)
        fd = finite_difference(lambda x: robot.point(x, sigma), q)
        np.testing.assert_allclose(robot.point_jacobian(q, sigma), fd, atol=1e-8)
        kin = robot.step_kinematics(q, sigma, 1.2)
        np.testing.assert_allclose(kin.J, fd, atol=1e-8)
        np.testing.assert_allclose(kin.trocar_jacobian, finite_difference(lambda x: robot.point(x, 1.2), q),
                                   atol=1e-8)


def port_numbers(robot, q):
    """The step function's numbers at q (the kinematics and every task's and limit's rows)."""
    ctrl = make_controller("qp", robot)
    ctrl.reset(q)
    return ctrl._step_function()(q, 0.01, np.zeros(3), ctrl.model.priors, ctrl.model.means,
                                 ctrl.model.covariances)


def test_fixed_points_of_many_configurations_on_the_arm_are_each_one_s(robot):
    rng = np.random.default_rng(4)
    qs = np.stack([random_q(robot, rng, inside=True) for _ in range(4)])
    sigma = (0.0, 0.5, 2.0)
    for q, points in zip(qs, robot.fixed_points_of(qs, sigma)):
        np.testing.assert_allclose(points, robot.fixed_points(q, sigma), atol=1e-14)


def test_the_port_rows_are_the_motion_of_the_body_or_the_shaft_at_the_port(robot):
    """On the body while it crosses the port, else on the shaft's line: the rows are the
    derivative of the normal offset of the manipulator's point at distance 0 from the trocar."""
    arm = independent_arm(str(robot.spec.carrier.urdf), robot.spec.carrier.flange, robot.arm.base)

    def port_point(x):
        rot, p = flange_pose(arm, x[:7])
        z = rot[:, 2]
        insertion = (p + 0.3 * z) @ z  # the base's projection on the shaft axis
        sigma = robot.sigma_at_distance(x, 0.0)
        crossing = insertion < 0 < robot.distance_from_trocar(x, 2.0)
        return robot.point(x, sigma) if crossing else nearest(x)

    def nearest(x):
        rot, p = flange_pose(arm, x[:7])
        return p - (p @ rot[:, 2]) * rot[:, 2]

    rng = np.random.default_rng(1)
    for inside in (True, False):
        q = random_q(robot, rng, inside)
        numbers = port_numbers(robot, q)
        normals = numbers.kinematics.trocar_rotation[:, :2]
        fd = normals.T @ finite_difference(port_point, q)
        np.testing.assert_allclose(numbers.rows["trocar.A"], fd, atol=1e-7)
        np.testing.assert_allclose(numbers.rows["trocar.b"], -normals.T @ port_point(q), atol=1e-14)
        assert numbers.crossing  # on an arm the port's rows hold always
        # the remote centre (soft): the shaft line's point nearest the trocar, whatever crosses
        rot, _ = flange_pose(arm, q[:7])
        problem = make_controller("qp", robot).build(q, np.zeros(3), 0.01)
        a, b = problem.cost_rows
        rcm = problem.cost_blocks["rcm"]
        root = np.sqrt(1e3)
        np.testing.assert_allclose(a[rcm] / root, rot[:, :2].T @ finite_difference(nearest, q), atol=1e-7)
        np.testing.assert_allclose(b[rcm] / root, -rot[:, :2].T @ nearest(q), atol=1e-14)


def test_the_arm_stays_outside_and_within_its_joint_limits_in_every_step(robot):
    """The hard rows: each watched point's height + its step <= 0 (rows against finite
    differences of Pinocchio's joint origins), and the step bounds of the URDF (0.9 of its
    velocity limits, the default carrier.velocity_margin)."""
    model, data, fid, base = independent_arm(str(robot.spec.carrier.urdf), robot.spec.carrier.flange,
                                             robot.arm.base)
    watched = list(range(model.njoints - 3, model.njoints))

    def heights(x):
        pin.framesForwardKinematics(model, data, x[:7])
        points = [data.oMi[j].translation for j in watched] + [data.oMf[fid].translation]
        return np.array([base[2, :3] @ p + base[2, 3] for p in points])

    q = random_q(robot, np.random.default_rng(2), True)
    problem = make_controller("qp", robot).build(q, np.zeros(3), 0.01)
    rows = problem.g_rows["outside"]
    np.testing.assert_allclose(problem.G[rows, :13], finite_difference(heights, q), atol=1e-8)
    np.testing.assert_allclose(problem.h[rows], -heights(q), atol=1e-14)
    assert problem.g_names[rows.start] == "outside0"
    assert problem.g_rows["tilt"].stop == problem.g_rows["tilt"].start  # no tilt polygon on an arm
    velocity = urdf_limits(str(robot.spec.carrier.urdf), robot.layout.names[:7])[:, 2]
    np.testing.assert_allclose(problem.ub[:7], np.minimum(0.9 * velocity * 0.01, robot.upper[:7] - q[:7]))
    np.testing.assert_allclose(problem.lb[:7], np.maximum(-0.9 * velocity * 0.01, robot.lower[:7] - q[:7]))


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The run folder (written as `flexopt run` writes it) of a scene on the arm, run when first
    asked for: "insertion" (the shipped scene on the arm model instead of its own) or
    "deep-panda" (the shipped scene on the arm)."""
    folders = {}

    def run(name: str):
        if name not in folders:
            problem = load_problem(name)
            if name == "insertion":
                problem = dataclasses.replace(problem, robot=load_spec(MODEL))
            folders[name] = tmp_path_factory.mktemp(name)
            write_run(simulate(problem), folders[name])
        return folders[name]
    return run


@pytest.mark.parametrize("scene", ["insertion", pytest.param("deep-panda", marks=pytest.mark.slow)])
def test_a_run_on_the_arm_keeps_its_tolerances_from_trajectory_npz(runs, scene):
    """Collision-free, the tip within 0.05 mm of the surgeon's reference, the shaft's line within
    0.5 mm of the trocar point at every step at which the shaft crosses the port, every joint within
    its URDF position and velocity limits; the flange recomputed here with Pinocchio from arm_q."""
    with np.load(runs(scene) / "trajectory.npz") as f:
        a = {k: f[k] for k in f.files}
    assert str(a["arm_model"]) == "panda" and str(a["flange_frame"]) == "panda_link8"
    names = [str(n) for n in a["arm_joint_names"]]
    assert a["arm_q"].shape == (len(a["t"]), 7) and a["arm_base"].shape == (4, 4)
    urdf = str(flexopt.load_robot(MODEL).spec.carrier.urdf)
    arm = independent_arm(urdf, str(a["flange_frame"]), a["arm_base"])
    shaft = float(a["shaft_length"])
    clearance = a["clearance"][np.isfinite(a["clearance"])]
    assert clearance.size and clearance.min() >= 0.0
    assert np.linalg.norm(a["tip"] - a["tip_ref"], axis=1).max() <= TIP_TOLERANCE
    crossing = 0
    for k, q in enumerate(a["arm_q"]):
        rot, p = flange_pose(arm, q)
        z = rot[:, 2]
        base = p + shaft * z
        # the base of module 1 is the backbone sample at the base's distance
        s = a["backbone_s"][k]
        i = int(np.argmin(np.abs(s - base @ z)))
        np.testing.assert_allclose(a["backbone"][k][i], base, atol=1e-9)
        if p @ z < 0 < base @ z:  # the flange outside, the base inside: the shaft crosses the port
            crossing += 1
            assert np.linalg.norm(p - (p @ z) * z) <= RCM_TOLERANCE, k
        assert p[2] <= 0.0  # the flange never enters
    assert crossing > 200  # the shaft did cross the port, for seconds
    limits = urdf_limits(urdf, names)
    assert np.all(a["arm_q"] >= limits[:, 0]) and np.all(a["arm_q"] <= limits[:, 1])
    start = flexopt.load_robot(MODEL).initial_configuration()[:7]
    speed = np.abs(np.diff(np.vstack([start, a["arm_q"]]), axis=0)) / 0.01
    assert np.all(speed <= 0.9 * limits[:, 2] + 1e-9)
    metrics = json.loads((runs(scene) / "metrics.json").read_text())
    assert metrics["arm"]["shaft_crossing_steps"] == crossing
    assert 0 < metrics["arm"]["min_position_margin"] and 0 < metrics["arm"]["min_velocity_margin"]


def test_the_run_folder_describes_and_draws_the_arm(runs):
    from flexopt.viz.html import view_figure
    from flexopt.viz.run import load_run
    from flexopt.viz.scene import scene_figure

    folder = runs("insertion")
    table = export_csv(folder).read_text().splitlines()
    header = table[0].split(",")
    assert header[5:13] == [f"q_panda_joint{i}" for i in range(1, 8)] + ["q_theta_x1"]
    with np.load(folder / "trajectory.npz") as f:
        assert len(table) == 1 + len(f["t"]) == 1 + 1700
    run = load_run(folder)
    fig = view_figure(run)
    arm_traces = [t for t in fig.data if t.name == "arm panda"]
    assert len(arm_traces) == 1 and len(arm_traces[0].x) == 10  # base, 7 joints, flange, shaft end
    assert all(any(t.name == "arm panda" for t in frame.data) for frame in fig.frames)
    scene = scene_figure(run)
    assert any("arm panda" in h.get_label() for h in scene.legends[0].legend_handles)


def test_flexopt_robot_describes_the_arm(capsys):
    assert main(["robot", MODEL]) == 0
    out = capsys.readouterr().out
    assert "carrier arm panda (7 joints" in out and "panda_joint4      -3.0718      -0.0698" in out
    assert "the shaft's line passes" in out and "n_dof = 13" in out


def test_the_ideal_carrier_has_no_arm_inputs():
    from flexopt.control.stepfunction import kinematics_function, tasks_function
    from flexopt.robot.configuration import Layout

    layout = Layout(2)
    assert "carrier" not in kinematics_function(layout, (0.5, 1.0)).name_in()
    fun = tasks_function(layout, (0.5, 1.0), 16)
    assert "carrier" not in fun.function.name_in() and "arm_lever" not in fun.function.name_in()
    assert not fun.layout.hard_blocks["outside"].stop - fun.layout.hard_blocks["outside"].start
    assert not fun.layout.cost_blocks["rcm"].stop - fun.layout.cost_blocks["rcm"].start


def test_a_control_period_too_long_for_the_arm_s_joint_speeds_is_refused():
    import yaml

    from flexopt.sim.problem import problem_from_dict, problems_dir

    data = yaml.safe_load((problems_dir() / "deep-panda.yaml").read_text())
    data.update(dt=0.08, controller={"bending_rate": 1.0})  # 0.08 s x 2.61 rad/s > 0.2 rad
    with pytest.raises(ConfigError, match=r"dt must be <= 0\.0766 s, got 0\.08: the arm's panda_joint5 at its "
                                          r"2\.61 rad/s x dt must be <= 0\.2 rad"):
        problem_from_dict(data, "p.yaml", base=problems_dir())
    data.update(dt=0.07)
    assert problem_from_dict(data, "p.yaml", base=problems_dir()).dt == 0.07


def test_the_arm_may_be_a_urdf_path_relative_to_the_model_file(tmp_path):
    import shutil

    shutil.copy(flexopt.load_robot(MODEL).spec.carrier.urdf, tmp_path / "my_arm.urdf")
    spec = load_spec(write_model(tmp_path, arm="my_arm.urdf"))
    assert spec.carrier.arm == str((tmp_path / "my_arm.urdf").resolve())
    robot, shipped = flexopt.load_robot(spec), flexopt.load_robot(MODEL)
    np.testing.assert_array_equal(robot.initial_configuration(), shipped.initial_configuration())
    assert flexopt.RobotSpec.from_dict(spec.to_dict()) == spec  # the path is kept absolute


def test_the_oracle_refuses_an_arm_in_one_line(robot):
    with pytest.raises(ConfigError, match="controller 'oracle' drives the ideal carrier only; stiff-flop-2-panda is "
                                          "on the arm 'panda'"):
        make_controller("oracle", robot)


def test_a_controller_on_the_arm_resumes_bit_identically_from_its_state(robot, tmp_path):
    from flexopt.control import ControllerState
    from flexopt.control.controllers import controller_from_state

    ctrl, q = make_controller("qp", robot), robot.initial_configuration()
    for k in range(20):
        q = q + ctrl.step(q, np.array([0.002, 0.0, 0.02]), 0.01).dq
    path = ctrl.state().save(tmp_path / "state.npz")
    again = controller_from_state(ControllerState.load(path))
    assert again.robot.arm == robot.arm and again.robot.layout == robot.layout
    v = np.array([0.0, 0.01, 0.01])
    np.testing.assert_array_equal(again.step(q, v, 0.01).dq, ctrl.step(q, v, 0.01).dq)


def test_shape_sensing_fits_the_modules_behind_the_arm_and_the_rod_plant_refuses_an_arm(robot):
    from flexopt.sim.plant import PlantSettings, SensingSettings, Sensor, make_plant
    from flexopt.sim.simulator import BackboneSampler

    sampler = BackboneSampler(robot)
    q = random_q(robot, np.random.default_rng(3), True)
    sensor = Sensor(robot, SensingSettings(type="shape", noise=0.0, delay=0), sampler)
    start = q.copy()
    start[robot.layout.bending.ravel()] *= 0.8  # the fit starts from the last measurement, a step before
    sensor.reset(sampler(start), start)
    np.testing.assert_allclose(sensor.measure(sampler(q), q), q, atol=1e-8)
    with pytest.raises(ConfigError, match="plant 'elastica' needs the ideal carrier; stiff-flop-2-panda is on the "
                                          "arm 'panda'"):
        make_plant(robot, PlantSettings(type="elastica"), 0.01, sampler, q)
