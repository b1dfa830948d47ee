"""Forbidden zones for the whole robot, tip included: the warning before a run whose scripted tip
path enters a zone, the tip command stopped at the zone's boundary (``zone_blocked``), the body
out of the zone against an analytic distance, the zones and their times in trajectory.npz
(a zone given and one lifted during the run too), and the figures and the HTML view that draw them."""
from __future__ import annotations

import warnings

import numpy as np
import pytest

from flexopt.control import make_controller
from flexopt.control.limits.points import sagitta_margin
from flexopt.control.state import ControllerState
from flexopt.robot import Robot, load_spec
from flexopt.sim.metrics import write_run
from flexopt.sim.problem import problem_from_dict
from flexopt.sim.simulator import Simulation

CENTER, RADIUS = np.array([0.035, 0.0, 0.065]), 0.008
#: The tip goes in, then sideways and deeper: its reference passes 10.0 mm into the sphere grown
#: by the body radius (20 mm), from t = 2.96 s on.
SCENE = {"name": "zone-on-path", "robot": "stiff-flop-2", "dt": 0.01, "obstacles": [],
         "tip_path": [{"to": [0.0, 0.0, 0.05], "duration": 2.0}, {"to": [0.04, 0.0, 0.10], "duration": 3.0}],
         "forbidden": [{"type": "sphere", "center": CENTER.tolist(), "radius": RADIUS}]}
LIFTED = {"type": "ellipsoid", "center": [-0.03, 0.0, 0.08], "semi_axes": [0.01, 0.02, 0.01], "rotation": [0.2, 0.0, 0.0]}


def sphere_clearance(points: np.ndarray, radius: float) -> np.ndarray:
    """The analytic signed distance of spheres of the body radius at ``points`` from the zone."""
    return np.linalg.norm(points - CENTER, axis=-1) - RADIUS - radius


@pytest.fixture(scope="module")
def blocked_run():
    """The scene run by qp, with the warnings it gave while it was set up."""
    problem = problem_from_dict(SCENE)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sim = Simulation(problem)
    return sim.run(), [w for w in caught if "forbidden" in str(w.message)]


def test_a_zone_on_the_scripted_tip_path_is_named_with_its_first_time_before_the_run(blocked_run):
    _, caught = blocked_run
    assert len(caught) == 1, [str(w.message) for w in caught]
    assert caught[0].category.__name__ == "ZoneWarning"
    message = str(caught[0].message)
    assert "forbidden[0] (sphere at [0.035, 0.0, 0.065] m) lies on the scripted tip path" in message
    assert "t = 2.96 s" in message and "10.0 mm deep" in message
    with warnings.catch_warnings(record=True) as clear:  # no zone on the path: no word
        warnings.simplefilter("always")
        Simulation(problem_from_dict({**SCENE, "forbidden": [{"type": "sphere", "center": [-0.06, 0, 0.05],
                                                              "radius": 0.01}]}))
    assert not [w for w in clear if "forbidden" in str(w.message)]


def test_a_zone_over_the_start_pose_is_named_at_t_0():
    """The tip at rest sits at the trocar; a sphere around it covers the start pose."""
    scene = {**SCENE, "forbidden": [{"type": "sphere", "center": [0.0, 0.0, 0.0], "radius": 0.005}]}
    with pytest.warns(UserWarning, match=r"forbidden\[0\] \(sphere at \[0.0, 0.0, 0.0\] m\) covers the start "
                                         r"pose: .* at t = 0.00 s"):
        Simulation(problem_from_dict(scene))


