"""The follow-the-leader retraction: the straight-at-the-port limit, the planned exit
path, the smooth-step task, and whole retractions that leave through the port with the trocar
held, for 2 and 5 modules."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from flexopt import ConfigError
from flexopt.control import make_controller
from flexopt.control.limits.port import SLACK, STRAIGHT_ROOM, StraightAtPortLimit
from flexopt.control.reference import LearnedPath
from flexopt.control.tasks.smoothing import StepSmoothingTask
from flexopt.learning.lqr import LQRResult
from flexopt.robot.spec import load_spec
from flexopt.sim.metrics import run_metrics
from flexopt.learning.swept import SweptSpace
from flexopt.sim.retraction import RetractionPath
from flexopt.sim.scenegen import random_scene
from flexopt.sim.simulator import simulate

from flexopt.sim.problem import problem_from_dict
from test_controllers import DT, make_robot, random_configuration
from test_sim import SMALL

CHAINS = Path(__file__).resolve().parents[1] / "benchmarks" / "retraction"


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(modules=st.integers(2, 6), seed=st.integers(0, 2**32 - 1))
def test_the_port_rows_hold_at_q_and_keep_every_step_in_the_cone(modules, seed):
    """From any q the step 0 is admissible (the rows never make the QP infeasible by themselves);
    every step the rows admit keeps a module whose base is inside within the cone
    |theta| <= max_bending d / horizon, or no further beyond it than q was, and a module past the
    port from bending further."""
    robot = make_robot(modules)
    rng = np.random.default_rng(seed)
    q = random_configuration(robot, rng, "random")
    q[robot.layout.insertion] = rng.uniform(-1.5, 0.5) * robot.rest_length * modules
    limit = StraightAtPortLimit(robot.rest_length)
    g, h = limit.inequalities(robot, q, DT)
    assert h.min() >= -1e-12
    layout = robot.layout
    slope = robot.max_bending / limit.horizon
    base = layout.distance(q, np.arange(modules, dtype=float))
    angle = np.hypot(*q[layout.bending].T)
    for _ in range(200):  # random admissible steps: scaled onto the rows
        dq = rng.normal(size=robot.n_dof) * 0.01
        worst = np.max((g @ dq) / np.maximum(h, 1e-15))
        if worst > 1:
            dq /= worst
        assert np.all(g @ dq <= h + 1e-12)
        new = q + dq
        bend = np.hypot(*new[layout.bending].T)
        moved = layout.distance(new, np.arange(modules, dtype=float))
        inside = base > 0
        excess = np.maximum(angle - slope * base, 0.0)
        bound = np.where(inside, slope * moved + excess, angle) + 1e-9
        assert np.all(bend <= bound + SLACK * 2 + np.sqrt(2) * STRAIGHT_ROOM)


def test_a_base_reaches_the_port_only_with_its_module_straight():
    robot = make_robot(3)
    q = robot.initial_configuration()
    lay = robot.layout
    q[lay.insertion] = 0.004  # the base 4 mm inside, module 1 bent 0.5 rad
    q[lay.bending[0]] = [0.5, 0.0]
    q[lay.lengths] = robot.nominal_length
    g, h = StraightAtPortLimit(robot.rest_length).inequalities(robot, q, DT)
    out = np.zeros(robot.n_dof)
    out[lay.insertion] = -0.004  # pulled to the port, bending kept: refused
    assert np.any(g @ out > h + 1e-12)
    out[lay.bending[0]] = [-0.5, 0.0]  # and straightened: admitted
    assert np.all(g @ out <= h + 1e-12)


def test_a_module_past_the_port_left_bent_by_1e_10_rad_gets_a_box_not_a_degenerate_polygon():
    """chain-4 seed 13 (benchmarks/retraction.py): modules past the port at 1e-10 rad, the
    solver's precision, got polygons of radius 1e-10, 16 rows through nearly one point, and every
    QP solver failed on steps an LP finds feasible, so the trocar was relaxed."""
    robot = make_robot(3)
    lay = robot.layout
    q = robot.initial_configuration()
    q[lay.lengths] = robot.nominal_length
    q[lay.insertion] = -1.3 * robot.nominal_length  # module 1 past the port, module 2 across it
    q[lay.bending[0]] = [6e-11, -1.7e-10]
    q[lay.bending[1]] = [0.0, 0.0]
    q[lay.bending[2]] = [0.2, 0.1]
    g, h = StraightAtPortLimit(robot.rest_length).inequalities(robot, q, DT)
    for m in (0, 1):
        cols = list(lay.bending[m])
        rows = np.flatnonzero(np.any(g[:, cols] != 0, axis=1))
        assert len(rows) == 4 and np.all(np.count_nonzero(g[rows], axis=1) == 1)
    assert h.min() >= 0  # the zero step is admitted
    ctrl = make_controller("qp", robot, limits=[StraightAtPortLimit(robot.rest_length)])
    result = ctrl.step(q, np.array([0.0, 0.0, -0.02]), DT, planned=True)
    assert result.status in ("optimal", "tip_scaled")
    new = q + result.dq
    assert np.all(np.abs(new[lay.bending[:2]]) <= np.maximum(np.abs(q[lay.bending[:2]]), STRAIGHT_ROOM) + SLACK)


def test_the_length_band_keeps_the_modules_off_their_limits():
    robot = make_robot(2)
    q = robot.initial_configuration()
    lay = robot.layout
    q[lay.lengths] = [robot.rest_length * 1.02, robot.nominal_length]  # module 1 inside the margin
    g, h = StraightAtPortLimit(robot.rest_length, length_margin=0.05).inequalities(robot, q, DT)
    shorter = np.zeros(robot.n_dof)
    shorter[lay.lengths[0]] = -1e-4
    assert np.any(g @ shorter > h)  # not further toward the limit
    longer = -shorter
    assert np.all(g @ longer <= h)


def straight_path(points: np.ndarray, step: float) -> LearnedPath:
    s = step * np.arange(len(points))
    tangents = np.gradient(points, step, axis=0)
    return LearnedPath(LQRResult(s, points, tangents, np.zeros((len(s) - 1, 3)), np.zeros((len(s) - 1, 3, 6))),
                       np.array([0.0, 0.0, 1.0]))


def test_the_exit_path_is_the_learned_path_then_a_ray_within_the_tilt():
    # a path that goes in along the axis, then sideways at 45 degrees
    s = np.linspace(0.0, 0.2, 201)
    pts = np.where(s[:, None] < 0.05, s[:, None] * [0.0, 0.0, 1.0],
                   [0.0, 0.0, 0.05] + (s[:, None] - 0.05) * np.array([1.0, 0.0, 1.0]) / np.sqrt(2))
    learned = straight_path(pts, s[1])
    planned = RetractionPath.plan(learned, exit=0.07, blend=0.05, tilt=0.2)
    for d in (0.13, 0.16, 0.2):  # above exit + blend: the learned path itself
        np.testing.assert_allclose(planned(d), learned(d), atol=1e-12)
    assert np.arccos(planned.ray[2]) == pytest.approx(0.2)  # tilted back to the largest tilt
    for d in (0.0, 0.03, 0.07):  # below exit: on the ray
        np.testing.assert_allclose(planned(d), d * planned.ray, atol=1e-12)
    grid = np.linspace(0.0, 0.2, 2001)
    jumps = np.linalg.norm(np.diff([planned(d) for d in grid], axis=0), axis=1)
    assert jumps.max() < 5 * (grid[1] - grid[0])  # continuous
    for d in (0.02, 0.1, 0.15):
        assert np.linalg.norm(planned.direction(d)) == pytest.approx(1.0)


def test_with_a_swept_space_the_exit_ray_is_the_one_that_lies_in_it():
    """The body has been along a ray tilted 0.15 rad (one shape of the way in) and along the
    learned path (in along the axis, then turned 45 degrees the other way): the exit ray is the
    tilted one, not the path's direction at the exit distance (tilted back to the largest tilt,
    off all the body swept), and the blend stays within the distance of the space."""
    s = np.linspace(0.0, 0.2, 2001)
    tilted = np.array([np.sin(0.15), 0.0, np.cos(0.15)])
    turned = np.array([-1.0, 0.0, 1.0]) / np.sqrt(2)
    pts = np.where(s[:, None] < 0.03, s[:, None] * [0.0, 0.0, 1.0], [0.0, 0.0, 0.03] + (s[:, None] - 0.03) * turned)
    space = SweptSpace(2.5e-4, 2)
    for point, other in zip(pts, s[:, None] * tilted):
        space.add(np.array([point, other]), np.array([True, True]))
    learned = straight_path(pts, s[1])
    plain = RetractionPath.plan(learned, exit=0.07, blend=0.05, tilt=0.3)
    assert space.nearest(0.07 * plain.ray[None])[1][0] > 3e-3  # toward the path at 0.07: off the way in
    planned = RetractionPath.plan(learned, exit=0.07, blend=0.05, tilt=0.3, space=space, within=1e-3)
    assert np.arccos(np.clip(planned.ray @ tilted, -1, 1)) < 0.01
    blend = np.array([planned(d) for d in np.linspace(0.07, 0.12, 101)])
    assert space.nearest(blend)[1].max() <= 1e-3 + 1e-9


def test_the_smoothing_task_is_a_user_task_that_pulls_the_step_to_the_previous_one():
    robot = make_robot(2)
    q = robot.initial_configuration()
    q[robot.layout.insertion] = 0.03
    ctrl = make_controller("qp", robot)
    ctrl.reset(q)
    free = ctrl.step(q, np.array([0.0, 0.0, 0.01]), DT).dq
    previous = np.zeros(robot.n_dof)
    task = StepSmoothingTask(1e4, previous)
    ctrl.add_task(task)
    smooth = ctrl.step(q, np.array([0.0, 0.0, 0.01]), DT)
    assert smooth.tip_residual <= 1e-12  # soft: under the hard tip task
    assert np.linalg.norm(smooth.dq) < np.linalg.norm(free)  # nearer the previous (zero) step
    ctrl.remove_task(task)
    with pytest.raises(ConfigError, match="not one of this controller's tasks"):
        ctrl.remove_task(task)
    with pytest.raises(ConfigError, match="has no error"):
        ctrl.add_task(object())


def assert_clean_retraction(record) -> dict:
    m = run_metrics(record)
    rt = m["retraction"]
    assert rt["done"] and rt["success"], rt
    assert rt["trocar_relaxed_steps"] == 0
    assert rt["trocar_error_max"] is None or rt["trocar_error_max"] <= 0.5e-3
    assert rt["length_limit_fraction"] <= 0.01
    return rt


@pytest.fixture(scope="module")
def small_run():
    """The small scene, run whole with qp."""
    return simulate(problem_from_dict(SMALL), "qp")


def test_the_small_scenes_retraction_leaves_through_the_port_with_the_trocar_held(small_run):
    assert_clean_retraction(small_run)
    assert small_run.arrays["backbone_s"][-1, -1] <= 0


@pytest.mark.slow
@pytest.mark.parametrize("model, seed", [("chain-5.yaml", 0), ("chain-3.yaml", 2)])
def test_a_model_written_from_the_readme_retracts_cleanly(model, seed):
    """A corner scene of the generator, then the retraction, on models written from the README's
    model format alone (benchmarks/retraction/)."""
    problem = random_scene(load_spec(CHAINS / model), seed, dt=0.02, random_motions=0, retract=0.02)
    rt = assert_clean_retraction(simulate(problem, "qp"))
    # no chattering: no length reverses at its full rate (0.1 m/s over 20 ms) in one step (to the
    # 1e-9 m that every hard row is held to: the solver's own tolerance)
    assert rt["max_length_second_difference"] <= 0.1 * 0.02 + 1e-9


def test_the_step_change_limit_bounds_the_second_difference_and_admits_stopping():
    from flexopt.control.limits.smooth import StepChangeLimit
    from flexopt.control.settings import ControllerSettings

    robot = make_robot(3)
    q = robot.initial_configuration()
    settings = ControllerSettings()
    limit = StepChangeLimit(settings, fraction=0.25)
    assert limit.inequalities(robot, q, DT)[0].shape[0] == 0  # no previous step yet
    rng = np.random.default_rng(4)
    lay = robot.layout
    cols = np.concatenate([lay.bending.ravel(), lay.lengths])
    rate = np.where(np.isin(cols, lay.lengths), settings.length_rate, settings.bending_rate) * DT
    limit.previous = rng.uniform(-1, 1, robot.n_dof) * np.concatenate([[0.01, 0.01, 0.001], np.tile([0.04, 0.04, 0.001], 3)])
    g, h = limit.inequalities(robot, q, DT)
    assert np.all(h >= 0)  # stopping is admitted
    reversal = -limit.previous  # the full reversal: refused wherever the previous step was not tiny
    big = np.abs(limit.previous[cols]) > 0.25 * rate
    assert (g @ reversal > h).any() == big.any()
    worst = limit.previous.copy()
    worst[cols] += np.maximum(0.25 * rate, np.abs(limit.previous[cols]))  # the largest change admitted
    assert np.all(g @ worst <= h + 1e-12)


def test_a_run_resumed_mid_retraction_is_the_uninterrupted_run(small_run, tmp_path):
    """The retraction's smoothness rows start from its last step: a checkpoint keeps it."""
    from flexopt.sim.checkpoint import resume, save_checkpoint
    from flexopt.sim.simulator import Simulation

    problem, full = problem_from_dict(SMALL), small_run
    sim = Simulation(problem, "qp")
    while sim.retraction_state is None or sim.retraction_state.k < 20:
        sim.step()
    save_checkpoint(sim, tmp_path / "checkpoint.npz")
    resumed = resume(tmp_path / "checkpoint.npz", problem, "qp").run()
    for key in ("q", "tip", "trocar_error"):
        np.testing.assert_array_equal(resumed.arrays[key], full.arrays[key])
