"""The retraction along the recorded route (flexopt.sim.retrace): the way in's
configurations, reversed, with its revisits skipped; a body that follows it stays where it has
been and leaves through the port; a run resumed on the route is the uninterrupted one."""
from __future__ import annotations

import numpy as np
import pytest

from flexopt import ConfigError, InputError
from flexopt.robot.spec import load_spec
from flexopt.sim.retrace import RecordedRoute, ShapeHistory
from flexopt.sim.scenegen import random_scene
from flexopt.sim.simulator import Simulation
from test_controllers import make_robot
from test_retraction import CHAINS, assert_clean_retraction

SIGMA = tuple(np.linspace(0.0, 3.0, 13))


def way_in(robot, wiggles: int) -> np.ndarray:
    """Configurations of a 3-module robot: inserted straight, then its last module bent to one
    side and back ``wiggles`` times (a revisit), then inserted further (m, rad)."""
    q = robot.initial_configuration()
    out = []
    for s in np.linspace(0.0, 0.12, 60):
        out.append(q.copy())
        out[-1][robot.layout.insertion] += s
    inserted = out[-1].copy()
    bend = robot.layout.bending[2, 0]
    for _ in range(wiggles):
        for a in np.concatenate([np.linspace(0.0, 0.6, 30), np.linspace(0.6, 0.0, 30)]):
            out.append(inserted.copy())
            out[-1][bend] = a
    for s in np.linspace(0.0, 0.05, 25):
        out.append(inserted.copy())
        out[-1][robot.layout.insertion] += s
    return np.array(out)


def points_of(robot, q) -> np.ndarray:
    return robot.fixed_points(np.asarray(q, float), SIGMA)


def test_the_route_goes_back_through_the_way_in_and_skips_its_revisits():
    robot = make_robot(3)
    history = way_in(robot, wiggles=5)
    link = robot.radius / 8
    route = RecordedRoute.plan(robot, history, history[-1], SIGMA, link)
    np.testing.assert_array_equal(route.waypoints[-1], history[0])
    np.testing.assert_array_equal(route(0.0), history[-1])
    np.testing.assert_array_equal(route(route.length), history[0])
    # every waypoint after the start is a configuration of the way in
    assert all((np.abs(history - w).max(axis=1) == 0).any() for w in route.waypoints[1:])
    # no body point jumps: neighbours lie within the link, and the arc sums their distances
    apart = [np.linalg.norm(points_of(robot, a) - points_of(robot, b), axis=1).max()
             for a, b in zip(route.waypoints[:-1], route.waypoints[1:])]
    assert max(apart) <= link + 1e-12
    np.testing.assert_allclose(route.arc[-1], np.sum(apart), rtol=1e-9)
    assert np.all(np.diff(route.arc) > 0)
    # the wiggles are skipped: the route is no longer than the way in without them
    plain = RecordedRoute.plan(robot, way_in(robot, wiggles=0), history[-1], SIGMA, link)
    assert route.length <= plain.length + link
    # the tip path from the start runs down to the port, its distances decreasing
    tip = route.tip_path(robot, 0.0)
    assert np.all(np.diff(tip.distance) < 0) and abs(tip.distance[-1]) < 1e-9
    np.testing.assert_allclose(tip(tip.distance[0]), robot.point(history[-1], 3.0), atol=1e-12)
    assert abs(np.linalg.norm(tip.direction(0.5 * tip.distance[0])) - 1.0) < 1e-12


def test_the_route_enters_the_history_at_its_nearest_shape():
    robot = make_robot(3)
    history = way_in(robot, wiggles=1)
    start = history[-1].copy()
    start[robot.layout.bending[1, 1]] = 0.01  # a little off where the body has been
    route = RecordedRoute.plan(robot, history[:-1], start, SIGMA, robot.radius / 8)
    first = route.waypoints[1]
    nearest = min(history[:-1], key=lambda q: np.linalg.norm(points_of(robot, q) - points_of(robot, start), axis=1).max())
    np.testing.assert_array_equal(first, nearest)