def test_the_tip_and_the_whole_body_stay_out_of_a_zone_on_the_tip_path(blocked_run):
    """Without the tip held, the tip went 10.0 mm into the zone (statuses all optimal). Held, the
    tip and every backbone sample inside the patient (spacing <= r / 2), radius included, stay
    out by the analytic distance, to first order: the step is linearised at q, so a tip that
    slides along the grown sphere (radius R + r) by a step u lands |u|^2 / (2 (R + r)) inside its
    tangent plane, and the next step takes it back out: TOL is that for the largest tip step
    of the run (the curved-limit correction is not part of this controller step)."""
    record, _ = blocked_run
    a = record.arrays
    radius = record.problem.robot.radius
    largest_step = float(np.max(np.linalg.norm(np.diff(a["tip"], axis=0), axis=1)))
    tol = largest_step ** 2 / (2 * (RADIUS + radius)) + 1e-9
    assert 1e-7 < tol < 1e-5
    assert sphere_clearance(a["tip"], radius).min() >= -tol
    inside = a["backbone_s"] > 0
    body = np.where(inside, sphere_clearance(a["backbone"], radius), np.inf)
    assert body.min() >= -tol
    # as the controllers page has them: the tip held at the sagitta margin (2.0 mm), the body 0.8 mm
    assert 0.0015 < sphere_clearance(a["tip"], radius).min() < 0.0025 and 0.0005 < body.min() < 0.0011
    # the saved per-step clearance (coal, the tube) agrees with the analytic one at the samples
    assert np.all(a["zone_clearance"] <= body.min(axis=1) + 1e-9)
    assert a["zone_clearance"].min() >= -tol


def test_the_steps_whose_tip_command_was_stopped_say_zone_blocked(blocked_run):
    """Every step at which the reference lies more than 2 mm inside the grown zone asked the tip
    into it (the tip lags the reference and is held outside): those steps are zone_blocked, and
    no other reason appears but cannot_follow:command, where the held tip is more than the tip
    tolerance from its reference, and tip_scaled, where the body could not also keep out at the
    held command (always with zone_blocked: no zone's slack was taken)."""
    record, _ = blocked_run
    a = record.arrays
    status = a["status"]
    reasons = [set(str(s).split("+")) for s in status]
    assert set().union(*reasons) <= {"optimal", "zone_blocked", "cannot_follow:command", "tip_scaled"}
    assert all("zone_blocked" in r for r in reasons if "tip_scaled" in r)
    assert a["forbidden_slack"].max() <= 1e-9  # (a slack held at 0 is bounded by 1e-10)
    blocked = np.array(["zone_blocked" in r for r in reasons])
    missed = np.linalg.norm(a["tip"] - a["tip_ref"], axis=1) > record.problem.tip_tolerance
    np.testing.assert_array_equal(["cannot_follow:command" in r for r in reasons], missed)
    deep = sphere_clearance(a["tip_ref"], record.problem.robot.radius) < -0.002
    assert deep.sum() > 50 and 120 <= blocked.sum() <= 150  # 134 of 500 today
    assert np.all(blocked[deep])
    assert np.all(status[a["t"] < 2.5] == "optimal")  # far from the zone the commands pass as given


def inserted(robot: Robot) -> np.ndarray:
    q = robot.initial_configuration()
    q[robot.layout.insertion] = 0.06  # the base 60 mm in: the soft body inside, straight along z
    q[robot.layout.lengths] = 1.2 * robot.rest_length
    return q