def test_the_shape_history_keeps_a_row_once_a_body_point_moved_half_the_link():
    robot = make_robot(3)
    history = way_in(robot, wiggles=1)
    link = robot.radius / 8
    shapes = ShapeHistory(robot, SIGMA, link)
    kept = [k for k, q in enumerate(history) if shapes.add(k, q)]
    assert kept == shapes.rows and kept[0] == 0 and len(kept) < len(history)
    for a, b in zip(kept[:-1], kept[1:]):
        last = points_of(robot, history[a])
        moved = [np.linalg.norm(points_of(robot, history[k]) - last, axis=1).max() for k in range(a + 1, b + 1)]
        assert max(moved[:-1], default=0.0) < link / 2 <= moved[-1]
    again = ShapeHistory(robot, SIGMA, link)  # restored halfway, it goes on as the original did
    half = len(history) // 2
    again.restore([k for k in kept if k < half], history[max(k for k in kept if k < half)])
    for k in range(half, len(history)):
        again.add(k, history[k])
    assert again.rows == kept


@pytest.mark.parametrize("bad, message", [
    (dict(link=0.0), "link must be a positive distance"),
    (dict(history=np.zeros((0, 12))), "holds no configuration"),
])
def test_a_route_refuses_what_it_cannot_plan_in_one_line(bad, message):
    robot = make_robot(3)
    history = way_in(robot, wiggles=0)
    args = dict(history=history, link=robot.radius / 8)
    args.update(bad)
    with pytest.raises(InputError, match=message):
        RecordedRoute.plan(robot, args["history"], history[-1], SIGMA, args["link"])


def corner(model: str = "chain-5.yaml", seed: int = 29):
    return random_scene(load_spec(CHAINS / model), seed, dt=0.02, random_motions=0, retract=0.02)


def test_recorded_is_the_default_and_learned_the_paper_s_variant():
    problem = corner()
    assert problem.tip_path[-1].along == "recorded"
    assert problem.with_retraction_along("learned").tip_path[-1].along == "learned"
    with pytest.raises(ConfigError, match="retract.along must be one of recorded, learned, got 'back'"):
        problem.with_retraction_along("back")


@pytest.fixture(scope="module")
def route_run():
    """A corner scene deeper than two module lengths, run whole: (its problem, the simulation,
    whether each step was on the route)."""
    problem = corner("chain-3.yaml", 2)
    sim = Simulation(problem, "qp")
    on_route = []
    sim.run(lambda s: on_route.append(s.retraction_state is not None and s._on_route(s.retraction_state)))
    return problem, sim, np.asarray(on_route)


def test_on_the_recorded_route_the_body_stays_where_it_has_been_and_leaves(route_run):
    """The retraction drives the configuration along the route, then leaves it for the exit;
    held on the route, the body stays within a few swept_delta of the space it swept, and the
    retraction is clean."""
    _, sim, on_route = route_run
    assert on_route.sum() > 50
    assert_clean_retraction(sim.record())
    distance = np.asarray(sim.rows["explored_distance"])
    assert distance[on_route].max() <= 2 * sim.ctrl.swept_delta


def test_a_run_resumed_on_the_recorded_route_is_the_uninterrupted_run(route_run, tmp_path):
    from flexopt.sim.checkpoint import resume, save_checkpoint

    problem, full, _ = route_run
    sim = Simulation(problem, "qp")
    while sim.retraction_state is None or sim.retraction_state.route_u < 0.01:
        sim.step()
    assert sim._on_route(sim.retraction_state)
    save_checkpoint(sim, tmp_path / "checkpoint.npz")
    resumed = resume(tmp_path / "checkpoint.npz", problem, "qp").run()
    for key in ("q", "tip", "trocar_error"):
        np.testing.assert_array_equal(resumed.arrays[key], np.asarray(full.rows[key]))