def test_a_command_into_a_zone_keeps_its_motion_along_the_boundary_and_loses_the_rest():
    """The tip 3 mm from a sphere grown by r and its sagitta margin, commanded 5 mm into it and 2
    mm across: the tip's step (J_tip dq, the hard equality, held) reaches the boundary's tangent
    plane and keeps the motion across, and the tip lands outside the grown sphere; a command
    away from the zone passes as given (optimal), the tip landing there to the controller's
    second-order tolerance (QPController.SECOND_ORDER_TOL, 1 um)."""
    robot = Robot(load_spec("stiff-flop-2"))
    q = inserted(robot)
    ctrl = make_controller("qp", robot)
    ctrl.reset(q)
    tip = robot.point(q, robot.n_modules)
    margin = sagitta_margin(robot.layout, q, ctrl.safety_sigma, ctrl.settings.safety_points, robot.radius)[-1]
    center = tip + np.array([0.0, 0.0, 0.003 + robot.radius + 0.01 + margin])
    ctrl.forbid({"type": "sphere", "center": center.tolist(), "radius": 0.01})
    dt, tol = 0.01, 2 * ctrl.SECOND_ORDER_TOL
    blocked = ctrl.step(q, np.array([0.002, 0.0, 0.005]) / dt, dt)
    assert blocked.status == "zone_blocked"
    np.testing.assert_allclose(robot.point_jacobian(q, robot.n_modules) @ blocked.dq, [0.002, 0.0, 0.003], atol=1e-9)
    reached = robot.point(q + blocked.dq, robot.n_modules)
    assert np.linalg.norm(reached - center) >= 0.01 + robot.radius + margin
    assert blocked.tip_residual == pytest.approx(0.002, abs=1e-9)  # against the whole command: what was taken off
    away = ctrl.step(q, np.array([0.002, 0.0, -0.001]) / dt, dt)
    assert away.status == "optimal"
    np.testing.assert_allclose(robot.point(q + away.dq, robot.n_modules) - tip, [0.002, 0.0, -0.001], atol=tol)


def test_a_tip_inside_a_zone_given_on_it_backs_out_as_fast_as_the_rates_allow_and_both_reasons_are_said():
    """A zone given with the tip 15 mm inside its grown sphere: the command (1 mm in) is stopped
    and turned outward, more than the rates allow in one step: the fallback scales it, and the
    status says both, the fallback's attempt first."""
    robot = Robot(load_spec("stiff-flop-2"))
    q = inserted(robot)
    ctrl = make_controller("qp", robot)
    ctrl.reset(q)
    tip = robot.point(q, robot.n_modules)
    ctrl.forbid({"type": "sphere", "center": (tip + [0.0, 0.0, 0.015]).tolist(), "radius": 0.01})
    result = ctrl.step(q, np.array([0.0, 0.0, 0.001]) / 0.01, 0.01)
    assert result.status == "tip_scaled+zone_blocked"
    moved = robot.point_jacobian(q, robot.n_modules) @ result.dq
    assert moved[2] < -0.001 and np.allclose(moved[:2], 0.0, atol=1e-9)  # straight out of the sphere
    from flexopt.control.priorities import join_status

    assert join_status("optimal", "zone_blocked") == "zone_blocked"  # optimal is never joined


def test_zones_round_trip_through_trajectory_npz_with_their_times(tmp_path):
    """A zone of the problem file from 1 s, one given by a script at step 300 (3 s) and the
    first lifted at step 400 (4 s): all three saved with their kind, fields and times, and a
    per-step zone_clearance that is +inf while no zone holds."""
    scene = {**SCENE, "tip_path": [{"to": [0.0, 0.0, 0.05], "duration": 5.0}],
             "forbidden": [{"type": "sphere", "center": [0.03, 0.0, 0.05], "radius": 0.005, "from": 1.0}]}
    sim = Simulation(problem_from_dict(scene))

    def script(s: Simulation) -> None:
        if s.steps == 300:
            s.ctrl.forbid(LIFTED)
        if s.steps == 400:
            s.ctrl.allow(s.ctrl.zones[0])
    write_run(sim.run(script), tmp_path)
    with np.load(tmp_path / "trajectory.npz") as saved:
        z = {k: saved[k] for k in saved.files if k.startswith("zone_")}
    assert list(z["zone_types"]) == ["sphere", "ellipsoid"]
    np.testing.assert_array_equal(z["zone_centers"], [[0.03, 0.0, 0.05], LIFTED["center"]])
    np.testing.assert_array_equal(z["zone_radii"][:1], [0.005])
    np.testing.assert_array_equal(z["zone_semi_axes"][1], LIFTED["semi_axes"])
    np.testing.assert_array_equal(z["zone_rotations"][1], LIFTED["rotation"])
    np.testing.assert_array_equal(z["zone_from_step"], [100, 300])
    np.testing.assert_allclose(z["zone_from"], [1.0, 3.0], atol=1e-9)
    np.testing.assert_array_equal(z["zone_until_step"], [400, 500])
    np.testing.assert_allclose(z["zone_until"], [4.0, np.inf], atol=1e-9)
    clearance = z["zone_clearance"]
    assert clearance.shape == (500,)
    assert np.all(np.isinf(clearance[:100])) and np.all(np.isfinite(clearance[100:]))
    # the sphere (5 mm off the tip) lifted, the clearance (6 mm) is the ellipsoid's (12 mm) from step 400
    assert clearance[350] < 0.008 < 0.011 < clearance[450]


def test_the_zone_log_survives_a_saved_state():
    robot = Robot(load_spec("stiff-flop-2"))
    q = inserted(robot)
    ctrl = make_controller("qp", robot)
    ctrl.reset(q)
    ctrl.step(q, np.zeros(3), 0.01)
    zone = ctrl.forbid(LIFTED)
    ctrl.step(q, np.zeros(3), 0.01)
    ctrl.allow(zone)
    other = make_controller("qp", robot)
    other.restore(ControllerState.from_arrays(ctrl.state().to_arrays()))
    assert other.zone_log.to_dict() == ctrl.zone_log.to_dict()
    span = other.zone_log.spans[0]
    assert (span.from_step, span.from_time, span.until_step, span.until_time) == (1, 0.01, 2, 0.02)


def test_the_figures_and_the_html_view_draw_the_zones(blocked_run, tmp_path):
    from flexopt.viz.animation import animation
    from flexopt.viz.html import view_figure
    from flexopt.viz.run import load_run
    from flexopt.viz.scene import scene_figure

    record, _ = blocked_run
    write_run(record, tmp_path)
    run = load_run(tmp_path)
    fig = scene_figure(run)
    assert [c.get_gid() for c in fig.axes[0].collections if c.get_gid()] == ["forbidden zone 0"]
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "forbidden zone (0.00 s on)" in legend
    view = view_figure(run)
    zones = [t for t in view.data if t.name.startswith("forbidden zone")]
    assert len(zones) == 1
    surface = np.stack([np.ravel(zones[0].x), np.ravel(zones[0].y), np.ravel(zones[0].z)], axis=1)
    np.testing.assert_allclose(np.linalg.norm(surface - CENTER * 1e3, axis=1), RADIUS * 1e3, rtol=1e-9)
    movie = animation(run, frames=4)
    movie._init_draw()  # its frames drawn here one by one (FuncAnimation's own call)
    shown = [c for c in movie._fig.axes[0].collections if c.get_gid() == "forbidden zone 0"]
    assert len(shown) == 1
    movie._func(0)
    assert shown[0].get_visible()


def test_a_lifted_zone_is_hidden_in_the_animation_once_it_no_longer_holds(tmp_path):
    from flexopt.viz.animation import animation
    from flexopt.viz.run import load_run

    scene = {**SCENE, "tip_path": [{"to": [0.0, 0.0, 0.03], "duration": 1.0}], "forbidden": []}
    sim = Simulation(problem_from_dict(scene))

    def script(s: Simulation) -> None:
        if s.steps == 40:
            s.ctrl.forbid(LIFTED)
        if s.steps == 60:
            s.ctrl.allow(LIFTED)
    write_run(sim.run(script), tmp_path)
    movie = animation(load_run(tmp_path), frames=101)
    movie._init_draw()
    zone = next(c for c in movie._fig.axes[0].collections if c.get_gid() == "forbidden zone 0")
    seen = []
    for frame in (39, 40, 59, 60):
        movie._func(frame)
        seen.append(zone.get_visible())
    assert seen == [False, True, True, False]


@pytest.mark.filterwarnings("ignore:.*lies on the scripted tip path")  # (the scene's own, tested above)
def test_a_run_resumed_from_a_checkpoint_saves_the_zones_and_their_times_as_an_uninterrupted_one(tmp_path):
    """The scene with a zone given by a script at step 100: checkpointed at step 250 and
    resumed, the run's zone keys, statuses and zone_clearance equal those of one run whole."""
    from flexopt.sim.checkpoint import resume, save_checkpoint

    problem = problem_from_dict(SCENE)

    def script(s: Simulation) -> None:
        if s.steps == 100:
            s.ctrl.forbid(LIFTED)
    whole = Simulation(problem).run(script).saved
    first = Simulation(problem)
    while first.steps < 250:
        first.step()
        script(first)
    save_checkpoint(first, tmp_path / "checkpoint.npz")
    again = resume(tmp_path / "checkpoint.npz", problem).run(script)
    assert again.saved.keys() == whole.keys()
    for key, value in whole.items():
        np.testing.assert_array_equal(again.saved[key], value, err_msg=key)
    np.testing.assert_array_equal(again.saved["zone_from_step"], [0, 100])


def test_a_tip_step_between_two_zones_is_projected_onto_both_and_one_that_keeps_them_passes():
    """Two half-spaces' rows at a corner (x <= 1 mm, y <= 1 mm): the step (3, 2, 1) mm is
    brought to the corner (the Euclidean projection, by the QP); a step inside passes as it is."""
    from flexopt.control.limits.points import stop_at_boundary

    normals, room = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]), np.array([0.001, 0.001])
    step, stopped = stop_at_boundary(np.array([0.003, 0.002, 0.001]), normals, room)
    assert stopped
    np.testing.assert_allclose(step, [0.001, 0.001, 0.001], atol=1e-12)
    inside = np.array([0.0005, -0.002, 0.001])
    step, stopped = stop_at_boundary(inside, normals, room)
    assert not stopped and step is inside


def test_where_the_held_tip_leaves_the_body_no_way_out_the_command_is_scaled_before_the_zone_gives_way(tmp_path):
    """A robot and scene written from the docs: three 30 mm modules of radius 8 mm, a 4 mm
    sphere on the tip's path from t = 1 s. The tip is held at the boundary, but there the last
    module cannot also keep out to first order: with the zone's rows slacked, the body went
    5.1 mm into the zone (13 steps). A zone outranks the tip: the command is scaled first, and
    no part of the robot enters."""
    (tmp_path / "mine.yaml").write_text(
        "name: mine-3\nmodules: 3\nrest_length: 0.03\nradius: 0.008\nmax_elongation: 0.6\n"
        "max_bending: 2.5\nnominal_elongation: 0.3\ninsertion: [-0.2, 0.2]\npivot: 0.5\n")
    scene = {"name": "mine-scene", "robot": str(tmp_path / "mine.yaml"), "dt": 0.01,
             "obstacles": [{"type": "sphere", "center": [0.06, 0.0, 0.07], "radius": 0.012}],
             "tip_path": [{"to": [0.0, 0.0, 0.05], "duration": 2.0}, {"to": [0.02, 0.0, 0.08], "duration": 3.0}],
             "forbidden": [{"type": "sphere", "center": [0.012, 0.0, 0.068], "radius": 0.004, "from": 1.0}]}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the zone lies on the path: warned, as above
        a = Simulation(problem_from_dict(scene, "scene.yaml", tmp_path)).run().arrays
    assert a["forbidden_slack"].max() <= 1e-9  # (a slack held at 0 is bounded by 1e-10)
    assert a["zone_clearance"].min() > 0.0
    scaled = np.array(["tip_scaled" in str(s) for s in a["status"]])
    assert 0 < scaled.sum() < 100
    assert all("zone_blocked" in str(s) for s in a["status"][scaled])
